"""[assumptions] (docs/model.md §21)."""

from __future__ import annotations

from balloonjax.io.config.fields import (
    Src,
    choice,
    integer,
    number,
    show,
)
from balloonjax.io.config.wind import (
    TURBULENCE_FIELDS,
)
from balloonjax.model import params as P
from balloonjax.studies import assumptions as A
from balloonjax.studies.assumptions import AssumptionsConfig
from balloonjax.studies.sweep import SAMPLE_AXIS, Axis


def parse_assumptions(
    src: Src, t: dict, p: P.Params, axes: tuple[Axis, ...], wind: dict
) -> tuple[AssumptionsConfig, tuple[Axis, ...], tuple]:
    """[assumptions] (docs/model.md §21): method, samples, seed, and each sampled field's range, [low, high] or
    "documented" (its plausible range, studies.assumptions.RANGES). Returns the config, the axes with the
    samples' (one SAMPLE_AXIS for "lhs", one per field for "grid") and the Latin hypercube's values."""
    d = AssumptionsConfig(ranges=())
    method = choice(src, "assumptions.method", t.get("method", d.method), A.METHODS)
    n = integer(src, "assumptions.samples", t.get("samples", d.samples), 2)
    seed = integer(src, "assumptions.seed", t.get("seed", d.seed), 0)
    ranges = []
    swept = {a.path for a in axes}
    for path, v in t.items():
        if path in ("method", "samples", "seed"):
            continue
        key = f"assumptions.{show(path)}"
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
        if path.startswith("wind.") and path[5:] in TURBULENCE_FIELDS and "turbulence" not in wind:
            src.fail(key, v, "samples a turbulence field: add turbulence to wind.kind")
        if v == "documented":
            if path not in A.RANGES:
                src.fail(key, v, f"no documented range (documented: {', '.join(A.RANGES)}); give [low, high]")
            lo, hi = A.documented_range(path, float(P.get_path(p, path)))
        elif isinstance(v, list) and len(v) == 2:
            lo, hi = (number(src, f"{key}[{i}]", x) for i, x in enumerate(v))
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
