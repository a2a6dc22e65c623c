"""report.html (docs/model.md §23) opened in a real headless Chromium driven by Playwright: it loads
from disk with no console error and no network request; the risk maps hold one cell per grid point;
hovering a cell shows results.nc's numbers for it; clicking it shows its histories; a menu changes
the map; tables sort. `balloonjax report` rebuilds the page without touching the other files and
refuses a damaged directory in one line. A machine without Chromium skips the browser tests with a
message saying how to install it; CI fails instead (it must not skip them)."""

import hashlib
import json
import os
import re
import shutil
from pathlib import Path

import matplotlib.image
import numpy as np
import pandas as pd
import pytest
import xarray as xr
from test_cli import TINY

from balloonjax import api, cli
from balloonjax.io import html, page_sweep, report, results
from balloonjax.studies import calibration, risk, seeds

CHROMIUM = os.environ.get("BALLOONJAX_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
INSTALL = "install Debian's chromium (apt-get install chromium) and playwright (pip install -e '.[test]'); .ci/run does"
SHOTS = Path(os.environ.get("BALLOONJAX_SCREENSHOTS", "")) if os.environ.get("BALLOONJAX_SCREENSHOTS") else None
HISTORIES = 8  # of the fixture's 18 scenarios: some clicks find no history on the page

SYSTEM = '[system]\npreset = "full"\nsegments = 4\n'  # the tiny system of every study here
# test_cli's 4-segment, 20 s system, its histories every 0.1 s (several samples per map-click check)
SWEEP_TOML = (
    TINY.replace("output_dt_s = 0.5", "output_dt_s = 0.1")
    + """
[wind]
kind = "turbulence"
speed_m_s = [6.0, 10.0, 14.0]
vertical_m_s = [-2.0, 0.0]
ramp_s = 5.0
start_s = 2.0
[wind.turbulence]
intensity = 0.15
seeds = 3
dt_s = 0.1
[risk]
max_offset_m = 40.0
[mechanism]
enabled = false
"""
)


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    if CHROMIUM is None or sync_playwright is None:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the browser tests: {INSTALL}")
        pytest.skip(f"no headless browser: {INSTALL}")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=list(html.CHROMIUM_FLAGS))
        yield b
        b.close()


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """A real 18-scenario seed sweep (3 speeds x 2 vertical winds x 3 seeds) and its report.html."""
    d = tmp_path_factory.mktemp("page")
    toml = d / "sweep.toml"
    toml.write_text(SWEEP_TOML)
    out = d / "out"
    argv = ["sweep", str(toml), "--out", str(out), "--no-progress", "--max-histories", str(HISTORIES)]
    assert cli.main(argv) == 0
    return out


class Opened:
    """A page open in the browser, with what it logged and asked the network for."""

    def __init__(self, browser, path: Path, shot: str | None = None):
        self.page = browser.new_page(viewport={"width": 1300, "height": 900})
        self.errors, self.requests = [], []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.goto(path.resolve().as_uri(), wait_until="load")
        self.page.wait_for_function("document.body.dataset.ready === '1'", timeout=30_000)
        if shot:
            target = (SHOTS or path.parent) / f"{shot}.png"
            target.parent.mkdir(parents=True, exist_ok=True)
            self.page.screenshot(path=str(target), full_page=True)
            self.shot = target

    def js(self, expression: str, arg=None):
        return self.page.evaluate(expression, arg)

    def cell_point(self, map_id: str, x: float, y: float) -> tuple[float, float]:
        """Page pixels of the data point (x, y) of a map (Plotly's axes map data to pixels)."""
        return tuple(
            self.js(
                """([id, x, y]) => { const gd = document.getElementById(id); gd.scrollIntoView();
                   const r = gd.getBoundingClientRect(), L = gd._fullLayout;
                   return [r.left + L.xaxis._offset + L.xaxis.d2p(x), r.top + L.yaxis._offset + L.yaxis.d2p(y)]; }""",
                [map_id, x, y],
            )
        )

    def choose(self, div_id: str, k: int, then: str) -> None:
        """Open the figure's menu and choose its k-th entry (Plotly's own buttons), then wait for ``then``."""
        self.page.locator(f"#{div_id} .updatemenu-header-group").click()
        self.page.locator(f"#{div_id} .updatemenu-dropdown-button").nth(k).click()
        self.page.wait_for_function(then, timeout=5_000)

    def click(self, map_id: str, x: float, y: float) -> None:
        """Hover the cell first: Plotly sends a click for the point under its hover label."""
        self.hover_text(map_id, x, y)
        self.page.wait_for_timeout(350)  # two clicks within Plotly's doubleClickDelay (300 ms) are a double click
        self.page.mouse.click(*self.cell_point(map_id, x, y))

    def hover_text(self, map_id: str, x: float, y: float) -> str:
        label = f"#{map_id} .hoverlayer .hovertext"
        self.page.mouse.move(0, 0)  # off the figure: the last label goes, so the next one read is new
        self.page.wait_for_selector(label, state="detached", timeout=5_000)
        self.page.mouse.move(*self.cell_point(map_id, x, y))
        self.page.wait_for_selector(f"#{map_id} .hoverlayer .hovertext", timeout=5_000)
        return self.js(  # one line per tspan of the hover label
            f"Array.from(document.querySelectorAll('#{map_id} .hoverlayer .hovertext tspan.line'))"
            ".map(t => t.textContent).join('\\n')"
        )


def _results(out: Path) -> xr.Dataset:
    return results.open_results(out / "results.nc")


def _scenario(ds: xr.Dataset, i: int) -> dict:
    dims = list(ds["risk_class"].dims)
    idx = np.unravel_index(i, [ds.sizes[d] for d in dims])
    return {d: int(j) for d, j in zip(dims, idx, strict=True)}


def test_the_sweep_page_opens_offline_with_no_error(browser, sweep_dir):
    page = sweep_dir / html.PAGE_NAME
    text = page.read_text()
    assert "<script src" not in text and "<link" not in text  # every script and style inline
    assert page.stat().st_size < html.SIZE_BUDGET_MB * 1e6
    o = Opened(browser, page, shot="sweep")
    assert o.errors == []
    assert all(u.startswith(("file:", "data:", "blob:")) for u in o.requests), o.requests
    picture = matplotlib.image.imread(o.shot)
    assert picture.shape[0] > 2000 and np.std(picture) > 0.05  # the whole page, not a blank
    assert o.js("document.querySelectorAll('.bj-map').length") == 3  # speed x vertical, x seed, vertical x seed


def test_each_risk_map_has_one_cell_per_grid_point(browser, sweep_dir):
    ds = _results(sweep_dir)
    n = int(ds["risk_class"].size)
    o = Opened(browser, sweep_dir / html.PAGE_NAME)
    cells = o.js(
        """() => Array.from(document.querySelectorAll('.bj-map')).map(gd =>
             gd.data.flatMap(t => t.customdata.flat().map(c => c[0])))"""
    )
    for per_map in cells:
        assert sorted(per_map) == list(range(n))
    # the class each cell is drawn with is results.nc's
    z = o.js("() => Array.from(document.querySelectorAll('.bj-map')).map(gd => gd.data.flatMap(t => t.z.flat()))")
    ids = cells[0]
    flat_class = ds["risk_class"].values.ravel()
    assert [flat_class[i] for i in ids] == z[0]


def _hovered(text: str, name: str) -> float:
    m = re.search(rf"{re.escape(name)} \[[^\]]*\] (\S+)", text)
    assert m, (name, text)
    return float(m.group(1))


def test_hovering_a_cell_shows_results_nc_values_for_it(browser, sweep_dir):
    ds = _results(sweep_dir)
    o = Opened(browser, sweep_dir / html.PAGE_NAME)
    trace = o.js("() => { const t = document.getElementById('bj-map-0').data[0]; return [t.x, t.y, t.customdata]; }")
    x, y, custom = trace
    xdim, ydim = o.js(
        "() => { const L = document.getElementById('bj-map-0').layout; "
        "return [L.xaxis.title.text, L.yaxis.title.text]; }"
    )
    for iy, ix in ((0, 0), (len(y) - 1, len(x) - 1), (0, len(x) - 1)):
        i = custom[iy][ix][0]
        sel = _scenario(ds, i)
        # the cell drawn at (x, y) is the scenario of those coordinates in results.nc
        assert (float(ds[xdim][sel[xdim]]), float(ds[ydim][sel[ydim]])) == (x[ix], y[iy])
        text = o.hover_text("bj-map-0", x[ix], y[iy])
        for name in page_sweep.HOVER_METRICS:
            assert _hovered(text, name) == pytest.approx(float(ds[name].isel(sel)), rel=1e-5), name
        for k in risk.LIMITS:
            u = float(re.search(rf"utilisation {k} \(1 - margin_{k}\) (\S+)", text).group(1))
            assert u == pytest.approx(1.0 - float(ds[f"margin_{k}"].isel(sel)), abs=1e-4)
        assert f"risk_class {risk.CLASSES[int(ds['risk_class'].isel(sel))]}" in text


def test_clicking_a_cell_shows_that_scenarios_history(browser, sweep_dir):
    ds = _results(sweep_dir)
    o = Opened(browser, sweep_dir / html.PAGE_NAME)
    kept = set(
        int(k) for k in o.js("Object.keys(JSON.parse(document.getElementById('bj-histories').textContent).scenarios)")
    )
    assert len(kept) == HISTORIES
    assert "histories of 8 of 18 scenarios" in o.js("document.body.textContent")
    x, y, custom = o.js(
        "() => { const t = document.getElementById('bj-map-0').data[0]; return [t.x, t.y, t.customdata]; }"
    )
    on_page = [(iy, ix) for iy in range(len(y)) for ix in range(len(x)) if custom[iy][ix][0] in kept]
    off_page = [(iy, ix) for iy in range(len(y)) for ix in range(len(x)) if custom[iy][ix][0] not in kept]
    assert on_page and off_page
    stride = int(np.ceil(ds.sizes["time_s"] / page_sweep.MAX_POINTS))
    for iy, ix in on_page[:2]:
        i = custom[iy][ix][0]
        o.click("bj-map-0", x[ix], y[iy])
        o.page.wait_for_function(f"document.getElementById('bj-history').dataset.scenario === '{i}'", timeout=5_000)
        shown = o.js("() => document.getElementById('bj-history').data.map(t => [t.name, t.y])")
        sel = _scenario(ds, i)
        for name, values in shown:
            want = ds[name].isel(sel).values[::stride]
            np.testing.assert_allclose(np.array(values, dtype=float), want, rtol=1e-5, atol=1e-9)
    iy, ix = off_page[0]
    o.click("bj-map-0", x[ix], y[iy])
    o.page.wait_for_function("document.getElementById('bj-history').dataset.scenario === ''", timeout=5_000)
    assert "not on this page" in o.js("document.getElementById('bj-history-note').textContent")
    assert o.errors == []


def test_the_menu_shows_another_slice_of_the_map(browser, sweep_dir):
    ds = _results(sweep_dir)
    o = Opened(browser, sweep_dir / html.PAGE_NAME)
    assert o.js("document.getElementById('bj-map-0').data.map(t => t.visible)") == [True, False, False]
    o.choose("bj-map-0", 2, "document.getElementById('bj-map-0').data[2].visible === true")
    assert o.js("document.getElementById('bj-map-0').data.map(t => t.visible)") == [False, False, True]
    x, y, custom = o.js(
        "() => { const t = document.getElementById('bj-map-0').data[2]; return [t.x, t.y, t.customdata]; }"
    )
    i = custom[0][0][0]
    sel = _scenario(ds, i)
    assert sel[seeds.SEED_DIM] == 2  # the third slice is the third seed
    text = o.hover_text("bj-map-0", x[0], y[0])
    assert "turbulence_seed=2" in text
    assert _hovered(text, "peak_main_tension_n") == pytest.approx(float(ds["peak_main_tension_n"].isel(sel)), rel=1e-5)


def test_the_condition_map_shows_seed_statistics_nc(browser, sweep_dir):
    st = results.open_results(sweep_dir / "seed_statistics.nc")
    o = Opened(browser, sweep_dir / html.PAGE_NAME)
    x, y, xdim, ydim = o.js(
        """() => { const gd = document.getElementById('bj-conditions-map');
             return [gd.data[0].x, gd.data[0].y, gd.layout.xaxis.title.text, gd.layout.yaxis.title.text]; }"""
    )
    assert (xdim, ydim) == ("speed_m_s", "vertical_m_s")
    c = st.sel({xdim: x[1], ydim: y[0]}).squeeze()
    text = o.hover_text("bj-conditions-map", x[1], y[0])
    assert f"risk_class {risk.CLASSES[int(c['risk_class'])]}" in text
    u = float(re.search(r"utilisation_quantile (\S+)", text).group(1))
    assert u == pytest.approx(float(c["utilisation_quantile"]), abs=1e-4)
    p, lo, hi = map(float, re.search(r"exceed_tension (\S+) \[(\S+), (\S+)\]", text).groups())
    assert (p, lo, hi) == pytest.approx(
        (float(c["exceed_tension"]), float(c["exceed_tension_lo"]), float(c["exceed_tension_hi"])), abs=1e-3
    )


def test_a_header_click_sorts_the_worst_case_table(browser, sweep_dir):
    o = Opened(browser, sweep_dir / html.PAGE_NAME)
    col = o.js("Array.from(document.querySelectorAll('#bj-worst th')).map(th => th.textContent)").index(
        "peak_main_tension_n"
    )
    o.page.locator("#bj-worst th").nth(col).click()
    values = o.js(f"Array.from(document.querySelectorAll('#bj-worst tbody tr')).map(r => r.cells[{col}].textContent)")
    assert [float(v) for v in values] == sorted(float(v) for v in values)
    rows = pd.read_csv(sweep_dir / "risk_table.csv")
    assert sorted(float(v) for v in values) == pytest.approx(sorted(rows["peak_main_tension_n"]), rel=1e-5)


def _digests(d: Path) -> dict[str, str]:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(d.rglob("*"))
        if p.is_file() and p.name != html.PAGE_NAME
    }


def test_the_report_command_rebuilds_the_page_and_changes_nothing_else(sweep_dir, tmp_path, capsys):
    before = _digests(sweep_dir)
    old = (sweep_dir / html.PAGE_NAME).read_text()
    (sweep_dir / html.PAGE_NAME).unlink()
    assert cli.main(["report", str(sweep_dir), "--max-histories", str(HISTORIES)]) == 0
    assert "report.html" in capsys.readouterr().out
    assert _digests(sweep_dir) == before
    assert (sweep_dir / html.PAGE_NAME).read_text() == old  # the same page: nothing recomputed differs


@pytest.mark.parametrize(
    ("damage", "words"),
    [
        ("nothing", "holds no study output"),
        ("truncate results.nc", "results.nc: cannot be read"),
        ("drop seed_statistics.nc", "seed_statistics.nc: missing"),
        ("drop sweep.toml", "sweep.toml: missing"),
        ("drop risk_class", "has no risk_class"),
        ("drop exceed_tension_lo", "has no 'exceed_tension_lo'"),
    ],
)
def test_a_damaged_directory_gets_one_line_naming_what_is_missing(sweep_dir, tmp_path, capsys, damage, words):
    d = tmp_path / "copy"
    if damage == "nothing":
        d.mkdir()
    else:
        shutil.copytree(sweep_dir, d)
        (d / html.PAGE_NAME).unlink()
    if damage == "truncate results.nc":
        (d / "results.nc").write_bytes((sweep_dir / "results.nc").read_bytes()[:2000])
    elif damage.startswith("drop") and damage.endswith((".nc", ".toml")):
        (d / damage.split()[1]).unlink()
    elif damage.startswith("drop") and " " in damage:  # a variable of results.nc or seed_statistics.nc
        name = damage.split()[1]
        file = "results.nc" if name == "risk_class" else "seed_statistics.nc"
        ds = results.open_results(sweep_dir / file).drop_vars(name)
        (d / file).unlink()
        results.write_netcdf(ds, d / file)
    before = _digests(d)
    assert cli.main(["report", str(d)]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1, err
    assert not (d / html.PAGE_NAME).exists() and _digests(d) == before


def test_a_turbulence_sized_page_stays_under_its_budget_and_says_what_it_carries(sweep_dir, tmp_path):
    # sweeps/turbulence.toml's shape (10 speeds x 5 intensities x 20 seeds, 600 s at 1 s): the fixture's
    # 18 scenarios repeated onto that grid; the page carries the histories of 100 of the 1000
    small = _results(sweep_dir)
    grid = list(small["risk_class"].dims)
    shape = {"speed_m_s": 10, "turbulence_intensity": 5, seeds.SEED_DIM: 20}
    take = np.arange(1000) % small["risk_class"].size
    data = {}
    for v in (v for v in small.data_vars if set(small[v].dims) >= set(grid)):
        extra = [d for d in small[v].dims if d not in grid]
        a = small[v].transpose(*grid, *extra).values
        a = a.reshape(-1, *a.shape[len(grid) :])[take]
        if extra == ["time_s"]:
            a = a[:, np.arange(601) % small.sizes["time_s"]]
        data[v] = ((*shape, *extra), a.reshape(*shape.values(), *a.shape[1:]), small[v].attrs)
    coords = {
        "speed_m_s": np.linspace(2.0, 20.0, 10),
        "turbulence_intensity": np.linspace(0.05, 0.25, 5),
        seeds.SEED_DIM: np.arange(20.0),
        "time_s": np.arange(601.0),
        "node": small["node"].values,
    }
    big = xr.Dataset(data, coords=coords, attrs=small.attrs)
    d = tmp_path / "big"
    d.mkdir()
    shutil.copy(sweep_dir / "sweep.toml", d / "sweep.toml")
    results.write_netcdf(big, d / "results.nc")
    results.write_netcdf(seeds.statistics(big, api.load(d / "sweep.toml").risk), d / "seed_statistics.nc")
    path = api.write_report(d)
    assert path.stat().st_size < html.SIZE_BUDGET_MB * 1e6
    assert "histories of 100 of 1000 scenarios are on this page: the 50 worst and an even sample" in path.read_text()


def _calibration_dir(d: Path) -> Path:
    """calibration.json and residuals.csv as `balloonjax calibrate` writes them, of a made-up fit."""
    fit = calibration.FitResult(
        names=("balloon.ref_area_m2", "aero.cd_scale"),
        nominal=np.array([300.0, 1.0]),
        values=np.array([320.0, 1.1]),
        std_error=np.array([5.0, 0.02]),
        correlation=np.array([[1.0, -0.4], [-0.4, 1.0]]),
        before=np.array([1.0e4, 50.0]),
        after=np.array([1.1e4, 55.0]),
        cost_before=12.5,
        cost_after=0.25,
        start_values=np.zeros((1, 2)),
        start_fits=np.zeros((1, 2)),
        start_costs=np.array([0.25]),
        start_steps=np.array([9]),
        at_bound=np.array([False, False]),
        unidentified=[],
        converged=True,
        jacobian=np.eye(2),
    )
    d.mkdir()
    (d / "calibration.json").write_text(report.calibration_json(fit))
    pd.DataFrame(
        {
            "target": ["tension at 8 m/s", "offset at 8 m/s"],
            "quantity": ["steady_main_tension_n", "steady_offset_m"],
            "speed_m_s": [8.0, 8.0],
            "vertical_m_s": [0.0, 0.0],
            "over": ["", ""],
            "value": [1.1e4, 56.0],
            "sd": [200.0, 2.0],
            "before": [1.0e4, 50.0],
            "after": [1.1e4, 55.0],
        }
    ).to_csv(d / "residuals.csv", index=False)
    return d


def test_the_calibration_page_shows_the_fit_files_numbers(browser, tmp_path):
    d = _calibration_dir(tmp_path / "cal")
    api.write_report(d)
    o = Opened(browser, d / html.PAGE_NAME, shot="calibration")
    assert o.errors == []
    after = o.js("document.getElementById('bj-targets').data.find(t => t.name === 'after').y")
    np.testing.assert_allclose(after, [0.0, -0.5])  # (model - value) / sd of residuals.csv
    fit = json.loads((d / "calibration.json").read_text())
    shown = o.js("document.getElementById('bj-parameters').data[0].y")
    np.testing.assert_allclose(shown, [q["fitted"] / q["nominal"] for q in fit["parameters"]])
    z = o.js("document.getElementById('bj-correlation').data[0].z")
    np.testing.assert_allclose(z, fit["correlation"])
    (d / "residuals.csv").unlink()
    with pytest.raises(Exception, match="residuals.csv: missing"):
        api.write_report(d)


def test_the_climate_page_shows_climate_nc(browser, tmp_path):
    from test_site import TABLE, _sweep

    from balloonjax.io import site_report
    from balloonjax.io.config.site import parse_site
    from balloonjax.studies import site

    cfg = parse_site({"climate": TABLE, "fatigue": {"m": 3.0, "a_d": 1e-3}}, "t.toml")
    sweep = _sweep()
    long_term = site.site_dataset(sweep, cfg, risk.RiskLimits(), 0.05, 10.0)
    d = tmp_path / "climate"
    site_report.write_site("t.toml", tmp_path, long_term, cfg, d)
    api.write_report(d)
    o = Opened(browser, d / html.PAGE_NAME, shot="climate")
    assert o.errors == []
    c = results.open_results(d / "climate.nc")
    text = o.js("document.body.textContent")
    assert f"{c.attrs['operability']:.4f} [{c.attrs['operability_lo']:.4f}, {c.attrs['operability_hi']:.4f}]" in text
    curve = o.js("document.getElementById('bj-return-levels').data.find(t => (t.name || '').endsWith('_curve')).y")
    np.testing.assert_allclose(np.array(curve, dtype=float), c["peak_main_tension_n_curve"].values, rtol=1e-12)
    share = np.array(o.js("document.getElementById('bj-operability').data[0].z"), dtype=float)
    want = (c["seeds_within_limits"] / c["seeds"]).transpose("turbulence_intensity", "speed_m_s").values
    np.testing.assert_allclose(share, want)


def _study_page(browser, tmp_path: Path, command: str, tables: str, output: str) -> tuple[Opened, xr.Dataset]:
    """``balloonjax <command>`` on the tiny system with ``tables``; its page open, and its ``output`` file."""
    toml = tmp_path / f"{command}.toml"
    toml.write_text(SYSTEM + tables)
    out = tmp_path / command
    assert cli.main([command, str(toml), "--out", str(out), "--no-progress"]) == 0
    o = Opened(browser, out / html.PAGE_NAME, shot=command)
    assert o.errors == []
    return o, results.open_results(out / output)


@pytest.mark.slow  # a stability and a sensitivity run of 4 segments: ~40 s
def test_the_stability_and_sensitivity_pages_show_their_files(browser, tmp_path):
    o, m = _study_page(
        browser,
        tmp_path,
        "stability",
        "[wind]\nspeed_m_s = [0.0, 5.0, 10.0]\nvertical_m_s = [0.0, 2.0]\n"
        '[stability]\nmodes = 4\ntornado_speeds_m_s = [10.0]\nparams = ["cd_scale"]\n',
        "modes.nc",
    )
    shown = o.js("document.getElementById('bj-root-locus').data.flatMap(t => t.x)")
    np.testing.assert_allclose(sorted(shown), np.sort(m["eigenvalue_real"].values.ravel()))
    o.choose("bj-damping", 1, "document.getElementById('bj-damping').data[0].visible === false")  # vertical 2
    zeta = o.js("document.getElementById('bj-damping').data.find(t => t.visible === true).y")
    np.testing.assert_allclose(zeta, m["damping_ratio"].isel(vertical_m_s=1, mode=0).values)

    o, e = _study_page(
        browser,
        tmp_path,
        "sensitivity",
        '[wind]\nspeed_m_s = [6.0, 12.0]\n[sensitivity]\nparams = ["cd_scale", "cable_normal_cd"]\n'
        "tornado_speeds_m_s = [12.0]\n",
        "sensitivity.nc",
    )
    o.choose("bj-tornado", 1, "document.getElementById('bj-tornado').data[2].visible === true")  # 2nd output
    bars = o.js("document.getElementById('bj-tornado').data[3].x")  # its bars at the second speed
    np.testing.assert_allclose(bars, e["elasticity_anchor_tension"].sel(speed_m_s=12.0).values.ravel())


def test_a_table_sorts_numbers_as_numbers_with_nan_last(browser, tmp_path):
    rows = [("a", 10.0), ("b", float("nan")), ("c", 9.5), ("d", -1.0)]
    page = tmp_path / "t.html"
    page.write_text(
        html.page("t", [html.Section("t", (html.table(["name", "x"], rows, sortable=True, table_id="t"),))])
    )
    o = Opened(browser, page)
    o.page.locator("#t th").nth(1).click()
    order = o.js("Array.from(document.querySelectorAll('#t tbody tr')).map(r => r.cells[0].textContent)")
    assert order == ["d", "c", "a", "b"]  # -1 < 9.5 < 10 (not as text), nan last
    o.page.locator("#t th").nth(1).click()
    assert o.js("Array.from(document.querySelectorAll('#t tbody tr')).map(r => r.cells[0].textContent)") == [
        "b",
        "a",
        "c",
        "d",
    ]


def test_with_room_for_one_history_the_page_carries_the_worst(sweep_dir):
    ds = _results(sweep_dir)
    cols = page_sweep.flat(ds)
    chosen, n_worst = page_sweep.chosen_scenarios(ds, cols, 1)
    assert n_worst == 1 and chosen[0] == int(np.argmax(np.nan_to_num(cols["severity"], nan=-np.inf)))
    st = xr.Dataset({"risk_class": ((), 1)}, attrs={"seed_quantile": 0.9})
    assert "one condition" in page_sweep.condition_map(st)  # a grid of seeds alone
