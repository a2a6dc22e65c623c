"""[calibration]: free parameters, targets and measured series (docs/model.md §18)."""

from __future__ import annotations

import difflib
from pathlib import Path

import numpy as np

from balloonjax.io.config.fields import (
    Src,
    check_keys,
    integer,
    number,
    wind_pair,
)
from balloonjax.io.records import LEGACY_COLUMNS, RecordError, read_record
from balloonjax.model import params as P
from balloonjax.solve import simulate as S
from balloonjax.solve.simulate import SimConfig
from balloonjax.studies.calibration import MODES, PEAKS, QUANTITIES, SERIES, CalibrationConfig, Free, Series, Target
from balloonjax.studies.stability import SHARES

CALIBRATION_SECTIONS = ("balloon", "cable", "aero")  # what a free parameter may be (the targets set the wind)
_FREE_KEYS = {"path", "bounds", "prior"}
_TARGET_KEYS = {"name", "quantity", "wind", "over", "value", "sd", "start_s", "ramp_s", "duration_s", "mode"}
_SERIES_KEYS = {"name", "file", "quantity", "sd"}
_RUN_KEYS = ("start_s", "ramp_s", "duration_s")  # a peak target's run (the steady ones have none)


def parse_calibration(src: Src, t: dict, p: P.Params, sim: SimConfig, base_dir: Path | None) -> CalibrationConfig:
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
        check_keys(src, f, _FREE_KEYS, key + ".")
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
        lo, hi = number(src, f"{key}.bounds[0]", b[0]), number(src, f"{key}.bounds[1]", b[1])
        if not lo < hi:
            src.fail(f"{key}.bounds", b, "must be [lower, upper] with lower < upper")
        prior = f.get("prior")
        if prior is not None:
            if not (isinstance(prior, list) and len(prior) == 2):
                src.fail(f"{key}.prior", prior, "must be [mean, sd]")
            prior = (
                number(src, f"{key}.prior[0]", prior[0]),
                number(src, f"{key}.prior[1]", prior[1], minimum=0.0, strict=True),
            )
        free.append(Free(path=path, lower=lo, upper=hi, prior=prior))
    targets = []
    for i, x in enumerate(target_t):
        key = f"calibration.target[{i}]"
        check_keys(src, x, _TARGET_KEYS, key + ".")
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
            run["start_s"] = number(src, f"{key}.start_s", x.get("start_s", 10.0), minimum=0.0)
            run["ramp_s"] = number(src, f"{key}.ramp_s", x.get("ramp_s", 10.0), minimum=0.0, strict=True)
            run["duration_s"] = number(src, f"{key}.duration_s", x["duration_s"], minimum=0.0, strict=True)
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
        wind = wind_pair(src, f"{key}.wind", x["wind"])
        over = wind_pair(src, f"{key}.over", x["over"]) if "over" in x else None
        if over == wind:
            src.fail(f"{key}.over", x["over"], "is the target's own wind: the ratio is 1 whatever the parameters")
        targets.append(
            Target(
                name=name,
                quantity=q,
                wind=wind,
                over=over,
                value=number(src, f"{key}.value", x["value"]),
                sd=number(src, f"{key}.sd", x["sd"], minimum=0.0, strict=True),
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
        starts=integer(src, "calibration.starts", t.get("starts", 4), 1),
        seed=integer(src, "calibration.seed", t.get("seed", 0), 0),
        max_steps=integer(src, "calibration.max_steps", t.get("max_steps", 64), 1),
    )


def _series(src: Src, key: str, x: dict, sim: SimConfig, base_dir: Path | None) -> Series:
    """One [[calibration.series]]: a measured record (a CSV in history.csv's columns, relative to the
    file), the column it fits and that column's per-sample standard deviation."""
    check_keys(src, x, _SERIES_KEYS, key + ".")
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
    sd = number(src, f"{key}.sd", x["sd"], minimum=0.0, strict=True)
    name = x.get("name", f"{path.stem} {q}")
    if not isinstance(name, str):
        src.fail(f"{key}.name", name, "must be a string")
    series = Series(name=name, quantity=quantity, dt_s=dt, wind=wind, value=value, sd=sd, start_s=t0)
    problem = series.problem(sim.dt_s, S.MIN_STEPS_PER_PIECE[sim.method])
    if problem:
        src.fail(f"{key}.file", x["file"], f"its sample spacing {dt:g} s {problem}")
    return series
