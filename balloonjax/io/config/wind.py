"""[wind]: the fixed wind fields, the gust and turbulence kinds and their tables."""

from __future__ import annotations

from typing import Any

from balloonjax.io.config.fields import (
    Src,
    boolean,
    check_keys,
    choice,
    integer,
    number,
)
from balloonjax.model import params as P
from balloonjax.model import turbulence
from balloonjax.solve import simulate as S
from balloonjax.solve.simulate import SimConfig
from balloonjax.studies.sweep import Axis


def wind_fixed(src: Src, w: dict) -> dict:
    """[wind] fields that are the same in every scenario (start, smoothing, shear profile)."""
    start = number(src, "wind.start_s", w.get("start_s", 10.0), minimum=0.0)
    if w.get("shear", "power") == "log" and "shear_exponent" in w:
        src.fail("wind.shear_exponent", w["shear_exponent"], 'is the power law\'s: give it with shear = "power"')
    if w.get("shear", "power") != "log" and "roughness_m" in w:
        src.fail("wind.roughness_m", w["roughness_m"], 'is the log law\'s: give it with shear = "log"')
    return {
        "start_s": start,
        "smooth_ramp": boolean(src, "wind.smooth_ramp", w.get("smooth_ramp", False)),
        # above 1 the wind would grow faster than the height: no boundary layer does (open terrain ~1/7)
        "shear_exponent": number(
            src, "wind.shear_exponent", w.get("shear_exponent", 0.0), minimum=0.0, maximum=MAX_SHEAR_EXPONENT
        ),
        "shear": choice(src, "wind.shear", w.get("shear", "power"), P.SHEARS),
        "roughness_m": number(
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
GUST_FIELDS = {v[0] for v in _GUST_KEYS.values()}
TURBULENCE_FIELDS = {v[0] for v in _TURBULENCE_KEYS.values()}
SEED_PATH = "wind.turbulence_seed"


def wind_kinds(src: Src, w: dict, sim: SimConfig, knot_m: float) -> tuple[dict, Axis | None]:
    """[wind] kind (combinable: "ramp" always, one gust shape, "turbulence") and the [wind.gust] and
    [wind.turbulence] tables (docs/model.md §15) -> WindParams fields, and the seed axis when
    [wind.turbulence] seeds = N (seeds 0..N-1, the last dimension)."""
    kinds = w.get("kind", "ramp")
    kinds = [kinds] if isinstance(kinds, str) else kinds
    if not isinstance(kinds, list) or not kinds:
        src.fail("wind.kind", kinds, f"must be a kind or a list of kinds ({', '.join(WIND_KINDS)})")
    for i, k in enumerate(kinds):
        choice(src, f"wind.kind[{i}]", k, WIND_KINDS)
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
    check_keys(src, g, set(_GUST_KEYS), "wind.gust.")
    if "duration_s" in g and "length_m" in g:
        src.fail("wind.gust.length_m", g["length_m"], "give either duration_s or length_m, not both")
    for key, (field, lo, strict) in _GUST_KEYS.items():
        if key in g:
            out[field] = number(src, f"wind.gust.{key}", g[key], minimum=lo, strict=strict)
    start = out.get("gust_start_s", P.WindParams.gust_start_s)
    if gusts and start >= sim.duration_s:
        src.fail("wind.gust.start_s", start, "must be < duration_s")
    if "turbulence" not in kinds:
        return out, None
    t = w.get("turbulence", {})
    check_keys(src, t, {*_TURBULENCE_KEYS, "spectrum", "coherence", "dt_s", "seeds"}, "wind.turbulence.")
    spectrum = choice(src, "wind.turbulence.spectrum", t.get("spectrum", "dryden"), turbulence.SPECTRA)
    out["turbulence"] = spectrum
    out["coherence"] = choice(src, "wind.turbulence.coherence", t.get("coherence", "iec"), turbulence.COHERENCES)
    grid = number(src, "wind.turbulence.dt_s", t.get("dt_s", P.WindParams.turbulence_dt_s), minimum=0, strict=True)
    out["turbulence_dt_s"] = grid
    if "intensity" not in t:
        src.fail("wind.turbulence.intensity", None, "missing: sigma_u / mean speed (e.g. 0.1)")
    length_u, length_w, ratio = turbulence.mil_hdbk_1797(knot_m, spectrum)  # defaults at the knot height
    defaults = {"length_u_m": length_u, "length_w_m": length_w}
    if "vertical_intensity" not in t:  # sigma_w / sigma_u: it follows an axis over the intensity (sigma_w)
        defaults["vertical_ratio"] = ratio
    for key, (field, lo, strict) in _TURBULENCE_KEYS.items():
        if key in t:
            out[field] = number(src, f"wind.turbulence.{key}", t[key], minimum=lo, strict=strict)
        elif key in defaults:
            out[field] = defaults[key]
    for key in ("intensity", "vertical_intensity"):
        if key in t:
            number(src, f"wind.turbulence.{key}", t[key], maximum=1.0)
    if "seed" in t and integer(src, "wind.turbulence.seed", t["seed"], 0) >= P.SEED_LIMIT:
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
        n = integer(src, "wind.turbulence.seeds", t["seeds"], 2)  # statistics over seeds need two; seed = k for one
        seed_axis = Axis(SEED_PATH, tuple(float(k) for k in range(n)))
    return out, seed_axis


def sigma_w(src: Src, t: dict, axes: tuple[Axis, ...], wind: dict) -> None:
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


def check_gust_end(src: Src, w: P.WindParams, axes: tuple[Axis, ...], sim: SimConfig) -> None:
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
