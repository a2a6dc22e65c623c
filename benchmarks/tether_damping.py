"""Tether damping: the numerical high-mode law against Kelvin-Voigt, by mode and by verdict.

    python benchmarks/tether_damping.py [--out benchmarks/TETHER_DAMPING.md]

The full system (Table 4), windless: the damping ratio of the bounce mode (the hull on the tether's
spring) and of the first cable axial mode from the stability module's eigenvalues, and the step
check's RK4 limit, at n = 10, 20, 40, for the numerical law (zeta_h = 0.1 on the highest mode, the
default) and Kelvin-Voigt retardation times of 0.5, 2 and 5 ms. Then the gust of sweeps/gusts.toml
that rings the tether: 5 m/s, a +2 m/s 1-cosine vertical gust of 4 s at 90 s, n = 10 and 20, dt 2.5 ms,
180 s: the peak main-node tension and the tension's ring (its range over the last 60 s) per law.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import numpy as np
import study_report  # benchmarks/ is on the path of a script run from it

import balloonjax as bj
from balloonjax.solve import simulate as sm
from balloonjax.studies import stability

LAWS = {  # name: cable overrides
    "numerical, zeta_h = 0.1 (default)": {},
    "Kelvin-Voigt, tau = 0.5 ms": {"retardation_time_s": 0.5e-3, "high_mode_damping_ratio": 0.0},
    "Kelvin-Voigt, tau = 2 ms": {"retardation_time_s": 2e-3, "high_mode_damping_ratio": 0.0},
    "Kelvin-Voigt, tau = 5 ms": {"retardation_time_s": 5e-3, "high_mode_damping_ratio": 0.0},
}
SEGMENTS = (10, 20, 40)
GUST = bj.WindParams(
    speed_m_s=5.0,
    start_s=10.0,
    ramp_s=10.0,
    gust="1-cosine",
    gust_vertical_m_s=2.0,
    gust_start_s=90.0,
    gust_duration_s=4.0,
)
GUST_SEGMENTS = (10, 20)
RING_WINDOW_S = 60.0


def axial_damping(p) -> tuple[float, float]:
    """Damping ratios of the bounce and the first cable axial mode: the two slowest modes whose
    eigenvector is mostly the cable's axial or the hull's translation motion."""
    lin = {k: np.asarray(v) for k, v in jax.jit(stability.linearise, static_argnums=1)(p, ()).items()}
    lam, vec = np.linalg.eig(lin["jacobian"])
    share, _ = stability.shares(lin, stability.state_layout(p), vec)
    axial = share[:, stability.SHARES.index("cable_axial")] + share[:, stability.SHARES.index("balloon_translation")]
    pick = (np.imag(lam) > 1e-9) & (axial > 0.5) & (np.abs(lam) > 0.5)  # 0.5 rad/s: above the pendulum
    lam = lam[pick][np.argsort(np.abs(lam[pick]))]
    zeta = -np.real(lam) / np.abs(lam)
    return float(zeta[0]), float(zeta[1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("TETHER_DAMPING.md"))
    args = ap.parse_args()
    lines = [
        *study_report.preamble("Tether damping: numerical law against Kelvin-Voigt", __file__, __doc__),
        "| law | n | bounce zeta | first axial zeta | RK4 limit [ms] |",
        "|---|---|---|---|---|",
    ]
    for name, cab in LAWS.items():
        for n in SEGMENTS:
            p = bj.full_system(n, cable=cab)
            zb, za = axial_damping(p)
            lines.append(f"| {name} | {n} | {zb:.4g} | {za:.4g} | {sm.max_stable_dt_s(p.cable) * 1e3:.3g} |")
            print(lines[-1], flush=True)
    lines += [
        "",
        "| law | n | peak main tension [kN] | ring: range over the last 60 s [kN] |",
        "|---|---|---|---|",
    ]
    cfg = sm.SimConfig(dt_s=2.5e-3, duration_s=180.0, output_dt_s=0.05)
    for name, cab in LAWS.items():
        for n in GUST_SEGMENTS:
            h = sm.run(bj.full_system(n, cable=cab).replace(wind=GUST), cfg)
            late = h["time_s"] >= cfg.duration_s - RING_WINDOW_S
            ring = np.ptp(h["main_tension_n"][late])
            lines.append(f"| {name} | {n} | {h['summary_max_main_tension_n'] / 1e3:.2f} | {ring / 1e3:.2f} |")
            print(lines[-1], flush=True)
    return study_report.publish(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())
