"""How much of a snap load's spread is round-off? The snap case rerun with its wind nudged by a few ulp.

    python benchmarks/snap_scatter.py [--out benchmarks/SNAP_SCATTER.md]

The demo grid's harshest cell of snap_study.py (8 m/s horizontal with a 6 m/s downdraft over 2 s
from 10 s, 300 s) at n = 20, dt = limit / 3, run 32 times in one sweep with the horizontal speed
8 (1 + k 1e-13), k = 0..31: the same physics to 13 digits. Whatever the slack and snap metrics spread
over these runs is the floating-point path's, and no refinement of n or dt can converge it below that.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import study_report  # benchmarks/ is on the path of a script run from it
from dt_study import step_dividing, step_scale_s  # benchmarks/ is on the path of a script run from it
from snap_study import DURATION_S, FRACTIONS, OUTPUT_DT_S, WIND

import balloonjax as bj
from balloonjax.io import config
from balloonjax.solve import devices
from balloonjax.studies import sweep

SEGMENTS, FRACTION, RUNS, NUDGE = 20, FRACTIONS[0], 32, 1e-13  # snap_study's case at its coarsest step
METRICS = {
    "peak_main_tension_n": ("peak main tension [kN]", 1e-3),
    "max_snap_tension_n": ("largest snap load [kN]", 1e-3),
    "snap_events": ("snap events", 1.0),
    "slack_episodes": ("slack episodes", 1.0),
    "slack_time_s": ("time slack [s]", 1.0),
}


def main() -> int:
    devices.use_cpu_cores()
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("SNAP_SCATTER.md"))
    args = ap.parse_args()
    dt = step_dividing(step_scale_s(bj.full_system(SEGMENTS).cable), FRACTION, OUTPUT_DT_S)
    speeds = [WIND.speed_m_s * (1.0 + k * NUDGE) for k in range(RUNS)]
    wind = {"speed_m_s": speeds, "vertical_m_s": WIND.vertical_m_s, "start_s": WIND.start_s, "ramp_s": WIND.ramp_s}
    table = {
        "system": {"preset": "full", "segments": SEGMENTS},
        "integration": {"dt_s": dt, "duration_s": DURATION_S, "output_dt_s": OUTPUT_DT_S},
        "wind": wind,
    }
    spec = config.parse(table, "snap_scatter.toml").sweep
    ds = sweep.to_dataset(spec, sweep.compute(spec))
    lines = [
        *study_report.preamble("Round-off scatter of a snap case", __file__, __doc__),
        f"n = {SEGMENTS}, dt = {dt * 1e3:.3f} ms.",
        "",
        "| metric | mean | standard deviation | min | max | (max - min) / mean |",
        "|---|---|---|---|---|---|",
    ]
    for key, (label, scale) in METRICS.items():
        v = np.asarray(ds[key]).ravel() * scale
        spread = f"{(v.max() - v.min()) / v.mean():.1%}"
        lines.append(f"| {label} | {v.mean():.4g} | {v.std(ddof=1):.3g} | {v.min():.4g} | {v.max():.4g} | {spread} |")
    return study_report.publish(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())
