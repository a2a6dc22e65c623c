"""What ``balloonjax climate`` writes (docs/model.md §22): climate.nc, climate.csv, climate.md and plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import plots, results
from balloonjax.io.files import atomic_write_text, ensure_dir
from balloonjax.studies import climate as C
from balloonjax.studies import labels, risk
from balloonjax.studies import site as site_study
from balloonjax.studies.site import SiteConfig


def climate_csv(site: xr.Dataset) -> str:
    """climate.csv: one row per swept condition (the long-term inputs)."""
    dims = ["speed_m_s", "turbulence_intensity"]
    names = [k for k in site.data_vars if site[k].dims == tuple(dims)]
    return results.columns_csv(labels.flat_columns(site, dims, names))


def climate_markdown(source: str, sweep_dir: Path, site: xr.Dataset, cfg: SiteConfig) -> str:
    a = site.attrs
    c = cfg.climate
    speeds = (
        f"Weibull k = {c.weibull_k:g}, A = {c.weibull_a_m_s:g} m/s"
        if c.is_weibull
        else f"a table of {len(c.speeds_m_s)} speeds ({min(c.speeds_m_s):g}-{max(c.speeds_m_s):g} m/s)"
    )
    inten = {
        "fixed": f"fixed {c.intensity:g}",
        "iec": f"IEC NTM, I_ref = {c.i_ref:g}",
        "lognormal": f"lognormal, mean {c.intensity:g}, sd {c.intensity_sd:g}",
    }[c.intensity_model]
    lines = [
        f"# Site climate: `{source}` on `{sweep_dir}`",
        "",
        f"- climate: {speeds}; intensity {inten}; a run stands for {c.period_s:g} s, {c.hours_per_year:g} h deployed "
        f"a year ({a['periods_per_year']:.0f} periods); docs/model.md §22. The speeds are those at the sweep's "
        "reference height (`wind.ref_height_m`, the knot's 1 km by default), not a mast's; IEC's intensity is its "
        "90 % quantile, used as the intensity",
        f"- the sweep covers {a['covered_mass']:.2%} of the climate's probability; "
        f"**{a['uncovered_mass']:.2%} lies outside its speeds or intensities** ({a['tail_mass']:.3%} above them, "
        "where the largest loads come from): reported, never extrapolated. The operability is over the covered part; "
        "the return levels and the damage integrate it alone, so they are lower bounds by what it adds"
        + (
            f"; {a['extremes_dropped_mass']:.2%} more is left out of the extremes (conditions with < 2 ok seeds)"
            if a["extremes_dropped_mass"] > 1e-12
            else ""
        ),
        "",
        "## Operability",
        "",
        f"- probability that a period is within every limit: **{a['operability']:.4f}** "
        f"[{a['operability_lo']:.4f}, {a['operability_hi']:.4f}] (each condition's share of seeds within; 5-95 % from "
        "its Jeffreys posterior)",
        f"- expected downtime {a['downtime_hours_per_year']:.0f} h a year [{a['downtime_hours_per_year_lo']:.0f}, "
        f"{a['downtime_hours_per_year_hi']:.0f}] (the upper end counts the uncovered mass as down)",
        "- downtime by cause: "
        + ", ".join(
            f"{k.replace('_', ' ')} {a[f'downtime_share_{k}']:.0%}" for k in (*risk.LIMITS, "ground_contact", "not_ok")
        ),
        f"- operating limit: {a['operating_limit_note']}",
        "",
        "## Long-term extremes",
        "",
        "| quantity | " + " | ".join(f"{y:g}-year" for y in cfg.return_years) + " |",
        "|---|" + "---|" * len(cfg.return_years),
    ]
    for name in ("peak_main_tension_n", "peak_anchor_tension_n", "peak_abs_offset_m"):
        cells = [
            (f"{float(v):.4g}" if ok else f">= {float(v):.4g} (not determined)")
            + f" [{float(lo):.4g}, {float(hi):.4g}]"
            for v, lo, hi, ok in zip(
                site[f"{name}_return_level"].values,
                site[f"{name}_return_level_lo"].values,
                site[f"{name}_return_level_hi"].values,
                site[f"{name}_return_level_determined"].values,
                strict=True,
            )
        ]
        lines.append(f"| {labels.axis_label(name)} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "The T-year level is exceeded by a period with probability 1 / (T N) (IEC 61400-1 Annex G), from the "
        "per-condition Gumbel fits of the period maxima interpolated between the swept conditions and summed over "
        "the climate (brackets: 5-95 % over a bootstrap of the seeds; the maxima include each run's ramp-in); "
        '"not determined": the climate above the sweep alone exceeds 1 / (T N). return_levels.png sets them '
        "against the per-seed maxima's own (empirical) curve.",
        f"- environmental contour (IFORM, {cfg.contour_years:g} years, reliability index "
        f"{a['contour_reliability_index']:.3f}): "
        f"speeds up to {float(np.nanmax(site['contour_speed_m_s'])):.2f} m/s (contour.png, with the sweep's grid); "
        f"{a['contour_points_covered']} of its {site.sizes['contour_point']} points lie inside the sweep. Design "
        f"conditions (the P{a['design_fractile'] * 100:g} of the period maximum, largest along the contour inside the "
        "sweep; ASSUMPTION, docs/model.md §22):",
        *(
            f"  - {labels.axis_label(name)}: {a[f'{name}_design_level']:.5g} at {a[f'{name}_design_speed_m_s']:.2f} "
            f"m/s, intensity {a[f'{name}_design_intensity']:.3f}"
            if np.isfinite(a[f"{name}_design_level"])
            else f"  - {labels.axis_label(name)}: not determined (no contour point inside the sweep)"
            for name in site_study.EXTREMES
        ),
        "",
        "## Fatigue",
        "",
        f"- T-N curve n R^m = a_D, m = {a['fatigue_m']:g}, a_D = {a['fatigue_a_d']:.4g}, R = tension range / breaking "
        "load (ASSUMPTION: polyester rope, API RP 2SM; give the tether's own in [fatigue])",
        *(
            f"- {what}: annual damage {a[f'{name}_annual_damage']:.3g}, life {_years(a[f'{name}_life_years'])}"
            for what, name in (("main-node tension", "main_tension_n"), ("winch tension", "anchor_tension_n"))
        ),
        f"- counted from {a['fatigue_transient_s']:g} s of each run (after the wind's ramp and its settling), "
        f"{a['fatigue_counted_s']:g} s scaled to the {c.period_s:g} s period; {a['fatigue_runs_left_out']} runs not ok "
        "left out; the life is an upper bound by the climate above the sweep",
        f"- {a['fatigue_note']}",
        "",
    ]
    return "\n".join(lines)


def _years(v: float) -> str:
    if np.isnan(v):
        return "not determined (a condition with no ok run carries climate mass)"
    return "unlimited (no load cycles)" if np.isinf(v) else f"{v:.3g} years"


def write_site(source: str, sweep_dir: Path, site: xr.Dataset, cfg: SiteConfig, out: Path) -> list[Path]:
    """climate.nc, climate.csv, climate.md and the plots into ``out``."""
    out = ensure_dir(out)
    paths = [
        results.write_netcdf(site, out / "climate.nc"),
        atomic_write_text(out / "climate.csv", climate_csv(site)),
    ]
    c = cfg.climate
    u, _, w = C.points(c)
    speed_mass = w.sum(axis=1)
    paths.append(
        plots.return_levels(
            [
                (
                    labels.axis_label(n),
                    site["curve_years"].values,
                    site[f"{n}_curve"].values,
                    site[f"{n}_curve_lo"].values,
                    site[f"{n}_curve_hi"].values,
                    site[f"{n}_curve_empirical"].values,
                )
                for n in ("peak_main_tension_n", "peak_abs_offset_m")
            ],
            out / "return_levels.png",
            title=f"{source}: long-term return levels",
        )
    )
    ok = site["seeds_within_limits"] / site["seeds"]
    paths.append(
        plots.operability(
            site["speed_m_s"].values,
            [
                (f"intensity {float(i):g}", ok.isel(turbulence_intensity=k).values)
                for k, i in enumerate(site["turbulence_intensity"].values)
            ],
            u[:, 0],
            speed_mass,
            out / "operability.png",
            title=f"{source}: share of seeds within every limit, and the climate's speeds",
        )
    )
    paths.append(
        plots.contour(
            site["contour_speed_m_s"].values,
            site["contour_intensity"].values,
            site["speed_m_s"].values,
            site["turbulence_intensity"].values,
            out / "contour.png",
            title=f"{source}: {cfg.contour_years:g}-year IFORM contour and the swept conditions",
            design=[
                (f"design: {name}", site.attrs[f"{name}_design_speed_m_s"], site.attrs[f"{name}_design_intensity"])
                for name in site_study.EXTREMES
            ],
        )
    )
    paths.append(
        plots.heatmap(
            site["main_tension_n_damage_per_period"].values.T,
            site["speed_m_s"].values,
            site["turbulence_intensity"].values,
            xlabel=labels.axis_label("speed_m_s"),
            ylabel="turbulence intensity",
            title=f"{source}: main-node tension damage per period (Miner sum, mean over seeds)",
            cbar="damage per period",
            path=out / "damage.png",
        )
    )
    paths.append(atomic_write_text(out / "climate.md", climate_markdown(source, sweep_dir, site, cfg)))
    return paths
