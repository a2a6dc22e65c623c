"""A sweep's report: results.nc, risk_table.csv, summary.md, the maps and histories, and the sections of its
other studies."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import plots, results
from balloonjax.io.config import SweepConfig
from balloonjax.io.files import atomic_write_text, ensure_dir
from balloonjax.io.report.assumptions import (
    assumption_lines,
    write_assumptions,
)
from balloonjax.io.report.common import selection_label, utilisation_text
from balloonjax.io.report.mechanism import mechanism_lines, mechanism_text
from balloonjax.io.report.seeds import seed_summary_lines, write_seed_outputs
from balloonjax.solve.simulate import Status
from balloonjax.studies import assumptions, labels, mechanism, risk, seeds

MAX_MAPS = 4  # heatmaps per metric when the third axis has several values
MAX_HISTORIES = 8


def _flat(ds: xr.Dataset) -> xr.Dataset:
    """The per-scenario variables (on exactly the grid's dims) along one ``scenario`` dim in C order of
    the grid, the grid coordinates beside them: what ``ds.stack`` gives, without building its index or
    copying the histories."""
    dims = list(ds["risk_class"].dims)
    names = [k for k in ds.data_vars if set(ds[k].dims) == set(dims)]
    cols = labels.flat_columns(ds, dims, names)
    data = {k: ("scenario", cols[k], ds[k].attrs) for k in names}
    return xr.Dataset(data, coords={d: ("scenario", cols[d]) for d in dims})


def _scenario_sels(ds: xr.Dataset, cfg: SweepConfig) -> list[tuple[str, dict]]:
    """(why, coordinates) of the scenarios whose histories are drawn: the file's ``history_scenarios``,
    else the worst scenario of each limit (largest utilisation), then every unsafe or unknown one
    (worst first), then a spread along the longest axis: at most MAX_HISTORIES, each once."""
    dims = list(ds["risk_class"].dims)
    if cfg.history_scenarios:
        return [
            ("chosen", {d: float(ds[d].sel({d: v}, method="nearest")) for d, v in zip(dims, h, strict=True)})
            for h in cfg.history_scenarios
        ]
    flat = _flat(ds)
    margins = {k: np.nan_to_num(flat[f"margin_{k}"].values, nan=np.inf) for k in risk.LIMITS}
    # the worst of each limit that any scenario used (u > 0: not an idle or switched-off limit)
    picks = [(f"worst {k}", int(np.argmin(m))) for k, m in margins.items() if np.min(m) < 1.0]
    cls = flat["risk_class"].values
    bad = np.nonzero(cls >= risk.UNSAFE)[0]
    ranked = bad[np.argsort(-risk.severity(flat)[bad], kind="stable")]
    keep = np.isin(ranked, [i for _, i in picks])  # a worst-of-a-limit scenario gets its class named too
    keep[:MAX_HISTORIES] = True  # and no more than can be drawn
    for i in ranked[keep]:
        picks.append((risk.CLASSES[int(cls[i])], int(i)))
    longest = dims.index(max(dims, key=lambda d: ds.sizes[d]))
    n = ds.sizes[dims[longest]]
    for j in np.unique(np.linspace(0, n - 1, min(MAX_HISTORIES, n)).round().astype(int)):
        index = [0] * len(dims)
        index[longest] = int(j)
        picks.append(("spread", int(np.ravel_multi_index(index, [ds.sizes[d] for d in dims]))))
    reasons: dict[int, list[str]] = {}  # in pick order; a scenario worst for several limits is drawn once
    for why, i in picks:
        if i in reasons or len(reasons) < MAX_HISTORIES:
            reasons.setdefault(i, []).append(why)
    return [(", ".join(dict.fromkeys(w)), {d: float(flat[d].values[i]) for d in dims}) for i, w in reasons.items()]


def _history_name(ds: xr.Dataset, why: str, sel: dict) -> str:
    """A history panel's legend: why it is drawn, the scenario, and its mechanism when it has one."""
    text = mechanism.describe_at(ds, sel) if "mechanism" in ds else ""
    return f"{why}: {selection_label(ds, sel)}" + (f"\n{text}" if text else "")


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


def _judged(cfg: SweepConfig, ds: xr.Dataset) -> tuple[xr.Dataset, str, xr.Dataset | None]:
    """What maps and the safe envelope show: the scenarios, or with a seed axis the conditions (the
    class of the seed_quantile over seeds, peaks at that quantile, the steady tension's mean); a note
    for titles; and the statistics over seeds (None without a seed axis), computed once per report."""
    if seeds.SEED_DIM not in ds.dims:
        return ds, "", None
    q, dim = cfg.risk.seed_quantile, seeds.SEED_DIM
    st = seeds.statistics(ds, cfg.risk, q)

    def at_q(name):
        return seeds.seed_quantile(ds[name], q).assign_attrs(ds[name].attrs)

    cond = xr.Dataset(
        {
            "risk_class": st["risk_class"],
            "peak_main_tension_n": at_q("peak_main_tension_n"),
            "peak_abs_offset_m": at_q("peak_abs_offset_m"),
            "steady_main_tension_n": ds["steady_main_tension_n"].mean(dim),
        }
    )
    return cond, f" (P{q * 100:g} over {ds.sizes[dim]} seeds)", st


def _maps(ds: xr.Dataset, out: Path, lim: risk.RiskLimits, note: str = "") -> list[Path]:
    x, y, combos = _map_layout(ds)
    paths = []
    for sel in combos:
        sub = ds.sel(sel)
        varying = {d: v for d, v in sel.items() if ds.sizes[d] > 1}
        suffix = "".join(f"_{d}_{v:g}" for d, v in varying.items())
        where = (f" ({selection_label(ds, sel)})" if sel else "") + note

        def grid_of(var, sub=sub):
            v = sub[var]
            return v.transpose(y, x).values if y is not None else v.values[None, :]

        yvals = ds[y].values if y is not None else np.zeros(1)
        common = dict(xlabel=labels.axis_label(x), ylabel=labels.axis_label(y) if y else "", x=ds[x].values, y=yvals)
        for var, title, unit, limit in (
            ("peak_main_tension_n", "peak main-node tension", "N", lim.allowed_tension_n),
            ("peak_abs_offset_m", "peak |horizontal offset|", "m", lim.max_offset_m),
            ("steady_main_tension_n", "steady main-node tension", "N", lim.allowed_tension_n),
        ):
            paths.append(
                plots.heatmap(
                    grid_of(var),
                    title=f"{title}{where}",
                    cbar=unit,
                    path=out / f"map_{var}{suffix}.png",
                    limit=limit,
                    **common,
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


ENVELOPE_ROWS = 20  # summary.md shows at most this many envelope rows (the most restrictive); the CSV has all


def _envelope_name(judged: xr.Dataset) -> str:
    along = risk.envelope_dim(judged)
    return f"largest safe |{along}|" if risk.envelope_is_signed(judged) else f"largest safe {along}"


def envelope_csv(judged: xr.Dataset) -> str:
    """safe_envelope.csv: one row per combination of the other axes, the envelope last (nan: none)."""
    rows = risk.safe_envelope(judged)
    along = risk.envelope_dim(judged)
    cols = {d: np.array([sel[d] for sel, _ in rows]) for d in judged["risk_class"].dims if d != along}
    name = f"largest_safe_abs_{along}" if risk.envelope_is_signed(judged) else f"largest_safe_{along}"
    cols[name] = np.array([np.nan if b is None else b for _, b in rows])
    return results.columns_csv(cols)


def _envelope_lines(judged: xr.Dataset, note: str) -> list[str]:
    along = risk.envelope_dim(judged)
    others = [d for d in judged["risk_class"].dims if d != along]
    signed = risk.envelope_is_signed(judged)
    rule = (
        f"Largest |{along}| such that every value at most that far from 0 is safe{note}"
        if signed
        else f"Largest {along} such that it and every smaller value are safe{note}"
    )
    rows = risk.safe_envelope(judged)
    shown = rows
    if len(rows) > ENVELOPE_ROWS:  # the most restrictive first (none before any value), in grid order among equals
        rank = np.argsort([-np.inf if b is None else b for _, b in rows], kind="stable")[:ENVELOPE_ROWS]
        shown = [rows[i] for i in sorted(rank)]
        rule += f"; the {ENVELOPE_ROWS} most restrictive of {len(rows)} rows (all of them: safe_envelope.csv)"
    lines = [
        "",
        "## Safe envelope",
        "",
        rule + ":",
        "",
        "| " + " | ".join(others + [_envelope_name(judged)]) + " |",
        "|" + "---|" * (len(others) + 1),
    ]
    for sel, best in shown:
        lines.append(
            "| " + " | ".join([f"{sel[d]:g}" for d in others] + ["none" if best is None else f"{best:g}"]) + " |"
        )
    return lines


def _wall_time(ds: xr.Dataset, write_s: float | None) -> str:
    """The run's wall time split as measured: compile, simulate and mechanism (the attrs the CLI and the API
    set) and the
    seconds the other outputs took to write (summary.md is written after them)."""
    if "simulate_time_s" not in ds.attrs:
        return "wall time not measured (a sweep run from the Python API)"
    c, s = float(ds.attrs["compile_time_s"]), float(ds.attrs["simulate_time_s"])
    m = float(ds.attrs.get("mechanism_time_s", 0.0))
    w = f", write {write_s:.1f} s" if write_s is not None else ""
    return (
        f"wall time {c + s + m + (write_s or 0.0):.1f} s: compile {c:.1f} s, simulate {s:.1f} s, mechanism {m:.1f} s{w}"
    )


def _method_text(sim, ds: xr.Dataset) -> str:
    """The integrator and step; for the implicit step its tolerance and how many scenarios it handed
    to RK4 (docs/model.md §19)."""
    if sim.method == "rk4":
        return f"RK4, dt = {sim.dt_s:g} s"
    reruns = int(ds["rerun"].sum()) if "rerun" in ds else 0
    worst = float(ds["max_error_estimate"].max()) if "max_error_estimate" in ds else float("nan")
    return (
        f"TR-BDF2, dt = {sim.dt_s:g} s, tolerance {sim.tolerance:g} (largest error estimate {worst:.2g}); "
        f"{reruns} scenario(s) over it or not finite re-run with RK4"
    )


def class_counts_text(ds: xr.Dataset, limits: risk.RiskLimits, st: xr.Dataset | None = None) -> str:
    """The risk classes counted, as summary.md and the final line give them: per scenario; with a seed
    axis per condition (the class at ``limits.seed_quantile`` over seeds, what the envelope and maps
    show) first, then per seed run. ``st``: :func:`seeds.statistics` of (ds, limits) when the caller has it
    (else only the conditions' classes are computed)."""
    per_run = risk.class_counts(ds["risk_class"])
    if seeds.SEED_DIM not in ds.dims:
        return f"risk classes: {per_run}"
    q = limits.seed_quantile
    per_condition = seeds.condition_classes(ds, limits, q)[2] if st is None else st["risk_class"]
    return (
        f"risk classes per condition (P{q * 100:g} over {ds.sizes[seeds.SEED_DIM]} seeds): "
        f"{risk.class_counts(per_condition)}; per seed run: {per_run}"
    )


def summary_markdown(
    cfg: SweepConfig,
    ds: xr.Dataset,
    view: tuple | None = None,
    write_s: float | None = None,
    spread: xr.Dataset | None = None,
) -> str:
    """summary.md; ``view``: :func:`_judged` of (cfg, ds) when the caller has it already; ``write_s``:
    the seconds the other outputs took to write; ``spread``: the assumption study's statistics
    (:func:`assumptions.statistics`, computed here when the file has [assumptions] and it is None)."""
    spec, lim = cfg.sweep, cfg.risk
    judged, note, st = _judged(cfg, ds) if view is None else view
    status = {s.label: int((ds["status"] == s).sum()) for s in Status}
    w = spec.params.wind
    lines = [
        f"# Sweep summary: `{cfg.source}`",
        "",
        f"- system: **{spec.system}**, {spec.params.cable.n_segments} cable segments, {_method_text(spec.sim, ds)}, "
        f"duration {spec.sim.duration_s:g} s, wind ramp starts at {w.start_s:g} s",
        f"- grid: {' x '.join(f'{a.dim} ({len(a.values)})' for a in spec.axes)} = {spec.n_scenarios} scenarios",
        f"- config hash `{ds.attrs['config_hash']}`; {_wall_time(ds, write_s)}",
        f"- status: {status}",
        f"- {class_counts_text(ds, lim, st)}",
        "",
        "## Thresholds",
        "",
        f"- allowed tension {lim.allowed_tension_n:.0f} N (breaking load {lim.breaking_load_n:g} N / safety factor "
        f"{lim.safety_factor:g})",
        f"- knot clearance >= {lim.min_clearance_m:g} m; |horizontal offset| <= {lim.max_offset_m:g} m; "
        f"pitch excursion <= {lim.max_pitch_excursion_deg:g} deg",
        (
            f"- lowest segment tension >= {lim.min_tension_n:g} N (a slack tether is unsafe)"
            if lim.slack_limit
            else "- slack: not a limit ([risk] slack_limit = false)"
        ),
        f"- caution above {lim.caution_fraction:.0%} of any limit; unknown = status not ok (never safe)",
        f"- risk_table.csv: one row per scenario; {results.RISK_TABLE_COLUMNS}",
        "",
        "## Worst cases",
        "",
        "Largest utilisation first (u = demand / limit for each limit; margin = 1 - u; a ground contact or",
        "a run that is not ok comes first):",
        "",
        "| scenario | class | driver | utilisation | peak tension [N] | steady tension [N] | peak offset [m] | "
        "min knot height [m] | pitch exc. [deg] | mechanism |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    dims = list(ds["risk_class"].dims)
    flat = _flat(ds)
    worst = risk.severity(flat)
    order = np.argsort(-worst, kind="stable")[:8]
    for i in order:
        sel = {d: float(flat[d].values[i]) for d in dims}
        c = int(flat["risk_class"].values[i])
        drv = risk.LIMITS[int(flat["driving_limit"].values[i])] if c != risk.UNKNOWN else "-"
        u = "-" if np.isinf(worst[i]) else utilisation_text(worst[i], (lim.caution_fraction, 1.0))
        lines.append(
            f"| {selection_label(ds, sel)} | {risk.CLASSES[c]} | {drv} | {u} | {flat['peak_main_tension_n'].values[i]:.0f} | "
            f"{flat['steady_main_tension_n'].values[i]:.0f} | {flat['peak_abs_offset_m'].values[i]:.1f} | "
            f"{flat['min_knot_height_m'].values[i]:.1f} | {flat['max_pitch_excursion_deg'].values[i]:.2f} | "
            f"{mechanism_text(flat, i)} |"
        )
    if not judged["risk_class"].dims:  # seeds are the only axis: one condition, no envelope
        lines += ["", f"One condition: {risk.CLASSES[int(judged['risk_class'])]}{note}."]
    else:
        lines += _envelope_lines(judged, note)
    lines += mechanism_lines(cfg, ds, flat)
    if cfg.assumptions is not None:
        spread = assumptions.statistics(ds, cfg.assumptions, cfg.risk) if spread is None else spread
        lines += assumption_lines(cfg, spread)
    if st is not None:
        lines += seed_summary_lines(cfg, ds, st)
    bad = flat.where(flat["status"] != Status.OK, drop=True)
    if bad.sizes.get("scenario", 0):
        lines += ["", "## Scenarios flagged (not status ok)", ""]
        for i in range(min(20, bad.sizes["scenario"])):
            sel = {d: float(bad[d].values[i]) for d in dims}
            label = Status(int(bad["status"].values[i])).label
            lines.append(f"- {selection_label(ds, sel)}: {label} from t = {bad['first_bad_time_s'].values[i]:.2f} s")
    if not results.fits_netcdf(ds):
        lines += [
            "",
            f"results.nc is not written ({ds.nbytes / 2**30:.1f} GiB, more than "
            f"{results.NETCDF_MAX_BYTES / 2**30:g} GiB): every result is in `results.zarr` "
            f"(`xarray.open_zarr`), or run `balloonjax export {cfg.source}` for the file.",
        ]
    lines.append("")
    return "\n".join(lines)


def write_sweep(cfg: SweepConfig, ds: xr.Dataset, out: Path) -> list[Path]:
    """Write every output of a sweep into ``out``; returns the paths."""
    out = ensure_dir(out)
    view = _judged(cfg, ds)
    judged, note, st = view
    t0 = time.perf_counter()
    paths = [atomic_write_text(out / "risk_table.csv", results.risk_table_csv(ds))]
    if results.fits_netcdf(ds):
        paths.append(results.write_netcdf(ds, out / "results.nc"))
    if cfg.text:
        paths.append(atomic_write_text(out / "sweep.toml", cfg.text))
    if judged["risk_class"].dims:
        paths += _maps(judged, out, cfg.risk, note)
        if len(judged["risk_class"].dims) > 1:
            paths.append(atomic_write_text(out / "safe_envelope.csv", envelope_csv(judged)))
    sels = _scenario_sels(ds, cfg)
    lim = cfg.risk
    limits = {
        "main_tension_n": lim.allowed_tension_n * 1e-3,  # the panel is in kN
        "knot_y_m": lim.min_clearance_m,
        "knot_x_downwind_m": [-lim.max_offset_m, lim.max_offset_m],
    }
    named = [(_history_name(ds, why, s), s) for why, s in sels]
    paths.append(
        plots.time_histories(
            [(name, _history(ds, s)) for name, s in named],
            out / "histories.png",
            title=f"{cfg.source}: the worst scenario of each limit and the unsafe ones",
            limits=limits,
        )
    )
    profiles = []
    for name, s in named:
        sub = ds.sel(s)
        profiles.append((name, np.stack([sub["final_node_x_downwind_m"].values, sub["final_node_y_m"].values], -1)))
    paths.append(plots.cable_profiles(profiles, out / "cable_profiles.png", title="final cable shapes"))
    if st is not None:
        paths += write_seed_outputs(cfg, ds, st, out)
    spread = assumptions.statistics(ds, cfg.assumptions, cfg.risk) if cfg.assumptions is not None else None
    if spread is not None:
        paths += write_assumptions(cfg, ds, spread, out)
    write_s = time.perf_counter() - t0
    summary = summary_markdown(cfg, ds, view, write_s, spread)
    paths.append(atomic_write_text(out / "summary.md", summary))  # last: it times them
    return paths
