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
from balloonjax.model import balloon, dynamics, wind
from balloonjax.model.params import replace_paths
from balloonjax.solve import equilibrium

REF = json.loads((Path(__file__).parent / "data" / "reference" / "steady_table4.json").read_text())
CHECKS, CASES = REF[0], REF[1:]
RTOL = 1e-9
PIVOTS = {"P (R_T)": 0.0, "P1 (head branch)": 1.0, "P2 (tail branch)": 2.0}


def _segments(case: str) -> int:
    return 10 if case.startswith("sens_n10") else 40 if case.startswith("sens_n40") else 20


def _solve(n: int, winds: np.ndarray) -> dict:
    base = bj.full_system(n)

    def one(w):
        p = replace_paths(base, {"wind.speed_m_s": -w[0], "wind.vertical_m_s": w[1]})
        y, resid = equilibrium.steady_state(p)
        d = dynamics.rhs_with_aux(wind.steady_time_s(p.wind), y, dynamics.prepare(p))[1]
        return {
            "knot_tension_N": d.main_tension_n,
            "winch_reaction_N": d.anchor_tension_n,
            "knot_x": d.knot_pos_m[0],
            "knot_y": d.knot_pos_m[1],
            "centre_x": y.pos_m[0],
            "centre_y": y.pos_m[1],
            "theta_deg": jnp.rad2deg(y.pitch_rad),
            "beta_deg": jnp.rad2deg(d.beta_rad),
            "pivot": d.pivot,
            "residual": resid,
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
