"""How large may the RK4 step be? Accuracy and cost against the axial-mode stability limit.

    python benchmarks/dt_study.py [--out benchmarks/DT_STUDY.md]

One scenario (full system, 15 m/s over a 10 s ramp with a 2 m/s updraft, 120 s), n = 10 and 20
segments, the ramp linear (the paper's) and C1-smooth; every dt divides the 0.5 s output stride. Errors
are against dt = limit / 12: the main-tension history (max over the outputs, relative to its peak), the
peak main tension (relative) and the knot's downwind position [m]. Wall time is one warm run.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import study_report  # benchmarks/ is on the path of a script run from it

import balloonjax as bj
from balloonjax.model import cable
from balloonjax.solve import simulate as sm

OUTPUT_DT_S = 0.5
FRACTIONS = (0.98, 0.9, 0.5, 1 / 3, 1 / 6)  # of the stability limit
REFERENCE_FRACTION = 1 / 12


def step_scale_s(c) -> float:
    """The step scale these studies' steps are fractions of: 2.8 / omega_max [s] (the top axial mode's
    frequency alone, the step check's estimate when they were run; SNAP_STUDY.md, SNAP_SCATTER.md and
    DT_STUDY.md regenerate with it). The step check's limit, RK4's region on the damped modes, is 5 %
    above it at the default damping (docs/model.md §12)."""
    return 2.8 / cable.highest_axial_mode_rad_s(c)


def step_dividing(limit_s: float, fraction: float, stride_s: float = OUTPUT_DT_S) -> float:
    """The largest step <= fraction x limit that divides the output stride [s]."""
    return stride_s / math.ceil(stride_s / (limit_s * fraction))


def _run(p, dt_s: float) -> tuple[dict, float]:
    cfg = sm.SimConfig(dt_s=dt_s, duration_s=120.0, output_dt_s=OUTPUT_DT_S)
    sm.run(p, cfg)  # compile
    t0 = time.perf_counter()
    h = sm.run(p, cfg)
    return h, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("DT_STUDY.md"))
    args = ap.parse_args()
    lines = [
        *study_report.preamble("RK4 step against the axial-mode limit", __file__, __doc__),
        "| n | ramp | limit [ms] | dt [ms] | dt / limit | tension history err | peak tension err | knot x err [m] | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for n in (10, 20):
        for smooth in (False, True):
            w = bj.WindParams(speed_m_s=15.0, vertical_m_s=2.0, start_s=5.0, ramp_s=10.0, smooth_ramp=smooth)
            p = bj.full_system(n).replace(wind=w)
            limit = step_scale_s(p.cable)
            ref, _ = _run(p, step_dividing(limit, REFERENCE_FRACTION))
            for f in FRACTIONS:
                dt = step_dividing(limit, f)
                h, wall = _run(p, dt)
                e_hist = np.max(np.abs(h["main_tension_n"] - ref["main_tension_n"])) / np.max(ref["main_tension_n"])
                e_peak = abs(h["summary_max_main_tension_n"] / ref["summary_max_main_tension_n"] - 1)
                e_x = np.max(np.abs(h["knot_x_downwind_m"] - ref["knot_x_downwind_m"]))
                row = (
                    f"| {n} | {'smooth' if smooth else 'linear'} | {limit * 1e3:.2f} | {dt * 1e3:.3f} | {dt / limit:.2f} | "
                    f"{e_hist:.1e} | {e_peak:.1e} | {e_x:.1e} | {wall:.2f} |"
                )
                lines.append(row)
                print(row, flush=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
