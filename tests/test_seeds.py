"""Statistics over turbulence seeds (balloonjax.studies.seeds).

The Gumbel fit against samples of a known Gumbel, its quantile against the CDF it inverts, the
Clopper-Pearson interval for its exact coverage (summed over the binomial) and in a simulation, and the
per-condition table against numpy on a synthetic classified sweep whose answers are known by
construction.
"""

import math

import numpy as np
import pytest
import xarray as xr
from scipy import stats

from balloonjax.solve.simulate import Status
from balloonjax.studies import risk, seeds

LIMITS = risk.RiskLimits(breaking_load_n=30_000.0, safety_factor=1.0, min_clearance_m=500.0, max_offset_m=100.0)


def test_gumbel_fit_recovers_location_and_scale():
    mu, beta = 2.0e4, 1.5e3
    x = np.random.default_rng(1).gumbel(mu, beta, size=(3, 200_000))
    m, b = seeds.gumbel_fit(x, axis=-1)
    # moments of 2e5 samples: sd(mean) = pi beta / sqrt(6 n) ~ 4 N, sd(s) ~ 1.1 beta / sqrt(n) ~ 4 N
    np.testing.assert_allclose(m, mu, atol=30.0)
    np.testing.assert_allclose(b, beta, atol=20.0)


def test_gumbel_fit_of_two_samples_is_finite_and_of_fewer_is_nan():
    # two samples 10, 14: s = 4 / sqrt(2), beta = s sqrt(6) / pi = 4 sqrt(3) / pi, mu = 12 - gamma beta
    beta = 4.0 * math.sqrt(3.0) / math.pi
    mu, b = seeds.gumbel_fit(np.array([10.0, 14.0]))  # the default axis: the last
    assert b == pytest.approx(beta, rel=1e-14) and mu == pytest.approx(12.0 - 0.5772156649015329 * beta, rel=1e-14)
    x = np.array([[14.0, np.nan, 10.0], [3.0, np.nan, np.nan], [np.nan] * 3])  # NaN samples are left out
    mu, b = seeds.gumbel_fit(x)
    assert b[0] == pytest.approx(beta, rel=1e-14) and np.isnan(b[1:]).all() and np.isnan(mu[1:]).all()


def test_exceedance_points_are_the_values_largest_first_at_weibull_positions():
    # 3 finite values of 4: the k-th largest exceeded with probability k / (3 + 1)
    v, p = seeds.exceedance_points(np.array([[2.0, np.nan], [7.0, 1.0]]))
    np.testing.assert_array_equal(v, [7.0, 2.0, 1.0])
    np.testing.assert_array_equal(p, [0.25, 0.5, 0.75])


@pytest.mark.parametrize("q", [0.5, 0.9, 0.99])
def test_gumbel_quantile_inverts_the_cdf(q):
    mu, beta = 3.0, 0.7
    x = seeds.gumbel_quantile(mu, beta, q)
    assert math.exp(-math.exp(-(x - mu) / beta)) == pytest.approx(q, rel=1e-12)
    assert x == pytest.approx(stats.gumbel_r.ppf(q, mu, beta), rel=1e-12)


@pytest.mark.parametrize("n", [4, 20, 50])
def test_clopper_pearson_covers_at_least_its_confidence(n):
    k = np.arange(n + 1)
    p_hat, lo, hi = seeds.exceedance_interval(k, n)
    np.testing.assert_allclose(p_hat, k / n)
    assert np.all((lo <= p_hat) & (p_hat <= hi)) and lo[0] == 0.0 and hi[-1] == 1.0
    # none exceeded: the upper end solves (1 - p)^n = alpha / 2
    assert hi[0] == pytest.approx(1 - ((1 - seeds.CONFIDENCE) / 2) ** (1 / n), rel=1e-10)
    for p in np.linspace(0.005, 0.995, 199):  # exact coverage: sum the binomial over the k that cover p
        covered = (lo <= p) & (p <= hi)
        assert stats.binom.pmf(k, n, p)[covered].sum() >= seeds.CONFIDENCE - 1e-12


def test_clopper_pearson_ends_match_their_closed_forms_and_scipy():
    # one exceedance in n: the lower end solves 1 - (1 - p)^n = alpha / 2; all n: p^n = alpha / 2
    n, half = 20, (1 - seeds.CONFIDENCE) / 2
    k = np.arange(n + 1)
    _, lo, hi = seeds.exceedance_interval(k, n)
    assert lo[1] == pytest.approx(1 - (1 - half) ** (1 / n), rel=1e-10)
    assert lo[n] == pytest.approx(half ** (1 / n), rel=1e-10) and hi[n] == 1.0
    for j in k:  # scipy's exact binomial interval, computed its own way
        ci = stats.binomtest(int(j), n).proportion_ci(seeds.CONFIDENCE, method="exact")
        assert (lo[j], hi[j]) == (pytest.approx(ci.low, abs=1e-12), pytest.approx(ci.high, abs=1e-12)), j


@pytest.mark.parametrize("p", [0.05, 0.3, 0.8])
def test_exceedance_interval_covers_the_truth_at_its_rate_in_a_simulation(p):
    """20000 studies of 20 seeds whose true exceedance probability is p: the share whose interval holds
    p is the exact coverage (to 4 binomial sd of 20000 trials) and at least CONFIDENCE (to the same,
    0.006: the normal approximation's interval covers 0.64 at p = 0.05, 0.92 at p = 0.8)."""
    n, trials = 20, 20_000
    k = np.random.default_rng(7).binomial(n, p, size=trials)
    _, lo, hi = seeds.exceedance_interval(k, n)
    share = np.mean((lo <= p) & (p <= hi))
    _, lo_k, hi_k = seeds.exceedance_interval(np.arange(n + 1), n)
    exact = stats.binom.pmf(np.arange(n + 1), n, p)[(lo_k <= p) & (p <= hi_k)].sum()
    sd = math.sqrt(exact * (1 - exact) / trials)
    assert abs(share - exact) <= 4 * sd + 1e-12
    assert share >= seeds.CONFIDENCE - 4 * math.sqrt(seeds.CONFIDENCE * (1 - seeds.CONFIDENCE) / trials)


def _sweep(peaks, status=None):
    """A classified sweep: speed (2) x seed (n); ``peaks`` (2, n) main tensions [N], offsets = tension /
    300 m/N, the knot 1000 m windless and 2 m lower per kN."""
    peaks = np.asarray(peaks, dtype=float)
    n = peaks.shape[1]
    dims = ("speed_m_s", seeds.SEED_DIM)
    coords = {"speed_m_s": [5.0, 10.0], seeds.SEED_DIM: np.arange(n, dtype=float), "time_s": [0.0]}
    ds = xr.Dataset(
        {
            "peak_main_tension_n": (dims, peaks, {"units": "N"}),
            "peak_anchor_tension_n": (dims, 0.9 * peaks, {"units": "N"}),
            "steady_main_tension_n": (dims, 0.8 * peaks, {"units": "N"}),
            "peak_abs_offset_m": (dims, peaks / 300.0, {"units": "m"}),
            "max_pitch_excursion_deg": (dims, np.full_like(peaks, 2.0), {"units": "deg"}),
            "min_knot_height_m": (dims, 1000.0 - 2e-3 * peaks, {"units": "m"}),
            "history_knot_y_m": (dims + ("time_s",), np.full(peaks.shape + (1,), 1000.0)),
            "history_anchor_tension_n": (dims + ("time_s",), np.full(peaks.shape + (1,), 1e4)),
            "min_segment_tension_n": (dims, np.full_like(peaks, 9.5e3)),  # slack utilisation 0.05
            "max_snap_tension_n": (dims, np.where(peaks > 2e4, 1.5 * peaks, 0.0), {"units": "N"}),  # 0: no snap
            "slack_time_s": (dims, np.where(peaks > 2e4, peaks / 1e3, 0.0), {"units": "s"}),
            "status": (dims, np.full(peaks.shape, Status.OK, np.int8) if status is None else status),
            "ground_contact": (dims, np.zeros(peaks.shape, np.int8)),
        },
        coords=coords,
    )
    return risk.classify(ds, LIMITS)


def test_per_condition_statistics_match_numpy_and_the_class_uses_the_quantile():
    rng = np.random.default_rng(3)
    peaks = np.stack([rng.uniform(5e3, 2e4, 20), rng.uniform(1e4, 4e4, 20)])
    peaks[0, 7] = 3.5e4  # one seed of the calm condition breaks the limit: P90 of 20 is not the worst
    st = seeds.statistics(_sweep(peaks), LIMITS, quantile=0.9)
    t = "peak_main_tension_n"
    np.testing.assert_allclose(st[f"{t}_mean"], peaks.mean(1))
    for pct in seeds.PERCENTILES:  # order statistics, rank ceil(19 q) + 1 of 20: P90 is the 19th value
        np.testing.assert_allclose(st[f"{t}_p{pct}"], np.percentile(peaks, pct, axis=1, method="higher"))
    np.testing.assert_allclose(st[f"{t}_p90"], np.sort(peaks, axis=1)[:, 18])
    # the lowest knot height's bad tail is its low end: P90 of the minimum = its 2nd smallest of 20
    # a minimum's bad tail is low, and named by its level: the 10 % quantile, the 2nd lowest of 20
    np.testing.assert_allclose(st["min_knot_height_m_p10"], np.sort(1000 - 2e-3 * peaks, axis=1)[:, 1])
    assert "min_knot_height_m_p90" not in st and "min_knot_height_m_gumbel_p10" in st
    slack = np.where(peaks > 2e4, peaks / 1e3, 0.0)  # zero in most seeds of the calm condition
    np.testing.assert_allclose(st["slack_time_s_mean"], slack.mean(1))
    np.testing.assert_allclose(st["slack_time_s_p90"], np.sort(slack, axis=1)[:, 18])
    assert st["max_snap_tension_n_p50"].attrs["units"] == "N" and "max_snap_tension_n_gumbel_mode" not in st
    _, beta = stats.gumbel_r.fit_loc_scale(peaks[1])  # moments with the n-divided variance
    beta *= math.sqrt(20 / 19)  # gumbel_fit uses the unbiased one
    mu = peaks[1].mean() - beta * stats.gumbel_r.mean()
    assert float(st[f"{t}_gumbel_mode"][1]) == pytest.approx(mu, rel=1e-9)
    assert float(st[f"{t}_gumbel_p90"][1]) == pytest.approx(stats.gumbel_r.ppf(0.9, mu, beta), rel=1e-9)
    k = (peaks >= LIMITS.allowed_tension_n).sum(1)
    np.testing.assert_allclose(st["exceed_tension"], k / 20)
    np.testing.assert_allclose(st["exceed_tension_hi"], stats.beta.ppf(0.975, k + 1, 20 - k))
    u = np.maximum(peaks / 3e4, peaks / 300 / 100)  # tension and offset utilisations; clearance 0.04
    np.testing.assert_allclose(
        st["utilisation_quantile"], np.quantile(np.maximum(u, 2 / 20), 0.9, axis=1, method="higher")
    )
    q90 = np.quantile(u, 0.9, axis=1, method="higher")
    expected = np.where(q90 >= 1, risk.UNSAFE, np.where(q90 >= LIMITS.caution_fraction, risk.CAUTION, risk.SAFE))
    assert list(st["risk_class"].values) == list(expected)
    assert list(st["risk_class"].values) != list(
        seeds.statistics(_sweep(peaks), LIMITS, quantile=1.0)["risk_class"].values
    )  # the worst seed would call the calm condition unsafe
    assert st.attrs["seeds"] == 20 and "P90" in st["risk_class"].attrs["description"]


def test_a_seed_that_did_not_finish_makes_its_condition_unknown_and_is_left_out():
    peaks = np.full((2, 5), 1e4)
    peaks[1, 3] = 3.2e4  # one ok seed exceeds the tension limit
    peaks[1, 2] = 9e5  # the diverged run's runaway peak: in no statistic
    status = np.full((2, 5), Status.OK, np.int8)
    status[1, 2] = Status.DIVERGED
    st = seeds.statistics(_sweep(peaks, status), LIMITS)
    assert list(st["risk_class"].values) == [risk.SAFE, risk.UNKNOWN]
    assert list(st["seeds_ok"].values) == [5, 4]
    np.testing.assert_allclose(st["exceed_tension"], [0.0, 1 / 4])  # of the 4 ok seeds
    np.testing.assert_allclose(st["peak_main_tension_n_mean"][1], (3 * 1e4 + 3.2e4) / 4)
    np.testing.assert_allclose(st["peak_main_tension_n_p99"][1], 3.2e4)
    p, lo, hi = seeds.exceedance_interval(np.array([0, 1]), np.array([0, 4]))
    assert np.isnan(p[0]) and np.isnan(lo[0]) and np.isnan(hi[0]) and p[1] == 0.25


def test_with_seeds_as_the_only_axis_the_report_judges_one_condition():
    import types

    from balloonjax.io import report

    one = _sweep(np.linspace(1e4, 2e4, 10)[None].repeat(2, 0)).isel(speed_m_s=0, drop=True)
    judged, note, _ = report.sweep._judged(types.SimpleNamespace(risk=LIMITS), one)
    assert judged["risk_class"].dims == () and note == " (P90 over 10 seeds)"
    assert float(judged["peak_main_tension_n"]) == 2e4  # the 10th of 10: the largest


def test_statistics_need_a_seed_axis():
    ds = _sweep(np.ones((2, 3))).isel({seeds.SEED_DIM: 0})
    with pytest.raises(ValueError, match="seeds"):
        seeds.statistics(ds, LIMITS)


def test_every_peak_metric_is_judged_by_its_bad_tail():
    """Maxima (tensions, offset, pitch) have their bad tail high, the lowest knot height low: P90 of 20
    seeds is the 19th smallest of a maximum and the 2nd smallest of a minimum, and the Gumbel mode is the
    moment fit mean -+ gamma s sqrt(6) / pi (s the unbiased standard deviation), worked here in numpy."""
    rng = np.random.default_rng(11)
    ds = _sweep(rng.uniform(5e3, 2e4, (2, 20)))
    ds["max_pitch_excursion_deg"] = ds["max_pitch_excursion_deg"] * rng.uniform(0.5, 3.0, (2, 20))  # not constant
    st = seeds.statistics(ds, LIMITS)

    def beta_of(v):
        return v.std(axis=1, ddof=1) * math.sqrt(6.0) / math.pi

    for name in ("peak_main_tension_n", "peak_anchor_tension_n", "peak_abs_offset_m", "max_pitch_excursion_deg"):
        v = ds[name].values
        np.testing.assert_allclose(st[f"{name}_p90"], np.sort(v, axis=1)[:, 18], err_msg=name)
        np.testing.assert_allclose(st[f"{name}_p99"], v.max(1), err_msg=name)
        mode = v.mean(1) - 0.5772156649015329 * beta_of(v)
        np.testing.assert_allclose(st[f"{name}_gumbel_mode"], mode, rtol=1e-12, err_msg=name)
        assert f"{name}_gumbel_p90" in st and f"{name}_p10" not in st, name
    h = ds["min_knot_height_m"].values
    np.testing.assert_allclose(st["min_knot_height_m_p10"], np.sort(h, axis=1)[:, 1])
    np.testing.assert_allclose(st["min_knot_height_m_p1"], h.min(1))
    np.testing.assert_allclose(st["min_knot_height_m_gumbel_mode"], h.mean(1) + 0.5772156649015329 * beta_of(h))


def test_the_seed_dimension_is_the_one_a_seeds_sweep_has():
    from pathlib import Path

    from balloonjax.io import config

    cfg = config.load(Path(__file__).parents[1] / "sweeps" / "turbulence.toml")
    assert seeds.SEED_DIM in cfg.sweep.dims


def test_the_statistics_are_labelled_by_condition_not_by_seed():
    st = seeds.statistics(_sweep(np.full((2, 4), 1e4)), LIMITS)
    assert seeds.SEED_DIM not in st.coords and st["speed_m_s"].values.tolist() == [5.0, 10.0]
    assert st["seeds_ok"].attrs["units"] == "1" and st["seeds_ok"].values.tolist() == [4, 4]


def test_statistics_over_two_condition_axes_are_per_cell_and_a_peak_at_the_limit_exceeds_it():
    """A vertical x speed x seed grid: every statistic is of its own cell (worked in numpy per cell), the
    seed axis last or not; a seed whose peak is exactly the allowed tension (margin 0, utilisation 1)
    counts as an exceedance; the exceedance variables are probabilities (units 1) with their interval
    named by its confidence."""
    rng = np.random.default_rng(5)
    peaks = rng.uniform(5e3, 2.8e4, (3, 2, 10))  # vertical, speed, seed
    peaks[1, 0, 4] = LIMITS.allowed_tension_n  # exactly at the limit
    peaks[2, 1, :3] = 3.5e4  # three seeds over it
    ds = xr.concat([_sweep(p) for p in peaks], dim="vertical_m_s").assign_coords(vertical_m_s=[-2.0, 0.0, 2.0])
    ds = ds.transpose(seeds.SEED_DIM, ...)  # the seed axis first: the statistics find it by name
    st = seeds.statistics(ds, LIMITS)
    assert st["risk_class"].dims == ("vertical_m_s", "speed_m_s")
    k = (peaks >= 3e4).sum(-1)
    assert k.tolist() == [[0, 0], [1, 0], [0, 3]]
    np.testing.assert_array_equal(st["exceed_tension"].transpose("vertical_m_s", "speed_m_s"), k / 10)
    np.testing.assert_allclose(
        st["exceed_tension_lo"].transpose("vertical_m_s", "speed_m_s"),
        np.where(k > 0, stats.beta.ppf(0.025, k, 10 - k + 1), 0.0),
    )
    for s, end in (("", None), ("_lo", "low"), ("_hi", "high")):
        attrs = st[f"exceed_tension{s}"].attrs
        assert attrs["units"] == "1" and (end is None or attrs["description"] == f"95% interval, {end}")
    beta = peaks.std(axis=-1, ddof=1) * math.sqrt(6.0) / math.pi
    mode = st["peak_main_tension_n_gumbel_mode"].transpose("vertical_m_s", "speed_m_s")
    np.testing.assert_allclose(mode, peaks.mean(-1) - 0.5772156649015329 * beta, rtol=1e-12)
    p90 = st["peak_main_tension_n_gumbel_p90"].transpose("vertical_m_s", "speed_m_s")
    np.testing.assert_allclose(p90, stats.gumbel_r.ppf(0.9, peaks.mean(-1) - 0.5772156649015329 * beta, beta))
    u = np.maximum(np.maximum(peaks / 3e4, peaks / 300 / 100), 2 / 20)  # tension, offset, slack utilisations
    q90 = u.max(-1)  # P90 of 10 seeds as an order statistic: rank ceil(9 x 0.9) + 1 = 10, the largest
    np.testing.assert_allclose(st["utilisation_quantile"].transpose("vertical_m_s", "speed_m_s"), q90)
    expected = np.where(q90 >= 1, risk.UNSAFE, np.where(q90 >= LIMITS.caution_fraction, risk.CAUTION, risk.SAFE))
    np.testing.assert_array_equal(st["risk_class"].transpose("vertical_m_s", "speed_m_s"), expected)
    assert st["risk_class"].attrs["units"] == "1" and st["utilisation_quantile"].attrs["units"] == "1"


def test_the_class_counts_give_the_conditions_at_the_seed_quantile_then_the_seed_runs():
    # 10 seeds at 5 and 10 m/s; at 10 m/s seeds 3 and 7 peak at 28 kN (utilisation 28/30, caution), the
    # rest at 10 kN (safe): the P90 ('higher', the 10th of 10) of 10 m/s is a caution seed, of 5 m/s safe
    from balloonjax.io import page_sweep
    from balloonjax.io.report import class_counts_text

    peaks = np.full((2, 10), 1e4)
    peaks[1, [3, 7]] = 2.8e4
    ds = _sweep(peaks)
    st = seeds.statistics(ds, LIMITS, LIMITS.seed_quantile)
    want = (
        "risk classes per condition (P90 over 10 seeds): {'safe': 1, 'caution': 1, 'unsafe': 0, 'unknown': 0}; "
        "per seed run: {'safe': 18, 'caution': 2, 'unsafe': 0, 'unknown': 0}"
    )
    assert class_counts_text(ds, LIMITS) == want == class_counts_text(ds, LIMITS, st)
    one = ds.isel({seeds.SEED_DIM: 0})  # no seed axis: the scenarios only
    assert class_counts_text(one, LIMITS) == "risk classes: {'safe': 2, 'caution': 0, 'unsafe': 0, 'unknown': 0}"
    page = page_sweep.class_counts(ds, st)  # report.html's table: the same counts, each column labelled
    assert "<th>conditions (P90 over 10 seeds)</th><th>seed runs</th>" in page
    assert "<td>safe</td><td>1</td><td>18</td>" in page and "<td>caution</td><td>1</td><td>2</td>" in page
    assert "<th>scenarios</th>" in page_sweep.class_counts(one, None)
