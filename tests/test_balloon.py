"""Rigid balloon: mass matrix, trim, rotation-point switching (docs/model.md §2, §6, §7)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model import balloon
from balloonjax.solve import equilibrium


def test_mass_matrix_spd_and_model_values(full20):
    mp = balloon.mass_properties(full20.balloon, full20.cable, full20.options)
    mm = np.asarray(mp.mass_matrix)
    np.testing.assert_allclose(np.diag(mm), [1511.6, 4662.1, 4.28e5], rtol=1e-3)
    assert np.all(np.linalg.eigvalsh(mm) > 0) and np.allclose(mm, mm.T)
    np.testing.assert_allclose(np.asarray(mp.mass_matrix_inv) @ mm, np.eye(3), atol=1e-14)
    bare = balloon.mass_properties(full20.balloon, full20.cable, bj.Options(added_mass=False))
    assert float(bare.mass_matrix[0, 0]) == pytest.approx(float(mp.m_t_kg))


def test_shell_gyration_matches_model_note(full20):
    # docs/model.md §6: thin shell x^2 + r^2/2 surface mean, T4 98.36 m^2, T3 2.389 m^2; I_ball,O = 53 610
    assert float(balloon.shell_gyration_m2(full20.balloon)) == pytest.approx(98.36, abs=0.01)
    assert float(balloon.shell_gyration_m2(bj.scaled_system().balloon)) == pytest.approx(2.389, abs=1e-3)


@pytest.mark.parametrize(
    "make, theta0_deg", [(lambda: bj.full_system(20), -0.815), (lambda: bj.scaled_system(5.0, 8), -3.899)]
)
def test_windless_trim_is_stable(make, theta0_deg):
    # docs/model.md §1 and §11: sign-fixed R_T gives a stable trim near zero pitch
    p = make()
    th = float(equilibrium.windless_pitch_rad(p))
    assert np.rad2deg(th) == pytest.approx(theta0_deg, abs=1e-3)


def test_branch_angles_match_model_note(full20):
    b1, b2 = np.rad2deg(balloon.branch_angles_rad(full20.balloon))
    assert (b1, b2) == (pytest.approx(46.0, abs=0.05), pytest.approx(146.4, abs=0.1))


def _node_at(beta_deg, b, dist=30.0):
    """Body position of a cable node seen from R_T at angle beta (the node lies at -dist along it)."""
    u = jnp.array([np.cos(np.deg2rad(beta_deg)), np.sin(np.deg2rad(beta_deg))])
    return jnp.asarray(b.r_t_m) - dist * u


def _knot(b, o, node):
    """knot_position on a (2,) node position: (K (2,), pivot, beta)."""
    kx, ky, pivot, beta = balloon.knot_position(b, o, node[0], node[1])
    return jnp.stack([kx, ky]), pivot, beta


def test_rotation_point_switches_when_beta_crosses_beta1_beta2(full20):
    b, o = full20.balloon, full20.options
    b1, b2 = np.rad2deg(balloon.branch_angles_rad(b))
    for beta, pivot in [
        (b1 - 5, 1),
        (b1 + 0.01, 0),
        (b1 - 0.01, 1),
        (90.0, 0),
        (b2 - 0.01, 0),
        (b2 + 0.01, 2),
        (b2 + 10, 2),
    ]:
        k, piv, got_beta = _knot(b, o, _node_at(beta, b))
        assert int(piv) == pivot, beta
        assert np.rad2deg(float(got_beta)) == pytest.approx(beta, abs=1e-9)
        if pivot == 0:
            np.testing.assert_array_equal(k, b.r_t_m)
    off = bj.Options(rotation_switching=False)
    k, piv, _ = _knot(b, off, _node_at(b1 - 5, b))
    assert int(piv) == 0 and np.allclose(k, b.r_t_m)


def test_knot_is_continuous_across_the_switch(full20):
    b, o = full20.balloon, full20.options
    b1, b2 = np.rad2deg(balloon.branch_angles_rad(b))
    for edge in (b1, b2):
        lo = _knot(b, o, _node_at(edge - 1e-7, b))[0]
        hi = _knot(b, o, _node_at(edge + 1e-7, b))[0]
        assert float(jnp.linalg.norm(lo - hi)) < 1e-6
    # on a branch the knot stays at the branch length from its pivot (inextensible, docs/model.md §7)
    k = _knot(b, o, _node_at(b1 - 20, b))[0]
    l1 = np.linalg.norm(np.asarray(b.r_p1_m) - np.asarray(b.r_t_m))
    assert float(jnp.linalg.norm(k - jnp.asarray(b.r_p1_m))) == pytest.approx(l1, rel=1e-12)


def test_smooth_switch_is_differentiable(full20):
    b = full20.balloon
    o = bj.Options(smooth_switch=True)
    b1 = float(balloon.branch_angles_rad(b)[0])
    g = jax.jacfwd(lambda x: _knot(b, o, x)[0])(_node_at(np.rad2deg(b1), b))
    assert np.all(np.isfinite(g))
