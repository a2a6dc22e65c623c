#!/usr/bin/env bash
# Same benchmark on a GPU machine (the project never depends on one). Records the device in
# RESULTS_GPU.md (its tables name jax.devices()[0].device_kind) and the GPU in gpu_info.txt.
#   bash benchmarks/gpu.sh [--quick]     (default --quick: the CPU baselines take most of a full run)
# Uses the machine's own CUDA build of JAX when it sees a GPU (no network needed: the package runs
# from this checkout via PYTHONPATH); otherwise tries to install one.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
if ! python -c "import jax, sys; sys.exit(jax.default_backend() == 'cpu')"; then
  echo "JAX sees no GPU here: installing the CUDA build" >&2
  python -m pip install -q -e '.[bench]' 'jax[cuda12]'
fi
python -c "import diffrax, jax; print('devices:', jax.devices(), 'jax', jax.__version__, 'diffrax', diffrax.__version__)" |
  tee benchmarks/gpu_info.txt
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee -a benchmarks/gpu_info.txt || true
python benchmarks/run.py "${@:---quick}" --out benchmarks/RESULTS_GPU.md
