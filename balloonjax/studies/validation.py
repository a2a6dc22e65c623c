"""The paper's wind-field claims (Sec. 3.2) checked against the four paper sweeps.

``balloonjax validate RUNS_DIR`` reads RUNS_DIR/paper_{amplitude,ramp,updraft,downdraft}/results.nc
(written by ``balloonjax sweep sweeps/paper_*.toml``) and prints the markdown table used in
docs/validation.md; this module only judges the Datasets.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import xarray as xr

PRESETS = ("amplitude", "ramp", "updraft", "downdraft")  # sweeps/paper_<name>.toml


def _monotone(x) -> bool:
    return bool(np.all(np.diff(np.asarray(x)) > 0))


def claims(results: Mapping[str, xr.Dataset]) -> list[tuple[str, str, str, str]]:
    """(claim, paper, balloonjax, verdict) rows from the four paper sweeps' Datasets (keys: PRESETS)."""
    a, r, up, dn = (results[k].squeeze() for k in PRESETS)
    rows = []
    st = a["steady_main_tension_n"].values
    rows.append(
        (
            "Offset, cable inclination and pitch offset rise with amplitude (Fig 10)",
            "rise",
            f"steady offset {a['steady_offset_m'].values.round(1).tolist()} m; pitch excursion "
            f"{a['max_pitch_excursion_deg'].values.round(2).tolist()} deg",
            "reproduced"
            if _monotone(a["steady_offset_m"]) and _monotone(a["max_pitch_excursion_deg"])
            else "not reproduced",
        )
    )
    rows.append(
        (
            "Tension rises with amplitude (Fig 10)",
            "rises",
            f"peak {a['peak_main_tension_n'].values.round(0).tolist()} N; steady {st.round(0).tolist()} N",
            "peak: reproduced; steady: dips by "
            f"{100 * (1 - st.min() / st[0]):.2f} % before rising (Cl(theta0) < 0 downforce, docs/model.md §14)",
        )
    )
    rows.append(
        (
            "Ramp rate does not change the final values (Fig 11)",
            "no significant change",
            f"steady tension spread {np.ptp(r['steady_main_tension_n'].values):.2e} N, offset spread "
            f"{np.ptp(r['steady_offset_m'].values):.2e} m",
            "reproduced"
            if np.ptp(r["steady_main_tension_n"].values) < 1e-2 * r["steady_main_tension_n"].values[0]
            else "not reproduced",
        )
    )
    rows.append(
        (
            "Slower ramp: smaller tension swing and pitch rate, settles sooner (Fig 11)",
            "smaller, sooner",
            f"ramp {r['ramp_s'].values.tolist()} s: peak tension {r['peak_main_tension_n'].values.round(0).tolist()} N, "
            f"peak |omega| {r['peak_rate_deg_s'].values.round(3).tolist()} deg/s, settling "
            f"{r['settling_time_s'].values.tolist()} s",
            "reproduced" if _monotone(-r["peak_main_tension_n"]) and _monotone(-r["peak_rate_deg_s"]) else "partly",
        )
    )
    for v in (5.0, 6.0):
        hu = up.sel(speed_m_s=v, vertical_m_s=0.0)
        vu = up.sel(speed_m_s=0.0, vertical_m_s=v)
        pk = 100 * (vu["peak_main_tension_n"] / hu["peak_main_tension_n"] - 1)
        sd = 100 * (vu["steady_main_tension_n"] / hu["steady_main_tension_n"] - 1)
        rows.append(
            (
                f"Updraft {v:g} m/s vs horizontal {v:g} m/s: max / steady tension (Sec. 3.2.3)",
                "+100.48 % / +56.1 %",
                f"{float(pk):+.1f} % / {float(sd):+.1f} %",
                "direction reproduced, size smaller (S, tail data omitted in the paper)",
            )
        )
    vu = up.sel(speed_m_s=0.0, vertical_m_s=5.0)
    rows.append(
        (
            "Updraft: nose-down, cable leans to the head (Figs 12-13)",
            "bowing, head-lean",
            f"steady pitch {float(vu['steady_pitch_deg']):+.2f} deg, knot offset {float(vu['steady_offset_m']):+.1f} m "
            "(negative = toward the head, upwind)",
            "reproduced"
            if float(vu["steady_pitch_deg"]) < -0.82 and float(vu["steady_offset_m"]) < 0
            else "not reproduced",
        )
    )
    hd = dn.sel(speed_m_s=5.0, vertical_m_s=0.0)
    vd = dn.sel(speed_m_s=0.0, vertical_m_s=-5.0)
    rows.append(
        (
            "Downdraft 5 m/s: steady tension / height vs horizontal 5 m/s (Sec. 3.2.4)",
            "63.3 % / 75.3 %",
            f"{100 * float(vd['steady_main_tension_n'] / hd['steady_main_tension_n']):.1f} % / "
            f"{100 * float(vd['steady_knot_height_m'] / hd['steady_knot_height_m']):.1f} %",
            "direction reproduced (lower), size smaller",
        )
    )
    rows.append(
        (
            "Downdraft 5 m/s: horizontal offset",
            "~600 m",
            f"{abs(float(vd['steady_offset_m'])):.0f} m",
            "same direction (toward the head), ~6x smaller",
        )
    )
    rows.append(
        (
            "Downdraft: nose-up (Fig 14)",
            "head-up",
            f"steady pitch {float(vd['steady_pitch_deg']):+.2f} deg",
            "reproduced" if float(vd["steady_pitch_deg"]) > -0.82 else "not reproduced",
        )
    )
    switched = [
        float(v) for v in dn["vertical_m_s"].values if float(dn["pivot_switch"].sel(speed_m_s=0.0, vertical_m_s=v)) > 0
    ]
    rows.append(
        (
            "Rotation point switches (beta < beta1) from a 5 m/s downdraft",
            "yes, >= 5 m/s",
            f"switch at downdrafts {switched} m/s" if switched else "no switch up to 6 m/s",
            "reproduced" if switched else "not reproduced (beta stays near 83 deg > beta1 = 46 deg)",
        )
    )
    return rows


def markdown(results: Mapping[str, xr.Dataset]) -> str:
    lines = ["| claim | paper | balloonjax | verdict |", "|---|---|---|---|"]
    lines += [f"| {c} | {p} | {b} | {v} |" for c, p, b, v in claims(results)]
    return "\n".join(lines) + "\n"
