"""The assumption study's report: its summary.md section, assumptions.csv and assumptions.png (docs/model.md
§21)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import plots, results
from balloonjax.io.config import SweepConfig
from balloonjax.io.files import atomic_write_text
from balloonjax.io.report.common import utilisation_text
from balloonjax.studies import assumptions, labels, risk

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


def assumption_lines(cfg: SweepConfig, spread: xr.Dataset) -> list[str]:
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


def write_assumptions(cfg: SweepConfig, ds: xr.Dataset, spread: xr.Dataset, out: Path) -> list[Path]:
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
