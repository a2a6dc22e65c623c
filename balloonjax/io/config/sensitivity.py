"""[sensitivity]: the steady outputs' gradients (the README's sensitivity section), and the speed and parameter
checks it shares with [stability]."""

from __future__ import annotations

import difflib
from typing import Any

from balloonjax.io.config.fields import (
    Src,
    axis_values,
    boolean,
)
from balloonjax.studies.sensitivity import SENS_PARAMS, SensitivityConfig, path_of
from balloonjax.studies.sweep import Axis


def steady_speeds(src: Src, table: str, t: dict, axes: tuple[Axis, ...]) -> tuple[float, ...]:
    speed_axis = next((a for a in axes if a.path == "wind.speed_m_s"), None)
    if speed_axis is None:
        src.fail(table, t, 'needs a wind speed axis ([wind] speed_m_s or [axes] "wind.speed_m_s")')
    return speed_axis.values


def param_names(src: Src, table: str, names: Any, axes: tuple[Axis, ...], *, empty: bool = False) -> tuple:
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


def tornado_speeds(src: Src, table: str, t: dict, speeds: tuple[float, ...]) -> tuple[float, ...]:
    tornado = axis_values(src, f"{table}.tornado_speeds_m_s", t.get("tornado_speeds_m_s", [speeds[-1]]), minimum=0.0)
    for i, v in enumerate(tornado):
        if v not in speeds:
            src.fail(f"{table}.tornado_speeds_m_s[{i}]", v, f"must be one of wind.speed_m_s {list(speeds)}")
    return tornado


def parse_sensitivity(src: Src, t: dict, axes: tuple[Axis, ...]) -> SensitivityConfig:
    speeds = steady_speeds(src, "sensitivity", t, axes)
    return SensitivityConfig(
        params=param_names(src, "sensitivity", t.get("params", list(SENS_PARAMS)), axes),
        tornado_speeds_m_s=tornado_speeds(src, "sensitivity", t, speeds),
        smooth=boolean(src, "sensitivity.smooth", t.get("smooth", False)),
    )
