"""Calibration (docs/model.md §18): synthetic truths recovered within their standard errors, the
standard errors against the scatter of noisy refits, the Jacobian against central differences,
bounds, an unreachable target set, the command's files."""

import numpy as np
import pytest
from conftest import richardson_column

from balloonjax.model.params import get_path, preset
from balloonjax.studies import calibration as cal

TRUTH = {"balloon.ref_area_m2": 181.19291 * 1.7, "aero.cd_scale": 1.3}
WINDS = ((5.0, 0.0), (10.0, 0.0), (15.0, 0.0), (10.0, 3.0))
SD = {"steady_main_tension_n": 5.0, "steady_offset_m": 0.5}


def _synthetic(n=6):
    """Targets (steady tension and offset at four winds) computed at TRUTH, sd as in SD."""
    base = preset("full", n)
    free = (cal.Free("balloon.ref_area_m2", 50.0, 600.0), cal.Free("aero.cd_scale", 0.3, 3.0))
    targets = tuple(cal.Target(f"{q} {w}", q, w, 0.0, SD[q]) for w in WINDS for q in SD)
    truth = cal.Problem(base, cal.CalibrationConfig(free=free, targets=targets))
    pred = truth.evaluate(np.array([TRUTH[f.path] for f in free]))[0]
    targets = tuple(cal.Target(t.name, t.quantity, t.wind, float(v), t.sd) for t, v in zip(targets, pred, strict=True))
    return base, cal.CalibrationConfig(free=free, targets=targets, starts=2), pred


@pytest.fixture(scope="module")
def synthetic():
    return _synthetic()


@pytest.mark.slow
def test_a_synthetic_truth_is_recovered_and_its_errors_match_the_scatter(synthetic):
    base, cfg, exact = synthetic
    result = cal.fit(base, cfg)
    truth = np.array([TRUTH[p] for p in result.names])
    assert result.cost_after < 1e-12 and result.converged and not result.at_bound.any()
    assert np.all(np.abs(result.values - truth) < 1e-3 * result.std_error)
    # the same fit against 16 noisy copies of the targets (noise of the stated sd): the fitted
    # values scatter as the standard errors say
    prob = cal.Problem(base, cfg)
    rng = np.random.default_rng(7)
    sd = np.array([t.sd for t in cfg.targets])
    fits = np.array([prob.solve(result.values, exact + sd * rng.normal(size=sd.size))["values"] for _ in range(16)])
    ratio = fits.std(axis=0, ddof=1) / result.std_error
    assert np.all((ratio > 0.55) & (ratio < 1.6)), ratio  # 16 draws: the sample sd is within ~25 % (1 sigma)
    assert np.all(np.abs(fits.mean(axis=0) - truth) < 3 * result.std_error / 4)  # unbiased: |mean| < 3 SE/sqrt(16)


@pytest.mark.slow
def test_the_fit_jacobian_matches_central_differences(synthetic):
    import jax

    base, cfg, _ = synthetic
    prob = cal.Problem(base, cfg)
    at = np.array([250.0, 1.1])
    jac = prob.evaluate(at)[3]
    r = jax.jit(prob.residuals)
    for k in range(at.size):
        fd = richardson_column(r, at, k)
        np.testing.assert_allclose(jac[:, k], fd, rtol=1e-6, atol=1e-8 * np.max(np.abs(fd)))


@pytest.mark.slow
def test_bounds_hold_and_an_unreachable_target_is_reported(synthetic):
    base, cfg, _ = synthetic
    # a main-node tension of 60 kN at 5 m/s: more than any area up to 600 m^2 or drag scale up to 3 gives
    first = cfg.targets[0]
    bad = cal.CalibrationConfig(
        free=cfg.free, targets=(cal.Target("impossible", first.quantity, first.wind, 6e4, 10.0),)
    )
    result = cal.fit(base, bad)
    hi = np.array([f.upper for f in cfg.free])
    # more area and more drag both raise the tension: the fit ends at both upper bounds, far from the target
    assert np.all(result.values <= hi) and np.all(result.at_bound)
    assert result.cost_after > 100.0 and np.isfinite(result.after).all() and result.after[0] < 6e4


def test_identifiability_finds_the_combination_the_targets_cannot_separate():
    # r1 = a b - 1, r2 = a c - 2 at (1, 1, 2): only a b and a c are seen, so (-a, +b, +c) in relative
    # changes is free; the covariance says so (infinite variances), the combination is reported
    j = np.array([[1.0, 1.0, 0.0], [2.0, 0.0, 1.0]])
    cov, weak = cal._covariance(j, ["a", "b", "c"], np.array([1.0, 1.0, 2.0]))
    assert len(weak) == 1 and set(weak[0]) == {"a", "b", "c"}
    w = np.array([weak[0][k] for k in "abc"])
    assert np.allclose(np.abs(w), 1 / np.sqrt(3)) and w[1] * w[0] < 0 and w[1] * w[2] > 0
    assert np.all(np.isinf(np.diag(cov)))
    # a full-rank problem: the covariance is (J^T J)^-1
    j2 = np.array([[1.0, 0.5], [0.2, 2.0], [0.3, 0.1]])
    cov2, weak2 = cal._covariance(j2, ["a", "b"], np.array([3.0, 0.5]))
    assert weak2 == [] and np.allclose(cov2, np.linalg.inv(j2.T @ j2))


def test_latin_hypercube_has_one_point_per_stratum():
    pts = cal.latin_hypercube(np.array([0.0, 10.0]), np.array([1.0, 20.0]), 8, seed=3)
    assert pts.shape == (8, 2)
    for d, (lo, hi) in enumerate(((0.0, 1.0), (10.0, 20.0))):
        strata = np.floor((pts[:, d] - lo) / (hi - lo) * 8).astype(int)
        assert sorted(strata) == list(range(8))


@pytest.mark.slow  # 45 s: the fit's one compiled program (Newton inside Levenberg-Marquardt)
def test_calibrate_command_writes_a_fit_every_command_accepts(tmp_path, capsys):
    from balloonjax import cli
    from balloonjax.io import config

    toml = tmp_path / "c.toml"
    toml.write_text(
        '[system]\npreset = "full"\nsegments = 4\n[wind]\nspeed_m_s = [10.0]\n'
        "[calibration]\nstarts = 2\n"
        '[[calibration.free]]\npath = "balloon.ref_area_m2"\nbounds = [50.0, 600.0]\n'
        '[[calibration.target]]\nname = "offset at 10 m/s"\nquantity = "steady_offset_m"\nwind = [10.0, 0.0]\n'
        "value = 80.0\nsd = 1.0\n"
    )
    out = tmp_path / "o"
    assert cli.main(["calibrate", str(toml), "--out", str(out)]) == 0
    for name in ("calibration.json", "residuals.csv", "fitted.toml", "summary.md", "residuals.png", "report.html"):
        assert (out / name).stat().st_size > 0, name
    fitted = config.load(out / "fitted.toml")
    area = float(get_path(fitted.sweep.params, "balloon.ref_area_m2"))
    assert 50.0 < area < 600.0 and area != pytest.approx(181.19, rel=0.01)
    # one parameter, one target: the fit meets it, and the fitted file's params are the fit's
    import json

    doc = json.loads((out / "calibration.json").read_text())
    assert doc["parameters"][0]["fitted"] == pytest.approx(area, rel=1e-12) and doc["cost_after"] < 1e-8
    rows = (out / "residuals.csv").read_text().splitlines()
    assert rows[0].startswith("target,quantity") and len(rows) == 2
    shown = capsys.readouterr()
    assert "cost" in shown.out
    # the progress bar followed every start's steps: when it closes it shows the last start's last one
    assert f"start 2/2, step {doc['starts'][1]['steps']}, cost" in shown.err.split("\r")[-1]


@pytest.mark.slow
def test_a_peak_target_jacobian_matches_central_differences():
    # a peak of a ramp run (RK4 through lax.scan, forward mode) as a ratio between two runs, beside a
    # steady target: the Jacobian d r / d p against Richardson central differences of the residuals
    import jax

    base = preset("full", 4)
    free = (cal.Free("balloon.ref_area_m2", 50.0, 600.0), cal.Free("aero.cd_scale", 0.3, 3.0))
    targets = (
        cal.Target("peak ratio", "peak_main_tension_n", (0.0, 5.0), 1.8, 0.05, over=(5.0, 0.0), duration_s=40.0),
        cal.Target("steady offset", "steady_offset_m", (10.0, 0.0), 60.0, 2.0),
    )
    prob = cal.Problem(base, cal.CalibrationConfig(free=free, targets=targets), dt_s=0.01, output_dt_s=0.5)
    at = np.array([250.0, 1.1])
    pred, _, _, jac = prob.evaluate(at)
    assert 1.0 < pred[0] < 3.0  # an updraft's transient peak above the horizontal wind's
    r = jax.jit(prob.residuals)
    for k in range(at.size):
        fd = richardson_column(r, at, k)
        # the peak is a max over RK4 steps: a parameter step of 1e-3 can move it to the next step, which
        # costs the difference quotient ~1e-5 (relative); the steady row is smooth
        np.testing.assert_allclose(jac[0, k], fd[0], rtol=1e-4)
        np.testing.assert_allclose(jac[1, k], fd[1], rtol=1e-6)
    # the same fit problem with the implicit step at 5x RK4's step (the file's [integration] method): the
    # peak within the implicit gate's 0.5 % of RK4's, its Jacobian against central differences of its own
    implicit = cal.Problem(base, prob.cfg, dt_s=0.05, output_dt_s=0.5, method="trbdf2")
    pred_i, _, _, jac_i = implicit.evaluate(at)
    assert pred_i[0] == pytest.approx(pred[0], rel=5e-3) and pred_i[0] != pred[0]
    r_i = jax.jit(implicit.residuals)
    for k in range(at.size):
        np.testing.assert_allclose(jac_i[:, k], richardson_column(r_i, at, k), rtol=1e-4)


@pytest.mark.slow
def test_a_mode_target_is_recovered_and_its_jacobian_matches_central_differences():
    # the pitch mode's period and damping at 10 m/s (the eigenvalues of the RHS Jacobian at the steady
    # state, differentiated through the steady solve) beside a steady tension: d r / d p equals central
    # differences, and a truth of area x 1.7 and drag x 1.3 is recovered from the nominal start. A
    # Jacobian that missed the steady state's change with the parameters (a linearisation about a
    # frozen state) fails the first check by a factor of ~100 in the drag column
    base = preset("full", 4)
    free = (cal.Free("balloon.ref_area_m2", 50.0, 600.0), cal.Free("aero.cd_scale", 0.3, 3.0))
    shape = (
        ("pitch period", "mode_period_s", 0.1),
        ("pitch damping", "mode_damping_ratio", 0.01),
        ("tension", "steady_main_tension_n", 5.0),
    )
    targets = tuple(
        cal.Target(n, q, (10.0, 0.0), 0.0, sd, mode="balloon_pitch" if "mode" in q else None) for n, q, sd in shape
    )
    prob = cal.Problem(base, cal.CalibrationConfig(free=free, targets=targets))  # observed 0: r = prediction / sd
    at = np.array([250.0, 1.1])
    jac = prob.evaluate(at)[3]
    for k in range(at.size):  # the residuals of the same compiled program
        fd = richardson_column(lambda v: prob.evaluate(v)[2], at, k)
        np.testing.assert_allclose(jac[:, k], fd, rtol=1e-6, atol=1e-8 * np.max(np.abs(fd)))
    truth = np.array([TRUTH[f.path] for f in free])
    pred = prob.evaluate(truth)[0]
    assert 1.0 < pred[0] < 60.0 and 0.0 < pred[1] < 1.0  # a damped oscillation of seconds
    targets = tuple(
        cal.Target(t.name, t.quantity, t.wind, float(v), t.sd, mode=t.mode) for t, v in zip(targets, pred, strict=True)
    )
    result = cal.fit(base, cal.CalibrationConfig(free=free, targets=targets, starts=1))
    assert result.cost_after < 1e-12 and np.all(np.abs(result.values - truth) < 1e-3 * result.std_error)


# -- measured series (a record in history.csv's columns)


def _record(tmp_path, params, name="record.csv", **scenario):
    """A ``balloonjax simulate``-style history.csv of a ramp run of ``params`` (the model as the
    instrument: an independent run's history, written and read through the CSV)."""
    from balloonjax.io import results
    from balloonjax.solve import simulate as sm

    kw = {"wind_m_s": 8.0, "vertical_m_s": -2.0, "start_s": 2.0, "ramp_s": 6.0, "duration_s": 20.0}
    h = sm.scenario("full", params=params, dt_s=0.01, output_dt_s=0.1, **(kw | scenario))
    return results.write_history_csv(tmp_path / name, h), h


def test_a_record_reads_back_what_simulate_writes_and_bad_records_say_where(tmp_path):
    from balloonjax.io import records, results

    t = np.arange(6) * 0.2 + 3.0  # a record need not start at 0: its first sample is the model's start
    h = {k: np.linspace(1.0, 2.0, t.size) * (i + 1) for i, k in enumerate(records.HISTORY_COLUMNS)}
    h["time_s"] = t
    path = results.write_history_csv(tmp_path / "h.csv", h)
    t0, dt, wind, value = records.read_record(path, "pitch_deg")
    assert t0 == 3.0 and dt == pytest.approx(0.2, rel=1e-12)
    np.testing.assert_allclose(wind, np.stack([h["wind_x_m_s"], h["wind_y_m_s"]], axis=1), rtol=1e-9)
    np.testing.assert_allclose(value, h["pitch_deg"], rtol=1e-9)
    text = path.read_text().splitlines()
    # a record in the columns' earlier names (main_tension_N, wind_x_downwind_m_s, ...) reads the same
    legacy = {new: old for old, new in records.LEGACY_COLUMNS.items()}
    (tmp_path / "old.csv").write_text("\n".join([",".join(legacy.get(c, c) for c in text[0].split(",")), *text[1:]]))
    assert "main_tension_N" in (tmp_path / "old.csv").read_text()
    for key in ("main_tension_n", "pitch_deg"):
        old, new = records.read_record(tmp_path / "old.csv", key), records.read_record(path, key)
        for a, b in zip(old, new, strict=True):
            np.testing.assert_array_equal(a, b)
    cells = text[2].split(",")
    cells[3] = "x"  # data row 2's pitch_deg
    cases = {
        "no column main_tension_n": "\n".join(line.replace("main_tension_n", "T") for line in text),
        "data row 2, column pitch_deg": "\n".join(text[:2] + [",".join(cells)] + text[3:]),
        "time_s must increase in even steps": "\n".join(text[:3] + text[4:]),
        "at least 4 are needed": "\n".join(text[:3]),
    }
    for message, body in cases.items():
        (tmp_path / "bad.csv").write_text(body + "\n")
        with pytest.raises(records.RecordError, match=message) as e:
            records.read_record(tmp_path / "bad.csv", "main_tension_n" if "main_tension" in message else "pitch_deg")
        assert "\n" not in str(e.value)
    # a spreadsheet's byte-order mark is not part of the first column's name; a binary file is one line
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert records.read_record(tmp_path / "bom.csv", "pitch_deg")[1] == pytest.approx(0.2)
    (tmp_path / "bin.csv").write_bytes(bytes(range(256)))
    with pytest.raises(records.RecordError, match="not a CSV text file"):
        records.read_record(tmp_path / "bin.csv", "pitch_deg")


def test_a_series_table_is_validated_with_one_line_naming_its_key(tmp_path):
    from balloonjax.errors import ConfigError
    from balloonjax.io import config, records, results

    t = np.arange(8) * 0.05
    h = {k: np.ones(t.size) for k in records.HISTORY_COLUMNS} | {"time_s": t}
    results.write_history_csv(tmp_path / "r.csv", h)
    results.write_history_csv(tmp_path / "back.csv", h | {"wind_x_m_s": -np.ones(t.size)})
    results.write_history_csv(tmp_path / "storm.csv", h | {"wind_y_m_s": np.full(t.size, 60.0)})

    def load(series, dt=0.01):
        toml = tmp_path / "c.toml"
        toml.write_text(
            f'[system]\npreset = "full"\nsegments = 4\n[integration]\ndt_s = {dt}\n[wind]\nspeed_m_s = [10.0]\n'
            '[[calibration.free]]\npath = "balloon.ref_area_m2"\nbounds = [50.0, 600.0]\n'
            "[[calibration.series]]\n" + series
        )
        return config.load(toml)

    good = load('file = "r.csv"\nquantity = "pitch_deg"\nsd = 0.5\n')  # relative to the TOML file
    (s,) = good.calibration.series
    assert s.quantity == "pitch_deg" and s.sd == 0.5 and s.dt_s == pytest.approx(0.05)  # in the column's unit
    assert s.name == "r pitch_deg"  # the default name: the file and its column
    (old,) = load('file = "r.csv"\nquantity = "main_tension_N"\nsd = 1.0\n').calibration.series  # an earlier name
    assert old.quantity == "main_tension_n"
    bad = {
        'file = "r.csv"\nquantity = "tension"\nsd = 1.0\n': "calibration.series[0].quantity = 'tension'",
        'file = "nope.csv"\nquantity = "main_tension_n"\nsd = 1.0\n': "calibration.series[0].file = 'nope.csv'",
        'file = "r.csv"\nquantity = "main_tension_n"\nsd = 0.0\n': "calibration.series[0].sd",
        'file = "r.csv"\nquantity = "main_tension_n"\n': "calibration.series[0].sd",
        'file = "r.csv"\nquantity = ["main_tension_n"]\nsd = 1.0\n': "calibration.series[0].quantity",
        'file = "back.csv"\nquantity = "main_tension_n"\nsd = 1.0\n': "calibration.series[0].file = 'back.csv'.*>= 0",
        'file = "storm.csv"\nquantity = "main_tension_n"\nsd = 1.0\n': "calibration.series[0].file = 'storm.csv'.*60",
        'file = "r.csv"\nquantity = "pitch_deg"\nsd = 1.0\n[[calibration.series]]\n'
        'file = "r.csv"\nquantity = "pitch_deg"\nsd = 2.0\n': "calibration.series[1].name = 'r pitch_deg'",
    }
    for body, key in bad.items():
        with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")) as e:
            load(body)
        assert "\n" not in str(e.value)
    # a record sampled every 0.05 s cannot be followed by steps of 0.02 s (the wind's cubic)
    with pytest.raises(ConfigError, match=r"series\[0\]\.file.*whole multiple") as e:
        load('file = "r.csv"\nquantity = "main_tension_n"\nsd = 1.0\n', dt=0.02)


def test_a_series_fit_report_writes_a_record_of_the_fit_and_its_rms(tmp_path, monkeypatch):
    # the report's series files from a fit result: series_0.csv is itself a record (the measured
    # column, the model before and after), summary.md gives the rms of the normalised residuals; its
    # figures are laid out readably (tests/layout.py)
    from layout import capture, check_all

    from balloonjax.io import config, records, report, results

    t = 3.0 + np.arange(8) * 0.008  # a record at 2 dt, from its own t = 3 s
    h = {k: np.ones(t.size) for k in records.HISTORY_COLUMNS} | {"time_s": t, "main_tension_n": 1e4 + t}
    results.write_history_csv(tmp_path / "r.csv", h)
    (tmp_path / "c.toml").write_text(
        '[system]\npreset = "full"\nsegments = 4\n[integration]\ndt_s = 0.004\n[wind]\nspeed_m_s = [10.0]\n'
        '[[calibration.free]]\npath = "balloon.ref_area_m2"\nbounds = [50.0, 600.0]\n'
        '[[calibration.series]]\nname = "load cell"\nfile = "r.csv"\nquantity = "main_tension_n"\nsd = 2.0\n'
    )
    cfg = config.load(tmp_path / "c.toml")
    (s,) = cfg.calibration.series
    before, after = s.value + 4.0, s.value - 2.0  # r = +2 everywhere before, -1 after
    one = np.ones(1)
    fit = cal.FitResult(
        names=("balloon.ref_area_m2",), nominal=181.2 * one, values=200.0 * one, std_error=one,
        correlation=one[:, None], before=before, after=after, cost_before=16.0, cost_after=4.0,
        start_values=181.2 * one[:, None], start_fits=200.0 * one[:, None], start_costs=4.0 * one,
        start_steps=7 * np.ones(1, int), at_bound=np.zeros(1, bool), unidentified=[], converged=True,
        jacobian=np.ones((t.size, 1)),
    )  # fmt: skip
    figures = capture(monkeypatch, write=True)
    report.write_calibration(cfg, fit, tmp_path / "o")
    for name in ("series_0.csv", "series_0.png", "residuals.png", "summary.md"):
        assert (tmp_path / "o" / name).stat().st_size > 0, name
    assert set(figures) == {"series_0.png", "residuals.png"}
    check_all(figures)
    t0, dt, _, value = records.read_record(tmp_path / "o" / "series_0.csv", "main_tension_n")
    assert (t0, dt) == pytest.approx((3.0, 0.008)) and np.allclose(value, s.value)
    rows = (tmp_path / "o" / "series_0.csv").read_text().splitlines()
    assert rows[0].endswith("main_tension_n,main_tension_n_before,main_tension_n_after")
    assert [float(x) for x in rows[1].split(",")[-2:]] == [1e4 + 3.0 + 4.0, 1e4 + 3.0 - 2.0]
    assert "| load cell | 8 | 2 | 1 | 1 |" in (tmp_path / "o" / "summary.md").read_text()


def test_a_tabulated_wind_passes_through_its_samples_and_is_c1():
    import jax.numpy as jnp

    from balloonjax.model import turbulence

    rng = np.random.default_rng(3)
    x = rng.normal(size=(12, 2))
    field = turbulence.tabulated(x, 0.5, lead=1)
    for k in range(12):  # sample k at (lead + k) dt
        np.testing.assert_allclose(np.asarray(turbulence.at_time(field, (1 + k) * 0.5).value[:, 0]), x[k], atol=1e-14)
    at = [turbulence.at_time(field, t) for t in (2.0 - 1e-9, 2.0 + 1e-9)]  # across a grid time
    np.testing.assert_allclose(*(np.asarray(c.value) for c in at), atol=1e-8)
    np.testing.assert_allclose(*(np.asarray(c.rate) for c in at), atol=1e-7)
    assert jnp.isfinite(turbulence.at_time(field, 100.0).value).all()  # past the end: the last value, held


@pytest.mark.slow
def test_a_series_reproduces_an_independent_run_of_its_record(tmp_path):
    # the series model (steady start at the record's first wind, departures as a frozen field) against
    # the ramp run that wrote the record: the same history, but for the cubic's rounding of the ramp's
    # two corners. A sign slip in the wind (x points upwind) or a shifted sample time breaks it.
    import jax

    from balloonjax.io import config

    base = preset("full", 5)
    path, h = _record(tmp_path, base)
    toml = tmp_path / "c.toml"
    toml.write_text(
        '[system]\npreset = "full"\nsegments = 5\n[integration]\ndt_s = 0.01\n[wind]\nspeed_m_s = [8.0]\n'
        '[[calibration.free]]\npath = "balloon.ref_area_m2"\nbounds = [50.0, 600.0]\n'
        f'[[calibration.series]]\nfile = "{path.name}"\nquantity = "main_tension_n"\nsd = 50.0\n'
        f'[[calibration.series]]\nfile = "{path.name}"\nquantity = "knot_x_downwind_m"\nsd = 0.5\n'
    )
    cfg = config.load(toml)
    prob = cal.Problem(base, cfg.calibration, dt_s=0.01)
    pred, resid = (np.asarray(a) for a in jax.jit(prob.predictions)(prob.nominal))
    assert np.all(resid < 1e-9)
    tension, offset = (pred[part] for part in cfg.calibration.series_slices())
    assert tension.size == h["time_s"].size == 201
    np.testing.assert_allclose(tension, h["main_tension_n"], atol=1e-3 * h["main_tension_n"].max())
    np.testing.assert_allclose(offset, h["knot_x_downwind_m"], atol=1e-3 * np.ptp(h["knot_x_downwind_m"]))


@pytest.mark.slow
def test_a_series_fit_recovers_its_truth_and_its_jacobian_matches_central_differences():
    # a tension record under a 1-cosine gust on 8 m/s (from the steady state at 8 m/s), made by the
    # series model at area x 1.3 and drag x 1.2 and fitted from the nominal values: recovered to
    # round-off; the Jacobian (forward mode through the steady start and the scan) against Richardson
    # central differences. One compiled program gives the record, the Jacobian and the differences.
    t = np.arange(151) * 0.1
    gust = np.where((t > 3.0) & (t < 9.0), 0.5 * (1 - np.cos(2 * np.pi * (t - 3.0) / 6.0)), 0.0)
    wind = np.stack([8.0 + 4.0 * gust, -1.5 * gust], axis=1)
    base = preset("full", 5)
    free = (cal.Free("balloon.ref_area_m2", 50.0, 600.0), cal.Free("aero.cd_scale", 0.3, 3.0))

    def config(value):
        series = (cal.Series("tension", "main_tension_n", 0.1, wind, value, 20.0),)
        return cal.CalibrationConfig(free=free, targets=(), series=series, starts=1)

    prob = cal.Problem(base, config(np.zeros(t.size)), dt_s=0.01)
    truth = np.array([181.19291 * 1.3, 1.2])
    record = prob.evaluate(truth)[0]
    assert np.ptp(record) > 1e3  # the gust moves the tension by kilonewtons
    at = np.array([250.0, 1.1])
    jac = prob.evaluate(at)[3]
    for k in range(at.size):
        fd = richardson_column(lambda v: prob.evaluate(v)[0] / 20.0, at, k)
        np.testing.assert_allclose(jac[:, k], fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd)))
    result = cal.fit(base, config(record), dt_s=0.01)
    assert result.converged and result.cost_after < 1e-12, result.cost_after
    assert np.all(np.abs(result.values - truth) < 1e-3 * result.std_error), (result.values, result.std_error)
    assert np.all(result.std_error < 0.05 * truth)  # a 15 s record pins both to a few per cent at sd 20 N


def test_fitted_toml_is_a_whole_sweep_file_with_the_integration_it_was_fitted_with():
    import tomllib

    from balloonjax.io import config, report

    text = (
        '[system]\npreset = "full"\nsegments = 4\n[system.aero]\ncl_scale = 1.0\n'
        "[integration]\ndt_s = 0.004\nduration_s = 60.0\noutput_dt_s = 0.5\n"
        "[wind]\nspeed_m_s = [10.0, 12.0]\nstart_s = 2.0\n[wind.turbulence]\nintensity = 0.1\n"
        '[calibration]\nstarts = 2\n[[calibration.free]]\npath = "balloon.ref_area_m2"\nbounds = [50.0, 600.0]\n'
    )
    parsed = tomllib.loads(text)
    fitted = cal.fitted_system(
        parsed["system"],
        preset("full", 4, balloon={"ref_area_m2": 321.5, "r_t_m": (1.5, -12.0)}),
        ("balloon.ref_area_m2", "balloon.r_t_m[1]"),
    )
    out = report.fitted_toml(parsed, fitted)
    assert out.startswith("# fitted by balloonjax calibrate")
    back = tomllib.loads(out)
    assert back["integration"] == parsed["integration"]  # the step and span the fit ran with
    assert back["wind"] == {"speed_m_s": [10.0, 12.0], "start_s": 2.0}  # its grid, plain keys only
    assert back["system"]["balloon"] == {"ref_area_m2": 321.5, "r_t_m": [1.5, -12.0]}  # a vector written whole
    assert back["system"]["aero"] == {"cl_scale": 1.0} and back["system"]["segments"] == 4
    cfg = config.parse(back, "fitted.toml")  # a sweep file every command accepts
    assert cfg.sweep.sim.dt_s == 0.004 and float(cfg.sweep.params.balloon.ref_area_m2) == 321.5
    # a calibration file without a wind grid sweeps its targets' winds, and so does its fitted.toml
    target = {"quantity": "steady_offset_m", "wind": [10.0, 0.0], "over": [5.0, -2.0], "value": 1.0, "sd": 0.1}
    no_grid = {**parsed, "wind": {"start_s": 2.0}}
    no_grid["calibration"] = {**parsed["calibration"], "target": [target]}
    winds = report.calibration._target_winds(config.parse(no_grid, "cal.toml"))
    again = config.parse(tomllib.loads(report.fitted_toml(no_grid, fitted, winds)), "fitted.toml")
    assert {a.path: a.values for a in again.sweep.axes} == {
        "wind.speed_m_s": (5.0, 10.0),
        "wind.ramp_s": (10.0,),
        "wind.vertical_m_s": (-2.0, 0.0),
    }


@pytest.mark.slow  # ~4 min on 2 shared cores: the stepped fit's programs and optimistix's one-program loop compile
def test_every_step_of_every_start_is_reported_and_the_fit_is_optimistix_least_squares(synthetic):
    # the fit before per-step progress ran optx.least_squares in one program per start; the stepped fit
    # (solve/least_squares.py) must agree with it, and report each step once. The two compile the same
    # operations into different programs, so they differ by round-off, which the iteration carries to
    # where the Cauchy test stops it (|d theta| < 1e-10 |theta| + 1e-12): the fits agree within that band
    # (2e-11 here), and so do the costs (the stopping point is near the minimum, not at it). The step
    # counts are not compared: once the cost is flat to round-off, whether a trial step is accepted is
    # round-off too, and a start may run on to max_steps (seen: 25 / 25, 26 / 27 and 64 / 27 stepped /
    # one program, in three runs while this test was written). The targets carry noise of their sd, so
    # that the cost is well above round-off.
    import dataclasses

    import jax
    import jax.numpy as jnp
    import optimistix as optx

    base, cfg, _ = synthetic
    rng = np.random.default_rng(11)
    cfg = dataclasses.replace(
        cfg, targets=tuple(dataclasses.replace(t, value=t.value + t.sd * rng.normal()) for t in cfg.targets)
    )
    events = []
    result = cal.fit(base, cfg, on_step=lambda k, i, cost: events.append((k, i, cost)))
    for k in range(cfg.starts):
        steps = [i for j, i, _ in events if j == k]
        costs = np.array([c for j, _, c in events if j == k])
        assert steps == list(range(1, result.start_steps[k] + 1))  # 1..n, n optimistix's count
        assert np.all(np.diff(costs) <= 0.0)  # the cost at the last accepted point never rises
        # the last step's cost is the start's: the same residuals from another program, equal to round-off
        np.testing.assert_allclose(costs[-1], result.start_costs[k], rtol=1e-12)
    assert result.cost_after > 0.1  # the noise is well above round-off (chi^2 ~ 8 - 2 residuals' worth)
    prob = cal.Problem(base, cfg)
    solver = optx.LevenbergMarquardt(rtol=cal.LM_RTOL, atol=cal.LM_ATOL)

    @jax.jit
    def one_program(theta0):
        obs = jnp.asarray(prob.value)
        sol = optx.least_squares(prob.theta_residuals, solver, theta0, args=obs, max_steps=cfg.max_steps, throw=False)
        r = prob.theta_residuals(sol.value, obs)
        return prob.to_box(sol.value), 0.5 * jnp.sum(r * r), sol.stats["num_steps"]

    for k, start in enumerate(result.start_values):
        values, cost, steps = one_program(jnp.asarray(prob.from_box(start)))
        np.testing.assert_allclose(result.start_fits[k], values, rtol=1e-9, atol=0)
        np.testing.assert_allclose(result.start_costs[k], cost, rtol=1e-9)
        assert 1 <= result.start_steps[k] <= cfg.max_steps and 1 <= int(steps) <= cfg.max_steps


def _linear_steady(p):
    """A stand-in for the steady solve, linear in (area a, drag scale c) at wind (s, v): QUANTITIES =
    (s a, a + 100 c, 2 a - v, 10 c s, a v + c), converged (residual 0)."""
    import jax.numpy as jnp

    a, c = p.balloon.ref_area_m2, p.aero.cd_scale
    s, v = p.wind.speed_m_s, p.wind.vertical_m_s
    return jnp.stack([s * a, a + 100.0 * c, 2.0 * a - v, 10.0 * c * s, a * v + c]), 0.0 * s


def test_a_fit_of_a_linear_model_is_its_least_squares_solution_with_its_covariance(monkeypatch):
    """The fit's plumbing on a stand-in steady solve whose quantities are linear in the parameters
    (compiles in seconds): each target reads its own wind and quantity, a ratio divides by its ``over``
    wind's value (here the first one: index 0), a prior is one more residual; the optimum, the
    covariance (J^T J)^-1, the costs before and after, the starts and the at-bound flags are worked in
    numpy. The truth lies 0.6 below the area's upper bound (not at it: 1e-3 of the 550 range is 0.55)
    and 0.002 above the drag scale's lower one (at it: 0.0027)."""
    from scipy.stats import qmc

    monkeypatch.setattr(cal, "_steady_quantities", _linear_steady)
    base = preset("full", 4)
    truth = np.array([599.4, 0.302])
    a, c = truth
    w1, w2 = (5.0, 0.0), (10.0, 2.0)
    free = (cal.Free("balloon.ref_area_m2", 50.0, 600.0), cal.Free("aero.cd_scale", 0.3, 3.0, prior=(c, 0.1)))
    targets = (
        cal.Target("main", "steady_main_tension_n", w1, 5.0 * a, 10.0),
        cal.Target("offset", "steady_offset_m", w2, 2.0 * a - 2.0, 5.0),
        cal.Target("anchor", "steady_anchor_tension_n", w2, a + 100.0 * c, 2.0),
        cal.Target("pitch", "steady_pitch_deg", w2, 2.0 * a + c, 3.0),
        cal.Target("ratio", "steady_main_tension_n", w2, 1.9, 0.05, over=w1),  # 10 a / 5 a = 2: r = 2 always
    )
    cfg = cal.CalibrationConfig(free=free, targets=targets, starts=2, seed=1)

    def model(p):  # the targets' values at p = (a, c), by hand
        return np.array([5.0 * p[0], 2.0 * p[0] - 2.0, p[0] + 100.0 * p[1], 2.0 * p[0] + p[1], 2.0])

    sd = np.array([10.0, 5.0, 2.0, 3.0, 0.05])
    jac = np.array([[5.0, 0.0], [2.0, 0.0], [1.0, 100.0], [2.0, 1.0], [0.0, 0.0], [0.0, 1.0]])
    jac /= np.concatenate([sd, [0.1]])[:, None]  # d r / d p: the targets' rows, then the prior's
    nominal = np.array([get_path(base, f.path) for f in free], dtype=float)
    prob = cal.Problem(base, cfg)
    np.testing.assert_allclose(prob.nominal, nominal)
    np.testing.assert_allclose(np.asarray(prob.predictions(truth)[0]), model(truth), rtol=1e-12)

    result = cal.fit(base, cfg)
    np.testing.assert_allclose(result.values, truth, rtol=1e-9)
    np.testing.assert_allclose(result.jacobian, jac, rtol=1e-9, atol=1e-12)
    cov = np.linalg.inv(jac.T @ jac)
    se = np.sqrt(np.diag(cov))
    np.testing.assert_allclose(result.std_error, se, rtol=1e-9)
    np.testing.assert_allclose(result.correlation, cov / np.outer(se, se), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.before, model(nominal), rtol=1e-9)  # the first start: the nominal values
    np.testing.assert_allclose(result.after, model(truth), rtol=1e-9)
    r_before = np.concatenate([(model(nominal) - [t.value for t in targets]) / sd, [(nominal[1] - c) / 0.1]])
    assert result.cost_before == pytest.approx(0.5 * np.sum(r_before**2), rel=1e-9)
    assert result.cost_after == pytest.approx(0.5 * (0.1 / 0.05) ** 2, rel=1e-9)  # the ratio's, nothing else
    lhs = np.array([50.0, 0.3]) + np.array([550.0, 2.7]) * qmc.LatinHypercube(d=2, seed=1).random(1)[0]
    np.testing.assert_allclose(result.start_values, [nominal, lhs], rtol=1e-12)
    np.testing.assert_allclose(result.start_costs, result.cost_after, rtol=1e-9)  # both starts find it
    assert result.at_bound.tolist() == [False, True]
    assert result.converged and result.unidentified == [] and result.names == tuple(f.path for f in free)


def test_peak_and_mode_targets_read_their_own_runs_and_modes(monkeypatch):
    """Stand-ins for the time run and the linearisation: a run's peaks are simple functions of its
    wind, ramp and duration; the RHS Jacobian has two oscillatory blocks, alpha +- i beta. Each peak
    target reads its own run (runs of two durations) and quantity; a mode target follows the eigenvalue
    nearest its nominal one (-0.1 + 1.8119 i, not the unstable 0.1 +- 1.9119 i nearest its negative) to
    its period 2 pi / beta and damping ratio -alpha / |lambda|."""
    import types

    import jax.numpy as jnp

    def simulate(p, cfg):
        w = p.wind
        peaks = {
            "max_main_tension_n": 1000.0 * w.speed_m_s + w.ramp_s,
            "max_anchor_tension_n": 10.0 * w.vertical_m_s + w.start_s,
            "max_offset_m": cfg.duration_s + p.balloon.ref_area_m2,
            "min_knot_height_m": w.speed_m_s + 0.0 * cfg.duration_s,
        }
        return None, types.SimpleNamespace(**peaks), None

    def rhs_jacobian(p):
        b = p.balloon.ref_area_m2 / 100.0
        z = 0.0 * b
        rows = [[-0.1 + z, b, z, z], [-b, -0.1 + z, z, z], [z, z, 0.1 + z, b + 0.1], [z, z, -b - 0.1, 0.1 + z]]
        return jnp.array(rows), 0.0 * b

    monkeypatch.setattr(cal.sm, "simulate", simulate)
    monkeypatch.setattr(cal.stability, "steady_rhs_jacobian", rhs_jacobian)
    base = preset("full", 4)
    a = float(get_path(base, "balloon.ref_area_m2"))
    monkeypatch.setattr(cal, "_nominal_eigenvalue", lambda base, key: complex(-0.1, a / 100.0))
    run1, run2 = (
        {"start_s": 2.0, "ramp_s": 3.0, "duration_s": 20.0},
        {"start_s": 10.0, "ramp_s": 5.0, "duration_s": 30.0},
    )
    targets = (
        cal.Target("anchor", "peak_anchor_tension_n", (10.0, 1.0), 0.0, 1.0, **run1),
        cal.Target("main", "peak_main_tension_n", (8.0, 0.0), 0.0, 1.0, **run2),
        cal.Target("offset", "peak_offset_m", (8.0, 0.0), 0.0, 1.0, **run2),
        cal.Target("knot", "min_knot_height_m", (10.0, 1.0), 0.0, 1.0, **run1),
        cal.Target("damping", "mode_damping_ratio", (10.0, 0.0), 0.0, 1.0, mode="cable"),
        cal.Target("period", "mode_period_s", (10.0, 0.0), 0.0, 1.0, mode="cable"),
    )
    cfg = cal.CalibrationConfig(free=(cal.Free("balloon.ref_area_m2", 50.0, 600.0),), targets=targets)
    prob = cal.Problem(base, cfg)
    pred, resid = prob.predictions(np.array([a]))
    b = a / 100.0
    expected = [10.0 + 2.0, 8000.0 + 5.0, 30.0 + a, 10.0, 0.1 / np.hypot(0.1, b), 2.0 * np.pi / b]
    np.testing.assert_allclose(np.asarray(pred), expected, rtol=1e-12)
    assert np.asarray(resid).tolist() == [0.0]  # the mode's steady solve


def test_a_series_run_starts_steady_and_meets_each_record_sample_at_its_time(monkeypatch):
    """The series plumbing on stand-ins for the steady start, the run and its histories: the run reads
    the record's wind departures (a frozen field) at its save times, so the model's sample k sees the
    record's sample k; the mean wind is ramped in over one record step from t = 0; two series of one record
    share its run (one steady residual)."""
    import jax.numpy as jnp

    from balloonjax.model import turbulence

    def steady_state(q):
        return None, 0.0 * q.wind.speed_m_s

    def simulate(q, cfg, y0, *, t0, field):
        times = [t0 + k * cfg.output_dt_s for k in range(cfg.n_saves + 1)]
        u = jnp.stack([q.wind.speed_m_s + turbulence.at_time(field, t).value[0, 0] for t in times])
        w = q.wind
        return None, None, {"u": u, "ramp": w.ramp_s + 0.0 * u, "start": w.start_s + 0.0 * u}

    def history(frames, names):
        assert tuple(names) == cal.SERIES and set(names) <= set(cal.sm.HISTORIES)  # the run's own histories
        return {"main_tension_n": frames["u"], "pitch_deg": frames["ramp"], "knot_y_m": frames["start"]} | {
            k: 0.0 * frames["u"] for k in ("anchor_tension_n", "knot_x_downwind_m")
        }

    monkeypatch.setattr(cal.equilibrium, "steady_state", steady_state)
    monkeypatch.setattr(cal.sm, "simulate", simulate)
    monkeypatch.setattr(cal.sm, "history", history)
    wind = np.stack([np.array([8.0, 9.0, 7.5, 10.0, 8.5, 9.5]), np.zeros(6)], axis=1)
    series = tuple(cal.Series(q, q, 0.5, wind, np.zeros(6), 1.0) for q in ("main_tension_n", "pitch_deg", "knot_y_m"))
    cfg = cal.CalibrationConfig(free=(cal.Free("balloon.ref_area_m2", 50.0, 600.0),), targets=(), series=series)
    prob = cal.Problem(preset("full", 4), cfg, dt_s=0.01)
    pred, resid = prob.predictions(np.array([200.0]))
    np.testing.assert_allclose(np.asarray(pred[:6]), wind[:, 0], rtol=1e-12)  # sample k at (k + 1) x 0.5 s
    np.testing.assert_allclose(np.asarray(pred[6:]), [0.5] * 6 + [0.0] * 6)  # ramped in over 0.5 s from 0
    assert np.asarray(resid).tolist() == [0.0]


def test_a_nominal_above_its_upper_bound_starts_at_the_bound_and_the_fit_leaves_it(monkeypatch):
    """The area's nominal value (181 m^2) lies above its bounds [50, 150]: the one start is the bound
    (a finite coordinate just inside it, from which the fit moves), and the fit ends at the truth
    (120 m^2, 1.5), worked by hand: both targets met exactly."""
    monkeypatch.setattr(cal, "_steady_quantities", _linear_steady)
    a, c = 120.0, 1.5
    free = (cal.Free("balloon.ref_area_m2", 50.0, 150.0), cal.Free("aero.cd_scale", 0.3, 3.0))
    targets = (
        cal.Target("main", "steady_main_tension_n", (5.0, 0.0), 5.0 * a, 10.0),
        cal.Target("anchor", "steady_anchor_tension_n", (10.0, 2.0), a + 100.0 * c, 2.0),
    )
    result = cal.fit(preset("full", 4), cal.CalibrationConfig(free=free, targets=targets, starts=1))
    np.testing.assert_allclose(result.start_values, [[150.0, 1.0]])
    np.testing.assert_allclose(result.before, [5.0 * 150.0, 150.0 + 100.0], rtol=1e-6)
    np.testing.assert_allclose(result.values, [a, c], rtol=1e-9)
    assert result.cost_after < 1e-20 and result.start_steps[0] > 0


def test_a_mode_target_follows_the_slowest_oscillatory_mode_of_its_label_or_names_those_there(monkeypatch):
    """On stand-in modes (eigenvalues and their shares by label): a label's nominal eigenvalue is its
    slowest oscillatory one (Im > 0, least Im); a label with no oscillatory mode is refused in one line
    naming the oscillatory labels there (a non-oscillatory mode is not one)."""
    from balloonjax.errors import SimulationError

    lam = np.array([-0.1 + 2j, -0.1 - 2j, -0.3 + 0.5j, -0.3 - 0.5j, -0.05 + 1j, -0.05 - 1j, -5.0 + 0j])
    label = [2, 2, 1, 1, 2, 2, 0]  # cable_transverse, balloon_pitch, cable_transverse, balloon_translation
    share = np.eye(4)[label] * 0.7 + 0.075
    monkeypatch.setattr(cal.stability, "linearise", lambda p: {"a": p.wind.speed_m_s})
    monkeypatch.setattr(cal.stability, "state_layout", lambda p: None)
    monkeypatch.setattr(cal.stability, "modes_of", lambda lin, layout: {"lam": lam, "share": share})
    base = preset("full", 4)
    assert cal._nominal_eigenvalue(base, (10.0, 0.0, "cable_transverse")) == -0.05 + 1j
    assert cal._nominal_eigenvalue(base, (10.0, 0.0, "balloon_pitch")) == -0.3 + 0.5j
    with pytest.raises(SimulationError) as e:
        cal._nominal_eigenvalue(base, (10.0, 0.0, "cable_axial"))
    assert str(e.value) == (
        "mode target at wind (10, 0) m/s: no oscillatory cable_axial mode at the nominal parameters "
        "(oscillatory modes there: balloon_pitch, cable_transverse)"
    )


def test_the_python_defaults_of_a_target_and_a_calibration_are_the_file_defaults():
    from balloonjax.io import config

    table = {
        "system": {"preset": "full", "segments": 4},
        "wind": {"speed_m_s": [10.0]},
        "calibration": {
            "free": [{"path": "balloon.ref_area_m2", "bounds": [50.0, 600.0]}],
            "target": [
                {"quantity": "peak_main_tension_n", "wind": [10.0, 0.0], "value": 1e4, "sd": 10.0, "duration_s": 30.0}
            ],
        },
    }
    parsed = config.parse(table, "c.toml").calibration
    (t,) = parsed.targets
    assert t == cal.Target(t.name, "peak_main_tension_n", (10.0, 0.0), 1e4, 10.0, duration_s=30.0)
    assert (t.start_s, t.ramp_s) == (10.0, 10.0)  # the wind ramped in over 10 s from 10 s
    assert parsed == cal.CalibrationConfig(free=parsed.free, targets=parsed.targets)
    assert (parsed.starts, parsed.seed, parsed.max_steps) == (4, 0, 64)
