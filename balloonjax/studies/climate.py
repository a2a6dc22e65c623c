"""From conditions to a site (docs/model.md §22): a site climate weights a finished seed sweep's
short-term statistics into long-term operability, return-period loads and tether fatigue.

- **Climate**: the mean wind speed at the reference height (Weibull, a table of speeds with
  probabilities, or one made from measured 10-min means), the turbulence intensity given the speed
  (fixed, IEC 61400-1's normal turbulence model, or lognormal), the period each run stands for and
  the hours per year the system is deployed.
- **Long-term integration**: a quantity known per swept condition (speed x intensity) is interpolated
  bilinearly between the swept values and integrated over the climate by quadrature (a fine speed grid
  for a Weibull, the table's own speeds otherwise; Gauss-Hermite over a lognormal intensity). Climate
  mass outside the swept grid is never extrapolated: it is reported as uncovered.
- **Operability**: the probability that a period is within every limit, with a Jeffreys Beta
  posterior per condition propagated by sampling; **extremes**: the annual exceedance of the period
  maximum from the per-condition Gumbel fits, return levels, bootstrap over seeds; **IFORM**
  environmental contours; **fatigue**: rainflow (ASTM E1049-85, the ``rainflow`` package) and Miner's
  rule with a T-N curve n R^m = a_D (R = tension range / breaking load, DNV-OS-E301's form).

Host NumPy / SciPy, pure functions of arrays.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from scipy import optimize, stats

INTENSITY_MODELS = ("fixed", "iec", "lognormal")
SECONDS_PER_HOUR = 3600.0
HOURS_PER_YEAR = 8766.0  # a mean Julian year
WEIBULL_POINTS = 4001  # quadrature points of a Weibull speed distribution
WEIBULL_TAIL = 1e-12  # ... up to the speed it exceeds with this probability
HERMITE_POINTS = 16  # Gauss-Hermite points over a lognormal intensity


@dataclasses.dataclass(frozen=True)
class Climate:
    """A site's climate (docs/model.md §22). Speeds [m/s] at the reference height: ``weibull_k`` and
    ``weibull_a_m_s``, or ``speeds_m_s`` with ``probabilities`` (summing to 1). Intensity given the
    speed: ``intensity_model`` "fixed" (``intensity``), "iec" (``i_ref``: sigma = I_ref (0.75 U + 5.6),
    IEC 61400-1's normal turbulence model) or "lognormal" (``intensity`` the mean, ``intensity_sd``)."""

    period_s: float = 600.0
    hours_per_year: float = HOURS_PER_YEAR
    weibull_k: float | None = None
    weibull_a_m_s: float | None = None
    speeds_m_s: tuple[float, ...] = ()
    probabilities: tuple[float, ...] = ()
    intensity_model: str = "fixed"
    intensity: float = 0.1
    intensity_sd: float = 0.0
    i_ref: float = 0.14

    @property
    def periods_per_year(self) -> float:
        return self.hours_per_year * SECONDS_PER_HOUR / self.period_s

    @property
    def is_weibull(self) -> bool:
        return self.weibull_k is not None


@dataclasses.dataclass(frozen=True)
class Fatigue:
    """[fatigue]: the T-N curve n R^m = a_D, R = tension range / breaking load (DNV-OS-E301's form)."""

    m: float = 13.46  # ASSUMPTION: polyester rope (API RP 2SM: log10 N = 0.259 - 13.46 log10 R)
    a_d: float = 10**0.259
    range_bins: int = 20  # the range-mean histogram's bins per axis


def table_from_means(speeds_m_s: np.ndarray, bin_m_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A (speed, probability) table from measured 10-min mean speeds: bins of ``bin_m_s`` from 0, each at
    its centre, with the share of the means in it (empty bins dropped)."""
    v = np.asarray(speeds_m_s, dtype=float)
    edges = np.arange(0.0, v.max() + bin_m_s + 1e-9, bin_m_s)
    count, _ = np.histogram(v, edges)
    keep = count > 0
    return 0.5 * (edges[:-1] + edges[1:])[keep], count[keep] / count.sum()


def speed_quadrature(c: Climate) -> tuple[np.ndarray, np.ndarray]:
    """(speeds [m/s], weights summing to 1) over which the climate is integrated: a fine trapezoid grid of
    the Weibull density to its 1 - WEIBULL_TAIL quantile, or the table itself."""
    if not c.is_weibull:
        return np.asarray(c.speeds_m_s, dtype=float), np.asarray(c.probabilities, dtype=float)
    top = c.weibull_a_m_s * (-math.log(WEIBULL_TAIL)) ** (1.0 / c.weibull_k)
    u = np.linspace(0.0, top, WEIBULL_POINTS)
    edges = np.concatenate([[0.0], 0.5 * (u[1:] + u[:-1]), [top]])
    w = np.diff(stats.weibull_min.cdf(edges, c.weibull_k, scale=c.weibull_a_m_s))  # each point's cell's mass
    return u, w / w.sum()


def intensity_nodes(c: Climate, speeds_m_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(intensities (speeds, nodes), weights (nodes,)) of the intensity given each speed: one node for
    the fixed and IEC models, Gauss-Hermite nodes of the lognormal with mean ``intensity`` and sd
    ``intensity_sd``."""
    u = np.asarray(speeds_m_s, dtype=float)
    if c.intensity_model == "fixed":
        return np.full((u.size, 1), c.intensity), np.ones(1)
    if c.intensity_model == "iec":
        with np.errstate(divide="ignore"):
            i = np.where(u > 0, c.i_ref * (0.75 * u + 5.6) / np.where(u > 0, u, 1.0), np.inf)
        return i[:, None], np.ones(1)
    s2 = math.log1p((c.intensity_sd / c.intensity) ** 2)
    mu = math.log(c.intensity) - 0.5 * s2
    x, w = np.polynomial.hermite_e.hermegauss(HERMITE_POINTS)  # probabilists': weight exp(-x^2 / 2)
    return np.broadcast_to(np.exp(mu + math.sqrt(s2) * x), (u.size, x.size)), w / w.sum()


@dataclasses.dataclass(frozen=True)
class Grid:
    """The swept conditions: speeds [m/s] and intensities (one value: the sweep has no intensity axis)."""

    speeds_m_s: np.ndarray
    intensities: np.ndarray

    def covers(self, u: np.ndarray, i: np.ndarray) -> np.ndarray:
        """Whether each (u, i) lies within the swept ranges (a single intensity must be met exactly)."""
        s, t = self.speeds_m_s, self.intensities
        inside = (u >= s.min() - 1e-9) & (u <= s.max() + 1e-9)
        if t.size == 1:
            return inside & np.isclose(i, t[0], rtol=1e-9, atol=1e-12)
        return inside & (i >= t.min() - 1e-12) & (i <= t.max() + 1e-12)

    def corners(self, u: np.ndarray, i: np.ndarray) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[np.ndarray]]:
        """The bilinear stencil of points (u, i): four (speed index, intensity index) corners and their
        weights (two along speed when the sweep has one intensity)."""
        s, t = self.speeds_m_s, self.intensities
        ku = np.clip(np.searchsorted(s, u, side="right") - 1, 0, max(s.size - 2, 0))
        ku1 = np.minimum(ku + 1, s.size - 1)
        fu = np.clip((u - s[ku]) / (s[ku1] - s[ku]), 0.0, 1.0) if s.size > 1 else np.zeros_like(u)
        if t.size == 1:
            zero = np.zeros_like(ku)
            return [(ku, zero), (ku1, zero)], [1.0 - fu, fu]
        ki = np.clip(np.searchsorted(t, i, side="right") - 1, 0, t.size - 2)
        fi = np.clip((i - t[ki]) / (t[ki + 1] - t[ki]), 0.0, 1.0)
        idx = [(ku, ki), (ku, ki + 1), (ku1, ki), (ku1, ki + 1)]
        return idx, [(1 - fu) * (1 - fi), (1 - fu) * fi, fu * (1 - fi), fu * fi]

    def interpolate(self, q: np.ndarray, u: np.ndarray, i: np.ndarray) -> np.ndarray:
        """Bilinear interpolation of q (speeds, intensities, ...) at points (u, i) (any shape); NaN where
        not covered."""
        q = np.asarray(q, dtype=float)
        idx, wts = self.corners(u, i)
        out = sum(_expand(wt, q[a, b]) * q[a, b] for (a, b), wt in zip(idx, wts, strict=True))
        return np.where(_expand(self.covers(u, i), out), out, np.nan)

    def node_weights(self, u: np.ndarray, i: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The climate mass each grid node carries (speeds, intensities): the covered points' weights w
        spread by their bilinear stencil, so that sum(node_weights x q) = sum(w x interpolate(q)) for any q."""
        keep = self.covers(u, i)
        idx, wts = self.corners(u[keep], i[keep])
        out = np.zeros((self.speeds_m_s.size, self.intensities.size))
        for (a, b), wt in zip(idx, wts, strict=True):
            np.add.at(out, (a, b), wt * w[keep])
        return out


def _expand(x: np.ndarray, like: np.ndarray) -> np.ndarray:
    return np.reshape(x, np.shape(x) + (1,) * (np.ndim(like) - np.ndim(x)))


def points(c: Climate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The climate's quadrature points: speeds, intensities and probability weights (each (n, nodes))."""
    u, wu = speed_quadrature(c)
    i, wi = intensity_nodes(c, u)
    return np.broadcast_to(u[:, None], i.shape), i, wu[:, None] * wi[None, :]


def covered_mass(c: Climate, grid: Grid) -> float:
    """The climate's probability inside the swept grid (1 - the mass that is reported, not integrated)."""
    u, i, w = points(c)
    return float(np.sum(w[grid.covers(u, i)]))


def tail_mass(c: Climate, grid: Grid) -> float:
    """The climate's probability above the sweep: a speed past its fastest or an intensity past its highest
    (where the largest loads come from; the mass below the sweep is uncovered too, but mild)."""
    u, i, w = points(c)
    above = (u > grid.speeds_m_s.max() + 1e-9) | (i > grid.intensities.max() + 1e-12)
    return float(np.sum(w[above]))


def long_term_mean(c: Climate, grid: Grid, q: np.ndarray) -> np.ndarray:
    """E[q] over the climate's covered mass: sum of w q(u, i) over covered points, q interpolated (not
    normalised: the uncovered mass contributes nothing; divide by :func:`covered_mass` for a conditional
    mean). q is (speeds, intensities, ...) on the grid; returns its trailing shape. Linear in q: the sum
    is taken through the grid nodes' weights (:meth:`Grid.node_weights`), whatever q's trailing size."""
    u, i, w = points(c)
    return np.tensordot(grid.node_weights(u, i, w), np.asarray(q, dtype=float), axes=([0, 1], [0, 1]))


# ---- operability -----------------------------------------------------------------------------------


def operability(
    c: Climate, grid: Grid, ok: np.ndarray, n: np.ndarray, draws: int = 4000, seed: int = 0
) -> dict[str, float]:
    """The probability that a period is within every limit, over the climate's covered mass, from ``ok``
    of ``n`` seeds per condition (speeds, intensities). The point value weights each condition's share
    ok / n (unbiased); the 5-95 % interval is that of ``draws`` joint samples of the conditions' Jeffreys
    posteriors Beta(ok + 1/2, n - ok + 1/2), with the usual boundary rule (its upper end is 1 when every
    seed of every weighted condition is within, its lower end 0 when none is) and widened to hold the
    point value. Returns the point value, the interval and the covered mass."""
    ok, n = np.asarray(ok, dtype=float), np.asarray(n, dtype=float)
    a, b = ok + 0.5, n - ok + 0.5
    mass = covered_mass(c, grid)
    point = float(long_term_mean(c, grid, ok / n)) / mass
    rng = np.random.default_rng(seed)
    samples = rng.beta(a[None], b[None], size=(draws, *a.shape))  # (draws, speeds, intensities)
    per_draw = long_term_mean(c, grid, np.moveaxis(samples, 0, -1)) / mass
    lo, hi = np.quantile(per_draw, [0.05, 0.95])
    u, i, w = points(c)
    weighted = grid.node_weights(u, i, w) > 0
    if np.all(ok[weighted] == n[weighted]):
        hi = 1.0
    if np.all(ok[weighted] == 0):
        lo = 0.0
    lo, hi = min(float(lo), point), max(float(hi), point)
    return {"operability": point, "operability_lo": lo, "operability_hi": hi, "covered_mass": mass}


# ---- long-term extremes ------------------------------------------------------------------------------


def gumbel_exceedance(x: np.ndarray, mu: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """P(period maximum > x) of a Gumbel (largest values): 1 - exp(-exp(-(x - mu) / beta))."""
    with np.errstate(over="ignore"):  # far below the mode: exp overflows to inf, and the probability is 1
        return -np.expm1(-np.exp(-(x - mu) / beta))


def _per_period_of(c: Climate, grid: Grid, mu: np.ndarray, beta: np.ndarray) -> Callable[[float], float]:
    """x -> p(x) = P(a period's maximum > x) over the covered climate, sum of w P(X > x | u, i), from
    per-condition Gumbel parameters (interpolated once onto the climate's points, not the probability)."""
    u, i, w = points(c)
    m = grid.interpolate(mu, u, i)
    s = grid.interpolate(beta, u, i)
    keep = np.isfinite(m) & np.isfinite(s)
    w, m, s = w[keep], m[keep], s[keep]

    def per_period(x: float) -> float:
        return float(np.sum(w * gumbel_exceedance(x, m, s)))

    return per_period


def per_period_exceedance(c: Climate, grid: Grid, mu: np.ndarray, beta: np.ndarray, x) -> np.ndarray:
    """p(x) = P(a period's maximum > x), the long-term per-period exceedance (:func:`_per_period_of`)."""
    f = _per_period_of(c, grid, mu, beta)
    return np.array([f(v) for v in np.atleast_1d(np.asarray(x, dtype=float))])


def annual_exceedance(c: Climate, grid: Grid, mu: np.ndarray, beta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """P(the year's largest period maximum > x) = 1 - (1 - p(x))^N over the year's N independent periods."""
    return per_year(c, per_period_exceedance(c, grid, mu, beta, x))


def per_year(c: Climate, p: np.ndarray) -> np.ndarray:
    """P(at least one of the year's independent periods exceeds) from the per-period probability p."""
    with np.errstate(divide="ignore"):
        return -np.expm1(c.periods_per_year * np.log1p(-np.minimum(p, 1.0)))


def return_levels(c: Climate, grid: Grid, mu: np.ndarray, beta: np.ndarray, years) -> np.ndarray:
    """The T-year level for each T of ``years``: exceeded once in T years on average, p(x) = 1 / (T N)
    (IEC 61400-1 Annex G's per-period exceedance; its annual exceedance is then 1 - (1 - 1/(T N))^N,
    about 1 - exp(-1/T)). brentq; NaN where the bracket holds no root."""
    f = _per_period_of(c, grid, mu, beta)
    lo = float(np.nanmin(mu)) - 20 * float(np.nanmax(beta))
    hi = float(np.nanmax(mu)) + 60 * float(np.nanmax(beta))
    f_lo, f_hi = f(lo), f(hi)
    out = []
    for y in np.atleast_1d(years):
        t = 1.0 / (float(y) * c.periods_per_year)
        if f_lo < t or f_hi > t:
            out.append(float("nan"))
            continue
        out.append(optimize.brentq(lambda x, t=t: f(x) - t, lo, hi, xtol=1e-9 * max(1.0, abs(hi)), rtol=1e-12))
    return np.array(out)


def return_level(c: Climate, grid: Grid, mu: np.ndarray, beta: np.ndarray, years: float) -> float:
    """The level exceeded once in ``years`` on average (:func:`return_levels`)."""
    return float(return_levels(c, grid, mu, beta, [years])[0])


def bootstrap_return_levels(
    c: Climate,
    grid: Grid,
    maxima: np.ndarray,
    years: tuple[float, ...],
    fit: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    resamples: int = 200,
    seed: int = 0,
) -> np.ndarray:
    """5 % and 95 % return levels (len(years), 2) from ``resamples`` bootstrap samples of the seeds of each
    condition (``maxima``: speeds x intensities x seeds), each refitted by ``fit``."""
    rng = np.random.default_rng(seed)
    n = maxima.shape[-1]
    out = np.empty((resamples, len(years)))
    for r in range(resamples):
        pick = rng.integers(0, n, size=maxima.shape)
        mu, beta = fit(np.take_along_axis(maxima, pick, axis=-1))
        out[r] = return_levels(c, grid, mu, beta, years)
    return np.nanquantile(out, [0.05, 0.95], axis=0).T


# ---- IFORM -------------------------------------------------------------------------------------------


def reliability_index(c: Climate, return_period_years: float) -> float:
    """IFORM's beta for a return period: Phi^-1(1 - 1 / (years x periods per year))."""
    return float(stats.norm.isf(1.0 / (return_period_years * c.periods_per_year)))


def iform_contour(
    beta: float,
    speed_of: Callable[[np.ndarray], np.ndarray],
    intensity_of: Callable[[np.ndarray, np.ndarray], np.ndarray],
    n: int = 181,
) -> tuple[np.ndarray, np.ndarray]:
    """The environmental contour of reliability index ``beta`` (Winterstein et al. 1993): the circle
    |(u1, u2)| = beta in standard normal space mapped back by the inverse Rosenblatt transform, speed =
    F_U^-1(Phi(u1)) (``speed_of``) and intensity = F_I|U^-1(Phi(u2)) (``intensity_of(p, speed)``)."""
    theta = np.linspace(0.0, 2 * np.pi, n)
    u1, u2 = beta * np.cos(theta), beta * np.sin(theta)
    speed = speed_of(stats.norm.cdf(u1))
    return speed, intensity_of(stats.norm.cdf(u2), speed)


def climate_inverses(c: Climate) -> tuple[Callable, Callable]:
    """F_U^-1 and F_I|U^-1 of the climate (a table's speed CDF is interpolated linearly; a fixed or IEC
    intensity is deterministic, so its contour is the speed alone)."""
    if c.is_weibull:

        def speed_of(p):
            return stats.weibull_min.ppf(p, c.weibull_k, scale=c.weibull_a_m_s)

    else:
        s = np.asarray(c.speeds_m_s, dtype=float)
        cdf = np.cumsum(np.asarray(c.probabilities, dtype=float))

        def speed_of(p):
            return np.interp(p, cdf, s)

    def intensity_of(p, speed):
        if c.intensity_model == "lognormal":
            s2 = math.log1p((c.intensity_sd / c.intensity) ** 2)
            return stats.lognorm.ppf(p, math.sqrt(s2), scale=c.intensity * math.exp(-0.5 * s2))
        return intensity_nodes(c, speed)[0][:, 0]

    return speed_of, intensity_of


# ---- fatigue -----------------------------------------------------------------------------------------


def cycles(history: np.ndarray) -> np.ndarray:
    """Rainflow cycles of a history (ASTM E1049-85, the ``rainflow`` package): (range, mean, count) rows,
    count 1 for a full cycle and 0.5 for a half."""
    import rainflow

    turning = turning_points(np.asarray(history, dtype=float))  # the same cycles, from fewer points
    rows = [(rng, mean, count) for rng, mean, count, _, _ in rainflow.extract_cycles(turning)]
    return np.array(rows, dtype=float).reshape(-1, 3)


def turning_points(x: np.ndarray) -> np.ndarray:
    """The history's reversals (its ends and every point where it turns, flat runs merged), vectorised:
    what rainflow counts, so counting them instead of every sample changes no cycle and saves the
    package's per-sample Python loop."""
    if x.size < 3:
        return x
    keep = np.concatenate([[True], np.diff(x) != 0])  # a flat run is one point
    x = x[keep]
    if x.size < 3:
        return x
    d = np.diff(x)
    turn = np.concatenate([[True], d[1:] * d[:-1] < 0, [True]])
    return x[turn]


def damage(cyc: np.ndarray, breaking_load_n: float, f: Fatigue) -> float:
    """Miner's sum of the cycles (range [N], mean, count) with n R^m = a_D: sum of count R^m / a_D."""
    r = cyc[:, 0] / breaking_load_n
    return float(np.sum(cyc[:, 2] * r**f.m) / f.a_d)


# the range-mean histogram's axes span 0 to these fractions of the breaking load (a tether's mean tension
# stays below about a third of it; its load ranges below a quarter)
RANGE_MAX_FRACTION = 0.25
MEAN_MAX_FRACTION = 0.5


@dataclasses.dataclass(frozen=True)
class FatigueCount:
    """How a run's tension histories are counted (docs/model.md §22): after ``transient_s``, scaled to a
    period of ``period_s``, with the T-N curve ``fatigue`` and the breaking load; the range-mean
    histogram's edges are fixed (0 to RANGE_MAX_FRACTION / MEAN_MAX_FRACTION of the breaking load,
    ``fatigue.range_bins`` per axis; a cycle beyond goes in the last bin), so counts made chunk by chunk add up."""

    fatigue: Fatigue
    breaking_load_n: float
    transient_s: float
    period_s: float

    def settings(self) -> dict[str, float]:
        """What a count was made with, as a chunk's count variables carry it (their attributes)."""
        f = self.fatigue
        return {
            "m": f.m,
            "a_d": f.a_d,
            "breaking_load_n": self.breaking_load_n,
            "transient_s": self.transient_s,
            "period_s": self.period_s,
        }

    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """The histogram's (range, mean) bin edges [N]."""
        n, bl = self.fatigue.range_bins + 1, self.breaking_load_n
        return np.linspace(0.0, RANGE_MAX_FRACTION * bl, n), np.linspace(0.0, MEAN_MAX_FRACTION * bl, n)

    def counted(self, times_s: np.ndarray) -> tuple[np.ndarray, float]:
        """The samples after the transient and the seconds they span."""
        t = np.asarray(times_s, dtype=float)
        keep = t >= self.transient_s
        return keep, float(t[keep][-1] - t[keep][0]) if keep.sum() >= 2 else 0.0


def count_runs(count: FatigueCount, times_s: np.ndarray, histories: np.ndarray, ok: np.ndarray) -> tuple:
    """Rainflow damage per period and the range-mean cycle histogram per period of each run's history
    (runs, time) after the transient: ((runs,), (runs, bins, bins)); NaN damage and an empty histogram
    for a run that is not ``ok`` (it has no load history to count). The same per chunk or per sweep."""
    keep, seconds = count.counted(times_s)
    scale = count.period_s / seconds if seconds > 0 else math.nan
    e_range, e_mean = count.edges()
    top = np.array([e_range[-1], e_mean[-1]]) * (1.0 - 1e-12)  # the last bins take what lies beyond
    bins = count.fatigue.range_bins
    dmg = np.full(histories.shape[0], np.nan)
    hist = np.zeros((histories.shape[0], bins, bins))
    for k in np.flatnonzero(ok):
        cyc = cycles(histories[k, keep])
        dmg[k] = damage(cyc, count.breaking_load_n, count.fatigue) * scale
        rm = np.clip(cyc[:, :2], 0.0, top)  # (a tension is never below 0)
        hist[k] = np.histogram2d(rm[:, 0], rm[:, 1], [e_range, e_mean], weights=cyc[:, 2])[0] * scale
    return dmg, hist


def annual_damage(c: Climate, grid: Grid, damage_per_period: np.ndarray) -> float:
    """Expected damage in a year: periods per year x the covered climate's mean damage per period."""
    return c.periods_per_year * float(long_term_mean(c, grid, damage_per_period))
