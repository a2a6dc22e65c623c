"""Risk arithmetic checked by hand on a made-up Dataset (no simulation): utilisations, classes at
their boundaries, ground contact, unknown status, driving limit, margins, the safe envelope."""

import dataclasses

import numpy as np
import pytest
import xarray as xr

from balloonjax.solve.simulate import Status
from balloonjax.studies import risk

LIM = risk.RiskLimits(
    breaking_load_n=30_000.0,  # allowed tension 10 kN
    safety_factor=3.0,
    min_clearance_m=900.0,  # windless knot at 1000 m: 100 m may be lost
    max_offset_m=200.0,
    max_pitch_excursion_deg=10.0,
    caution_fraction=0.8,
)

# one row per scenario: peak tension [N], min knot height [m], peak |offset| [m], pitch [deg],
# ground contact, status, the class and driver worked out by hand, and the smallest segment tension
# [N] (windless anchor tension T0 = 12 kN)
ROWS = [
    (5_000.0, 990.0, 20.0, 1.0, 0, Status.OK, "safe", "tension", 11_400.0),  # u = .5, .1, .1, .1
    (8_000.0, 990.0, 20.0, 1.0, 0, Status.OK, "caution", "tension", 11_400.0),  # u_T = 0.8 exactly: caution
    (7_999.0, 990.0, 20.0, 1.0, 0, Status.OK, "safe", "tension", 11_400.0),  # just below
    (5_000.0, 900.0, 20.0, 1.0, 0, Status.OK, "unsafe", "clearance", 11_400.0),  # lost 100 of 100 m: u = 1
    (5_000.0, 950.0, 190.0, 1.0, 0, Status.OK, "caution", "offset", 11_400.0),  # u_off = 0.95 drives
    (5_000.0, 990.0, 20.0, 12.0, 0, Status.OK, "unsafe", "pitch", 11_400.0),  # 12 of 10 deg
    (1_000.0, 999.0, 1.0, 0.1, 1, Status.OK, "unsafe", "tension", 11_400.0),  # all small, but touched ground
    (1_000.0, 999.0, 1.0, 0.1, 0, Status.NAN, "unknown", None, 11_400.0),  # NaN run: never safe
    (1_000.0, 999.0, 1.0, 0.1, 0, Status.DIVERGED, "unknown", None, 11_400.0),
    (12_000.0, 1005.0, 20.0, 1.0, 0, Status.OK, "unsafe", "tension", 11_400.0),  # above start: nothing lost
    (5_000.0, 990.0, 210.0, 1.0, 0, Status.OK, "unsafe", "offset", 11_400.0),  # 210 of 200 m
    (5_000.0, 990.0, 20.0, 8.5, 0, Status.OK, "caution", "pitch", 11_400.0),  # 8.5 of 10 deg
    (5_000.0, 915.0, 20.0, 1.0, 0, Status.OK, "caution", "clearance", 11_400.0),  # lost 85 of 100 m
    (5_000.0, 990.0, 20.0, 1.0, 0, Status.OK, "unsafe", "slack", 0.0),  # a slack segment: u = 1
    (5_000.0, 990.0, 20.0, 1.0, 0, Status.OK, "caution", "slack", 1_800.0),  # lost 10 200 of 12 000 N
    (5_000.0, 990.0, 20.0, 1.0, 0, Status.OK, "safe", "tension", 13_000.0),  # above T0: nothing lost
]


def _dataset(rows):
    n = len(rows)
    col = list(zip(*rows, strict=True))
    dims = ("case",)
    hist = np.full((n, 3), 1000.0)  # windless knot height h0 = 1000 m at t = 0 ...
    hist[:, 1:] = 995.0  # ... then lower: the start, not a later frame, is the reference
    return xr.Dataset(
        {
            "peak_main_tension_n": (dims, np.array(col[0])),
            "min_knot_height_m": (dims, np.array(col[1])),
            "peak_abs_offset_m": (dims, np.array(col[2])),
            "max_pitch_excursion_deg": (dims, np.array(col[3])),
            "ground_contact": (dims, np.array(col[4], dtype=float)),
            "status": (dims, np.array([int(s) for s in col[5]], dtype=float)),
            "history_knot_y_m": (dims + ("time_s",), hist),
            "min_segment_tension_n": (dims, np.array(col[8])),
            "history_anchor_tension_n": (dims + ("time_s",), np.where(hist == 1000.0, 12_000.0, 9_000.0)),
        },
        coords={"case": np.arange(n, dtype=float), "time_s": [0.0, 1.0, 2.0]},
    )


def test_utilisation_by_hand():
    u = risk.utilisation(_dataset(ROWS), LIM)
    np.testing.assert_allclose(u["tension"].values[:3], [0.5, 0.8, 0.7999])
    np.testing.assert_allclose(u["clearance"].values[[0, 3, 4]], [0.1, 1.0, 0.5])
    assert u["clearance"].values[9] == 0.0  # the knot rose: no height lost
    np.testing.assert_allclose(u["offset"].values[10], 1.05)
    np.testing.assert_allclose(u["pitch"].values[11], 0.85)
    np.testing.assert_allclose(u["clearance"].values[12], 0.85)
    np.testing.assert_allclose(u["offset"].values[4], 0.95)
    np.testing.assert_allclose(u["pitch"].values[5], 1.2)
    np.testing.assert_allclose(u["slack"].values[[0, 13, 14, 15]], [0.05, 1.0, 0.85, 0.0])
    off = risk.utilisation(_dataset(ROWS), dataclasses.replace(LIM, slack_limit=False))["slack"]
    assert np.all(off.values == 0.0)  # slack never drives the class
    floor = risk.utilisation(_dataset(ROWS), dataclasses.replace(LIM, min_tension_n=2_000.0))["slack"]
    np.testing.assert_allclose(floor.values[[0, 14]], [600 / 10_000, 10_200 / 10_000])  # T0 - floor = 10 kN


def test_classes_drivers_and_margins_by_hand():
    ds = risk.classify(_dataset(ROWS), LIM)
    got = [risk.CLASSES[int(c)] for c in ds["risk_class"].values]
    assert got == [r[6] for r in ROWS]
    for i, r in enumerate(ROWS):
        if r[7] is not None:
            assert risk.LIMITS[int(ds["driving_limit"].values[i])] == r[7], i
    # margin = 1 - utilisation, per limit
    np.testing.assert_allclose(ds["margin_tension"].values[:2], [0.5, 0.2])
    np.testing.assert_allclose(ds["margin_clearance"].values[3], 0.0, atol=1e-15)
    assert ds["risk_class"].attrs["flag_meanings"] == "safe caution unsafe unknown"
    assert ds["driving_limit"].attrs["flag_values"].tolist() == [0, 1, 2, 3, 4]
    assert ds["driving_limit"].attrs["flag_values"].dtype == ds["driving_limit"].dtype  # CF: the variable's type


def test_the_peak_not_the_steady_tension_is_judged():
    ds = _dataset(ROWS[:1])
    ds["steady_main_tension_n"] = ds["peak_main_tension_n"] * 0 + 20_000.0  # would be unsafe
    assert risk.CLASSES[int(risk.classify(ds, LIM)["risk_class"][0])] == "safe"


def test_severity_orders_by_the_largest_utilisation():
    sev = risk.severity(risk.classify(_dataset(ROWS), LIM))
    np.testing.assert_allclose(sev[[0, 1, 3, 4, 5, 9, 10, 11, 12]], [0.5, 0.8, 1.0, 0.95, 1.2, 1.2, 1.05, 0.85, 0.85])
    assert np.isinf(sev[[6, 7, 8]]).all()  # ground contact and runs that are not ok come first


def test_no_room_above_the_clearance_is_unsafe():
    ds = _dataset(ROWS[:1])
    high = risk.RiskLimits(min_clearance_m=1000.0)  # the windless knot is at the limit already
    assert np.isinf(risk.utilisation(ds, high)["clearance"].values[0])
    assert int(risk.classify(ds, high)["risk_class"][0]) == risk.UNSAFE
    tight = risk.RiskLimits(min_clearance_m=999.5)  # half a metre of room, 0.1 m lost (999.9 m)
    ds["min_knot_height_m"] = ds["min_knot_height_m"] * 0 + 999.9
    np.testing.assert_allclose(risk.utilisation(ds, tight)["clearance"].values[0], 0.2)


def test_limits_are_immutable():
    with pytest.raises(dataclasses.FrozenInstanceError):
        LIM.safety_factor = 1.0  # a sweep's thresholds cannot drift after it is configured


def _grid(classes):
    speeds = [2.0, 4.0, 6.0, 8.0]
    verts = [-2.0, 0.0, 2.0]
    return xr.Dataset(
        {"risk_class": (("vertical_m_s", "speed_m_s"), np.array(classes, dtype=np.int8))},
        coords={"vertical_m_s": verts, "speed_m_s": speeds},
    )


def test_safe_envelope_stops_at_the_first_not_safe_speed():
    S, C, U, K = risk.SAFE, risk.CAUTION, risk.UNSAFE, risk.UNKNOWN
    ds = _grid([[S, S, C, S], [S, S, S, S], [U, S, S, S]])  # a safe value after a caution is not in
    assert risk.envelope_dim(ds) == "speed_m_s"  # the speed, even when it is not the first axis
    env = risk.safe_envelope(ds)
    assert env == [({"vertical_m_s": -2.0}, 4.0), ({"vertical_m_s": 0.0}, 8.0), ({"vertical_m_s": 2.0}, None)]
    unknown = risk.safe_envelope(_grid([[S, K, S, S], [S, S, S, S], [S, S, S, S]]))
    assert unknown[0][1] == 2.0  # unknown is not safe


def test_table_columns_label_status_class_and_driver():
    ds = risk.classify(_dataset(ROWS), LIM)
    for k in ("steady_main_tension_n", "peak_anchor_tension_n", "settling_time_s", "pivot_switch", "any_slack") + (
        "slack_time_s",
        "snap_events",
        "max_snap_tension_n",
    ):
        ds[k] = ds["peak_main_tension_n"] * 0.0
    cols = risk.table_columns(ds)
    assert list(cols)[:4] == ["case", "status", "risk_class", "driving_limit"]
    assert list(cols["status"][6:9]) == ["ok", "nan", "diverged"]
    assert list(cols["risk_class"][4:5]) == ["caution"] and cols["driving_limit"][4] == "offset"
    assert cols["driving_limit"][7] == ""  # no driver for an unknown run
    assert cols["peak_main_tension_n"][0] == pytest.approx(5000.0)
    # on a 2-D grid stored in the other dim order, row k is the scenario xarray's C-order stack puts k-th
    two = ds.isel(case=slice(0, 12))
    grid = xr.Dataset(
        {k: (("b", "a"), v.values.reshape(3, 4).T) for k, v in two.data_vars.items() if v.dims == ("case",)},
        coords={"a": [0.0, 1.0, 2.0], "b": [5.0, 6.0, 7.0, 8.0]},
    )
    grid["risk_class"] = grid["risk_class"].transpose("a", "b")  # the table follows risk_class's dims
    flat = grid.stack(s=["a", "b"])
    table = risk.table_columns(grid)
    np.testing.assert_array_equal(table["a"], flat["a"].values)
    np.testing.assert_array_equal(table["b"], flat["b"].values)
    for k in ("peak_main_tension_n", "margin_offset"):
        np.testing.assert_array_equal(table[k], flat[k].transpose("s").values, err_msg=k)
    assert list(table["risk_class"]) == [risk.CLASSES[int(c)] for c in flat["risk_class"].values]


def test_a_two_axis_grid_is_classified_cell_by_cell_like_a_list():
    # the limits stack along a last axis: on a (3, 4) grid it must still be the last one
    flat = risk.classify(_dataset(ROWS[:12]), LIM)
    ds = _dataset(ROWS[:12])
    grid = xr.Dataset(
        {k: (("a", "b") + v.dims[1:], v.values.reshape((3, 4) + v.shape[1:])) for k, v in ds.data_vars.items()},
        coords={"a": [0.0, 1.0, 2.0], "b": [0.0, 1.0, 2.0, 3.0], "time_s": ds["time_s"].values},
    )
    two = risk.classify(grid, LIM)
    for k in ("risk_class", "driving_limit", "margin_tension", "margin_pitch"):
        np.testing.assert_array_equal(two[k].values.ravel(), flat[k].values, err_msg=k)
        assert two[k].attrs["units"] == "1", k  # dimensionless, said in CF's way
    np.testing.assert_array_equal(risk.severity(two).ravel(), risk.severity(flat))
    # without a wind-speed axis the envelope runs along the first axis
    assert risk.envelope_dim(two) == "a" and risk.envelope_dim(_grid([[0] * 4] * 3)) == "speed_m_s"


def test_a_signed_axis_has_its_envelope_in_magnitude():
    # vertical winds from -4 to 4 m/s (no speed axis): the envelope is the largest |v| such that every
    # value at most that far from 0 is safe, up- and downdrafts alike, not "the largest value with every
    # smaller one safe" (that would stop at -4 m/s, or call an unsafe -4 m/s safe below +4)
    S, C, U = risk.SAFE, risk.CAUTION, risk.UNSAFE
    verts = [4.0, -2.0, 0.0, 2.0, -4.0]  # unsorted on purpose

    def env(classes):
        ds = xr.Dataset(
            {"risk_class": (("vertical_m_s", "ramp_s"), np.array(classes, dtype=np.int8)[:, None])},
            coords={"vertical_m_s": verts, "ramp_s": [10.0]},
        )
        assert risk.envelope_dim(ds) == "vertical_m_s" and risk.envelope_is_signed(ds)
        return risk.safe_envelope(ds)[0][1]

    assert env([S, S, S, S, U]) == 2.0  # -4 unsafe: |v| <= 2 is the envelope
    assert env([S, S, S, C, S]) == 0.0  # +2 at caution: only the calm case
    assert env([S, S, U, S, S]) is None  # the calm case itself unsafe
    assert env([S, S, S, S, S]) == 4.0
    # a grid reaching further on one side: no claim past what both sides tested (-4 here, not +6)
    verts = [-4.0, -2.0, 0.0, 2.0, 4.0, 6.0]
    assert env([S, S, S, S, S, S]) == 4.0
    verts = [-2.0, 2.0, 4.0, 6.0]  # no calm case, +4 and +6 without their downdrafts
    assert env([S, S, S, S]) == 2.0
    # an axis of one sign keeps the plain rule
    ds = _grid([[S, S, U, S], [S, S, S, S], [U, S, S, S]])
    assert not risk.envelope_is_signed(ds) and [b for _, b in risk.safe_envelope(ds)] == [4.0, 8.0, None]
