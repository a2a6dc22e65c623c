"""The mechanism behind a verdict (docs/model.md §20): the spectral line against closed forms, the verdict
rules on hand-made cases, and end to end a gust tuned to the bounce mode against a quasi-static ramp."""

import dataclasses

import numpy as np
import pytest
import xarray as xr

from balloonjax import api
from balloonjax.io import config
from balloonjax.io.config import ConfigError
from balloonjax.studies import mechanism, risk, stability
from balloonjax.studies.mechanism import FORCED, QUASI_STATIC, RESONANCE, MechanismConfig

DT = 0.5


def test_the_line_of_a_sine_on_a_trend_is_its_period_and_amplitude():
    t = np.arange(481) * DT
    rows = []
    for period, amp in ((4.4, 3.0), (9.0, 0.5), (30.0, 2.0)):
        rows.append(7.0 + 0.02 * t + amp * np.sin(2 * np.pi * t / period + 0.3))
    per, a, found = mechanism.spectral_peak(np.array(rows), DT)
    assert found.all()
    np.testing.assert_allclose(per, [4.4, 9.0, 30.0], rtol=5e-3)
    np.testing.assert_allclose(a, [3.0, 0.5, 2.0], rtol=0.02)  # Hann's scalloping at 8x padding < 0.4 %


def test_a_line_needs_two_cycles_in_the_window_and_a_local_maximum():
    t = np.arange(241) * DT  # 120 s
    slow = np.sin(2 * np.pi * t / 100.0)  # 1.2 cycles: below the band
    ramp = np.clip((t - 20.0) / 40.0, 0.0, 1.0)  # a ramp and a plateau: a spectrum falling from its lowest bin
    per, a, found = mechanism.spectral_peak(np.array([slow, ramp]), DT)
    assert not found[1] or a[1] < 0.05  # no line, or a leakage ripple far under the ramp's height
    assert not found[0] or per[0] < 60.0  # never the 100 s wave itself: it does not fit twice


def test_windows_sit_around_each_rows_extreme_and_stay_inside_the_run():
    x = np.zeros((3, 50))
    x[0, 40] = 5.0  # largest at 40
    x[1, 3] = -4.0  # smallest at 3
    x[2, 20] = -9.0  # farthest from x[0] at 20
    w, k, exc = mechanism.windows(x, np.array([1, -1, 0]), half=5)
    assert w.shape == (3, 11)
    np.testing.assert_array_equal(k, [40, 3, 20])
    np.testing.assert_array_equal(exc, [5.0, 4.0, 9.0])
    _, _, floor = mechanism.windows(np.full((1, 9), 200.0) + np.eye(9)[4], np.array([1]), half=2)
    assert floor[0] == pytest.approx(mechanism.EXCURSION_FLOOR * 201.0)  # not 1: a static extreme has a scale
    assert w[0, 5] == 5.0 and w[1, 3] == -4.0 and w[2, 5] == -9.0  # row 1's window is shifted to start at 0
    short, _, _ = mechanism.windows(x, np.array([1, -1, 0]), half=100)
    assert short.shape == (3, 50)


def test_verdict_rules_on_hand_made_lines():
    cfg = MechanismConfig(match_tolerance=0.2, quasi_static_fraction=0.2)
    modes = np.array([[66.0, 9.0, 4.46, np.nan]] * 6)
    period = np.array([4.5, 6.0, 4.5, np.nan, 70.0, 4.0])
    ratio = np.array([0.3, 0.3, 0.1, np.nan, 0.5, 0.5])
    mech, col = mechanism.verdicts(period, ratio, modes, 60.0, cfg)
    # 4.5 s near 4.46: resonance; 6.0 s is 26 % off the bounce and 33 % off the pitch: forced, nearest the
    # bounce in log frequency; a small line: quasi-static with no mode; no line: quasi-static; a 70 s line
    # where only periods <= 60 s can show: the 66 s mode is no candidate; 4.0 s: 11.5 % off: resonance
    np.testing.assert_array_equal(mech, [RESONANCE, FORCED, QUASI_STATIC, QUASI_STATIC, FORCED, RESONANCE])
    np.testing.assert_array_equal(col, [2, 2, -1, -1, 1, 2])
    tight, _ = mechanism.verdicts(period, ratio, modes, 60.0, dataclasses.replace(cfg, match_tolerance=0.1))
    assert tight[5] == FORCED  # 4.46 / 4.0 - 1 = 0.115 > 0.1
    none, col = mechanism.verdicts(np.array([4.5]), np.array([0.5]), np.full((1, 2), np.nan), 60.0, cfg)
    assert none[0] == FORCED and col[0] == -1  # an unconverged point has no modes to match


def test_a_translation_mode_is_bounce_along_the_tether_and_pendulum_across_it():
    tangent = np.array([[0.6], [0.8]])  # the tether's direction below the knot
    lin = {"tangent": np.hstack([np.zeros((2, 1)), tangent])}
    eta = np.zeros((5, 3), dtype=complex)
    eta[:2, 0] = 2.0 * tangent[:, 0]  # the knot moving along the tether
    eta[:2, 1] = [-0.8j, 0.6j]  # across it (complex: any phase)
    share = np.array([[0.9, 0.05, 0.05, 0.0], [0.8, 0.1, 0.1, 0.0], [0.1, 0.1, 0.7, 0.1]])
    kinds = mechanism.kind_of(lin, {"share": share, "eta": eta})
    assert [mechanism.KINDS[k] for k in kinds] == ["bounce", "pendulum", "cable_transverse"]


def test_the_most_common_mechanism_over_seeds():
    mech = np.array([[RESONANCE, RESONANCE, QUASI_STATIC, 0], [0, 0, 0, 0]], dtype=np.int8)
    kind = np.array([[1, 1, -1, -1], [-1, -1, -1, -1]], dtype=np.int8)
    ds = xr.Dataset(
        {"mechanism": (("speed_m_s", "turbulence_seed"), mech), "mode_kind": (("speed_m_s", "turbulence_seed"), kind)},
        coords={"speed_m_s": [8.0, 16.0], "turbulence_seed": np.arange(4.0)},
    )
    m, k, count = mechanism.most_common(ds, "turbulence_seed")
    assert m.values.tolist() == [RESONANCE, 0] and k.values.tolist() == [1, -1] and count.values.tolist() == [2, 0]
    assert mechanism.label(RESONANCE, 1) == "bounce resonance" and mechanism.label(QUASI_STATIC, -1) == "quasi-static"


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"window": 60.0}, "mechanism.window"),
        ({"window_s": 0.0}, "mechanism.window_s"),
        ({"match_tolerance": 1.5}, "mechanism.match_tolerance"),
        ({"quasi_static_fraction": -0.1}, "mechanism.quasi_static_fraction"),
        ({"enabled": "yes"}, "mechanism.enabled"),
    ],
)
def test_bad_mechanism_settings_are_refused_naming_the_key(table, key):
    with pytest.raises(ConfigError) as e:
        config.parse({**_base(), "mechanism": table}, "t.toml")
    assert key in str(e.value) and "\n" not in str(e.value)


BOUNCE_S = 4.46  # the full system's bounce at 5 m/s, n = 10 (asserted below against the stability module)


def _base():
    return {
        "system": {"preset": "full", "segments": 10},
        "integration": {"dt_s": 5e-3, "duration_s": 150.0, "output_dt_s": 0.5},
        "axes": {"wind.gust_vertical_m_s": [0.0, 2.0], "wind.gust_duration_s": [BOUNCE_S, 20.0]},
        "wind": {"kind": "1-cosine", "speed_m_s": 5.0, "ramp_s": 60.0, "start_s": 10.0, "gust": {"start_s": 90.0}},
        # allowed tension 20 kN: the 5 m/s steady tension (14.8 kN) is caution from 50 %
        "risk": {"breaking_load_n": 60000.0, "safety_factor": 3.0, "caution_fraction": 0.5, "min_clearance_m": 900.0},
    }


@pytest.fixture(scope="module")
def gusts():
    return api.run_sweep(_base())


def test_a_gust_at_the_bounce_period_is_a_bounce_resonance_and_a_slow_ramp_quasi_static(gusts):
    ds = gusts
    assert (ds["risk_class"] >= risk.CAUTION).all()  # every scenario is judged, so every one is attributed
    tuned = ds.sel(gust_vertical_m_s=2.0, gust_duration_s=BOUNCE_S)
    assert int(tuned["mechanism"]) == RESONANCE and mechanism.KINDS[int(tuned["mode_kind"])] == "bounce"
    assert float(tuned["response_period_s"]) == pytest.approx(float(tuned["mode_period_s"]), rel=0.05)
    ramp = ds.sel(gust_vertical_m_s=0.0)  # a 60 s ramp to 5 m/s, no gust
    assert (ramp["mechanism"] == QUASI_STATIC).all() and (ramp["mode_kind"] == -1).all()
    slow = ds.sel(gust_vertical_m_s=2.0, gust_duration_s=20.0)  # 4.5 bounce periods long
    assert int(slow["mechanism"]) == QUASI_STATIC
    text = mechanism.describe_at(ds, {"gust_vertical_m_s": 2.0, "gust_duration_s": BOUNCE_S})
    assert text.startswith("tension: bounce-mode resonance, 4.") and "zeta 0.01" in text


@pytest.mark.slow  # ~35 s: compiles the stability grid program beside the mechanism's
def test_the_matched_mode_is_the_stability_modules(gusts):
    """modes_at (parameters as arguments) against stability_dataset (the grid program): the same bounce."""
    wind = {"kind": "ramp", "ramp_s": 60.0, "start_s": 10.0}
    cfg = api.load({**_base(), "axes": {"wind.speed_m_s": [5.0]}, "wind": wind})
    modes = stability.stability_dataset(cfg.sweep, config.default_stability(cfg))
    period = modes["period_s"].values.ravel()
    zeta = modes["damping_ratio"].values.ravel()
    bounce = np.nanargmin(np.abs(period - BOUNCE_S))
    tuned = gusts.sel(gust_vertical_m_s=2.0, gust_duration_s=BOUNCE_S)
    assert float(tuned["mode_period_s"]) == pytest.approx(period[bounce], rel=1e-9)
    assert float(tuned["mode_damping_ratio"]) == pytest.approx(zeta[bounce], rel=1e-9)
    assert float(gusts["linear_mode_period_s"].sel(mode_kind_name="bounce")) == pytest.approx(period[bounce], rel=1e-9)


def test_the_risk_table_names_the_mechanism_and_a_switched_off_one_adds_nothing(gusts):
    cols = risk.table_columns(gusts)
    assert set(cols["mechanism"]) <= set(mechanism.MECHANISMS) and "resonance" in set(cols["mechanism"])
    assert set(cols["mode_kind"]) <= {"none", *mechanism.KINDS} and "bounce" in set(cols["mode_kind"])
    off = mechanism.attribute(gusts.drop_vars(["mechanism"]), api.load(_base()).sweep, MechanismConfig(enabled=False))
    assert "mechanism" not in off


def test_safe_scenarios_cost_no_linearisation():
    gentle = {"wind.gust_vertical_m_s": [0.0, 0.1], "wind.gust_duration_s": [BOUNCE_S, 20.0]}  # the same program
    cfg = api.load({**_base(), "axes": gentle, "risk": {"breaking_load_n": 6e5}})  # nothing near a limit
    ds = api.run_sweep(cfg)
    assert (ds["risk_class"] == risk.SAFE).all()
    assert (ds["mechanism"] == mechanism.NONE).all() and "linear_mode_period_s" not in ds
