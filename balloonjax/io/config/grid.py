"""The grid: [wind]'s axes or an [axes] table, and every design variant checked."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from balloonjax.errors import ConfigError
from balloonjax.io.config.fields import (
    Src,
    axis_values,
    number,
    show,
    toml_keys,
    wind_pair,
)
from balloonjax.io.config.system import flight_problem
from balloonjax.io.config.wind import (
    GUST_FIELDS,
    SEED_PATH,
    TURBULENCE_FIELDS,
    check_gust_end,
    sigma_w,
    wind_fixed,
    wind_kinds,
)
from balloonjax.model import params as P
from balloonjax.model import turbulence
from balloonjax.solve import simulate as S
from balloonjax.solve.simulate import SimConfig
from balloonjax.studies.sweep import DERIVED_AXES, RAMP_RATE, SAMPLE_AXIS, Axis

# the [wind] keys that were the grid before [axes] existed: (key, path, lower bound, strict)
_WIND_AXES = (
    ("speed_m_s", "wind.speed_m_s", 0.0, False),
    ("ramp_s", "wind.ramp_s", 0.0, True),
    ("ramp_rate_m_s2", RAMP_RATE, 0.0, True),
    ("vertical_m_s", "wind.vertical_m_s", None, False),
)


def target_winds(src: Src, data: dict, w: dict) -> dict:
    """A calibration file that gives no wind grid sweeps its targets' winds: the distinct speeds and
    verticals of their ``wind`` and ``over`` pairs (what ``balloonjax sweep`` of it, or of its
    fitted.toml, runs); {} when the file gives a grid or has no targets."""
    cal = data.get("calibration")
    if any(k in w for k in ("speed_m_s", "vertical_m_s")) or not isinstance(cal, dict):
        return {}
    targets = cal.get("target", [])
    pairs = [
        wind_pair(src, f"calibration.target[{i}].{k}", x[k])
        for i, x in enumerate(targets if isinstance(targets, list) else [])
        if isinstance(x, dict)
        for k in ("wind", "over")
        if k in x
    ]
    if not pairs:
        return {}
    return {"speed_m_s": sorted({s for s, _ in pairs}), "vertical_m_s": sorted({v for _, v in pairs})}


def legacy_axes(src: Src, w: dict) -> tuple[Axis, ...]:
    """No [axes] table: [wind] speed_m_s, ramp_s (or ramp_rate_m_s2) and vertical_m_s are the three axes,
    each a number, a list or a range (the sweep files' original form; dims speed, ramp, vertical)."""
    if "speed_m_s" not in w:
        src.fail(
            "wind.speed_m_s", None, "missing (required unless the grid is given in [axes] or by calibration targets)"
        )
    if "ramp_s" in w and "ramp_rate_m_s2" in w:
        src.fail("wind.ramp_rate_m_s2", w["ramp_rate_m_s2"], "give either ramp_s or ramp_rate_m_s2, not both")
    ramp_key = "ramp_rate_m_s2" if "ramp_rate_m_s2" in w else "ramp_s"
    defaults = {"ramp_s": 10.0, "vertical_m_s": 0.0}
    axes = []
    for key, path, lo, strict in _WIND_AXES:
        if key in ("ramp_s", "ramp_rate_m_s2") and key != ramp_key:
            continue
        axes.append(
            Axis(path, axis_values(src, f"wind.{key}", w.get(key, defaults.get(key)), minimum=lo, strict=strict))
        )
    return tuple(axes)


def grid_axes(src: Src, t: dict, w: dict, p: P.Params) -> tuple[tuple[Axis, ...], dict]:
    """[axes] "section.field" = values (in file order: the Dataset's dims). [wind] then holds fixed
    values only. Returns the axes and the fixed [wind] speed / ramp / vertical values."""
    fixed = {}
    for key, path, lo, strict in _WIND_AXES:
        if key in w:
            if isinstance(w[key], (list, dict)):
                src.fail(f"wind.{key}", w[key], f'with an [axes] table, sweep it there as "{path}" = [...]')
            fixed[key] = number(src, f"wind.{key}", w[key], minimum=lo, strict=strict)
    if "ramp_rate_m_s2" in fixed:  # the ramp follows each scenario's amplitude: that is an axis
        src.fail(
            "wind.ramp_rate_m_s2", fixed["ramp_rate_m_s2"], f'with an [axes] table, give it as "{RAMP_RATE}" = [rate]'
        )
    if not t:
        src.fail("axes", t, 'empty: give at least one "section.field" = [values]')
    axes = []
    for path, v in t.items():
        key = f"axes.{show(path)}"
        if path not in DERIVED_AXES:
            try:
                P.check_path(p, path)
            except P.ParameterError as e:
                src.fail(key, v, str(e).split(": ", 1)[1])
        field = path.split(".", 1)[-1]
        if field in fixed:
            src.fail(key, v, f"also given as a fixed value in [wind] {field}; give it in one place")
        bound = next(((lo, strict) for _, q, lo, strict in _WIND_AXES if q == path), (None, False))
        vals = axis_values(src, key, v, minimum=bound[0], strict=bound[1])
        axes.append(Axis(path, vals))
    paths = [a.path for a in axes]
    if RAMP_RATE in paths and ("wind.ramp_s" in paths or "ramp_s" in fixed):
        src.fail(f"axes.{show(RAMP_RATE)}", t[RAMP_RATE], "give either a ramp duration or a ramp rate, not both")
    return tuple(axes), fixed


MAX_CHECKED_VARIANTS = 100_000  # design combinations validated one by one on the host


def check_variants(
    src: Src, p: P.Params, axes: tuple[Axis, ...], sim: SimConfig, window_s: float, samples=()
) -> list[tuple[str, P.Params]]:
    """Every value of an axis must be valid for its field; a swept start must leave the steady window
    after it; every combination of the design (non-wind) axes must fly and keep the RK4 step stable.
    Returns (description, parameters) of each design variant (the base alone without design axes)."""
    for a in axes:
        if a.path in DERIVED_AXES:
            continue
        for i, v in enumerate(a.values):
            key = f"axes.{show(a.path)}[{i}]"
            try:
                P.replace_paths(p, {a.path: v})
            except P.ParameterError as e:
                src.fail(key, v, str(e))
            if a.path == "wind.start_s" and v > sim.duration_s - window_s:
                src.fail(key, v, f"must be <= duration_s - steady_window_s = {sim.duration_s - window_s:g}")
    check_gust_end(src, p.wind, axes, sim)
    design = [a for a in axes if not a.path.startswith("wind.")]
    n = int(np.prod([len(a.values) for a in design]))
    if n > MAX_CHECKED_VARIANTS:
        src.fail("axes", f"{n} design combinations", f"must be <= {MAX_CHECKED_VARIANTS} (each is validated)")
    variants = []
    for combo in np.ndindex(*[len(a.values) for a in design]):
        values = {}
        for a, i in zip(design, combo, strict=True):  # a Latin-hypercube sample sets each sampled field
            values.update({f: v[i] for f, v in samples} if a.path == SAMPLE_AXIS else {a.path: a.values[i]})
        where = ", ".join(f"{k} = {v:g}" for k, v in values.items())
        try:
            q = P.replace_paths(p, values)
        except P.ParameterError as e:  # a rule between fields (fin root < tip, gas lighter than air)
            src.fail("axes", where, str(e))
        problem = flight_problem(q)
        if problem:
            src.fail("axes", where, problem)
        problem = S.step_limit_problem(q.cable, sim.dt_s) if sim.method == "rk4" else None
        if problem:
            src.step("axes", where, f"integration.dt_s = {sim.dt_s:g} {toml_keys(problem)}")
        variants.append((where, q))
    return variants


def wind_and_axes(
    src: Src, data: dict, p: P.Params, sim: SimConfig, h0: float
) -> tuple[P.Params, tuple[Axis, ...], dict]:
    """[wind] and the grid ([wind]'s axes or [axes], the turbulence seeds last), ``h0`` the windless knot
    height [m]: (the parameters with the file's wind, the axes, the fixed [wind] fields given)."""
    w = data.get("wind", {})
    wind = wind_fixed(src, w)
    if wind["start_s"] >= sim.duration_s:
        src.fail("wind.start_s", wind["start_s"], f"must be < integration.duration_s = {sim.duration_s:g}")
    kinds, seed_axis = wind_kinds(src, w, sim, h0)
    wind.update(kinds)
    if "axes" in data:
        axes, fixed = grid_axes(src, data["axes"], w, p)
        wind.update({k: v for k, v in fixed.items() if k != "ramp_rate_m_s2"})
        if "ramp_rate_m_s2" in fixed:  # a fixed rate: the ramp lasts |amplitude| / rate
            amp = math.hypot(fixed.get("speed_m_s", 0.0), fixed.get("vertical_m_s", 0.0))
            wind["ramp_s"] = amp / fixed["ramp_rate_m_s2"] if amp > 0 else 1.0
    else:
        axes = legacy_axes(src, {**target_winds(src, data, w), **w})
    for a in axes:
        off = (a.path[5:] in GUST_FIELDS and wind["gust"] == "none") or (
            a.path[5:] in TURBULENCE_FIELDS and "turbulence" not in wind
        )
        if a.path.startswith("wind.") and off:
            src.fail(f'axes."{a.path}"', list(a.values), "sweeps a gust or turbulence field: add its kind to wind.kind")
    if "turbulence" in wind:
        sigma_w(src, w.get("turbulence", {}), axes, wind)
        speed = {a.path: a.values for a in axes}.get("wind.speed_m_s", (wind.get("speed_m_s", P.WindParams.speed_m_s),))
        if min(speed) < turbulence.MIN_TAYLOR_SPEED_M_S:
            swept = "axes" in data and "wind.speed_m_s" in {a.path for a in axes}  # else [wind] gives it
            key = 'axes."wind.speed_m_s"' if swept else "wind.speed_m_s"
            src.fail(
                key,
                min(speed),
                f"turbulence needs a mean wind >= {turbulence.MIN_TAYLOR_SPEED_M_S:g} m/s: its sigma is the intensity "
                "times the mean, so below that every seed would give the same (nearly windless) run",
            )
    if seed_axis is not None:
        if SEED_PATH in {a.path for a in axes}:
            src.fail("wind.turbulence.seeds", seed_axis.values[-1] + 1, f'also given as the axis "{SEED_PATH}"')
        axes = (*axes, seed_axis)
    try:
        p = p.replace(wind=dataclasses.replace(p.wind, **wind))
    except P.ParameterError as e:
        raise ConfigError(f"{src.source}: [wind] {e}") from None
    return p, axes, wind
