"""Coordinates line up: an asymmetric grid given in unsorted order (3 speeds x 2 ramps x 2 vertical
winds), swept by the command line, written and read back. Every cell of results.nc, every row of
risk_table.csv and every worst-case row of summary.md is compared with a single run of the
scenario its coordinates name (balloonjax.solve.simulate.scenario, no sweep code). A transposed,
reversed or shifted axis anywhere between the grid and the files fails here."""

import csv
import re

import numpy as np
import pytest

from balloonjax import cli
from balloonjax.io import results
from balloonjax.model import params as P
from balloonjax.solve import simulate as sm
from balloonjax.studies import risk

SPEEDS, RAMPS, VERTICALS = [12.0, 4.0, 8.0], [5.0, 2.0], [3.0, -2.0]  # file order, not sorted
# the integration test_cli's simulate uses (duration 20 s, dt 10 ms, 4 segments, stride 0.1 s): one compile
START_S, DURATION_S, DT_S, OUTPUT_DT_S, SEGMENTS, WINDOW_S = 2.0, 20.0, 0.01, 0.1, 4, 5.0
TOML = f"""
[system]
preset = "full"
segments = {SEGMENTS}
[integration]
dt_s = {DT_S}
duration_s = {DURATION_S}
output_dt_s = {OUTPUT_DT_S}
[wind]
speed_m_s = {SPEEDS}
ramp_s = {RAMPS}
vertical_m_s = {VERTICALS}
start_s = {START_S}
[metrics]
steady_window_s = {WINDOW_S}
[risk]
breaking_load_n = 60000.0
max_offset_m = 40.0
min_clearance_m = 900.0
"""


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    d = tmp_path_factory.mktemp("lineup")
    (d / "grid.toml").write_text(TOML)
    assert cli.main(["sweep", str(d / "grid.toml"), "--out", str(d / "out"), "--no-progress"]) == 0
    return d / "out"


_SINGLE = {}


def single(speed, ramp, vertical):
    """The scenario at these coordinates, run on its own (memoised: one compile, 12 runs)."""
    key = (speed, ramp, vertical)
    if key not in _SINGLE:
        r = sm.scenario(
            params=P.full_system(SEGMENTS),
            wind_m_s=speed,
            vertical_m_s=vertical,
            start_s=START_S,
            ramp_s=ramp,
            duration_s=DURATION_S,
            dt_s=DT_S,
            output_dt_s=OUTPUT_DT_S,
        )
        steady = r["time_s"] >= r["time_s"][-1] - WINDOW_S
        r["steady_main_tension_n"] = np.mean(r["main_tension_n"][steady])
        r["peak_abs_offset_m"] = max(abs(r["summary_max_offset_m"]), abs(r["summary_min_offset_m"]))
        _SINGLE[key] = r
    return _SINGLE[key]


def test_results_nc_cells_are_their_scenarios(written):
    ds = results.open_results(written / "results.nc")
    assert ds["risk_class"].dims == ("speed_m_s", "ramp_s", "vertical_m_s")
    for dim, vals in (("speed_m_s", SPEEDS), ("ramp_s", RAMPS), ("vertical_m_s", VERTICALS)):
        np.testing.assert_array_equal(ds[dim].values, sorted(vals))  # stored ascending
    for i, speed in enumerate(ds["speed_m_s"].values):
        for j, ramp in enumerate(ds["ramp_s"].values):
            for k, vert in enumerate(ds["vertical_m_s"].values):
                r = single(float(speed), float(ramp), float(vert))
                cell = ds.isel(speed_m_s=i, ramp_s=j, vertical_m_s=k)
                where = (speed, ramp, vert)
                for var, ref in (
                    ("peak_main_tension_n", r["summary_max_main_tension_n"]),
                    ("min_knot_height_m", r["summary_min_knot_height_m"]),
                    ("peak_abs_offset_m", r["peak_abs_offset_m"]),
                    ("steady_main_tension_n", r["steady_main_tension_n"]),
                    ("status", r["status"]),
                ):
                    assert float(cell[var]) == pytest.approx(float(ref), rel=1e-10), (var, where)
                for h in ("main_tension_n", "knot_x_downwind_m", "wind_x_m_s", "wind_y_m_s"):
                    np.testing.assert_allclose(cell[f"history_{h}"].values, r[h], rtol=1e-10, atol=1e-9, err_msg=h)
                # the wind that blew in this cell is the one its coordinates name
                assert cell["history_wind_x_m_s"].values[-1] == pytest.approx(speed)
                assert cell["history_wind_y_m_s"].values[-1] == pytest.approx(vert)


def test_flag_variables_are_integers_whose_flag_values_have_their_type(written):
    # CF: flag_values of the variable's own type; the codes are integers, and counts carry no flags
    ds = results.open_results(written / "results.nc")
    flagged = {k for k, v in ds.variables.items() if "flag_values" in v.attrs}
    assert flagged == {"status", "risk_class", "driving_limit", "mechanism", "mode_kind"}
    for k in flagged:
        v = ds[k]
        assert np.issubdtype(v.dtype, np.integer) and v.attrs["flag_values"].dtype == v.dtype, k
        assert len(v.attrs["flag_values"]) == len(v.attrs["flag_meanings"].split()), k
        assert set(np.unique(v.values)) <= set(v.attrs["flag_values"].tolist()), k
    assert "flag_values" not in ds["snap_events"].attrs  # a count, not a code


def test_csv_rows_are_their_scenarios(written):
    ds = results.open_results(written / "results.nc")
    with open(written / "risk_table.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(SPEEDS) * len(RAMPS) * len(VERTICALS)
    seen = set()
    for row in rows:
        key = (float(row["speed_m_s"]), float(row["ramp_s"]), float(row["vertical_m_s"]))
        seen.add(key)
        r = single(*key)
        assert float(row["peak_main_tension_n"]) == pytest.approx(float(r["summary_max_main_tension_n"]), rel=1e-5)
        assert float(row["min_knot_height_m"]) == pytest.approx(float(r["summary_min_knot_height_m"]), rel=1e-5)
        cell = ds.sel(speed_m_s=key[0], ramp_s=key[1], vertical_m_s=key[2])
        assert row["risk_class"] == risk.CLASSES[int(cell["risk_class"])], key
    assert len(seen) == len(rows)  # every scenario once


def test_summary_worst_cases_are_their_scenarios(written):
    ds = results.open_results(written / "results.nc")
    text = (written / "summary.md").read_text()
    table = text.split("## Worst cases")[1].split("## Safe envelope")[0]
    rows = [line for line in table.splitlines() if line.startswith("| speed_m_s=")]
    assert rows, table
    util = []
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        coords = dict(re.findall(r"(\w+)=(-?[\d.]+)", cells[0]))
        key = (float(coords["speed_m_s"]), float(coords["ramp_s"]), float(coords["vertical_m_s"]))
        r = single(*key)
        assert float(cells[4]) == pytest.approx(float(r["summary_max_main_tension_n"]), abs=0.5), key
        assert float(cells[7]) == pytest.approx(float(r["summary_min_knot_height_m"]), abs=0.05), key
        util.append(np.inf if cells[3] == "-" else float(cells[3]))
    assert util == sorted(util, reverse=True)  # largest utilisation first
    # ... and the first row is the grid's worst scenario
    assert util[0] == pytest.approx(float(np.max(risk.severity(ds.stack(s=ds["risk_class"].dims)))), abs=0.005)


def test_plots_are_laid_out_readably_and_show_the_worst_scenario(written, tmp_path, monkeypatch):
    # every figure of the sweep report (maps, histories, cable shapes) through tests/layout.py
    from layout import assert_legends_off_panels, capture, check_all

    from balloonjax.io import config, report

    figures = capture(monkeypatch)
    cfg = config.load(written / "sweep.toml")
    ds = results.open_results(written / "results.nc")
    report.write_sweep(cfg, ds, tmp_path)
    assert {"histories.png", "cable_profiles.png"} <= set(figures) and any(k.startswith("map_") for k in figures)
    check_all(figures)
    for name in ("histories.png", "cable_profiles.png"):
        assert figures[name].legends, name
        assert_legends_off_panels(figures[name], name)
    labels = [t.get_text() for t in figures["histories.png"].legends[0].get_texts()]
    flat = ds.stack(s=ds["risk_class"].dims)
    worst = int(np.argmax(risk.severity(flat)))
    where = ", ".join(f"{d}={float(flat[d].values[worst]):g}" for d in ds["risk_class"].dims)
    assert any(where in t for t in labels), (where, labels)
    assert any("vertical" in a.get_ylabel() or "Vy" in a.get_ylabel() for a in figures["histories.png"].axes)
    risk_map = (
        figures["map_risk.png"] if "map_risk.png" in figures else next(f for k, f in figures.items() if "map_risk" in k)
    )
    assert "[m/s]" in risk_map.axes[0].get_xlabel()  # a label with its unit, not speed_m_s
