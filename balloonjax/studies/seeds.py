"""Statistics over turbulence seeds (docs/model.md §15), as offshore mooring practice states line
tensions (DNV-OS-E301, API RP 2SK): per condition (every other axis), the distribution of each peak
metric over seeds, the probability of exceeding each limit with its confidence interval, and a
Gumbel fit of the per-seed maxima (most probable maximum, upper quantiles).

A condition's risk class is that of the ``quantile`` (default P90) of its seeds' largest
utilisation, and ``unknown`` when any seed's run is not ok.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from scipy import stats

from balloonjax.solve.simulate import Status
from balloonjax.studies import risk

SEED_DIM = "turbulence_seed"  # the Dataset dimension of the seed axis (labels.dim_name of wind.turbulence_seed)
EULER_GAMMA = 0.5772156649015329
PERCENTILES = (50, 90, 99)
CONFIDENCE = 0.95  # of the exceedance probability's Clopper-Pearson interval
# peak metrics and whether a large value is the bad one (the lowest knot height is a minimum)
PEAKS = (
    ("peak_main_tension_n", True),
    ("peak_anchor_tension_n", True),
    ("peak_abs_offset_m", True),
    ("max_pitch_excursion_deg", True),
    ("min_knot_height_m", False),
)
# slack metrics: mean and percentiles only (no Gumbel: in most conditions some seeds never go slack,
# and a mixture of zeros and extremes is no Gumbel sample)
SLACK = ("max_snap_tension_n", "slack_time_s")


def gumbel_fit(x: np.ndarray, axis: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Gumbel (largest values) location mu and scale beta of samples along ``axis`` by the method of
    moments: beta = s sqrt(6) / pi, mu = mean - gamma beta. mu is the most probable maximum. NaN
    samples are left out; fewer than two give NaN."""
    x = np.asarray(x, dtype=float)
    n = np.sum(np.isfinite(x), axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.nansum(x, axis=axis) / n
        var = np.nansum((x - np.expand_dims(mean, axis)) ** 2, axis=axis) / (n - 1)
    beta = np.where(n >= 2, np.sqrt(np.where(n >= 2, var, 0.0)), np.nan) * math.sqrt(6.0) / math.pi
    return mean - EULER_GAMMA * beta, beta


def exceedance_points(values) -> tuple[np.ndarray, np.ndarray]:
    """The empirical exceedance curve of per-seed values: the values largest first and, for the k-th
    largest, k / (n + 1) (Weibull plotting position: the probability that a seed's value exceeds it);
    NaN values are left out."""
    v = np.sort(np.asarray(values, dtype=float).ravel())[::-1]
    v = v[np.isfinite(v)]
    return v, np.arange(1, v.size + 1) / (v.size + 1)


def tail(pct: int, high_is_bad: bool) -> int:
    """The quantile level [%] of the bad tail's ``pct``: itself for a maximum, 100 - pct for a minimum (the
    lowest knot height's bad P90 is its 10 % quantile, named ``_p10``)."""
    return pct if high_is_bad else 100 - pct


def seed_quantile(x: xr.DataArray, q: float) -> xr.DataArray:
    """The q-quantile over seeds as an order statistic, rank ceil((n - 1) q) + 1 of the n finite
    values (numpy's "higher": with 10 seeds P90 is the largest, with 20 the 19th): never below the
    interpolated quantile, so a class or a P90 read from it errs on the unsafe side."""
    return x.quantile(q, dim=SEED_DIM, method="higher", skipna=True).drop_vars("quantile")


def gumbel_quantile(mu, beta, q: float):
    """The q-quantile of a Gumbel (largest values): mu - beta ln(-ln q)."""
    return np.asarray(mu) - np.asarray(beta) * math.log(-math.log(q))


def exceedance_interval(k, n, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Probability estimate k / n of k exceedances in n seeds and its Clopper-Pearson interval (exact:
    it covers the true probability at least ``confidence`` of the time)."""
    k, n = np.asarray(k, dtype=float), np.asarray(n, dtype=float)
    a = (1.0 - confidence) / 2.0
    with np.errstate(invalid="ignore", divide="ignore"):  # n = 0 (no seed ok): NaN
        lo = np.where(k > 0, stats.beta.ppf(a, k, n - k + 1), 0.0)
        hi = np.where(k < n, stats.beta.ppf(1.0 - a, k + 1, n - k), 1.0)
        none = n == 0
        return np.where(none, np.nan, k / n), np.where(none, np.nan, lo), np.where(none, np.nan, hi)


def condition_classes(
    ds: xr.Dataset, limits: risk.RiskLimits, quantile: float
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(dims, utilisation, class) of each condition: the ``quantile`` over seeds of the largest utilisation
    and its class (int8), ``unknown`` where any seed's run is not ok; dims are the other axes."""
    worst = ds["status"].copy(data=risk.severity(ds)).transpose(..., SEED_DIM)
    sev = np.quantile(worst.values, quantile, axis=-1, method="higher")  # severity: inf, never NaN, when not ok
    cls = risk.class_of(sev, limits)
    any_bad = (ds["status"] != Status.OK).any(SEED_DIM).transpose(*worst.dims[:-1]).values
    return worst.dims[:-1], sev, np.where(any_bad, risk.UNKNOWN, cls).astype(np.int8)


def statistics(ds: xr.Dataset, limits: risk.RiskLimits, quantile: float = 0.9) -> xr.Dataset:
    """Per condition: ``<metric>_mean``, ``_p50`` / ``_p90`` / ``_p99`` (PEAKS and SLACK), ``_gumbel_mode``
    and ``_gumbel_p90`` (PEAKS: of the per-seed maxima, or minima for a height, whose bad tail is low and
    named by its level: ``_p50`` / ``_p10`` / ``_p1``, ``_gumbel_p10``); ``exceed_<limit>`` with
    ``_lo`` / ``_hi``; ``risk_class`` from the ``quantile`` of the seeds' largest utilisation.
    ``ds`` is a classified sweep (:func:`risk.classify`) with a seed dimension."""
    if SEED_DIM not in ds.dims:
        raise ValueError(f"no {SEED_DIM!r} dimension: statistics over seeds need [wind.turbulence] seeds")
    n = ds.sizes[SEED_DIM]
    ok = ds["status"] == Status.OK  # a seed whose run is not ok is left out of every statistic
    n_ok = ok.sum(SEED_DIM)
    out = xr.Dataset(coords={d: ds[d] for d in ds["risk_class"].dims if d != SEED_DIM})
    # a count: none of the status code's flag attributes (xarray carries them through == and sum)
    out["seeds_ok"] = (
        n_ok.dims,
        n_ok.values,
        {"units": "1", "description": "seeds whose run is ok (the statistics' sample)"},
    )
    for name, high_is_bad in (*PEAKS, *((m, True) for m in SLACK)):
        x = ds[name].where(ok).transpose(..., SEED_DIM)
        attrs = dict(ds[name].attrs)
        sign = 1.0 if high_is_bad else -1.0
        out[f"{name}_mean"] = x.mean(SEED_DIM).assign_attrs(attrs)
        for pct in PERCENTILES:  # the bad tail, named by its level: the bad P90 of a minimum is its P10
            out[f"{name}_p{tail(pct, high_is_bad)}"] = (sign * seed_quantile(sign * x, pct / 100)).assign_attrs(attrs)
        if name in SLACK:
            continue
        mu, beta = gumbel_fit(sign * x.values, axis=-1)
        dims = x.dims[:-1]
        out[f"{name}_gumbel_mode"] = (dims, sign * mu, {**attrs, "description": "most probable extreme (Gumbel fit)"})
        out[f"{name}_gumbel_p{tail(90, high_is_bad)}"] = (
            dims,
            sign * gumbel_quantile(mu, beta, 0.9),
            {**attrs, "description": f"{tail(90, high_is_bad)} % quantile of the per-seed extreme (Gumbel fit)"},
        )
    for k in risk.LIMITS:
        count = ((ds[f"margin_{k}"] <= 0) & ok).sum(SEED_DIM)
        p, lo, hi = exceedance_interval(count.values, n_ok.transpose(*count.dims).values)
        desc = f"probability that a seed exceeds the {k} limit"
        out[f"exceed_{k}"] = (count.dims, p, {"units": "1", "description": desc})
        out[f"exceed_{k}_lo"] = (count.dims, lo, {"units": "1", "description": f"{CONFIDENCE:.0%} interval, low"})
        out[f"exceed_{k}_hi"] = (count.dims, hi, {"units": "1", "description": f"{CONFIDENCE:.0%} interval, high"})
    dims, sev, cls = condition_classes(ds, limits, quantile)
    out["utilisation_quantile"] = (
        dims,
        sev,
        {"units": "1", "description": f"P{quantile * 100:g} over seeds of the largest utilisation"},
    )
    out["risk_class"] = (
        dims,
        cls,
        {"units": "1", "description": f"class of the P{quantile * 100:g} over seeds", **risk.flags(risk.CLASSES)},
    )
    out.attrs.update(seeds=n, seed_quantile=quantile, exceedance_confidence=CONFIDENCE)
    return out
