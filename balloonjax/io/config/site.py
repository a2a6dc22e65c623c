"""The site-climate tables (docs/model.md §22): [climate] and [fatigue], in a sweep file or a file of their
own, each key checked (io.site_report writes what ``balloonjax climate`` makes of them)."""

from __future__ import annotations

import csv
import math
import tomllib
from pathlib import Path

import numpy as np

from balloonjax.errors import ConfigError
from balloonjax.io.config.fields import Src, check_keys
from balloonjax.studies import climate as C
from balloonjax.studies.site import RETURN_YEARS, SiteConfig

CLIMATE_KEYS = {
    "weibull_k",
    "weibull_a_m_s",
    "speeds_m_s",
    "probabilities",
    "means_csv",
    "means_bin_m_s",
    "intensity_model",
    "intensity",
    "intensity_sd",
    "i_ref",
    "period_s",
    "hours_per_year",
    "return_years",
    "contour_years",
}
FATIGUE_KEYS = {"m", "a_d", "range_bins"}
PROBABILITY_TOLERANCE = 1e-6  # a table's probabilities must sum to 1 within this


def _fail(source: str, key: str, value, allowed: str):
    Src(source).fail(key, value, allowed)


def _positive(source: str, key: str, v, *, maximum: float = math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v <= maximum and math.isfinite(v)):
        _fail(source, key, v, f"must be a number in (0, {maximum:g}]")
    return float(v)


def parse_site(data: dict, source: str, base_dir: Path | None = None) -> SiteConfig:
    """[climate] (required) and [fatigue] (optional) of a parsed TOML document, each key checked."""
    if "climate" not in data or not isinstance(data["climate"], dict):
        _fail(source, "climate", data.get("climate"), "missing: a [climate] table (docs/model.md §22)")
    t, f = data["climate"], data.get("fatigue", {})
    for table, allowed, where in ((t, CLIMATE_KEYS, "climate"), (f, FATIGUE_KEYS, "fatigue")):
        check_keys(Src(source), table, allowed, f"{where}.")
    given = [k for k in ("weibull_k", "speeds_m_s", "means_csv") if k in t]
    if len(given) != 1:
        _fail(
            source,
            "climate",
            sorted(t),
            "give the speeds one way: weibull_k and weibull_a_m_s, speeds_m_s and probabilities, or means_csv",
        )
    belongs = {  # keys that only apply to one way of giving the speeds or one intensity model
        "weibull_a_m_s": "weibull_k" in t,
        "probabilities": "speeds_m_s" in t,
        "means_bin_m_s": "means_csv" in t,
        "i_ref": t.get("intensity_model") == "iec",
        "intensity_sd": t.get("intensity_model") == "lognormal",
        "intensity": t.get("intensity_model", "fixed") in ("fixed", "lognormal"),
    }
    for k, applies in belongs.items():
        if k in t and not applies:
            _fail(source, f"climate.{k}", t[k], "does not apply to the climate's other keys (docs/model.md §22)")
    kw: dict = {}
    if "weibull_k" in t:
        kw["weibull_k"] = _positive(source, "climate.weibull_k", t["weibull_k"])
        kw["weibull_a_m_s"] = _positive(source, "climate.weibull_a_m_s", t.get("weibull_a_m_s"))
    elif "speeds_m_s" in t:
        speeds, probs = t["speeds_m_s"], t.get("probabilities")
        if not isinstance(speeds, list) or not speeds:
            _fail(source, "climate.speeds_m_s", speeds, "must be a list of speeds [m/s]")
        if not isinstance(probs, list) or len(probs) != len(speeds):
            _fail(
                source, "climate.probabilities", probs, f"must be a list of {len(speeds)} probabilities, one per speed"
            )
        for i, v in enumerate(speeds):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0:
                _fail(source, f"climate.speeds_m_s[{i}]", v, "must be a speed >= 0 [m/s]")
        if any(b <= a for a, b in zip(speeds[:-1], speeds[1:], strict=True)):
            _fail(source, "climate.speeds_m_s", speeds, "must be strictly ascending")
        for i, v in enumerate(probs):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0:
                _fail(source, f"climate.probabilities[{i}]", v, "must be a probability >= 0")
        if abs(sum(probs) - 1.0) > PROBABILITY_TOLERANCE:
            _fail(source, "climate.probabilities", probs, f"sum to {sum(probs):.6g}: must sum to 1")
        kw["speeds_m_s"], kw["probabilities"] = tuple(map(float, speeds)), tuple(map(float, probs))
    else:
        speeds, probs = _means_table(source, t, base_dir)
        kw["speeds_m_s"], kw["probabilities"] = tuple(speeds), tuple(probs)
    model = t.get("intensity_model", "fixed")
    if model not in C.INTENSITY_MODELS:
        _fail(source, "climate.intensity_model", model, f"must be one of {', '.join(C.INTENSITY_MODELS)}")
    kw["intensity_model"] = model
    if model in ("fixed", "lognormal"):
        kw["intensity"] = _positive(source, "climate.intensity", t.get("intensity"), maximum=1.0)
    if model == "lognormal":
        kw["intensity_sd"] = _positive(source, "climate.intensity_sd", t.get("intensity_sd"))
    if model == "iec":
        kw["i_ref"] = _positive(source, "climate.i_ref", t.get("i_ref", C.Climate.i_ref), maximum=1.0)
    kw["period_s"] = _positive(source, "climate.period_s", t.get("period_s", C.Climate.period_s))
    kw["hours_per_year"] = _positive(
        source, "climate.hours_per_year", t.get("hours_per_year", C.HOURS_PER_YEAR), maximum=8784.0
    )
    years = t.get("return_years", list(RETURN_YEARS))
    if not isinstance(years, list) or not years:
        _fail(source, "climate.return_years", years, "must be a list of return periods [years]")
    years = tuple(_positive(source, f"climate.return_years[{i}]", y) for i, y in enumerate(years))
    contour = _positive(source, "climate.contour_years", t.get("contour_years", 50.0))
    d = C.Fatigue()
    fatigue = C.Fatigue(
        m=_positive(source, "fatigue.m", f.get("m", d.m)),
        a_d=_positive(source, "fatigue.a_d", f.get("a_d", d.a_d)),
        range_bins=_bins(source, f.get("range_bins", d.range_bins)),
    )
    return SiteConfig(climate=C.Climate(**kw), fatigue=fatigue, return_years=years, contour_years=contour)


def _bins(source: str, v) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        _fail(source, "fatigue.range_bins", v, "must be an integer >= 1")
    return v


def _means_table(source: str, t: dict, base_dir: Path | None) -> tuple[np.ndarray, np.ndarray]:
    """The (speed, probability) table of a CSV of measured 10-min means (a ``speed_m_s`` column)."""
    path = Path(t["means_csv"])
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        _fail(source, "climate.means_csv", str(path), "no such file")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "speed_m_s" not in rows[0]:
        _fail(source, "climate.means_csv", str(path), "needs a speed_m_s column of 10-min mean speeds")
    try:
        v = np.array([float(r["speed_m_s"]) for r in rows])
    except (ValueError, TypeError):  # a word, or a row with the cell missing
        _fail(source, "climate.means_csv", str(path), "speed_m_s must hold numbers")
    if np.any(~np.isfinite(v)) or np.any(v < 0):
        _fail(source, "climate.means_csv", str(path), "speed_m_s must be finite and >= 0")
    width = _positive(source, "climate.means_bin_m_s", t.get("means_bin_m_s", 1.0))
    return C.table_from_means(v, width)


def load_site(path: Path) -> tuple[dict, SiteConfig]:
    """The parsed TOML document and its SiteConfig."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"{path}: {e}") from None
    return data, parse_site(data, str(path), path.parent)
