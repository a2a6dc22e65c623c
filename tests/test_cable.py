"""Lumped-mass cable: eq 22 tension with slack, eq 24 cross-flow aero, stability limit, Irvine catenary."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model import cable
from balloonjax.solve import equilibrium


def test_slack_segment_carries_exactly_zero_tension(full20):
    c = full20.cable
    strain = jnp.array([-1e-4, 0.0, 1e-3, 1e-3])
    rate = jnp.array([5.0, 5.0, 0.0, -1e3])  # last: damping would pull below zero
    t = cable.segment_tension(c, strain, rate)
    assert float(t[0]) == 0.0 and float(t[1]) == 0.0  # slack: no tension, no damping pull
    assert float(t[2]) == pytest.approx(c.ea_n * 1e-3, rel=1e-14)
    assert float(t[3]) == 0.0  # eq 22: never compressive


def test_smooth_tension_is_its_formula_and_the_hard_law_away_from_slack(full20):
    # docs/model.md §8: T = s softplus((EA eps + eta eps_dot) / s) sigmoid(eps / 1e-6), s = 1e-6 EA
    c = full20.cable
    strain = np.array([-1e-3, -1e-6, 0.0, 1e-7, 1e-6, 1e-5, 1e-3])
    rate = np.array([0.0, 0.0, 0.0, 0.0, 1e-4, 0.0, 1e-3])
    s = 1e-6 * float(c.ea_n)
    raw = float(c.ea_n) * strain + float(cable.damping_n_s(c)) * rate
    want = s * np.logaddexp(0.0, raw / s) * np.exp(-np.logaddexp(0.0, -strain / 1e-6))  # sigmoid, no overflow
    got = np.asarray(cable.segment_tension(c, jnp.asarray(strain), jnp.asarray(rate), smooth=True))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)
    hard = np.asarray(cable.segment_tension(c, jnp.asarray(strain), jnp.asarray(rate)))
    np.testing.assert_allclose(got[-1], hard[-1], rtol=1e-14)  # taut: the hard law exactly
    assert got[0] < 1e-200 and 0.0 < got[2] < s  # deep slack: nothing; at eps = 0: below the scale
    g = jax.grad(lambda e: cable.segment_tension(c, e, 0.0, smooth=True))(0.0)
    assert np.isfinite(float(g)) and float(g) > 0.0  # a gradient through the slack threshold


@pytest.mark.parametrize("eps", [1.234567e-6, 1e-3, -2e-4, 0.3])
def test_strain_is_accurate_to_rounding_of_the_length(eps):
    # (l - l_u) / l_u: the subtraction is exact here (Sterbenz), so the error is l's rounding
    l_u = 49.9
    length = l_u * (1 + eps)
    for angle in (0.0, 0.7, 2.0):
        px = jnp.array([0.0, length * np.cos(angle)])
        py = jnp.array([0.0, length * np.sin(angle)])
        _, ex, ey, strain, _ = cable.segment_geometry(px, py, jnp.zeros(2), jnp.zeros(2), l_u)
        assert float(strain[0]) == pytest.approx(eps, abs=4e-16)
        assert float(ex[0] ** 2 + ey[0] ** 2) == pytest.approx(1.0, abs=4e-16)


def test_damping_matches_model_note(full20):
    # docs/model.md §8: eta = 4527 N s for n = 20 with l_u = 49.917 m
    assert float(cable.damping_n_s(full20.cable)) == pytest.approx(4527.4, abs=0.5)


def test_stability_limit_matches_model_note(full20):
    # docs/model.md §12: omega_max = 382 rad/s, dt_max = 7.33 ms for T4 n = 20
    assert cable.highest_axial_mode_rad_s(full20.cable) == pytest.approx(382.5, abs=0.5)
    assert cable.max_stable_dt_s(full20.cable) == pytest.approx(7.33e-3, rel=2e-3)


@pytest.mark.parametrize("alpha_deg", [0.0, 17.0, 45.0, 90.0, 135.0, 180.0, 250.0])
def test_cross_flow_force_equals_eq24(full20, alpha_deg):
    # segment along +y; air-relative velocity at angle alpha to the tangent
    aero = full20.aero
    a = np.deg2rad(alpha_deg)
    speed, rho, length = 12.0, 1.112, 30.0
    v = speed * jnp.array([np.sin(a), np.cos(a)])  # one segment along +y: angle to the tangent is alpha
    vx, vy = jnp.full(2, v[0]), jnp.full(2, v[1])  # both end nodes
    ex, ey = jnp.zeros(1), jnp.ones(1)
    f = jnp.stack(cable.segment_aero(aero, full20.cable, rho, vx, vy, 0.0, 0.0, jnp.array([length]), ex, ey))[:, 0]
    qd = 0.5 * rho * full20.cable.diameter_m * length * speed**2
    vhat = np.asarray(v) / speed
    drag = -float(jnp.dot(f, vhat)) / qd
    lift = abs(float(f[0] * vhat[1] - f[1] * vhat[0])) / qd
    s, c = abs(np.sin(a)), np.cos(a)
    assert drag == pytest.approx(0.022 + 1.1 * s**3, abs=1e-12)
    assert lift == pytest.approx(abs(1.1 * s**2 * c), abs=1e-12)
    # the normal force points along the normal part of -V (lift sign follows the tangent)
    assert float(f[0]) * np.sin(a) <= 1e-12


def test_static_cable_matches_elastic_catenary():
    # docs/model.md §13: lumped top position converges to Irvine's closed form, error O(1/n^2)
    base = bj.full_system(10).cable
    force = jnp.array([2000.0, 14000.0])
    errs = []
    for n in (10, 20, 40):
        c = dataclasses.replace(base, n_segments=n)
        top = equilibrium.cable_under_top_force(c, force)[-1]
        errs.append(float(jnp.linalg.norm(top - equilibrium.irvine_top_position_m(c, force))))
    assert errs[-1] < 1e-3 * base.length_m  # within 0.1 % of the cable length at n = 40
    assert errs[0] > errs[1] > errs[2]
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.15)  # second order in 1/n


def test_elastic_energy_is_potential_of_tension(full20):
    c = full20.cable
    strain = jnp.array([1e-3, 2e-4, -1e-4])
    g = jax.grad(lambda e: cable.elastic_energy_j(c, e))(strain)
    np.testing.assert_allclose(
        g / cable.unstretched_segment_m(c),
        cable.segment_tension(dataclasses.replace(c, damping_ratio=0.0), strain, jnp.zeros(3)),
        rtol=1e-12,
    )


def test_cross_product_form_equals_the_projection_form(full20):
    # |V_n| V_n = |e x V| (e x V) (-e_y, e_x) in 2-D: the docs/model.md §8 projection form, sqrt included
    rng = np.random.default_rng(7)
    n = 64
    theta = rng.uniform(-np.pi, np.pi, n)
    ex, ey = np.cos(theta), np.sin(theta)
    vx, vy = rng.normal(0, 8, n + 1), rng.normal(0, 8, n + 1)
    wx, wy = rng.normal(0, 5, n), rng.normal(0, 2, n)
    length = rng.uniform(1, 60, n)
    rho, a, c = 1.112, full20.aero, full20.cable
    fx, fy = cable.segment_aero(a, c, rho, jnp.asarray(vx), jnp.asarray(vy), wx, wy, length, ex, ey)
    rx, ry = 0.5 * (vx[1:] + vx[:-1]) - wx, 0.5 * (vy[1:] + vy[:-1]) - wy
    along = rx * ex + ry * ey
    nx, ny = rx - along * ex, ry - along * ey
    an, af = np.sqrt(nx * nx + ny * ny), np.sqrt(rx * rx + ry * ry)
    k = -0.5 * rho * c.diameter_m * length
    ref_x = k * (a.cable_normal_cd * an * nx + a.cable_friction_cd * af * rx)
    ref_y = k * (a.cable_normal_cd * an * ny + a.cable_friction_cd * af * ry)
    scale = np.abs(k) * (rx * rx + ry * ry)
    assert np.max(np.abs(np.asarray(fx) - ref_x) / scale) < 1e-14
    assert np.max(np.abs(np.asarray(fy) - ref_y) / scale) < 1e-14


def test_cross_flow_force_is_smooth_through_zero_normal_speed(full20):
    # V along the tangent (V_n = 0): |c| c has zero slope there, so the gradient is finite and exact
    def fx_of(vn):
        vx = jnp.array([vn, vn])
        vy = jnp.array([3.0, 3.0])
        return cable.segment_aero(
            full20.aero, full20.cable, 1.1, vx, vy, 0.0, 0.0, jnp.ones(1), jnp.zeros(1), jnp.ones(1)
        )[0][0]

    g = jax.grad(fx_of)(0.0)
    k = -0.5 * 1.1 * full20.cable.diameter_m
    # d/dvn of kf * vn at vn = 0 is k C_f |V| (the normal term contributes 0)
    assert np.isfinite(float(g))
    assert float(g) == pytest.approx(k * full20.aero.cable_friction_cd * 3.0, rel=1e-12)
