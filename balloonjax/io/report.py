"""Sweep outputs on disk: results.nc, risk_table.csv, summary.md, plots, a copy of the sweep file."""

from __future__ import annotations

import csv
import io as _io
from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import files as io, plots

from balloonjax.studies import risk
from balloonjax.io.config import SweepConfig

MAX_MAPS = 4  # heatmaps per metric when the third axis has several values
MAX_HISTORIES = 8


def write_netcdf(ds: xr.Dataset, path: Path) -> Path:
    """NetCDF (scipy engine, netCDF3 64-bit offset) written atomically."""
    tmp = path.with_name(f".{path.name}.tmp")
    ds.to_netcdf(tmp, engine="scipy", format="NETCDF3_64BIT")
    tmp.replace(path)
    return path


def risk_table_csv(ds: xr.Dataset) -> str:
    cols, rows = risk.table_rows(ds)
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([f"{v:.6g}" if isinstance(v, (float, np.floating)) else v for v in r])
    return buf.getvalue()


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


def _maps(ds: xr.Dataset, out: Path) -> list[Path]:
    dims = list(ds["risk_class"].dims)
    speed = dims[0]
    others = sorted(dims[1:], key=lambda d: -ds.sizes[d])
    ydim, zdim = others
    paths = []
    zvals = ds[zdim].values[:MAX_MAPS]
    for z in zvals:
        sub = ds.sel({zdim: z})
        suffix = f"_{zdim}_{z:g}" if len(ds[zdim]) > 1 else ""
        for var, title, unit in (
            ("peak_main_tension_n", "peak main-node tension", "N"),
            ("peak_abs_offset_m", "peak |horizontal offset|", "m"),
            ("steady_main_tension_n", "steady main-node tension", "N"),
        ):
            paths.append(
                plots.heatmap(
                    sub[var].transpose(ydim, speed).values,
                    ds[speed].values,
                    ds[ydim].values,
                    xlabel=speed,
                    ylabel=ydim,
                    title=f"{title} ({zdim}={z:g})",
                    cbar=unit,
                    path=out / f"map_{var}{suffix}.png",
                )
            )
        paths.append(
            plots.heatmap(
                sub["risk_class"].transpose(ydim, speed).values,
                ds[speed].values,
                ds[ydim].values,
                xlabel=speed,
                ylabel=ydim,
                title=f"risk class ({zdim}={z:g})",
                cbar="",
                path=out / f"map_risk{suffix}.png",
                categorical=risk.CLASSES,
            )
        )
    return paths


def summary_markdown(cfg: SweepConfig, ds: xr.Dataset) -> str:
    n = cfg.n_scenarios
    counts = {c: int((ds["risk_class"] == i).sum()) for i, c in enumerate(risk.CLASSES)}
    status = {s: int((ds["status"] == i).sum()) for i, s in enumerate(("ok", "nan", "diverged"))}
    lim = cfg.risk
    lines = [
        f"# Sweep summary: `{cfg.source}`",
        "",
        f"- system: **{cfg.system}**, {cfg.params.cable.n_segments} cable segments, dt = {cfg.dt_s:g} s, "
        f"duration {cfg.duration_s:g} s, wind ramp starts at {cfg.start_s:g} s",
        f"- grid: {' x '.join(f'{a.name} ({len(a.values)})' for a in cfg.axes)} = {n} scenarios",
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
        "| scenario | class | driver | peak tension [N] | steady tension [N] | peak offset [m] | min knot height [m] | pitch exc. [deg] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    flat = ds.stack(scenario=list(ds["risk_class"].dims))
    order = np.argsort(-np.nan_to_num(flat["peak_main_tension_n"].values, nan=np.inf))[:8]
    for i in order:
        sel = {d: float(flat[d].values[i]) for d in ds["risk_class"].dims}
        c = int(flat["risk_class"].values[i])
        drv = risk.LIMITS[int(flat["driving_limit"].values[i])] if c != 3 else "-"
        lines.append(
            f"| {_label(ds, sel)} | {risk.CLASSES[c]} | {drv} | {flat['peak_main_tension_n'].values[i]:.0f} | "
            f"{flat['steady_main_tension_n'].values[i]:.0f} | {flat['peak_abs_offset_m'].values[i]:.1f} | "
            f"{flat['min_knot_height_m'].values[i]:.1f} | {flat['max_pitch_excursion_deg'].values[i]:.2f} |"
        )
    dims = list(ds["risk_class"].dims)
    lines += [
        "",
        "## Safe envelope",
        "",
        f"Largest {dims[0]} such that it and every smaller value are safe:",
        "",
        f"| {dims[1]} | {dims[2]} | largest safe {dims[0]} |",
        "|---|---|---|",
    ]
    for r, v, best in risk.safe_envelope(ds):
        lines.append(f"| {r:g} | {v:g} | {'none' if best is None else f'{best:g}'} |")
    bad = flat.where(flat["status"] != 0, drop=True)
    if bad.sizes.get("scenario", 0):
        lines += ["", "## Scenarios flagged (not status ok)", ""]
        for i in range(min(20, bad.sizes["scenario"])):
            sel = {d: float(bad[d].values[i]) for d in dims}
            st = ("ok", "nan", "diverged")[int(bad["status"].values[i])]
            lines.append(f"- {_label(ds, sel)}: {st} from t = {bad['first_bad_time_s'].values[i]:.2f} s")
    lines.append("")
    return "\n".join(lines)


def write_all(cfg: SweepConfig, ds: xr.Dataset, out: Path) -> list[Path]:
    """Write every output of a sweep into ``out``; returns the paths."""
    out = io.ensure_dir(out)
    paths = [
        write_netcdf(ds, out / "results.nc"),
        io.atomic_write_text(out / "risk_table.csv", risk_table_csv(ds)),
        io.atomic_write_text(out / "summary.md", summary_markdown(cfg, ds)),
    ]
    if cfg.text:
        paths.append(io.atomic_write_text(out / "sweep.toml", cfg.text))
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
        profiles.append((_label(ds, s), np.stack([sub["final_node_x_m"].values, sub["final_node_y_m"].values], -1)))
    paths.append(plots.cable_profiles(profiles, out / "cable_profiles.png", title="final cable shapes"))
    return paths
