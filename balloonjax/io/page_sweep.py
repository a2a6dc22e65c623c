"""A sweep's part of report.html (docs/model.md §23): header, class counts, a risk map for each pair of
the grid's axes (a selector for the other axes' values; hover a cell for its class, driving limit,
every utilisation and the key metrics; click it for the scenario's histories), the histories with the
limits drawn, the worst-case and flagged tables, and with a seed axis the exceedance curves and the
statistics per condition. Every number comes from the Dataset as results.nc holds it, under its name
and unit there."""

from __future__ import annotations

import itertools
import json

import numpy as np
import plotly.graph_objects as go
import xarray as xr
from plotly.subplots import make_subplots

from balloonjax.io import html
from balloonjax.solve.simulate import Status
from balloonjax.studies import labels, risk, seeds

MAX_HISTORIES = 100  # scenarios whose histories the page carries (the worst, then a sample)
MAX_POINTS = 400  # samples per history on the page (every k-th of results.nc's)
HISTORY_DIGITS = 6  # significant digits of a history sample on the page
MAX_MAP_CELLS = 20_000  # cells per risk-map figure: beyond, the slices with the worst cells and a sample
MAX_ROWS = 50  # rows of the worst-case and flagged tables
# with the utilisations, what a map cell's hover shows: risk_table.csv's first metrics, tension to pitch
HOVER_METRICS = risk.TABLE_METRICS[: risk.TABLE_METRICS.index("max_pitch_excursion_deg") + 1]
# the history panels: (title, variables); each variable is results.nc's history_<name>, its unit there
PANELS = (
    ("tension", ("main_tension_n", "anchor_tension_n")),
    ("offset", ("knot_x_downwind_m",)),
    ("height", ("knot_y_m",)),
    ("pitch", ("pitch_deg",)),
    ("wind", ("wind_x_m_s", "wind_y_m_s")),
)
TABLE_COLUMNS = ("status", "risk_class", "driving_limit", "mechanism", "mode_kind", "response_period_s")


def grid_dims(ds: xr.Dataset) -> list[str]:
    return list(ds["risk_class"].dims)


def flat(ds: xr.Dataset) -> dict[str, np.ndarray]:
    """Per scenario (C order of the grid): risk_table.csv's columns (coordinates, names of status, class,
    driver and mechanism, margins, metrics), the class code and the severity (the worst-first order)."""
    cols = risk.table_columns(ds)
    dims = grid_dims(ds)
    raw = labels.flat_columns(ds, dims, ["risk_class", "status", "ground_contact"])
    margins = {k: cols[k] for k in cols if k.startswith("margin_")}
    cols["class_code"] = raw["risk_class"].astype(int)
    cols["severity"] = risk.severity(margins | {"ground_contact": raw["ground_contact"], "status": raw["status"]})
    return cols


def _sel_text(ds: xr.Dataset, sel: dict) -> str:
    return labels.selection(ds, sel, empty="the only scenario")


def scenario_label(ds: xr.Dataset, cols: dict, i: int) -> str:
    return _sel_text(ds, {d: float(cols[d][i]) for d in grid_dims(ds)})


def header(ds: xr.Dataset, lim: risk.RiskLimits) -> str:
    """System, grid, thresholds, config hash, versions, wall times."""
    a = ds.attrs
    dims = grid_dims(ds)
    grid = ", ".join(f"{d} {ds.sizes[d]} ({float(ds[d].min()):g} to {float(ds[d].max()):g})" for d in dims)
    versions = json.loads(a.get("versions", "{}"))
    pairs = [
        ("sweep file", a.get("sweep_file", "")),
        ("system", a.get("system", "")),
        ("grid", f"{int(ds['risk_class'].size)} scenarios: {grid}"),
        ("integration", f"dt_s {a.get('dt_s', '')}, duration_s {a.get('duration_s', '')}"),
        ("allowed_tension_n", lim.allowed_tension_n),
        ("min_clearance_m", lim.min_clearance_m),
        ("max_offset_m", lim.max_offset_m),
        ("max_pitch_excursion_deg", lim.max_pitch_excursion_deg),
        ("caution_fraction (utilisation of caution)", lim.caution_fraction),
        ("config_hash", a.get("config_hash", "")),
        ("versions", ", ".join(f"{k} {v}" for k, v in versions.items())),
    ]
    times = [f"{k.removesuffix('_time_s')} {float(a[k]):.1f} s" for k in a if k.endswith("_time_s")]
    if times:
        pairs.append(("wall time", ", ".join(times)))
    return html.key_values(pairs)


def class_counts(ds: xr.Dataset, st: xr.Dataset | None) -> str:
    """The classes counted, as summary.md gives them: per scenario; with seed statistics ``st`` per
    condition (the class at the seed quantile, what the maps over conditions show) first."""
    runs = risk.class_counts(ds["risk_class"])
    if st is None:
        return html.table(["risk_class", "scenarios"], list(runs.items()))
    head = f"conditions (P{float(st.attrs['seed_quantile']) * 100:g} over {int(st.attrs['seeds'])} seeds)"
    per = risk.class_counts(st["risk_class"])
    return html.table(["risk_class", head, "seed runs"], [(c, per[c], runs[c]) for c in risk.CLASSES])


def _hover_fields(ds: xr.Dataset, cols: dict) -> list[tuple[str, str, np.ndarray]]:
    """(label, d3 format, per-scenario values) of a cell's hover, after its class text."""
    fields = [(f"utilisation {k} (1 - margin_{k})", ".4f", 1.0 - cols[f"margin_{k}"]) for k in risk.LIMITS]
    return fields + [(f"{k} [{ds[k].attrs.get('units', '')}]", ".6g", cols[k]) for k in HOVER_METRICS]


def _cell_text(cols: dict, i: int) -> str:
    parts = [f"risk_class {cols['risk_class'][i]}", f"status {cols['status'][i]}"]
    if cols["driving_limit"][i]:
        parts.append(f"driving_limit {cols['driving_limit'][i]}")
    if "mechanism" in cols and cols["mechanism"][i] != "none":
        parts.append(f"mechanism {cols['mechanism'][i]}")
    return ", ".join(parts)


def _pairs(ds: xr.Dataset) -> list[tuple[str, str | None]]:
    """(x, y) of each map: every pair of the axes with more than one value, x the envelope axis where
    it is in the pair; a grid with one such axis gets one map (y the other axes, if any)."""
    dims = grid_dims(ds)
    many = [d for d in dims if ds.sizes[d] > 1]
    env = risk.envelope_dim(ds) if dims else None
    if len(many) < 2:
        x = many[0] if many else (dims[0] if dims else None)
        rest = [d for d in dims if d != x]
        return [(x, rest[0] if rest else None)]
    return [(b, a) if b == env else (a, b) for a, b in itertools.combinations(many, 2)]


def _slices(ds: xr.Dataset, others: list[str], cells: int, severity: np.ndarray) -> tuple[list[dict], int]:
    """The combinations of the other axes a map offers (all when their cells fit MAX_MAP_CELLS, else the
    slice of the worst scenario first and an even sample), and how many there are in all."""
    combos = [dict(zip(others, idx, strict=True)) for idx in np.ndindex(*[ds.sizes[d] for d in others])]
    keep = max(1, MAX_MAP_CELLS // max(cells, 1))
    if len(combos) <= keep:
        return combos, len(combos)
    dims = grid_dims(ds)
    worst = np.unravel_index(int(np.argmax(severity)), [ds.sizes[d] for d in dims])
    first = {d: int(worst[dims.index(d)]) for d in others}
    sample = [combos[int(j)] for j in np.linspace(0, len(combos) - 1, keep - 1).round()]
    return [first] + [c for c in sample if c != first], len(combos)


def class_heatmap(**kw) -> go.Heatmap:
    """A heatmap of risk-class codes in the classes' colours (one per class, a gap between cells)."""
    style = {"colorscale": _class_colourscale(), "zmin": -0.5, "zmax": len(risk.CLASSES) - 0.5, "xgap": 1, "ygap": 1}
    return go.Heatmap(**style, **kw)


def _class_colourscale() -> list:
    n = len(risk.CLASSES)
    scale = []
    for k, colour in enumerate(html.CLASS_COLOURS):
        scale += [[k / n, colour], [(k + 1) / n, colour]]
    return scale


def risk_map(ds: xr.Dataset, cols: dict, x: str, y: str | None, div_id: str) -> tuple[str, str]:
    """One map (x, y) with a trace per slice of the other axes and a selector between them; (html,
    note). Each cell's customdata starts with its scenario's flat index (the click's key)."""
    dims = grid_dims(ds)
    shape = [ds.sizes[d] for d in dims]
    others = [d for d in dims if d not in (x, y)]
    fields = _hover_fields(ds, cols)
    ny = ds.sizes[y] if y else 1
    slices, total = _slices(ds, others, ds.sizes[x] * ny, cols["severity"])
    template = (
        f"{x}=%{{x}}<br>"
        + (f"{y}=%{{y}}<br>" if y else "")
        + "%{customdata[1]}<br>%{text}<br>"
        + "<br>".join(f"{label} %{{customdata[{k + 2}]:{fmt}}}" for k, (label, fmt, _) in enumerate(fields))
        + "<extra></extra>"
    )
    fig = go.Figure()
    names = []
    for s in slices:
        idx = np.empty((ny, ds.sizes[x]), dtype=int)
        for iy, ix in np.ndindex(ny, ds.sizes[x]):
            full = [s.get(d, 0) for d in dims]
            full[dims.index(x)] = ix
            if y:
                full[dims.index(y)] = iy
            idx[iy, ix] = np.ravel_multi_index(full, shape)
        where = _sel_text(ds, {d: float(ds[d].values[s[d]]) for d in others})
        names.append(where)
        custom = [[[int(i), where] + [_json(f[2][i]) for f in fields] for i in row] for row in idx]
        fig.add_trace(
            class_heatmap(
                x=ds[x].values.tolist(),
                y=ds[y].values.tolist() if y else [0],
                z=cols["class_code"][idx].tolist(),
                text=[[_cell_text(cols, int(i)) for i in row] for row in idx],
                customdata=custom,
                hovertemplate=template,
                visible=not fig.data,
                name=where,
                colorbar={
                    "title": {"text": "risk_class"},
                    "tickvals": list(range(len(risk.CLASSES))),
                    "ticktext": list(risk.CLASSES),
                },
            )
        )
    fig.update_layout(
        title={"text": f"risk_class over {x}" + (f" and {y}" if y else ""), "x": 0.5},
        xaxis={"title": {"text": x}, "type": "category" if ds.sizes[x] < 2 else "-"},
        yaxis={"title": {"text": y or ""}, "visible": y is not None},
        updatemenus=html.menu(names, 1, y=1.18),
        height=420,
        margin={"t": 90},
    )
    note = ""
    if len(slices) > 1:
        many = [d for d in others if ds.sizes[d] > 1]
        note = f"other axes ({', '.join(many)}): choose their values with the menu above the map"
        if len(slices) < total:
            note += f"; {len(slices)} of their {total} combinations are on this page (the worst scenario's first)"
    return html.figure(fig, div_id, css_class="bj-map"), note


def _json(a, digits: int | None = None):
    """``a`` (a number or an array) as JSON values, nested lists for an array, with NaN as None (null:
    Plotly shows no number); ``digits``: rounded to that many significant digits."""
    a = np.asarray(a, dtype=float)
    if digits is not None:
        a = np.vectorize(lambda x: float(f"{x:.{digits}g}"), otypes=[float])(a)
    return np.where(np.isfinite(a), a, None).tolist()


def worst_first(cols: dict) -> np.ndarray:
    return np.argsort(-np.nan_to_num(cols["severity"], nan=-np.inf), kind="stable")


def chosen_scenarios(ds: xr.Dataset, cols: dict, limit: int) -> tuple[np.ndarray, int]:
    """Scenarios whose histories the page carries: every one when they fit ``limit``, else the worst
    (half of it) and an even sample of the rest; and how many of the chosen are worst-first."""
    n = cols["class_code"].size
    order = worst_first(cols)
    if n <= limit:
        return order, n
    worst = order[: max(1, limit // 2)]
    rest = np.setdiff1d(np.arange(n), worst)
    sample = rest[np.linspace(0, rest.size - 1, limit - worst.size).round().astype(int)]
    return np.concatenate([worst, np.unique(sample)]), worst.size


def _history_rows(ds: xr.Dataset, name: str, chosen: np.ndarray, stride: int) -> np.ndarray:
    """history_<name> of the chosen scenarios, every stride-th sample: (len(chosen), n_time)."""
    v = ds[f"history_{name}"].transpose(*grid_dims(ds), "time_s")
    shape = [ds.sizes[d] for d in grid_dims(ds)]
    rows = [np.asarray(v[tuple(int(j) for j in np.unravel_index(int(i), shape))].values) for i in chosen]
    return np.stack(rows)[:, ::stride] if rows else np.zeros((0, 0))


def histories(ds: xr.Dataset, cols: dict, lim: risk.RiskLimits, max_histories: int) -> list[str]:
    """The history figure (the worst scenario first; a map click swaps in another) and its data."""
    if "time_s" not in ds.dims or not any(k.startswith("history_") for k in ds.data_vars):
        return [html.paragraph("this sweep kept no histories ([integration] output_dt_s)", note=True)]
    chosen, n_worst = chosen_scenarios(ds, cols, max_histories)
    stride = max(1, int(np.ceil(ds.sizes["time_s"] / MAX_POINTS)))
    t = ds["time_s"].values[::stride]
    names = [v for _, vs in PANELS for v in vs if f"history_{v}" in ds]
    rows = {v: _history_rows(ds, v, chosen, stride) for v in names}
    fig = make_subplots(rows=len(PANELS), cols=1, shared_xaxes=True, vertical_spacing=0.03)
    limits = {
        "main_tension_n": [lim.allowed_tension_n],
        "knot_x_downwind_m": [-lim.max_offset_m, lim.max_offset_m],
        "knot_y_m": [lim.min_clearance_m],
    }
    for r, (_, vs) in enumerate(PANELS, start=1):
        for v in vs:
            if v not in rows:
                continue
            fig.add_trace(go.Scatter(x=t.tolist(), y=[], mode="lines", name=f"history_{v}"), row=r, col=1)
            for level in limits.get(v, []):
                fig.add_hline(y=level, line={"dash": "dash", "color": "#c62828", "width": 1}, row=r, col=1)
        units = sorted({ds[f"history_{v}"].attrs.get("units", "") for v in vs if v in rows})
        fig.update_yaxes(title={"text": f"{'/'.join(vs)} [{', '.join(units)}]", "font": {"size": 10}}, row=r, col=1)
    fig.update_xaxes(title={"text": "time_s [s]"}, row=len(PANELS), col=1)
    fig.update_layout(height=900, title={"text": "", "x": 0.5}, legend={"orientation": "h", "y": -0.08})
    first = int(chosen[0]) if chosen.size else 0
    data = {
        "traces": list(range(len(names))),
        "first": first,
        "scenarios": {
            str(int(i)): {
                "title": f"scenario {int(i)}: {scenario_label(ds, cols, int(i))} ({cols['risk_class'][int(i)]})",
                "y": [_json(rows[v][k], HISTORY_DIGITS) for v in names],
            }
            for k, i in enumerate(chosen)
        },
        "missing": "scenario {i}: its history is not on this page (it carries "
        f"{chosen.size} of {cols['class_code'].size}); results.nc holds it",
    }
    note = (
        f"histories of every scenario, every {stride}. sample of results.nc"
        if chosen.size == cols["class_code"].size
        else f"histories of {chosen.size} of {cols['class_code'].size} scenarios are on this page: the "
        f"{n_worst} worst and an even sample of the others (balloonjax report DIR --max-histories N for more); "
        f"every {stride}. sample of results.nc"
    )
    return [
        html.paragraph(note, note=True),
        '<p id="bj-history-note"></p>',
        html.figure(fig, "bj-history"),
        html.json_block("bj-histories", data),
    ]


def scenario_table(ds: xr.Dataset, cols: dict, which: np.ndarray, table_id: str) -> str:
    dims = grid_dims(ds)
    extra = [c for c in TABLE_COLUMNS if c in cols]
    metrics = [f"margin_{k}" for k in risk.LIMITS] + list(HOVER_METRICS)
    header = ["scenario", *dims, *extra, *metrics]
    rows = [
        [int(i), *(cols[d][i] for d in dims), *(cols[c][i] for c in extra), *(cols[m][i] for m in metrics)]
        for i in which
    ]
    return html.table(header, rows, sortable=True, table_id=table_id)


def tables(ds: xr.Dataset, cols: dict) -> list[str]:
    order = worst_first(cols)
    worst = order[: min(MAX_ROWS, order.size)]
    blocks = [
        html.heading(f"worst cases (largest utilisation first; {worst.size} of {order.size})"),
        scenario_table(ds, cols, worst, "bj-worst"),
    ]
    bad = np.nonzero(cols["status"] != Status.OK.label)[0]
    blocks.append(html.heading(f"flagged scenarios (status not ok): {bad.size}"))
    if bad.size:
        blocks.append(scenario_table(ds, cols, bad[:MAX_ROWS], "bj-flagged"))
    return blocks


def condition_map(st: xr.Dataset) -> str:
    """The conditions' classes (the seed quantile's, seed_statistics.nc) over the envelope axis and the
    longest other one, a menu for the rest; hover: the quantile's utilisation and each limit's
    exceedance probability with its interval."""
    dims = list(st["risk_class"].dims)
    if not dims:  # a grid of seeds alone: one condition, its statistics in the table below
        return html.paragraph("one condition: its class and statistics are in the table below", note=True)
    x = risk.envelope_dim(st)
    rest = sorted((d for d in dims if d != x), key=lambda d: -st.sizes[d])
    y, others = (rest[0], rest[1:]) if rest else (None, [])
    view = st.transpose(*others, *([y] if y else []), x)
    fields = ["utilisation_quantile", *(f"exceed_{k}" for k in risk.LIMITS)]
    stack = np.stack(
        [view[f].values for f in fields] + [view[f"exceed_{k}_{e}"].values for k in risk.LIMITS for e in ("lo", "hi")],
        axis=-1,
    )
    n = len(risk.LIMITS)
    template = (
        f"{x}=%{{x}}<br>" + (f"{y}=%{{y}}<br>" if y else "") + "risk_class %{text}<br>utilisation_quantile "
        "%{customdata[0]:.4f}<br>"
        + "<br>".join(
            f"exceed_{k} %{{customdata[{1 + j}]:.3f}} [%{{customdata[{1 + n + 2 * j}]:.3f}}, "
            f"%{{customdata[{2 + n + 2 * j}]:.3f}}]"
            for j, k in enumerate(risk.LIMITS)
        )
        + "<extra></extra>"
    )
    fig, names = go.Figure(), []
    for idx in np.ndindex(*[st.sizes[d] for d in others]):
        z = view["risk_class"].values[idx].reshape(-1, st.sizes[x])
        names.append(_sel_text(st, {d: float(st[d].values[i]) for d, i in zip(others, idx, strict=True)}))
        fig.add_trace(
            class_heatmap(
                x=st[x].values.tolist(),
                y=st[y].values.tolist() if y else [0],
                z=z.tolist(),
                text=np.array(risk.CLASSES)[z].tolist(),
                customdata=_json(stack[idx].reshape(*z.shape, -1)),
                hovertemplate=template,
                visible=not fig.data,
                showscale=False,
            )
        )
    fig.update_layout(
        title={"text": f"condition class (P{float(st.attrs['seed_quantile']) * 100:g} over seeds)", "x": 0.5},
        xaxis={"title": {"text": x}},
        yaxis={"title": {"text": y or ""}, "visible": y is not None},
        updatemenus=html.menu(names, 1, y=1.18),
        height=400,
        margin={"t": 90},
    )
    return html.figure(fig, "bj-conditions-map")


def seed_blocks(ds: xr.Dataset, st: xr.Dataset, lim: risk.RiskLimits) -> list[str]:
    """Exceedance curves over seeds per condition, and each condition's statistics with intervals."""
    other = [d for d in grid_dims(ds) if d != seeds.SEED_DIM]
    conds = [dict(zip(other, idx, strict=True)) for idx in np.ndindex(*[ds.sizes[d] for d in other])]
    fig = make_subplots(rows=1, cols=2, horizontal_spacing=0.08)
    for c, (name, limit) in enumerate(
        (("peak_main_tension_n", lim.allowed_tension_n), ("peak_abs_offset_m", lim.max_offset_m)), start=1
    ):
        for cond in conds:  # the seeds whose run is ok, as the statistics take them
            ok = ds["status"].isel(cond).values == Status.OK
            x, p = seeds.exceedance_points(ds[name].isel(cond).values[ok])
            label = _sel_text(ds, {d: float(ds[d].values[i]) for d, i in cond.items()})
            fig.add_trace(
                go.Scatter(
                    x=x.tolist(),
                    y=p.tolist(),
                    mode="lines",
                    line={"shape": "hv", "width": 1},
                    name=label,
                    legendgroup=label,
                    showlegend=c == 1,
                    hovertemplate=f"{label}<br>{name} %{{x:.6g}}<br>P(a seed exceeds) %{{y:.3f}}<extra></extra>",
                ),
                row=1,
                col=c,
            )
        fig.add_vline(x=limit, line={"dash": "dash", "color": "#c62828"}, row=1, col=c)
        fig.update_xaxes(title={"text": f"{name} [{ds[name].attrs.get('units', '')}]"}, row=1, col=c)
        fig.update_yaxes(type="log", title={"text": "P(a seed exceeds x)"}, row=1, col=c)
    fig.update_layout(
        height=480,
        title={"text": f"exceedance over {ds.sizes[seeds.SEED_DIM]} seeds", "x": 0.5},
        showlegend=len(conds) <= 20,
    )
    names = ["risk_class", "seeds_ok", "utilisation_quantile"] + [
        k for k in st.data_vars if k.startswith(("peak_main_tension_n_", "peak_abs_offset_m_", "exceed_"))
    ]
    dims = list(st["risk_class"].dims)
    c = labels.flat_columns(st, dims, names)
    c["risk_class"] = np.array(risk.CLASSES)[c["risk_class"].astype(int)]
    rows = [[c[k][i] for k in dims + names] for i in range(c["risk_class"].size)]
    return [
        condition_map(st),
        html.figure(fig, "bj-exceedance"),
        html.heading(
            f"statistics per condition (seed_statistics.nc; P{float(st.attrs['seed_quantile']) * 100:g} "
            f"over seeds sets risk_class; exceed_*_lo / _hi: {float(st.attrs['exceedance_confidence']):.0%} "
            "Clopper-Pearson interval)"
        ),
        html.table(dims + names, rows, sortable=True, table_id="bj-conditions"),
    ]


def section(ds: xr.Dataset, lim: risk.RiskLimits, st: xr.Dataset | None, max_histories: int) -> html.Section:
    """The sweep's whole section."""
    cols = flat(ds)
    blocks = [header(ds, lim), html.heading("risk classes"), class_counts(ds, st)]
    blocks.append(
        html.paragraph(
            "hover a cell for its class, driving limit, every utilisation and the key metrics (names and units "
            "as in results.nc); click it to show that scenario's histories below",
            note=True,
        )
    )
    for k, (x, y) in enumerate(_pairs(ds)):
        fig, note = risk_map(ds, cols, x, y, f"bj-map-{k}")
        blocks.append(fig)
        if note:
            blocks.append(html.paragraph(note, note=True))
    blocks += [html.heading("histories (limits dashed)"), *histories(ds, cols, lim, max_histories)]
    blocks += tables(ds, cols)
    if st is not None:
        blocks += [html.heading("statistics over seeds"), *seed_blocks(ds, st, lim)]
    return html.Section("sweep", tuple(blocks))
