"""summary.md's mechanism section: each verdict's mechanism, the modes at each steady wind, the forcing
(docs/model.md §20)."""

from __future__ import annotations

import numpy as np
import xarray as xr

from balloonjax.io.config import SweepConfig
from balloonjax.model import turbulence, wind
from balloonjax.studies import mechanism, risk, sweep


def mechanism_text(flat: xr.Dataset, i: int) -> str:
    """A scenario's mechanism in words (:func:`mechanism.describe`; "-" when there is none)."""
    if "mechanism" not in flat:
        return "-"
    text = mechanism.describe(
        risk.LIMITS[int(flat["driving_limit"].values[i])],
        int(flat["mechanism"].values[i]),
        float(flat["response_period_s"].values[i]),
        int(flat["mode_kind"].values[i]),
        float(flat["mode_period_s"].values[i]),
        float(flat["mode_damping_ratio"].values[i]),
    )
    return text or "-"


MODE_ROWS = 12  # steady points listed in the mechanism section (the modes of all: results.nc)


def mechanism_lines(cfg: SweepConfig, ds: xr.Dataset, flat: xr.Dataset) -> list[str]:
    """## Mechanism: what drives the caution and unsafe verdicts, the linear modes they are matched to,
    the turbulence's sigmas and the gusts' durations against the modes' periods (docs/model.md §20)."""
    if "mechanism" not in ds:
        return ["", "## Mechanism", "", "Not attributed ([mechanism] enabled = false)."]
    mech, kind = flat["mechanism"].values, flat["mode_kind"].values
    judged = mech != mechanism.NONE
    lines = [
        "",
        "## Mechanism",
        "",
        f"What drives each caution or unsafe verdict (docs/model.md §20): the strongest spectral line of the driving "
        f"quantity within +-{ds.attrs['mechanism_window_s']:g} s of its extreme, matched to the linear modes at the "
        f"scenario's steady wind (within {ds.attrs['mechanism_match_tolerance']:.0%} in frequency: a resonance); "
        f"quasi-static when that line's amplitude is below {ds.attrs['mechanism_quasi_static_fraction']:.0%} of the "
        "extreme's excursion. Per scenario in risk_table.csv (mechanism, response_period_s, mode_kind, ...).",
        "",
    ]
    if not judged.any():
        return lines + ["No caution or unsafe scenario: nothing to attribute."]
    pairs: dict[str, int] = {}
    for m, k in zip(mech[judged], kind[judged], strict=True):
        name = mechanism.label(int(m), int(k))
        pairs[name] = pairs.get(name, 0) + 1
    total = int(judged.sum())
    lines.append(
        f"Of {total} caution or unsafe scenarios: "
        + "; ".join(f"{name} {c} ({c / total:.0%})" for name, c in sorted(pairs.items(), key=lambda x: -x[1]))
        + "."
    )
    if "linear_mode_period_s" in ds:
        lines += _mode_table(ds)
    lines += _forcing_lines(cfg, ds)
    return lines


def _mode_table(ds: xr.Dataset) -> list[str]:
    """The fundamental of each mode kind, period and damping ratio, at the steady points (at most MODE_ROWS)."""
    per, zeta = ds["linear_mode_period_s"], ds["linear_mode_damping_ratio"]
    point_dims = [d for d in per.dims if d != "mode_kind_name"]
    kinds = list(ds["mode_kind_name"].values)
    lines = [
        "",
        "Linear modes at the steady winds (period [s], damping ratio; the longest of each kind):",
        "",
        "| " + " | ".join(point_dims + [k.replace("_", " ") for k in kinds]) + " |",
        "|" + "---|" * (len(point_dims) + len(kinds)),
    ]
    points = list(np.ndindex(*[per.sizes[d] for d in point_dims]))
    for idx in points[:MODE_ROWS]:
        sel = {d: i for d, i in zip(point_dims, idx, strict=True)}
        p, z = per.isel(sel).values, zeta.isel(sel).values
        cells = [f"{float(ds[d].values[i]):g}" for d, i in sel.items()]
        cells += ["-" if not np.isfinite(a) else f"{a:.3g} ({b:.2g})" for a, b in zip(p, z, strict=True)]
        lines.append("| " + " | ".join(cells) + " |")
    if len(points) > MODE_ROWS:
        lines.append(f"| ... {len(points) - MODE_ROWS} more in results.nc (linear_mode_period_s) |")
    return lines


def _forcing_lines(cfg: SweepConfig, ds: xr.Dataset) -> list[str]:
    """The turbulence's sigma_u and sigma_w as run, and each gust duration against the modes' periods."""
    spec = cfg.sweep
    w = spec.params.wind
    out = []
    rows = sweep.grid(spec)
    params = sweep.scenario_params(spec, [rows[:, k] for k in range(rows.shape[1])])  # every scenario at once
    if w.turbulence != "none":
        su, sw = (np.broadcast_to(np.asarray(x, dtype=float), (len(rows),)) for x in turbulence.sigmas_m_s(params.wind))
        out.append(
            f"- turbulence as run: sigma_u {su.min():.3g}-{su.max():.3g} m/s, sigma_w {sw.min():.3g}-{sw.max():.3g} m/s "
            "(per condition: sigma_u = turbulence_intensity x speed, docs/model.md §15)"
        )
    if w.gust != "none" and "linear_mode_period_s" in ds:
        dur = np.unique(np.asarray(wind.gust_duration_s(params.wind), dtype=float))
        per = ds["linear_mode_period_s"]
        fund = {k: float(per.sel(mode_kind_name=k).mean()) for k in ("bounce", "pitch", "pendulum")}
        modes = ", ".join(f"{k} {v:.3g} s" for k, v in fund.items() if np.isfinite(v))
        ratios = ", ".join(f"{d / fund['bounce']:.2g}" for d in dur) if np.isfinite(fund["bounce"]) else "-"
        out.append(
            f"- gust durations {', '.join(f'{d:g}' for d in dur)} s against the modes' periods ({modes}; mean over "
            f"the steady winds); duration / bounce period {ratios}: a 1-cosine gust's spectrum lies below about "
            "1.5 / duration, so a mode rings when the ratio is near 1 or below and follows quasi-statically when it is "
            "well above 2"
        )
    return [""] + out if out else []
