"""Sweep files (TOML) -> validated, typed :class:`SweepConfig`.

Every error is a :class:`ConfigError` with one line naming the file, the key, the value and what
is allowed (with a "did you mean" for unknown keys). The core never sees dicts or strings.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from balloonjax.model import params as P

MAX_SCENARIOS = 1_000_000  # a grid larger than this is refused before anything is compiled


class ConfigError(ValueError):
    """A sweep file is malformed; the message is one line: source, key, value, what is allowed."""


@dataclasses.dataclass(frozen=True)
class Axis:
    """One grid axis: ``name`` (dimension name with unit) and its values."""

    name: str
    values: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class RiskLimits:
    """Thresholds of the risk table (see risk.py). Allowed tension = breaking load / safety factor."""

    breaking_load_n: float = 1.2e5
    safety_factor: float = 3.0
    min_clearance_m: float = 700.0
    max_offset_m: float = 300.0
    max_pitch_excursion_deg: float = 20.0
    caution_fraction: float = 0.8

    @property
    def allowed_tension_n(self) -> float:
        return self.breaking_load_n / self.safety_factor


@dataclasses.dataclass(frozen=True)
class SensitivityConfig:
    """[sensitivity]: parameters to differentiate, winds for the tornado plots, smoothing."""

    params: tuple[str, ...]
    tornado_speeds_m_s: tuple[float, ...]
    smooth: bool


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: system, integration settings, grid axes, metrics and risk settings."""

    source: str
    text: str
    system: str
    params: Any  # balloonjax.params.Params (wind fields are replaced per scenario)
    dt_s: float
    duration_s: float
    output_dt_s: float
    unroll: int
    axes: tuple[Axis, ...]
    ramp_is_rate: bool
    start_s: float
    smooth_ramp: bool
    shear_exponent: float
    steady_window_s: float
    settle_band: float
    risk: RiskLimits
    out_dir: Path
    chunk_size: int | None
    memory_budget_mb: float
    history_scenarios: tuple[tuple[float, float, float], ...]
    sensitivity: SensitivityConfig | None = None

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def n_scenarios(self) -> int:
        return int(np.prod(self.shape))

    def config_hash(self) -> str:
        """Hash of everything that changes the simulated chunks (not risk thresholds, plots, paths or
        chunking: changing those reuses finished chunks)."""
        d = dataclasses.asdict(self)
        for k in ("source", "text", "out_dir", "chunk_size", "memory_budget_mb", "params", "risk", "history_scenarios"):
            d.pop(k)
        d["params"] = _params_fingerprint(self.params)
        blob = json.dumps(d, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def _params_fingerprint(p) -> str:
    import jax

    leaves, tree = jax.tree_util.tree_flatten(p)
    parts = [str(tree)] + [np.asarray(x, dtype=float).tobytes().hex() for x in leaves]
    return hashlib.sha256("|".join(parts).encode()).hexdigest()


# ---- schema ---------------------------------------------------------------------------------

_SECTIONS = {
    "system": {"preset", "segments", "knot_height_m", "balloon", "cable", "aero", "options"},
    "integration": {"dt_s", "duration_s", "output_dt_s", "unroll"},
    "wind": {"speed_m_s", "ramp_s", "ramp_rate_m_s2", "vertical_m_s", "start_s", "smooth_ramp", "shear_exponent"},
    "metrics": {"steady_window_s", "settle_band"},
    "risk": {f.name for f in dataclasses.fields(RiskLimits)},
    "output": {"dir", "history_scenarios"},
    "run": {"chunk_size", "memory_budget_mb"},
    "sensitivity": {"params", "tornado_speeds_m_s", "smooth"},
}
_REQUIRED = {"system": {"preset"}, "wind": {"speed_m_s"}}


class _Src:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, value: Any, allowed: str):
        raise ConfigError(f"{self.source}: {key} = {_show(value)}: {allowed}")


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
    meta_ok = {"rotation_switching", "smooth_switch", "added_mass", "froude_krylov", "smooth_tension"}
    _check_keys(src, table, fields - {"n_segments"}, f"{key}.")
    out = {}
    for k, v in table.items():
        if k in meta_ok:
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
    if float(P.net_lift_n(p.balloon)) <= 0:
        src.fail(
            "system.balloon",
            "net lift",
            f"net lift {float(P.net_lift_n(p.balloon)):.1f} N <= 0: the balloon cannot fly without wind",
        )
    return preset, p


def parse(data: dict, source: str = "<config>", text: str = "", base_dir: Path | None = None) -> SweepConfig:
    """Validate a parsed TOML document into a SweepConfig (pure: no files touched)."""
    from balloonjax.model import cable as C
    from balloonjax.solve.simulate import DEFAULT_DT_S

    src = _Src(source)
    if not isinstance(data, dict):
        src.fail("<root>", data, "must be a TOML table")
    _check_keys(src, data, set(_SECTIONS), "")
    for sec, t in data.items():
        if not isinstance(t, dict):
            src.fail(sec, t, "must be a table ([" + sec + "])")
        _check_keys(src, t, _SECTIONS[sec], f"{sec}.")
    for sec, keys in _REQUIRED.items():
        for k in keys:
            if k not in data.get(sec, {}):
                src.fail(f"{sec}.{k}", None, "missing (required)")
    system, p = _build_params(src, data["system"])

    it = data.get("integration", {})
    dt = _number(src, "integration.dt_s", it.get("dt_s", DEFAULT_DT_S[system]), minimum=0, strict=True)
    limit = C.max_stable_dt_s(p.cable)
    if dt > limit:
        src.fail(
            "integration.dt_s",
            dt,
            f"exceeds the RK4 stability limit {limit:.4g} s of the highest axial "
            f"cable mode (n_segments = {p.cable.n_segments}); use <= {limit:.4g}",
        )
    duration = _number(src, "integration.duration_s", it.get("duration_s", 300.0), minimum=0, strict=True)
    out_dt = _number(src, "integration.output_dt_s", it.get("output_dt_s", 0.5), minimum=0, strict=True)
    if out_dt < dt:
        src.fail("integration.output_dt_s", out_dt, f"must be >= dt_s = {dt:g}")
    if out_dt > duration / 4:
        src.fail("integration.output_dt_s", out_dt, f"must be <= duration_s / 4 = {duration / 4:g}")
    if duration / dt > 5e7:
        src.fail("integration.duration_s", duration, f"{duration / dt:.3g} steps of dt_s: must be <= 5e7")
    unroll = _integer(src, "integration.unroll", it.get("unroll", 1), 1)

    w = data["wind"]
    speed = _axis(src, "wind.speed_m_s", w["speed_m_s"], minimum=0.0)
    if "ramp_s" in w and "ramp_rate_m_s2" in w:
        src.fail("wind.ramp_rate_m_s2", w["ramp_rate_m_s2"], "give either ramp_s or ramp_rate_m_s2, not both")
    is_rate = "ramp_rate_m_s2" in w
    ramp = (
        _axis(src, "wind.ramp_rate_m_s2", w["ramp_rate_m_s2"], minimum=0.0, strict=True)
        if is_rate
        else _axis(src, "wind.ramp_s", w.get("ramp_s", 10.0), minimum=0.0, strict=True)
    )
    vertical = _axis(src, "wind.vertical_m_s", w.get("vertical_m_s", 0.0), minimum=None)
    start = _number(src, "wind.start_s", w.get("start_s", 10.0), minimum=0.0)
    if start >= duration:
        src.fail("wind.start_s", start, f"must be < integration.duration_s = {duration:g}")
    smooth = _bool(src, "wind.smooth_ramp", w.get("smooth_ramp", False))
    shear = _number(src, "wind.shear_exponent", w.get("shear_exponent", 0.0), minimum=0.0)
    axes = (
        Axis("speed_m_s", speed),
        Axis("ramp_rate_m_s2" if is_rate else "ramp_s", ramp),
        Axis("vertical_m_s", vertical),
    )
    n = int(np.prod([len(a.values) for a in axes]))
    if n > MAX_SCENARIOS:
        src.fail("wind", f"{n} scenarios", f"grid too large: must be <= {MAX_SCENARIOS} scenarios")

    m = data.get("metrics", {})
    window = _number(src, "metrics.steady_window_s", m.get("steady_window_s", duration / 10), minimum=0, strict=True)
    if window > duration - start:
        src.fail("metrics.steady_window_s", window, f"must be <= duration_s - start_s = {duration - start:g}")
    band = _number(src, "metrics.settle_band", m.get("settle_band", 0.02), minimum=0, strict=True, maximum=1.0)

    r = data.get("risk", {})
    bounds = {
        "breaking_load_n": {"minimum": 0, "strict": True},
        "safety_factor": {"minimum": 1.0},
        "min_clearance_m": {"minimum": 0, "strict": True},
        "max_offset_m": {"minimum": 0, "strict": True},
        "max_pitch_excursion_deg": {"minimum": 0, "strict": True, "maximum": 180},
        "caution_fraction": {"minimum": 0, "strict": True, "maximum": 1.0},
    }
    risk = RiskLimits(
        **{k: _number(src, f"risk.{k}", r.get(k, getattr(RiskLimits, k)), **b) for k, b in bounds.items()}
    )

    o = data.get("output", {})
    out = o.get("dir", f"runs/{Path(source).stem}")
    if not isinstance(out, str) or not out:
        src.fail("output.dir", out, "must be a non-empty path string")
    out_dir = Path(out)
    if not out_dir.is_absolute() and base_dir is not None:
        out_dir = Path.cwd() / out_dir
    hist = o.get("history_scenarios", [])
    if not isinstance(hist, list):
        src.fail("output.history_scenarios", hist, "must be a list of [speed_m_s, ramp, vertical_m_s]")
    hs = []
    for i, h in enumerate(hist):
        if not (isinstance(h, list) and len(h) == 3):
            src.fail(f"output.history_scenarios[{i}]", h, "must be [speed_m_s, ramp, vertical_m_s]")
        hs.append(tuple(_number(src, f"output.history_scenarios[{i}][{j}]", x) for j, x in enumerate(h)))

    rn = data.get("run", {})
    chunk = rn.get("chunk_size")
    chunk = None if chunk is None or chunk == 0 else _integer(src, "run.chunk_size", chunk, 1)
    budget = _number(src, "run.memory_budget_mb", rn.get("memory_budget_mb", 2048.0), minimum=1.0)
    sens = _sensitivity(src, data["sensitivity"], speed) if "sensitivity" in data else None
    if sens is not None and sens.smooth:
        p = p.replace(options=dataclasses.replace(p.options, smooth_switch=True, smooth_tension=True))
    return SweepConfig(
        source=source,
        text=text,
        system=system,
        params=p,
        dt_s=dt,
        duration_s=duration,
        output_dt_s=out_dt,
        unroll=unroll,
        axes=axes,
        ramp_is_rate=is_rate,
        start_s=start,
        smooth_ramp=smooth,
        shear_exponent=shear,
        steady_window_s=window,
        settle_band=band,
        risk=risk,
        out_dir=out_dir,
        chunk_size=chunk,
        memory_budget_mb=budget,
        history_scenarios=tuple(hs),
        sensitivity=sens,
    )


def _sensitivity(src: _Src, t: dict, speeds: tuple[float, ...]) -> SensitivityConfig:
    from balloonjax.studies.sensitivity import SENS_PARAMS

    names = t.get("params", list(SENS_PARAMS))
    if not isinstance(names, list) or not names:
        src.fail("sensitivity.params", names, "must be a non-empty list of parameter names")
    for i, n in enumerate(names):
        if n not in SENS_PARAMS:
            close = difflib.get_close_matches(str(n), SENS_PARAMS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            src.fail(f"sensitivity.params[{i}]", n, f"unknown parameter (allowed: {', '.join(SENS_PARAMS)}){hint}")
    tornado = _axis(src, "sensitivity.tornado_speeds_m_s", t.get("tornado_speeds_m_s", [speeds[-1]]), minimum=0.0)
    for i, v in enumerate(tornado):
        if v not in speeds:
            src.fail(f"sensitivity.tornado_speeds_m_s[{i}]", v, f"must be one of wind.speed_m_s {list(speeds)}")
    return SensitivityConfig(
        params=tuple(names), tornado_speeds_m_s=tornado, smooth=_bool(src, "sensitivity.smooth", t.get("smooth", False))
    )


def load(path: str | Path) -> SweepConfig:
    """Read and validate a sweep TOML file."""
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
    return parse(data, str(path), text, base_dir=path.parent)
