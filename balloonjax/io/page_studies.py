"""The other studies' parts of report.html (docs/model.md §23), each from the file its command writes:
stability (modes.nc: root locus and damping against wind, mode labels on hover, growing modes
marked), sensitivity (sensitivity.nc: tornado and elasticities against wind, any output chosen),
calibration (calibration.json and residuals.csv: targets before and after with their sd, parameters
with intervals, correlations) and the site climate (climate.nc: operability, return levels, the
environmental contour, fatigue). Names and units as in those files."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import xarray as xr

from balloonjax.io import html
from balloonjax.studies import sensitivity, stability

Z95 = 1.959963984540054  # two-sided 95 % normal quantile: a fitted parameter's interval is +- Z95 std_error


def _versions(attrs) -> str:
    return ", ".join(f"{k} {v}" for k, v in json.loads(attrs.get("versions", "{}")).items())


def _other_axes(ds: xr.Dataset, dims, keep=("speed_m_s",)) -> list[dict]:
    """Every combination of the grid axes other than ``keep``, as isel dicts."""
    others = [d for d in dims if d not in keep]
    return [dict(zip(others, idx, strict=True)) for idx in np.ndindex(*[ds.sizes[d] for d in others])]


def _where(ds: xr.Dataset, sel: dict) -> str:
    return ", ".join(f"{d}={float(ds[d].values[i]):g}" for d, i in sel.items()) or "all"


def stability_section(ds: xr.Dataset) -> html.Section:
    """Root locus (every mode at every point; hover: label, wind, frequency, damping) with the growing
    modes marked, and the damping ratio of each mode against wind speed (a menu for the other axes)."""
    dims = list(ds["converged"].dims)
    kinds = np.array([*stability.SHARES, "?"])
    lab = kinds[np.where(ds["label"].values >= 0, ds["label"].values, -1)]
    grid = {
        d: np.broadcast_to(ds[d].values.reshape([-1 if e == d else 1 for e in ds["label"].dims]), ds["label"].shape)
        for d in dims
    }
    text = np.full(ds["label"].shape, "", dtype=object)
    for idx in np.ndindex(*ds["label"].shape):
        where = ", ".join(f"{d}={float(grid[d][idx]):g}" for d in dims)
        text[idx] = f"mode {ds['mode'].values[idx[-1]]} {lab[idx]}<br>{where}"
    re_, im = ds["eigenvalue_real"].values, ds["eigenvalue_imag"].values
    growing = ds["growing"].values.astype(bool)
    custom = np.stack([ds["frequency_hz"].values, ds["damping_ratio"].values, ds["period_s"].values], -1)
    template = (
        "%{text}<br>eigenvalue_real %{x:.6g} 1/s<br>eigenvalue_imag %{y:.6g} rad/s<br>frequency_hz "
        "%{customdata[0]:.6g}<br>damping_ratio %{customdata[1]:.6g}<br>period_s %{customdata[2]:.6g}<extra></extra>"
    )
    locus = go.Figure()
    for name, mask, marker in (
        (
            "modes",
            ~growing,
            {
                "size": 6,
                "color": grid["speed_m_s"][~growing].ravel().tolist(),
                "colorscale": "Viridis",
                "colorbar": {"title": {"text": "speed_m_s"}},
            },
        ),
        ("growing (eigenvalue_real > 0)", growing, {"size": 11, "color": "#c62828", "symbol": "x"}),
    ):
        locus.add_trace(
            go.Scatter(
                x=re_[mask].tolist(),
                y=im[mask].tolist(),
                mode="markers",
                name=name,
                marker=marker,
                text=text[mask].tolist(),
                customdata=custom[mask].tolist(),
                hovertemplate=template,
            )
        )
    zmin = float(ds.attrs.get("zeta_min", 0.0))
    locus.update_layout(
        title={"text": f"root locus ({int(growing.sum())} growing of {growing.size} mode-points)", "x": 0.5},
        xaxis={"title": {"text": "eigenvalue_real [1/s]"}},
        yaxis={"title": {"text": "eigenvalue_imag [rad/s]"}},
        height=520,
    )
    combos = _other_axes(ds, dims)
    n_show = min(ds.sizes["mode"], 8)
    damping = go.Figure()
    for sel in combos:
        view = ds.isel(sel)
        for j in range(n_show):
            m = view.isel(mode=j)
            kind = [kinds[int(c)] for c in np.atleast_1d(m["label"].values)]
            damping.add_trace(
                go.Scatter(
                    x=view["speed_m_s"].values.tolist(),
                    y=np.atleast_1d(m["damping_ratio"].values).tolist(),
                    mode="lines+markers",
                    name=f"mode {j} {kind[0]}",
                    visible=sel == combos[0],
                    text=kind,
                    hovertemplate=f"mode {j} %{{text}}<br>speed_m_s %{{x:g}}<br>damping_ratio %{{y:.6g}}"
                    "<extra></extra>",
                )
            )
    damping.add_hline(y=zmin, line={"dash": "dash", "color": "#c62828"}, annotation_text=f"zeta_min {zmin:g}")
    damping.update_layout(
        title={"text": f"damping_ratio of the {n_show} slowest modes", "x": 0.5},
        xaxis={"title": {"text": "speed_m_s"}},
        yaxis={"title": {"text": "damping_ratio [1]"}},
        updatemenus=html.menu([_where(ds, s) for s in combos], n_show),
        height=480,
    )
    least = [
        [
            *(float(ds[d].values[i]) for d, i in zip(dims, idx, strict=True)),
            float(ds["least_damped_zeta"].values[idx]),
            int(ds["least_damped_mode"].values[idx]),
            bool(ds["any_growing"].values[idx]),
            bool(ds["converged"].values[idx]),
        ]
        for idx in np.ndindex(*ds["converged"].shape)
    ]
    blocks = (
        html.key_values(
            [("sweep file", ds.attrs.get("sweep_file", "")), ("zeta_min", zmin), ("versions", _versions(ds.attrs))]
        ),
        html.figure(locus, "bj-root-locus"),
        html.figure(damping, "bj-damping"),
        html.heading("least-damped mode at each point (modes.nc)"),
        html.table(
            [*dims, "least_damped_zeta", "least_damped_mode", "any_growing", "converged"],
            least,
            sortable=True,
            table_id="bj-least-damped",
        ),
    )
    return html.Section("stability", blocks)


def sensitivity_section(ds: xr.Dataset) -> html.Section:
    """A tornado of elasticities per parameter (one bar series per speed) and the elasticities against
    wind speed, both with a menu choosing the output; other axes at the vertical wind nearest 0."""
    rest = {d: 0 for d in ds["residual"].dims if d not in ("speed_m_s", "vertical_m_s")}
    if "vertical_m_s" in ds.dims:
        rest["vertical_m_s"] = int(np.argmin(np.abs(ds["vertical_m_s"].values)))
    view = ds.isel(rest)
    names = [str(p) for p in ds["parameter"].values]
    outputs = [sensitivity.elasticity_name(o) for o in sensitivity.OUTPUTS if sensitivity.elasticity_name(o) in ds]
    speeds = view["speed_m_s"].values
    tornado, curves = go.Figure(), go.Figure()
    for k, out in enumerate(outputs):
        e = view[out].transpose("speed_m_s", "parameter").values
        for i, u in enumerate(speeds):
            tornado.add_trace(
                go.Bar(
                    y=names,
                    x=e[i].tolist(),
                    orientation="h",
                    name=f"speed_m_s={u:g}",
                    visible=k == 0,
                    hovertemplate=f"{out}<br>%{{y}} at speed_m_s={u:g}: %{{x:.6g}}<extra></extra>",
                )
            )
        for j, n in enumerate(names):
            curves.add_trace(
                go.Scatter(
                    x=speeds.tolist(),
                    y=e[:, j].tolist(),
                    mode="lines+markers",
                    name=n,
                    visible=k == 0,
                    hovertemplate=f"{out}<br>{n}<br>speed_m_s %{{x:g}}: %{{y:.6g}}<extra></extra>",
                )
            )
    where = _where(ds, rest)
    tornado.update_layout(
        barmode="group",
        title={"text": f"elasticity d ln y / d ln c ({where})", "x": 0.5},
        updatemenus=html.menu(outputs, len(speeds)),
        height=160 + 24 * len(names) * len(speeds),
        xaxis={"title": {"text": "elasticity [1]"}},
    )
    curves.update_layout(
        title={"text": f"elasticities against wind speed ({where})", "x": 0.5},
        updatemenus=html.menu(outputs, len(names)),
        xaxis={"title": {"text": "speed_m_s"}},
        yaxis={"title": {"text": "elasticity [1]"}},
        height=460,
    )
    steady = [k for k in ds.data_vars if k.startswith("steady_")]
    dims = list(ds["residual"].dims)
    rows = [
        [
            *(float(ds[d].values[i]) for d, i in zip(dims, idx, strict=True)),
            *(float(ds[k].values[idx]) for k in steady),
            bool(ds["gradient_finite"].values[idx]),
        ]
        for idx in np.ndindex(*ds["residual"].shape)
    ]
    blocks = (
        html.key_values(
            [
                ("sweep file", ds.attrs.get("sweep_file", "")),
                (
                    "parameters",
                    ", ".join(f"{n} = {float(v):g}" for n, v in zip(names, ds["parameter_value"].values, strict=True)),
                ),
                ("versions", _versions(ds.attrs)),
            ]
        ),
        html.paragraph(
            "choose the output with the menu above each figure (sensitivity.nc's elasticity_* variables)", note=True
        ),
        html.figure(tornado, "bj-tornado"),
        html.figure(curves, "bj-elasticity"),
        html.heading("steady outputs (sensitivity.nc)"),
        html.table([*dims, *steady, "gradient_finite"], rows, sortable=True, table_id="bj-steady"),
    )
    return html.Section("sensitivity", blocks)


def calibration_section(fit: dict, residuals: pd.DataFrame) -> html.Section:
    """Targets before and after as normalised residuals (model - value) / sd with the +-1 sd band, the
    fitted parameters relative to their nominal with 95 % intervals, and the correlations."""
    r = residuals
    targets = go.Figure()
    for name in ("before", "after"):
        targets.add_trace(
            go.Scatter(
                x=r["target"].tolist(),
                y=((r[name] - r["value"]) / r["sd"]).tolist(),
                mode="markers",
                name=name,
                marker={"size": 10},
                customdata=np.stack([r["value"], r["sd"], r[name]], -1).tolist(),
                hovertemplate="%{x}<br>value %{customdata[0]:.6g} (sd %{customdata[1]:.6g})<br>"
                f"{name} %{{customdata[2]:.6g}}<br>(model - value) / sd %{{y:.4g}}<extra></extra>",
            )
        )
    targets.add_trace(
        go.Scatter(
            x=r["target"].tolist(),
            y=[0.0] * len(r),
            mode="markers",
            name="value ± sd",
            marker={"symbol": "line-ew-open", "size": 16, "color": "#222"},
            error_y={"type": "constant", "value": 1.0},
            customdata=np.stack([r["value"], r["sd"]], -1).tolist(),
            hovertemplate="%{x}<br>value %{customdata[0]:.6g} ± sd %{customdata[1]:.6g}<extra></extra>",
        )
    )
    targets.add_hrect(y0=-1.0, y1=1.0, fillcolor="#2e7d32", opacity=0.12, line_width=0)
    targets.update_layout(
        title={"text": f"targets: cost {fit['cost_before']:.6g} before, {fit['cost_after']:.6g} after", "x": 0.5},
        yaxis={"title": {"text": "(model - value) / sd"}},
        height=440,
    )
    p = fit["parameters"]
    rel = [q["fitted"] / q["nominal"] if q["nominal"] else q["fitted"] for q in p]
    err = [Z95 * (q["std_error"] or np.nan) / (abs(q["nominal"]) or 1.0) for q in p]
    params = go.Figure(
        go.Scatter(
            x=[q["path"] for q in p],
            y=rel,
            mode="markers",
            marker={"size": 10},
            name="fitted / nominal",
            error_y={"type": "data", "array": [e if np.isfinite(e) else 0.0 for e in err]},
            customdata=[[q["fitted"], q["std_error"], q["nominal"]] for q in p],
            hovertemplate="%{x}<br>fitted %{customdata[0]:.6g}, std_error %{customdata[1]:.3g}<br>nominal "
            "%{customdata[2]:.6g}<extra></extra>",
        )
    )
    params.add_hline(y=1.0, line={"dash": "dot", "color": "#555"})
    params.update_layout(title={"text": "fitted parameters / nominal (bars: 95 % interval)", "x": 0.5}, height=420)
    names = [q["path"] for q in p]
    corr = go.Figure(
        go.Heatmap(
            z=fit["correlation"],
            x=names,
            y=names,
            zmin=-1.0,
            zmax=1.0,
            colorscale="RdBu",
            hovertemplate="%{y} / %{x}: %{z:.3f}<extra></extra>",
        )
    )
    corr.update_layout(title={"text": "correlation of the fitted parameters", "x": 0.5}, height=420)
    rows = [
        [
            q["path"],
            q["nominal"],
            q["fitted"],
            q["std_error"] if q["std_error"] is not None else float("nan"),
            q["at_bound"],
        ]
        for q in p
    ]
    blocks = (
        html.key_values(
            [
                ("steady states converged", fit["steady_states_converged"]),
                ("unidentified combinations", len(fit["unidentified_combinations"])),
            ]
        ),
        html.figure(targets, "bj-targets"),
        html.table(list(r.columns), r.itertuples(index=False), sortable=True, table_id="bj-residuals"),
        html.figure(params, "bj-parameters"),
        html.table(["path", "nominal", "fitted", "std_error", "at_bound"], rows, sortable=True, table_id="bj-fit"),
        html.figure(corr, "bj-correlation"),
    )
    return html.Section("calibration", blocks)


def climate_section(ds: xr.Dataset) -> html.Section:
    """Operability and fatigue life (climate.nc's attributes), return-level curves with their interval
    and the empirical check, the share of seeds within limits per condition and the IFORM contour."""
    a = ds.attrs
    pairs = [
        ("operability", f"{a['operability']:.4f} [{a['operability_lo']:.4f}, {a['operability_hi']:.4f}]"),
        (
            "downtime_hours_per_year",
            f"{a['downtime_hours_per_year']:.0f} [{a['downtime_hours_per_year_lo']:.0f}, "
            f"{a['downtime_hours_per_year_hi']:.0f}]",
        ),
        ("operating_limit_m_s", a["operating_limit_note"]),
        ("uncovered_mass (climate outside the sweep)", a["uncovered_mass"]),
        *((k, a[k]) for k in a if k.endswith("_life_years")),
        *((k, a[k]) for k in a if k.endswith("_design_level")),
        ("fatigue_note", a.get("fatigue_note", "")),
    ]
    curves = go.Figure()
    quantities = [k.removesuffix("_curve") for k in ds.data_vars if k.endswith("_curve")]
    years = ds["curve_years"].values.tolist()
    for k, q in enumerate(quantities):
        vis = k == 0
        unit = ds[f"{q}_curve"].attrs.get("units", "")
        for edge, band in (("hi", {"showlegend": False}), ("lo", {"fill": "tonexty", "name": "interval (bootstrap)"})):
            curves.add_trace(  # the band: the upper edge, then the lower one filled up to it
                go.Scatter(
                    x=years,
                    y=ds[f"{q}_curve_{edge}"].values.tolist(),
                    mode="lines",
                    line={"width": 0},
                    visible=vis,
                    hoverinfo="skip",
                    **band,
                )
            )
        curves.add_trace(
            go.Scatter(
                x=years,
                y=ds[f"{q}_curve"].values.tolist(),
                mode="lines",
                name=f"{q}_curve",
                visible=vis,
                hovertemplate=f"%{{x:g}} years: %{{y:.6g}} {unit}<extra></extra>",
            )
        )
        curves.add_trace(
            go.Scatter(
                x=years,
                y=ds[f"{q}_curve_empirical"].values.tolist(),
                mode="markers",
                name="empirical (per-seed)",
                visible=vis,
            )
        )
    curves.update_layout(
        title={"text": "return level against return period", "x": 0.5},
        height=440,
        xaxis={"type": "log", "title": {"text": "return period [years]"}},
        updatemenus=html.menu(quantities, 4),
    )
    share = (ds["seeds_within_limits"] / ds["seeds"]).transpose("turbulence_intensity", "speed_m_s")
    cond = go.Figure(
        go.Heatmap(
            x=ds["speed_m_s"].values.tolist(),
            y=ds["turbulence_intensity"].values.tolist(),
            z=share.values.tolist(),
            zmin=0.0,
            zmax=1.0,
            colorscale="RdYlGn",
            colorbar={"title": {"text": "within limits"}},
            hovertemplate="speed_m_s %{x:g}<br>turbulence_intensity %{y:g}<br>seeds_within_limits / seeds "
            "%{z:.3f}<extra></extra>",
        )
    )
    cond.add_trace(
        go.Scatter(
            x=ds["contour_speed_m_s"].values.tolist(),
            y=ds["contour_intensity"].values.tolist(),
            mode="lines",
            line={"color": "#222"},
            name=f"IFORM contour, {a['contour_years']:g} years",
        )
    )
    for name in (k.removesuffix("_design_level") for k in a if k.endswith("_design_level")):
        if np.isfinite(a[f"{name}_design_level"]):
            cond.add_trace(
                go.Scatter(
                    x=[a[f"{name}_design_speed_m_s"]],
                    y=[a[f"{name}_design_intensity"]],
                    mode="markers",
                    marker={"symbol": "star", "size": 14},
                    name=f"design: {name}",
                    hovertemplate=f"{name}_design_level {a[f'{name}_design_level']:.6g} "
                    f"{ds[f'{name}_design_contour'].attrs.get('units', '')}<br>speed_m_s %{{x:.3f}}<br>"
                    "turbulence_intensity %{y:.4f}<extra></extra>",
                )
            )
    cond.update_layout(
        title={"text": "share of seeds within every limit, and the environmental contour", "x": 0.5},
        xaxis={"title": {"text": "speed_m_s"}},
        yaxis={"title": {"text": "turbulence_intensity"}},
        height=460,
        legend={"orientation": "h", "y": -0.2},
    )
    levels = [
        [
            q,
            float(rp),
            float(ds[f"{q}_return_level"].values[i]),
            float(ds[f"{q}_return_level_lo"].values[i]),
            float(ds[f"{q}_return_level_hi"].values[i]),
            bool(ds[f"{q}_return_level_determined"].values[i]),
        ]
        for q in quantities
        for i, rp in enumerate(ds["return_period_years"].values)
    ]
    blocks = (
        html.key_values(pairs),
        html.figure(curves, "bj-return-levels"),
        html.table(
            ["quantity", "return_period_years", "return_level", "lo", "hi", "determined"],
            levels,
            sortable=True,
            table_id="bj-return-table",
        ),
        html.figure(cond, "bj-operability"),
    )
    return html.Section("site climate", blocks)
