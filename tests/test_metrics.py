"""Every sweep metric on a case whose answer is known, through the sweep engine (no single-run code):

- settled: 900 s runs of the full system (n = 10) under steady winds end at the steady states of
  the independent solver (tests/data/reference/steady_table4.json, sens_n10_*), so the steady
  metrics must equal its tensions, offset, height and pitch; the windless scenario must give the
  closed-form windless state (tensions from net lift and cable weight, stretched heights, no motion);
  a 10 m/s downdraft (past the reference's switch at 8.8 m/s) must use pivot P1, the others not;
- a short cable (20 m) in a 14 m/s downdraft is pushed through the ground: contact, unsafe;
  10 m/s is not;
- a start with the top segment compressed is slack at t = 0 and snaps taut.
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from balloonjax.io import config
from balloonjax.model import params as P
from balloonjax.model.constants import G_M_S2
from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm
from balloonjax.studies import risk, sweep

REF = json.loads((Path(__file__).parent / "data" / "reference" / "steady_table4.json").read_text())
CHECKS = REF[0]
N = 10
GOLDEN = {(0.0 - r["W"][0], r["W"][1]): r for r in REF if r["case"].startswith(f"sens_n{N}_")}
SETTLED = {
    "system": {"preset": "full", "segments": N},
    "integration": {"dt_s": 5e-3, "duration_s": 900.0, "output_dt_s": 1.0},
    "wind": {
        "speed_m_s": [0.0, 5.0, 10.0, 20.0],
        "vertical_m_s": [-10.0, -5.0, 0.0, 5.0],
        "start_s": 5.0,
        "ramp_s": 20.0,
    },
    "metrics": {"steady_window_s": 60.0},
}


def _sweep(table):
    cfg = config.parse(table, "known.toml")
    ds = sweep.to_dataset(cfg.sweep, sweep.compute(cfg.sweep))
    return cfg, risk.classify(ds, cfg.risk)


@pytest.fixture(scope="module")
def settled():
    assert {(5.0, 0.0), (10.0, 0.0), (20.0, 0.0), (0.0, 5.0), (0.0, -5.0)} <= set(GOLDEN)
    return _sweep(SETTLED)[1]


def _at(ds, speed, vertical):
    cell = ds.sel(speed_m_s=speed, vertical_m_s=vertical).squeeze()  # the size-1 ramp axis
    return {k: float(v) for k, v in cell.data_vars.items() if v.ndim == 0}


@pytest.mark.slow  # 16 runs of 900 s: the settled sweep takes about half a minute
@pytest.mark.parametrize("wind", sorted(GOLDEN), ids=lambda w: f"{w[0]:g}/{w[1]:g}")
def test_steady_metrics_are_the_independent_steady_state(settled, wind):
    m, ref = _at(settled, *wind), GOLDEN[wind]
    assert m["status"] == 0 and np.isinf(m["first_bad_time_s"])
    assert m["steady_main_tension_n"] == pytest.approx(ref["knot_tension_N"], rel=1e-7)
    assert m["steady_anchor_tension_n"] == pytest.approx(ref["winch_reaction_N"], rel=1e-7)
    assert m["steady_offset_m"] == pytest.approx(ref["knot_x_downwind"], abs=1e-4)  # downwind +
    assert m["steady_knot_height_m"] == pytest.approx(ref["knot_y"], abs=1e-4)
    assert m["steady_pitch_deg"] == pytest.approx(ref["theta_deg"], abs=1e-5)
    # peaks bound the steady values from the right side; the peak |offset| is the larger excursion
    assert m["peak_main_tension_n"] >= m["steady_main_tension_n"]
    assert m["peak_anchor_tension_n"] >= m["steady_anchor_tension_n"]
    assert m["min_offset_m"] <= min(m["steady_offset_m"], 0.0) and m["max_offset_m"] >= max(m["steady_offset_m"], 0.0)
    assert m["peak_abs_offset_m"] == max(m["max_offset_m"], -m["min_offset_m"])
    assert m["min_knot_height_m"] <= m["steady_knot_height_m"]
    assert m["max_pitch_excursion_deg"] >= abs(m["steady_pitch_deg"] - CHECKS["theta0_deg"]) - 1e-9
    assert m["peak_rate_deg_s"] > 0.0
    # settled: after the settling time the tension stays within 2 % of its steady value; at it, not
    h = settled.sel(speed_m_s=wind[0], vertical_m_s=wind[1]).squeeze()
    t, dev = h["time_s"].values, np.abs(h["history_main_tension_n"].values / m["steady_main_tension_n"] - 1.0)
    assert m["settling_time_s"] < SETTLED["integration"]["duration_s"] - 60.0
    assert np.all(dev[t > m["settling_time_s"]] <= 0.02)
    assert m["settling_time_s"] == 0.0 or dev[t == m["settling_time_s"]][0] > 0.02
    assert (m["pivot_switch"], m["any_slack"], m["ground_contact"]) == (0.0, 0.0, 0.0)  # reference: pivot P


@pytest.mark.slow
def test_windless_metrics_are_the_closed_form(settled):
    m = _at(settled, 0.0, 0.0)
    c = config.parse(SETTLED, "known.toml").sweep.params.cable
    seg_weight = c.mass_per_length_kg_m * c.length_m / N * G_M_S2
    knot = CHECKS["net_lift_N"] - seg_weight / 2  # the top half-segment hangs on the hull (§8)
    winch = CHECKS["net_lift_N"] - N * seg_weight  # net lift less the whole cable
    bottom = knot - (N - 1) * seg_weight  # segment 1's tension, node weights below the knot
    first_node = CHECKS["L0_m"] / N * (1.0 + bottom / CHECKS["EA"])  # its stretched length, vertical
    for k, want in (
        ("steady_main_tension_n", knot),
        ("peak_main_tension_n", knot),
        ("steady_anchor_tension_n", winch),
        ("peak_anchor_tension_n", winch),
        ("steady_knot_height_m", CHECKS["knot_y_windless"]),
        ("min_knot_height_m", CHECKS["knot_y_windless"]),
        ("min_system_height_m", first_node),  # the lowest point: node 1, far below the hull
    ):
        assert m[k] == pytest.approx(want, rel=1e-9), k
    assert m["steady_pitch_deg"] == pytest.approx(CHECKS["theta0_deg"], abs=1e-9)
    for k in ("steady_offset_m", "max_offset_m", "min_offset_m", "peak_abs_offset_m", "max_pitch_excursion_deg"):
        assert abs(m[k]) < 1e-9, k
    assert m["peak_rate_deg_s"] < 1e-9 and m["settling_time_s"] == 0.0
    assert (m["pivot_switch"], m["any_slack"], m["ground_contact"], m["status"]) == (0.0, 0.0, 0.0, 0.0)
    assert int(settled["risk_class"].sel(speed_m_s=0.0, vertical_m_s=0.0).squeeze()) == risk.SAFE


@pytest.mark.slow
def test_a_strong_downdraft_switches_the_pivot_to_p1(settled):
    # reference: P up to 8.7 m/s, P1 from 8.8 m/s; the pivot metric records any use during the run
    assert _at(settled, 0.0, -10.0)["pivot_switch"] == 1.0
    assert _at(settled, 0.0, -5.0)["pivot_switch"] == 0.0
    assert _at(settled, 0.0, -10.0)["steady_pitch_deg"] > 15.0  # nose up on the head branch


SHORT = {
    "system": {"preset": "full", "segments": 2, "knot_height_m": 20.0},
    "integration": {"dt_s": 4e-4, "duration_s": 60.0, "output_dt_s": 0.1},
    "wind": {"speed_m_s": 0.0, "vertical_m_s": [-14.0, -10.0, 0.0], "start_s": 1.0, "ramp_s": 5.0},
    "risk": {"min_clearance_m": 5.0, "max_offset_m": 1000.0, "max_pitch_excursion_deg": 180.0},
}


@pytest.fixture(scope="module")
def short():
    return _sweep(SHORT)


def test_a_short_cable_pushed_through_the_ground_is_a_contact(short):
    _, ds = short
    hit, near, calm = (_at(ds, 0.0, w) for w in (-14.0, -10.0, 0.0))
    assert hit["min_knot_height_m"] < 0.0  # the knot itself went below the winch's ground
    assert hit["min_system_height_m"] <= hit["min_knot_height_m"] and hit["ground_contact"] == 1.0
    assert 0.0 < near["min_system_height_m"] < calm["min_system_height_m"] and near["ground_contact"] == 0.0
    assert calm["ground_contact"] == 0.0
    assert int(ds["risk_class"].sel(speed_m_s=0.0, vertical_m_s=-14.0).squeeze()) == risk.UNSAFE


@pytest.mark.slow  # 25-40 s end to end: the default suite's budget (~10 min)
def test_a_compressed_cable_is_slack_and_snaps_taut(short):
    cfg, ds = short
    spec = cfg.sweep
    y0 = equilibrium.polished_windless_state(spec.params)
    lowered = y0.replace(pos_m=y0.pos_m - jnp.array([0.0, 0.05]))  # top segment 5 cm short: slack
    run = jax.jit(lambda y, v: sweep.scenario_metrics(spec, y, v)[0])
    calm = jnp.asarray(sweep.grid(spec)[-1])  # speed 0, vertical 0 (axes ascending)
    assert calm[spec.dims.index("vertical_m_s")] == 0.0 and calm[spec.dims.index("speed_m_s")] == 0.0
    m = {k: float(v) for k, v in run(lowered, calm).items()}
    assert m["any_slack"] == 1.0
    windless = float(_at(ds, 0.0, 0.0)["peak_main_tension_n"])
    assert m["peak_main_tension_n"] > 1.5 * windless  # the snap: the hull rises under net lift and is caught
    assert m["slack_episodes"] >= 1 and m["snap_events"] >= 1 and 0.0 < m["slack_time_s"] < 60.0
    assert m["max_snap_tension_n"] >= m["peak_main_tension_n"] and m["min_segment_tension_n"] == 0.0
    steady = {k: float(v) for k, v in run(y0, calm).items()}
    assert steady["any_slack"] == 0.0 and steady["slack_time_s"] == steady["snap_events"] == 0.0
    assert steady["max_snap_tension_n"] == 0.0 and steady["min_segment_tension_n"] > 0.0


def test_slack_and_snap_counts_agree_with_every_step_of_the_history(short):
    """The running slack / snap reductions against the same quantities recomputed from a history
    saved at every step (each step a frame boundary, so every instant reaches the monitor twice):
    catches double counting, a missed transition, a window that never closes."""
    cfg, _ = short
    p = cfg.sweep.params
    y0 = equilibrium.polished_windless_state(p)
    lowered = y0.replace(pos_m=y0.pos_m - jnp.array([0.0, 0.05]))
    dt = cfg.sweep.sim.dt_s
    sim = sm.SimConfig(dt_s=dt, duration_s=1.5, output_dt_s=dt, snap_window_s=0.5)
    _, s, fr = jax.jit(lambda y: sm.simulate(p, sim, y))(lowered)
    t = np.asarray(sim.times_s())
    slack = np.asarray(fr.min_tension_n) <= 0.0
    rises = np.flatnonzero(slack[1:] & ~slack[:-1]) + 1
    tauts = np.flatnonzero(~slack[1:] & slack[:-1]) + 1
    assert slack[0] and len(tauts) >= 1  # slack at the start, caught taut again
    assert float(s.slack_episodes) == 1 + len(rises)
    np.testing.assert_allclose(float(s.slack_time_s), dt * slack[1:].sum(), rtol=1e-12)
    t_max = np.asarray(fr.max_tension_n)
    window = np.zeros_like(slack)
    for i in tauts:
        window |= (t >= t[i]) & (t <= t[i] + sim.snap_window_s)
    window &= ~slack
    assert float(s.max_snap_tension_n) == pytest.approx(t_max[window].max(), rel=1e-12)
    lift = float(sm.net_lift_n(p.balloon))
    # a snap: a re-tautening whose taut stretch (until slack again, at most the window) exceeds 1.5 L
    ends = [next((r for r in rises if r > i), len(t)) for i in tauts]
    snaps = sum(
        (t_max[i:e][t[i:e] <= t[i] + sim.snap_window_s] > sim.snap_factor * lift).any()
        for i, e in zip(tauts, ends, strict=True)
    )
    assert float(s.snap_events) == snaps >= 2  # caught at 0.1 s, 34 kN at 0.3 s; again at 0.8 s
    assert float(s.min_segment_tension_n) == 0.0


@pytest.mark.slow  # 300 s at n = 20 and 40, four runs each (~40 s)
def test_a_snap_case_agrees_between_20_and_40_segments_and_the_slack_limit_classifies_it():
    """The demo grid's harshest cell (8 m/s with a 6 m/s downdraft over 2 s): slack half the run,
    snapped taut ~26 times at 3.5x net lift (benchmarks/SNAP_STUDY.md). Its peak loads are not
    converged below their round-off scatter: runs whose wind differs by 1e-13 spread the largest snap
    load with a standard deviation of 2.9 % (49.5-56.6 kN over 32 runs, benchmarks/SNAP_SCATTER.md),
    so each n runs four such nudges. Between n = 20 and 40 (each at a third of its step limit) every
    run must count the same snaps, the mean time slack agree to 1 % and the mean peak and largest
    snap load to 8 % (~4 standard errors of the difference of two means of four)."""
    wind = {
        "speed_m_s": [8.0 * (1.0 + k * 1e-13) for k in range(4)],
        "vertical_m_s": -6.0,
        "start_s": 10.0,
        "ramp_s": 2.0,
    }
    runs = {}
    for n in (20, 40):
        limit = sm.max_stable_dt_s(P.full_system(n).cable)
        dt = 1.0 / np.ceil(1.0 / (limit / 3))
        table = {
            "system": {"preset": "full", "segments": n},
            "integration": {"dt_s": dt, "duration_s": 300.0, "output_dt_s": 1.0},
            "wind": wind,
            "risk": {"breaking_load_n": 1e6, "max_offset_m": 1e3, "max_pitch_excursion_deg": 90.0},
        }
        runs[n] = _sweep(table)[1].squeeze()
    a, b = runs[20], runs[40]
    snaps = np.concatenate([np.asarray(a["snap_events"]), np.asarray(b["snap_events"])])
    assert np.all(snaps == snaps[0]) and snaps[0] >= 10
    assert float(a["slack_time_s"].mean()) == pytest.approx(float(b["slack_time_s"].mean()), rel=0.01)
    for k in ("peak_main_tension_n", "max_snap_tension_n"):
        assert float(a[k].mean()) == pytest.approx(float(b[k].mean()), rel=0.08)
    lift = float(P.net_lift_n(P.full_system(20).balloon))
    assert float(b["max_snap_tension_n"].min()) > 3 * lift
    for ds in (a, b):  # tension, offset and pitch allow it: slack alone makes it unsafe
        assert np.all(ds["risk_class"] == risk.UNSAFE)
        assert {risk.LIMITS[int(i)] for i in np.asarray(ds["driving_limit"])} == {"slack"}
