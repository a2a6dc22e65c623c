"""A seed sweep's report: the statistics per condition (summary.md section, seed_statistics.nc / .csv,
exceedance plots)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import plots, results
from balloonjax.io.config import SweepConfig
from balloonjax.io.files import atomic_write_text
from balloonjax.io.report.common import selection_label
from balloonjax.studies import labels, mechanism, risk, seeds


def seed_summary_lines(cfg: SweepConfig, ds: xr.Dataset, st: xr.Dataset) -> list[str]:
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


def _conditions(ds: xr.Dataset):
    """(label, sel) of every condition: each cell of the axes other than the seed."""
    other = [d for d in ds["risk_class"].dims if d != seeds.SEED_DIM]
    for idx in np.ndindex(*[ds.sizes[d] for d in other]):
        sel = {d: float(ds[d].values[i]) for d, i in zip(other, idx, strict=True)}
        yield selection_label(ds, sel), sel


def write_seed_outputs(cfg: SweepConfig, ds: xr.Dataset, st: xr.Dataset, out: Path) -> list[Path]:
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
