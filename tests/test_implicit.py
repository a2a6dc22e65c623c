"""The implicit TR-BDF2 step (docs/model.md §19): the block-Thomas solve against LAPACK, the coloured
block Jacobian against a dense one, the Newton elimination against a dense solve of I - h J, the step's
stability function and order on ODEs with known solutions, and the coupled model against RK4."""

import dataclasses
import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.errors import ConfigError, SimulationError
from balloonjax.io import config
from balloonjax.model import dynamics
from balloonjax.model.params import replace_paths
from balloonjax.solve import blocktri, equilibrium, integrate, newton
from balloonjax.solve import simulate as sm
from balloonjax.studies import sweep


def _random_blocks(rng, m, b, e):
    """A block-diagonally dominant bordered block-tridiagonal matrix (the kind I - h J is)."""

    def blk(*shape):
        return rng.standard_normal(shape)

    diag = blk(m, b, b) + 4.0 * b * np.eye(b)
    return blocktri.Blocks(
        lower=jnp.asarray(blk(m, b, b)),
        diag=jnp.asarray(diag),
        upper=jnp.asarray(blk(m, b, b)),
        border_up=jnp.asarray(blk(b, e)),
        border_low=jnp.asarray(blk(e, b)),
        end=jnp.asarray(blk(e, e) + 4.0 * e * np.eye(e)),
    )


@pytest.mark.parametrize("m", [1, 2, 5])
@pytest.mark.parametrize("b", [2, 4])
def test_block_thomas_solve_equals_lapack(m, b):
    rng = np.random.default_rng(m * 10 + b)
    blocks = _random_blocks(rng, m, b, 6)
    a = np.asarray(blocktri.dense(blocks))
    # the dense assembly puts each block where the docstring says (spot checks), nothing elsewhere
    np.testing.assert_array_equal(a[:b, :b], blocks.diag[0])
    np.testing.assert_array_equal(a[m * b :, m * b :], blocks.end)
    if m > 1:
        np.testing.assert_array_equal(a[b : 2 * b, :b], blocks.lower[1])
        assert not a[2 * b :, :b].any() if m > 2 else True
    r_nodes, r_end = rng.standard_normal((m, b)), rng.standard_normal(6)
    x_nodes, x_end = blocktri.solve(blocktri.factor(blocks), jnp.asarray(r_nodes), jnp.asarray(r_end))
    want = np.linalg.solve(a, np.concatenate([r_nodes.ravel(), r_end]))
    np.testing.assert_allclose(np.concatenate([np.ravel(x_nodes), x_end]), want, rtol=1e-12, atol=1e-13)


def _windy_state(n):
    """A state off equilibrium with every force active: the windless state with its nodes moved by
    centimetres and every velocity component set to ~0.5 m/s, in 9 m/s of wind and a 2 m/s updraft."""
    p = replace_paths(
        bj.full_system(n), {"wind.speed_m_s": 12.0, "wind.vertical_m_s": 2.0, "wind.start_s": 0.0, "wind.ramp_s": 4.0}
    )
    y = equilibrium.windless_state(p)
    rng = np.random.default_rng(n)

    def nudge(a, size):
        return a + size * rng.standard_normal(np.shape(a))

    y = y.replace(
        node_pos_m=nudge(y.node_pos_m, 0.01),
        node_vel_m_s=nudge(y.node_vel_m_s, 0.5),
        vel_body_m_s=nudge(y.vel_body_m_s, 0.5),
        rate_rad_s=nudge(y.rate_rad_s, 0.02),
    )
    return p, y, dynamics.prepare(p, None)


def _dense_jacobian(t, y, model):
    nodes, body = newton.pack(y)

    def f(flat):
        nd = flat[: nodes.size].reshape(nodes.shape)
        out = newton.pack(dynamics.rhs(t, newton.unpack(nd, flat[nodes.size :]), model))
        return jnp.concatenate([out[0].ravel(), out[1]])

    return np.asarray(jax.jit(jax.jacfwd(f))(jnp.concatenate([nodes.ravel(), body])))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 20])
def test_coloured_jacobian_blocks_equal_the_dense_jacobian(n):
    """18 coloured JVPs give every non-zero of df/dy: the block-tridiagonal-plus-border structure is the
    model's (a coupling the structure misses shows up as a dense entry outside the blocks)."""
    _, y, model = _windy_state(n)
    j = jax.jit(newton.jacobian_blocks)(3.0, y, model)
    dense = _dense_jacobian(3.0, y, model)
    got = np.asarray(j) if n == 1 else np.asarray(blocktri.dense(j))
    scale = np.abs(dense).max()
    np.testing.assert_allclose(got, dense, rtol=0, atol=1e-12 * scale)
    if n > 2:
        assert np.abs(np.asarray(j.lower[1:])).max() > 0 and np.abs(np.asarray(j.upper[:-1])).max() > 0


@pytest.mark.parametrize("n", [1, 3, 20])
def test_newton_solve_equals_a_dense_solve_of_i_minus_hj(n):
    _, y, model = _windy_state(n)
    h = 0.05 * integrate.TRBDF2_D
    fac = jax.jit(newton.newton_factor)(3.0, y, model, h)
    r = jax.tree_util.tree_map(lambda a: jnp.asarray(np.random.default_rng(n).standard_normal(np.shape(a))), y)
    dy = newton.newton_solve(fac, r)
    a = np.eye(6 + 4 * (n - 1)) - h * _dense_jacobian(3.0, y, model)
    rn, rb = newton.pack(r)
    want = np.linalg.solve(a, np.concatenate([np.ravel(rn), rb]))
    gn, gb = newton.pack(dy)
    np.testing.assert_allclose(np.concatenate([np.ravel(gn), gb]), want, rtol=1e-10, atol=1e-12 * np.abs(want).max())


def _linear(lam):
    """y' = lam y with its exact Newton matrix (one iteration solves a linear stage exactly)."""
    return (
        lambda t, y, args: (lam * y, None),
        integrate.Newton(
            factor=lambda t, y, args, h: 1.0 / (1.0 - h * lam),
            solve=lambda fac, r: fac * r,
            error=lambda t, y, es, args: jnp.abs(es),
        ),
    )


@pytest.mark.parametrize("z", [-0.1, -1.0, -10.0, -1e3, -1e8, 0.5])
def test_a_step_on_a_linear_ode_is_the_stability_function(z):
    f, nt = _linear(z)
    fac = nt.factor(0, 0, None, integrate.TRBDF2_D)
    y1, _, _, _ = integrate.trbdf2_step(f, 0.0, jnp.asarray(1.0), None, 1.0, fac, nt, 0.0)
    want = float(integrate.trbdf2_amplification(z))
    assert float(y1) == pytest.approx(want, rel=1e-10, abs=1e-13 + 1e-17 * abs(z))  # the stage cancels ~|z| eps


def test_stability_function_is_second_order_and_l_stable():
    r = integrate.trbdf2_amplification
    for z in (1e-2, 1e-3):  # R(z) - e^z = O(z^3)
        assert abs(r(-z) - math.exp(-z)) < 0.1 * z**3
    assert abs(r(-1e8)) < 1e-7 and abs(r(-1e12)) < 1e-11  # L-stable: R(-inf) = 0
    w = np.linspace(0.01, 1e4, 2001)  # A-stable on the imaginary axis: |R(i w)| <= 1
    assert np.all(np.abs(r(1j * w)) <= 1.0 + 1e-12)
    assert abs(r(1j * 1e6)) < 1e-5


def test_observed_order_on_a_nonlinear_ode_is_two():
    """y' = -y^2 + cos t (a Riccati equation), solved to 1e-14 by RK4 at a tiny step, against TR-BDF2
    with Newton to convergence and the matrix refreshed every step: halving h quarters the error."""

    def f(t, y, args):
        return -(y**2) + jnp.cos(t), None

    nt = integrate.Newton(
        factor=lambda t, y, args, h: 1.0 / (1.0 + 2.0 * h * y),
        solve=lambda fac, r: fac * r,
        error=lambda t, y, es, args: jnp.abs(es),
        iterations=4,
        refresh_every=1,
    )

    def end(method, h, steps):
        mon = lambda acc, t, aux: acc  # noqa: E731
        kw = dict(dt=h, n_saves=1, save_every=steps, monitor=mon, acc0=jnp.asarray(0.0))
        if method == "rk4":
            return integrate.rk4_scan(f, jnp.asarray(0.5), None, **kw)[0]
        return integrate.trbdf2_scan(f, jnp.asarray(0.5), None, nt, **kw)

    exact = float(end("rk4", 1e-3, 4000))
    errors, estimates = [], []
    for h, k in ((0.1, 40), (0.05, 80), (0.025, 160)):
        y, _, _, est = end("trbdf2", h, k)
        errors.append(abs(float(y) - exact))
        estimates.append(float(est))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 2.0, atol=0.1)
    est_orders = np.log2(np.array(estimates[:-1]) / np.array(estimates[1:]))  # a local estimate: O(h^3)
    np.testing.assert_allclose(est_orders, 3.0, atol=0.25)


RAMP = {"wind.speed_m_s": 15.0, "wind.start_s": 5.0, "wind.ramp_s": 10.0, "wind.vertical_m_s": -2.0}


@pytest.fixture(scope="module")
def ramp():
    p = replace_paths(bj.full_system(6), RAMP)
    ref = sm.run(p, sm.SimConfig(dt_s=2.5e-3, duration_s=60.0, output_dt_s=0.5))
    return p, ref


def _implicit(p, dt, **kw):
    return sm.run(p, sm.SimConfig(dt_s=dt, duration_s=60.0, output_dt_s=0.5, method="trbdf2", **kw))


def test_implicit_run_meets_the_gates_against_rk4(ramp):
    """docs/validation.md's gates on a 10 s ramp with a downdraft at 20x RK4's step: peak main tension
    0.5 %, steady (last frame) 0.05 %, peak offset 0.5 %, lowest knot 0.5 m, pitch excursion 2 %."""
    p, ref = ramp
    got = _implicit(p, 0.05)
    assert int(got["status"]) == sm.Status.OK
    s = "summary_"
    assert got[s + "max_main_tension_n"] == pytest.approx(ref[s + "max_main_tension_n"], rel=5e-3)
    assert got["main_tension_n"][-1] == pytest.approx(ref["main_tension_n"][-1], rel=5e-4)
    assert np.abs(got["knot_x_downwind_m"]).max() == pytest.approx(np.abs(ref["knot_x_downwind_m"]).max(), rel=5e-3)
    assert got["knot_y_m"].min() == pytest.approx(ref["knot_y_m"].min(), abs=0.5)
    excursion = {k: np.ptp(r["pitch_deg"]) for k, r in (("got", got), ("ref", ref))}
    assert excursion["got"] == pytest.approx(excursion["ref"], rel=2e-2)
    assert 0.0 < float(got[s + "max_error_estimate"]) < 1e-3  # measured, and small on a smooth case
    assert float(ref[s + "max_error_estimate"]) == 0.0  # RK4 has none


@pytest.fixture(scope="module")
def smooth_ramp():
    p = replace_paths(bj.full_system(6), RAMP)
    p = dataclasses.replace(p, wind=dataclasses.replace(p.wind, smooth_ramp=True))
    return p, sm.run(p, sm.SimConfig(dt_s=2.5e-3, duration_s=60.0, output_dt_s=0.5))


@pytest.mark.slow  # three compiles of a 60 s run (~85 s): the scalar ODE's order test stays in the default suite
def test_observed_order_of_the_coupled_model_is_two(smooth_ramp):
    """Knot offset, pitch and main-node tension histories against RK4's at dt = 0.1, 0.05, 0.025 s with
    the default modified Newton (one iteration, the matrix every 20 steps): the error quarters per
    halving. On the smoothstep ramp: the linear ramp's wind acceleration jumps where the ramp ends, and
    every fixed-step method (RK4 too) is first order across that jump (docs/model.md §19)."""
    p, ref = smooth_ramp
    errs = {k: [] for k in ("knot_x_downwind_m", "pitch_deg", "main_tension_n")}
    for dt in (0.1, 0.05, 0.025):
        got = _implicit(p, dt)
        for k, e in errs.items():
            e.append(np.abs(got[k] - ref[k]).max())
    for k, e in errs.items():
        orders = np.log2(np.array(e[:-1]) / np.array(e[1:]))
        assert np.all(np.abs(orders - 2.0) < 0.1), (k, e, orders)


@pytest.mark.slow  # ~45 s of compile; the default suite's gradients are RK4's (test_sensitivity)
def test_forward_tangent_through_the_implicit_step_equals_central_differences():
    """d(peak main tension)/d(drag scale), forward mode through 8 s of TR-BDF2 steps, against a central
    difference: the frozen Newton matrix only sets how fast the stages converge, not the tangent."""
    p0 = replace_paths(bj.full_system(3), {"wind.speed_m_s": 10.0, "wind.start_s": 0.0, "wind.ramp_s": 4.0})
    cfg = sm.SimConfig(dt_s=0.05, duration_s=8.0, output_dt_s=0.5, method="trbdf2", newton_iterations=2)

    def tension(c):
        return sm.simulate(replace_paths(p0, {"aero.cd_scale": c}), cfg)[1].max_main_tension_n

    with_tangent = jax.jit(lambda c: jax.jvp(tension, (c,), (1.0,)))  # one program: its primal gives the FD
    c0, h = 1.0, 1e-4
    _, tangent = with_tangent(c0)
    fd = (with_tangent(c0 + h)[0] - with_tangent(c0 - h)[0]) / (2 * h)
    assert abs(float(tangent)) > 0
    assert float(tangent) == pytest.approx(float(fd), rel=1e-5)


def test_vmap_equals_a_loop_of_single_runs():
    """The implicit scan vmapped over three speeds equals three single runs (one compiled program each)."""
    p0 = replace_paths(bj.full_system(4), {"wind.start_s": 0.0, "wind.ramp_s": 3.0})
    cfg = sm.SimConfig(dt_s=0.1, duration_s=6.0, output_dt_s=1.0, method="trbdf2")

    def final(speed):
        y, s, _ = sm.simulate(replace_paths(p0, {"wind.speed_m_s": speed}), cfg)
        return y.node_pos_m, s.max_main_tension_n, s.max_error_estimate

    speeds = jnp.asarray([4.0, 9.0, 16.0])
    batched = jax.jit(jax.vmap(final))(speeds)
    for i, v in enumerate(speeds):
        for a, b in zip(jax.jit(final)(v), (x[i] for x in batched), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_bad_integration_settings_are_refused_by_name():
    with pytest.raises(SimulationError, match="method = 'euler': must be one of rk4, trbdf2"):
        sm.SimConfig(method="euler")
    with pytest.raises(SimulationError, match="tolerance = 0"):
        sm.SimConfig(method="trbdf2", tolerance=0.0)
    for name in ("newton_iterations", "jacobian_every"):
        with pytest.raises(SimulationError, match=f"{name} = 0: must be an integer >= 1"):
            sm.SimConfig(**{name: 0})
    with pytest.raises(SimulationError, match="method = 'bdf': must be one of rk4, trbdf2"):
        sm.scenario("full", n_segments=4, duration_s=20.0, method="bdf")
    base = {"system": {"preset": "full", "segments": 4}, "wind": {"speed_m_s": [5.0]}}
    for key, value, says in (
        ("method", "bdf", r"integration.method.*'bdf'.*rk4, trbdf2"),
        ("tolerance", -1.0, r"integration.tolerance"),
        ("newton_iterations", 0, r"integration.newton_iterations"),
        ("jacobian_every", 2.5, r"integration.jacobian_every"),
    ):
        with pytest.raises(ConfigError, match=says):
            config.parse({**base, "integration": {"dt_s": 0.01, "output_dt_s": 0.5, key: value}}, "t.toml")


def test_implicit_step_is_not_bound_by_the_axial_limit():
    """A step 10x RK4's limit is refused for rk4 and accepted for trbdf2 (a sweep file and the API)."""
    p = bj.full_system(10)
    dt = 10 * sm.max_stable_dt_s(p.cable)
    table = {"system": {"preset": "full", "segments": 10}, "wind": {"speed_m_s": [5.0]}}
    integ = {"dt_s": dt, "output_dt_s": 10 * dt, "duration_s": 30.0}
    with pytest.raises(ConfigError, match="stability limit"):
        config.parse({**table, "integration": integ}, "t.toml")
    spec = config.parse({**table, "integration": {**integ, "method": "trbdf2"}}, "t.toml").sweep
    assert spec.sim.method == "trbdf2" and spec.sim.dt_s == dt
    sm.check_step(p, spec.sim)


def _sweep(method, tolerance):
    table = {
        "system": {"preset": "full", "segments": 5},
        "integration": {"dt_s": 0.1, "duration_s": 30.0, "output_dt_s": 0.5, "method": method, "tolerance": tolerance},
        "wind": {"speed_m_s": [6.0, 14.0], "ramp_s": 5.0, "vertical_m_s": [-3.0, 3.0], "start_s": 5.0},
    }
    return config.parse(table, "t.toml").sweep


@pytest.mark.slow  # four sweep compiles (~70 s)
def test_scenarios_over_the_tolerance_are_rerun_with_rk4():
    """A tolerance no step can meet re-runs every scenario: each gets RK4's metrics at the fallback step
    (the same numbers as an RK4 sweep at that step), rerun = 1 and keeps the implicit estimate."""
    strict = _sweep("trbdf2", 1e-12)
    loose = dataclasses.replace(strict, sim=dataclasses.replace(strict.sim, tolerance=1.0))
    rerun, kept = sweep.compute(strict), sweep.compute(loose)
    fallback = sm.fallback_config(strict.params, strict.sim)
    assert fallback.method == "rk4" and fallback.dt_s < sm.max_stable_dt_s(strict.params.cable)
    rk4 = sweep.compute(dataclasses.replace(strict, sim=fallback))
    np.testing.assert_array_equal(rerun["m_rerun"], 1.0)
    np.testing.assert_array_equal(kept["m_rerun"], 0.0)
    np.testing.assert_array_equal(rerun["m_status"], sm.Status.OK)
    np.testing.assert_array_equal(rerun["m_max_error_estimate"], kept["m_max_error_estimate"])
    assert np.all(kept["m_max_error_estimate"] > 1e-12)
    for k in ("m_peak_main_tension_n", "m_max_offset_m", "m_min_knot_height_m", "m_max_pitch_excursion_deg"):
        np.testing.assert_allclose(rerun[k], rk4[k], rtol=1e-10, err_msg=k)
        np.testing.assert_allclose(kept[k], rk4[k], rtol=5e-3, atol=0.05, err_msg=k)  # the implicit run is close
        assert not np.array_equal(kept[k], rk4[k]), k


SNAP_WIND = {"wind.speed_m_s": 8.0, "wind.vertical_m_s": -6.0, "wind.start_s": 10.0, "wind.ramp_s": 2.0}
SNAP_BAND_KN = (49.49, 56.6)  # benchmarks/SNAP_SCATTER.md: RK4's largest snap load over 32 ulp-nudged runs


@pytest.mark.slow
def test_snap_case_is_flagged_and_rerun_never_reported_smaller():
    """benchmarks/SNAP_SCATTER.md's case (8 m/s, 6 m/s downdraft over 2 s from 10 s, 300 s, n = 20) at
    dt = 0.05 s: the implicit run either puts the largest snap load in RK4's round-off band or is not OK
    (INACCURATE, or non-finite where one Newton step per stage cannot follow the slack kinks); the
    sweep then re-runs it with RK4 and reports a snap load inside the band, never a smaller one."""
    p = replace_paths(bj.full_system(20), SNAP_WIND)
    cfg = sm.SimConfig(dt_s=0.05, duration_s=300.0, output_dt_s=0.5, method="trbdf2")
    out = sm.run(p, cfg)
    snap_kn = float(out["summary_max_snap_tension_n"]) * 1e-3
    lo, hi = SNAP_BAND_KN
    assert int(out["status"]) != sm.Status.OK or lo <= snap_kn <= hi, snap_kn
    table = {
        "system": {"preset": "full", "segments": 20},
        "integration": {"dt_s": 0.05, "duration_s": 300.0, "output_dt_s": 0.5, "method": "trbdf2"},
        "wind": {"speed_m_s": [8.0], "vertical_m_s": -6.0, "start_s": 10.0, "ramp_s": 2.0},
    }
    got = sweep.compute(config.parse(table, "snap.toml").sweep)
    assert got["m_status"][0] == sm.Status.OK and got["m_rerun"][0] == 1.0
    assert lo <= got["m_max_snap_tension_n"][0] * 1e-3 <= hi
    assert got["m_max_error_estimate"][0] > cfg.tolerance  # kept: why it was re-run


@pytest.mark.slow  # a 60 s run at n = 20 (~35 s)
def test_newton_across_a_re_tautening_stays_finite():
    """The 60 s start of the snap case at dt = 0.05 s: the Newton matrix keeps a slack segment's axial
    stiffness (Options.compression), so the step across each re-tautening stays finite and the run is
    flagged INACCURATE; with the true slack Jacobian one Newton step overshoots to NaN within 3 s."""
    p = replace_paths(bj.full_system(20), SNAP_WIND)
    out = sm.run(p, sm.SimConfig(dt_s=0.05, duration_s=60.0, output_dt_s=0.5, method="trbdf2"))
    assert float(out["summary_slack_episodes"]) >= 2  # it went slack and taut again
    assert np.isinf(float(out["summary_first_nonfinite_s"])) and np.all(np.isfinite(out["main_tension_n"]))
    assert int(out["status"]) == sm.Status.INACCURATE


@pytest.mark.slow
@pytest.mark.parametrize("case", ["ramps", "1-cosine gusts"])
def test_gates_hold_at_the_recommended_step(case):
    """docs/validation.md's gates at dt = 0.05 s, n = 20 (benchmarks/implicit_gates.py's cases: ramps of 1,
    10 and 40 s to 5-20 m/s with 5 m/s up- and downdrafts; +-6 m/s 1-cosine gusts), re-runs off."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import implicit_gates as gates

    d = gates.deviations(case, 0.05)
    for key, (label, bound, _) in gates.GATES.items():
        assert d[key] <= bound, (label, d[key], bound)
