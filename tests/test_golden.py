"""Steady states against golden values from an independent solver (tests/data/reference/README.md):
a SciPy program written from the modelling note alone, never from this code. A wrong model (a sign,
a lever arm, a missing force) cannot match these, which tests of the code against itself cannot see.

Every case of steady_table4.json: the full Table 4 system under steady horizontal wind 0-20 m/s,
updrafts and downdrafts 1-10 m/s (the pivot switches to P1 near 8.8 m/s downdraft), n = 20, 10, 40.
The reference converged to a force residual below 1e-6 N on forces of ~1e4 N, so agreement is
expected to ~1e-10 relative (seen: 1e-11 to 1e-13 on tensions); 1e-9 leaves room for the
reference's own convergence.
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model import aero, balloon, cable, dynamics, params, wind
from balloonjax.model.constants import G_M_S2
from balloonjax.model.params import replace_paths
from balloonjax.solve import equilibrium

REF = json.loads((Path(__file__).parent / "data" / "reference" / "steady_table4.json").read_text())
CHECKS, CASES = REF[0], REF[1:]
RTOL = 1e-9
PIVOTS = {"P (R_T)": 0.0, "P1 (head branch)": 1.0, "P2 (tail branch)": 2.0}


def _segments(case: str) -> int:
    return 10 if case.startswith("sens_n10") else 40 if case.startswith("sens_n40") else 20


def _loads(p, y, t):
    """External loads on the whole system at rest, each from its own model function (not the RHS):
    net lift and weights, the hull's aero force and moment, every segment's aero force, and the
    force the cable puts on the winch. Also the segment geometry: the bottom segment's tension and
    the cable angles at both ends."""
    b, c = p.balloon, p.cable
    nodes = dynamics.node_positions(p, y).T  # (2, n+1), winch to knot
    rot = balloon.rotation(y.pitch_rad)
    w_ball = wind.components(p.wind, t, y.pos_m[1])
    fax, fay, m_aero = aero.steady_and_rate_loads(b, p.aero, *rot.to_body(-w_ball[0], -w_ball[1]), 0.0)
    zeros = jnp.zeros(nodes.shape[1])
    length, ex, ey, strain, _ = cable.segment_geometry(*nodes, zeros, zeros, cable.unstretched_segment_m(c))
    wx, wy = wind.components(p.wind, t, 0.5 * (nodes[1][1:] + nodes[1][:-1]))
    cax, cay = cable.segment_aero(p.aero, c, b.rho_air_kg_m3, zeros, zeros, wx, wy, length, ex, ey)
    weight = (b.mass_kg + c.mass_per_length_kg_m * c.length_m) * G_M_S2
    return {
        "balloon_aero_force_N": jnp.stack(rot.to_inertial(fax, fay)),
        "balloon_aero_moment_Nm": m_aero,
        "cable_aero_force_N": jnp.stack([jnp.sum(cax), jnp.sum(cay)]),
        "lift_minus_weight_N": params.buoyancy_n(b) - weight,
        "anchor_tension_N": cable.segment_tension(c, strain[0], 0.0),
        "min_free_node_y": jnp.min(nodes[1][1:-1]),
        "top_cable_angle_from_vertical_deg": jnp.rad2deg(jnp.arctan2(ex[-1], ey[-1])),
        "bottom_cable_angle_from_vertical_deg": jnp.rad2deg(jnp.arctan2(ex[0], ey[0])),
    }


def _solve(n: int, winds: np.ndarray) -> dict:
    base = bj.full_system(n)

    def one(w):
        p = replace_paths(base, {"wind.speed_m_s": -w[0], "wind.vertical_m_s": w[1]})
        y, resid = equilibrium.steady_state(p)
        t = wind.steady_time_s(p.wind)
        d = dynamics.rhs_with_aux(t, y, dynamics.prepare(p))[1]
        return {
            "knot_tension_N": d.main_tension_n,
            "winch_reaction_N": d.anchor_tension_n,
            "winch_force_N": d.anchor_force_n,
            "knot_x": d.knot_pos_m[0],
            "knot_y": d.knot_pos_m[1],
            "centre_x": y.pos_m[0],
            "centre_y": y.pos_m[1],
            "theta_deg": jnp.rad2deg(y.pitch_rad),
            "beta_deg": jnp.rad2deg(d.beta_rad),
            "pivot": d.pivot,
            "residual": resid,
            **_loads(p, y, t),
        }

    return {k: np.asarray(v) for k, v in jax.jit(jax.vmap(one))(jnp.asarray(winds)).items()}


@pytest.fixture(scope="module")
def solved():
    out = {}
    for n in (20, 10, 40):
        idx = [i for i, c in enumerate(CASES) if _segments(c["case"]) == n]
        res = _solve(n, np.array([CASES[i]["W"] for i in idx], dtype=float))
        for j, i in enumerate(idx):
            out[i] = {k: v[j] for k, v in res.items()}
    return out


def test_windless_constants_match():
    p = bj.full_system(20)
    b = p.balloon
    assert float(p.cable.length_m) == pytest.approx(CHECKS["L0_m"], rel=1e-12)
    assert float(b.ref_area_m2) == pytest.approx(CHECKS["S"], rel=1e-12)
    assert float(p.cable.ea_n) == pytest.approx(CHECKS["EA"], rel=1e-12)
    beta1, beta2 = (float(np.rad2deg(x)) for x in balloon.branch_angles_rad(b))
    assert (beta1, beta2) == pytest.approx((CHECKS["beta1_deg"], CHECKS["beta2_deg"]), rel=1e-10)
    assert float(np.rad2deg(equilibrium.windless_pitch_rad(p))) == pytest.approx(CHECKS["theta0_deg"], rel=1e-10)


@pytest.mark.parametrize("i", range(len(CASES)), ids=[f"{c['case']}-{c['speed']:g}" for c in CASES])
def test_steady_state_matches_the_independent_solver(solved, i):
    ref, got = CASES[i], solved[i]
    assert got["residual"] <= equilibrium.RESIDUAL_OK, "our solve did not converge"
    for k in ("knot_tension_N", "winch_reaction_N", "knot_y", "centre_y"):
        assert got[k] == pytest.approx(ref[k], rel=RTOL), k
    # positions of order 1 km: compare offsets on that scale (a windless offset is exactly 0)
    for k in ("knot_x", "centre_x"):
        assert got[k] == pytest.approx(ref[k], abs=RTOL * 1000.0), k
    assert got["theta_deg"] == pytest.approx(ref["theta_deg"], abs=1e-6), "pitch [deg]"
    assert got["beta_deg"] == pytest.approx(ref["beta_deg"], abs=1e-6), "tether angle beta [deg]"
    assert got["pivot"] == PIVOTS[ref["pivot"]], "rotation point"
    # the loads and the cable's shape, each against the reference's own
    assert got["anchor_tension_N"] == pytest.approx(ref["anchor_tension_N"], rel=RTOL), "bottom segment"
    assert got["min_free_node_y"] == pytest.approx(ref["min_free_node_y"], abs=RTOL * 1000.0)
    for k in ("top_cable_angle_from_vertical_deg", "bottom_cable_angle_from_vertical_deg"):
        assert got[k] == pytest.approx(ref[k], abs=1e-6), k
    scale = CHECKS["net_lift_N"]  # hull aero loads of 0 to ~1e4 N
    np.testing.assert_allclose(got["balloon_aero_force_N"], ref["balloon_aero_force_N"], rtol=0, atol=RTOL * scale)
    a = CHECKS["a"]  # moments on the hull's half-length scale
    assert got["balloon_aero_moment_Nm"] == pytest.approx(ref["balloon_aero_moment_Nm"], abs=RTOL * scale * a)


def test_the_whole_system_is_in_balance(solved):
    """Sum of the external loads, each from its own model function (not the RHS residual): net lift
    minus the weight of hull and whole cable, the hull's and every segment's aero force, minus the
    force on the winch, is zero at every steady state (round-off of the 1e4 N loads)."""
    for i, got in solved.items():
        up = np.array([0.0, float(got["lift_minus_weight_N"])])
        total = up + got["balloon_aero_force_N"] + got["cable_aero_force_N"] - got["winch_force_N"]
        assert np.max(np.abs(total)) < 1e-12 * CHECKS["net_lift_N"], (CASES[i]["case"], CASES[i]["speed"], total)
        # the winch takes net lift less cable weight, plus all the drag: sizeable in a strong wind
        assert np.hypot(*got["winch_force_N"]) == pytest.approx(got["winch_reaction_N"], rel=1e-14)
