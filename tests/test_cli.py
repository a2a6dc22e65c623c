"""The command line, each command on a tiny grid: exit status, the files it promises, their content."""

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
import xarray as xr
from layout import capture, check_all

from balloonjax import api, cli
from balloonjax.io import config, results
from balloonjax.model import params as P
from balloonjax.solve import simulate as sm
from balloonjax.studies import risk, sensitivity, sweep

# the system and integration every tiny grid here shares: 4 segments, 20 s
TINY = """
[system]
preset = "full"
segments = 4
[integration]
dt_s = 0.01
duration_s = 20.0
output_dt_s = 0.5
"""


def test_cli_sweep_writes_every_output(tmp_path):
    toml = tmp_path / "mini.toml"
    toml.write_text(
        TINY
        + """
[wind]
speed_m_s = [5.0, 15.0]
vertical_m_s = [0.0, -4.0]
start_s = 2.0
ramp_s = 5.0
"""
    )
    # the user's own compilation cache, in a fresh directory (not the test session's shared one)
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["BALLOONJAX_CACHE_DIR"] = str(cache)

    def sweep(out):
        argv = [sys.executable, "-m", "balloonjax.cli", "sweep", str(toml), "--out", str(out), "--no-progress"]
        r = subprocess.run(argv, capture_output=True, text=True, timeout=600, env=env)
        assert r.returncode == 0, r.stderr
        return r.stdout

    out = tmp_path / "out"
    first = sweep(out)
    assert "4 scenarios (2, 1, 2)" in first and "compiled in" in first and "done in" in first
    # the final line's wall time is its parts: compile + simulate + mechanism + write (each rounded to 0.1 s)
    total, c, s, m, w = map(
        float,
        re.search(
            r"done in ([\d.]+) s \(compile ([\d.]+) s, simulate ([\d.]+) s, mechanism ([\d.]+) s, "
            r"write ([\d.]+) s",
            first,
        ).groups(),
    )
    assert c > 0 and s > 0 and w > 0 and total == pytest.approx(c + s + m + w, abs=0.21)
    line = re.search(
        r"wall time ([\d.]+) s: compile ([\d.]+) s, simulate ([\d.]+) s, mechanism ([\d.]+) s, write ([\d.]+) s",
        (out / "summary.md").read_text(),
    )
    assert line and float(line[2]) == c and float(line[3]) == s and float(line[4]) == m and float(line[5]) <= w
    compiled = sorted(p.name for p in cache.rglob("*") if p.is_file())
    assert compiled, "the first run keeps its compiled programs"
    sweep(tmp_path / "again")  # the same sweep elsewhere: every program comes from the cache
    assert sorted(p.name for p in cache.rglob("*") if p.is_file()) == compiled
    for name in (
        "results.nc",
        "risk_table.csv",
        "summary.md",
        "sweep.toml",
        "map_risk.png",
        "map_peak_main_tension_n.png",
        "histories.png",
        "cable_profiles.png",
        "report.html",
    ):
        assert (out / name).stat().st_size > 0, name
    ds = xr.open_dataset(out / "results.nc", engine="scipy")
    assert ds.sizes["speed_m_s"] == 2 and "sweep_toml" in ds.attrs
    rows = (out / "risk_table.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and rows[0].startswith("speed_m_s,ramp_s,vertical_m_s,status,risk_class")
    summary = (out / "summary.md").read_text()
    assert "Safe envelope" in summary and "risk_table.csv: one row per scenario; margin_<limit> = 1 - u" in summary


@pytest.mark.slow  # 25-40 s end to end: the default suite's budget (~10 min)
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
    assert lines[0].split(",")[:7] == [  # results.nc's history names and units
        "time_s",
        "main_tension_n",
        "anchor_tension_n",
        "pitch_deg",
        "rate_deg_s",
        "knot_x_downwind_m",
        "knot_y_m",
    ]
    assert len(lines) == 1 + 201
    assert (out / "history.png").stat().st_size > 10_000
    ref = sm.scenario("full", wind_m_s=8, vertical_m_s=2, duration_s=20, n_segments=4, dt_s=0.01)
    last = [float(x) for x in lines[-1].split(",")]
    assert last[1] == pytest.approx(ref["main_tension_n"][-1], rel=1e-9)

    def not_json(constant):
        raise AssertionError(f"summary.json holds {constant}, which JSON does not allow")

    summary = json.loads((out / "summary.json").read_text(), parse_constant=not_json)
    # one vocabulary: a sweep's metrics, by name and value, for the same scenario (a one-scenario sweep)
    one = api.run_sweep(
        {
            "system": {"preset": "full", "segments": 4},
            "integration": {"dt_s": 0.01, "duration_s": 20.0, "output_dt_s": 0.1},
            "wind": {"speed_m_s": [8.0], "vertical_m_s": [2.0], "ramp_s": 10.0, "start_s": 10.0},
            "mechanism": {"enabled": False},
        }
    ).squeeze()
    assert set(summary) == set(sweep.METRICS)
    for k in sweep.METRICS:
        if k != "status":
            want = float(one[k])
            assert (summary[k] is None) if not np.isfinite(want) else summary[k] == pytest.approx(want, rel=1e-9), k
    assert summary["peak_main_tension_n"] == pytest.approx(float(ref["summary_max_main_tension_n"]), rel=1e-9)
    assert summary["status"] == "ok" and summary["first_bad_time_s"] is None  # never happened: null


DESIGN_TOML = (
    TINY
    + """
[axes]
"balloon.ref_area_m2" = [150.0, 250.0]
"wind.speed_m_s" = [5.0, 10.0, 15.0]
[wind]
ramp_s = 5.0
start_s = 2.0
[risk]
max_offset_m = 40.0
"""
)


@pytest.mark.slow  # 25-40 s end to end: the default suite's budget (~10 min)
def test_design_sweep_command_in_process(tmp_path, capsys):
    toml = tmp_path / "design.toml"
    toml.write_text(DESIGN_TOML)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(toml), "--out", str(out), "--no-progress"]) == 0
    ds = results.open_results(out / "results.nc")
    assert ds["risk_class"].dims == ("balloon_ref_area_m2", "speed_m_s")
    assert (out / "map_risk.png").stat().st_size > 0 and (out / "histories.png").stat().st_size > 0
    rows = (out / "risk_table.csv").read_text().splitlines()
    assert rows[0].startswith("balloon_ref_area_m2,speed_m_s,status,risk_class") and len(rows) == 1 + 6
    summary = (out / "summary.md").read_text()
    assert "| balloon_ref_area_m2 | largest safe speed_m_s |" in summary
    # the envelope in summary.md is the dataset's: largest speed with every smaller one safe
    for area in (150.0, 250.0):
        cls = ds["risk_class"].sel(balloon_ref_area_m2=area).values
        safe = ds["speed_m_s"].values[: np.argmin(cls == 0)] if (cls != 0).any() else ds["speed_m_s"].values
        want = f"{safe[-1]:g}" if len(safe) else "none"
        assert f"| {area:g} | {want} |" in summary
    # a rerun resumes every chunk and writes the same numbers
    capsys.readouterr()
    assert cli.main(["sweep", str(toml), "--out", str(out), "--no-progress"]) == 0
    again = results.open_results(out / "results.nc")
    np.testing.assert_array_equal(again["peak_main_tension_n"].values, ds["peak_main_tension_n"].values)


SENS_TOML = """
[system]
preset = "full"
segments = 4
[wind]
speed_m_s = [6.0, 12.0]
vertical_m_s = [0.0, -2.0]
[sensitivity]
params = ["cd_scale", "cl[1]", "cable_normal_cd"]
tornado_speeds_m_s = [12.0]
smooth = true
"""


@pytest.mark.slow  # 25-40 s end to end: the default suite's budget (~10 min)
def test_sensitivity_command_writes_table_netcdf_and_plots(tmp_path, capsys, monkeypatch):
    toml = tmp_path / "sens.toml"
    toml.write_text(SENS_TOML)
    out = tmp_path / "sens"
    figures = capture(monkeypatch, write=True)
    assert cli.main(["sensitivity", str(toml), "--out", str(out)]) == 0
    check_all(figures)  # the tornado and elasticity plots laid out readably (tests/layout.py)
    assert "3 parameters x 4 steady winds" in capsys.readouterr().out
    ds = results.open_results(out / "sensitivity.nc")
    assert ds["grad_main_tension_n"].dims == ("speed_m_s", "vertical_m_s", "parameter")
    lines = (out / "sensitivity.csv").read_text().splitlines()
    assert lines[0].split(",")[:4] == ["speed_m_s", "vertical_m_s", "parameter", "value"]
    assert len(lines) == 1 + 2 * 2 * 3
    # each CSV row carries the NetCDF's gradient of the same point and parameter
    row = lines[1 + 2 * 3 + 0 * 3 + 1].split(",")  # speed 12 (2nd), vertical -2 (1st: ascending), cl[1]
    assert row[:3] == ["12", "-2", "cl[1]"]
    g = float(ds["grad_main_tension_n"].sel(speed_m_s=12.0, vertical_m_s=-2.0, parameter="cl[1]"))
    assert float(row[4]) == pytest.approx(g, rel=1e-7)
    assert (out / "tornado_12ms.png").stat().st_size > 0
    # the values: central differences of the plain (not smoothed) steady state, at a point far
    # from slack and the pivot switch, where the smoothing changes nothing
    assert ds.attrs["smooth"] == 1
    base = config.parse(tomllib.loads(SENS_TOML.replace("smooth = true", "")), "plain.toml").sweep.params
    assert not base.options.smooth_tension
    point = {"speed_m_s": 12.0, "vertical_m_s": -2.0}
    f = jax.jit(
        lambda c: sensitivity.steady_outputs(
            sensitivity.with_values(
                P.replace_paths(
                    base, {"wind.speed_m_s": point["speed_m_s"], "wind.vertical_m_s": point["vertical_m_s"]}
                ),
                ["cable_normal_cd"],
                c,
            )
        )[0]
    )
    c0 = float(ds["parameter_value"].sel(parameter="cable_normal_cd"))
    h = 1e-3 * c0
    fd = (np.asarray(f(jnp.array([c0 + h]))) - np.asarray(f(jnp.array([c0 - h])))) / (2 * h)
    for i, o in enumerate(sensitivity.OUTPUTS):
        got = float(ds[f"grad_{o}"].sel(**point, parameter="cable_normal_cd"))
        assert got == pytest.approx(fd[i], rel=1e-5, abs=1e-6 * abs(float(ds[f"steady_{o}"].sel(**point)))), o
    assert (out / "elasticity_vs_wind.png").stat().st_size > 0


def test_validate_names_the_missing_sweep(tmp_path, capsys):
    assert cli.main(["validate", str(tmp_path)]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "paper_amplitude/results.nc: missing" in err and "sweeps/paper_amplitude.toml" in err
    assert "\n" not in err.strip()


def test_help_answers_before_the_heavy_imports():
    # importing balloonjax enables float64 in JAX; xarray, matplotlib and optimistix wait for a command
    heavy = ("xarray", "matplotlib", "optimistix")
    code = f"import sys; from balloonjax import cli; cli._parser(); print([m in sys.modules for m in {heavy}])"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == "[False, False, False]", r.stderr


def test_version_is_the_installed_packages(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"balloonjax {version('balloonjax')}"
    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert version("balloonjax") == pyproject["project"]["version"]  # the metadata is pyproject's (installed -e)


@pytest.mark.parametrize(
    "argv, expect",
    [
        (["--dt", "1"], ["--dt (dt_s) = 1", "RK4 stability limit"]),
        (["--start", "100", "--duration", "2"], ["--start (start_s) = 100", "--duration"]),
        (["--wind", "1e6"], ["--wind", "<= 50 m/s"]),
        (["--updraft", "1000"], ["--updraft", "<= 50 m/s"]),
        (["--segments", "4", "--dt", "0.01", "--output-dt", "0.0137"], ["--output-dt", "whole multiple", "--dt"]),
    ],
)
def test_simulate_refuses_bad_options_in_one_line(tmp_path, capsys, argv, expect):
    assert cli.main(["simulate", *argv, "--out", str(tmp_path / "o")]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for e in expect:
        assert e in err, (e, err)


def test_sweep_refuses_more_devices_than_there_are_and_notes_a_sensitivity_table(tmp_path, capsys):
    toml = tmp_path / "s.toml"
    toml.write_text(SENS_TOML)
    assert cli.main(["sweep", str(toml), "--out", str(tmp_path / "o"), "--devices", "5"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "devices = 5: must be an integer from 1 to 2" in err  # conftest: 2 CPU devices
    assert "[sensitivity] table is for `balloonjax sensitivity" in err


TURBULENT_TOML = (
    TINY
    + """
[wind]
kind = "turbulence"
speed_m_s = [8.0, 12.0]
ramp_s = 5.0
start_s = 2.0
[wind.turbulence]
intensity = 0.15
seeds = 5
dt_s = 0.1
[risk]
max_offset_m = 40.0
"""
)


@pytest.mark.slow  # 25-40 s end to end: the default suite's budget (~10 min)
def test_a_seed_axis_adds_statistics_over_seeds_to_the_report(tmp_path, capsys, monkeypatch):
    toml = tmp_path / "turb.toml"
    toml.write_text(TURBULENT_TOML)
    out = tmp_path / "out"
    figures = capture(monkeypatch, write=True)
    assert cli.main(["sweep", str(toml), "--out", str(out), "--no-progress"]) == 0
    check_all(figures)  # exceedance.png and the maps over conditions, laid out readably (tests/layout.py)
    ds = results.open_results(out / "results.nc")
    st = results.open_results(out / "seed_statistics.nc")
    assert ds["risk_class"].dims[-1] == "turbulence_seed" and ds.sizes["turbulence_seed"] == 5
    peaks = ds["peak_main_tension_n"].transpose("speed_m_s", ...).values.reshape(2, 5)
    np.testing.assert_allclose(st["peak_main_tension_n_p50"].values.ravel(), np.median(peaks, axis=1))
    assert np.ptp(peaks, axis=1).min() > 1.0  # the seeds differ
    assert np.isnan(ds["settling_time_s"].values).all()  # a turbulent tension never settles into a band
    rows = (out / "seed_statistics.csv").read_text().splitlines()
    assert rows[0].startswith("speed_m_s,") and "exceed_offset_hi" in rows[0] and len(rows) == 1 + 2
    table = pd.read_csv(out / "seed_statistics.csv")  # classes as names, one row per condition
    assert set(table["risk_class"]) <= set(risk.CLASSES)
    assert {k for k, v in st.variables.items() if "flag_values" in v.attrs} == {"risk_class"}  # counts: no flags
    summary = (out / "summary.md").read_text()
    assert "## Over 5 turbulence seeds" in summary and "P90 over seeds" in summary
    assert "are safe (P90 over 5 seeds):" in summary  # the envelope and maps judge conditions, not seeds

    per_condition, per_run = (np.bincount(x["risk_class"].values.ravel(), minlength=4) for x in (st, ds))
    assert per_condition.sum() == 2 and per_run.sum() == 10  # the conditions' and the seed runs' apart
    named = [dict(zip(risk.CLASSES, c.tolist(), strict=True)) for c in (per_condition, per_run)]
    counts = f"risk classes per condition (P90 over 5 seeds): {named[0]}; per seed run: {named[1]}"
    assert f"- {counts}\n" in summary and f"{counts}; see " in capsys.readouterr().out
    assert (out / "map_risk.png").exists() and not any("seed" in p.name for p in out.glob("map_*.png"))
    assert (out / "exceedance.png").stat().st_size > 10_000


@pytest.mark.slow
def test_simulate_takes_the_system_of_a_params_file(tmp_path, capsys):
    # a calibration's fitted.toml (or any sweep file) gives simulate its system: the overrides apply
    toml = tmp_path / "fitted.toml"
    toml.write_text(TINY + "[system.balloon]\nref_area_m2 = 400.0\n[wind]\nspeed_m_s = [8.0]\n")
    outs = {}
    for name, extra in (("fitted", ["--params", str(toml)]), ("default", ["--system", "full", "--segments", "4"])):
        out = tmp_path / name
        argv = ["simulate", *extra, "--wind", "8", "--duration", "15", "--start", "2", "--ramp", "3", "--out", str(out)]
        assert cli.main([*argv, "--dt", "0.01", "--no-progress"]) == 0
        outs[name] = json.loads((out / "summary.json").read_text())
    # a larger reference area (400 m^2 against 181 m^2): a larger downwind offset in the same wind
    assert outs["fitted"]["max_offset_m"] > 1.1 * outs["default"]["max_offset_m"] > 0
    assert (
        cli.main(["simulate", "--params", str(toml), "--segments", "6", "--out", str(tmp_path / "x")]) == cli.EXIT_USAGE
    )
    assert "--segments: give the segments in the --params file" in capsys.readouterr().err


def test_a_full_disk_ends_the_sweep_in_one_line_and_a_rerun_resumes(tmp_path, capsys, monkeypatch):
    # the disk fills while results.nc is written (a patched writer stands in for a 400 kB filesystem):
    # one line naming the file and the space it needs, no temporary file left, the chunks kept
    import errno

    toml = tmp_path / "s.toml"
    toml.write_text(TINY + "[wind]\nspeed_m_s = [6.0]\nstart_s = 2.0\nramp_s = 5.0\n")
    out = tmp_path / "out"
    real = xr.Dataset.to_netcdf

    def fills(self, target, *a, **kw):
        if "results.nc" in str(target):
            with open(target, "wb") as f:
                f.write(b"\0" * 4096)
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, target, *a, **kw)

    monkeypatch.setattr(xr.Dataset, "to_netcdf", fills)
    assert cli.main(["sweep", str(toml), "--out", str(out), "--no-progress"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "results.nc" in err and "no space left" in err and "needs ~" in err
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]
    chunks = {q.name: q.stat().st_mtime_ns for q in (out / "chunks").glob("chunk_*")}
    assert chunks  # the finished chunk survives
    monkeypatch.setattr(xr.Dataset, "to_netcdf", real)
    assert cli.main(["sweep", str(toml), "--out", str(out), "--no-progress"]) == 0
    assert {q.name: q.stat().st_mtime_ns for q in (out / "chunks").glob("chunk_*")} == chunks  # resumed, not rerun
    assert results.open_results(out / "results.nc")["peak_main_tension_n"].size == 1


def test_calibrate_progress_follows_every_step_of_every_start(capsys):
    # the calibrate bar counts starts; its postfix shows the running start's Levenberg-Marquardt step and
    # cost, as api.run_calibration's on_step / on_start report them (here fed by hand: no fit compiles)
    bar = cli._StartBar(True, 2)
    for k, n in enumerate((3, 5)):
        for i in range(1, n + 1):
            bar.step(k, i, 10.0 / i)
        bar(1, False)
    bar.close()
    err = capsys.readouterr().err
    assert "start 1/2, step 1, cost 10" in err  # the first step draws at once (later ones once a second)
    assert "2/2" in err.split("\r")[-1] and "start 2/2, step 5, cost 2" in err.split("\r")[-1]
    quiet = cli._StartBar(False, 2)  # --no-progress: nothing
    quiet.step(0, 1, 1.0)
    quiet(1, False)
    quiet.close()
    assert capsys.readouterr().err == ""
