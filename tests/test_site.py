"""The site pipeline (docs/model.md §22) on a hand-made seed sweep: refusals naming the key, the
conditions gathered right, fatigue of known sines, the operating limit, and the files it writes."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from layout import capture, check_all

from balloonjax.errors import ConfigError, ParameterError
from balloonjax.io import site_report
from balloonjax.io.config.site import parse_site
from balloonjax.studies import climate as C
from balloonjax.studies import risk, seeds, site

SPEEDS = np.array([4.0, 8.0, 12.0])
INTENSITIES = np.array([0.05, 0.15])
N_SEEDS = 6
DT = 0.5


def _sweep(output_dt=DT, extra_axis=False):
    """A classified seed sweep by hand: tension utilisation 0.1 u + 10 i + seed / 100 (so the tension
    limit is passed from about 9 m/s at 5 %); main tension a 2 kN-range sine of 4 s on 10 kN."""
    t = np.arange(0.0, 120.0 + 1e-9, output_dt)
    u, i, s = np.meshgrid(SPEEDS, INTENSITIES, np.arange(N_SEEDS), indexing="ij")
    util = 0.1 * u + 10.0 * i * 0.0 + s / 100.0 + 0.5 * i
    dims = ("speed_m_s", "turbulence_intensity", seeds.SEED_DIM)
    zero = np.zeros(util.shape)
    data = {f"margin_{k}": (dims, 1.0 - util if k == "tension" else zero + 1.0) for k in risk.LIMITS}
    data["status"] = (dims, zero.astype(np.int8))
    data["ground_contact"] = (dims, zero)
    data["risk_class"] = (dims, risk.class_of(util, risk.RiskLimits()).astype(np.int8))
    data["peak_main_tension_n"] = (dims, 1e4 * (1.0 + util))
    data["peak_anchor_tension_n"] = (dims, 0.9e4 * (1.0 + util))
    data["peak_abs_offset_m"] = (dims, 10.0 * u + s)
    data["max_pitch_excursion_deg"] = (dims, zero + 1.0)
    data["min_knot_height_m"] = (dims, zero + 990.0)
    data["max_snap_tension_n"] = (dims, zero)
    data["slack_time_s"] = (dims, zero)
    wave = 1e4 - 1e3 * np.cos(2 * np.pi * t / 4.0)
    data["history_main_tension_n"] = (dims + ("time_s",), np.broadcast_to(wave, util.shape + t.shape).copy())
    data["history_anchor_tension_n"] = (dims + ("time_s",), 0.9 * data["history_main_tension_n"][1])
    coords = {
        "speed_m_s": SPEEDS,
        "turbulence_intensity": INTENSITIES,
        seeds.SEED_DIM: np.arange(N_SEEDS, dtype=float),
        "time_s": t,
    }
    ds = xr.Dataset(data, coords=coords)
    if extra_axis:
        ds = xr.concat([ds, ds], dim="vertical_m_s").assign_coords(vertical_m_s=[0.0, 2.0])
    return ds


TABLE = {"speeds_m_s": [4.0, 8.0, 12.0], "probabilities": [0.5, 0.3, 0.2], "intensity": 0.05}


def test_the_site_pipeline_on_a_hand_made_sweep(tmp_path, monkeypatch):
    cfg = parse_site({"climate": TABLE, "fatigue": {"m": 3.0, "a_d": 1e-3}}, "t.toml")
    limits = risk.RiskLimits()
    out = site.site_dataset(_sweep(), cfg, limits, 0.1)
    a = out.attrs
    # within limits: u = 0.1 U + 0.025 + seed/100 < 1: all 6 seeds at 4 and 8 m/s, none at 12 m/s (5 %)
    np.testing.assert_array_equal(out["seeds_within_limits"].sel(turbulence_intensity=0.05).values, [6, 6, 0])
    hand = 0.5 * 6 / 6 + 0.3 * 6 / 6 + 0.2 * 0 / 6
    assert a["operability"] == pytest.approx(hand, rel=1e-12) and a["uncovered_mass"] == pytest.approx(0.0)
    assert a["downtime_share_tension"] == pytest.approx(1.0) and a["downtime_share_offset"] == 0.0
    # P90 over 6 seeds (the 6th: seed 5) crosses 1 where 0.1 U + 0.025 + 0.05 = 1: U = 9.25 m/s
    assert a["operating_limit_m_s"] == pytest.approx(9.25, abs=0.01)
    # fatigue: 120 s of a 2 kN-range sine of 4 s, trough to trough: 30 cycles (Miner by hand), scaled to a
    # 600 s period
    per_period = 30 * (2e3 / limits.breaking_load_n) ** 3 / 1e-3 * 600.0 / 120.0
    cyc = C.cycles(_sweep()["history_main_tension_n"].values[0, 0, 0])
    np.testing.assert_allclose(
        out["main_tension_n_damage_per_period"].sel(turbulence_intensity=0.05), per_period, rtol=1e-12
    )
    assert a["main_tension_n_annual_damage"] == pytest.approx(C.Climate().periods_per_year * per_period, rel=1e-12)
    assert a["main_tension_n_life_years"] == pytest.approx(1.0 / a["main_tension_n_annual_damage"])
    assert out["main_tension_n_cycles"].sum(("main_tension_n_range_bin", "main_tension_n_mean_bin")).values[
        0, 0
    ] == pytest.approx(cyc[:, 2].sum() * 5.0)
    levels = out["peak_main_tension_n_return_level"].values
    assert np.all(np.diff(levels) > 0)
    assert np.all(out["peak_main_tension_n_return_level_lo"].values <= levels + 1e-6)
    figures = capture(monkeypatch, write=True)
    paths = site_report.write_site("t.toml", tmp_path, out, cfg, tmp_path)
    check_all(figures)  # return levels, operability, contour, damage (tests/layout.py)
    assert {p.name for p in paths} == {
        "climate.nc",
        "climate.csv",
        "climate.md",
        "return_levels.png",
        "operability.png",
        "contour.png",
        "damage.png",
    }
    table = pd.read_csv(tmp_path / "climate.csv")
    assert len(table) == 6 and "seeds_within_limits" in table
    text = (tmp_path / "climate.md").read_text()
    assert f"{a['operability']:.4f}" in text and "9.25 m/s" in text


def test_the_design_condition_is_the_largest_response_on_the_contour_inside_the_sweep():
    # the hand-made sweep's peak tension is 1e4 (1 + 0.1 U + 0.5 I + seed / 100): each condition's Gumbel fit
    # (method of moments) of the same seed spread, its P90 linear in (U, I), which bilinear interpolation
    # keeps exactly; so the design level is the largest of that plane over the contour points inside the sweep
    climate = {
        "weibull_k": 2.0,
        "weibull_a_m_s": 3.0,
        "intensity_model": "lognormal",
        "intensity": 0.1,
        "intensity_sd": 0.03,
        "contour_years": 1.0,
    }
    out = site.site_dataset(_sweep(), parse_site({"climate": climate}, "t.toml"), risk.RiskLimits(), 0.1)
    seed_part = 1e4 * np.arange(N_SEEDS) / 100.0
    beta = seed_part.std(ddof=1) * np.sqrt(6.0) / np.pi
    p90 = seed_part.mean() - 0.5772156649015329 * beta - beta * np.log(-np.log(site.DESIGN_FRACTILE))
    u, i = out["contour_speed_m_s"].values, out["contour_intensity"].values
    inside = (u >= SPEEDS[0]) & (u <= SPEEDS[-1]) & (i >= INTENSITIES[0]) & (i <= INTENSITIES[-1])
    assert 0 < inside.sum() < u.size  # the contour leaves the sweep: those points are not extrapolated
    plane = 1e4 * (1.0 + 0.1 * u + 0.5 * i) + p90
    along = out["peak_main_tension_n_design_contour"].values
    np.testing.assert_allclose(along[inside], plane[inside], rtol=1e-12)
    assert np.isnan(along[~inside]).all()
    k = np.argmax(np.where(inside, plane, -np.inf))
    a = out.attrs
    assert a["peak_main_tension_n_design_level"] == pytest.approx(plane[k], rel=1e-12)
    assert (a["peak_main_tension_n_design_speed_m_s"], a["peak_main_tension_n_design_intensity"]) == (u[k], i[k])
    assert a["contour_points_covered"] == inside.sum()


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"speeds_m_s": [4.0, 8.0], "probabilities": [0.5, 0.4]}, "climate.probabilities"),
        ({"weibull_k": -2.0, "weibull_a_m_s": 8.0}, "climate.weibull_k"),
        ({"weibull_k": 2.0}, "climate.weibull_a_m_s"),
        ({"speeds_m_s": [8.0, 4.0], "probabilities": [0.5, 0.5]}, "climate.speeds_m_s"),
        ({"weibull_k": 2.0, "weibull_a_m_s": 8.0, "speeds_m_s": [4.0], "probabilities": [1.0]}, "climate"),
        ({"weibull_k": 2.0, "weibull_a_m_s": 8.0, "intensity_model": "kaimal"}, "climate.intensity_model"),
        ({"weibull_k": 2.0, "weibull_a_m_s": 8.0, "intensity": 1.5}, "climate.intensity"),
        ({"weibull_k": 2.0, "weibull_a_m_s": 8.0, "hours": 10.0}, "climate.hours"),
        ({"means_csv": "nowhere.csv"}, "climate.means_csv"),
        ({"weibull_k": 2.0, "weibull_a_m_s": 8.0, "intensity_sd": 0.03}, "climate.intensity_sd"),  # not lognormal
        ({"weibull_k": 2.0, "weibull_a_m_s": 8.0, "probabilities": [1.0]}, "climate.probabilities"),
    ],
)
def test_bad_climate_input_is_refused_in_one_line_naming_the_key(table, key):
    with pytest.raises(ConfigError) as e:
        parse_site({"climate": table}, "t.toml")
    assert f"{key} = " in str(e.value) and "\n" not in str(e.value)


def test_a_t_n_slope_that_is_not_positive_is_refused():
    with pytest.raises(ConfigError, match="fatigue.m = 0"):
        parse_site({"climate": TABLE, "fatigue": {"m": 0}}, "t.toml")
    with pytest.raises(ConfigError, match="fatigue.range_bins = 0.5"):
        parse_site({"climate": TABLE, "fatigue": {"range_bins": 0.5}}, "t.toml")


def test_sweeps_the_climate_cannot_weight_are_refused():
    cfg = parse_site({"climate": TABLE}, "t.toml")
    with pytest.raises(ParameterError, match="no turbulence seeds"):
        site.site_dataset(_sweep().isel({seeds.SEED_DIM: 0}), cfg, risk.RiskLimits(), 0.1)
    with pytest.raises(ParameterError, match="vertical_m_s"):
        site.site_dataset(_sweep(extra_axis=True), cfg, risk.RiskLimits(), 0.1)
    with pytest.raises(ParameterError, match="output_dt_s = 2"):
        site.site_dataset(_sweep(output_dt=2.0), cfg, risk.RiskLimits(), 0.1)
    far = parse_site({"climate": {"speeds_m_s": [30.0], "probabilities": [1.0], "intensity": 0.05}}, "t.toml")
    with pytest.raises(ParameterError, match="none of the climate's probability"):
        site.site_dataset(_sweep(), far, risk.RiskLimits(), 0.1)


def test_measured_means_make_the_table(tmp_path):
    csv = tmp_path / "means.csv"
    csv.write_text("time,speed_m_s\n0,3.2\n1,3.7\n2,8.1\n3,12.9\n")
    cfg = parse_site(
        {"climate": {"means_csv": "means.csv", "means_bin_m_s": 2.0, "intensity": 0.05}}, "t.toml", tmp_path
    )
    assert cfg.climate.speeds_m_s == (3.0, 9.0, 13.0) and cfg.climate.probabilities == (0.5, 0.25, 0.25)


def test_the_climate_command_reads_a_finished_sweep_and_names_what_is_missing(tmp_path, capsys):
    from balloonjax import cli
    from balloonjax.io import results

    sweep_dir = tmp_path / "run"
    sweep_dir.mkdir()
    (sweep_dir / "sweep.toml").write_text(
        '[system]\npreset = "full"\nsegments = 4\n[integration]\ndt_s = 0.01\nduration_s = 20.0\n'
        '[axes]\n"wind.speed_m_s" = [4.0, 8.0, 12.0]\n"wind.turbulence_intensity" = [0.05, 0.15]\n'
        '[wind]\nkind = "turbulence"\nstart_s = 2.0\nramp_s = 5.0\n[wind.turbulence]\nintensity = 0.1\nseeds = 6\n'
    )
    climate = tmp_path / "site.toml"
    climate.write_text("[climate]\nspeeds_m_s = [4.0, 8.0, 12.0]\nprobabilities = [0.5, 0.3, 0.2]\nintensity = 0.05\n")
    assert cli.main(["climate", str(climate), "--sweep", str(sweep_dir)]) == 2  # no results yet
    assert "neither results.nc nor results.zarr" in capsys.readouterr().err
    results.write_netcdf(_sweep(), sweep_dir / "results.nc")
    # (no report.html: the hand-made sweep holds only what the climate reads, not a whole sweep's output)
    assert cli.main(["climate", str(climate), "--sweep", str(sweep_dir), "--no-report"]) == 0
    assert "operability 0.8000" in capsys.readouterr().out  # by hand: 0.5 + 0.3 of the climate within
    assert (sweep_dir / "climate.md").is_file() and (sweep_dir / "climate.nc").is_file()
    assert cli.main(["climate", str(climate)]) == 2  # no sweep in the file and no --sweep
    assert "--sweep DIR" in capsys.readouterr().err


FATIGUE_SWEEP = {
    "system": {"preset": "full", "segments": 4},
    "integration": {"dt_s": 0.01, "duration_s": 100.0, "output_dt_s": 0.5},
    "wind": {
        "kind": "turbulence",
        "speed_m_s": [6.0, 10.0],
        "ramp_s": 5.0,
        "start_s": 2.0,
        "turbulence": {"intensity": 0.1, "seeds": 3, "dt_s": 0.1},
    },
    "mechanism": {"enabled": False},
    "climate": {"weibull_k": 2.0, "weibull_a_m_s": 4.0, "intensity": 0.1},
}


@pytest.mark.slow  # a 6-scenario turbulent sweep of 100 s: ~20 s
def test_fatigue_counted_where_each_chunk_ran_equals_the_count_of_the_histories(tmp_path):
    from balloonjax import api
    from balloonjax.io.store import ZarrStore
    from balloonjax.studies import sweep

    cfg = api.load(FATIGUE_SWEEP)
    assert cfg.sweep.fatigue is not None  # a sweep file with [climate] counts per chunk
    ds = api.run_sweep(cfg, chunk=4, out_dir=tmp_path / "o")  # 2 chunks, each saved and read back
    w = cfg.sweep.params.wind
    args = (cfg.risk, 0.1, site.transient_of(w))
    chunked = site.site_dataset(ds, cfg.site, *args)
    counts = [k for k in ds.data_vars if k.startswith("fatigue_")]
    from_histories = site.site_dataset(ds.drop_vars(counts), cfg.site, *args)
    assert chunked.attrs["fatigue_counted_per_chunk"] == 1 and from_histories.attrs["fatigue_counted_per_chunk"] == 0
    for name in site.FATIGUE_HISTORIES:
        k = f"{name}_damage_per_period"
        np.testing.assert_array_equal(chunked[k].values, from_histories[k].values, err_msg=k)
        k = f"{name}_cycles"  # kept in float32 by the chunk
        np.testing.assert_allclose(chunked[k].values, from_histories[k].values, rtol=1e-6, err_msg=k)
        assert chunked.attrs[f"{name}_life_years"] == from_histories.attrs[f"{name}_life_years"]
    assert float(chunked["main_tension_n_cycles"].sum()) > 0
    # a climate file with another T-N curve counts the histories again; without histories it is refused
    other = dataclasses.replace(cfg.site, fatigue=C.Fatigue(m=5.0, a_d=1e-3))
    again = site.site_dataset(ds, other, *args)
    assert again.attrs["fatigue_counted_per_chunk"] == 0  # the chunks' counts are there, but not of this curve
    np.testing.assert_array_equal(
        again["main_tension_n_cycles"].values,
        site.site_dataset(ds.drop_vars(counts), other, *args)["main_tension_n_cycles"].values,
    )
    # a climate whose period is 300 s: the chunks' counts are rescaled, as the histories' would be
    half = dataclasses.replace(cfg.site, climate=dataclasses.replace(cfg.site.climate, period_s=300.0))
    a, b = site.site_dataset(ds, half, *args), site.site_dataset(ds.drop_vars(counts), half, *args)
    assert a.attrs["fatigue_counted_per_chunk"] == 1
    np.testing.assert_allclose(a["main_tension_n_damage_per_period"], b["main_tension_n_damage_per_period"], rtol=1e-12)
    np.testing.assert_allclose(
        a["main_tension_n_damage_per_period"], 0.5 * chunked["main_tension_n_damage_per_period"], rtol=1e-12
    )
    bare = ds.drop_vars([k for k in ds.data_vars if k.startswith("history_")])
    with pytest.raises(ParameterError, match="counted its cycles with"):
        site.site_dataset(bare, other, *args)
    # the Zarr store (a Dask sweep's) keeps the counts as a worker made them
    with ZarrStore(tmp_path / "z", cfg.sweep, 4) as store:
        sweep.compute(cfg.sweep, chunk=4, devices=1, store=store)
        lazy = store.flat()
    flat = sweep.compute(cfg.sweep, chunk=4, devices=1)
    for k in ("f_damage_main_tension_n", "f_cycles_anchor_tension_n"):
        np.testing.assert_allclose(np.asarray(lazy[k]), flat[k], rtol=1e-12, err_msg=k)


def test_the_empirical_return_levels_are_the_share_of_seeds_above_each_level_summed_over_the_climate():
    # by definition: per condition the share of its ok seeds above x, weighted by the climate (long_term_mean),
    # the T-year level the smallest maximum whose exceedance falls below 1 / (T N); ties and NaN seeds included
    climate = parse_site(
        {
            "climate": {
                "weibull_k": 2.0,
                "weibull_a_m_s": 6.0,
                "intensity_model": "lognormal",
                "intensity": 0.1,
                "intensity_sd": 0.02,
            }
        },
        "t.toml",
    ).climate
    rng = np.random.default_rng(1)
    grid = C.Grid(np.linspace(2.0, 24.0, 8), np.array([0.05, 0.1, 0.15, 0.2, 0.27]))
    maxima = 1e4 + 1e3 * rng.gumbel(size=(8, 5, 8)) + 500.0 * grid.speeds_m_s[:, None, None]
    maxima[0, 0, 3], maxima[2, 1, :], maxima[3, 3, 2] = np.nan, np.nan, maxima[3, 3, 5]
    levels = np.unique(maxima[np.isfinite(maxima)])
    finite = np.isfinite(maxima)
    share = np.stack(
        [np.sum((maxima > x) & finite, axis=-1) / np.maximum(finite.sum(axis=-1), 1) for x in levels], axis=-1
    )
    per_period = C.long_term_mean(climate, grid, share)
    want = np.full(site.CURVE_YEARS.size, np.nan)
    for j, y in enumerate(site.CURVE_YEARS):
        above = np.flatnonzero(per_period >= 1.0 / (y * climate.periods_per_year))
        if above.size and above[-1] + 1 < levels.size - 1:
            want[j] = levels[above[-1] + 1]
    got = site._empirical_levels(climate, grid, maxima, site.CURVE_YEARS)
    assert np.isfinite(got).sum() >= 10
    np.testing.assert_array_equal(got, want)
