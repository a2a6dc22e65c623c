"""The value checkers of every sweep-file table: each failure is one line naming the file, the key, the value
and what is allowed."""

from __future__ import annotations

import difflib
import json
import math
from typing import Any

import numpy as np

from balloonjax.errors import ConfigError
from balloonjax.model import params as P

MAX_SCENARIOS = 1_000_000  # a grid larger than this is refused before anything is compiled


class Src:
    """The file being read: every check fails through it, in one line naming the file, the key, the
    value and what is allowed."""

    def __init__(self, source: str, steps: bool = True):
        self.source = source
        self.steps = steps  # whether the file's time step is checked now (False: for steady studies)
        self.step_problem: str | None = None  # the first time-step refusal, when not checked now

    def message(self, key: str, value: Any, allowed: str) -> str:
        return f"{self.source}: {key} = {show(value)}: {allowed}"

    def fail(self, key: str, value: Any, allowed: str):
        raise ConfigError(self.message(key, value, allowed))

    def step(self, key: str, value: Any, allowed: str) -> None:
        """A time step the explicit integrator cannot take: refused now, or kept for whatever steps in time."""
        if self.steps:
            self.fail(key, value, allowed)
        if self.step_problem is None:
            self.step_problem = self.message(key, value, allowed)


def show(v: Any) -> str:
    s = json.dumps(v, default=str) if not isinstance(v, str) else repr(v)
    return s if len(s) < 80 else s[:77] + "..."


def check_keys(src: Src, table: dict, allowed: set[str], where: str) -> None:
    for k in table:
        if k not in allowed:
            close = difflib.get_close_matches(k, sorted(allowed), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            src.fail(f"{where}{k}", table[k], f"unknown key (allowed: {', '.join(sorted(allowed))}){hint}")


def number(
    src: Src, key: str, v: Any, *, minimum: float | None = None, strict: bool = False, maximum: float | None = None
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


def integer(src: Src, key: str, v: Any, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        src.fail(key, v, f"must be an integer >= {minimum}")
    if v < minimum:
        src.fail(key, v, f"must be an integer >= {minimum}")
    return v


def boolean(src: Src, key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        src.fail(key, v, "must be true or false")
    return v


def axis_values(src: Src, key: str, v: Any, *, minimum: float | None, strict: bool = False) -> tuple[float, ...]:
    """A list of numbers, a single number, or {start, stop, num} (inclusive, like numpy.linspace)."""
    if isinstance(v, dict):
        check_keys(src, v, {"start", "stop", "num"}, f"{key}.")
        for k in ("start", "stop", "num"):
            if k not in v:
                src.fail(f"{key}.{k}", None, "missing: a range needs start, stop and num")
        num = integer(src, f"{key}.num", v["num"], 1)
        if num > MAX_SCENARIOS:
            src.fail(f"{key}.num", num, f"must be <= {MAX_SCENARIOS}")
        a = number(src, f"{key}.start", v["start"], minimum=minimum, strict=strict)
        b = number(src, f"{key}.stop", v["stop"], minimum=minimum, strict=strict)
        vals = tuple(float(x) for x in np.linspace(a, b, num))
    elif isinstance(v, list):
        if not v:
            src.fail(key, v, "empty axis: give at least one value")
        vals = tuple(number(src, f"{key}[{i}]", x, minimum=minimum, strict=strict) for i, x in enumerate(v))
    elif isinstance(v, (int, float)) and not isinstance(v, bool):
        vals = (number(src, key, v, minimum=minimum, strict=strict),)
    else:
        src.fail(key, v, "must be a number, a list of numbers or {start, stop, num}")
    if len(set(vals)) != len(vals):
        src.fail(key, list(vals), "values must be distinct")
    return vals


def choice(src: Src, key: str, v: Any, allowed: tuple[str, ...]) -> str:
    if v not in allowed:
        close = difflib.get_close_matches(str(v), allowed, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        src.fail(key, v, f"must be one of {', '.join(allowed)}{hint}")
    return v


def toml_keys(message: str) -> str:
    """A parameter-level message in the sweep file's keys (cable.x -> system.cable.x, n_segments ->
    system.segments)."""
    return message.replace("cable.", "system.cable.").replace("n_segments", "system.segments")


def wind_pair(src: Src, key: str, v: Any) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2):
        src.fail(key, v, "must be [speed_m_s, vertical_m_s]")
    speed = number(src, f"{key}[0]", v[0], minimum=0.0)
    vertical = number(src, f"{key}[1]", v[1])
    for k, x in ((0, speed), (1, vertical)):
        if abs(x) > P.MAX_WIND_M_S:
            src.fail(f"{key}[{k}]", x, f"must be in magnitude <= {P.MAX_WIND_M_S:g} m/s, the model's range")
    return (speed, vertical)
