"""Wind ramps: shape, analytic acceleration, sign conventions (docs/model.md §10)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model import wind


def test_ramp_values_and_directions():
    w = bj.WindParams(speed_m_s=10.0, vertical_m_s=-3.0, start_s=10.0, ramp_s=10.0)
    for t, r in [(0.0, 0.0), (10.0, 0.0), (15.0, 0.5), (20.0, 1.0), (300.0, 1.0)]:
        v = wind.velocity(w, t, 500.0)
        np.testing.assert_allclose(v, [-10.0 * r, -3.0 * r], atol=1e-15)  # x upwind: wind blows to -x


@pytest.mark.parametrize("smooth", [False, True])
def test_acceleration_is_time_derivative(smooth):
    w = bj.WindParams(speed_m_s=8.0, vertical_m_s=2.0, smooth_ramp=smooth)
    for t in (3.0, 11.0, 14.5, 19.0, 25.0):
        fd = (wind.velocity(w, t + 1e-6, 100.0) - wind.velocity(w, t - 1e-6, 100.0)) / 2e-6
        np.testing.assert_allclose(wind.acceleration(w, t, 100.0), fd, atol=1e-7)


def test_smooth_ramp_is_c1_at_corners():
    w = bj.WindParams(speed_m_s=1.0, smooth_ramp=True)
    for corner in (10.0, 20.0):
        for t in (corner - 1e-9, corner + 1e-9):
            assert np.all(np.abs(wind.acceleration(w, t, 0.0)) < 1e-6)


def test_uniform_by_default_and_power_law_shear():
    w = bj.WindParams(speed_m_s=10.0, start_s=0.0, ramp_s=1.0)
    v = wind.velocity(w, 5.0, jnp.array([1.0, 100.0, 1000.0]))
    np.testing.assert_allclose(v[:, 0], -10.0)
    ws = bj.WindParams(speed_m_s=10.0, start_s=0.0, ramp_s=1.0, shear_exponent=1 / 7, ref_height_m=1000.0)
    vs = wind.velocity(ws, 5.0, jnp.array([10.0, 1000.0]))
    np.testing.assert_allclose(vs[:, 0], [-10.0 * 0.01 ** (1 / 7), -10.0])


def test_wind_is_differentiable_in_amplitude():
    g = jax.grad(lambda a: wind.velocity(bj.WindParams(speed_m_s=a), 15.0, 0.0)[0])(5.0)
    assert float(g) == pytest.approx(-0.5)


def test_ramp_slope_is_right_continuous_at_its_corners_and_shear_clamps_below_1_m():
    # a step that starts exactly on a corner sees the piece it enters (docs/model.md §10)
    w = bj.WindParams(speed_m_s=8.0, start_s=2.0, ramp_s=4.0)
    assert float(wind.acceleration(w, 2.0, 0.0)[0]) == -2.0  # entering the ramp: -8 / 4 m/s^2
    assert float(wind.acceleration(w, 6.0, 0.0)[0]) == 0.0  # entering the plateau
    # the power law is clamped at 1 m (no infinite slope at the ground): 1.5 m is above the clamp
    ws = bj.WindParams(speed_m_s=10.0, start_s=0.0, ramp_s=1.0, shear_exponent=0.2, ref_height_m=100.0)
    got = wind.velocity(ws, 5.0, jnp.array([0.3, 1.5]))[:, 0]
    np.testing.assert_allclose(got, [-10.0 * 0.01**0.2, -10.0 * 0.015**0.2], rtol=1e-14)


def test_the_steady_time_is_after_the_ramp_and_any_exponent_shears():
    w = bj.WindParams(speed_m_s=8.0, vertical_m_s=-3.0, start_s=2.0, ramp_s=4.0)
    t = float(wind.steady_time_s(w))
    assert t > 6.0  # the steady solves evaluate the wind after the ramp ...
    np.testing.assert_array_equal(np.asarray(wind.velocity(w, t, 500.0)), [-8.0, -3.0])  # ... at full strength
    np.testing.assert_array_equal(np.asarray(wind.acceleration(w, t, 500.0)), [0.0, 0.0])
    linear = bj.WindParams(speed_m_s=10.0, start_s=0.0, ramp_s=1.0, shear_exponent=1.0, ref_height_m=100.0)
    np.testing.assert_allclose(wind.velocity(linear, 5.0, jnp.array([50.0]))[:, 0], [-5.0], rtol=1e-14)


def test_log_profile_by_hand_and_its_doubling_rule():
    """ln(y/z0)/ln(y_ref/z0): 1 at the reference height, the open-terrain numbers by hand, the same
    increment per doubling of height (a log law's signature, which no power law has), 0 at and below
    the roughness length, clamped at 1 m like the power law."""
    w = bj.WindParams(speed_m_s=10.0, start_s=0.0, ramp_s=1.0, shear="log", roughness_m=0.03, ref_height_m=1000.0)
    y = jnp.array([10.0, 100.0, 1000.0])
    got = -wind.velocity(w, 5.0, y)[:, 0]
    np.testing.assert_allclose(got, 10.0 * np.log(np.asarray(y) / 0.03) / np.log(1000.0 / 0.03), rtol=1e-14)
    assert float(got[-1]) == pytest.approx(10.0, rel=1e-15) and float(got[0]) == pytest.approx(5.5780, abs=1e-4)
    doubling = -wind.velocity(w, 5.0, jnp.array([50.0, 100.0, 200.0, 400.0]))[:, 0]
    np.testing.assert_allclose(np.diff(doubling), 10.0 * np.log(2.0) / np.log(1000.0 / 0.03), rtol=1e-12)
    rough = bj.WindParams(speed_m_s=10.0, start_s=0.0, ramp_s=1.0, shear="log", roughness_m=2.0)
    np.testing.assert_array_equal(np.asarray(wind.velocity(rough, 5.0, jnp.array([0.5, 2.0]))[:, 0]), [0.0, 0.0])
    with pytest.raises(bj.ParameterError, match="roughness_m"):
        bj.WindParams(shear="log", roughness_m=0.0)
    with pytest.raises(bj.ParameterError, match="shear"):
        bj.WindParams(shear="logarithmic")
