"""Assumptions as uncertain inputs (docs/model.md §21): the [assumptions] table, the Latin hypercube as one
axis of the compiled sweep, and the spread, ranking and flip of the class against closed forms."""

import numpy as np
import pytest
import xarray as xr

import balloonjax as bj
from balloonjax import api
from balloonjax.io import config
from balloonjax.io.config import ConfigError
from balloonjax.model.params import get_path, replace_paths
from balloonjax.studies import assumptions, labels, risk, sweep
from balloonjax.studies.assumptions import AssumptionsConfig

TINY = {
    "system": {"preset": "full", "segments": 4},
    "integration": {"dt_s": 0.01, "duration_s": 20.0, "output_dt_s": 0.5},
    "wind": {"speed_m_s": [12.0], "start_s": 2.0, "ramp_s": 5.0},
}


def _with(table, **extra):
    return {**TINY, "assumptions": table, **extra}


@pytest.mark.parametrize(
    ("table", "key", "words"),
    [
        ({"method": "lhs", "samples": 4, "retardation": [0.0, 1e-3]}, "assumptions.'retardation'", "unknown key"),
        ({"cable.nope": [0.0, 1.0]}, "assumptions.'cable.nope'", "unknown field"),
        ({"cable.diameter_m": "documented"}, "assumptions.'cable.diameter_m'", "no documented range"),
        ({"aero.cable_normal_cd": [1.3, 1.0]}, "assumptions.'aero.cable_normal_cd'", "upper < lower"),
        ({"balloon.gas_inertia_factor": [-1.0, 1.0]}, "assumptions.'balloon.gas_inertia_factor'", "outside"),
        ({"aero.cable_normal_cd": 1.1}, "assumptions.'aero.cable_normal_cd'", "[low, high]"),
        ({"wind.vertical_ratio": "documented"}, "assumptions.'wind.vertical_ratio'", "turbulence"),
        ({"method": "grid", "aero.cable_normal_cd": [1.1, 1.1]}, "assumptions.'aero.cable_normal_cd'", "zero range"),
        ({"method": "mc", "aero.cable_normal_cd": [1.0, 1.2]}, "assumptions.method", "must be one of"),
        ({"samples": 1, "aero.cable_normal_cd": [1.0, 1.2]}, "assumptions.samples", ">= 2"),
        ({"method": "lhs"}, "assumptions", "samples nothing"),
    ],
)
def test_bad_assumption_tables_are_refused_in_one_line_naming_the_key(table, key, words):
    with pytest.raises(ConfigError) as e:
        config.parse(_with(table), "t.toml")
    msg = str(e.value)
    assert key in msg and words in msg and "\n" not in msg


def test_a_sampled_field_that_is_also_an_axis_is_refused():
    data = {
        **TINY,
        "wind": {"start_s": 2.0, "ramp_s": 5.0},
        "axes": {"wind.speed_m_s": [12.0], "aero.cable_normal_cd": [1.0, 1.2]},
    }
    with pytest.raises(ConfigError, match="also an .axes. axis"):
        config.parse({**data, "assumptions": {"aero.cable_normal_cd": [1.0, 1.3]}}, "t.toml")


def test_the_latin_hypercube_fills_each_stratum_once_and_each_sample_sets_its_fields():
    cfg = config.parse(
        _with({"samples": 10, "seed": 3, "aero.cable_normal_cd": "documented", "balloon.ref_area_m2": "documented"}),
        "t.toml",
    )
    spec = cfg.sweep
    area = float(get_path(api.load(TINY).sweep.params, "balloon.ref_area_m2"))
    assert dict((p, (lo, hi)) for p, lo, hi in cfg.assumptions.ranges) == {
        "aero.cable_normal_cd": (1.0, 1.3),
        "balloon.ref_area_m2": pytest.approx((0.8 * area, 1.2 * area)),  # a relative range: x the system's own
    }
    samples = dict(spec.samples)
    for path, lo, hi in cfg.assumptions.ranges:
        u = (np.asarray(samples[path]) - lo) / (hi - lo)
        assert np.all((u >= 0) & (u < 1))
        np.testing.assert_array_equal(np.sort(np.floor(u * 10)), np.arange(10))  # one sample per tenth: an LHS
    assert spec.axes[-1].path == sweep.SAMPLE_AXIS and spec.axes[-1].values == tuple(float(i) for i in range(10))
    for row in sweep.grid(spec)[[0, 7]]:
        p = sweep.scenario_params(spec, row)
        i = int(row[-1])
        for path in samples:
            assert float(get_path(p, path)) == samples[path][i]
    other = config.parse(_with({"samples": 10, "seed": 4, "aero.cable_normal_cd": "documented"}), "t.toml")
    assert (
        other.sweep.config_hash()
        != config.parse(
            _with({"samples": 10, "seed": 3, "aero.cable_normal_cd": "documented"}), "t.toml"
        ).sweep.config_hash()
    )


def test_a_grid_of_assumptions_is_one_axis_each():
    cfg = config.parse(_with({"method": "grid", "samples": 3, "aero.cable_normal_cd": [1.0, 1.2]}), "t.toml")
    assert cfg.sweep.axis("aero.cable_normal_cd").values == (1.0, 1.1, 1.2) and cfg.sweep.samples == ()


def _synthetic(values: dict[str, np.ndarray], u: np.ndarray) -> xr.Dataset:
    """A classified sweep by hand: conditions (speed) x samples, the tension limit's utilisation ``u``."""
    dims = ("speed_m_s", assumptions.SAMPLE_DIM)
    zeros = np.zeros(u.shape)
    data = {f"margin_{k}": (dims, 1.0 - u if k == "tension" else zeros + 1.0) for k in risk.LIMITS}
    data["ground_contact"] = (dims, zeros)
    data["status"] = (dims, zeros.astype(np.int8))
    data["risk_class"] = (dims, zeros.astype(np.int8))
    coords = {
        "speed_m_s": np.arange(u.shape[0], dtype=float),
        assumptions.SAMPLE_DIM: np.arange(u.shape[1], dtype=float),
    }
    coords.update({labels.sample_name(p): (assumptions.SAMPLE_DIM, v) for p, v in values.items()})
    return xr.Dataset(data, coords=coords)


def test_a_case_built_to_flip_at_a_known_value_is_reported_flipping_there():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 10.0, 25)  # u = x / 8.5: caution from x = 6.8, unsafe from x = 8.5 (caution 0.8)
    noise = rng.uniform(0.0, 1.0, 25)  # a second assumption with no effect
    cfg = AssumptionsConfig(ranges=(("aero.cable_normal_cd", 0.0, 10.0), ("aero.rate_factor", 0.0, 1.0)))
    u = np.stack([x / 8.5, np.minimum(x, 6.0) / 8.5])  # condition 1 never leaves safe
    st = assumptions.statistics(
        _synthetic({"aero.cable_normal_cd": x, "aero.rate_factor": noise}, u), cfg, risk.RiskLimits()
    )
    c0, c1 = st.isel(speed_m_s=0), st.isel(speed_m_s=1)
    assert int(c0["top_assumption"]) == 0 and float(c0["rank_correlation"][0]) == pytest.approx(1.0)
    assert abs(float(c0["rank_correlation"][1])) < 0.5
    # three classes along x: no single flip; one threshold each when the classes are two
    assert np.isnan(float(c0["flip_value"]))
    shares = dict(zip(risk.CLASSES, c0["class_share"].values, strict=True))
    assert shares["unsafe"] == pytest.approx(np.mean(x >= 8.5)) and shares["safe"] == pytest.approx(np.mean(x < 6.8))
    two = np.stack([np.maximum(x, 7.0) / 8.5] * 2)  # caution below 8.5, unsafe above
    st2 = assumptions.statistics(
        _synthetic({"aero.cable_normal_cd": x, "aero.rate_factor": noise}, two), cfg, risk.RiskLimits()
    )
    flip = float(st2["flip_value"][0])
    below, above = np.max(x[x < 8.5]), np.min(x[x >= 8.5])
    assert below < flip < above and flip == pytest.approx(0.5 * (below + above))
    assert (
        risk.CLASSES[int(st2["class_below_flip"][0])] == "caution"
        and risk.CLASSES[int(st2["class_above_flip"][0])] == "unsafe"
    )
    assert int(c1["class_share"].sel(risk_class_name="safe")) == 1 and np.isnan(float(c1["flip_value"]))


def test_a_zero_range_gives_zero_spread_in_a_real_sweep():
    ds = api.run_sweep(_with({"samples": 3, "aero.cable_normal_cd": [1.15, 1.15]}))
    cfg = api.load(_with({"samples": 3, "aero.cable_normal_cd": [1.15, 1.15]}))
    st = assumptions.statistics(ds, cfg.assumptions, cfg.risk).isel(speed_m_s=0, ramp_s=0, vertical_m_s=0)
    assert float(st["utilisation_min"]) == float(st["utilisation_max"]) > 0
    assert np.isnan(float(st["rank_correlation"][0])) and int(st["top_assumption"]) == -1
    # the samples run as one axis of the same compiled call: each equals the base run with that value
    base = api.run_sweep({**TINY, "system": {**TINY["system"], "aero": {"cable_normal_cd": 1.15}}})
    np.testing.assert_allclose(
        ds["peak_main_tension_n"].values.ravel(), float(base["peak_main_tension_n"].values.ravel()[0]), rtol=1e-12
    )


def test_documented_ranges_are_valid_for_both_presets():
    for p in (bj.full_system(4), bj.scaled_system(4)):
        for path in assumptions.RANGES:
            lo, hi = assumptions.documented_range(path, float(get_path(p, path)))
            assert lo < hi
            for x in (lo, hi):  # both ends are values the field accepts
                assert float(get_path(replace_paths(p, {path: x}), path)) == x


def test_an_assumption_sweep_writes_its_table_plot_and_summary(tmp_path, monkeypatch):
    import pandas as pd
    from layout import assert_legends_off_panels, capture, check_all

    from balloonjax.io import report, results

    data = _with({"samples": 4, "aero.cable_normal_cd": [1.0, 1.3], "aero.cable_friction_cd": "documented"})
    cfg = api.load(data)
    ds = api.run_sweep(cfg)
    figures = capture(monkeypatch)
    report.write_sweep(cfg, ds, tmp_path)
    table = pd.read_csv(tmp_path / "assumptions.csv")
    assert len(table) == 1 and {"rho_aero_cable_normal_cd", "rho_aero_cable_friction_cd", "share_unsafe"} <= set(table)
    u = assumptions.worst_utilisation(ds).values.ravel()
    assert table["utilisation_max"][0] == pytest.approx(u.max(), rel=1e-5)
    assert table["rho_aero_cable_normal_cd"][0] > 0.9  # more cable drag, more tension at 12 m/s
    text = (tmp_path / "summary.md").read_text()
    assert "## Assumptions" in text and "Latin hypercube of 4 samples" in text
    fig = figures["assumptions.png"]
    assert len([a for a in fig.axes if a.get_visible()]) == 2
    assert fig.legends
    assert_legends_off_panels(fig, "assumptions.png")
    check_all(figures)  # assumptions.png, and the maps and histories beside it
    back = results.open_results(results.write_netcdf(ds, tmp_path / "again.nc"))
    np.testing.assert_array_equal(
        back[labels.sample_name("aero.cable_normal_cd")].values, dict(cfg.sweep.samples)["aero.cable_normal_cd"]
    )


def test_partial_rank_correlation_credits_only_the_assumption_that_acts():
    rng = np.random.default_rng(2)
    a = rng.uniform(size=40)
    b = a + 0.3 * rng.uniform(size=40)  # correlated with a by construction, no effect of its own
    c = rng.uniform(size=40)
    y = a - 0.5 * c  # rising in a, falling in c
    prcc = assumptions.partial_rank_correlation(np.column_stack([a, b, c]), y)
    from scipy import stats

    assert stats.spearmanr(b, y).statistic > 0.6  # a plain rank correlation credits b with a's effect
    assert prcc[0] > 0.7 and prcc[2] < -0.9 and abs(prcc[1]) < 0.15
    assert np.isnan(assumptions.partial_rank_correlation(np.column_stack([a, np.ones(40)]), y)[1])  # constant column
