#!/usr/bin/env bash
# Same benchmark on a GPU machine (the project never depends on one). Records the device in
# RESULTS_GPU.md (the table header names it: jax.devices()[0].device_kind).
#   bash benchmarks/gpu.sh
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install -q -e '.[bench]' 'jax[cuda12]'
python -c "import jax; print('devices:', jax.devices())"
nvidia-smi --query-gpu=name,memory.total --format=csv || true
python benchmarks/run.py --quick --out benchmarks/RESULTS_GPU.md
