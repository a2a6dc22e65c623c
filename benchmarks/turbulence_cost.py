"""What does turbulence cost? Run time per scenario-step of a turbulent sweep against the same sweep
in clean ramps, side by side in one process.

    python benchmarks/turbulence_cost.py [--out benchmarks/TURBULENCE_COST.md]

The full system at n = 10, dt = 5 ms, 120 s, 128 scenarios (8 mean speeds x 16 seeds; the ramp sweep
runs 128 clean ramps of 4-18 m/s), through the sweep's own compiled runner on every CPU
device. Each variant's runner is built twice (two copies: the same code in other memory runs a few
percent apart), then all four are timed alternately, best of 5 each; the ratio is of the best
turbulent to the best ramp copy, with the range over the four pairs of copies. The turbulent run
draws its field (Veers synthesis, one series for each of the 10 segments and the hull, 0.1 s grid)
inside the same call, so its cost is included.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np
import study_report  # benchmarks/ is on the path of a script run from it

from balloonjax.io import config
from balloonjax.solve import devices
from balloonjax.studies import sweep

TABLE = {
    "system": {"preset": "full", "segments": 10},
    "integration": {"dt_s": 5e-3, "duration_s": 120.0, "output_dt_s": 1.0},
    "wind": {"speed_m_s": [4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0], "ramp_s": 10.0, "start_s": 10.0},
}
SEEDS, REPEATS, COPIES = 16, 5, 2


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
    names = ("ramp", "turbulence")
    copies = {(name, c): _variant(name == "turbulence") for name in names for c in range(COPIES)}
    best = dict.fromkeys(copies, np.inf)
    for _ in range(REPEATS):
        for key, (_, runner, cols, _) in copies.items():
            t0 = time.perf_counter()
            jax.block_until_ready(runner(*cols))
            best[key] = min(best[key], time.perf_counter() - t0)
    lines = [
        *study_report.preamble("Cost of turbulence", __file__, __doc__),
        f"{len(jax.devices())} {jax.devices()[0].platform} device(s).",
        "",
        "| wind | copy | scenarios | first call (compile + run) [s] | run, best of 5 [s] | us per scenario-step |",
        "|---|---|---|---|---|---|",
    ]
    for (name, c), (spec, _, cols, first) in copies.items():
        run_s, steps = best[name, c], len(cols[0]) * spec.sim.n_steps
        lines.append(f"| {name} | {c + 1} | {len(cols[0])} | {first:.1f} | {run_s:.2f} | {run_s / steps * 1e6:.3f} |")
    fastest = {name: min(best[name, c] for c in range(COPIES)) for name in names}
    pairs = [best["turbulence", i] / best["ramp", j] for i in range(COPIES) for j in range(COPIES)]
    lines += [
        "",
        f"Turbulent / ramp run time: **{fastest['turbulence'] / fastest['ramp']:.2f}x** "
        f"({min(pairs):.2f}-{max(pairs):.2f}x over the pairs of copies).",
    ]
    return study_report.publish(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())
