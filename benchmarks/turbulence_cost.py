"""What does turbulence cost? Run time per scenario-step of a turbulent sweep against the same sweep
in clean ramps, side by side in one process.

    python benchmarks/turbulence_cost.py [--out benchmarks/TURBULENCE_COST.md]

The full system at n = 10, dt = 5 ms, 120 s, 128 scenarios (8 mean speeds x 16 seeds; the ramp sweep
runs 128 clean ramps of 4-18 m/s), through the sweep's own compiled runner on every CPU
device. Each variant is compiled once, then timed alternately, best of 5. The turbulent run draws its
field (Veers synthesis, 11 heights, 0.1 s grid) inside the same call, so its cost is included.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np

from balloonjax.io import config
from balloonjax.solve import devices
from balloonjax.studies import sweep

TABLE = {
    "system": {"preset": "full", "segments": 10},
    "integration": {"dt_s": 5e-3, "duration_s": 120.0, "output_dt_s": 1.0},
    "wind": {"speed_m_s": [4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0], "ramp_s": 10.0, "start_s": 10.0},
}
SEEDS, REPEATS = 16, 5


def _variant(turbulent: bool):
    t = {**TABLE, "wind": dict(TABLE["wind"])}
    if turbulent:
        t["wind"].update(kind="turbulence", turbulence={"intensity": 0.15, "seeds": SEEDS})
    else:  # as many cells, all clean ramps
        n = len(t["wind"]["speed_m_s"]) * SEEDS
        t["wind"]["speed_m_s"] = [float(v) for v in np.linspace(4.0, 18.0, n)]
    spec = config.parse(t, "cost.toml").sweep
    devs = jax.devices()  # split over every device as a sweep's chunk is (shard_map, one share each)
    runner = sweep.batched_runner(spec, devs)
    cols = devices.shard_batch([np.asarray(c) for c in sweep.grid(spec).T], devs)
    t0 = time.perf_counter()
    jax.block_until_ready(runner(*cols))
    return spec, runner, cols, time.perf_counter() - t0


def main() -> int:
    devices.use_cpu_cores()  # one CPU device per core, as the command line does
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("TURBULENCE_COST.md"))
    args = ap.parse_args()
    variants = {name: _variant(name == "turbulence") for name in ("ramp", "turbulence")}
    best = dict.fromkeys(variants, np.inf)
    for _ in range(REPEATS):
        for name, (_, runner, cols, _) in variants.items():
            t0 = time.perf_counter()
            jax.block_until_ready(runner(*cols))
            best[name] = min(best[name], time.perf_counter() - t0)
    lines = [
        "# Cost of turbulence",
        "",
        "`python benchmarks/turbulence_cost.py`: " + __doc__.split("\n\n")[2].replace("\n", " "),
        "",
        f"{len(jax.devices())} {jax.devices()[0].platform} device(s).",
        "",
        "| wind | scenarios | first call (compile + run) [s] | run, best of 5 [s] | us per scenario-step |",
        "|---|---|---|---|---|",
    ]
    for name, (spec, _, cols, first) in variants.items():
        steps = len(cols[0]) * spec.sim.n_steps
        lines.append(f"| {name} | {len(cols[0])} | {first:.1f} | {best[name]:.2f} | {best[name] / steps * 1e6:.3f} |")
    lines += ["", f"Turbulent / ramp run time: **{best['turbulence'] / best['ramp']:.2f}x**."]
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
