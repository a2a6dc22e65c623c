"""Sweep engine: vmapped grid == single runs, chunking invariance, metrics vs full histories,
risk classes, outputs on disk, the CLI."""

import json
import subprocess
import sys

import jax
import numpy as np
import pytest
import xarray as xr

import balloonjax as bj
from balloonjax.io import config
from balloonjax.solve import equilibrium
from balloonjax.studies import risk, sweep
from balloonjax.solve import simulate as sm

TOML = {
    "system": {"preset": "full", "segments": 5},
    "integration": {"dt_s": 0.01, "duration_s": 40.0, "output_dt_s": 0.5},
    "wind": {"speed_m_s": [4.0, 12.0, 20.0], "ramp_s": [2.0, 10.0], "vertical_m_s": [-2.0, 3.0], "start_s": 5.0},
    "risk": {"breaking_load_n": 60000.0, "max_offset_m": 60.0, "min_clearance_m": 900.0},
}


@pytest.fixture(scope="module")
def cfg():
    return config.parse(TOML, "test.toml")


@pytest.fixture(scope="module")
def flat(cfg):
    return sweep.compute(cfg, progress=False, chunk=5)  # 12 scenarios: chunks of 5, 5, 2 (padded)


def test_grid_is_deterministic_cartesian_product(cfg):
    g = sweep.grid(cfg)
    assert g.shape == (12, 3)
    np.testing.assert_array_equal(g[0], [4.0, 2.0, -2.0])
    np.testing.assert_array_equal(g[1], [4.0, 2.0, 3.0])  # last axis fastest (C order)
    np.testing.assert_array_equal(g[-1], [20.0, 10.0, 3.0])
    np.testing.assert_array_equal(sweep.grid(config.parse(TOML, "again.toml")), g)


def test_vmapped_sweep_equals_single_runs(cfg, flat):
    y0 = equilibrium.polished_windless_state(cfg.params)
    one = jax.jit(lambda a, b, c: sweep.scenario_metrics(cfg, y0, a, b, c)[0])
    for i in (0, 6, 11):
        speed, ramp, vert = sweep.grid(cfg)[i]
        ref = one(speed, ramp, vert)
        for k, v in ref.items():
            np.testing.assert_allclose(flat[f"m_{k}"][i], v, rtol=1e-10, atol=1e-10, err_msg=k)


def test_chunking_changes_nothing(cfg, flat):
    other = sweep.compute(cfg, progress=False, chunk=12)
    for k in flat:
        np.testing.assert_allclose(other[k], flat[k], rtol=1e-10, atol=1e-9, err_msg=k)


def test_splitting_over_devices_changes_nothing(cfg, flat):
    # conftest gives the tests 2 CPU devices: `flat` ran sharded (chunks of 5 padded to 6), this on
    # one; the two programs are compiled for different batch sizes, so agreement is to round-off
    assert len(jax.local_devices()) == 2
    one = sweep.compute(cfg, progress=False, chunk=5, devices=1)
    for k in flat:
        np.testing.assert_allclose(one[k], flat[k], rtol=1e-10, atol=1e-9, err_msg=k)


def test_metrics_match_a_full_resolution_history(cfg, flat):
    # peak = max over every step's state; steady = mean over the window of the decimated output
    i = 10  # 20 m/s, 10 s ramp, -2 m/s
    speed, ramp, vert = sweep.grid(cfg)[i]
    p = sweep.scenario_params(cfg, speed, ramp, vert)
    full = sm.run(p, sm.SimConfig(dt_s=cfg.dt_s, duration_s=cfg.duration_s, output_dt_s=cfg.dt_s))
    assert flat["m_peak_main_tension_n"][i] == pytest.approx(np.max(full["main_tension_n"]), rel=1e-12)
    assert flat["m_peak_anchor_tension_n"][i] == pytest.approx(np.max(full["anchor_tension_n"]), rel=1e-12)
    assert flat["m_max_offset_m"][i] == pytest.approx(np.max(full["knot_x_downwind_m"]), rel=1e-9)
    assert flat["m_min_knot_height_m"][i] == pytest.approx(np.min(full["knot_y_m"]), rel=1e-12)
    theta0 = full["pitch_rad"][0]
    assert flat["m_max_pitch_excursion_deg"][i] == pytest.approx(
        np.rad2deg(np.max(np.abs(full["pitch_rad"] - theta0))), rel=1e-10
    )
    t = full["time_s"]
    dec = slice(None, None, round(cfg.output_dt_s / cfg.dt_s))
    td, tens = t[dec], full["main_tension_n"][dec]
    window = td >= td[-1] - cfg.steady_window_s
    steady = np.mean(tens[window])
    assert flat["m_steady_main_tension_n"][i] == pytest.approx(steady, rel=1e-12)
    outside = np.abs(tens - steady) > cfg.settle_band * steady
    assert flat["m_settling_time_s"][i] == pytest.approx(td[outside][-1] if outside.any() else 0.0)
    assert flat["m_status"][i] == 0 and np.isinf(flat["m_first_bad_time_s"][i])


def test_run_sweep_dataset_labels_and_risk(cfg, flat):
    ds = risk.classify(sweep.to_dataset(cfg, flat), cfg.risk)
    assert ds["peak_main_tension_n"].dims == ("speed_m_s", "ramp_s", "vertical_m_s")
    assert ds["peak_main_tension_n"].attrs["units"] == "N"
    assert ds.attrs["config_hash"] == cfg.config_hash()
    assert json.loads(ds.attrs["versions"])["jax"] == jax.__version__
    # classification is consistent with the thresholds
    u = risk.utilisation(ds, cfg.risk)
    worst = np.maximum.reduce([u[k].values for k in risk.LIMITS])
    cls = ds["risk_class"].values
    assert np.all((cls == 2) == ((worst >= 1) | (ds["ground_contact"].values > 0)))
    assert np.all((cls == 0) == (worst < cfg.risk.caution_fraction))
    # the strongest wind is beyond the 60 m offset limit
    assert ds["risk_class"].sel(speed_m_s=20.0).values.min() == 2


def test_unknown_is_never_safe(cfg, flat):
    ds = risk.classify(sweep.to_dataset(cfg, flat), cfg.risk).copy(deep=True)  # the fixture stays as run
    ds["status"][0, 0, 0] = 1  # pretend a NaN run
    out = risk.classify(ds, cfg.risk)
    assert out["risk_class"].values[0, 0, 0] == 3


def test_ramp_rate_axis(cfg):
    t = {**TOML, "wind": {"speed_m_s": [10.0], "ramp_rate_m_s2": [0.5, 2.0], "start_s": 5.0}}
    c = config.parse(t, "rate.toml")
    assert [a.name for a in c.axes] == ["speed_m_s", "ramp_rate_m_s2", "vertical_m_s"]
    assert float(sweep.ramp_seconds(c, 10.0, 0.5, 0.0)) == pytest.approx(20.0)


def test_cli_sweep_writes_every_output(tmp_path):
    toml = tmp_path / "mini.toml"
    toml.write_text("""
[system]
preset = "full"
segments = 4
[integration]
dt_s = 0.01
duration_s = 20.0
output_dt_s = 0.5
[wind]
speed_m_s = [5.0, 15.0]
vertical_m_s = [0.0, -4.0]
start_s = 2.0
ramp_s = 5.0
""")
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "balloonjax.cli", "sweep", str(toml), "--out", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    for name in (
        "results.nc",
        "risk_table.csv",
        "summary.md",
        "sweep.toml",
        "map_risk.png",
        "map_peak_main_tension_n.png",
        "histories.png",
        "cable_profiles.png",
    ):
        assert (out / name).stat().st_size > 0, name
    ds = xr.open_dataset(out / "results.nc", engine="scipy")
    assert ds.sizes["speed_m_s"] == 2 and "sweep_toml" in ds.attrs
    rows = (out / "risk_table.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and rows[0].startswith("speed_m_s,ramp_s,vertical_m_s,status,risk_class")
    assert "Safe envelope" in (out / "summary.md").read_text()


def test_simulate_cli_writes_csv_and_png(tmp_path):
    out = tmp_path / "sim"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "balloonjax.cli",
            "simulate",
            "--system",
            "full",
            "--wind",
            "8",
            "--updraft",
            "2",
            "--duration",
            "20",
            "--segments",
            "4",
            "--dt",
            "0.01",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    lines = (out / "history.csv").read_text().splitlines()
    assert lines[0].split(",")[:7] == [
        "time_s",
        "main_tension_N",
        "anchor_tension_N",
        "pitch_deg",
        "pitch_rate_deg_s",
        "main_node_x_downwind_m",
        "main_node_y_m",
    ]
    assert len(lines) == 1 + 201
    assert (out / "history.png").stat().st_size > 10_000
    api = sm.scenario("full", wind_m_s=8, vertical_m_s=2, duration_s=20, n_segments=4, dt_s=0.01)
    last = [float(x) for x in lines[-1].split(",")]
    assert last[1] == pytest.approx(api["main_tension_n"][-1], rel=1e-9)
    assert isinstance(bj.full_system(4), bj.Params)


def test_estimate_before_compiling(cfg):
    # memory per chunk grows linearly with the chunk; time with scenarios x steps x segments
    m1, t1 = sweep.estimate(cfg, 1)
    m4, t4 = sweep.estimate(cfg, 4)
    assert m4 == pytest.approx(4 * m1) and t4 == t1 > 0
    assert sweep.chunk_size(cfg) <= min(cfg.n_scenarios, sweep.MAX_AUTO_CHUNK)


def test_cache_blocks_change_nothing(cfg, flat):
    # the sweep vmaps at most devices.BLOCK_PER_DEVICE scenarios at once per device; blocks of 2
    # (3 per device: one padded block) give the same metrics as the plain vmap of each chunk
    from balloonjax.solve import devices

    devs = devices.batch_devices()
    run = sweep.batched_runner(cfg, devs, block=2)
    g = sweep.grid(cfg)[:6]
    got, _, _ = run(*devices.shard_batch([g[:, k] for k in range(3)], devs))
    for k, v in got.items():
        np.testing.assert_allclose(np.asarray(v), flat[f"m_{k}"][:6], rtol=1e-10, atol=1e-9, err_msg=k)
