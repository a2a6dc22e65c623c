"""Coupled RHS + RK4: rest stays at rest, energy conservation, observed order 4, jit/eager and
vmap/loop equality, float64 throughout, dt pre-flight check."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import lossless

import balloonjax as bj
from balloonjax.model import balloon, cable, dynamics, kernels, wind
from balloonjax.solve import equilibrium, integrate
from balloonjax.solve import simulate as sm


def test_equilibrium_stays_put_without_wind(full20):
    # started at the static equilibrium with no wind, nothing moves (< 1e-5 m over 60 s)
    y0 = equilibrium.polished_windless_state(full20)
    cfg = sm.SimConfig(dt_s=2.5e-3, duration_s=60.0, output_dt_s=1.0)
    yf, summary, frames = jax.jit(sm.simulate, static_argnums=1)(full20, cfg, y0)
    drift = max(float(jnp.max(jnp.abs(yf.node_pos_m - y0.node_pos_m))), float(jnp.max(jnp.abs(yf.pos_m - y0.pos_m))))
    assert drift < 1e-5
    assert float(jnp.max(jnp.abs(frames.knot_pos_m[:, 0]))) < 1e-5


def _conservative(p):
    """Cable damping, aerodynamics, added mass and wind off (docs/model.md §2 energy invariant)."""
    return lossless(p)


@jax.jit
def _energy_drift(p, y0, dt, n_steps):
    """Max |E(t) - E(0)| over n_steps of RK4 (dt, n_steps traced: one compile for all dts)."""
    m = dynamics.prepare(p)
    e0 = dynamics.mechanical_energy_j(m, y0)

    def body(k, carry):
        y, dev = carry
        y, _ = integrate.rk4_step(dynamics.rhs_with_aux, k * dt, y, m, dt)
        return y, jnp.maximum(dev, jnp.abs(dynamics.mechanical_energy_j(m, y) - e0))

    _, dev = jax.lax.fori_loop(0, n_steps, body, (y0, jnp.zeros(())))
    released = e0 - dynamics.mechanical_energy_j(m, equilibrium.polished_windless_state(p))
    return dev / released, released


def test_energy_is_conserved_without_dissipation(full10):
    # released from the (smooth) 8 m/s steady-wind shape, everything dissipative off
    y0, resid = jax.jit(equilibrium.steady_state)(full10.replace(wind=bj.WindParams(speed_m_s=8.0)))
    assert float(resid) < 1e-9
    p = _conservative(full10)
    drift, released = _energy_drift(p, y0, 2.5e-3, 20_000)  # 50 s at the default dt: a swing and back
    drift_fine, _ = _energy_drift(p, y0, 1.25e-3, 40_000)
    assert released > 1e3  # a real swing: kJ of potential energy released
    assert drift < 1e-5
    assert drift_fine < drift


def test_rk4_observed_order_on_coupled_system():
    # 2 segments keep the stability limit (73 ms) above dts that show truncation error; wind and
    # updraft ramp from t = 0 on a piece with no corner inside the span (docs/model.md §10).
    p = bj.full_system(2).replace(wind=bj.WindParams(speed_m_s=15.0, vertical_m_s=3.0, start_s=0.0, ramp_s=100.0))
    dts = (0.064, 0.032, 0.016, 0.008)
    duration = 16.0

    @jax.jit
    def knot(dt, n_steps):  # traced dt and step count: one compile for every dt
        m = dynamics.prepare(p)

        def body(k, y):
            return integrate.rk4_step(dynamics.rhs_with_aux, k * dt, y, m, dt)[0]

        y = jax.lax.fori_loop(0, n_steps, body, equilibrium.polished_windless_state(p))
        return dynamics.node_positions(p, y)[-1]

    def at_end(dt):
        return np.asarray(knot(dt, round(duration / dt)))

    ref = at_end(dts[0] / 16)
    errs = np.array([np.linalg.norm(at_end(dt) - ref) for dt in dts])
    usable = errs > 1e-10  # round-off floor of 1 km positions is ~1e-12 m
    slopes = np.log2(errs[:-1] / errs[1:])[usable[1:]]
    assert len(slopes) >= 2
    assert np.all(np.abs(slopes - 4.0) < 0.3), slopes


def _short_cfg():
    return sm.SimConfig(dt_s=5e-3, duration_s=20.0, output_dt_s=1.0)


def test_jit_equals_eager(full10):
    p = full10.replace(wind=bj.WindParams(speed_m_s=12.0, start_s=0.0, ramp_s=0.5))
    y0 = equilibrium.windless_state(p)
    m = dynamics.prepare(p)
    y = y0
    for k in range(3):
        y, _ = integrate.rk4_step(dynamics.rhs_with_aux, 0.1 * k, y, m, 0.1)
    with jax.disable_jit():
        y_eager = y0
        for k in range(3):
            y_eager, _ = integrate.rk4_step(dynamics.rhs_with_aux, 0.1 * k, y_eager, m, 0.1)
    y_jit = jax.jit(lambda y: integrate.rk4_step(dynamics.rhs_with_aux, 0.0, y, m, 0.1)[0])(y0)
    y_one = integrate.rk4_step(dynamics.rhs_with_aux, 0.0, y0, m, 0.1)[0]
    for a, b in zip(jax.tree_util.tree_leaves(y), jax.tree_util.tree_leaves(y_eager), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    for a, b in zip(jax.tree_util.tree_leaves(y_jit), jax.tree_util.tree_leaves(y_one), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)


def test_vmap_equals_loop_and_float64(full10):
    cfg = _short_cfg()
    y0 = equilibrium.polished_windless_state(full10)
    winds = [(4.0, 0.0, 5.0), (12.0, 0.0, 2.0), (6.0, -3.0, 4.0)]

    def one(u, w, ramp):
        p = full10.replace(wind=bj.WindParams(speed_m_s=u, vertical_m_s=w, start_s=2.0, ramp_s=ramp))
        return sm.simulate(p, cfg, y0)

    batched = jax.jit(jax.vmap(one))(*map(jnp.array, zip(*winds, strict=True)))
    single = jax.jit(one)
    for i, w in enumerate(winds):
        ref = single(*w)
        for a, b in zip(jax.tree_util.tree_leaves(ref), jax.tree_util.tree_leaves(batched), strict=True):
            assert b.dtype in (jnp.float64, jnp.bool_), b.dtype
            np.testing.assert_allclose(b[i], a, rtol=1e-10, atol=1e-10 * max(1.0, float(jnp.max(jnp.abs(a)))))


def test_dt_beyond_stability_limit_is_refused(full20):
    with pytest.raises(sm.SimulationError, match="stability limit"):
        sm.run(full20, sm.SimConfig(dt_s=0.01, duration_s=1.0))


def test_float32_state_is_refused(full10):
    y0 = equilibrium.windless_state(full10)
    y32 = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float32), y0)
    with pytest.raises(sm.SimulationError, match="float64"):
        sm.run(full10, _short_cfg(), y32)


@pytest.mark.parametrize("n", [5, 10])
def test_ghost_segments_change_nothing(monkeypatch, n):
    # rows padded to a multiple of 4 with zero-length segments beyond the knot: bit-identical RHS and
    # diagnostics (eager, so no fusion choice differs), and the same gradient
    p = bj.full_system(n).replace(wind=bj.WindParams(speed_m_s=14.0, vertical_m_s=-2.0, start_s=0.0, ramp_s=0.5))
    m = dynamics.prepare(p)
    y = equilibrium.windless_state(p)
    for k in range(3):  # a moving, non-equilibrium state
        y, _ = integrate.rk4_step(dynamics.rhs_with_aux, 0.05 * k, y, m, 0.05)

    def evaluate():
        with jax.disable_jit():
            out = dynamics.rhs_with_aux(0.2, y, m)
        grad = jax.grad(
            lambda cd: jnp.sum(
                dynamics.rhs(
                    0.2, y, dynamics.prepare(p.replace(aero=dataclasses.replace(p.aero, cable_normal_cd=cd)))
                ).node_vel_m_s
            )
        )(1.1)
        return jax.tree_util.tree_leaves(out), grad

    assert kernels.padded_length(n) != n  # these n do get ghosts
    padded, g_padded = evaluate()
    monkeypatch.setattr(kernels, "ROW_MULTIPLE", 1)
    plain, g_plain = evaluate()
    for a, b in zip(padded, plain, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.isfinite(float(g_padded)) and float(g_padded) == pytest.approx(float(g_plain), rel=1e-13)


@pytest.mark.parametrize("froude_krylov", [False, True])
def test_accelerating_wind_pushes_the_hull_by_added_mass_and_froude_krylov(full10, froude_krylov):
    # Two winds with the same velocity at time t but different accelerations dW/dt (linear ramps of
    # different amplitude and length): every velocity-dependent load is identical, so the RHS differs
    # only by the wind-acceleration force on the hull, (m_added + [FK] rho V) dW/dt per body axis
    # (Morison's inertia force; docs/model.md §2), and the cable nodes do not feel it.
    p = full10.replace(options=bj.Options(froude_krylov=froude_krylov))
    y = equilibrium.polished_windless_state(p)
    t = 2.0  # both ramps at W = (-4, 1) m/s here
    slow = bj.WindParams(speed_m_s=8.0, vertical_m_s=2.0, start_s=0.0, ramp_s=4.0)  # dW/dt = (-2, 0.5)
    fast = bj.WindParams(speed_m_s=4.0 * 1.5, vertical_m_s=1.5, start_s=2.0 - 2.0 / 1.5, ramp_s=2.0)  # (-3, 0.75)
    dy = [dynamics.rhs(t, y, dynamics.prepare(p.replace(wind=w))) for w in (slow, fast)]
    w_slow, w_fast = (np.asarray(wind.velocity(w, t, y.pos_m[1])) for w in (slow, fast))
    np.testing.assert_allclose(w_slow, w_fast, rtol=1e-14)
    mp = dynamics.prepare(p).mass
    rot = balloon.rotation(y.pitch_rad)
    da = np.array(rot.to_body(-1.0, 0.25))  # dW/dt difference (fast - slow), body axes
    b = p.balloon
    fk = b.rho_air_kg_m3 * b.volume_m3 if froude_krylov else 0.0
    force = np.array([(mp.added_kg[0] + fk) * da[0], (mp.added_kg[1] + fk) * da[1], 0.0])
    acc = np.array([*(dy[1].vel_body_m_s - dy[0].vel_body_m_s), dy[1].rate_rad_s - dy[0].rate_rad_s])
    np.testing.assert_allclose(np.asarray(mp.mass_matrix) @ acc, force, rtol=1e-9, atol=1e-9 * np.abs(force).max())
    assert np.abs(force[:2]).min() > 100.0  # a real force (N), not two zeros agreeing
    np.testing.assert_allclose(dy[1].node_vel_m_s, dy[0].node_vel_m_s, rtol=0, atol=1e-9)


def test_sheared_wind_is_applied_at_each_height(full10):
    # power-law shear referenced at the hull's height: the hull sees the same wind as uniform, every
    # cable segment less, (y_mid / y_ref)^p; so the RHS differs from the uniform one only through the
    # cable's aero forces, each at its own segment's height
    y = equilibrium.polished_windless_state(full10)
    t, u, expo = 30.0, 10.0, 0.2
    y_ref = float(y.pos_m[1])
    uniform = bj.WindParams(speed_m_s=u)
    sheared = dataclasses.replace(uniform, shear_exponent=expo, ref_height_m=y_ref)
    m_u, m_s = (dynamics.prepare(full10.replace(wind=w)) for w in (uniform, sheared))
    (d_u, diag_u), (d_s, diag_s) = (dynamics.rhs_with_aux(t, y, m) for m in (m_u, m_s))
    np.testing.assert_allclose(diag_s.wind_m_s, diag_u.wind_m_s, rtol=1e-14)  # the hull's wind
    nodes = np.asarray(dynamics.node_positions(full10, y))
    mid = 0.5 * (nodes[1:, 1] + nodes[:-1, 1])
    length = np.diff(nodes[:, 1])  # the cable is vertical at rest: pure cross-flow, the wind is V
    a = full10.aero

    def drag(w):  # eq 24 per segment at rest (docs/model.md §8; |V| regularised by eps)
        return length * w * (a.cable_normal_cd * w + a.cable_friction_cd * np.sqrt(w * w + cable._EPS_V**2))

    f_u, f_s = drag(u * np.ones_like(mid)), drag(u * (mid / y_ref) ** expo)
    # free node i carries half of segments i and i+1
    ratio = (f_s[:-1] + f_s[1:]) / (f_u[:-1] + f_u[1:])
    ax_u, ax_s = np.asarray(d_u.node_vel_m_s[0]), np.asarray(d_s.node_vel_m_s[0])
    np.testing.assert_allclose(ax_s, ax_u * ratio, rtol=1e-12)
    assert np.all(ratio < 1.0) and ratio[0] < 0.6  # low on the cable the wind is much weaker


def test_energy_lost_in_a_free_decay_is_the_damping_work(full10):
    # Kelvin-Voigt damping alone (aero, added mass, wind off): E(0) - E(t) = int sum_j eta eps_dot_j^2 l_u dt,
    # the work of the damping force eta eps_dot against each segment's stretch rate l_u eps_dot.
    # The work rides along in the RK4 state (dW/dt = P), so both sides carry the same 4th-order error.
    y0, _ = jax.jit(equilibrium.steady_state)(full10.replace(wind=bj.WindParams(speed_m_s=8.0)))
    p = lossless(full10)
    p = p.replace(cable=dataclasses.replace(p.cable, retardation_time_s=5e-3))
    m = dynamics.prepare(p)
    c = p.cable
    eta, l_u = cable.damping_n_s(c), cable.unstretched_segment_m(c)

    def power(t, y):
        dy = dynamics.rhs(t, y, m)
        nodes, node_vel = jax.jvp(lambda s: dynamics.node_positions(p, s), (y,), (dy,))
        _, _, _, strain, rate = cable.segment_geometry(*nodes.T, *node_vel.T, l_u)
        return dy, jnp.sum(jnp.where(strain > 0.0, eta * rate * rate * l_u, 0.0))

    def f(t, yw, _):
        dy, w_dot = power(t, yw[0])
        return (dy, w_dot), None

    @jax.jit
    def run(n_steps, dt):
        def body(k, yw):
            return integrate.rk4_step(f, k * dt, yw, None, dt)[0]

        return jax.lax.fori_loop(0, n_steps, body, (y0, jnp.zeros(())))

    y, work = run(8000, 2.5e-3)  # 20 s: a quarter of the pendulum swing, many bounce and axial cycles
    lost = float(dynamics.mechanical_energy_j(m, y0) - dynamics.mechanical_energy_j(m, y))
    assert float(work) > 1.0  # J: the damping did real work
    assert lost == pytest.approx(float(work), rel=1e-6)
