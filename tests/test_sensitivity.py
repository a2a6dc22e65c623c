"""Gradients of steady tension w.r.t. aerodynamic coefficients: implicit vs finite differences,
vanishing gradients, scan-path agreement, a closed-form reduced case, finite on a grid."""

import jax
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model.params import net_lift_n
from balloonjax.solve import simulate as sm
from balloonjax.studies import sensitivity as S

NAMES = [
    "cd_scale",
    "cl_scale",
    "cm_scale",
    "cl[0]",
    "cl[1]",
    "cd[0]",
    "cd[2]",
    "cm[1]",
    "cable_normal_cd",
    "cable_friction_cd",
    "ref_area_m2",
]


@pytest.fixture(scope="module")
def windy():
    return bj.full_system(10).replace(wind=bj.WindParams(speed_m_s=12.0, vertical_m_s=1.0))


@pytest.fixture(scope="module")
def implicit(windy):
    return jax.jit(lambda p: S.steady_jacobian(p, NAMES + list(S.STEADY_ZERO)))(windy)


def test_implicit_gradients_match_central_differences(windy, implicit):
    # Richardson-extrapolated central differences, step h = 1e-2 |c| per parameter: truncation
    # O(h^4) ~ 1e-8 relative; roundoff ~ eps_f / h with eps_f ~ 1e-12 T (the solve's residual floor)
    # ~ 1e-9 relative. The steady solve converges to a relative residual of ~1e-12 (checked).
    assert float(implicit["residual"]) < 1e-11
    f = jax.jit(lambda c: S.steady_outputs(S.with_values(windy, NAMES, c))[0])
    c0 = np.asarray(S.get_values(windy, NAMES))
    jac = np.asarray(implicit["jacobian"])[:, : len(NAMES)]
    for j, name in enumerate(NAMES):
        h = 1e-2 * abs(c0[j])

        def d(step, j=j):
            e = np.zeros(len(NAMES))
            e[j] = step
            return (np.asarray(f(c0 + e)) - np.asarray(f(c0 - e))) / (2 * step)

        fd = (4 * d(h / 2) - d(h)) / 3
        y = np.abs(np.asarray(implicit["outputs"]))
        for i in range(len(S.OUTPUTS)):  # main and anchor tension, offset, height
            # tiny gradients (e.g. main tension vs cable drag, ~0.1 N per unit) sit at the FD noise
            # floor 3 eps_f / h: there the absolute bound is the check
            noise = 3 * 1e-12 * max(y[i], 1.0) / h
            np.testing.assert_allclose(jac[i, j], fd[i], rtol=1e-6, atol=noise, err_msg=f"{S.OUTPUTS[i]} / {name}")


def test_rate_and_added_mass_inputs_do_not_move_the_steady_state(implicit):
    # at rest omega = 0 and the wind is steady: rate terms and added-mass terms vanish exactly
    jac = np.asarray(implicit["jacobian"])[:, len(NAMES) :]
    scale = np.abs(np.asarray(implicit["outputs"]))[:, None]
    assert np.all(np.abs(jac) <= 1e-12 * np.maximum(scale, 1.0))


def test_elasticity_is_the_log_log_slope(implicit, windy):
    # d ln y / d ln c by central differences in ln c (steps c e^{+-h}), independent of the Jacobian
    f = jax.jit(lambda c: S.steady_outputs(S.with_values(windy, NAMES, c))[0])
    c0 = np.asarray(S.get_values(windy, NAMES))
    e = np.asarray(implicit["elasticity"])[:, : len(NAMES)]
    h = 1e-3
    for j, name in enumerate(NAMES):
        up, down = c0.copy(), c0.copy()
        up[j], down[j] = c0[j] * np.exp(h), c0[j] * np.exp(-h)
        ya, yb = np.abs(np.asarray(f(up))), np.abs(np.asarray(f(down)))
        slope = (np.log(ya) - np.log(yb)) / (2 * h)  # O(h^2) ~ 1e-6 relative
        np.testing.assert_allclose(e[:, j], slope, rtol=1e-4, atol=1e-7, err_msg=name)


@pytest.mark.slow
def test_scan_path_gradient_agrees_at_late_time():
    # reverse mode through 300 s of damped RK4 (checkpointed blocks), started at the steady state
    p = bj.full_system(5).replace(wind=bj.WindParams(speed_m_s=15.0))
    names = ["cd_scale", "cl_scale", "cm_scale"]
    imp = jax.jit(lambda q: S.steady_jacobian(q, names))(p)
    cfg = sm.SimConfig(dt_s=1e-2, duration_s=300.0, output_dt_s=2.0)
    value, grad = jax.jit(lambda q: S.scan_gradient(q, names, cfg))(p)
    assert float(value) == pytest.approx(float(imp["outputs"][0]), rel=1e-6)
    np.testing.assert_allclose(grad, imp["jacobian"][0], rtol=1e-3)


def test_closed_form_massless_cable_balloon_alone():
    # Reduced case: massless, aero-free cable; CoM below O, buoyancy and knot at O, no aero moment:
    # theta = 0 = alpha for any coefficients, the cable carries the resultant of net lift and the
    # constant-coefficient aero force: T = sqrt((cd0 qS)^2 + (N + cl0 qS)^2), so
    # dT/dcd0 = cd0 (qS)^2 / T and dT/dcl0 = (N + cl0 qS) qS / T.
    cd0, cl0, u = -0.3, 0.1, 10.0
    zeros = [0.0] * 7
    p = bj.full_system(
        4,
        balloon={"r_g_m": np.array([0.0, -0.5]), "r_b_m": np.array([0.0, 0.0]), "r_t_m": np.array([0.0, 0.0])},
        cable={"mass_per_length_kg_m": 1e-9, "high_mode_damping_ratio": 0.0},
        aero={
            "cl": np.array([cl0] + zeros),
            "cd": np.array([cd0] + zeros),
            "cm": np.zeros(8),
            "cable_normal_cd": 0.0,
            "cable_friction_cd": 0.0,
        },
        wind={"speed_m_s": u},
    )
    p = p.replace(options=bj.Options(rotation_switching=False))
    names = ["cd[0]", "cl[0]"]
    out = jax.jit(lambda q: S.steady_jacobian(q, names))(p)
    b = p.balloon
    qs = 0.5 * b.rho_air_kg_m3 * u**2 * b.ref_area_m2
    n = float(net_lift_n(b))
    t = np.hypot(cd0 * qs, n + cl0 * qs)
    assert float(out["outputs"][0]) == pytest.approx(t, rel=1e-9)
    np.testing.assert_allclose(out["jacobian"][0], [cd0 * qs**2 / t, (n + cl0 * qs) * qs / t], rtol=1e-8)


@pytest.mark.slow
def test_gradients_finite_over_a_grid_or_flagged(full10):
    speeds = [0.0, 4.0, 10.0, 20.0, 8.0, 6.0, np.nan]
    verts = [0.0, 0.0, 0.0, 0.0, 4.0, -4.0, 0.0]
    out = S.grid_jacobians(full10, ["cd_scale", "cl_scale", "cm_scale", "cl[1]"], speeds, verts)
    good = slice(0, 6)
    assert out["finite"][good].all()
    assert np.all(np.isfinite(out["jacobian"][good])) and np.all(np.isfinite(out["elasticity"][good]))
    # the windless point: aero gradients vanish (q = 0), offset elasticity reported as 0, not NaN
    assert np.all(np.abs(out["jacobian"][0, 0]) < 1e-6) and np.all(out["elasticity"][0] == out["elasticity"][0])
    assert not out["finite"][6]  # a NaN gradient is flagged, never silent, and spares its neighbours


def test_unknown_parameter_name_is_refused(full10):
    with pytest.raises(ValueError, match="cd_scael"):
        S.grid_jacobians(full10, ["cd_scael"], [1.0], [0.0])


@pytest.mark.slow
def test_manual_implicit_equals_optimistix_adjoint(windy, implicit):
    # two implementations of the implicit function theorem agree (a cross-check of the method, blind
    # to model errors: the central-difference and closed-form tests are the default suite's)
    names = ["cd_scale", "cl[0]", "cm_scale"]
    auto = jax.jit(lambda p: S.steady_jacobian_autodiff(p, names))(windy)
    idx = [NAMES.index(n) for n in names]
    np.testing.assert_allclose(auto, np.asarray(implicit["jacobian"])[:, idx], rtol=1e-8, atol=1e-10)
