"""Reports of a study: every file a sweep or a sensitivity run leaves in its output directory
(result files, summary.md, plots, a copy of the sweep file). Reads Datasets; computes nothing."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import tomli_w
import xarray as xr

from balloonjax.io import plots, records, results
from balloonjax.io.config import SweepConfig
from balloonjax.io.files import atomic_write_text, ensure_dir
from balloonjax.model import turbulence, wind
from balloonjax.solve.simulate import Status
from balloonjax.studies import assumptions, calibration, labels, mechanism, risk, seeds, sensitivity, stability, sweep

MAX_MAPS = 4  # heatmaps per metric when the third axis has several values
MAX_HISTORIES = 8


def _label(ds, sel: dict) -> str:
    return labels.selection(ds, sel)


def utilisation_text(u: float, thresholds: tuple[float, ...]) -> str:
    """u with two decimals, or as many more as it takes to sit on the same side of every class threshold
    as u itself (0.7996 below a caution threshold of 0.8 reads 0.7996, not 0.80)."""
    for digits in range(2, 10):
        text = f"{u:.{digits}f}"
        if all((float(text) >= th) == (u >= th) for th in thresholds):
            return text
    return repr(float(u))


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
    return f"{why}: {_label(ds, sel)}" + (f"\n{text}" if text else "")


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
        where = (f" ({_label(ds, sel)})" if sel else "") + note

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


def _mechanism_text(flat: xr.Dataset, i: int) -> str:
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


def _mechanism_lines(cfg: SweepConfig, ds: xr.Dataset, flat: xr.Dataset) -> list[str]:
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


ASSUMPTION_ROWS = 20  # conditions listed in the assumptions section (all of them: assumptions.csv)


def _flip_text(c: xr.Dataset, paths: tuple[str, ...]) -> str:
    """Where the class flips along the top-ranked assumption: "unsafe below 0.0032, caution above"."""
    if not np.isfinite(float(c["flip_value"])):
        return "-"
    below, above = int(c["class_below_flip"]), int(c["class_above_flip"])
    path = paths[int(c["top_assumption"])]
    return f"{risk.CLASSES[below]} if {path} < {float(c['flip_value']):.3g}, {risk.CLASSES[above]} above"


def _assumption_rows(cfg: SweepConfig, spread: xr.Dataset) -> list[tuple[str, xr.Dataset]]:
    dims = [d for d in spread["utilisation_max"].dims]
    out = []
    for idx in np.ndindex(*[spread.sizes[d] for d in dims]):
        sel = {d: i for d, i in zip(dims, idx, strict=True)}
        label = ", ".join(f"{d}={float(spread[d].values[i]):g}" for d, i in sel.items() if spread.sizes[d] > 1) or "all"
        out.append((label, spread.isel(sel)))
    return out


def _assumption_lines(cfg: SweepConfig, spread: xr.Dataset) -> list[str]:
    """## Assumptions: per condition the driving utilisation's spread over the samples, the class shares,
    the assumptions ranked by |rank correlation| and where the top one flips the class (§21)."""
    a = cfg.assumptions
    ranges = "; ".join(f"{p} [{lo:.3g}, {hi:.3g}]" for p, lo, hi in a.ranges)
    how = (
        f"a Latin hypercube of {a.samples} samples (seed {a.seed})"
        if a.method == "lhs"
        else f"a grid of {a.samples} levels each"
    )
    lines = [
        "",
        "## Assumptions",
        "",
        f"Sampled over {how} (docs/model.md §21): {ranges}. Per condition: the driving utilisation (the seed "
        "quantile's over seeds) over the samples, the share of samples in each class, the assumptions ranked by "
        f"their {assumptions.ranking_method(spread.attrs['samples'], len(a.paths))} with it, and where the first "
        "flips the class. All in assumptions.csv.",
        "",
        "| condition | utilisation min / median / max | classes over the samples | ranked by effect (rho) | flip |",
        "|---|---|---|---|---|",
    ]
    rows = _assumption_rows(cfg, spread)
    for label, c in rows[:ASSUMPTION_ROWS]:
        share = c["class_share"].values
        classes = ", ".join(f"{name} in {v:.0%}" for name, v in zip(risk.CLASSES, share, strict=True) if v > 0)
        rho = c["rank_correlation"].values
        order = [k for k in np.argsort(-np.nan_to_num(np.abs(rho), nan=-1.0)) if np.isfinite(rho[k])][:3]
        ranked = ", ".join(f"{a.paths[k]} ({rho[k]:+.2f})" for k in order) or "-"
        u = [float(c[f"utilisation_{q}"]) for q in ("min", "median", "max")]
        text = " / ".join(utilisation_text(x, (cfg.risk.caution_fraction, 1.0)) if np.isfinite(x) else "-" for x in u)
        lines.append(
            f"| {label} | {text} | {classes} of {spread.attrs['samples']} | {ranked} | {_flip_text(c, a.paths)} |"
        )
    if len(rows) > ASSUMPTION_ROWS:
        lines.append(f"| ... {len(rows) - ASSUMPTION_ROWS} more conditions in assumptions.csv |")
    return lines


def assumptions_csv(cfg: SweepConfig, spread: xr.Dataset) -> str:
    """assumptions.csv: one row per condition: its coordinates, the utilisation's spread, the class shares,
    each assumption's rank correlation, the top one and its flip."""
    dims = list(spread["utilisation_max"].dims)
    cols = labels.flat_columns(spread, dims, ["utilisation_min", "utilisation_median", "utilisation_max"])
    for k, name in enumerate(risk.CLASSES):
        cols[f"share_{name}"] = np.asarray(
            spread["class_share"].isel(risk_class_name=k).transpose(*dims).values
        ).ravel()
    for k, path in enumerate(cfg.assumptions.paths):
        cols[f"rho_{labels.dim_name(path)}"] = np.asarray(
            spread["rank_correlation"].isel(assumption=k).transpose(*dims).values
        ).ravel()
    top = np.asarray(spread["top_assumption"].transpose(*dims).values).ravel()
    cols["top_assumption"] = np.where(top >= 0, np.array(cfg.assumptions.paths)[np.maximum(top, 0)], "")
    cols["flip_value"] = np.asarray(spread["flip_value"].transpose(*dims).values).ravel()
    names = np.array(("", *risk.CLASSES))
    for side in ("below", "above"):
        cols[f"class_{side}_flip"] = names[np.asarray(spread[f"class_{side}_flip"].transpose(*dims).values).ravel() + 1]
    return results.columns_csv(cols)


def _assumption_outputs(cfg: SweepConfig, ds: xr.Dataset, spread: xr.Dataset, out: Path) -> list[Path]:
    """assumptions.csv and assumptions.png (the driving utilisation against each sampled value)."""
    u, values = assumptions.samples_of(ds, cfg.assumptions, cfg.risk.seed_quantile)
    u = u.transpose(..., assumptions.SAMPLE_DIM)
    conds = [d for d in u.dims if d != assumptions.SAMPLE_DIM]
    series = []
    for idx in np.ndindex(*[u.sizes[d] for d in conds]):
        sel = dict(zip(conds, idx, strict=True))
        lab = ", ".join(f"{d}={float(u[d].values[i]):g}" for d, i in sel.items() if u.sizes[d] > 1) or "all"
        series.append((lab, np.asarray(u.isel(sel).values, dtype=float)))
    panels = [
        (labels.axis_label(labels.dim_name(p)), [(lab, values[p], y) for lab, y in series])
        for p in cfg.assumptions.paths
    ]
    return [
        atomic_write_text(out / "assumptions.csv", assumptions_csv(cfg, spread)),
        plots.scatter_panels(
            panels,
            out / "assumptions.png",
            ylabel="driving utilisation",
            levels=[(cfg.risk.caution_fraction, "caution"), (1.0, "unsafe")],
            title=f"{cfg.source}: the driving utilisation over the sampled assumptions",
        ),
    ]


def _seed_summary(cfg: SweepConfig, ds: xr.Dataset, st: xr.Dataset) -> list[str]:
    q = f"P{cfg.risk.seed_quantile * 100:g}"
    lines = [
        "",
        f"## Over {st.attrs['seeds']} turbulence seeds",
        "",
        f"Each condition's class is that of the {q} over seeds of its largest utilisation ([risk] seed_quantile);",
        "exceedance: the share of seeds beyond the limit with its 95 % Clopper-Pearson interval; Gumbel: fit of",
        "the per-seed peaks (mode = most probable maximum). Also in seed_statistics.csv / .nc.",
        "",
        f"| condition | class ({q}) | peak tension P50 / P90 / Gumbel mode [N] | P(tension exceeded) | "
        "peak offset P90 [m] | P(offset exceeded) | mechanism (most common over its caution / unsafe seeds) |",
        "|---|---|---|---|---|---|---|",
    ]
    common = mechanism.most_common(ds, seeds.SEED_DIM) if "mechanism" in ds else None

    def p(c, k):
        return f"{float(c[f'exceed_{k}']):.2f} [{float(c[f'exceed_{k}_lo']):.2f}, {float(c[f'exceed_{k}_hi']):.2f}]"

    for lab, sel in _conditions(ds):
        c = st.sel(sel) if sel else st
        t = "peak_main_tension_n"

        lines.append(
            f"| {lab} | {risk.CLASSES[int(c['risk_class'])]} | {float(c[t + '_p50']):.0f} / {float(c[t + '_p90']):.0f} / "
            f"{float(c[t + '_gumbel_mode']):.0f} | {p(c, 'tension')} | {float(c['peak_abs_offset_m_p90']):.1f} | {p(c, 'offset')} | "
            f"{_common_text(common, sel, ds.sizes[seeds.SEED_DIM])} |"
        )
    return lines


def _common_text(common, sel: dict, n_seeds: int) -> str:
    if common is None:
        return "-"
    mech, kind, count = (x.sel(sel) if sel else x for x in common)
    if int(count) == 0:
        return "-"
    return f"{mechanism.label(int(mech), int(kind))} ({int(count)} of {n_seeds} seeds)"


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
    counts = {c: int((ds["risk_class"] == i).sum()) for i, c in enumerate(risk.CLASSES)}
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
        f"- risk classes: {counts}",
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
            f"| {_label(ds, sel)} | {risk.CLASSES[c]} | {drv} | {u} | {flat['peak_main_tension_n'].values[i]:.0f} | "
            f"{flat['steady_main_tension_n'].values[i]:.0f} | {flat['peak_abs_offset_m'].values[i]:.1f} | "
            f"{flat['min_knot_height_m'].values[i]:.1f} | {flat['max_pitch_excursion_deg'].values[i]:.2f} | "
            f"{_mechanism_text(flat, i)} |"
        )
    judged, note, st = _judged(cfg, ds) if view is None else view
    if not judged["risk_class"].dims:  # seeds are the only axis: one condition, no envelope
        lines += ["", f"One condition: {risk.CLASSES[int(judged['risk_class'])]}{note}."]
    else:
        lines += _envelope_lines(judged, note)
    lines += _mechanism_lines(cfg, ds, flat)
    if cfg.assumptions is not None:
        spread = assumptions.statistics(ds, cfg.assumptions, cfg.risk) if spread is None else spread
        lines += _assumption_lines(cfg, spread)
    if st is not None:
        lines += _seed_summary(cfg, ds, st)
    bad = flat.where(flat["status"] != Status.OK, drop=True)
    if bad.sizes.get("scenario", 0):
        lines += ["", "## Scenarios flagged (not status ok)", ""]
        for i in range(min(20, bad.sizes["scenario"])):
            sel = {d: float(bad[d].values[i]) for d in dims}
            st = Status(int(bad["status"].values[i])).label
            lines.append(f"- {_label(ds, sel)}: {st} from t = {bad['first_bad_time_s'].values[i]:.2f} s")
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
        paths += _seed_outputs(cfg, ds, st, out)
    spread = assumptions.statistics(ds, cfg.assumptions, cfg.risk) if cfg.assumptions is not None else None
    if spread is not None:
        paths += _assumption_outputs(cfg, ds, spread, out)
    write_s = time.perf_counter() - t0
    summary = summary_markdown(cfg, ds, view, write_s, spread)
    paths.append(atomic_write_text(out / "summary.md", summary))  # last: it times them
    return paths


def _conditions(ds: xr.Dataset):
    """(label, sel) of every condition: each cell of the axes other than the seed."""
    other = [d for d in ds["risk_class"].dims if d != seeds.SEED_DIM]
    for idx in np.ndindex(*[ds.sizes[d] for d in other]):
        sel = {d: float(ds[d].values[i]) for d, i in zip(other, idx, strict=True)}
        yield _label(ds, sel), sel


def _seed_outputs(cfg: SweepConfig, ds: xr.Dataset, st: xr.Dataset, out: Path) -> list[Path]:
    """seed_statistics.nc / .csv and exceedance curves of peak tension and offset per condition."""
    conds = list(_conditions(ds))
    along = risk.envelope_dim(st) if st["risk_class"].dims else None  # the colour of many lines
    panels = [
        (labels.axis_label(name), [(lab, ds[name].sel(sel).values) for lab, sel in conds], limit)
        for name, limit in (
            ("peak_main_tension_n", cfg.risk.allowed_tension_n),
            ("peak_abs_offset_m", cfg.risk.max_offset_m),
        )
    ]
    return [
        results.write_netcdf(st, out / "seed_statistics.nc"),
        atomic_write_text(out / "seed_statistics.csv", results.condition_table_csv(st)),
        plots.exceedance(
            panels,
            out / "exceedance.png",
            title=f"{cfg.source}: {st.attrs['seeds']} seeds per condition",
            shade=(labels.axis_label(along), [sel[along] for _, sel in conds]) if along else None,
        ),
    ]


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
    e = ds[sensitivity.elasticity_name("main_tension_n")].sel(rest)
    names = [str(n) for n in ds["parameter"].values]
    for u in cfg.sensitivity.tornado_speeds_m_s:
        panels = {}
        for o in sensitivity.OUTPUTS:
            values = ds[sensitivity.elasticity_name(o)].sel(rest).sel(speed_m_s=u).values
            panels[labels.quantity(o).replace("_", " ")] = dict(zip(names, values.tolist(), strict=True))
        paths.append(
            plots.tornado(
                panels,
                out / f"tornado_{u:g}ms.png",
                xlabel="elasticity d ln y / d ln c",
                title=f"steady outputs' elasticities, wind {u:g} m/s{where}",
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


def _stability_view(ds: xr.Dataset) -> tuple[xr.Dataset, str]:
    """The points the plots show: the vertical wind nearest 0, every other non-speed axis at its first value."""
    rest = {d: ds[d].values[0] for d in ds["converged"].dims if d not in ("speed_m_s", "vertical_m_s")}
    if "vertical_m_s" in ds.dims:
        rest["vertical_m_s"] = ds["vertical_m_s"].values[np.argmin(np.abs(ds["vertical_m_s"].values))]
    where = "".join(f", {d} {float(v):g}" for d, v in rest.items())
    return ds.sel(rest), where


def _mode_name(view: xr.Dataset, j: int) -> str:
    """``3 cable_transverse`` from the mode's label at the first wind (the line starts there)."""
    code = int(view["label"].isel(mode=j).values.ravel()[0])
    return f"{j} {stability.SHARES[code] if code >= 0 else '?'}"


def _mode_line(s: xr.Dataset, j: int) -> str:
    """``3 cable_transverse (ζ = 0.004, 9.7 Hz)`` of mode j at one grid point."""
    m = s.isel(mode=j)
    code = int(m["label"])
    zig = ", under-resolved" if int(m["under_resolved"]) else ""
    kind = stability.SHARES[code] if code >= 0 else "?"
    return f"{j} {kind} (ζ = {float(m['damping_ratio']):.3g}, {float(m['frequency_hz']):.4g} Hz{zig})"


def _quasi_steady_caveat(s: xr.Dataset, j: int, hull_m: float) -> str:
    """For a growing mode too fast for the quasi-steady aerodynamics: its reduced frequency and what
    that means (docs/model.md §17); else ''."""
    k = stability.reduced_frequency(float(s["frequency_hz"].isel(mode=j)), float(s["speed_m_s"]), hull_m)
    if not (np.isfinite(k) and k > stability.QUASI_STEADY_MAX_REDUCED_FREQUENCY):  # (no wind: no aerodynamics)
        return ""
    return (
        f" — its reduced frequency ωL/2V = {k:.3g} lies far outside the quasi-steady aerodynamics of §3–4 "
        "(tables for k below ~1): a limit of the model, not a prediction (docs/model.md §17)"
    )


def stability_markdown(cfg: SweepConfig, ds: xr.Dataset) -> str:
    """summary.md of a stability run: what was linearised, the fastest mode against the step, and
    one line per grid point with a growing mode or one damped below zeta_min."""
    zmin = float(ds.attrs["zeta_min"])
    hull_m = float(cfg.sweep.params.balloon.length_m)
    dims = list(ds["converged"].dims)
    flat = ds.stack(point=dims)
    view, where = _stability_view(ds)
    dt = cfg.sweep.sim.dt_s
    lim = float(ds["rk4_dt_limit_s"].min())
    est = float(ds["rk4_dt_estimate_s"].min())
    lines = [
        f"# Stability: {cfg.source}",
        "",
        f"{int(ds['converged'].size)} steady winds, {ds.sizes['mode']} modes each (one per conjugate pair, "
        "tracked along wind speed by eigenvector overlap; docs/model.md §17).",
        f"Linearised on the branch each steady state sits on (its pivot, taut segments){'' if not ds.attrs['smooth'] else ', smooth options on'}.",
        "",
        "## Step size",
        "",
        f"Fastest eigenvalue |λ| = {float(ds['max_rate_rad_s'].max()):.6g} rad/s (the highest axial cable mode): RK4 is "
        f"stable for dt <= {lim:.4g} s; the pre-flight estimate 2.8 / (2 c / l_u) gives {est:.4g} s "
        f"({est / lim:.3f} of it). This file's dt_s = {dt:g} s is {dt / lim:.2f} of the eigenvalue limit"
        + (" — **beyond it: the run would be unstable**." if dt > lim else "."),
        "",
        f"## Modes damped below ζ_min = {zmin:g} or growing",
        "",
    ]
    flagged = 0
    for i in range(flat.sizes["point"]):
        s = flat.isel(point=i)
        at = ", ".join(f"{d} {float(s[d]):g}" for d in dims)
        if not int(s["converged"]):
            lines.append(
                f"- {at}: **steady state not converged** (residual {float(s['residual']):.2e}), not linearised"
            )
            flagged += 1
            continue
        z = s["damping_ratio"].values
        bad = (z < zmin) & (s["neutral"].values == 0) & np.isfinite(z)
        parts = []
        if int(s["neutral"].sum()):
            parts.append(
                f"{int(s['neutral'].sum())} modes neutral (no wind, so no aerodynamic damping: |V|V drag has "
                "zero slope at V = 0)"
            )

        coarse = s["under_resolved"].values == 1
        growing = [_mode_line(s, j) + _quasi_steady_caveat(s, j, hull_m) for j in np.nonzero(bad & (z < 0))[0]]
        light = np.nonzero(bad & (z >= 0) & ~coarse)[0]
        if growing:
            parts.append("**growing**: mode " + "; ".join(growing))
        elif int(s["any_growing"]):
            parts.append("**growing**: an eigenvalue outside the tracked modes (a pair split into two real ones)")
        if light.size:
            least = light[np.argmin(z[light])]
            parts.append(
                f"{light.size} mode{'s' if light.size > 1 else ''} below ζ_min, the least {_mode_line(s, least)}"
            )
        if np.any(bad & coarse):
            parts.append(
                f"{int(np.sum(bad & coarse))} under-resolved cable modes below it (a discretisation property, §17)"
            )
        flagged_here = bool(growing) or bool(light.size) or bool(int(s["any_growing"]))
        if parts:
            lines.append(f"- {at}: " + ". ".join(parts))
            flagged += flagged_here
    if not flagged:
        lines.append("none")
    lines += [
        "",
        f"## Least-damped mode against wind{where}",
        "",
        "| speed [m/s] | mode | ζ | f [Hz] |",
        "|---|---|---|---|",
    ]
    for k, u in enumerate(view["speed_m_s"].values):
        j = int(view["least_damped_mode"].values.ravel()[k])
        z = float(view["least_damped_zeta"].values.ravel()[k])
        if not np.isfinite(z):
            lines.append(f"| {u:g} | not converged | | |")
            continue
        f = float(view["frequency_hz"].isel(mode=j).values.ravel()[k]) if j >= 0 else np.nan
        lines.append(f"| {u:g} | {_mode_name(view, j) if j >= 0 else 'untracked'} | {z:.4g} | {f:.4g} |")
    return "\n".join(lines) + "\n"


def write_stability(cfg: SweepConfig, ds: xr.Dataset, out: Path) -> list[Path]:
    """modes.nc, modes.csv, summary.md, frequency and damping against wind, the root locus and a
    tornado of the low modes' damping derivatives per tornado speed."""
    out = ensure_dir(out)
    view, where = _stability_view(ds)
    n_low = min(cfg.stability.modes, ds.sizes["mode"])
    speed = view["speed_m_s"].values
    paths = [
        results.write_netcdf(ds, out / "modes.nc"),
        atomic_write_text(out / "modes.csv", results.stability_csv(ds)),
        atomic_write_text(out / "summary.md", stability_markdown(cfg, ds)),
    ]
    if cfg.text:
        paths.append(atomic_write_text(out / "sweep.toml", cfg.text))
    low = [
        (
            _mode_name(view, j),
            view["frequency_hz"].isel(mode=j).values.ravel(),
            view["damping_ratio"].isel(mode=j).values.ravel(),
        )
        for j in range(n_low)
    ]
    zmin = float(ds.attrs["zeta_min"])
    paths.append(
        plots.modes_vs_wind(
            speed,
            low,
            out / "modes_vs_wind.png",
            zeta_min=zmin,
            title=f"{cfg.source}: the {n_low} slowest modes{where}",
        )
    )
    lam = (view["eigenvalue_real"] + 1j * view["eigenvalue_imag"]).transpose("speed_m_s", "mode").values
    paths.append(
        plots.root_locus(
            speed,
            lam.reshape(len(speed), -1),
            out / "root_locus.png",
            zeta_min=zmin,
            title=f"{cfg.source}: eigenvalues{where}",
        )
    )
    if "damping_ratio_gradient" in ds:
        names = [str(n) for n in ds["parameter"].values]
        scale = ds["parameter_value"].values
        for u in cfg.stability.tornado_speeds_m_s:
            g = view["damping_ratio_gradient"].sel(speed_m_s=u)
            panels = {
                _mode_name(view, j): dict(zip(names, (g.isel(mode=j).values.ravel() * scale).tolist(), strict=True))
                for j in range(n_low)
            }
            paths.append(
                plots.tornado(
                    panels,
                    out / f"tornado_damping_{u:g}ms.png",
                    xlabel="c dζ/dc (change of ζ per relative change of c)",
                    title=f"the slowest modes' damping ratios: derivatives, wind {u:g} m/s{where}",
                )
            )
    return paths


def calibration_json(result: calibration.FitResult) -> str:
    """The fit as strict JSON: values, standard errors, correlations (null where undefined), flags."""

    def clean(a):
        a = np.asarray(a, dtype=float)
        return [None if not np.isfinite(x) else float(x) for x in a.ravel()] if a.ndim else float(a)

    corr = np.asarray(result.correlation, dtype=float)
    doc = {
        "parameters": [
            {
                "path": n,
                "nominal": float(result.nominal[i]),
                "fitted": float(result.values[i]),
                "std_error": None if not np.isfinite(result.std_error[i]) else float(result.std_error[i]),
                "at_bound": bool(result.at_bound[i]),
            }
            for i, n in enumerate(result.names)
        ],
        "correlation": [[None if not np.isfinite(x) else float(x) for x in row] for row in corr],
        "cost_before": float(result.cost_before),
        "cost_after": float(result.cost_after),
        "starts": [
            {"start": clean(s), "fitted": clean(f), "cost": None if not np.isfinite(c) else float(c)}
            for s, f, c in zip(result.start_values, result.start_fits, result.start_costs, strict=True)
        ],
        "unidentified_combinations": result.unidentified,
        "steady_states_converged": result.converged,
    }
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def calibration_markdown(cfg: SweepConfig, result: calibration.FitResult) -> str:
    """summary.md of a calibration: the fitted values with standard errors, per-target residuals,
    what could not be fitted or separated."""
    c = cfg.calibration
    lines = [
        f"# Calibration: {cfg.source}",
        "",
        f"{len(c.free)} free parameters, {len(c.targets)} targets, {len(c.series)} series, {c.starts} starts (Levenberg-Marquardt; "
        f"costs {', '.join(f'{x:.4g}' for x in result.start_costs)}). Cost ½Σr² {result.cost_before:.4g} -> "
        f"{result.cost_after:.4g} (r = (model - value) / sd). A fit, not a validation (docs/model.md §18).",
        "",
        "| parameter | nominal | fitted | standard error | note |",
        "|---|---|---|---|---|",
    ]
    for i, n in enumerate(result.names):
        se = result.std_error[i]
        note = "**at its bound**" if result.at_bound[i] else ""
        lines.append(
            f"| {n} | {result.nominal[i]:.6g} | {result.values[i]:.6g} | {se:.3g} | {note} |"
            if np.isfinite(se)
            else f"| {n} | {result.nominal[i]:.6g} | {result.values[i]:.6g} | not identified | {note} |"
        )
    if c.targets:
        lines += ["", "| target | value ± sd | before | after | r after |", "|---|---|---|---|---|"]
    for k, t in enumerate(c.targets):
        r = (result.after[k] - t.value) / t.sd
        lines.append(
            f"| {t.name} | {t.value:.6g} ± {t.sd:.3g} | {result.before[k]:.6g} | {result.after[k]:.6g} | {r:+.2f} |"
        )
    if c.series:
        lines += ["", "| series | samples | rms r before | rms r after | max abs r after |", "|---|---|---|---|---|"]
        rms = {k: _series_rms(c, pred) for k, pred in (("before", result.before), ("after", result.after))}
        worst = [np.max(np.abs(r)) for r in _series_residuals(c, result.after)]
        for j, s in enumerate(c.series):
            lines.append(
                f"| {s.name} | {s.value.size} | {rms['before'][j]:.3g} | {rms['after'][j]:.3g} | {worst[j]:.3g} |"
            )
    best = np.isfinite(result.start_costs) & (result.start_costs <= result.cost_after * (1 + 1e-6) + 1e-12)
    spread = np.ptp(result.start_fits[best], axis=0) > 1e-3 * np.maximum(np.abs(result.values), 1e-12)
    others = int(np.sum(~best))
    lines += [""]
    if best.sum() > 1 and spread.any():
        lines.append(
            f"{int(best.sum())} starts reached the lowest cost at different values of "
            f"{', '.join(n for n, x in zip(result.names, spread, strict=True) if x)}: a valley, not a point "
            "(see below)."
        )
    if others:
        lines.append(f"{others} start(s) ended in a higher local minimum (calibration.json lists every start).")
    if result.unidentified:
        lines += ["", "## Not identified", ""]
        for combo in result.unidentified:
            lines.append(
                "- the targets cannot separate the combination "
                + " ".join(f"{w:+.2f} {n}" for n, w in combo.items())
                + " (relative changes; a near-zero singular value of the normalised Jacobian)"
            )
    if not result.converged:
        lines += ["", "**A steady state at the fitted values did not converge**: the values are not trustworthy."]
    return "\n".join(lines) + "\n"


def _series_residuals(c: calibration.CalibrationConfig, pred: np.ndarray) -> list[np.ndarray]:
    """Each series' normalised residuals (model - sample) / sd of the model values ``pred``."""
    return [(pred[part] - s.value) / s.sd for s, part in zip(c.series, c.series_slices(), strict=True)]


def _series_rms(c: calibration.CalibrationConfig, pred: np.ndarray) -> list[float]:
    """Each series' rms normalised residual (:func:`_series_residuals`)."""
    return [float(np.sqrt(np.mean(r**2))) for r in _series_residuals(c, pred)]


def _series_files(s: calibration.Series, before: np.ndarray, after: np.ndarray, stem: Path, source: str) -> list[Path]:
    """series_<k>.csv and .png of one record: time, wind, the record and the model before and after
    the fit, in the record's columns (history.csv's)."""
    column = s.quantity
    t = s.start_s + np.arange(s.value.size) * s.dt_s
    header = ["time_s", *records.RECORD_WIND, column, f"{column}_before", f"{column}_after"]  # a record itself
    cols = (t, s.wind[:, 0], s.wind[:, 1], s.value, before, after)
    rows = ([f"{v:.10g}" for v in row] for row in zip(*cols, strict=True))
    return [
        atomic_write_text(stem.with_suffix(".csv"), results._csv(header, rows)),
        plots.record_fit(
            t,
            s.wind,
            s.value,
            {"model before": before, "model after": after},
            stem.with_suffix(".png"),
            ylabel=column,
            title=f"{source}: {s.name} (sd {s.sd:.3g})",
        ),
    ]


def fitted_toml(parsed: dict, fitted_system: dict, target_winds: dict | None = None) -> str:
    """fitted.toml (tomli-w): the fitted [system], the [integration] it was fitted with and the file's
    grid (its [axes], its plain [wind] keys, or, for a file that gives none, ``target_winds``: the
    speed_m_s and vertical_m_s lists of its targets), so that it is a whole sweep file every command accepts."""
    doc = {"system": fitted_system}
    if "integration" in parsed:
        doc["integration"] = parsed["integration"]
    wind = {k: v for k, v in parsed.get("wind", {}).items() if not isinstance(v, dict)}
    if "axes" in parsed:
        doc["axes"] = parsed["axes"]
    elif "speed_m_s" not in wind:
        wind.update(target_winds or {})
    if wind:
        doc["wind"] = wind
    head = "# fitted by balloonjax calibrate: standard errors and correlations in calibration.json\n"
    return head + tomli_w.dumps(doc)


def _target_winds(cfg: SweepConfig) -> dict[str, list[float]]:
    """The speeds and verticals the file's grid sweeps (a calibration file without one: its targets')."""
    return {a.path[5:]: list(a.values) for a in cfg.sweep.axes if a.path in ("wind.speed_m_s", "wind.vertical_m_s")}


def write_calibration(cfg: SweepConfig, result: calibration.FitResult, out: Path) -> list[Path]:
    """calibration.json, residuals.csv, fitted.toml (a [system] every command accepts), summary.md and
    residuals.png (normalised residual of each target before and after, each series' rms); per series
    series_<k>.csv (record, model before and after, in the record's columns) and series_<k>.png."""
    import tomllib

    out = ensure_dir(out)
    c = cfg.calibration
    header = ["target", "quantity", "speed_m_s", "vertical_m_s", "over", "value", "sd", "before", "after"]
    rows = [
        [
            t.name,
            t.quantity,
            t.wind[0],
            t.wind[1],
            "" if t.over is None else f"{t.over[0]:g}/{t.over[1]:g}",
            t.value,
            t.sd,
        ]
        + [f"{result.before[k]:.10g}", f"{result.after[k]:.10g}"]
        for k, t in enumerate(c.targets)
    ]
    parsed = tomllib.loads(cfg.text) if cfg.text else {}
    system = parsed.get("system", {"preset": cfg.sweep.system})
    fitted = calibration.fitted_system(
        system, calibration.fitted_params(cfg.sweep.params, c, result.values), result.names
    )
    paths = [
        atomic_write_text(out / "calibration.json", calibration_json(result)),
        atomic_write_text(out / "residuals.csv", results._csv(header, rows)),
        atomic_write_text(out / "fitted.toml", fitted_toml(parsed, fitted, _target_winds(cfg))),
        atomic_write_text(out / "summary.md", calibration_markdown(cfg, result)),
    ]
    names = [t.name for t in c.targets] + [f"{s.name} (rms)" for s in c.series]
    sd = np.array([t.sd for t in c.targets])
    value = np.array([t.value for t in c.targets])
    bars = {}
    for label, pred in (("before", result.before), ("after", result.after)):
        r = list((pred[: len(c.targets)] - value) / sd) + _series_rms(c, pred)
        bars[label] = dict(zip(names, r, strict=True))
    for k, (s, part) in enumerate(zip(c.series, c.series_slices(), strict=True)):
        paths += _series_files(s, result.before[part], result.after[part], out / f"series_{k}", cfg.source)
    paths.append(
        plots.tornado(
            bars,
            out / "residuals.png",
            xlabel="(model - value) / sd",
            title=f"{cfg.source}: targets before and after the fit",
        )
    )
    return paths
