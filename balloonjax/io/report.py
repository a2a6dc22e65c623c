"""Reports of a study: every file a sweep or a sensitivity run leaves in its output directory
(result files, summary.md, plots, a copy of the sweep file). Reads Datasets; computes nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import plots, results
from balloonjax.io.config import SweepConfig
from balloonjax.io.files import atomic_write_text, ensure_dir
from balloonjax.solve.simulate import Status
from balloonjax.studies import risk, sensitivity

MAX_MAPS = 4  # heatmaps per metric when the third axis has several values
MAX_HISTORIES = 8


def _label(ds, sel: dict) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in sel.items())


def _scenario_sels(ds: xr.Dataset, cfg: SweepConfig) -> list[dict]:
    dims = list(ds["risk_class"].dims)
    if cfg.history_scenarios:
        sels = []
        for h in cfg.history_scenarios:
            sels.append({d: float(ds[d].sel({d: v}, method="nearest")) for d, v in zip(dims, h, strict=True)})
        return sels
    # default: spread along the longest axis, the others at their first value
    longest = max(dims, key=lambda d: ds.sizes[d])
    vals = ds[longest].values
    pick = np.unique(np.linspace(0, len(vals) - 1, min(MAX_HISTORIES, len(vals))).round().astype(int))
    base = {d: float(ds[d].values[0]) for d in dims}
    return [{**base, longest: float(vals[i])} for i in pick]


def _history(ds: xr.Dataset, sel: dict) -> dict[str, np.ndarray]:
    s = ds.sel(sel)
    h = {k.removeprefix("history_"): s[k].values for k in ds.data_vars if k.startswith("history_")}
    h["time_s"] = ds["time_s"].values
    return h


def _map_layout(ds: xr.Dataset) -> tuple[str, str | None, list[dict]]:
    """Heatmap axes: x the envelope axis, y the longest other axis (None for a 1-D grid), one map per
    combination of the remaining axes (at most MAX_MAPS)."""
    x = risk.envelope_dim(ds)
    others = sorted((d for d in ds["risk_class"].dims if d != x), key=lambda d: -ds.sizes[d])
    y = others[0] if others else None
    rest = others[1:]
    combos = [
        {d: float(ds[d].values[i]) for d, i in zip(rest, idx, strict=True)}
        for idx in np.ndindex(*[ds.sizes[d] for d in rest])
    ]
    return x, y, combos[:MAX_MAPS]


def _maps(ds: xr.Dataset, out: Path) -> list[Path]:
    x, y, combos = _map_layout(ds)
    paths = []
    for sel in combos:
        sub = ds.sel(sel)
        varying = {d: v for d, v in sel.items() if ds.sizes[d] > 1}
        suffix = "".join(f"_{d}_{v:g}" for d, v in varying.items())
        where = f" ({_label(ds, sel)})" if sel else ""

        def grid_of(var, sub=sub):
            v = sub[var]
            return v.transpose(y, x).values if y is not None else v.values[None, :]

        yvals = ds[y].values if y is not None else np.zeros(1)
        common = dict(xlabel=x, ylabel=y or "", x=ds[x].values, y=yvals)
        for var, title, unit in (
            ("peak_main_tension_n", "peak main-node tension", "N"),
            ("peak_abs_offset_m", "peak |horizontal offset|", "m"),
            ("steady_main_tension_n", "steady main-node tension", "N"),
        ):
            paths.append(
                plots.heatmap(
                    grid_of(var), title=f"{title}{where}", cbar=unit, path=out / f"map_{var}{suffix}.png", **common
                )
            )
        paths.append(
            plots.heatmap(
                grid_of("risk_class"),
                title=f"risk class{where}",
                cbar="",
                path=out / f"map_risk{suffix}.png",
                categorical=risk.CLASSES,
                **common,
            )
        )
    return paths


def summary_markdown(cfg: SweepConfig, ds: xr.Dataset) -> str:
    spec, lim = cfg.sweep, cfg.risk
    counts = {c: int((ds["risk_class"] == i).sum()) for i, c in enumerate(risk.CLASSES)}
    status = {s.label: int((ds["status"] == s).sum()) for s in Status}
    w = spec.params.wind
    lines = [
        f"# Sweep summary: `{cfg.source}`",
        "",
        f"- system: **{spec.system}**, {spec.params.cable.n_segments} cable segments, dt = {spec.sim.dt_s:g} s, "
        f"duration {spec.sim.duration_s:g} s, wind ramp starts at {w.start_s:g} s",
        f"- grid: {' x '.join(f'{a.dim} ({len(a.values)})' for a in spec.axes)} = {spec.n_scenarios} scenarios",
        f"- config hash `{ds.attrs['config_hash']}`; wall time {ds.attrs.get('wall_time_s', float('nan')):.1f} s",
        f"- status: {status}",
        f"- risk classes: {counts}",
        "",
        "## Thresholds",
        "",
        f"- allowed tension {lim.allowed_tension_n:.0f} N (breaking load {lim.breaking_load_n:g} N / safety factor "
        f"{lim.safety_factor:g})",
        f"- knot clearance >= {lim.min_clearance_m:g} m; |horizontal offset| <= {lim.max_offset_m:g} m; "
        f"pitch excursion <= {lim.max_pitch_excursion_deg:g} deg",
        f"- caution above {lim.caution_fraction:.0%} of any limit; unknown = status not ok (never safe)",
        "",
        "## Worst cases",
        "",
        "Largest utilisation first (u = demand / limit for each limit; margin = 1 - u; a ground contact or",
        "a run that is not ok comes first):",
        "",
        "| scenario | class | driver | utilisation | peak tension [N] | steady tension [N] | peak offset [m] | min knot height [m] | pitch exc. [deg] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    dims = list(ds["risk_class"].dims)
    flat = ds.stack(scenario=dims)
    worst = risk.severity(flat)
    order = np.argsort(-worst, kind="stable")[:8]
    for i in order:
        sel = {d: float(flat[d].values[i]) for d in dims}
        c = int(flat["risk_class"].values[i])
        drv = risk.LIMITS[int(flat["driving_limit"].values[i])] if c != risk.UNKNOWN else "-"
        u = "-" if np.isinf(worst[i]) else f"{worst[i]:.2f}"
        lines.append(
            f"| {_label(ds, sel)} | {risk.CLASSES[c]} | {drv} | {u} | {flat['peak_main_tension_n'].values[i]:.0f} | "
            f"{flat['steady_main_tension_n'].values[i]:.0f} | {flat['peak_abs_offset_m'].values[i]:.1f} | "
            f"{flat['min_knot_height_m'].values[i]:.1f} | {flat['max_pitch_excursion_deg'].values[i]:.2f} |"
        )
    along = risk.envelope_dim(ds)
    others = [d for d in dims if d != along]
    lines += [
        "",
        "## Safe envelope",
        "",
        f"Largest {along} such that it and every smaller value are safe:",
        "",
        "| " + " | ".join(others + [f"largest safe {along}"]) + " |",
        "|" + "---|" * (len(others) + 1),
    ]
    for sel, best in risk.safe_envelope(ds):
        lines.append(
            "| " + " | ".join([f"{sel[d]:g}" for d in others] + ["none" if best is None else f"{best:g}"]) + " |"
        )
    bad = flat.where(flat["status"] != Status.OK, drop=True)
    if bad.sizes.get("scenario", 0):
        lines += ["", "## Scenarios flagged (not status ok)", ""]
        for i in range(min(20, bad.sizes["scenario"])):
            sel = {d: float(bad[d].values[i]) for d in dims}
            st = Status(int(bad["status"].values[i])).label
            lines.append(f"- {_label(ds, sel)}: {st} from t = {bad['first_bad_time_s'].values[i]:.2f} s")
    lines.append("")
    return "\n".join(lines)


def write_sweep(cfg: SweepConfig, ds: xr.Dataset, out: Path) -> list[Path]:
    """Write every output of a sweep into ``out``; returns the paths."""
    out = ensure_dir(out)
    paths = [
        results.write_netcdf(ds, out / "results.nc"),
        atomic_write_text(out / "risk_table.csv", results.risk_table_csv(ds)),
        atomic_write_text(out / "summary.md", summary_markdown(cfg, ds)),
    ]
    if cfg.text:
        paths.append(atomic_write_text(out / "sweep.toml", cfg.text))
    paths += _maps(ds, out)
    sels = _scenario_sels(ds, cfg)
    paths.append(
        plots.time_histories(
            [(_label(ds, s), _history(ds, s)) for s in sels],
            out / "histories.png",
            title=f"{cfg.source}: selected scenarios",
        )
    )
    profiles = []
    for s in sels:
        sub = ds.sel(s)
        profiles.append(
            (_label(ds, s), np.stack([sub["final_node_x_downwind_m"].values, sub["final_node_y_m"].values], -1))
        )
    paths.append(plots.cable_profiles(profiles, out / "cable_profiles.png", title="final cable shapes"))
    return paths


def write_sensitivity(cfg: SweepConfig, ds: xr.Dataset, out: Path) -> list[Path]:
    """sensitivity.nc, sensitivity.csv, tornado plots at the chosen speeds (the vertical wind nearest 0,
    other axes at their first value) and the elasticities against wind speed."""
    out = ensure_dir(out)
    paths = [
        results.write_netcdf(ds, out / "sensitivity.nc"),
        atomic_write_text(out / "sensitivity.csv", results.sensitivity_csv(ds, sensitivity.OUTPUTS)),
    ]
    rest = {d: ds[d].values[0] for d in ds["residual"].dims if d not in ("speed_m_s", "vertical_m_s")}
    if "vertical_m_s" in ds.dims:
        rest["vertical_m_s"] = ds["vertical_m_s"].values[np.argmin(np.abs(ds["vertical_m_s"].values))]
    where = "".join(f", {d} {float(v):g}" for d, v in rest.items())
    e = ds["elasticity_main_tension_n"].sel(rest)
    names = list(ds["parameter"].values)
    for u in cfg.sensitivity.tornado_speeds_m_s:
        paths.append(
            plots.bars(
                names,
                e.sel(speed_m_s=u).values,
                out / f"tornado_main_tension_{u:g}ms.png",
                xlabel="elasticity d ln T / d ln c",
                title=f"steady main-node tension, wind {u:g} m/s{where}",
            )
        )
    curves = e.transpose("speed_m_s", "parameter").values
    top = np.argsort(-np.max(np.abs(curves), axis=0))[:8]
    paths.append(
        plots.curves(
            ds["speed_m_s"].values,
            {str(names[j]): curves[:, j] for j in top},
            out / "elasticity_vs_wind.png",
            xlabel="wind speed [m/s]",
            ylabel="d ln T / d ln c",
            title="steady main-node tension elasticities (8 largest)",
        )
    )
    return paths
