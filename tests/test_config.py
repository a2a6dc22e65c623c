"""Sweep-file validation: every malformed input gives one line naming the file, the key, the value
and what is allowed; property tests of the loader (hypothesis)."""

import copy
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from balloonjax import api
from balloonjax.io import config
from balloonjax.studies import sweep

BASE = {
    "system": {"preset": "full", "segments": 10},
    "integration": {"dt_s": 5e-3, "duration_s": 120.0, "output_dt_s": 0.5},
    "wind": {"speed_m_s": [2.0, 10.0], "ramp_s": 10.0, "vertical_m_s": [0.0], "start_s": 10.0},
    "risk": {"breaking_load_n": 60000.0},
    "output": {"dir": "runs/x"},
}


def dump_toml(d: dict) -> str:
    """Minimal TOML writer for the sweep schema (tables of scalars, lists, inline tables)."""

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v) if not (isinstance(v, float) and math.isinf(v)) else ("inf" if v > 0 else "-inf")
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        raise TypeError(v)

    out = []
    for sec, table in d.items():
        out.append(f"[{sec}]")
        subs = {k: v for k, v in table.items() if isinstance(v, dict) and sec == "system"}
        for k, v in table.items():
            if k not in subs:
                out.append(f"{k} = {val(v)}")
        for k, v in subs.items():
            out.append(f"[{sec}.{k}]")
            out += [f"{kk} = {val(vv)}" for kk, vv in v.items()]
    return "\n".join(out) + "\n"


def mutate(path, value):
    d = copy.deepcopy(BASE)
    *head, last = path
    if path[0] == "axes":  # an [axes] grid: [wind] then holds fixed values only
        d["wind"] = {"ramp_s": 10.0, "start_s": 10.0}
        d["axes"] = {"wind.speed_m_s": [2.0, 10.0]}
    t = d
    for k in head:
        t = t.setdefault(k, {})
    if value is DELETE:
        t.pop(last, None)
    else:
        t[last] = value
    return d


DELETE = object()

CASES = [
    # (mutation path, value, substrings the message must contain)
    (("system", "preset"), "fulll", ["system.preset", "did you mean 'full'"]),
    (("system", "preset"), DELETE, ["system.preset", "missing"]),
    (("system", "segments"), 0, ["system.segments", ">= 1"]),
    (("system", "segments"), 2.5, ["system.segments", "integer"]),
    (("system", "segmnets"), 10, ["system.segmnets", "did you mean 'segments'"]),
    (("system", "balloon"), {"mass_kg": -1.0}, ["mass_kg", "> 0"]),
    (("system", "balloon"), {"rho_gas_kg_m3": 1.5}, ["rho_gas_kg_m3", "gas heavier than air"]),
    (("system", "balloon"), {"mass_kg": 5000.0}, ["net lift", "cannot"]),
    (("system", "balloon"), {"volume": 10.0}, ["system.balloon.volume", "did you mean 'volume_m3'"]),
    (("system", "cable"), {"length_m": -3.0}, ["length_m", "> 0"]),
    (("system", "cable"), {"diameter_m": "thick"}, ["system.cable.diameter_m", "number"]),
    (("system", "options"), {"rotation_switching": 1}, ["rotation_switching", "true or false"]),
    (("system", "knot_height_m"), -10.0, ["knot_height_m", "> 0"]),
    (("integration", "dt_s"), -1e-3, ["integration.dt_s", "> 0"]),
    (("integration", "dt_s"), 0.05, ["integration.dt_s", "stability limit"]),
    (("integration", "dt_s"), "fast", ["integration.dt_s", "number"]),
    (("integration", "duration_s"), -5.0, ["integration.duration_s", "> 0"]),
    (("integration", "duration_s"), float("inf"), ["integration.duration_s", "finite"]),
    (("integration", "output_dt_s"), 1e-4, ["integration.output_dt_s", ">= dt_s"]),
    (("integration", "unroll"), 0, ["integration.unroll", ">= 1"]),
    (("integration", "method"), "rk45", ["integration.method", "must be one of rk4, trbdf2", "did you mean 'rk4'"]),
    (("wind", "speed_m_s"), [], ["wind.speed_m_s", "empty axis"]),
    (("wind", "speed_m_s"), DELETE, ["wind.speed_m_s", "missing"]),
    (("wind", "speed_m_s"), [-2.0], ["wind.speed_m_s[0]", ">= 0"]),
    (("wind", "speed_m_s"), [1.0, 1.0], ["wind.speed_m_s", "distinct"]),
    (("wind", "speed_m_s"), {"start": 0.0, "stop": 5.0}, ["wind.speed_m_s.num", "missing"]),
    (("wind", "speed_m_s"), {"start": 0.0, "stop": 5.0, "num": 0}, ["wind.speed_m_s.num", ">= 1"]),
    (("wind", "speed_m_s"), {"start": 0, "stop": 5, "num": 3, "step": 1}, ["wind.speed_m_s.step", "unknown"]),
    (("wind", "speed_m_s"), "strong", ["wind.speed_m_s", "list of numbers"]),
    (("wind", "ramp_s"), [0.0], ["wind.ramp_s[0]", "> 0"]),
    (("wind", "ramp_rate_m_s2"), [1.0], ["wind.ramp_rate_m_s2", "not both"]),
    (("wind", "start_s"), 500.0, ["wind.start_s", "duration_s"]),
    (("wind", "vertical_m_s"), [True], ["wind.vertical_m_s[0]", "number"]),
    (("wind", "speed_m_s"), {"start": 0, "stop": 5, "num": 2_000_000}, ["num", "<= 1000000"]),
    (("metrics", "steady_window_s"), 1e4, ["metrics.steady_window_s", "<="]),
    (("metrics", "settle_band"), 2.0, ["metrics.settle_band", "<= 1"]),
    (("risk", "safety_factor"), 0.5, ["risk.safety_factor", ">= 1"]),
    (("risk", "breaking_load"), 1.0, ["risk.breaking_load", "did you mean 'breaking_load_n'"]),
    (("risk", "caution_fraction"), 1.5, ["risk.caution_fraction", "<= 1"]),
    (("risk", "min_clearance_m"), 1000.0, ["risk.min_clearance_m", "below the windless knot height 1000.0 m"]),
    (("risk", "min_tension_n"), 2e4, ["risk.min_tension_n", "below the windless anchor tension 13885 N"]),
    (("risk", "min_tension_n"), -1.0, ["risk.min_tension_n", ">= 0"]),
    (("risk", "slack_limit"), "yes", ["risk.slack_limit", "true or false"]),
    (("risk", "seed_quantile"), 0.0, ["risk.seed_quantile", "> 0"]),
    (("metrics", "snap_factor"), 0.0, ["metrics.snap_factor", "> 0"]),
    (("metrics", "snap_window_s"), "2 s", ["metrics.snap_window_s", "number"]),
    (("metrics", "snap_window_s"), 0.001, ["metrics.snap_window_s", ">= 2 dt_s"]),
    (("wind", "shear"), "logarithmic", ["wind.shear", "power, log"]),
    (("wind",), {**BASE["wind"], "shear": "log", "roughness_m": 0.0}, ["wind.roughness_m", "> 0"]),
    # an option without the switch that uses it, a value no boundary layer has, a gust past the run's end
    (("wind", "roughness_m"), 0.1, ["wind.roughness_m", "log law's", 'shear = "log"']),
    (("wind", "shear_exponent"), 3.0, ["wind.shear_exponent", "<= 1"]),
    (
        ("wind",),
        {**BASE["wind"], "speed_m_s": [0.0, 5.0], "kind": "turbulence", "turbulence": {"intensity": 0.1, "seeds": 3}},
        ["wind.speed_m_s = 0.0", "turbulence needs a mean wind >= 0.5 m/s", "every seed"],
    ),
    (("wind",), {**BASE["wind"], "kind": "1-cosine", "gust": {"start_s": 115.0}}, ["wind.gust.duration_s", "125.5 s"]),
    (("integration", "output_dt_s"), 0.0137, ["integration.output_dt_s", "whole multiple of the RK4 step"]),
    (("output", "dir"), "", ["output.dir", "non-empty"]),
    (
        ("output", "history_scenarios"),
        [[1.0, 2.0]],
        ["output.history_scenarios[0]", "[speed_m_s, ramp_s, vertical_m_s]"],
    ),
    # [axes]: any parameter path, checked against the parameters
    (
        ("axes", "balloon.ref_area"),
        [1.0],
        ["axes.'balloon.ref_area'", "did you mean 'ref_area_m2'", "balloon.volume_m3"],
    ),
    (("axes", "ballon.ref_area_m2"), [1.0], ["axes.'ballon.ref_area_m2'", "did you mean 'balloon'"]),
    (("axes", "cable.n_segments"), [5, 10], ["cable.n_segments", "static"]),
    (("axes", "aero.cl"), [0.1], ["aero.cl", "aero.cl[k]"]),
    (("axes", "aero.cl[9]"), [0.1], ["aero.cl[9]", "out of range"]),
    (("axes", "refarea"), [1.0], ["axes.'refarea'", "section.field"]),
    (("axes", "balloon.ref_area_m2"), [100.0, -5.0], ["axes.'balloon.ref_area_m2'[1]", "ref_area_m2", "> 0"]),
    (("axes", "balloon.mass_kg"), [5000.0], ["axes = 'balloon.mass_kg = 5000'", "net lift"]),
    (("axes", "cable.length_m"), [20.0], ["axes = 'cable.length_m = 20'", "RK4 stability limit"]),
    (("axes", "wind.ramp_rate_m_s2"), [1.0], ["wind.ramp_rate_m_s2", "not both"]),
    (("axes", "balloon.mass_kg"), [600.0, 2100.0], ["axes = 'balloon.mass_kg = 2100'", "cannot hold"]),
    (("axes", "wind.start_s"), [5.0, 500.0], ["axes.'wind.start_s'[1]", "steady_window_s"]),
    (("system", "cable"), {"mass_per_length_kg_m": 20.0}, ["system", "cannot hold", "cable"]),
    (("system", "cable"), {"retardation_time_s": -1e-3}, ["CableParams.retardation_time_s", ">= 0"]),
    (("system", "cable"), {"damping_ratio": 0.1}, ["system.cable.damping_ratio", "high_mode_damping_ratio"]),
    # a Kelvin-Voigt damping that makes the top axial mode stiff: the step check names it as the cause
    (("system", "cable"), {"retardation_time_s": 0.05}, ["integration.dt_s", "retardation_time_s = 0.05 s"]),
    (("run", "chunk_size"), -3, ["run.chunk_size", ">= 1"]),
    (("stability",), {"zeta_min": -0.1}, ["stability.zeta_min", ">= 0"]),
    (("stability",), {"params": ["rate_factr"]}, ["stability.params[0]", "did you mean 'rate_factor'"]),
    (("stability",), {"modes": 0}, ["stability.modes", ">= 1"]),
    (("stability",), {"tornado_speeds_m_s": [7.0]}, ["stability.tornado_speeds_m_s[0]", "one of wind.speed_m_s"]),
    (("stability",), {"zeta": 0.1}, ["stability.zeta", "did you mean 'zeta_min'"]),
    (("wnd",), {}, ["wnd", "did you mean 'wind'"]),
]


@pytest.mark.parametrize("path, value, expect", CASES, ids=[".".join(c[0]) for c in CASES])
def test_malformed_config_one_line_message(path, value, expect):
    with pytest.raises(config.ConfigError) as e:
        config.parse(mutate(path, value), "bad.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("bad.toml: ")
    for s in expect:
        assert s in msg, (s, msg)


def test_toml_syntax_and_missing_file(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[system\npreset = 'full'\n")
    with pytest.raises(config.ConfigError, match=r"broken.toml: TOML syntax error"):
        config.load(f)
    with pytest.raises(config.ConfigError, match="file not found"):
        config.load(tmp_path / "nope.toml")


@pytest.mark.parametrize(
    "args, expect",
    [
        (["sweep", "MISSING.toml"], "MISSING.toml: file not found"),
        (["simulate", "--wind", "abc", "--out", "x"], "--wind = 'abc': must be a number"),
        (["simulate", "--segments", "0", "--out", "x"], "--segments = '0': must be an integer >= 1"),
        (["simulate", "--out", "/proc/forbidden/dir"], "not writable"),
        (["simulate", "--dt", "0.05", "--out", "{tmp}"], "stability limit"),
    ],
)
def test_cli_errors_are_one_line_without_traceback(tmp_path, args, expect):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    r = subprocess.run(
        [sys.executable, "-m", "balloonjax.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    assert r.returncode == 2
    err = r.stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1 and expect in err, err


def test_cli_unwritable_sweep_output(tmp_path):
    f = tmp_path / "ok.toml"
    f.write_text(dump_toml(BASE))
    r = subprocess.run(
        [sys.executable, "-m", "balloonjax.cli", "sweep", str(f), "--out", "/proc/no/such"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "not writable" in r.stderr and "Traceback" not in r.stderr


# ---- property tests ---------------------------------------------------------------------------

axis = st.one_of(
    st.lists(st.floats(0.0, 30.0, allow_nan=False), min_size=1, max_size=4, unique=True),
    st.builds(
        lambda a, b, n: {"start": a, "stop": a + b, "num": n},
        st.floats(0.0, 10.0),
        st.floats(0.5, 10.0),
        st.integers(1, 5),
    ),
)
valid = st.fixed_dictionaries(
    {
        # three cable sizes: each new one compiles the windless solve once (~0.5 s)
        "system": st.fixed_dictionaries({"preset": st.just("full"), "segments": st.sampled_from([4, 10, 20])}),
        "integration": st.fixed_dictionaries(
            {
                "dt_s": st.sampled_from([1e-4, 2e-4, 5e-4, 1e-3, 2e-3]),
                "duration_s": st.floats(60.0, 900.0),
                "output_dt_s": st.sampled_from([0.1, 0.2, 0.5, 1.0, 2.0, 5.0]),  # whole multiples of every dt
            }
        ),
        "wind": st.fixed_dictionaries(
            {
                "speed_m_s": axis,
                "ramp_s": st.floats(0.5, 60.0),
                "vertical_m_s": st.lists(st.floats(-8, 8), min_size=1, max_size=3, unique=True),
                "start_s": st.floats(0.0, 30.0),
            }
        ),
        "risk": st.fixed_dictionaries({"max_offset_m": st.floats(1.0, 1000.0), "safety_factor": st.floats(1.0, 5.0)}),
    }
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid)
def test_valid_configs_round_trip_through_toml(d):
    a = config.parse(d, "gen.toml")
    text = dump_toml(d)
    b = config.parse(tomllib.loads(text), "gen.toml")
    assert a.sweep.config_hash() == b.sweep.config_hash()
    assert a.sweep.axes == b.sweep.axes and a.risk == b.risk and a.sweep.n_scenarios == b.sweep.n_scenarios


junk = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True),
    st.text(max_size=5),
    st.lists(st.floats(allow_nan=True), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)
paths = st.sampled_from(
    [
        ("system", "preset"),
        ("system", "segments"),
        ("integration", "dt_s"),
        ("integration", "duration_s"),
        ("integration", "output_dt_s"),
        ("wind", "speed_m_s"),
        ("wind", "ramp_s"),
        ("wind", "vertical_m_s"),
        ("wind", "start_s"),
        ("risk", "breaking_load_n"),
        ("risk", "caution_fraction"),
        ("output", "dir"),
        ("run", "chunk_size"),
        ("metrics", "settle_band"),
        ("system", "balloon"),
        ("axes", "balloon.ref_area_m2"),
        ("axes", "cable.length_m"),
        ("axes", "wind.vertical_m_s"),
        ("axes", "options.switch_width_rad"),
    ]
)


@settings(max_examples=150, deadline=None)
@given(paths, junk)
def test_mutated_configs_load_or_fail_cleanly(path, value):
    d = mutate(path, value)
    if value is None:
        d = mutate(path, DELETE)
    try:
        config.parse(d, "mut.toml")
    except config.ConfigError as e:
        assert "\n" not in str(e) and str(e).startswith("mut.toml: ")


def test_design_combinations_are_checked_together():
    # 2100 kg leaves 526 N of net lift: it holds 400 m of cable (373 N), not 998 m (930 N); each value
    # alone is valid, only the combination is not
    d = mutate(("axes", "balloon.mass_kg"), [600.0, 2100.0])
    d["axes"]["cable.length_m"] = [400.0]
    assert config.parse(d, "combo.toml").sweep.n_scenarios == 2 * 2
    d["axes"]["cable.length_m"] = [400.0, 998.0]
    with pytest.raises(config.ConfigError, match="balloon.mass_kg = 2100, cable.length_m = 998.*cannot hold"):
        config.parse(d, "combo.toml")
    d["axes"]["cable.length_m"] = [350.0, 400.0]
    assert config.parse(d, "combo.toml").sweep.n_scenarios == 2 * 2 * 2


def test_fixed_ramp_rate_with_axes_is_refused():
    d = mutate(("axes", "balloon.ref_area_m2"), [150.0])
    d["wind"]["ramp_rate_m_s2"] = 1.0
    del d["wind"]["ramp_s"]
    with pytest.raises(config.ConfigError, match=r'wind.ramp_rate_m_s2 = 1.0: .*"wind.ramp_rate_m_s2" = \[rate\]'):
        config.parse(d, "rate.toml")


PRESETS = sorted((Path(__file__).parents[1] / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.name)
def test_every_preset_loads_and_fits_the_grid_limit(path):
    cfg = config.load(path)
    n = math.prod(len(a.values) for a in cfg.sweep.axes)
    assert 1 <= n <= config.MAX_SCENARIOS
    if path.stem == "turbulence":  # the seeds are the last axis
        assert cfg.sweep.dims[-1] == "turbulence_seed" and n == 10 * 5 * 20
    if path.stem == "gusts":
        assert cfg.sweep.params.wind.gust == "1-cosine" and n == 6 * 3 * 2


def test_min_tension_is_checked_against_every_design_variant():
    d = mutate(("axes", "cable.mass_per_length_kg_m"), [0.095, 0.25])  # 13 885 N and ~12 370 N windless anchor
    d["risk"]["min_tension_n"] = 13_000.0
    d["axes"]["cable.mass_per_length_kg_m"] = [0.095]
    config.parse(d, "ok.toml")
    d["axes"]["cable.mass_per_length_kg_m"] = [0.095, 0.25]
    with pytest.raises(config.ConfigError) as e:
        config.parse(d, "bad.toml")
    assert "risk.min_tension_n" in str(e.value) and "cable.mass_per_length_kg_m = 0.25" in str(e.value)


def test_stability_needs_a_steady_wind_and_a_speed_axis():
    base = {"system": {"preset": "full"}, "wind": {"speed_m_s": [5.0, 10.0]}, "stability": {}}
    gusty = {**base, "wind": {"speed_m_s": [5.0], "kind": ["ramp", "1-cosine"], "gust": {"speed_m_s": 3.0}}}
    with pytest.raises(config.ConfigError, match=r'wind.kind = \["1-cosine"\]: stability linearises about a steady'):
        config.parse(gusty, "g.toml")
    no_speed = {"system": {"preset": "full"}, "axes": {"wind.vertical_m_s": [0.0, 2.0]}, "stability": {}}
    with pytest.raises(config.ConfigError, match="stability = .*needs a wind speed axis"):
        config.parse(no_speed, "v.toml")
    cfg = config.parse(base, "ok.toml")
    assert cfg.stability.zeta_min == 0.02 and cfg.stability.tornado_speeds_m_s == (10.0,)


def test_seed_statistics_need_two_seeds():
    d = mutate(("wind", "kind"), "turbulence")
    d["wind"]["turbulence"] = {"intensity": 0.1, "seeds": 1}
    with pytest.raises(config.ConfigError, match="wind.turbulence.seeds"):
        config.parse(d, "bad.toml")


def test_log_shear_from_the_file_and_no_exponent_with_it():
    d = mutate(("wind", "shear"), "log")
    d["wind"]["roughness_m"] = 0.1
    w = config.parse(d, "log.toml").sweep.params.wind
    assert (w.shear, float(w.roughness_m)) == ("log", 0.1)
    d["wind"]["shear_exponent"] = 0.14
    with pytest.raises(config.ConfigError, match="wind.shear_exponent"):
        config.parse(d, "bad.toml")


def _calibration_file(**changes):
    free = {"path": "balloon.ref_area_m2", "bounds": [50.0, 600.0]}
    target = {"quantity": "steady_offset_m", "wind": [10.0, 0.0], "value": 80.0, "sd": 1.0}
    free.update(changes.get("free", {}))
    target.update(changes.get("target", {}))
    return {
        "system": {"preset": "full"},
        "wind": {"speed_m_s": [10.0]},
        "calibration": {"free": [free], "target": [target]},
    }


@pytest.mark.parametrize(
    "changes, expect",
    [
        ({"free": {"path": "balloon.ref_aera_m2"}}, ["calibration.free[0].path", "did you mean 'ref_area_m2'"]),
        ({"free": {"path": "wind.speed_m_s"}}, ["calibration.free[0].path", "balloon, cable, aero"]),
        ({"free": {"bounds": [600.0, 50.0]}}, ["calibration.free[0].bounds", "lower < upper"]),
        ({"free": {"prior": [181.0, 0.0]}}, ["calibration.free[0].prior[1]", "> 0"]),
        ({"free": {"bound": [1, 2]}}, ["calibration.free[0].bound", "did you mean 'bounds'"]),
        (
            {"target": {"quantity": "steady_ofset_m"}},
            ["calibration.target[0].quantity", "did you mean 'steady_offset_m'"],
        ),
        ({"target": {"wind": [10.0]}}, ["calibration.target[0].wind", "[speed_m_s, vertical_m_s]"]),
        ({"target": {"wind": [80.0, 0.0]}}, ["calibration.target[0].wind[0]", "<= 50 m/s"]),
        ({"target": {"sd": 0.0}}, ["calibration.target[0].sd", "> 0"]),
        ({"target": {"quantity": "peak_main_tension_n"}}, ["calibration.target[0].duration_s", "missing"]),
        (
            {"target": {"quantity": "peak_main_tension_n", "duration_s": 15.0}},
            ["calibration.target[0].duration_s", "longer than start_s + ramp_s"],
        ),
        ({"target": {"duration_s": 100.0}}, ["calibration.target[0].duration_s", "is for a peak target"]),
        ({"target": {"quantity": "mode_period_s"}}, ["calibration.target[0].mode = null", "balloon_pitch"]),
        (
            {"target": {"quantity": "mode_damping_ratio", "mode": "pitch"}},
            ["calibration.target[0].mode = 'pitch'", "cable_axial"],
        ),
        ({"target": {"mode": "balloon_pitch"}}, ["calibration.target[0].mode", "is for a mode target"]),
        ({"target": {"over": [10.0, 0.0]}}, ["calibration.target[0].over = [10.0, 0.0]", "the ratio is 1 whatever"]),
    ],
)
def test_calibration_tables_are_checked_in_one_line(changes, expect):
    with pytest.raises(config.ConfigError) as e:
        config.parse(_calibration_file(**changes), "cal.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("cal.toml: ")
    for s in expect:
        assert s in msg, (s, msg)
    ok = config.parse(_calibration_file(), "cal.toml").calibration
    assert ok.free[0].path == "balloon.ref_area_m2" and ok.targets[0].wind == (10.0, 0.0) and ok.starts == 4


def test_a_smooth_study_leaves_the_sweep_model_alone():
    # [sensitivity] / [stability] smooth = true smooths only their own solves: a sweep of the same file
    # runs the plain model (slack and the pivot switch stay sharp)
    for table in ("sensitivity", "stability"):
        d = {"system": {"preset": "full"}, "wind": {"speed_m_s": [5.0, 10.0]}, table: {"smooth": True}}
        p = config.parse(d, "s.toml").sweep.params
        assert not p.options.smooth_tension and not p.options.smooth_switch


def test_a_swept_gust_must_end_inside_the_run_and_a_short_one_late_in_it_is_accepted():
    def doc(durations, start):
        d = mutate(("wind",), {"ramp_s": 10.0, "start_s": 10.0, "kind": "1-cosine", "gust": {"start_s": start}})
        d["axes"] = {"wind.speed_m_s": [5.0], "wind.gust_duration_s": durations, "wind.gust_vertical_m_s": [2.0]}
        return d

    with pytest.raises(config.ConfigError) as e:  # the longest swept duration counts, and the axis is named
        config.parse(doc([4.0, 30.0], 100.0), "bad.toml")
    assert 'axes."wind.gust_duration_s" = 30.0' in str(e.value) and "ends at 130 s" in str(e.value)
    # 2-4 s gusts starting 8 s before the end fit (not judged by the default 10.5 s duration)
    assert config.parse(doc([2.0, 4.0], 112.0), "ok.toml").sweep.n_scenarios == 2


def test_a_calibration_file_without_a_wind_grid_sweeps_its_targets_winds():
    d = _calibration_file(target={"over": [5.0, -2.0]})
    del d["wind"]
    axes = {a.path: a.values for a in config.parse(d, "cal.toml").sweep.axes}
    assert axes["wind.speed_m_s"] == (5.0, 10.0) and axes["wind.vertical_m_s"] == (-2.0, 0.0)
    d["calibration"]["target"] = []  # no target, no grid: the grid is still asked for
    with pytest.raises(config.ConfigError, match="wind.speed_m_s = null: missing"):
        config.parse(d, "cal.toml")


def test_a_step_past_the_rk4_limit_is_refused_only_where_a_study_steps_in_time():
    d = mutate(("integration", "dt_s"), 0.05)
    with pytest.raises(config.ConfigError, match="integration.dt_s = 0.05: exceeds the RK4 stability limit") as e:
        config.parse(d, "s.toml")
    steady = config.parse(d, "s.toml", steady_only=True)  # stability, sensitivity: no step is taken
    assert steady.step_problem == str(e.value) and steady.sweep.sim.dt_s == 0.05
    with pytest.raises(config.ConfigError) as again:  # a sweep of it still refuses, with the same line
        api.run_sweep(steady)
    assert str(again.value) == str(e.value)
    assert config.parse(mutate(("integration", "dt_s"), 1e-3), "s.toml", steady_only=True).step_problem is None
    # a calibration steps in time for a peak target only
    cal = {**_calibration_file(), "integration": {"dt_s": 0.05}}
    assert config.parse(cal, "cal.toml", steady_only=True).calibration is not None
    peak = {"quantity": "peak_main_tension_n", "wind": [10.0, 0.0], "value": 1e4, "sd": 1.0, "duration_s": 40.0}
    cal["calibration"]["target"].append(peak)
    with pytest.raises(config.ConfigError, match="integration.dt_s = 0.05"):
        config.parse(cal, "cal.toml", steady_only=True)


def test_a_scenario_larger_than_the_memory_budget_is_refused_before_anything_is_allocated():
    d = mutate(("integration",), {"dt_s": 0.005, "duration_s": 20000.0, "output_dt_s": 0.005})  # 4e6 frames
    d["run"] = {"memory_budget_mb": 256.0}
    with pytest.raises(config.ConfigError) as e:
        config.parse(d, "big.toml")
    need = sweep.bytes_per_scenario(config.parse({**d, "run": {"memory_budget_mb": 1e6}}, "big.toml").sweep) / 2**20
    assert f"run.memory_budget_mb = 256.0: one scenario needs ~{need:.0f} MB" in str(e.value) and need > 256
