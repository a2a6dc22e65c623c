"""Every figure the package writes, laid out readably (tests/layout.py): legends inside the canvas and
off the data, tick labels apart, labels and titles off other texts and panels, panels at least
1.2 in each way. Each figure is drawn from small synthetic inputs shaped as its writer passes them
(the writer's titles, legend labels and axis labels), at the sizes that crowd it: one scenario and
the most a report draws, a 100-speed map, short and long cables with few and many modes, every
sensitivity parameter. The report writers' own figures are checked where their tests build them
(test_results, test_assumptions, test_site, test_calibration)."""

import inspect

import numpy as np
import pytest
from layout import capture, check, problems
from matplotlib.figure import Figure

from balloonjax.io import plots
from balloonjax.io.report import sweep as sweep_report
from balloonjax.studies import labels, mechanism, risk, stability

RNG = np.random.default_rng(33)
SOURCE = "sweeps/some_study_with_a_long_name.toml"


def _history(n_t=201, scale=1.0):
    t = np.linspace(0.0, 60.0, n_t)
    wave = np.sin(2 * np.pi * t / 7.0) * scale
    return {
        "time_s": t,
        "main_tension_n": 4.2e4 + 8e3 * wave,
        "pitch_deg": 3.0 * wave,
        "rate_deg_s": 2.5 * np.cos(2 * np.pi * t / 7.0) * scale,
        "knot_x_downwind_m": 120.0 + 30.0 * wave,
        "knot_y_m": 985.0 - 4.0 * wave,
        "wind_x_m_s": np.minimum(t / 5.0, 1.0) * 12.0,
        "wind_y_m_s": np.minimum(t / 5.0, 1.0) * -2.0,
    }


def _run_name(k):
    """A histories legend entry as the sweep report writes it: why, the scenario, its mechanism."""
    why = ("worst tension, unsafe", "worst offset", "caution", "spread")[k % 4]
    text = mechanism.describe("tension", 2, 4.4, 1, 4.46, 0.017)
    return f"{why}: speed_m_s={4 + k:g}, ramp_s={2 + k % 3:g}, vertical_m_s={-3 + k % 5:g}\n{text}"


LIMITS = {"main_tension_n": 60.0 * 0.6, "knot_y_m": 900.0, "knot_x_downwind_m": [-40.0, 40.0]}


def histories(n_runs):
    if n_runs == 1:  # balloonjax simulate's history.png: one run, its label as the title
        label = "full: wind 12 m/s, vertical -2 m/s, ramp 5 s"
        return plots.time_histories([(label, _history())], "history.png", title=label)
    runs = [(_run_name(k), _history(scale=1 + 0.2 * k)) for k in range(n_runs)]
    title = f"{SOURCE}: the worst scenario of each limit and the unsafe ones"
    return plots.time_histories(runs, "histories.png", title=title, limits=LIMITS)


def cable_profiles(n_runs):
    z = np.linspace(0.0, 1000.0, 21)
    profiles = [(_run_name(k), np.stack([(1 + k) * 0.05 * z**1.1 / 10, z], -1)) for k in range(n_runs)]
    return plots.cable_profiles(profiles, "cable_profiles.png", title="final cable shapes")


def sweep_map(var, n_x, n_y):
    """The sweep report's maps: speed along x, ramp (or nothing, n_y = 0) along y, the P90 note."""
    x = np.linspace(0.0, 30.0, n_x) if n_x > 12 else np.arange(2.0, 2.0 + 2 * n_x, 2.0)
    y = np.linspace(1.0, 20.0, max(n_y, 1)) if n_y else np.zeros(1)
    values = np.add.outer(y / 20.0, x / 30.0) * 7e4
    where = " (vertical_m_s=-2, cable_length_m=998.3)" + " (P90 over 20 seeds)"
    common = dict(x=x, y=y, xlabel=labels.axis_label("speed_m_s"), ylabel=labels.axis_label("ramp_s") if n_y else "")
    if var == "risk":
        classes = np.clip((values / 2.5e4).astype(int), 0, len(risk.CLASSES) - 1)
        return plots.heatmap(
            classes, title=f"risk class{where}", cbar="", path="map_risk.png", categorical=risk.CLASSES, **common
        )
    return plots.heatmap(
        values, title=f"peak main-node tension{where}", cbar="N", path=f"map_{var}.png", limit=5e4, **common
    )


def exceedance(n_conditions, shaded=True):
    conds = [(f"speed_m_s={4 + k:g}, ramp_s=2", RNG.gumbel(4e4 + 500 * k, 3e3, 20)) for k in range(n_conditions)]
    offsets = [(lab, v / 1e3) for lab, v in conds]
    panels = [
        (labels.axis_label("peak_main_tension_n"), conds, 5e4),
        (labels.axis_label("peak_abs_offset_m"), offsets, 40.0),
    ]
    shade = (labels.axis_label("speed_m_s"), [4.0 + k for k in range(n_conditions)]) if shaded else None
    return plots.exceedance(panels, "exceedance.png", title=f"{SOURCE}: 20 seeds per condition", shade=shade)


ASSUMED = {  # sampled path: its documented range (a friction cd's ticks read 0.0125, 0.0150, ...)
    "aero.cable_friction_cd": (0.0125, 0.03),
    "aero.cable_normal_cd": (1.0, 1.3),
    "balloon.mass_kg": (1800.0, 2400.0),
    "aero.cd_scale": (0.8, 1.2),
}


def assumptions(n_panels, n_series):
    series = [f"speed_m_s={4 + k:g}" for k in range(n_series)]
    panels = [
        (
            labels.axis_label(labels.dim_name(p)),
            [(lab, RNG.permutation(np.linspace(lo, hi, 8)), RNG.uniform(0.2, 1.3, 8)) for lab in series],
        )
        for p, (lo, hi) in list(ASSUMED.items())[:n_panels]
    ]
    return plots.scatter_panels(
        panels,
        "assumptions.png",
        ylabel="driving utilisation",
        levels=[(0.8, "caution"), (1.0, "unsafe")],
        title=f"{SOURCE}: the driving utilisation over the sampled assumptions",
    )


SENSITIVITY_PARAMS = [f"cl[{k}]" for k in range(8)] + [f"cd[{k}]" for k in range(7)] + [f"cm[{k}]" for k in range(6)]
SENSITIVITY_PARAMS += ["cl_scale", "cd_scale", "cm_scale", "cable_normal_cd", "cable_friction_cd", "rate_factor"]
SENSITIVITY_PARAMS += ["tail_lift_slope_rad", "fin_added_mass_scale", "ref_area_m2"]  # the default: every one
OUTPUTS = ("main tension n", "anchor tension n", "offset m", "height m")


def sensitivity_tornado(n_params):
    names = SENSITIVITY_PARAMS[:n_params]
    panels = {o: {n: float(RNG.normal(0, 10.0 ** RNG.uniform(-3, 0))) for n in names} for o in OUTPUTS}
    panels[OUTPUTS[0]][names[0]] = 0.0  # one zero everywhere: the note under the title
    for o in OUTPUTS:
        panels[o][names[0]] = 0.0
    return plots.tornado(
        panels,
        "tornado_8ms.png",
        xlabel="elasticity d ln y / d ln c",
        title="steady outputs' elasticities, wind 8 m/s, vertical_m_s 0, cable_length_m 998.3",
    )


def elasticity_curves():
    speed = np.linspace(0.0, 30.0, 31)
    series = {n: RNG.normal(0, 1) * speed / 30 for n in SENSITIVITY_PARAMS[-8:]}
    return plots.curves(
        speed,
        series,
        "elasticity_vs_wind.png",
        xlabel="wind speed [m/s]",
        ylabel="d ln T / d ln c",
        title="steady main-node tension elasticities (8 largest)",
    )


CABLES = {  # cable length [m]: (slowest, fastest |lambda| [rad/s]), as the scaled (5-30 m) and full systems
    5.0: (0.9, 2.1e4),
    30.0: (0.35, 3.5e3),
    1000.0: (0.05, 3.0e2),
}


def _spectrum(length_m, n_modes, speeds):
    """(speeds, modes) eigenvalues: geometric frequencies between the cable's slowest and fastest rates,
    damping from growing (-0.5 %) to heavily damped, drifting with wind speed."""
    lo, hi = CABLES[length_m]
    omega = np.geomspace(lo, hi, n_modes)[None, :] * (1 + 0.02 * speeds[:, None])
    zeta = np.linspace(-0.005, 0.45, n_modes)[None, :] * (0.3 + speeds[:, None] / speeds.max())
    return -zeta * omega + 1j * omega * np.sqrt(1 - zeta**2)


def _stability_view_where(length_m):
    return f", cable_length_m {length_m:g}"


def modes_vs_wind(length_m, n_modes):
    speed = np.linspace(0.0, 20.0, 11)
    lam = _spectrum(length_m, n_modes, speed)
    kinds = stability.SHARES
    low = [
        (f"{j} {kinds[j % len(kinds)]}", np.abs(lam[:, j]) / (2 * np.pi), stability.zeta(lam[:, j]))
        for j in range(n_modes)
    ]
    return plots.modes_vs_wind(
        speed,
        low,
        "modes_vs_wind.png",
        zeta_min=0.02,
        title=f"{SOURCE}: the {n_modes} slowest modes{_stability_view_where(length_m)}",
    )


def root_locus(length_m, n_modes):
    speed = np.linspace(0.0, 20.0, 11)
    return plots.root_locus(
        speed,
        _spectrum(length_m, n_modes, speed),
        "root_locus.png",
        zeta_min=0.02,
        title=f"{SOURCE}: eigenvalues{_stability_view_where(length_m)}",
    )


def stability_tornado(n_modes):
    names = ["cl_scale", "cd_scale", "cm_scale", "rate_factor", "tail_lift_slope_rad"]
    kinds = stability.SHARES
    panels = {f"{j} {kinds[j % len(kinds)]}": {n: float(RNG.normal(0, 0.05)) for n in names} for j in range(n_modes)}
    return plots.tornado(
        panels,
        "tornado_damping_8ms.png",
        xlabel="c dζ/dc (change of ζ per relative change of c)",
        title="the slowest modes' damping ratios: derivatives, wind 8 m/s, cable_length_m 998.3",
    )


def residuals(n_targets, n_series):
    """calibration's residuals.png: before and after, each target's normalised residual, each series' rms."""
    names = [f"steady_tension_{k}ms" for k in range(n_targets)] + [f"record_{k} (rms)" for k in range(n_series)]
    bars = {label: {n: float(RNG.normal(0, s)) for n in names} for label, s in (("before", 3.0), ("after", 0.5))}
    return plots.tornado(
        bars, "residuals.png", xlabel="(model - value) / sd", title=f"{SOURCE}: targets before and after the fit"
    )


def record_fit(n_samples):
    t = np.linspace(0.0, 120.0, n_samples)
    wind = np.stack([8 + np.sin(t / 5), 0.3 * np.cos(t / 3)], -1)
    measured = 4e4 + 3e3 * np.sin(t / 4) + RNG.normal(0, 300, n_samples)
    model = {"model before": 4.2e4 + 2e3 * np.sin(t / 4), "model after": 4e4 + 3e3 * np.sin(t / 4)}
    return plots.record_fit(
        t, wind, measured, model, "series_0.png", ylabel="main_tension_n", title=f"{SOURCE}: gust record (sd 500)"
    )


def return_levels():
    years = np.geomspace(0.1, 1000.0, 40)
    level = 4e4 + 3e3 * np.log(years + 1)
    emp = level + RNG.normal(0, 500, years.size)
    panels = [
        (labels.axis_label(n), years, s * level, s * level * 0.95, s * level * 1.05, s * emp)
        for n, s in (("peak_main_tension_n", 1.0), ("peak_abs_offset_m", 1e-3))
    ]
    return plots.return_levels(panels, "return_levels.png", title=f"{SOURCE}: long-term return levels")


def operability(n_intensities):
    speeds = np.linspace(2.0, 24.0, 12)
    series = [(f"intensity {0.05 + 0.05 * k:g}", 1 / (1 + np.exp(speeds - 12 + k))) for k in range(n_intensities)]
    climate_speeds = np.linspace(0.5, 35.0, 40)
    mass = np.exp(-climate_speeds / 6)
    return plots.operability(
        speeds,
        series,
        climate_speeds,
        mass / mass.sum(),
        "operability.png",
        title=f"{SOURCE}: share of seeds within every limit, and the climate's speeds",
    )


def contour():
    a = np.linspace(0, np.pi, 50)
    design = [(f"design: {name}", 18.0 - 2 * k, 0.18 - 0.02 * k) for k, name in enumerate(("tension", "offset"))]
    return plots.contour(
        16 + 8 * np.sin(a),
        0.1 + 0.1 * np.sin(a) * np.cos(a) + 0.05,
        np.linspace(4.0, 20.0, 5),
        np.array([0.05, 0.1, 0.15]),
        "contour.png",
        title=f"{SOURCE}: 50-year IFORM contour and the swept conditions",
        design=design,
    )


def damage(n_speeds):
    speeds = np.linspace(2.0, 30.0, n_speeds)
    intensities = np.array([0.05, 0.1, 0.15, 0.2])
    values = np.outer(speeds**3, intensities) * 1e-9
    return plots.heatmap(
        values.T,
        speeds,
        intensities,
        xlabel=labels.axis_label("speed_m_s"),
        ylabel="turbulence intensity",
        title=f"{SOURCE}: main-node tension damage per period (Miner sum, mean over seeds)",
        cbar="damage per period",
        path="damage.png",
    )


MOST = sweep_report.MAX_HISTORIES  # the most histories a sweep report draws
CASES = {  # "file [case]": (plotting function, how it is driven)
    "history.png [simulate, 1 run]": (plots.time_histories, lambda: histories(1)),
    f"histories.png [{MOST} runs]": (plots.time_histories, lambda: histories(MOST)),
    f"cable_profiles.png [{MOST} runs]": (plots.cable_profiles, lambda: cable_profiles(MOST)),
    "map_peak_main_tension_n.png [3 x 2]": (plots.heatmap, lambda: sweep_map("peak_main_tension_n", 3, 2)),
    "map_risk.png [3 x 2]": (plots.heatmap, lambda: sweep_map("risk", 3, 2)),
    "map_peak_main_tension_n.png [100 speeds x 3]": (plots.heatmap, lambda: sweep_map("peak_main_tension_n", 100, 3)),
    "map_risk.png [100 speeds x 40]": (plots.heatmap, lambda: sweep_map("risk", 100, 40)),
    "map_steady_main_tension_n.png [100 speeds, 1-D]": (plots.heatmap, lambda: sweep_map("steady", 100, 0)),
    "exceedance.png [3 conditions]": (plots.exceedance, lambda: exceedance(3)),
    "exceedance.png [40 conditions, shaded]": (plots.exceedance, lambda: exceedance(40)),
    "assumptions.png [1 panel, 1 series]": (plots.scatter_panels, lambda: assumptions(1, 1)),
    "assumptions.png [2 panels, 3 series]": (plots.scatter_panels, lambda: assumptions(2, 3)),
    "assumptions.png [4 panels, 12 series]": (plots.scatter_panels, lambda: assumptions(4, 12)),
    "tornado_8ms.png [every parameter]": (plots.tornado, lambda: sensitivity_tornado(len(SENSITIVITY_PARAMS))),
    "elasticity_vs_wind.png": (plots.curves, elasticity_curves),
    **{  # every cable length the studies linearise (the scaled system's 5-30 m, the full 1 km), few and many modes
        f"{name} [{length:g} m cable, {n} modes]": (f, lambda d=draw, L=length, n=n: d(L, n))
        for name, f, draw in (
            ("modes_vs_wind.png", plots.modes_vs_wind, modes_vs_wind),
            ("root_locus.png", plots.root_locus, root_locus),
        )
        for length, n in ((5.0, 20), (30.0, 6), (1000.0, 3), (1000.0, 20))
    },
    "tornado_damping_8ms.png [1 mode]": (plots.tornado, lambda: stability_tornado(1)),
    "tornado_damping_8ms.png [12 modes]": (plots.tornado, lambda: stability_tornado(12)),
    "residuals.png [2 targets]": (plots.tornado, lambda: residuals(2, 0)),
    "residuals.png [40 targets, 3 series]": (plots.tornado, lambda: residuals(40, 3)),
    "series_0.png [6000 samples]": (plots.record_fit, lambda: record_fit(6000)),
    "return_levels.png": (plots.return_levels, return_levels),
    "operability.png [8 intensities]": (plots.operability, lambda: operability(8)),
    "contour.png": (plots.contour, contour),
    "damage.png [100 speeds]": (plots.heatmap, lambda: damage(100)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_figure_layout(case, monkeypatch):
    figures = capture(monkeypatch)
    _, draw = CASES[case]
    draw()
    (fig,) = figures.values()
    check(fig, case)


def test_every_plotting_function_is_laid_out_here():
    # a new figure gets a case above: every public function of plots.py draws one
    public = {
        name
        for name, f in vars(plots).items()
        if inspect.isfunction(f) and f.__module__ == plots.__name__ and not name.startswith("_")
    }
    assert public - {f.__name__ for f, _ in CASES.values()} == set()


def _figure(figsize=(6, 4)):
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots()


def test_the_checker_passes_a_plain_figure():
    fig, ax = _figure()
    ax.plot([0, 1, 2], [0, 1, 4], label="a")
    ax.set_xlabel("x [m]")
    ax.legend(loc="upper left")  # the empty corner
    assert problems(fig) == []


def test_the_checker_finds_a_legend_over_the_data_and_one_cut_off():
    fig, ax = _figure()
    ax.plot([0, 1], [0, 1], label="diagonal")
    ax.axhline(0.5, color="r", label="limit")
    ax.legend(loc="center")
    assert any("covers line 'diagonal'" in p for p in problems(fig))
    fig, ax = _figure()
    ax.plot([0, 1], [0, 1], "o", label="points")
    fig.legend(loc="center left", bbox_to_anchor=(0.95, 0.5))  # a figure legend half off the canvas
    assert any("cut off" in p for p in problems(fig))


def test_the_checker_finds_crowded_ticks_and_small_panels_but_not_rotated_ones_apart():
    fig, ax = _figure()
    ax.set_xticks(range(40), [f"label {k}" for k in range(40)])
    assert any("x tick labels 'label 0' and 'label 1' overlap" in p for p in problems(fig))
    fig, ax = _figure()
    ax.set_xticks(range(12), [f"{k * 2.5:g}" for k in range(12)], rotation=45)  # apart along their slant
    assert problems(fig) == []
    fig = Figure(figsize=(6, 2), layout="constrained")
    fig.subplots(3, 1)  # three panels in two inches
    assert any("panel" in p and "at least 1.2 in" in p for p in problems(fig))


def test_the_checker_finds_a_title_off_the_canvas_and_a_label_over_a_neighbour():
    fig, ax = _figure(figsize=(3, 3))
    ax.set_title("a title far too long for a figure three inches wide, running off both sides")
    assert any("title" in p and "off the canvas" in p for p in problems(fig))
    fig = Figure(figsize=(6, 3))  # no layout engine: the right panel's ylabel lands on the left panel
    left, right = fig.subplots(1, 2)
    right.set_ylabel("a long label")
    fig.subplots_adjust(wspace=0.0)
    assert any("lies over panel" in p or "overlaps" in p for p in problems(fig))
