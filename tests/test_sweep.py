"""Sweep engine: vmapped grid == single runs, chunking invariance, metrics vs full histories,
labels, axes over any parameter path (design variants == single runs)."""

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np
import pytest

from balloonjax import api
from balloonjax.io import config
from balloonjax.model import params as P
from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm
from balloonjax.studies import sweep

ROOT = Path(__file__).resolve().parents[1]

TOML = {
    "system": {"preset": "full", "segments": 5},
    "integration": {"dt_s": 0.01, "duration_s": 40.0, "output_dt_s": 0.5},
    "wind": {"speed_m_s": [4.0, 12.0, 20.0], "ramp_s": [2.0, 10.0], "vertical_m_s": [-2.0, 3.0], "start_s": 5.0},
    "risk": {"breaking_load_n": 60000.0, "max_offset_m": 60.0, "min_clearance_m": 900.0},
}


@pytest.fixture(scope="module")
def file_cfg():
    return config.parse(TOML, "test.toml")


@pytest.fixture(scope="module")
def cfg(file_cfg):
    return file_cfg.sweep


@pytest.fixture(scope="module")
def flat(cfg):
    return sweep.compute(cfg, chunk=5)  # 12 scenarios: chunks of 5, 5, 2 (padded)


def test_grid_is_deterministic_cartesian_product(cfg):
    g = sweep.grid(cfg)
    assert g.shape == (12, 3)
    np.testing.assert_array_equal(g[0], [4.0, 2.0, -2.0])
    np.testing.assert_array_equal(g[1], [4.0, 2.0, 3.0])  # last axis fastest (C order)
    np.testing.assert_array_equal(g[-1], [20.0, 10.0, 3.0])
    np.testing.assert_array_equal(sweep.grid(config.parse(TOML, "again.toml").sweep), g)


def test_vmapped_sweep_equals_single_runs(cfg, flat):
    y0 = equilibrium.polished_windless_state(cfg.params)
    one = jax.jit(lambda *v: sweep.scenario_metrics(cfg, y0, v)[0])
    for i in (0, 6, 11):
        ref = one(*sweep.grid(cfg)[i])
        for k, v in ref.items():
            np.testing.assert_allclose(flat[f"m_{k}"][i], v, rtol=1e-10, atol=1e-10, err_msg=k)


def test_chunking_changes_nothing(cfg, flat):
    other = sweep.compute(cfg, chunk=12)
    for k in flat:
        np.testing.assert_allclose(other[k], flat[k], rtol=1e-10, atol=1e-9, err_msg=k)


def test_splitting_over_devices_changes_nothing(cfg, flat):
    # conftest gives the tests 2 CPU devices: `flat` ran sharded (chunks of 5 padded to 6), this on
    # one; the two programs are compiled for different batch sizes, so agreement is to round-off
    assert len(jax.local_devices()) == 2
    one = sweep.compute(cfg, chunk=5, devices=1)
    for k in flat:
        np.testing.assert_allclose(one[k], flat[k], rtol=1e-10, atol=1e-9, err_msg=k)


def test_metrics_match_a_full_resolution_history(cfg, flat):
    # peak = max over every step's state; steady = mean over the window of the decimated output
    i = 10  # 20 m/s, 10 s ramp, -2 m/s
    p = sweep.scenario_params(cfg, sweep.grid(cfg)[i])
    full = sm.run(p, dataclasses.replace(cfg.sim, output_dt_s=cfg.sim.dt_s))
    assert flat["m_peak_main_tension_n"][i] == pytest.approx(np.max(full["main_tension_n"]), rel=1e-12)
    assert flat["m_peak_anchor_tension_n"][i] == pytest.approx(np.max(full["anchor_tension_n"]), rel=1e-12)
    assert flat["m_max_offset_m"][i] == pytest.approx(np.max(full["knot_x_downwind_m"]), rel=1e-9)
    assert flat["m_min_knot_height_m"][i] == pytest.approx(np.min(full["knot_y_m"]), rel=1e-12)
    theta0 = full["pitch_deg"][0]
    assert flat["m_max_pitch_excursion_deg"][i] == pytest.approx(np.max(np.abs(full["pitch_deg"] - theta0)), rel=1e-10)
    t = full["time_s"]
    dec = slice(None, None, cfg.sim.save_every)
    td, tens = t[dec], full["main_tension_n"][dec]
    window = td >= td[-1] - cfg.metrics.steady_window_s
    steady = np.mean(tens[window])
    assert flat["m_steady_main_tension_n"][i] == pytest.approx(steady, rel=1e-12)
    outside = np.abs(tens - steady) > cfg.metrics.settle_band * steady
    assert flat["m_settling_time_s"][i] == pytest.approx(td[outside][-1] if outside.any() else 0.0)
    assert flat["m_status"][i] == 0 and np.isinf(flat["m_first_bad_time_s"][i])


def test_dataset_labels(cfg, flat):
    ds = sweep.to_dataset(cfg, flat, {"sweep_file": "test.toml"})
    assert ds["peak_main_tension_n"].dims == ("speed_m_s", "ramp_s", "vertical_m_s")
    assert ds["peak_main_tension_n"].attrs["units"] == "N"
    assert ds["peak_rate_deg_s"].attrs["units"] == "deg/s"
    assert ds["history_rate_deg_s"].attrs["units"] == "deg/s" and ds["history_pitch_deg"].attrs["units"] == "deg"
    assert ds["speed_m_s"].attrs == {"units": "m/s", "parameter_path": "wind.speed_m_s"}
    assert ds["status"].attrs["flag_meanings"] == "ok nan diverged inaccurate"
    assert ds.attrs["config_hash"] == cfg.config_hash() and ds.attrs["sweep_file"] == "test.toml"
    assert json.loads(ds.attrs["versions"])["jax"] == jax.__version__


def test_ramp_rate_axis_sets_the_ramp_duration(cfg):
    t = {**TOML, "wind": {"speed_m_s": [10.0], "ramp_rate_m_s2": [0.5, 2.0], "vertical_m_s": [0.0, 7.5]}}
    spec = config.parse(t, "rate.toml").sweep
    assert [a.dim for a in spec.axes] == ["speed_m_s", "ramp_rate_m_s2", "vertical_m_s"]
    # amplitude |(10, 0)| = 10 m/s at 0.5 m/s^2: 20 s; |(10, 7.5)| = 12.5 m/s at 2 m/s^2: 6.25 s
    assert float(sweep.scenario_params(spec, (10.0, 0.5, 0.0)).wind.ramp_s) == pytest.approx(20.0)
    assert float(sweep.scenario_params(spec, (10.0, 2.0, 7.5)).wind.ramp_s) == pytest.approx(6.25)


DESIGN = {
    "system": {"preset": "full", "segments": 4},
    "integration": {"dt_s": 0.01, "duration_s": 20.0, "output_dt_s": 0.5},
    "wind": {"start_s": 2.0, "ramp_s": 5.0, "vertical_m_s": -1.0},
    "axes": {"balloon.ref_area_m2": [120.0, 250.0], "cable.length_m": [800.0, 998.0], "wind.speed_m_s": [6.0, 12.0]},
}


@pytest.mark.slow  # about a minute; test_cli's design sweep covers the command in the default suite
def test_design_axes_equal_single_runs_with_those_parameters():
    # design variants change the windless start state too: each scenario starts from its own
    spec = config.parse(DESIGN, "design.toml").sweep
    assert spec.dims == ("balloon_ref_area_m2", "cable_length_m", "speed_m_s") and not spec.shares_start_state
    ds = sweep.to_dataset(spec, sweep.compute(spec, chunk=3))
    assert ds["balloon_ref_area_m2"].attrs["parameter_path"] == "balloon.ref_area_m2"
    base = spec.params
    for area, length, speed in ((120.0, 800.0, 12.0), (250.0, 998.0, 6.0)):
        p = P.replace_paths(base, {"balloon.ref_area_m2": area, "cable.length_m": length, "wind.speed_m_s": speed})
        _, s, _ = sm.simulate(p, spec.sim)
        got = ds.sel(balloon_ref_area_m2=area, cable_length_m=length, speed_m_s=speed)
        assert float(got["peak_main_tension_n"]) == pytest.approx(float(s.max_main_tension_n), rel=1e-10)
        assert float(got["min_knot_height_m"]) == pytest.approx(float(s.min_knot_height_m), rel=1e-10)
    # the variants differ as the physics says: a larger area S means a larger axial force C_d q S
    # (downwind at trim) and a larger downforce C_l q S (C_l < 0 at trim, docs/model.md §3, §14), so
    # the knot is blown farther downwind (+13 % here: the cable drag carries most of the offset); a
    # shorter cable flies lower
    x = ds["steady_offset_m"].sel(speed_m_s=12.0)
    assert np.all(x.sel(balloon_ref_area_m2=250.0).values > 1.05 * x.sel(balloon_ref_area_m2=120.0).values)
    h = ds["steady_knot_height_m"].sel(balloon_ref_area_m2=120.0, speed_m_s=6.0)
    assert float(h.sel(cable_length_m=800.0)) < float(h.sel(cable_length_m=998.0)) - 150.0


def test_design_area_preset_runs_on_its_two_dims():
    cfg = api.load(ROOT / "sweeps" / "design_area.toml")
    assert [a.path for a in cfg.sweep.axes] == ["balloon.ref_area_m2", "wind.speed_m_s"]
    assert cfg.sweep.dims == ("balloon_ref_area_m2", "speed_m_s")


def test_long_runs_get_chunks_wide_enough_to_vectorise():
    """A chunk of 5 s would hold 18 of sweeps/turbulence.toml's 600 s scenarios per device, a batch that
    costs 1.4x more per scenario-step than 64: the chunk is widened to 64 per device, as far as a chunk
    of MAX_CHUNK_S allows, never past the memory budget or the grid."""
    spec = api.load(ROOT / "sweeps" / "turbulence.toml").sweep
    per_s = sweep.estimate(spec, 1, 1)[1] / spec.n_scenarios
    assert sweep.TARGET_CHUNK_S / per_s < sweep.EFFICIENT_PER_DEVICE  # the time target alone: narrow
    assert sweep.chunk_size(spec, 2) == 2 * sweep.EFFICIENT_PER_DEVICE
    longer = dataclasses.replace(spec, sim=dataclasses.replace(spec.sim, duration_s=6000.0))  # 64 would take > 30 s
    per_s = sweep.estimate(longer, 1, 1)[1] / longer.n_scenarios
    assert sweep.chunk_size(longer, 2) == 2 * int(sweep.MAX_CHUNK_S / per_s) < 2 * sweep.EFFICIENT_PER_DEVICE
    tight = dataclasses.replace(spec, memory_budget_mb=100 * sweep.bytes_per_scenario(spec) / 2**20)
    assert sweep.chunk_size(tight, 2) == 100


def test_estimate_before_compiling(cfg):
    # memory per chunk grows linearly with the chunk; time with scenarios x steps x segments
    m1, t1 = sweep.estimate(cfg, 1)
    m4, t4 = sweep.estimate(cfg, 4)
    assert m4 == pytest.approx(4 * m1) and t4 == t1 > 0
    assert sweep.chunk_size(cfg) <= min(cfg.n_scenarios, sweep.MAX_AUTO_CHUNK)
    turbulent = dataclasses.replace(
        cfg, params=cfg.params.replace(wind=cfg.params.wind.replace(turbulence="dryden", turbulence_intensity=0.1))
    )
    assert sweep.estimate(turbulent, 1)[1] == pytest.approx(sweep.TURBULENCE_COST_FACTOR * t1)
    assert sweep.estimate(turbulent, 1)[0] > m1  # the field counts in the chunk's memory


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
