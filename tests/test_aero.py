"""Balloon aerodynamics: Table 1 polynomials, alpha convention, rate terms, added mass (eqs 12-20)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model import aero


@pytest.mark.parametrize(
    "alpha_deg, cl, cd, cm",
    # docs/model.md §3 table, evaluated independently from Table 1 (3 decimals there)
    [
        (-90, -1.220, 0.413, 0.498),
        (-10, -0.304, -0.021, 0.056),
        (0, -0.017, -0.030, 0.0076),
        (10, 0.277, -0.015, -0.045),
        (45, 1.187, 0.200, -0.289),
        (90, 1.557, 0.565, -0.735),
    ],
)
def test_table1_polynomials_in_degrees(alpha_deg, cl, cd, cm):
    got = aero.coefficients(bj.AeroParams(), jnp.deg2rad(alpha_deg))
    np.testing.assert_allclose(got, (cl, cd, cm), atol=6e-4)


def test_polyval_matches_numpy():
    c = np.array(bj.AeroParams().cl)
    x = np.linspace(-180, 180, 37)
    np.testing.assert_allclose(
        aero.polyval_ascending(jnp.asarray(c), jnp.asarray(x)),
        np.polynomial.polynomial.polyval(x, c),
        rtol=1e-13,
        atol=1e-15,
    )


def test_alpha_equals_pitch_for_balloon_at_rest_in_horizontal_wind():
    # docs/model.md §3: wind (-U, 0), balloon at rest at pitch theta => alpha = theta
    from balloonjax.model.balloon import rotation

    for theta in (-0.3, 0.0, 0.2, 1.0):
        rel = -rotation(theta).inv(jnp.array([-7.0, 0.0]))
        speed, alpha = aero.speed_and_alpha(*rel)
        assert float(speed) == pytest.approx(7.0)
        assert float(alpha) == pytest.approx(theta, abs=1e-14)


def test_zero_airspeed_has_finite_gradient_and_zero_load(full20):
    def loads(v):
        fx, fy, m = aero.steady_and_rate_loads(full20.balloon, full20.aero, *v, 0.01)
        return fx + fy + m

    assert float(loads(jnp.zeros(2))) == 0.0
    g = jax.grad(loads)(jnp.zeros(2))
    assert np.all(np.isfinite(g))


def test_rate_terms_damp_pitch(full20):
    # eq 15: the moment from pitch rate opposes it, the force is along +y_b for omega > 0
    rel = jnp.array([10.0, 0.0])
    fx0, fy0, m0 = aero.steady_and_rate_loads(full20.balloon, full20.aero, *rel, 0.0)
    fx1, fy1, m1 = aero.steady_and_rate_loads(full20.balloon, full20.aero, *rel, 0.05)
    assert float(m1 - m0) < 0 and float(fy1 - fy0) > 0 and float(fx1 - fx0) == 0.0


def test_added_mass_matches_model_note(full20):
    # docs/model.md §5 table (T4): m_1x 307.28, m_1y 2211.14, I_1z 95 468; fins m_2y 1247, I_2z 2.39e5
    m1x, m1y, i1z = aero.hull_added_mass(full20.balloon)
    m2y, i2z = aero.fin_added_mass(full20.balloon)
    np.testing.assert_allclose([m1x, m1y, i1z], [307.28, 2211.14, 95468], rtol=2e-5)
    np.testing.assert_allclose([m2y, i2z], [1247, 2.39e5], rtol=2e-3)


def test_lamb_coefficients_limits():
    # analytic limits: sphere k_x = k_y = 1/2, k' = 0; slender body k_x -> 0, k_y -> 1
    base = bj.full_system().balloon
    import dataclasses

    def coeffs(length, volume):
        b = dataclasses.replace(base, length_m=length, volume_m3=volume, fin_tip_m=8.5, fin_root_m=3.4)
        m1x, m1y, i1z = aero.hull_added_mass(b)
        a, bb = aero.semi_axes_m(b)
        m_air = b.rho_air_kg_m3 * volume
        return m1x / m_air, m1y / m_air, i1z / (m_air * (a**2 + bb**2) / 5)

    a = 1.0
    near_sphere = coeffs(2 * a, 4 / 3 * np.pi * a * (0.999 * a) ** 2)
    np.testing.assert_allclose(near_sphere, (0.5, 0.5, 0.0), atol=2e-3)
    slender = coeffs(2 * a, 4 / 3 * np.pi * a * (0.01 * a) ** 2)
    assert slender[0] < 1e-3 and slender[1] == pytest.approx(1.0, abs=1e-3)
