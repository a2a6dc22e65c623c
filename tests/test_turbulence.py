"""Turbulence, discrete gusts and their use by the model (docs/model.md §15).

The spectra are checked against their own integrals and MIL-HDBK-1797's rules by hand; generated
fields against the target PSD (Welch, within the estimator's spread), variance (within the seeds'
sampling error) and coherence; the interpolant for C1; gusts for their peak and window.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, signal

import balloonjax as bj
from balloonjax.errors import ConfigError
from balloonjax.io import config
from balloonjax.model import turbulence as T
from balloonjax.model import wind
from balloonjax.studies import sweep

U = 10.0  # mean speed [m/s] of the generated-field tests
L_U, L_W = 40.0, 25.0  # length scales [m]: corners at U / (2 pi L) ~ 0.04-0.06 Hz, well inside the band
DURATION_S, SEEDS = 400.0, 32


def _wind(**kw):
    base = dict(
        speed_m_s=U,
        turbulence="dryden",
        turbulence_intensity=0.1,
        vertical_intensity=0.08,
        length_u_m=L_U,
        length_w_m=L_W,
        coherence="frozen",
    )
    return bj.WindParams(**{**base, **kw})


def _fields(w, seeds=SEEDS, heights_m=(0.0,)):
    """Fields of ``seeds`` seeds of ``w`` at points ``heights_m`` (one vmapped call): values (seeds, n_t, 2, n_c)."""
    batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (seeds,)), w)
    batch = dataclasses.replace(batch, turbulence_seed=jnp.arange(seeds, dtype=float))
    heights = jnp.asarray(heights_m)
    return np.asarray(jax.jit(jax.vmap(lambda q: T.synthesize(q, DURATION_S, heights).values))(batch))


def _field(w, duration_s, heights_m=(0.0,)):
    return jax.jit(T.synthesize, static_argnums=1)(w, duration_s, jnp.asarray(heights_m))


@pytest.mark.parametrize("spectrum", T.SPECTRA)
@pytest.mark.parametrize("component", ["u", "w"])
def test_each_spectrum_integrates_to_its_variance(spectrum, component):
    f = np.geomspace(1e-7, 1e5, 400_001)
    s = np.asarray(T.psd(spectrum, component, f, 2.0, 300.0, 12.0))
    np.testing.assert_allclose(np.trapezoid(s, f), 4.0, rtol=2e-4)  # sigma^2, the missing tails < 1e-4
    if spectrum == "dryden":  # the closed-form share below f, used for the resolved band
        cdf = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(f))]) / 4.0
        i = np.searchsorted(f, [0.001, 0.01, 0.1])
        np.testing.assert_allclose(T.dryden_cdf(component, f[i], 300.0, 12.0), cdf[i], atol=2e-4)


def test_mil_hdbk_1797_rules_by_hand():
    h_ft = 100.0
    k = 0.177 + 0.000823 * h_ft
    lu, lw, ratio = T.mil_hdbk_1797(h_ft * T.FT_M, "dryden")
    np.testing.assert_allclose([lu, lw, ratio], [h_ft / k**1.2 * T.FT_M, h_ft * T.FT_M, k**0.4])
    assert T.mil_hdbk_1797(h_ft * T.FT_M, "von-karman")[1] == pytest.approx(h_ft / 2 * T.FT_M)
    np.testing.assert_allclose(T.mil_hdbk_1797(1000.0, "dryden"), [1750 * T.FT_M, 1750 * T.FT_M, 1.0])
    np.testing.assert_allclose(T.mil_hdbk_1797(1000.0, "von-karman"), [2500 * T.FT_M, 1250 * T.FT_M, 1.0])
    for spectrum in T.SPECTRA:  # continuous where the rules change (linear between 1000 and 2000 ft)
        for edge_ft in (1000.0, 2000.0):
            lo, hi = (np.array(T.mil_hdbk_1797((edge_ft + d) * T.FT_M, spectrum)) for d in (-1e-6, 1e-6))
            np.testing.assert_allclose(lo, hi, rtol=1e-6)


def test_generated_fields_have_the_target_psd_and_variance():
    fields = _fields(_wind(turbulence="dryden")), _fields(_wind(turbulence="von-karman"))
    dt = bj.WindParams.turbulence_dt_s
    n_t = fields[0].shape[1]
    df = 1.0 / (n_t * dt)
    nyquist = 0.5 / dt
    for values, spectrum in zip(fields, T.SPECTRA, strict=True):
        for c, (component, sigma, length) in enumerate((("u", 1.0, L_U), ("w", 0.8, L_W))):
            x = values[:, :, c, 0]
            nper = 512
            f, pxx = signal.welch(x, fs=1 / dt, nperseg=nper, noverlap=0, axis=-1)
            est = pxx.mean(axis=0)
            dof = 2 * (n_t // nper) * x.shape[0]
            target = np.asarray(T.psd(spectrum, component, f, sigma, length, U))
            band = (f >= 4 / (nper * dt)) & (f <= 0.8 * nyquist)
            ratio = est[band] / target[band]
            # chi^2 spread of each bin: sqrt(2 / dof) ~ 0.06; 5 of those, plus the window's ~2 % bias
            assert np.all(np.abs(ratio - 1) < 5 * np.sqrt(2 / dof) + 0.02), (
                spectrum,
                component,
                ratio.min(),
                ratio.max(),
            )
            # variance of the resolved band (f_1 .. Nyquist): Dryden's closed form, von Karman's by quadrature
            if spectrum == "dryden":
                cdf = T.dryden_cdf
                resolved = sigma**2 * float(cdf(component, nyquist, length, U) - cdf(component, 0.5 * df, length, U))
            else:
                args = (spectrum, component)
                resolved = integrate.quad(
                    lambda f, a=args, s=sigma, n=length: float(T.psd(*a, f, s, n, U)), 0.5 * df, nyquist, limit=200
                )[0]
            per_seed = (x**2).mean(axis=1)  # the series' mean is exactly 0 (no f = 0 term)
            assert abs(per_seed.mean() - resolved) < 4 * per_seed.std(ddof=1) / np.sqrt(len(per_seed))
            assert resolved > 0.9 * sigma**2  # the band holds most of the variance


@pytest.mark.parametrize("kind", ["davenport", "iec"])
@pytest.mark.parametrize("heights_m", [(0.0, 10.0), (0.0, 3.0, 10.0), (10.0, 0.0, 3.0)])
def test_coherence_between_two_heights_is_the_target(kind, heights_m):
    """Every pair of points has the target coherence at its separation: two points 10 m apart, and
    three on unequal gaps (3 and 7 m), also given out of height order (the recursion runs over the
    sorted heights, the columns keep the points' order)."""
    w = _wind(coherence=kind, coherence_decay=2.0, coherence_length_m=60.0)
    values = _fields(w, heights_m=heights_m)
    dt = w.turbulence_dt_s
    nper = 256
    n_avg = (values.shape[1] // nper) * values.shape[0]  # independent segments each bin averages
    for i in range(len(heights_m)):
        for k in range(i + 1, len(heights_m)):
            u_i, u_k = values[:, :, 0, i], values[:, :, 0, k]
            f, s12 = signal.csd(u_i, u_k, fs=1 / dt, nperseg=nper, noverlap=0, axis=-1)
            _, s11 = signal.welch(u_i, fs=1 / dt, nperseg=nper, noverlap=0, axis=-1)
            _, s22 = signal.welch(u_k, fs=1 / dt, nperseg=nper, noverlap=0, axis=-1)
            gamma = s12.mean(0) / np.sqrt(s11.mean(0) * s22.mean(0))  # coherency: real, as Veers builds it
            target = np.asarray(T.coherence(kind, f, abs(heights_m[k] - heights_m[i]), U, 2.0, 60.0))
            band = (f >= 4 / (nper * dt)) & (target > 0.05)
            assert band.sum() >= 5
            # sd of the coherency's real part in a bin ~ (1 - g^2) / sqrt(2 n_avg)
            sd = (1 - target[band] ** 2) / np.sqrt(2 * n_avg)
            err = gamma.real[band] - target[band]
            assert np.all(np.abs(err) < 4 * sd), ((i, k), np.max(np.abs(err) / sd))
            assert abs(np.mean(err / sd)) < 4 / np.sqrt(band.sum())  # and no bias over the band
            assert np.all(np.abs(gamma.imag[band]) < 4 / np.sqrt(2 * n_avg))


def test_same_seed_same_series_in_any_batch_and_different_seeds_uncorrelated():
    w = _wind()
    single = np.asarray(_field(dataclasses.replace(w, turbulence_seed=5.0), DURATION_S).values)
    again = _field(dataclasses.replace(w, turbulence_seed=5.0), DURATION_S).values
    np.testing.assert_array_equal(again, single)
    batch = _fields(w, seeds=8)  # batched products round differently: the same series to ~1e-15 m/s
    np.testing.assert_allclose(batch[5], single, rtol=0, atol=1e-13)
    np.testing.assert_allclose(_fields(w, seeds=6)[5], single, rtol=0, atol=1e-13)  # and in another batch
    key = jax.random.key(5)  # the draws themselves are bitwise the same in a batch
    one = T._normal(key, (3, 7))
    many = jax.vmap(lambda s: T._normal(jax.random.key(s), (3, 7)))(jnp.arange(8, dtype=jnp.uint32))
    np.testing.assert_array_equal(many[5], one)
    x = batch[:, :, 0, 0]
    rho = np.corrcoef(x)[np.triu_indices(8, 1)]  # 28 pairs of distinct seeds
    n_eff = x.shape[1] * w.turbulence_dt_s / (2 * L_U / U)  # samples per integral time scale
    assert abs(rho.mean()) < 4 / np.sqrt(n_eff * len(rho))
    assert np.all(np.abs(rho) < 5 / np.sqrt(n_eff))


def test_synthesis_is_plain_array_operations_with_cholesky_and_fft_results():
    """A batched LAPACK Cholesky or an XLA FFT inside the sweep's program deadlocked a sweep split over
    two CPU devices (each waits on work queued to the pool both devices' programs occupy). The
    hand-written pieces give LAPACK's and the FFT's results, and the compiled program calls neither.
    The height recursion stands in for a Cholesky factor because both coherence forms are exp(-c dz)
    (the coherence across a span is the product of its parts'): a form without that property fails here."""
    rng = np.random.default_rng(0)
    f, dz = np.array([0.0, 0.01, 0.1, 1.0, 4.9]), 37.0
    for kind in ("davenport", "iec"):
        q = np.asarray(T.coherence(kind, f, dz, U, 12.0, 340.2))
        for lag in (2, 5, 10):
            np.testing.assert_allclose(T.coherence(kind, f, lag * dz, U, 12.0, 340.2), q**lag, rtol=1e-13)
        parts = T.coherence(kind, f, 0.3 * dz, U, 12.0, 340.2) * T.coherence(kind, f, 0.7 * dz, U, 12.0, 340.2)
        np.testing.assert_allclose(parts, q, rtol=1e-13)
    heights = np.cumsum(rng.uniform(1.0, 60.0, size=11))  # unequal gaps
    decay = np.array([1e-4, 0.005, 0.05, 50.0])[:, None]  # per metre: coherence exp(-c dz) of each gap
    q = np.exp(-decay * np.diff(heights)[None, :])
    factor = np.stack([T._markov_in_height(jnp.asarray(q), jnp.broadcast_to(e, (4, 11))) for e in np.eye(11)], -1)
    target = np.exp(-decay[:, :, None] * np.abs(heights[:, None] - heights[None, :]))
    np.testing.assert_allclose(factor, np.linalg.cholesky(target), atol=1e-13)
    for n in (64, T.grid_times(30.0, 0.1)):  # a power of two, and 304 = 16 x 19 (a grid's own length)
        coef = rng.normal(size=(n // 2 + 1, 3)) + 1j * rng.normal(size=(n // 2 + 1, 3))
        expected = np.real(np.fft.ifft(np.concatenate([coef, np.zeros((n - coef.shape[0], 3))]), axis=0) * n)
        np.testing.assert_allclose(T._real_synthesis(jnp.asarray(coef), n), expected, rtol=0, atol=1e-12)
    assert T.grid_times(30.0, 0.1) == 304 and T._factors(304) == (16, 19)
    hlo = (
        jax.jit(jax.vmap(lambda q: T.synthesize(q, 60.0, jnp.array([0.0, 40.0, 90.0])).values))
        .lower(jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (2,)), _wind(coherence="iec")))
        .as_text()
    )
    assert "custom_call" not in hlo and "stablehlo.fft" not in hlo


def test_the_field_is_c1_in_time_and_interpolates_its_samples():
    field = _field(_wind(coherence="iec"), 60.0, (0.0, 30.0, 60.0, 90.0))
    dt = field.dt_s
    at = jax.jit(T.at_time)
    for k in (3, 17, 101):
        node = k * dt
        np.testing.assert_allclose(at(field, node).value, field.values[k + 1], atol=1e-12)
        left, right = at(field, node - 1e-9), at(field, node + 1e-9)
        np.testing.assert_allclose(left.value, right.value, atol=1e-7)
        np.testing.assert_allclose(left.rate, right.rate, atol=1e-6)  # slope continuous across the node
        t = node + 0.37 * dt  # inside a piece: the rate is the derivative of the value
        fd = (at(field, t + 1e-6).value - at(field, t - 1e-6).value) / 2e-6
        np.testing.assert_allclose(at(field, t).rate, fd, atol=1e-6)


def test_each_point_reads_its_own_column_and_a_frozen_field_its_one_series():
    """Point k of a field drawn for n points is its column k, values and rates; counts past n read the
    padding columns (5 points stored as 8: the cable's ghost rows), which repeat the last point."""
    field = _field(_wind(coherence="iec"), 30.0, (5.0, 20.0, 33.0, 60.0, 80.0))
    assert field.values.shape[1:] == (2, 8) and T.columns(5) == 8 and field.n_heights == 5
    col = T.at_time(field, 7.3)
    for rate in (False, True):
        a = np.asarray(col.rate if rate else col.value)
        np.testing.assert_array_equal(np.stack(T.at_points(col, 8, rate=rate)), a)
        np.testing.assert_array_equal(a[:, 5:], np.repeat(a[:, 4:5], 3, axis=1))
        for k in range(5):
            np.testing.assert_array_equal(np.stack(T.at_point(col, k, rate=rate)), a[:, k])
    frozen = T.at_time(_field(_wind(), 30.0, (5.0, 20.0, 33.0)), 7.3)
    assert frozen.value.shape == (2, 1)
    np.testing.assert_array_equal(np.stack(T.at_points(frozen, 6)), np.repeat(frozen.value, 6, axis=1))
    np.testing.assert_array_equal(np.stack(T.at_point(frozen, 4, rate=True)), frozen.rate[:, 0])


def test_wind_adds_the_ramped_field_and_its_rate():
    w = _wind(coherence="iec", start_s=2.0, ramp_s=4.0)
    field = _field(w, 30.0, (10.0, 60.0))
    y = jnp.array([10.0, 60.0])

    def wind_at(t, rate=False):
        col = T.at_time(field, t)
        return np.stack(wind.components(w, t, y, rate=rate, gusts=(T.at_points(col, 2), T.at_points(col, 2, True))))

    for t in (1.03, 3.33, 12.04):  # inside the field's cubic pieces (at a grid time its slope is C1 only)
        r, _ = wind.ramp(w, t)
        u, v = T.at_points(T.at_time(field, t), 2)
        np.testing.assert_allclose(wind_at(t), np.stack([-U * r - r * u, r * v]), atol=1e-12)
        fd = (wind_at(t + 1e-6) - wind_at(t - 1e-6)) / 2e-6
        np.testing.assert_allclose(wind_at(t, rate=True), fd, atol=1e-5)


def test_the_hull_and_every_segment_see_the_target_variance():
    """Each point that samples the field has its own series, drawn at its windless height (the n
    segments' midpoints, then the hull): every one carries the target variance, and the RHS's wind
    at the hull is the hull's series. The grid this replaced (11 heights on [0, knot + hull length],
    linear between them) gave a point between two heights w0^2 + w1^2 + 2 w0 w1 rho of it, rho the
    gap's variance-weighted coherence: the full system's hull, at 1012 m, 0.71-0.81 (docs/model.md §15);
    this test's bound is 4 standard errors, ~0.04 of the target."""
    from balloonjax.model import dynamics
    from balloonjax.solve import equilibrium, simulate

    n = 4
    w = _wind(coherence="iec", start_s=0.0, ramp_s=1.0)
    p = bj.full_system(n).replace(wind=w)
    heights = np.asarray(equilibrium.turbulence_heights_m(p))
    y = equilibrium.windless_state(p)
    nodes = np.concatenate([[0.0], np.asarray(y.node_pos_m[1]), [np.asarray(equilibrium.windless_heights_m(p))[-1]]])
    np.testing.assert_allclose(heights, np.append(0.5 * (nodes[1:] + nodes[:-1]), y.pos_m[1]), rtol=1e-15)
    assert np.all(np.diff(heights) > 0) and heights[-1] > nodes[-1]  # ascending: the hull above the knot
    batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (SEEDS,)), w)
    batch = dataclasses.replace(batch, turbulence_seed=jnp.arange(SEEDS, dtype=float))
    values = np.asarray(jax.jit(jax.vmap(lambda q: simulate.field_for(p.replace(wind=q), DURATION_S).values))(batch))[
        :, :, :, : n + 1
    ]
    nyquist, df = 0.5 / w.turbulence_dt_s, 1.0 / (values.shape[1] * w.turbulence_dt_s)
    for c, (component, sigma, length) in enumerate((("u", 1.0, L_U), ("w", 0.8, L_W))):
        target = sigma**2 * float(
            T.dryden_cdf(component, nyquist, length, U) - T.dryden_cdf(component, 0.5 * df, length, U)
        )
        per_seed = (values[:, :, c, :] ** 2).mean(axis=1)  # (seeds, points)
        se = per_seed.std(axis=0, ddof=1) / np.sqrt(SEEDS)
        assert np.all(np.abs(per_seed.mean(axis=0) - target) < 4 * se), (per_seed.mean(axis=0) / target, se / target)
    field = simulate.field_for(p, 60.0)
    rhs = jax.jit(dynamics.rhs_with_aux)
    for t in (5.0, 17.3, 42.0):
        got = np.asarray(rhs(t, y, dynamics.prepare(p, field))[1].wind_m_s)
        hull = np.asarray(T.at_point(T.at_time(field, t), n))
        np.testing.assert_allclose(got, [-U - hull[0], hull[1]], rtol=1e-14)


@pytest.mark.parametrize("shape", ["1-cosine", "iec-eog"])
def test_discrete_gust_peaks_at_its_amplitude_mid_window_and_is_zero_outside(shape):
    w = bj.WindParams(
        speed_m_s=8.0, gust=shape, gust_speed_m_s=5.0, gust_vertical_m_s=-2.0, gust_start_s=30.0, gust_duration_s=8.0
    )
    peak = 1.0 if shape == "1-cosine" else 0.74  # IEC's EOG rises 0.74 V_gust above the mean
    dip = 0.0 if shape == "1-cosine" else -0.26806  # and dips 0.268 V_gust below it (tau = 0.234, 0.766)
    t = np.linspace(20.0, 45.0, 25_001)
    v = np.asarray(jax.vmap(lambda s: wind.velocity(w, s, 500.0))(t))
    gx, gy = -v[:, 0] - 8.0, v[:, 1]  # the gust's part (the ramp is complete by 20 s)
    assert t[np.argmax(gx)] == pytest.approx(34.0, abs=1e-3)
    np.testing.assert_allclose([gx.max(), gy.min()], [5.0 * peak, -2.0 * peak], rtol=1e-9)
    assert gx.min() == pytest.approx(5.0 * dip, abs=1e-4)
    outside = (t <= 30.0) | (t >= 38.0)
    assert np.all(gx[outside] == 0) and np.all(gy[outside] == 0)
    fd = (wind.velocity(w, 33.1 + 1e-6, 500.0) - wind.velocity(w, 33.1 - 1e-6, 500.0)) / 2e-6
    np.testing.assert_allclose(wind.acceleration(w, 33.1, 500.0), fd, atol=1e-6)
    by_length = dataclasses.replace(w, gust_length_m=80.0)  # 80 m passing at 8 m/s: 10 s
    np.testing.assert_allclose(wind.gust_duration_s(by_length), 10.0)
    assert float(wind.steady_time_s(w)) == pytest.approx(39.0)  # steady solves see the gust over


def _config(**wind_tables):
    base = {
        "system": {"preset": "full", "segments": 5},
        "integration": {"dt_s": 5e-3, "duration_s": 60.0, "output_dt_s": 0.5},
        "wind": {"speed_m_s": [10.0], "kind": ["ramp", "turbulence"], "turbulence": {"intensity": 0.1}},
    }
    base["wind"].update(wind_tables)
    return base


RATIO = "wind.turbulence.vertical_ratio"


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"kind": ["ramp", "hurricane"]}, "wind.kind[1]"),
        ({"turbulence": {"intensity": -0.1}}, "wind.turbulence.intensity"),
        ({"turbulence": {"intensity": 0.1, "length_u_m": 0.0}}, "wind.turbulence.length_u_m"),
        ({"turbulence": {"intensity": 0.1, "heights": 11}}, "wind.turbulence.heights"),  # no grid: a series per point
        ({"turbulence": {"intensity": 0.1, "top_m": 1100.0}}, "wind.turbulence.top_m"),
        ({"turbulence": {"intensity": 0.1, "dt_s": 0.0123}}, "wind.turbulence.dt_s"),
        ({"turbulence": {"intensity": 0.1, "seed": 1.5}}, "wind.turbulence.seed"),  # 1.5 would draw seed 1's field
        ({"turbulence": {"intensity": 0.1, "vertical_ratio": 0.5, "vertical_intensity": 0.05}}, RATIO),
        ({"turbulence": {"intensity": 0.1, "vertical_ratio": -0.5}}, RATIO),
        ({"turbulence": {"intensity": 0.1, "spectrum": "kaimal"}}, "wind.turbulence.spectrum"),
        ({"kind": "ramp"}, "wind.turbulence"),
        ({"gust": {"speed_m_s": 3.0}}, "wind.gust"),
    ],
)
def test_bad_wind_kinds_are_refused_naming_the_key(change, key):
    with pytest.raises(ConfigError) as e:
        config.parse(_config(**change), "t.toml")
    msg = str(e.value)
    assert msg.startswith(f"t.toml: {key} = ") and "\n" not in msg, msg


def test_each_series_drives_its_own_segment_or_the_hull_only():
    """A gust added to point k's u' or w' alone moves only what segment k touches: its two end nodes
    (the knot's segment also the balloon); the hull's series (point n) moves the balloon and no node,
    though the cable's ghost rows read that column too (their segments have no length). A gust that
    is zero at t but rising (only the rate changes) moves the balloon, through added mass, only when
    it is the hull's: the segments read no rate."""
    from balloonjax.model import dynamics
    from balloonjax.solve import equilibrium, simulate

    n, t = 5, 12.3
    p = bj.full_system(n).replace(wind=_wind(coherence="iec", start_s=0.0, ramp_s=1.0))
    y = equilibrium.windless_state(p)
    field = simulate.field_for(p, 30.0)
    sample_t = (jnp.arange(field.values.shape[0], dtype=jnp.float64) - 1.0) * field.dt_s
    rhs = jax.jit(dynamics.rhs)
    base = rhs(t, y, dynamics.prepare(p, field))

    def moved(bump, c, k):  # (free nodes 1..n-1 that moved, did the balloon move)
        d = rhs(t, y, dynamics.prepare(p, dataclasses.replace(field, values=field.values.at[:, c, k].add(bump))))
        dn = np.abs(np.asarray(d.node_vel_m_s) - np.asarray(base.node_vel_m_s)).max(axis=0)
        db = np.abs(np.asarray(d.vel_body_m_s) - np.asarray(base.vel_body_m_s)).max()
        return set(np.flatnonzero(dn > 1e-9 * np.abs(np.asarray(base.node_vel_m_s)).max()) + 1), bool(db > 1e-12)

    for c in (0, 1):
        for k in range(n + 1):
            ends = {k, k + 1} & set(range(1, n)) if k < n else set()
            assert moved(2.0, c, k) == (ends, k >= n - 1), (c, k)
            assert moved(2.0 * (sample_t - t), c, k) == (set(), k == n), (c, k)  # the cubic is exact on a line


def test_a_field_drawn_for_another_cable_is_refused_in_one_line():
    """The field covers the cable by construction (a series per segment and the hull); one drawn for
    another cable, handed to the Python API, is refused naming it rather than read past its columns."""
    from balloonjax.model import dynamics
    from balloonjax.solve import simulate

    p = bj.full_system(5).replace(wind=_wind(coherence="iec"))
    own = simulate.field_for(p, 10.0)
    assert own.n_heights == 6  # its 5 segments and the hull

    def drawn_for(n_points):  # a field of another cable's shape (what field_for gives it)
        return T.Field(
            values=jnp.zeros((own.values.shape[0], 2, T.columns(n_points))), dt_s=own.dt_s, n_heights=n_points
        )

    for other_n in (3, 6):  # 6: its 7 series are stored in 8 columns, as this cable's 6 are
        with pytest.raises(bj.ParameterError) as e:
            dynamics.prepare(p, drawn_for(other_n + 1))
        msg = str(e.value)
        assert msg.startswith(f"field: drawn for {other_n + 1} points, but a cable of 5 segments") and "\n" not in msg
    assert T.columns(7) == own.values.shape[2]  # the equal padded width the count check must see past
    dynamics.prepare(p, own)
    dynamics.prepare(p, drawn_for(1))  # frozen: one series


def test_turbulence_defaults_follow_mil_hdbk_1797_at_the_knot_and_seeds_are_an_axis():
    cfg = config.parse(_config(turbulence={"intensity": 0.1, "seeds": 3}), "t.toml")
    w = cfg.sweep.params.wind
    lu, lw, ratio = T.mil_hdbk_1797(1000.0, "dryden")
    assert (w.length_u_m, w.length_w_m) == pytest.approx((lu, lw), rel=2e-3)  # the knot is ~1000 m up
    assert (w.vertical_intensity, w.vertical_ratio) == pytest.approx((0.0, ratio), rel=2e-3)
    assert cfg.sweep.axes[-1].path == "wind.turbulence_seed" and cfg.sweep.axes[-1].values == (0.0, 1.0, 2.0)


def _sigma_w_sweep(axes, **turbulence):
    """A parsed sweep over ``axes`` with the knot at 200 m (656 ft: MIL-HDBK-1797's sigma_w / sigma_u
    is 0.875 there, not the isotropic 1 of 1 km) and a 10 m/s mean wind."""
    data = _config(speed_m_s=10.0, turbulence={"intensity": 0.1, **turbulence})
    data["system"] = {**data["system"], "knot_height_m": 200.0}
    data["risk"] = {"min_clearance_m": 100.0}  # below the knot
    return config.parse({**data, "axes": axes}, "t.toml").sweep


def test_an_intensity_axis_carries_the_vertical_intensity_unless_that_is_given():
    """sigma_w follows an [axes] intensity by MIL-HDBK-1797's ratio (a sigma_w / U fixed from the base
    intensity would keep w' turbulence at intensity 0); a given or swept vertical_intensity is sigma_w / U
    alone (no ratio on top of it)."""
    ratio = T.mil_hdbk_1797(200.0, "dryden")[2]
    assert 0.8 < ratio < 0.95
    cases = [
        ({"wind.turbulence_intensity": [0.0, 0.2]}, {}, lambda v: (v, ratio * v)),
        ({"wind.turbulence_intensity": [0.0, 0.2]}, {"vertical_intensity": 0.05}, lambda v: (v, 0.05)),
        ({"wind.turbulence_intensity": [0.0, 0.2]}, {"vertical_ratio": 0.5}, lambda v: (v, 0.5 * v)),
        ({"wind.vertical_intensity": [0.0, 0.2]}, {}, lambda v: (0.1, v)),
    ]
    for axes, table, intensities in cases:
        spec = _sigma_w_sweep(axes, **table)
        assert [a.path for a in spec.axes] == list(axes)
        for v in (0.0, 0.2):
            w = sweep.scenario_params(spec, jnp.asarray([v])).wind
            np.testing.assert_allclose(T.sigmas_m_s(w), 10.0 * np.array(intensities(v)), rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize(
    ("axes", "table", "key"),
    [
        ({"wind.vertical_intensity": [0.1]}, {"vertical_ratio": 0.5}, RATIO),
        ({"wind.vertical_ratio": [0.5]}, {"vertical_intensity": 0.1}, 'axes."wind.vertical_ratio"'),
        ({"wind.vertical_ratio": [0.5, 9.0], "wind.turbulence_intensity": [0.05, 0.2]}, {}, "axes"),  # 1.8 at (9, 0.2)
        ({"wind.turbulence_intensity": [0.1]}, {"seed": 2**32}, "wind.turbulence.seed"),
    ],
)
def test_sigma_w_given_twice_or_above_the_mean_wind_is_refused_naming_the_key(axes, table, key):
    with pytest.raises(ConfigError) as e:
        _sigma_w_sweep(axes, **table)
    msg = str(e.value)
    assert msg.startswith(f"t.toml: {key} = ") and "\n" not in msg, msg


def test_a_zero_field_changes_no_rhs_value():
    from balloonjax.model import dynamics
    from balloonjax.solve import equilibrium

    p = bj.full_system(5).replace(wind=bj.WindParams(speed_m_s=12.0, vertical_m_s=-2.0, start_s=2.0, ramp_s=6.0))
    q = p.replace(wind=dataclasses.replace(p.wind, turbulence="dryden", coherence="iec"))
    y = equilibrium.windless_state(p)
    rhs = jax.jit(dynamics.rhs_with_aux)
    for t in (1.0, 4.5, 20.0):
        a = rhs(t, y, dynamics.prepare(p))
        b = rhs(t, y, dynamics.prepare(q, T.synthesize(q.wind, 30.0, equilibrium.turbulence_heights_m(q))))
        for u, v in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
            np.testing.assert_allclose(v, u, rtol=1e-15, atol=1e-15)


@pytest.mark.slow
def test_zero_intensity_reproduces_the_ramp():
    """To round-off: the field is exactly zero, but the compiled program differs from the ramp's (XLA
    fuses the extra terms differently), so sums may round apart in the last bit."""
    from balloonjax.solve import simulate as sm

    p = bj.full_system(5)
    cfg = sm.SimConfig(dt_s=5e-3, duration_s=30.0, output_dt_s=0.5)
    ramp = bj.WindParams(speed_m_s=12.0, vertical_m_s=-2.0, start_s=2.0, ramp_s=6.0)
    calm = dataclasses.replace(ramp, turbulence="von-karman", coherence="iec")
    run = jax.jit(lambda q: sm.simulate(q, cfg)[1:])
    (s0, f0), (s1, f1) = (run(p.replace(wind=w)) for w in (ramp, calm))
    for a, b in zip(jax.tree_util.tree_leaves((s0, f0)), jax.tree_util.tree_leaves((s1, f1)), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-9)  # measured: 1.3e-12 relative
    assert float(jnp.max(jnp.abs(f0.wind_m_s[:, 0]))) == pytest.approx(12.0)  # the ramp ran


def test_the_catmull_rom_weights_reproduce_a_quadratic_and_its_slope():
    # the cubic's slopes (p_{k+1} - p_{k-1}) / 2 are exact for a quadratic, so samples of p at -1, 0, 1, 2
    # give p and p' anywhere in [0, 1]; at s = 1/2 the value weights are (-1, 9, 9, -1) / 16
    p = np.array([3.0 + 2.0 * x - 1.5 * x**2 for x in (-1.0, 0.0, 1.0, 2.0)])
    for s in (0.0, 0.2, 0.5, 0.9, 1.0):
        value, slope = (np.array([float(w) for w in ws]) for ws in T.catmull_rom_weights(s))
        assert value @ p == pytest.approx(3.0 + 2.0 * s - 1.5 * s**2, abs=1e-13)
        assert slope @ p == pytest.approx(2.0 - 3.0 * s, abs=1e-13)
        assert value.sum() == pytest.approx(1.0) and slope.sum() == pytest.approx(0.0, abs=1e-13)
    np.testing.assert_allclose([float(w) for w in T.catmull_rom_weights(0.5)[0]], np.array([-1, 9, 9, -1]) / 16)


def test_the_field_at_its_first_and_last_times_is_its_samples_there():
    # sample k sits at (k - 1) dt: t = 0 reads sample 1 with the slope (p_2 - p_0) / (2 dt), and the last
    # time a piece covers, (n_t - 3) dt, reads sample n_t - 2 with the slope (p_{n_t-1} - p_{n_t-3}) / (2 dt)
    field = _field(_wind(coherence="iec"), 30.0, (0.0, 40.0))
    v, dt, n_t = np.asarray(field.values), field.dt_s, field.values.shape[0]
    at = jax.jit(T.at_time)
    first, last = at(field, 0.0), at(field, (n_t - 3) * dt)
    np.testing.assert_allclose(first.value, v[1], atol=1e-12)
    np.testing.assert_allclose(first.rate, (v[2] - v[0]) / (2 * dt), atol=1e-9)
    np.testing.assert_allclose(last.value, v[n_t - 2], atol=1e-12)
    np.testing.assert_allclose(last.rate, (v[n_t - 1] - v[n_t - 3]) / (2 * dt), atol=1e-9)


@pytest.mark.parametrize("coherence", ["frozen", "davenport"])
def test_a_field_has_no_mean_and_no_nyquist_term(coherence):
    # the synthesis leaves out f = 0 (the mean wind is the wind's, not the field's) and the Nyquist term:
    # the DFT of every drawn series is zero there (davenport's coherence is 1 at f = 0)
    field = _field(_wind(coherence=coherence), 30.0, (0.0, 20.0, 45.0))
    n_t = field.values.shape[0]
    x = np.asarray(field.values)[:, :, : field.n_heights]
    spectrum = np.abs(np.fft.rfft(x, axis=0))
    scale = spectrum.max()
    assert scale > 0 and n_t % 2 == 0
    assert np.all(spectrum[0] < 1e-12 * scale) and np.all(spectrum[n_t // 2] < 1e-12 * scale)
    assert np.all(spectrum[1 : n_t // 2] > 0)  # every other frequency is drawn


def test_a_tabulated_record_is_read_back_at_its_own_times_and_held_at_its_ends():
    # samples k = 0..2 at (lead + k) dt: stored after lead + 1 copies of the first, then two of the last
    record = np.array([[1.0, -2.0], [3.0, 0.5], [-1.0, 4.0]])
    field = T.tabulated(record, 0.5, lead=2)
    assert field.n_heights == 1 and field.dt_s == 0.5 and field.values.shape == (8, 2, 1)
    expected = np.concatenate([np.repeat(record[:1], 3, axis=0), record, record[-1:], record[-1:]])
    np.testing.assert_array_equal(field.values[:, :, 0], expected)
    for k in range(3):
        np.testing.assert_allclose(np.asarray(T.at_time(field, (2 + k) * 0.5).value)[:, 0], record[k], atol=1e-12)
    np.testing.assert_allclose(np.asarray(T.at_time(field, 0.0).rate), 0.0, atol=1e-12)  # held before the record
