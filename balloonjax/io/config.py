"""Sweep files (TOML) -> a validated, typed :class:`SweepConfig`.

Every error is a :class:`ConfigError` with one line naming the file, the key, the value and what
is allowed (with a "did you mean" for unknown keys and fields). The layers below never see dicts or
strings: they get a :class:`~balloonjax.studies.sweep.SweepSpec`, risk limits and sensitivity settings.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from balloonjax.errors import ConfigError, SimulationError
from balloonjax.io.records import LEGACY_COLUMNS, RecordError, read_record
from balloonjax.io.site import parse_site
from balloonjax.model import params as P
from balloonjax.model import turbulence
from balloonjax.model.constants import G_M_S2
from balloonjax.model.tree import meta_fields
from balloonjax.solve import simulate as S
from balloonjax.solve.equilibrium import windless_heights_m
from balloonjax.solve.simulate import DEFAULT_DT_S, SimConfig
from balloonjax.studies import assumptions as A
from balloonjax.studies import site as site_study
from balloonjax.studies.assumptions import AssumptionsConfig
from balloonjax.studies.calibration import MODES, PEAKS, QUANTITIES, SERIES, CalibrationConfig, Free, Series, Target
from balloonjax.studies.mechanism import MechanismConfig
from balloonjax.studies.risk import RiskLimits
from balloonjax.studies.sensitivity import SENS_PARAMS, SensitivityConfig, path_of
from balloonjax.studies.site import SiteConfig
from balloonjax.studies.stability import SHARES, StabilityConfig
from balloonjax.studies.sweep import DERIVED_AXES, RAMP_RATE, SAMPLE_AXIS, Axis, MetricSettings, SweepSpec

MAX_SCENARIOS = 1_000_000  # a grid larger than this is refused before anything is compiled


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A validated sweep file: what to run (``sweep``), how to judge it (``risk``), optional gradient
    settings (``sensitivity``), where results go and which scenarios the history plot shows
    (coordinates in the order of the axes)."""

    source: str
    text: str
    sweep: SweepSpec
    risk: RiskLimits
    out_dir: Path
    history_scenarios: tuple[tuple[float, ...], ...] = ()
    sensitivity: SensitivityConfig | None = None
    stability: StabilityConfig | None = None
    calibration: CalibrationConfig | None = None
    distributed: Cluster | None = None
    mechanism: MechanismConfig = MechanismConfig()
    assumptions: AssumptionsConfig | None = None
    site: SiteConfig | None = None  # [climate] / [fatigue]: what `balloonjax climate` weights the results with
    step_problem: str | None = None  # loaded for steady studies only: why its RK4 step cannot be taken (parse)

    def require_steps(self) -> None:
        """Refuse a run in time of a file loaded for steady studies whose step is past the RK4 limit."""
        if self.step_problem:
            raise ConfigError(self.step_problem)


@dataclasses.dataclass(frozen=True)
class Cluster:
    """Where a sweep's chunks run as Dask tasks: ``workers`` local processes (a ``LocalCluster``) or the
    existing cluster whose scheduler is at ``scheduler`` (docs/cluster.md)."""

    scheduler: str | None = None
    workers: int | None = None

    def __post_init__(self):
        if (self.scheduler is None) == (self.workers is None):
            raise ConfigError(
                f"distributed: scheduler = {self.scheduler!r}, workers = {self.workers!r}: give exactly one "
                "(a scheduler address such as tcp://host:8786, or a number of local worker processes)"
            )
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1
        ):
            raise ConfigError(f"distributed.workers = {self.workers!r}: must be an integer >= 1 (local processes)")
        if self.scheduler is not None and (not isinstance(self.scheduler, str) or not self.scheduler.strip()):
            raise ConfigError(f"distributed.scheduler = {self.scheduler!r}: must be an address such as tcp://host:8786")


# ---- schema ---------------------------------------------------------------------------------

_SECTIONS = {
    "system": {"preset", "segments", "knot_height_m", "balloon", "cable", "aero", "options"},
    "integration": {
        "dt_s",
        "duration_s",
        "output_dt_s",
        "unroll",
        "method",
        "tolerance",
        "newton_iterations",
        "jacobian_every",
    },
    "wind": {
        "kind",
        "speed_m_s",
        "ramp_s",
        "ramp_rate_m_s2",
        "vertical_m_s",
        "start_s",
        "smooth_ramp",
        "shear_exponent",
        "shear",
        "roughness_m",
        "gust",
        "turbulence",
    },
    "axes": None,  # any "section.field" path, checked against the parameters
    "metrics": {"steady_window_s", "settle_band", "snap_window_s", "snap_factor"},
    "risk": {f.name for f in dataclasses.fields(RiskLimits)},
    "output": {"dir", "history_scenarios"},
    "distributed": {"scheduler", "workers"},
    "run": {"chunk_size", "memory_budget_mb"},
    "sensitivity": {"params", "tornado_speeds_m_s", "smooth"},
    "stability": {f.name for f in dataclasses.fields(StabilityConfig)},
    "mechanism": {f.name for f in dataclasses.fields(MechanismConfig)},
    "assumptions": None,  # method, samples, seed and "section.field" = [low, high] or "documented"
    "climate": None,  # checked by io.site (docs/model.md §22)
    "fatigue": None,
    "calibration": {"free", "target", "series", "starts", "seed", "max_steps"},
}
_REQUIRED = {"system": {"preset"}}


class _Src:
    def __init__(self, source: str, steps: bool = True):
        self.source = source
        self.steps = steps  # whether the file's time step is checked now (False: for steady studies)
        self.step_problem: str | None = None  # the first time-step refusal, when not checked now

    def message(self, key: str, value: Any, allowed: str) -> str:
        return f"{self.source}: {key} = {_show(value)}: {allowed}"

    def fail(self, key: str, value: Any, allowed: str):
        raise ConfigError(self.message(key, value, allowed))

    def step(self, key: str, value: Any, allowed: str) -> None:
        """A time step the explicit integrator cannot take: refused now, or kept for whatever steps in time."""
        if self.steps:
            self.fail(key, value, allowed)
        if self.step_problem is None:
            self.step_problem = self.message(key, value, allowed)


def _show(v: Any) -> str:
    s = json.dumps(v, default=str) if not isinstance(v, str) else repr(v)
    return s if len(s) < 80 else s[:77] + "..."


def _check_keys(src: _Src, table: dict, allowed: set[str], where: str) -> None:
    for k in table:
        if k not in allowed:
            close = difflib.get_close_matches(k, sorted(allowed), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            src.fail(f"{where}{k}", table[k], f"unknown key (allowed: {', '.join(sorted(allowed))}){hint}")


def _number(
    src: _Src, key: str, v: Any, *, minimum: float | None = None, strict: bool = False, maximum: float | None = None
) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        src.fail(key, v, "must be a number")
    v = float(v)
    if not math.isfinite(v):
        src.fail(key, v, "must be finite")
    if minimum is not None and (v <= minimum if strict else v < minimum):
        src.fail(key, v, f"must be {'>' if strict else '>='} {minimum:g}")
    if maximum is not None and v > maximum:
        src.fail(key, v, f"must be <= {maximum:g}")
    return v


def _integer(src: _Src, key: str, v: Any, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        src.fail(key, v, f"must be an integer >= {minimum}")
    if v < minimum:
        src.fail(key, v, f"must be an integer >= {minimum}")
    return v


def _bool(src: _Src, key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        src.fail(key, v, "must be true or false")
    return v


def _axis(src: _Src, key: str, v: Any, *, minimum: float | None, strict: bool = False) -> tuple[float, ...]:
    """A list of numbers, a single number, or {start, stop, num} (inclusive, like numpy.linspace)."""
    if isinstance(v, dict):
        _check_keys(src, v, {"start", "stop", "num"}, f"{key}.")
        for k in ("start", "stop", "num"):
            if k not in v:
                src.fail(f"{key}.{k}", None, "missing: a range needs start, stop and num")
        num = _integer(src, f"{key}.num", v["num"], 1)
        if num > MAX_SCENARIOS:
            src.fail(f"{key}.num", num, f"must be <= {MAX_SCENARIOS}")
        a = _number(src, f"{key}.start", v["start"], minimum=minimum, strict=strict)
        b = _number(src, f"{key}.stop", v["stop"], minimum=minimum, strict=strict)
        vals = tuple(float(x) for x in np.linspace(a, b, num))
    elif isinstance(v, list):
        if not v:
            src.fail(key, v, "empty axis: give at least one value")
        vals = tuple(_number(src, f"{key}[{i}]", x, minimum=minimum, strict=strict) for i, x in enumerate(v))
    elif isinstance(v, (int, float)) and not isinstance(v, bool):
        vals = (_number(src, key, v, minimum=minimum, strict=strict),)
    else:
        src.fail(key, v, "must be a number, a list of numbers or {start, stop, num}")
    if len(set(vals)) != len(vals):
        src.fail(key, list(vals), "values must be distinct")
    return vals


def _overrides(src: _Src, key: str, table: Any, cls) -> dict:
    if not isinstance(table, dict):
        src.fail(key, table, "must be a table of field = value")
    fields = {f.name for f in dataclasses.fields(cls)}
    switches = set(meta_fields(cls)) - {"n_segments"}  # n_segments is [system] segments
    _check_keys(src, table, fields - {"n_segments"}, f"{key}.")
    out = {}
    for k, v in table.items():
        if k in switches:
            out[k] = _bool(src, f"{key}.{k}", v)
        elif isinstance(v, list):
            arr = [_number(src, f"{key}.{k}[{i}]", x) for i, x in enumerate(v)]
            out[k] = np.asarray(arr, dtype=float)
        else:
            out[k] = _number(src, f"{key}.{k}", v)
    return out


def _build_params(src: _Src, sys_t: dict) -> tuple[str, Any]:
    preset = sys_t["preset"]
    if not isinstance(preset, str) or preset not in P.PRESETS:
        close = difflib.get_close_matches(str(preset), sorted(P.PRESETS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        src.fail("system.preset", preset, f"must be one of {sorted(P.PRESETS)}{hint}")
    seg = _integer(src, "system.segments", sys_t.get("segments", P.DEFAULT_SEGMENTS[preset]), 1)
    kw = {
        name: _overrides(src, f"system.{name}", sys_t[name], cls)
        for name, cls in (("balloon", P.BalloonParams), ("cable", P.CableParams), ("aero", P.AeroParams))
        if name in sys_t
    }
    opts = _overrides(src, "system.options", sys_t["options"], P.Options) if "options" in sys_t else {}
    try:
        if preset == "full":
            h = _number(src, "system.knot_height_m", sys_t.get("knot_height_m", 1000.0), minimum=0, strict=True)
            p = P.full_system(seg, knot_height_m=h, **kw)
        else:
            if "knot_height_m" in sys_t:
                src.fail("system.knot_height_m", sys_t["knot_height_m"], "only for preset 'full'")
            p = P.scaled_system(n_segments=seg, **{k: v for k, v in kw.items() if k != "cable"}, cable=kw.get("cable"))
        if opts:
            p = p.replace(options=dataclasses.replace(p.options, **opts))
    except P.ParameterError as e:
        raise ConfigError(f"{src.source}: [system] {e}") from None
    problem = _flight_problem(p)
    if problem:
        src.fail("system", "net lift", problem)
    return preset, p


def _lift_and_cable_weight_n(p: P.Params) -> tuple[float, float]:
    """Net lift and cable weight [N]; their difference is the windless anchor tension."""
    return float(P.net_lift_n(p.balloon)), float(p.cable.mass_per_length_kg_m * p.cable.length_m) * G_M_S2


def _flight_problem(p: P.Params) -> str | None:
    """Why a system cannot fly without wind (no net lift, or too little for the cable), or None."""
    lift, cable_n = _lift_and_cable_weight_n(p)
    if lift <= 0:
        return f"net lift {lift:.1f} N <= 0: the balloon cannot fly without wind"
    if lift <= cable_n:
        return f"net lift {lift:.1f} N cannot hold the {cable_n:.1f} N cable: it would not fly without wind"
    return None


def _wind_fixed(src: _Src, w: dict) -> dict:
    """[wind] fields that are the same in every scenario (start, smoothing, shear profile)."""
    start = _number(src, "wind.start_s", w.get("start_s", 10.0), minimum=0.0)
    if w.get("shear", "power") == "log" and "shear_exponent" in w:
        src.fail("wind.shear_exponent", w["shear_exponent"], 'is the power law\'s: give it with shear = "power"')
    if w.get("shear", "power") != "log" and "roughness_m" in w:
        src.fail("wind.roughness_m", w["roughness_m"], 'is the log law\'s: give it with shear = "log"')
    return {
        "start_s": start,
        "smooth_ramp": _bool(src, "wind.smooth_ramp", w.get("smooth_ramp", False)),
        # above 1 the wind would grow faster than the height: no boundary layer does (open terrain ~1/7)
        "shear_exponent": _number(
            src, "wind.shear_exponent", w.get("shear_exponent", 0.0), minimum=0.0, maximum=MAX_SHEAR_EXPONENT
        ),
        "shear": _choice(src, "wind.shear", w.get("shear", "power"), P.SHEARS),
        "roughness_m": _number(
            src, "wind.roughness_m", w.get("roughness_m", P.WindParams.roughness_m), minimum=0.0, strict=True
        ),
    }


MAX_SHEAR_EXPONENT = 1.0  # [wind] shear_exponent: measured ones lie at 0.1-0.4, 1/7 over open terrain
WIND_KINDS = ("ramp", "1-cosine", "iec-eog", "turbulence")  # [wind] kind: the mean ramp plus these
_GUST_KEYS = {  # [wind.gust] key -> (WindParams field, lower bound, strict)
    "speed_m_s": ("gust_speed_m_s", None, False),
    "vertical_m_s": ("gust_vertical_m_s", None, False),
    "start_s": ("gust_start_s", 0.0, False),
    "duration_s": ("gust_duration_s", 0.0, True),
    "length_m": ("gust_length_m", 0.0, True),
}
_TURBULENCE_KEYS = {  # [wind.turbulence] numeric key -> (WindParams field, lower bound, strict)
    "intensity": ("turbulence_intensity", 0.0, False),
    "vertical_intensity": ("vertical_intensity", 0.0, False),
    "vertical_ratio": ("vertical_ratio", 0.0, False),
    "length_u_m": ("length_u_m", 0.0, True),
    "length_w_m": ("length_w_m", 0.0, True),
    "coherence_decay": ("coherence_decay", 0.0, True),
    "coherence_length_m": ("coherence_length_m", 0.0, True),
    "seed": ("turbulence_seed", 0.0, False),  # and a whole number (below)
}
_GUST_FIELDS = {v[0] for v in _GUST_KEYS.values()}
_TURBULENCE_FIELDS = {v[0] for v in _TURBULENCE_KEYS.values()}
SEED_PATH = "wind.turbulence_seed"


def _choice(src: _Src, key: str, v: Any, allowed: tuple[str, ...]) -> str:
    if v not in allowed:
        close = difflib.get_close_matches(str(v), allowed, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        src.fail(key, v, f"must be one of {', '.join(allowed)}{hint}")
    return v


def _wind_kinds(src: _Src, w: dict, sim: SimConfig, knot_m: float) -> tuple[dict, Axis | None]:
    """[wind] kind (combinable: "ramp" always, one gust shape, "turbulence") and the [wind.gust] and
    [wind.turbulence] tables (docs/model.md §15) -> WindParams fields, and the seed axis when
    [wind.turbulence] seeds = N (seeds 0..N-1, the last dimension)."""
    kinds = w.get("kind", "ramp")
    kinds = [kinds] if isinstance(kinds, str) else kinds
    if not isinstance(kinds, list) or not kinds:
        src.fail("wind.kind", kinds, f"must be a kind or a list of kinds ({', '.join(WIND_KINDS)})")
    for i, k in enumerate(kinds):
        _choice(src, f"wind.kind[{i}]", k, WIND_KINDS)
    gusts = [k for k in kinds if k in P.GUSTS]
    if len(gusts) > 1:
        src.fail("wind.kind", kinds, "one gust shape at a time (1-cosine or iec-eog)")
    out: dict[str, Any] = {"gust": gusts[0] if gusts else "none"}
    for table, on in (("gust", bool(gusts)), ("turbulence", "turbulence" in kinds)):
        t = w.get(table, {})
        if not isinstance(t, dict):
            src.fail(f"wind.{table}", t, "must be a table ([wind." + table + "])")
        if t and not on:
            need = "1-cosine or iec-eog" if table == "gust" else "turbulence"
            src.fail(f"wind.{table}", t, f"given, but wind.kind {kinds} has no {need}: add it to wind.kind")
    g = w.get("gust", {})
    _check_keys(src, g, set(_GUST_KEYS), "wind.gust.")
    if "duration_s" in g and "length_m" in g:
        src.fail("wind.gust.length_m", g["length_m"], "give either duration_s or length_m, not both")
    for key, (field, lo, strict) in _GUST_KEYS.items():
        if key in g:
            out[field] = _number(src, f"wind.gust.{key}", g[key], minimum=lo, strict=strict)
    start = out.get("gust_start_s", P.WindParams.gust_start_s)
    if gusts and start >= sim.duration_s:
        src.fail("wind.gust.start_s", start, "must be < duration_s")
    if "turbulence" not in kinds:
        return out, None
    t = w.get("turbulence", {})
    _check_keys(src, t, {*_TURBULENCE_KEYS, "spectrum", "coherence", "dt_s", "seeds"}, "wind.turbulence.")
    spectrum = _choice(src, "wind.turbulence.spectrum", t.get("spectrum", "dryden"), turbulence.SPECTRA)
    out["turbulence"] = spectrum
    out["coherence"] = _choice(src, "wind.turbulence.coherence", t.get("coherence", "iec"), turbulence.COHERENCES)
    grid = _number(src, "wind.turbulence.dt_s", t.get("dt_s", P.WindParams.turbulence_dt_s), minimum=0, strict=True)
    out["turbulence_dt_s"] = grid
    if "intensity" not in t:
        src.fail("wind.turbulence.intensity", None, "missing: sigma_u / mean speed (e.g. 0.1)")
    length_u, length_w, ratio = turbulence.mil_hdbk_1797(knot_m, spectrum)  # defaults at the knot height
    defaults = {"length_u_m": length_u, "length_w_m": length_w}
    if "vertical_intensity" not in t:  # sigma_w / sigma_u: it follows an axis over the intensity (_sigma_w)
        defaults["vertical_ratio"] = ratio
    for key, (field, lo, strict) in _TURBULENCE_KEYS.items():
        if key in t:
            out[field] = _number(src, f"wind.turbulence.{key}", t[key], minimum=lo, strict=strict)
        elif key in defaults:
            out[field] = defaults[key]
    for key in ("intensity", "vertical_intensity"):
        if key in t:
            _number(src, f"wind.turbulence.{key}", t[key], maximum=1.0)
    if "seed" in t and _integer(src, "wind.turbulence.seed", t["seed"], 0) >= P.SEED_LIMIT:
        src.fail("wind.turbulence.seed", t["seed"], f"must be < {P.SEED_LIMIT} (a PRNG key)")
    problem = turbulence.step_problem(
        P.WindParams(**{k: out[k] for k in ("turbulence", "turbulence_dt_s")}),
        sim.dt_s,
        S.MIN_STEPS_PER_PIECE[sim.method],
    )
    if problem:
        src.fail("wind.turbulence.dt_s", grid, problem)
    seed_axis = None
    if "seeds" in t:
        if "seed" in t:
            src.fail("wind.turbulence.seeds", t["seeds"], "give either seed (one) or seeds (a count), not both")
        n = _integer(src, "wind.turbulence.seeds", t["seeds"], 2)  # statistics over seeds need two; seed = k for one
        seed_axis = Axis(SEED_PATH, tuple(float(k) for k in range(n)))
    return out, seed_axis


def _sigma_w(src: _Src, t: dict, axes: tuple[Axis, ...], wind: dict) -> None:
    """sigma_w given one way (docs/model.md §15): vertical_intensity (sigma_w / U) or vertical_ratio
    (sigma_w / sigma_u), fixed in [wind.turbulence] or as an axis, MIL-HDBK-1797's ratio when neither
    is; and sigma_w / U <= 1 in every combination of the axes (``wind`` updated in place)."""
    swept = {a.path[5:]: a.values for a in axes if a.path.startswith("wind.")}
    keys = ("vertical_intensity", "vertical_ratio")
    where = {k: f'axes."wind.{k}"' if k in swept else f"wind.turbulence.{k}" for k in keys}
    given = [k for k in keys if k in t or k in swept]
    if len(given) == 2:
        value = list(swept.get("vertical_ratio", ())) or t.get("vertical_ratio")
        src.fail(
            where["vertical_ratio"], value, "give vertical_intensity or vertical_ratio (fixed or an axis), not both"
        )
    if "vertical_intensity" in swept:
        wind["vertical_ratio"] = 0.0  # no MIL-HDBK-1797 ratio on top of a swept sigma_w / U

    def largest(k):
        return max(swept.get(k, (wind.get(k, getattr(P.WindParams, k)),)))

    vi, r, i = (largest(k) for k in (*keys, "turbulence_intensity"))
    total = P.vertical_turbulence_intensity(vi, r, i)
    if total > 1.0:
        key = "axes" if {*keys, "turbulence_intensity"} & set(swept) else where[(given or keys)[0]]
        src.fail(
            key,
            f"vertical_intensity {vi:g} + vertical_ratio {r:g} x turbulence_intensity {i:g} = {total:g}",
            "must be <= 1 (sigma_w / mean speed)",
        )


# the [wind] keys that were the grid before [axes] existed: (key, path, lower bound, strict)
_WIND_AXES = (
    ("speed_m_s", "wind.speed_m_s", 0.0, False),
    ("ramp_s", "wind.ramp_s", 0.0, True),
    ("ramp_rate_m_s2", RAMP_RATE, 0.0, True),
    ("vertical_m_s", "wind.vertical_m_s", None, False),
)


def _target_winds(src: _Src, data: dict, w: dict) -> dict:
    """A calibration file that gives no wind grid sweeps its targets' winds: the distinct speeds and
    verticals of their ``wind`` and ``over`` pairs (what ``balloonjax sweep`` of it, or of its
    fitted.toml, runs); {} when the file gives a grid or has no targets."""
    cal = data.get("calibration")
    if any(k in w for k in ("speed_m_s", "vertical_m_s")) or not isinstance(cal, dict):
        return {}
    targets = cal.get("target", [])
    pairs = [
        _wind_pair(src, f"calibration.target[{i}].{k}", x[k])
        for i, x in enumerate(targets if isinstance(targets, list) else [])
        if isinstance(x, dict)
        for k in ("wind", "over")
        if k in x
    ]
    if not pairs:
        return {}
    return {"speed_m_s": sorted({s for s, _ in pairs}), "vertical_m_s": sorted({v for _, v in pairs})}


def _legacy_axes(src: _Src, w: dict) -> tuple[Axis, ...]:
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
        axes.append(Axis(path, _axis(src, f"wind.{key}", w.get(key, defaults.get(key)), minimum=lo, strict=strict)))
    return tuple(axes)


def _grid_axes(src: _Src, t: dict, w: dict, p: P.Params) -> tuple[tuple[Axis, ...], dict]:
    """[axes] "section.field" = values (in file order: the Dataset's dims). [wind] then holds fixed
    values only. Returns the axes and the fixed [wind] speed / ramp / vertical values."""
    fixed = {}
    for key, path, lo, strict in _WIND_AXES:
        if key in w:
            if isinstance(w[key], (list, dict)):
                src.fail(f"wind.{key}", w[key], f'with an [axes] table, sweep it there as "{path}" = [...]')
            fixed[key] = _number(src, f"wind.{key}", w[key], minimum=lo, strict=strict)
    if "ramp_rate_m_s2" in fixed:  # the ramp follows each scenario's amplitude: that is an axis
        src.fail(
            "wind.ramp_rate_m_s2", fixed["ramp_rate_m_s2"], f'with an [axes] table, give it as "{RAMP_RATE}" = [rate]'
        )
    if not t:
        src.fail("axes", t, 'empty: give at least one "section.field" = [values]')
    axes = []
    for path, v in t.items():
        key = f"axes.{_show(path)}"
        if path not in DERIVED_AXES:
            try:
                P.check_path(p, path)
            except P.ParameterError as e:
                src.fail(key, v, str(e).split(": ", 1)[1])
        field = path.split(".", 1)[-1]
        if field in fixed:
            src.fail(key, v, f"also given as a fixed value in [wind] {field}; give it in one place")
        bound = next(((lo, strict) for _, q, lo, strict in _WIND_AXES if q == path), (None, False))
        vals = _axis(src, key, v, minimum=bound[0], strict=bound[1])
        axes.append(Axis(path, vals))
    paths = [a.path for a in axes]
    if RAMP_RATE in paths and ("wind.ramp_s" in paths or "ramp_s" in fixed):
        src.fail(f"axes.{_show(RAMP_RATE)}", t[RAMP_RATE], "give either a ramp duration or a ramp rate, not both")
    return tuple(axes), fixed


MAX_CHECKED_VARIANTS = 100_000  # design combinations validated one by one on the host


def _toml_keys(message: str) -> str:
    """A parameter-level message in the sweep file's keys (cable.x -> system.cable.x, n_segments ->
    system.segments)."""
    return message.replace("cable.", "system.cable.").replace("n_segments", "system.segments")


def _check_gust_end(src: _Src, w: P.WindParams, axes: tuple[Axis, ...], sim: SimConfig) -> None:
    """A gust of fixed duration (fixed or swept, start likewise) must end inside the run: its latest
    start plus its longest duration <= duration_s (a gust given by length_m lasts length / speed)."""
    if w.gust == "none" or float(w.gust_length_m) > 0:
        return
    swept = {a.path: a.values for a in axes}
    starts = swept.get("wind.gust_start_s", (float(w.gust_start_s),))
    durations = swept.get("wind.gust_duration_s", (float(w.gust_duration_s),))
    end = max(starts) + max(durations)
    if end > sim.duration_s:
        key = 'axes."wind.gust_duration_s"' if "wind.gust_duration_s" in swept else "wind.gust.duration_s"
        src.fail(
            key,
            max(durations),
            f"the gust ends at {end:g} s, after the run (integration.duration_s = {sim.duration_s:g}): "
            "shorten it, start it earlier or run longer",
        )


def _check_variants(
    src: _Src, p: P.Params, axes: tuple[Axis, ...], sim: SimConfig, window_s: float, samples=()
) -> list[tuple[str, P.Params]]:
    """Every value of an axis must be valid for its field; a swept start must leave the steady window
    after it; every combination of the design (non-wind) axes must fly and keep the RK4 step stable.
    Returns (description, parameters) of each design variant (the base alone without design axes)."""
    for a in axes:
        if a.path in DERIVED_AXES:
            continue
        for i, v in enumerate(a.values):
            key = f"axes.{_show(a.path)}[{i}]"
            try:
                P.replace_paths(p, {a.path: v})
            except P.ParameterError as e:
                src.fail(key, v, str(e))
            if a.path == "wind.start_s" and v > sim.duration_s - window_s:
                src.fail(key, v, f"must be <= duration_s - steady_window_s = {sim.duration_s - window_s:g}")
    _check_gust_end(src, p.wind, axes, sim)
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
        problem = _flight_problem(q)
        if problem:
            src.fail("axes", where, problem)
        problem = S.step_limit_problem(q.cable, sim.dt_s) if sim.method == "rk4" else None
        if problem:
            src.step("axes", where, f"integration.dt_s = {sim.dt_s:g} {_toml_keys(problem)}")
        variants.append((where, q))
    return variants


def parse(
    data: dict, source: str = "<config>", text: str = "", base_dir: Path | None = None, *, steady_only: bool = False
) -> SweepConfig:
    """Validate a parsed TOML document into a SweepConfig (pure: no files touched). ``steady_only``: for
    the studies that take no time step (stability, sensitivity, a calibration without peak targets or
    series), an RK4 step past its stability limit is kept in ``step_problem`` instead of refused."""
    src = _Src(source, steps=not steady_only)
    if not isinstance(data, dict):
        src.fail("<root>", data, "must be a TOML table")
    _check_keys(src, data, set(_SECTIONS), "")
    for sec, t in data.items():
        if not isinstance(t, dict):
            src.fail(sec, t, "must be a table ([" + sec + "])")
        if _SECTIONS[sec] is not None:
            _check_keys(src, t, _SECTIONS[sec], f"{sec}.")
    for sec, keys in _REQUIRED.items():
        for k in keys:
            if k not in data.get(sec, {}):
                src.fail(f"{sec}.{k}", None, "missing (required)")
    system, p = _build_params(src, data["system"])

    it = data.get("integration", {})
    method = _choice(src, "integration.method", it.get("method", SimConfig.method), S.METHODS)
    dt = _number(src, "integration.dt_s", it.get("dt_s", DEFAULT_DT_S[system]), minimum=0, strict=True)
    problem = S.step_limit_problem(p.cable, dt) if method == "rk4" else None  # the implicit step has none (§19)
    if problem:
        src.step("integration.dt_s", dt, _toml_keys(problem))
    duration = _number(src, "integration.duration_s", it.get("duration_s", 300.0), minimum=0, strict=True)
    out_dt = _number(src, "integration.output_dt_s", it.get("output_dt_s", 0.5), minimum=0, strict=True)
    if out_dt < dt:
        src.fail("integration.output_dt_s", out_dt, f"must be >= dt_s = {dt:g}")
    if out_dt > duration / 4:
        src.fail("integration.output_dt_s", out_dt, f"must be <= duration_s / 4 = {duration / 4:g}")
    if duration / dt > 5e7:
        src.fail("integration.duration_s", duration, f"{duration / dt:.3g} steps of dt_s: must be <= 5e7")
    unroll = _integer(src, "integration.unroll", it.get("unroll", 1), 1)
    implicit = {
        "method": method,
        "tolerance": _number(
            src, "integration.tolerance", it.get("tolerance", SimConfig.tolerance), minimum=0, strict=True
        ),
        **{
            k: _integer(src, f"integration.{k}", it.get(k, getattr(SimConfig, k)), 1)
            for k in ("newton_iterations", "jacobian_every")
        },
    }
    m = data.get("metrics", {})
    snap = {
        k: _number(src, f"metrics.{k}", m.get(k, getattr(SimConfig, k)), minimum=0, strict=True)
        for k in ("snap_window_s", "snap_factor")
    }
    if snap["snap_window_s"] < 2 * dt:
        src.fail("metrics.snap_window_s", snap["snap_window_s"], f"must be >= 2 dt_s = {2 * dt:g} to hold a snap")
    try:  # SimConfig holds the rules between its fields (a whole number of steps per frame)
        sim = SimConfig(dt_s=dt, duration_s=duration, output_dt_s=out_dt, unroll=unroll, **snap, **implicit)
    except SimulationError as e:
        src.fail("integration.output_dt_s", out_dt, str(e).split(": ", 1)[1])

    w = data.get("wind", {})
    wind = _wind_fixed(src, w)
    if wind["start_s"] >= duration:
        src.fail("wind.start_s", wind["start_s"], f"must be < integration.duration_s = {duration:g}")
    h0 = float(windless_heights_m(p)[-1])
    kinds, seed_axis = _wind_kinds(src, w, sim, h0)
    wind.update(kinds)
    if "axes" in data:
        axes, fixed = _grid_axes(src, data["axes"], w, p)
        wind.update({k: v for k, v in fixed.items() if k != "ramp_rate_m_s2"})
        if "ramp_rate_m_s2" in fixed:  # a fixed rate: the ramp lasts |amplitude| / rate
            amp = math.hypot(fixed.get("speed_m_s", 0.0), fixed.get("vertical_m_s", 0.0))
            wind["ramp_s"] = amp / fixed["ramp_rate_m_s2"] if amp > 0 else 1.0
    else:
        axes = _legacy_axes(src, {**_target_winds(src, data, w), **w})
    for a in axes:
        off = (a.path[5:] in _GUST_FIELDS and wind["gust"] == "none") or (
            a.path[5:] in _TURBULENCE_FIELDS and "turbulence" not in wind
        )
        if a.path.startswith("wind.") and off:
            src.fail(f'axes."{a.path}"', list(a.values), "sweeps a gust or turbulence field: add its kind to wind.kind")
    if "turbulence" in wind:
        _sigma_w(src, w.get("turbulence", {}), axes, wind)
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
        raise ConfigError(f"{source}: [wind] {e}") from None
    assume, axes, samples = None, axes, ()
    if "assumptions" in data:
        assume, axes, samples = _assumptions(src, data["assumptions"], p, axes, wind)
    n = int(np.prod([len(a.values) for a in axes]))
    if n > MAX_SCENARIOS:
        src.fail("axes", f"{n} scenarios", f"grid too large: must be <= {MAX_SCENARIOS} scenarios")

    start = wind["start_s"]
    default = MetricSettings.default(duration)
    window = m.get("steady_window_s", default.steady_window_s)
    window = _number(src, "metrics.steady_window_s", window, minimum=0, strict=True)
    if window > duration - start:
        src.fail("metrics.steady_window_s", window, f"must be <= duration_s - start_s = {duration - start:g}")
    variants = _check_variants(src, p, axes, sim, window, samples)
    # checked in file order (messages cite the file's index), stored ascending: results, maps and
    # tables read in order whatever order the file gave
    axes = tuple(dataclasses.replace(a, values=tuple(sorted(a.values))) for a in axes)
    band = m.get("settle_band", default.settle_band)
    band = _number(src, "metrics.settle_band", band, minimum=0, strict=True, maximum=1.0)

    r = data.get("risk", {})
    bounds = {
        "breaking_load_n": {"minimum": 0, "strict": True},
        "safety_factor": {"minimum": 1.0},
        "min_clearance_m": {"minimum": 0, "strict": True},
        "max_offset_m": {"minimum": 0, "strict": True},
        "max_pitch_excursion_deg": {"minimum": 0, "strict": True, "maximum": 180},
        "caution_fraction": {"minimum": 0, "strict": True, "maximum": 1.0},
        "seed_quantile": {"minimum": 0, "strict": True, "maximum": 1.0},
        "min_tension_n": {"minimum": 0},
    }
    risk = RiskLimits(
        **{k: _number(src, f"risk.{k}", r.get(k, getattr(RiskLimits, k)), **b) for k, b in bounds.items()},
        slack_limit=_bool(src, "risk.slack_limit", r.get("slack_limit", RiskLimits.slack_limit)),
    )
    for where, q in variants if risk.slack_limit else ():
        lift, cable_n = _lift_and_cable_weight_n(q)
        anchor0 = lift - cable_n
        if risk.min_tension_n >= anchor0:
            src.fail(
                "risk.min_tension_n",
                risk.min_tension_n,
                f"must be below the windless anchor tension {anchor0:.0f} N (net lift - cable weight"
                f"{'; ' + where if where else ''}): at or above it every scenario is unsafe",
            )
    if risk.min_clearance_m >= h0:
        src.fail(
            "risk.min_clearance_m",
            risk.min_clearance_m,
            f"must be below the windless knot height {h0:.1f} m: it is the lowest allowed knot height, "
            "so at or above it every scenario is unsafe",
        )

    o = data.get("output", {})
    out = o.get("dir", f"runs/{Path(source).stem}")
    if not isinstance(out, str) or not out:
        src.fail("output.dir", out, "must be a non-empty path string")
    out_dir = Path(out)
    if not out_dir.is_absolute() and base_dir is not None:
        out_dir = Path.cwd() / out_dir
    hist = o.get("history_scenarios", [])
    dims = ", ".join(a.dim for a in axes)
    if not isinstance(hist, list):
        src.fail("output.history_scenarios", hist, f"must be a list of [{dims}]")
    hs = []
    for i, h in enumerate(hist):
        if not (isinstance(h, list) and len(h) == len(axes)):
            src.fail(f"output.history_scenarios[{i}]", h, f"must be [{dims}] (one value per axis)")
        hs.append(tuple(_number(src, f"output.history_scenarios[{i}][{j}]", x) for j, x in enumerate(h)))

    rn = data.get("run", {})
    chunk = rn.get("chunk_size")
    chunk = None if chunk is None or chunk == 0 else _integer(src, "run.chunk_size", chunk, 1)
    budget = _number(src, "run.memory_budget_mb", rn.get("memory_budget_mb", 2048.0), minimum=1.0)
    sens = _sensitivity(src, data["sensitivity"], axes) if "sensitivity" in data else None
    stab = _stability(src, data["stability"], axes, p) if "stability" in data else None
    calib = _calibration(src, data["calibration"], p, sim, base_dir) if "calibration" in data else None
    if src.step_problem and calib is not None and (calib.series or any(t.dynamic for t in calib.targets)):
        raise ConfigError(src.step_problem)  # its peak targets and series are runs in time
    mech = _mechanism(src, data.get("mechanism", {}))
    site_cfg = parse_site(data, source, base_dir) if "climate" in data or "fatigue" in data else None
    dist = None
    if "distributed" in data:
        try:
            dist = Cluster(**data["distributed"])
        except ConfigError as e:
            raise ConfigError(f"{source}: {e}") from None
    spec = SweepSpec(
        system=system,
        params=p,
        sim=sim,
        axes=axes,
        metrics=MetricSettings(steady_window_s=window, settle_band=band),
        chunk_size=chunk,
        memory_budget_mb=budget,
        samples=samples,
        # with a site climate each chunk counts its own fatigue cycles where it runs (docs/model.md §22)
        fatigue=(
            site_study.fatigue_count(site_cfg, risk, site_study.transient_of(p.wind)) if site_cfg is not None else None
        ),
    )
    return SweepConfig(
        source=source,
        text=text,
        sweep=spec,
        risk=risk,
        out_dir=out_dir,
        history_scenarios=tuple(hs),
        sensitivity=sens,
        stability=stab,
        calibration=calib,
        distributed=dist,
        mechanism=mech,
        assumptions=assume,
        site=site_cfg,
        step_problem=src.step_problem,
    )


def _speeds(src: _Src, table: str, t: dict, axes: tuple[Axis, ...]) -> tuple[float, ...]:
    speed_axis = next((a for a in axes if a.path == "wind.speed_m_s"), None)
    if speed_axis is None:
        src.fail(table, t, 'needs a wind speed axis ([wind] speed_m_s or [axes] "wind.speed_m_s")')
    return speed_axis.values


def _param_names(src: _Src, table: str, names: Any, axes: tuple[Axis, ...], *, empty: bool = False) -> tuple:
    """[table] params: sensitivity names (SENS_PARAMS), none of them also a sweep axis."""
    if not isinstance(names, list) or (not names and not empty):
        src.fail(f"{table}.params", names, "must be a " + ("" if empty else "non-empty ") + "list of parameter names")
    for i, n in enumerate(names):
        if n not in SENS_PARAMS:
            close = difflib.get_close_matches(str(n), SENS_PARAMS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            src.fail(f"{table}.params[{i}]", n, f"unknown parameter (allowed: {', '.join(SENS_PARAMS)}){hint}")
        if path_of(n) in {a.path for a in axes}:
            src.fail(f"{table}.params[{i}]", n, f"is also the axis {path_of(n)!r}: differentiate it or sweep it")
    return tuple(names)


def _tornado(src: _Src, table: str, t: dict, speeds: tuple[float, ...]) -> tuple[float, ...]:
    tornado = _axis(src, f"{table}.tornado_speeds_m_s", t.get("tornado_speeds_m_s", [speeds[-1]]), minimum=0.0)
    for i, v in enumerate(tornado):
        if v not in speeds:
            src.fail(f"{table}.tornado_speeds_m_s[{i}]", v, f"must be one of wind.speed_m_s {list(speeds)}")
    return tornado


def _sensitivity(src: _Src, t: dict, axes: tuple[Axis, ...]) -> SensitivityConfig:
    speeds = _speeds(src, "sensitivity", t, axes)
    return SensitivityConfig(
        params=_param_names(src, "sensitivity", t.get("params", list(SENS_PARAMS)), axes),
        tornado_speeds_m_s=_tornado(src, "sensitivity", t, speeds),
        smooth=_bool(src, "sensitivity.smooth", t.get("smooth", False)),
    )


CALIBRATION_SECTIONS = ("balloon", "cable", "aero")  # what a free parameter may be (the targets set the wind)
_FREE_KEYS = {"path", "bounds", "prior"}
_TARGET_KEYS = {"name", "quantity", "wind", "over", "value", "sd", "start_s", "ramp_s", "duration_s", "mode"}
_SERIES_KEYS = {"name", "file", "quantity", "sd"}
_RUN_KEYS = ("start_s", "ramp_s", "duration_s")  # a peak target's run (the steady ones have none)


def _wind_pair(src: _Src, key: str, v: Any) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2):
        src.fail(key, v, "must be [speed_m_s, vertical_m_s]")
    speed = _number(src, f"{key}[0]", v[0], minimum=0.0)
    vertical = _number(src, f"{key}[1]", v[1])
    for k, x in ((0, speed), (1, vertical)):
        if abs(x) > P.MAX_WIND_M_S:
            src.fail(f"{key}[{k}]", x, f"must be in magnitude <= {P.MAX_WIND_M_S:g} m/s, the model's range")
    return (speed, vertical)


def _calibration(src: _Src, t: dict, p: P.Params, sim: SimConfig, base_dir: Path | None) -> CalibrationConfig:
    """[calibration] with [[calibration.free]] (path, bounds, prior), [[calibration.target]] (name,
    quantity, wind, over, value, sd) and [[calibration.series]] (name, file, quantity, sd) tables
    (docs/model.md §18)."""
    free_t, target_t, series_t = t.get("free", []), t.get("target", []), t.get("series", [])
    if not isinstance(free_t, list) or not free_t or not all(isinstance(f, dict) for f in free_t):
        src.fail("calibration.free", free_t, "must be one or more [[calibration.free]] tables (path, bounds)")
    for name, tables in (("target", target_t), ("series", series_t)):
        if not isinstance(tables, list) or not all(isinstance(x, dict) for x in tables):
            src.fail(f"calibration.{name}", tables, f"must be [[calibration.{name}]] tables")
    if not target_t and not series_t:
        src.fail("calibration.target", target_t, "must be one or more [[calibration.target]] (or .series) tables")
    free, seen = [], set()
    for i, f in enumerate(free_t):
        key = f"calibration.free[{i}]"
        _check_keys(src, f, _FREE_KEYS, key + ".")
        path = f.get("path")
        if not isinstance(path, str):
            src.fail(f"{key}.path", path, "must be a parameter path such as 'balloon.ref_area_m2'")
        try:
            P.check_path(p, path)
        except P.ParameterError as e:
            src.fail(f"{key}.path", path, str(e).split(": ", 1)[1])
        if path.split(".")[0] not in CALIBRATION_SECTIONS:
            src.fail(f"{key}.path", path, f"must be in {', '.join(CALIBRATION_SECTIONS)} (the targets set the wind)")
        if path in seen:
            src.fail(f"{key}.path", path, "is already free")
        seen.add(path)
        b = f.get("bounds")
        if not (isinstance(b, list) and len(b) == 2):
            src.fail(f"{key}.bounds", b, "must be [lower, upper]")
        lo, hi = _number(src, f"{key}.bounds[0]", b[0]), _number(src, f"{key}.bounds[1]", b[1])
        if not lo < hi:
            src.fail(f"{key}.bounds", b, "must be [lower, upper] with lower < upper")
        prior = f.get("prior")
        if prior is not None:
            if not (isinstance(prior, list) and len(prior) == 2):
                src.fail(f"{key}.prior", prior, "must be [mean, sd]")
            prior = (
                _number(src, f"{key}.prior[0]", prior[0]),
                _number(src, f"{key}.prior[1]", prior[1], minimum=0.0, strict=True),
            )
        free.append(Free(path=path, lower=lo, upper=hi, prior=prior))
    targets = []
    for i, x in enumerate(target_t):
        key = f"calibration.target[{i}]"
        _check_keys(src, x, _TARGET_KEYS, key + ".")
        q = x.get("quantity")
        allowed = (*QUANTITIES, *PEAKS, *MODES)
        if q not in allowed:
            close = difflib.get_close_matches(str(q), allowed, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            src.fail(f"{key}.quantity", q, f"unknown quantity (allowed: {', '.join(allowed)}){hint}")
        run = {}
        if q in PEAKS:
            if "duration_s" not in x:
                src.fail(f"{key}.duration_s", None, f"missing: a {q} target is of a run of this length [s]")
            run["start_s"] = _number(src, f"{key}.start_s", x.get("start_s", 10.0), minimum=0.0)
            run["ramp_s"] = _number(src, f"{key}.ramp_s", x.get("ramp_s", 10.0), minimum=0.0, strict=True)
            run["duration_s"] = _number(src, f"{key}.duration_s", x["duration_s"], minimum=0.0, strict=True)
            if run["duration_s"] <= run["start_s"] + run["ramp_s"]:
                src.fail(f"{key}.duration_s", run["duration_s"], "must be longer than start_s + ramp_s")
        else:
            for k in _RUN_KEYS:
                if k in x:
                    src.fail(f"{key}.{k}", x[k], f"is for a peak target ({', '.join(PEAKS)}); {q} is steady")
        if q in MODES:
            if x.get("mode") not in SHARES:
                src.fail(f"{key}.mode", x.get("mode"), f"must name the mode's label: one of {', '.join(SHARES)}")
            run["mode"] = x["mode"]
        elif "mode" in x:
            src.fail(f"{key}.mode", x["mode"], f"is for a mode target ({', '.join(MODES)})")
        for need in ("wind", "value", "sd"):
            if need not in x:
                src.fail(f"{key}.{need}", None, "missing")
        name = x.get("name", f"target {i}")
        if not isinstance(name, str):
            src.fail(f"{key}.name", name, "must be a string")
        wind = _wind_pair(src, f"{key}.wind", x["wind"])
        over = _wind_pair(src, f"{key}.over", x["over"]) if "over" in x else None
        if over == wind:
            src.fail(f"{key}.over", x["over"], "is the target's own wind: the ratio is 1 whatever the parameters")
        targets.append(
            Target(
                name=name,
                quantity=q,
                wind=wind,
                over=over,
                value=_number(src, f"{key}.value", x["value"]),
                sd=_number(src, f"{key}.sd", x["sd"], minimum=0.0, strict=True),
                **run,
            )
        )
    series = tuple(_series(src, f"calibration.series[{i}]", x, sim, base_dir) for i, x in enumerate(series_t))
    names = [t.name for t in targets]
    for i, x in enumerate(series):
        if x.name in names:
            src.fail(f"calibration.series[{i}].name", x.name, "is already the name of a target or series")
        names.append(x.name)
    return CalibrationConfig(
        free=tuple(free),
        targets=tuple(targets),
        series=series,
        starts=_integer(src, "calibration.starts", t.get("starts", 4), 1),
        seed=_integer(src, "calibration.seed", t.get("seed", 0), 0),
        max_steps=_integer(src, "calibration.max_steps", t.get("max_steps", 64), 1),
    )


def _series(src: _Src, key: str, x: dict, sim: SimConfig, base_dir: Path | None) -> Series:
    """One [[calibration.series]]: a measured record (a CSV in history.csv's columns, relative to the
    file), the column it fits and that column's per-sample standard deviation."""
    _check_keys(src, x, _SERIES_KEYS, key + ".")
    for need in ("file", "quantity", "sd"):
        if need not in x:
            src.fail(f"{key}.{need}", None, "missing")
    q = x["quantity"]
    q = LEGACY_COLUMNS.get(q, q) if isinstance(q, str) else q  # (a column's earlier name reads as before)
    if not isinstance(q, str) or q not in SERIES:
        close = difflib.get_close_matches(str(q), SERIES, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        src.fail(f"{key}.quantity", x["quantity"], f"must be a history.csv column: one of {', '.join(SERIES)}{hint}")
    if not isinstance(x["file"], str) or not x["file"]:
        src.fail(f"{key}.file", x["file"], "must be the path of a CSV record")
    path = Path(x["file"])
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    quantity = q
    try:
        t0, dt, wind, value = read_record(path, quantity)
    except RecordError as e:
        src.fail(f"{key}.file", x["file"], str(e))
    if wind[0, 0] < 0.0:
        src.fail(f"{key}.file", x["file"], f"its first downwind wind {wind[0, 0]:g} m/s must be >= 0 (the mean wind)")
    if np.max(np.abs(wind)) > P.MAX_WIND_M_S:
        top = np.max(np.abs(wind))
        src.fail(f"{key}.file", x["file"], f"its wind reaches {top:g} m/s: at most {P.MAX_WIND_M_S:g} (the model)")
    sd = _number(src, f"{key}.sd", x["sd"], minimum=0.0, strict=True)
    name = x.get("name", f"{path.stem} {q}")
    if not isinstance(name, str):
        src.fail(f"{key}.name", name, "must be a string")
    series = Series(name=name, quantity=quantity, dt_s=dt, wind=wind, value=value, sd=sd, start_s=t0)
    problem = series.problem(sim.dt_s, S.MIN_STEPS_PER_PIECE[sim.method])
    if problem:
        src.fail(f"{key}.file", x["file"], f"its sample spacing {dt:g} s {problem}")
    return series


def _assumptions(
    src: _Src, t: dict, p: P.Params, axes: tuple[Axis, ...], wind: dict
) -> tuple[AssumptionsConfig, tuple[Axis, ...], tuple]:
    """[assumptions] (docs/model.md §21): method, samples, seed, and each sampled field's range, [low, high] or
    "documented" (its plausible range, studies.assumptions.RANGES). Returns the config, the axes with the
    samples' (one SAMPLE_AXIS for "lhs", one per field for "grid") and the Latin hypercube's values."""
    d = AssumptionsConfig(ranges=())
    method = _choice(src, "assumptions.method", t.get("method", d.method), A.METHODS)
    n = _integer(src, "assumptions.samples", t.get("samples", d.samples), 2)
    seed = _integer(src, "assumptions.seed", t.get("seed", d.seed), 0)
    ranges = []
    swept = {a.path for a in axes}
    for path, v in t.items():
        if path in ("method", "samples", "seed"):
            continue
        key = f"assumptions.{_show(path)}"
        if "." not in path:
            src.fail(
                key,
                v,
                'unknown key (allowed: method, samples, seed, and "section.field" = [low, high] or "documented")',
            )
        try:
            P.check_path(p, path)
        except P.ParameterError as e:
            src.fail(key, v, str(e).split(": ", 1)[1])
        if path in swept:
            src.fail(key, v, "also an [axes] axis: sample it or sweep it, not both")
        if path.startswith("wind.") and path[5:] in _TURBULENCE_FIELDS and "turbulence" not in wind:
            src.fail(key, v, "samples a turbulence field: add turbulence to wind.kind")
        if v == "documented":
            if path not in A.RANGES:
                src.fail(key, v, f"no documented range (documented: {', '.join(A.RANGES)}); give [low, high]")
            lo, hi = A.documented_range(path, float(P.get_path(p, path)))
        elif isinstance(v, list) and len(v) == 2:
            lo, hi = (_number(src, f"{key}[{i}]", x) for i, x in enumerate(v))
            if hi < lo:
                src.fail(key, v, "upper < lower: give [low, high]")
        else:
            src.fail(key, v, 'must be [low, high] or "documented"')
        for x in (lo, hi):
            try:
                P.replace_paths(p, {path: x})
            except P.ParameterError as e:
                src.fail(key, v, f"{x:g} is outside the field's allowed values: {e}")
        if method == "grid" and hi == lo:
            src.fail(key, v, 'a zero range on a grid: use method = "lhs", or fix the value in [system]')
        ranges.append((path, lo, hi))
    if not ranges:
        src.fail("assumptions", t, 'samples nothing: give at least one "section.field" = [low, high] or "documented"')
    cfg = AssumptionsConfig(ranges=tuple(ranges), method=method, samples=n, seed=seed)
    if method == "grid":
        return cfg, (*axes, *(Axis(q, tuple(float(x) for x in vals)) for q, vals in A.grid_values(cfg).items())), ()
    values = A.lhs_values(cfg)
    samples = tuple((q, tuple(float(x) for x in vals)) for q, vals in values.items())
    return cfg, (*axes, Axis(SAMPLE_AXIS, tuple(float(i) for i in range(n)))), samples


def _mechanism(src: _Src, t: dict) -> MechanismConfig:
    """[mechanism] (docs/model.md §20): the window, the match tolerance and the quasi-static fraction."""
    d = MechanismConfig()

    def fraction(key: str) -> float:
        return _number(src, f"mechanism.{key}", t.get(key, getattr(d, key)), minimum=0.0, strict=True, maximum=1.0)

    return MechanismConfig(
        enabled=_bool(src, "mechanism.enabled", t.get("enabled", d.enabled)),
        window_s=_number(src, "mechanism.window_s", t.get("window_s", d.window_s), minimum=0.0, strict=True),
        match_tolerance=fraction("match_tolerance"),
        quasi_static_fraction=fraction("quasi_static_fraction"),
    )


def default_sensitivity(cfg: SweepConfig) -> SensitivityConfig:
    """An empty [sensitivity] table's settings for a file that has none (its grid checked as for one)."""
    return _sensitivity(_Src(cfg.source), {}, cfg.sweep.axes)


def default_stability(cfg: SweepConfig) -> StabilityConfig:
    """An empty [stability] table's settings for a file that has none (its grid checked as for one)."""
    return _stability(_Src(cfg.source), {}, cfg.sweep.axes, cfg.sweep.params)


def _stability(src: _Src, t: dict, axes: tuple[Axis, ...], p: P.Params) -> StabilityConfig:
    """[stability] (docs/model.md §17): about a steady wind only, so no gust or turbulence kind."""
    speeds = _speeds(src, "stability", t, axes)
    if p.wind.gust != "none" or p.wind.turbulence != "none":
        kinds = [k for k in (p.wind.gust, p.wind.turbulence) if k != "none"]
        src.fail("wind.kind", kinds, 'stability linearises about a steady wind: use kind = "ramp" in a stability file')
    d = StabilityConfig()
    return StabilityConfig(
        zeta_min=_number(src, "stability.zeta_min", t.get("zeta_min", d.zeta_min), minimum=0.0),
        params=_param_names(src, "stability", t.get("params", list(d.params)), axes, empty=True),
        modes=_integer(src, "stability.modes", t.get("modes", d.modes), 1),
        tornado_speeds_m_s=_tornado(src, "stability", t, speeds),
        smooth=_bool(src, "stability.smooth", t.get("smooth", d.smooth)),
    )


def load(path: str | Path, *, steady_only: bool = False) -> SweepConfig:
    """Read and validate a sweep TOML file (``steady_only``: see :func:`parse`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot read: {e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: TOML syntax error: {e}") from None
    return parse(data, str(path), text, base_dir=path.parent, steady_only=steady_only)
