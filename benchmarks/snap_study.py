"""How far are snap loads converged? Slack and snap metrics against the cable's segments and the RK4 step.

    python benchmarks/snap_study.py [--out benchmarks/SNAP_STUDY.md]

The demo grid's harshest cell: full system, 8 m/s horizontal with a 6 m/s downdraft over a 2 s ramp
from 10 s, 300 s; n = 10, 20, 40 segments, each at dt = limit / 3 (the sweep default's ratio), / 6 and
/ 12 of its axial-mode limit (every dt divides the 1 s output stride). Per run: peak main-node
tension, the largest snap load (largest segment tension within 2 s of a re-tautening), snap events
(re-tautenings followed by more than 1.5 x net lift), slack episodes and time slack.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import study_report  # benchmarks/ is on the path of a script run from it
from dt_study import step_dividing, step_scale_s  # benchmarks/ is on the path of a script run from it

import balloonjax as bj
from balloonjax.solve import simulate as sm

OUTPUT_DT_S = 1.0
DURATION_S = 300.0
SEGMENTS = (10, 20, 40)
FRACTIONS = (1 / 3, 1 / 6, 1 / 12)  # of the stability limit
WIND = bj.WindParams(speed_m_s=8.0, vertical_m_s=-6.0, start_s=10.0, ramp_s=2.0)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("SNAP_STUDY.md"))
    args = ap.parse_args()
    lines = [
        *study_report.preamble("Snap loads against segments and step", __file__, __doc__),
        "| n | dt [ms] | dt / limit | peak main tension [kN] | largest snap load [kN] | snap events | slack episodes "
        "| time slack [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for n in SEGMENTS:
        p = bj.full_system(n).replace(wind=WIND)
        limit = step_scale_s(p.cable)
        for f in FRACTIONS:
            dt = step_dividing(limit, f, OUTPUT_DT_S)
            h = sm.run(p, sm.SimConfig(dt_s=dt, duration_s=DURATION_S, output_dt_s=OUTPUT_DT_S))
            row = (
                f"| {n} | {dt * 1e3:.3f} | {dt / limit:.2f} | {h['summary_max_main_tension_n'] / 1e3:.2f} | "
                f"{h['summary_max_snap_tension_n'] / 1e3:.2f} | {h['summary_snap_events']:.0f} | "
                f"{h['summary_slack_episodes']:.0f} | {h['summary_slack_time_s']:.3f} |"
            )
            lines.append(row)
            print(row, flush=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
