"""[system]: the preset and its overrides, checked that the system flies."""

from __future__ import annotations

import dataclasses
import difflib
from typing import Any

import numpy as np

from balloonjax.errors import ConfigError
from balloonjax.io.config.fields import (
    Src,
    boolean,
    check_keys,
    integer,
    number,
)
from balloonjax.model import params as P
from balloonjax.model.constants import G_M_S2
from balloonjax.model.tree import meta_fields


def _overrides(src: Src, key: str, table: Any, cls) -> dict:
    if not isinstance(table, dict):
        src.fail(key, table, "must be a table of field = value")
    fields = {f.name for f in dataclasses.fields(cls)}
    switches = set(meta_fields(cls)) - {"n_segments"}  # n_segments is [system] segments
    check_keys(src, table, fields - {"n_segments"}, f"{key}.")
    out = {}
    for k, v in table.items():
        if k in switches:
            out[k] = boolean(src, f"{key}.{k}", v)
        elif isinstance(v, list):
            arr = [number(src, f"{key}.{k}[{i}]", x) for i, x in enumerate(v)]
            out[k] = np.asarray(arr, dtype=float)
        else:
            out[k] = number(src, f"{key}.{k}", v)
    return out


def build_params(src: Src, sys_t: dict) -> tuple[str, Any]:
    preset = sys_t["preset"]
    if not isinstance(preset, str) or preset not in P.PRESETS:
        close = difflib.get_close_matches(str(preset), sorted(P.PRESETS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        src.fail("system.preset", preset, f"must be one of {sorted(P.PRESETS)}{hint}")
    seg = integer(src, "system.segments", sys_t.get("segments", P.DEFAULT_SEGMENTS[preset]), 1)
    kw = {
        name: _overrides(src, f"system.{name}", sys_t[name], cls)
        for name, cls in (("balloon", P.BalloonParams), ("cable", P.CableParams), ("aero", P.AeroParams))
        if name in sys_t
    }
    opts = _overrides(src, "system.options", sys_t["options"], P.Options) if "options" in sys_t else {}
    try:
        if preset == "full":
            h = number(src, "system.knot_height_m", sys_t.get("knot_height_m", 1000.0), minimum=0, strict=True)
            p = P.full_system(seg, knot_height_m=h, **kw)
        else:
            if "knot_height_m" in sys_t:
                src.fail("system.knot_height_m", sys_t["knot_height_m"], "only for preset 'full'")
            p = P.scaled_system(n_segments=seg, **{k: v for k, v in kw.items() if k != "cable"}, cable=kw.get("cable"))
        if opts:
            p = p.replace(options=dataclasses.replace(p.options, **opts))
    except P.ParameterError as e:
        raise ConfigError(f"{src.source}: [system] {e}") from None
    problem = flight_problem(p)
    if problem:
        src.fail("system", "net lift", problem)
    return preset, p


def lift_and_cable_weight_n(p: P.Params) -> tuple[float, float]:
    """Net lift and cable weight [N]; their difference is the windless anchor tension."""
    return float(P.net_lift_n(p.balloon)), float(p.cable.mass_per_length_kg_m * p.cable.length_m) * G_M_S2


def flight_problem(p: P.Params) -> str | None:
    """Why a system cannot fly without wind (no net lift, or too little for the cable), or None."""
    lift, cable_n = lift_and_cable_weight_n(p)
    if lift <= 0:
        return f"net lift {lift:.1f} N <= 0: the balloon cannot fly without wind"
    if lift <= cable_n:
        return f"net lift {lift:.1f} N cannot hold the {cable_n:.1f} N cable: it would not fly without wind"
    return None
