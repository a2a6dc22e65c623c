"""What does a 1-cosine vertical gust do compared with the paper's ramps? (docs/validation.md)

    python benchmarks/gust_vs_ramp.py [--out benchmarks/GUST_VS_RAMP.md]

sweeps/gusts.toml's vertical gusts (no horizontal component) against the paper's kind of wind: the
same vertical amplitude ramped in over 10 s and held (Sec. 3.2.3-3.2.4), both on a settled 5 m/s
horizontal wind, full system, n = 10, dt = 5 ms, 180 s. Per amplitude: the peak main-node tension,
the lowest knot height, the peak |offset| and the largest pitch excursion, for the ramp and for each
gust duration.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import study_report  # benchmarks/ is on the path of a script run from it

from balloonjax.io import config
from balloonjax.studies import sweep

ROOT = Path(__file__).resolve().parents[1]
METRICS = (
    ("peak_main_tension_n", "peak tension [kN]", 1e-3, "{:.1f}"),
    ("min_knot_height_m", "lowest knot [m]", 1.0, "{:.1f}"),
    ("peak_abs_offset_m", "peak offset [m]", 1.0, "{:.1f}"),
    ("max_pitch_excursion_deg", "pitch excursion [deg]", 1.0, "{:.2f}"),
)


def _run(table: dict):
    spec = config.parse(table, "gusts.toml").sweep
    return sweep.to_dataset(spec, sweep.compute(spec))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("GUST_VS_RAMP.md"))
    args = ap.parse_args()
    gusts = tomllib.loads((ROOT / "sweeps" / "gusts.toml").read_text())
    gusts["axes"]["wind.gust_speed_m_s"] = [0.0]  # vertical gusts only
    amplitudes = gusts["axes"]["wind.gust_vertical_m_s"]
    ramps = {k: v for k, v in gusts.items() if k not in ("axes", "metrics")}
    ramps["wind"] = {k: v for k, v in gusts["wind"].items() if k not in ("kind", "gust")}
    ramps["wind"]["vertical_m_s"] = amplitudes
    g, r = _run(gusts), _run(ramps)
    durations = [float(d) for d in g["gust_duration_s"].values]
    head = ["amplitude [m/s]", "quantity", "ramp (held)"] + [f"gust {d:g} s" for d in durations]
    lines = [
        *study_report.preamble("1-cosine vertical gusts against the paper's ramps", __file__, __doc__),
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for a in amplitudes:
        ramp = r.sel(vertical_m_s=a).squeeze()
        for name, label, scale, fmt in METRICS:
            row = [f"{a:+g}", label, fmt.format(float(ramp[name]) * scale)]
            for d in durations:
                cell = g.sel(gust_vertical_m_s=a, gust_duration_s=d, gust_speed_m_s=0.0).squeeze()
                row.append(fmt.format(float(cell[name]) * scale))
            lines.append("| " + " | ".join(row) + " |")
    return study_report.publish(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())
