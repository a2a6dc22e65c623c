"""Static equilibrium: windless closed form vs the full RHS (docs/model.md §11, §13), steady-wind Newton."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model import cable, dynamics
from balloonjax.model.constants import G_M_S2
from balloonjax.model.params import net_lift_n
from balloonjax.solve import equilibrium


def _diag(p, y):
    return dynamics.rhs_with_aux(0.0, y, dynamics.prepare(p))[1]


@pytest.mark.parametrize("n", [1, 5, 20])
def test_windless_tensions_from_the_rhs(n):
    # main-node tension = net lift - top half-segment weight; anchor = net lift - cable weight (1e-9)
    p = bj.full_system(n)
    y = equilibrium.polished_windless_state(p)
    d = _diag(p, y)
    lift = float(net_lift_n(p.balloon))
    m_top = 0.5 * float(cable.node_mass_kg(p.cable))
    cable_weight = p.cable.length_m * p.cable.mass_per_length_kg_m * G_M_S2
    assert float(d.main_tension_n) == pytest.approx(lift - m_top * G_M_S2, rel=1e-9)
    assert float(d.anchor_tension_n) == pytest.approx(lift - cable_weight, rel=1e-9)
    if n == 20:  # docs/model.md §13 discrete numbers
        assert float(d.main_tension_n) == pytest.approx(14792.16, abs=0.01)
        assert float(d.anchor_tension_n) == pytest.approx(13885.02, abs=0.01)


def test_windless_stretch_is_elastic_closed_form(full20):
    # each segment's length = l_u (1 + T_j / EA), T_j from the top down; knot at 1000 m
    p = full20
    y = equilibrium.polished_windless_state(p)
    pos = dynamics.node_positions(p, y)
    seg = np.diff(np.asarray(pos[:, 1]))
    t = np.asarray(equilibrium.windless_tensions_n(p))
    np.testing.assert_allclose(seg, cable.unstretched_segment_m(p.cable) * (1 + t / p.cable.ea_n), rtol=1e-12)
    assert float(pos[-1, 1]) == pytest.approx(1000.0, abs=1e-9)
    np.testing.assert_allclose(pos[:, 0], 0.0, atol=1e-9)


def test_windless_state_is_a_root_of_the_rhs(full20):
    # round-off floor: 1 km positions carry ~1e-13 m, i.e. strain ~2e-15 on 50 m segments, which is
    # ~2e-8 N of the 8.7e6 N EA: 1.5e-12 of the net lift. 1e-11 is a few times that floor.
    y = equilibrium.polished_windless_state(full20)
    assert float(equilibrium.relative_residual(full20, y, 0.0)) < 1e-11
    dy = dynamics.rhs(0.0, y, dynamics.prepare(full20))
    assert float(jnp.max(jnp.abs(dy.node_vel_m_s))) < 1e-8


@pytest.fixture(scope="module")
def steady_solve():
    return jax.jit(equilibrium.steady_state)


@pytest.mark.parametrize("u, w", [(10.0, 0.0), (20.0, 0.0), (5.0, 5.0), (0.0, -5.0)])
def test_steady_wind_equilibrium_residual(full10, steady_solve, u, w):
    p = full10.replace(wind=bj.WindParams(speed_m_s=u, vertical_m_s=w))
    y, resid = steady_solve(p)
    assert float(resid) <= equilibrium.RESIDUAL_OK
    d = dynamics.rhs_with_aux(100.0, y, dynamics.prepare(p))[1]
    # global balance: winch reaction + hull/cable loads close; the knot sits downwind for a
    # horizontal wind and toward the head (upwind, x > 0) under vertical flow (docs/model.md §14)
    if w == 0.0:
        assert float(d.knot_pos_m[0]) < 0
    else:
        assert float(d.knot_pos_m[0]) > 0
