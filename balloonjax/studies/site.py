"""A finished seed sweep weighted by a site climate (docs/model.md §22): the conditions' short-term
statistics gathered from the sweep's Dataset, then operability, long-term extremes, the environmental
contour and fatigue (:mod:`balloonjax.studies.climate`), as one labelled Dataset."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import xarray as xr

from balloonjax.errors import ParameterError
from balloonjax.studies import climate as C
from balloonjax.studies import risk, seeds, sweep

EXTREMES = ("peak_main_tension_n", "peak_anchor_tension_n", "peak_abs_offset_m")
FATIGUE_HISTORIES = sweep.FATIGUE_HISTORIES
RETURN_YEARS = (1.0, 10.0, 50.0)
CURVE_YEARS = np.geomspace(0.1, 1000.0, 25)  # return periods of the return-level curve [years]
BOUNCE_PERIOD_S = 4.4  # the full system's bounce (docs/model.md §20): the fastest mode a history must resolve
SAMPLES_PER_PERIOD = 8  # ... with at least this many samples per period (a sampled cycle keeps >= 92 % of its range)
AXIAL_MODE_HZ = 4.8  # the first axial mode's cycles need a history of 1 / (4 x this) s
OPERATING_POINTS = 2001  # speeds along which the operating limit is sought
BOOTSTRAP = 100  # bootstrap resamples of the seeds for the return levels' intervals
# ASSUMPTION: the design response on the contour is this fractile of the period maximum (IFORM with the
# environment alone leaves out the short-term variability: DNV-RP-C205 advises a fractile above the median)
DESIGN_FRACTILE = 0.9


@dataclasses.dataclass(frozen=True)
class SiteConfig:
    """A climate, the fatigue curve and what to report (docs/model.md §22)."""

    climate: C.Climate
    fatigue: C.Fatigue = C.Fatigue()
    return_years: tuple[float, ...] = RETURN_YEARS
    contour_years: float = 50.0


def grid_of(ds: xr.Dataset, base_intensity: float) -> C.Grid:
    """The sweep's conditions as a climate grid: a speed axis, an intensity axis or one intensity, and
    seeds; any other axis with more than one value is refused (the climate says nothing about it).
    ``base_intensity``: the sweep's intensity when it is not an axis."""
    dims = ds["risk_class"].dims
    if seeds.SEED_DIM not in dims:
        raise ParameterError(
            "climate: the sweep has no turbulence seeds ([wind.turbulence] seeds): its "
            "conditions have no statistics to weight"
        )
    if "speed_m_s" not in dims or ds.sizes["speed_m_s"] < 2:
        raise ParameterError('climate: the sweep needs a wind speed axis with >= 2 values ("wind.speed_m_s")')
    other = [d for d in dims if d not in ("speed_m_s", "turbulence_intensity", seeds.SEED_DIM) and ds.sizes[d] > 1]
    if other:
        raise ParameterError(
            f"climate: the sweep's axis {other[0]!r} has {ds.sizes[other[0]]} values; a climate "
            "weights speed, intensity and seeds only: run one sweep per value of it"
        )
    inten = ds["turbulence_intensity"].values if "turbulence_intensity" in dims else np.array([base_intensity])
    return C.Grid(np.asarray(ds["speed_m_s"].values, dtype=float), np.atleast_1d(np.asarray(inten, dtype=float)))


def _conditions(ds: xr.Dataset, name: str) -> np.ndarray:
    """A variable as (speeds, intensities, seeds...) with every other axis at its one value."""
    x = ds[name]
    grid_dims = ds["risk_class"].dims
    extra = [d for d in x.dims if d in grid_dims and d not in ("speed_m_s", "turbulence_intensity", seeds.SEED_DIM)]
    x = x.isel({d: 0 for d in extra})
    if "turbulence_intensity" not in x.dims:
        x = x.expand_dims(turbulence_intensity=1, axis=1)
    order = ["speed_m_s", "turbulence_intensity"] + [d for d in x.dims if d == seeds.SEED_DIM]
    rest = [d for d in x.dims if d not in order]
    return np.asarray(x.transpose(*order, *rest).values)


def check_histories(output_dt_s: float) -> str:
    """Refuse a history too coarse for the bounce's load cycles; the note on what it misses."""
    if output_dt_s > BOUNCE_PERIOD_S / SAMPLES_PER_PERIOD:
        raise ParameterError(
            f"fatigue: the sweep's histories (integration.output_dt_s = {output_dt_s:g} s) are too coarse for the "
            f"bounce mode's load cycles ({BOUNCE_PERIOD_S:g} s: output_dt_s <= "
            f"{BOUNCE_PERIOD_S / SAMPLES_PER_PERIOD:g} s); "
            "rerun the sweep with a finer output_dt_s"
        )
    if output_dt_s > 1.0 / (SAMPLES_PER_PERIOD * AXIAL_MODE_HZ):
        return (
            f"histories every {output_dt_s:g} s: the bounce's cycles are counted (sampled: a cycle's range is read "
            f"{100 * (1 - math.cos(math.pi * output_dt_s / BOUNCE_PERIOD_S)):.0f} % short at worst); the "
            f"{AXIAL_MODE_HZ:g} Hz axial mode's are not (they need output_dt_s <= "
            f"{1 / (SAMPLES_PER_PERIOD * AXIAL_MODE_HZ):.3g} s): the damage is a lower bound, the life an upper bound"
        )
    return "histories fine enough for the first axial mode's cycles"


def site_dataset(
    ds: xr.Dataset, cfg: SiteConfig, limits: risk.RiskLimits, base_intensity: float, transient_s: float = 0.0
) -> xr.Dataset:
    """The site's long-term results from a classified seed sweep ``ds`` (docs/model.md §22). ``transient_s``:
    the start of each run that fatigue leaves out (the wind's start and ramp and SETTLE_S after them:
    :func:`transient_of`)."""
    c = cfg.climate
    grid = grid_of(ds, base_intensity)
    mass = C.covered_mass(c, grid)
    if mass <= 0.0:
        raise ParameterError(
            f"climate: none of the climate's probability lies inside the sweep's conditions (speeds "
            f"{grid.speeds_m_s.min():g}-{grid.speeds_m_s.max():g} m/s, intensities "
            f"{', '.join(f'{i:g}' for i in grid.intensities)}): "
            "sweep the climate's speeds and intensities"
        )
    status = _conditions(ds, "status")
    ok_run = status == 0
    within = ok_run & (_conditions(ds, "ground_contact") == 0)
    for k in risk.LIMITS:
        within &= _conditions(ds, f"margin_{k}") > 0
    n = np.full(within.shape[:2], within.shape[-1])
    n_ok = within.sum(axis=-1)
    op = C.operability(c, grid, n_ok, n)
    # each cause's share of the long-term exceedances (a period past two limits counts for both): the
    # limits, a ground contact, and a run that is not ok (counted as outside)
    causes = {k: (_conditions(ds, f"margin_{k}") <= 0) & ok_run for k in risk.LIMITS}
    causes["ground_contact"] = (_conditions(ds, "ground_contact") > 0) & ok_run
    causes["not_ok"] = ~ok_run
    exceed = {k: float(C.long_term_mean(c, grid, v.mean(axis=-1))) for k, v in causes.items()}
    total = sum(exceed.values())
    shares = {k: v / total if total > 0 else 0.0 for k, v in exceed.items()}
    st = seeds.statistics(ds, limits, limits.seed_quantile)
    u_q = _conditions(st, "utilisation_quantile")
    limit_speed, limit_note = _operating_limit(c, grid, u_q, limits.seed_quantile)
    tail = C.tail_mass(c, grid)  # the climate above the sweep's fastest speed or highest intensity

    data, coords = (
        {},
        {
            "speed_m_s": ("speed_m_s", grid.speeds_m_s, {"units": "m/s"}),
            "turbulence_intensity": ("turbulence_intensity", grid.intensities, {"units": "1"}),
            "return_period_years": ("return_period_years", np.asarray(cfg.return_years), {"units": "year"}),
            "curve_years": ("curve_years", CURVE_YEARS, {"units": "year"}),
        },
    )
    cond = ("speed_m_s", "turbulence_intensity")
    data["seeds_within_limits"] = (
        cond,
        n_ok,
        {"units": "1", "description": "seeds whose period stayed within every limit"},
    )
    data["seeds"] = (cond, n, {"units": "1", "description": "seeds per condition (a run not ok counts as outside)"})
    data["utilisation_quantile"] = (
        cond,
        u_q,
        {"units": "1", "description": f"P{limits.seed_quantile * 100:g} over seeds"},
    )
    dropped, fits = 0.0, {}  # each extreme's Gumbel fit per condition (mu, beta)
    for name in EXTREMES:
        maxima = _conditions(ds, name).astype(float)
        maxima = np.where(ok_run, maxima, np.nan)
        mu, beta = fits[name] = seeds.gumbel_fit(maxima, axis=-1)
        dropped = max(dropped, mass - C.long_term_mean(c, grid, np.isfinite(mu) & np.isfinite(beta)))  # < 2 ok seeds
        levels = C.return_levels(c, grid, mu, beta, cfg.return_years)
        # the climate above the sweep exceeds 1 / (T N) per period: the sweep cannot tell that level
        determined = tail < 1.0 / (np.asarray(cfg.return_years) * c.periods_per_year)
        band = C.bootstrap_return_levels(c, grid, maxima, tuple(cfg.return_years), _fit, BOOTSTRAP)
        curve = C.return_levels(c, grid, mu, beta, CURVE_YEARS)
        curve_band = C.bootstrap_return_levels(c, grid, maxima, tuple(CURVE_YEARS), _fit, BOOTSTRAP // 4, seed=1)
        empirical = _empirical_levels(c, grid, maxima, CURVE_YEARS)
        attrs = dict(ds[name].attrs)
        data[f"{name}_gumbel_mu"] = (
            cond,
            mu,
            {**attrs, "description": "Gumbel location of the per-seed period maxima"},
        )
        data[f"{name}_gumbel_beta"] = (cond, beta, {**attrs, "description": "Gumbel scale"})
        data[f"{name}_return_level"] = (
            ("return_period_years",),
            levels,
            {**attrs, "description": "long-term return level"},
        )
        data[f"{name}_return_level_lo"] = (
            ("return_period_years",),
            band[:, 0],
            {**attrs, "description": "5 % (bootstrap over seeds)"},
        )
        data[f"{name}_return_level_hi"] = (("return_period_years",), band[:, 1], {**attrs, "description": "95 %"})
        data[f"{name}_return_level_determined"] = (
            ("return_period_years",),
            determined.astype(np.int8),
            {"units": "1", "description": "0: the climate mass above the sweep exceeds 1 / (T N): a lower bound only"},
        )
        curve_attrs = {
            "units": attrs.get("units", ""),
            "description": f"long-term return level of {name} per curve_years",
        }
        data[f"{name}_curve"] = (("curve_years",), curve, curve_attrs)
        data[f"{name}_curve_lo"] = (("curve_years",), curve_band[:, 0], {**curve_attrs, "description": "5 % band"})
        data[f"{name}_curve_hi"] = (("curve_years",), curve_band[:, 1], {**curve_attrs, "description": "95 % band"})
        data[f"{name}_curve_empirical"] = (
            ("curve_years",),
            empirical,
            {**attrs, "description": "from the per-seed maxima"},
        )
    beta_r = C.reliability_index(c, cfg.contour_years)
    contour_u, contour_i = C.iform_contour(beta_r, *C.climate_inverses(c))
    coords["contour_point"] = ("contour_point", np.arange(contour_u.size))
    data["contour_speed_m_s"] = (
        ("contour_point",),
        contour_u,
        {"units": "m/s", "description": f"IFORM environmental contour of {cfg.contour_years:g} years: mean speed"},
    )
    data["contour_intensity"] = (("contour_point",), contour_i, {"units": "1", "description": "... its intensity"})
    design = _design_conditions(ds, grid, fits, contour_u, contour_i)
    data.update(design.pop("data"))
    fat = _fatigue(ds, cfg, grid, limits, transient_s)
    data.update(fat.pop("data"))
    coords.update(fat.pop("coords"))
    attrs = {
        "title": "balloonjax site climate",
        **{k: float(v) for k, v in op.items()},
        "uncovered_mass": 1.0 - mass,
        "downtime_hours_per_year": (1.0 - op["operability"]) * mass * c.hours_per_year,
        "downtime_hours_per_year_lo": (1.0 - op["operability_hi"]) * mass * c.hours_per_year,
        "downtime_hours_per_year_hi": ((1.0 - op["operability_lo"]) * mass + (1.0 - mass)) * c.hours_per_year,
        "operating_limit_m_s": limit_speed,
        "operating_limit_note": limit_note,
        "tail_mass": tail,
        "extremes_dropped_mass": dropped,
        "contour_years": cfg.contour_years,
        "contour_reliability_index": beta_r,
        "periods_per_year": c.periods_per_year,
        "period_s": c.period_s,
        "hours_per_year": c.hours_per_year,
        **{f"downtime_share_{k}": v for k, v in shares.items()},
        "seed_quantile": limits.seed_quantile,
        **fat.pop("attrs"),
        **design.pop("attrs"),
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _design_conditions(ds, grid: C.Grid, fits: dict, contour_u, contour_i) -> dict:
    """The design condition of each extreme on the IFORM contour: the DESIGN_FRACTILE of its period
    maximum (the conditions' Gumbel fits ``fits``, interpolated bilinearly) along the contour points inside
    the sweep, and the point where it is largest. Points outside the sweep are NaN, never extrapolated."""
    covered = grid.covers(contour_u, contour_i)
    data = {}
    attrs = {"design_fractile": DESIGN_FRACTILE, "contour_points_covered": int(covered.sum())}
    for name in EXTREMES:
        q = seeds.gumbel_quantile(*fits[name], DESIGN_FRACTILE)
        along = grid.interpolate(q, contour_u, contour_i)
        data[f"{name}_design_contour"] = (
            ("contour_point",),
            along,
            {
                **ds[name].attrs,
                "description": f"P{DESIGN_FRACTILE * 100:g} of the period maximum on the contour "
                "(NaN outside the sweep)",
            },
        )
        k = int(np.nanargmax(along)) if np.isfinite(along).any() else -1
        attrs[f"{name}_design_level"] = float(along[k]) if k >= 0 else math.nan
        attrs[f"{name}_design_speed_m_s"] = float(contour_u[k]) if k >= 0 else math.nan
        attrs[f"{name}_design_intensity"] = float(contour_i[k]) if k >= 0 else math.nan
    return {"data": data, "attrs": attrs}


def _fit(maxima):
    return seeds.gumbel_fit(maxima, axis=-1)


def _empirical_levels(c: C.Climate, grid: C.Grid, maxima: np.ndarray, years: np.ndarray) -> np.ndarray:
    """Return levels from the per-seed maxima themselves (P(X > x | condition) = the share of seeds
    above x, interpolated): the Gumbel fits' check, NaN past the seeds' own range."""
    # per-period exceedance of x = sum over conditions of weight x share of its ok seeds above x
    # (long_term_mean of the shares) = sum over every ok seed of its condition's weight / ok seeds, for
    # the seeds above x: one sort of all maxima, O(n log n), instead of a share per condition and level
    finite = np.isfinite(maxima)
    u, i, w = C.points(c)
    per_seed = grid.node_weights(u, i, w) / np.maximum(finite.sum(axis=-1), 1)
    m = maxima[finite]
    ws = np.broadcast_to(per_seed[..., None], maxima.shape)[finite]
    order = np.argsort(m, kind="stable")
    m, cum = m[order], np.cumsum(ws[order])
    levels, first = np.unique(m, return_index=True)  # ascending, each level's first seed
    last = np.concatenate([first[1:], [m.size]]) - 1  # ... and its last
    per_period = cum[-1] - cum[last] if m.size else np.zeros(0)  # the weight of the seeds above each level
    out = np.full(len(years), np.nan)
    for j, y in enumerate(years):
        above = np.flatnonzero(per_period >= 1.0 / (y * c.periods_per_year))
        if above.size and above[-1] + 1 < len(levels) - 1:  # the largest maximum itself is no crossing
            out[j] = levels[above[-1] + 1]
    return out


def _operating_limit(c: C.Climate, grid: C.Grid, u_q: np.ndarray, quantile: float) -> tuple[float, str]:
    """The largest mean speed up to which the seed quantile's utilisation stays below 1 at the climate's
    intensity for that speed (its mean, for a lognormal), along the swept speeds, and how to read it: NaN
    when not even the lowest covered speed is within; the top swept speed "or more" when every swept one
    is; speeds whose climate intensity lies outside the swept ones are skipped, not counted as over."""
    s = np.linspace(grid.speeds_m_s.min(), grid.speeds_m_s.max(), OPERATING_POINTS)
    i, w = C.intensity_nodes(c, s)
    mean_i = i @ w
    if grid.intensities.size == 1:
        mean_i = np.full_like(s, grid.intensities[0])
    u = grid.interpolate(u_q, s, mean_i)
    covered = np.isfinite(u)
    q = f"P{quantile * 100:g}"
    if not covered.any():
        return float("nan"), f"undetermined: the climate's intensities lie outside the swept ones at every speed ({q})"
    s, u = s[covered], u[covered]
    bad = u >= 1.0
    if bad[0]:
        return float("nan"), f"none: the {q} over seeds passes a limit at the lowest covered speed, {s[0]:.3g} m/s"
    if not bad.any():
        return float(
            s[-1]
        ), f"{s[-1]:.3g} m/s or more: the {q} over seeds stays within every limit at every swept speed"
    top = float(s[np.argmax(bad)])
    return top, f"{top:.3g} m/s: the {q} over seeds stays within every limit up to it"


SETTLE_S = 60.0  # fatigue leaves out the wind's start and ramp and this long after them (the ramp's transient)


def transient_of(wind) -> float:
    """The start of a run that fatigue leaves out [s]: the wind's start and ramp, and SETTLE_S after them."""
    return float(wind.start_s) + float(wind.ramp_s) + SETTLE_S


def fatigue_count(cfg: SiteConfig, limits: risk.RiskLimits, transient_s: float) -> C.FatigueCount:
    """How a run's tension is counted for this site (the same per chunk and per sweep)."""
    return C.FatigueCount(cfg.fatigue, limits.breaking_load_n, transient_s, cfg.climate.period_s)


def _counted(ds: xr.Dataset, name: str, count: C.FatigueCount, ok_run: np.ndarray) -> tuple:
    """Each run's damage per period and cycle histogram of history ``name``, and whether they are the
    chunks' counts (``fatigue_damage_*``, ``fatigue_cycles_*``, made with the same count) or the history's."""
    if f"fatigue_damage_{name}" in ds:
        want = count.settings()
        del want["period_s"]  # (another period is a rescale)
        made = {k: ds[f"fatigue_damage_{name}"].attrs.get(k) for k in want}
        if all(made[k] is not None and math.isclose(float(made[k]), v, rel_tol=1e-12) for k, v in want.items()) and (
            ds[f"fatigue_cycles_{name}"].shape[-1] == count.fatigue.range_bins
        ):
            scale = count.period_s / float(ds[f"fatigue_damage_{name}"].attrs["period_s"])
            dmg = _conditions(ds, f"fatigue_damage_{name}") * scale
            return np.where(ok_run, dmg, np.nan), _conditions(ds, f"fatigue_cycles_{name}") * scale, True
        if f"history_{name}" not in ds:
            raise ParameterError(
                f"fatigue: the sweep counted its cycles with {made}, this [fatigue] asks {want}, and it kept no "
                "histories to count again: give the sweep's own [fatigue] or run the sweep again"
            )
    h = _conditions(ds, f"history_{name}")
    runs = h.reshape(-1, h.shape[-1])
    dmg, hist = C.count_runs(count, ds["time_s"].values, runs, ok_run.ravel())
    return dmg.reshape(h.shape[:3]), hist.reshape(*h.shape[:3], *hist.shape[1:]), False


def _fatigue(ds: xr.Dataset, cfg: SiteConfig, grid: C.Grid, limits: risk.RiskLimits, transient_s: float) -> dict:
    """Rainflow damage per scenario after the transient, scaled to a period (period_s over the counted
    seconds; counted where each chunk ran when the sweep did so), its mean per condition over the ok runs,
    the annual damage, the life, and a range-mean histogram per condition."""
    t = np.asarray(ds["time_s"].values, dtype=float)
    note = check_histories(float(t[1] - t[0]))
    count = fatigue_count(cfg, limits, transient_s)
    _, seconds = count.counted(t)
    if seconds <= 0.0:
        raise ParameterError(
            f"fatigue: the run ({t[-1]:g} s) ends before its transient does ({transient_s:g} s: the wind's start and "
            f"ramp and {SETTLE_S:g} s): run longer"
        )
    f = cfg.fatigue
    ok_run = _conditions(ds, "status") == 0
    data, attrs = (
        {},
        {
            "fatigue_note": note,
            "fatigue_m": f.m,
            "fatigue_a_d": f.a_d,
            "fatigue_counted_s": seconds,
            "fatigue_transient_s": transient_s,
            "fatigue_runs_left_out": int((~ok_run).sum()),
        },
    )
    cond = ("speed_m_s", "turbulence_intensity")
    e_range, e_mean = count.edges()
    coords, chunked = {}, []
    for name in FATIGUE_HISTORIES:
        dmg, hist, per_chunk = _counted(ds, name, count, ok_run)
        chunked.append(per_chunk)
        with np.errstate(invalid="ignore"):
            per_period = np.nanmean(dmg, axis=-1)  # NaN where no run of the condition is ok
        annual = C.annual_damage(cfg.climate, grid, per_period)
        data[f"{name}_damage_per_period"] = (
            cond,
            per_period,
            {"units": "1", "description": "Miner sum per period (scaled from the counted seconds), mean over ok seeds"},
        )
        attrs[f"{name}_annual_damage"] = annual
        attrs[f"{name}_life_years"] = 1.0 / annual if annual > 0 else (float("inf") if annual == 0 else float("nan"))
        runs = np.maximum(ok_run.sum(axis=-1), 1)[..., None, None]
        cells = np.where(ok_run[..., None, None], hist, 0.0).sum(axis=2) / runs
        coords[f"{name}_range_bin"] = (f"{name}_range_bin", 0.5 * (e_range[1:] + e_range[:-1]), {"units": "N"})
        coords[f"{name}_mean_bin"] = (f"{name}_mean_bin", 0.5 * (e_mean[1:] + e_mean[:-1]), {"units": "N"})
        data[f"{name}_cycles"] = (
            cond + (f"{name}_range_bin", f"{name}_mean_bin"),
            cells,
            {"units": "1", "description": "rainflow cycles per period by range and mean (mean over ok seeds)"},
        )
    attrs["fatigue_counted_per_chunk"] = int(all(chunked))  # 0: from the histories (another T-N curve, ...)
    return {"data": data, "coords": coords, "attrs": attrs}
