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
    assert cli.main(["calibrate", str(toml), "--out", str(out), "--no-progress"]) == 0
    for name in ("calibration.json", "residuals.csv", "fitted.toml", "summary.md", "residuals.png"):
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
    assert "cost" in capsys.readouterr().out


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
