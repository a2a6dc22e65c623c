"""A calibration's report: calibration.json, residuals.csv, fitted.toml, summary.md and the residual plots
(docs/model.md §18)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import tomli_w

from balloonjax.io import plots, records, results
from balloonjax.io.config import SweepConfig
from balloonjax.io.files import atomic_write_text, ensure_dir
from balloonjax.studies import calibration


def calibration_json(result: calibration.FitResult) -> str:
    """The fit as strict JSON: values, standard errors, correlations (null where undefined), flags."""

    def clean(a):
        a = np.asarray(a, dtype=float)
        return [None if not np.isfinite(x) else float(x) for x in a.ravel()] if a.ndim else float(a)

    corr = np.asarray(result.correlation, dtype=float)
    doc = {
        "parameters": [
            {
                "path": n,
                "nominal": float(result.nominal[i]),
                "fitted": float(result.values[i]),
                "std_error": None if not np.isfinite(result.std_error[i]) else float(result.std_error[i]),
                "at_bound": bool(result.at_bound[i]),
            }
            for i, n in enumerate(result.names)
        ],
        "correlation": [[None if not np.isfinite(x) else float(x) for x in row] for row in corr],
        "cost_before": float(result.cost_before),
        "cost_after": float(result.cost_after),
        "starts": [
            {"start": clean(s), "fitted": clean(f), "cost": None if not np.isfinite(c) else float(c), "steps": int(n)}
            for s, f, c, n in zip(
                result.start_values, result.start_fits, result.start_costs, result.start_steps, strict=True
            )
        ],
        "unidentified_combinations": result.unidentified,
        "steady_states_converged": result.converged,
    }
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def calibration_markdown(cfg: SweepConfig, result: calibration.FitResult) -> str:
    """summary.md of a calibration: the fitted values with standard errors, per-target residuals,
    what could not be fitted or separated."""
    c = cfg.calibration
    lines = [
        f"# Calibration: {cfg.source}",
        "",
        f"{len(c.free)} free parameters, {len(c.targets)} targets, {len(c.series)} series, {c.starts} starts (Levenberg-Marquardt; "
        f"costs {', '.join(f'{x:.4g}' for x in result.start_costs)}). Cost ½Σr² {result.cost_before:.4g} -> "
        f"{result.cost_after:.4g} (r = (model - value) / sd). A fit, not a validation (docs/model.md §18).",
        "",
        "| parameter | nominal | fitted | standard error | note |",
        "|---|---|---|---|---|",
    ]
    for i, n in enumerate(result.names):
        se = result.std_error[i]
        note = "**at its bound**" if result.at_bound[i] else ""
        lines.append(
            f"| {n} | {result.nominal[i]:.6g} | {result.values[i]:.6g} | {se:.3g} | {note} |"
            if np.isfinite(se)
            else f"| {n} | {result.nominal[i]:.6g} | {result.values[i]:.6g} | not identified | {note} |"
        )
    if c.targets:
        lines += ["", "| target | value ± sd | before | after | r after |", "|---|---|---|---|---|"]
    for k, t in enumerate(c.targets):
        r = (result.after[k] - t.value) / t.sd
        lines.append(
            f"| {t.name} | {t.value:.6g} ± {t.sd:.3g} | {result.before[k]:.6g} | {result.after[k]:.6g} | {r:+.2f} |"
        )
    if c.series:
        lines += ["", "| series | samples | rms r before | rms r after | max abs r after |", "|---|---|---|---|---|"]
        rms = {k: _series_rms(c, pred) for k, pred in (("before", result.before), ("after", result.after))}
        worst = [np.max(np.abs(r)) for r in _series_residuals(c, result.after)]
        for j, s in enumerate(c.series):
            lines.append(
                f"| {s.name} | {s.value.size} | {rms['before'][j]:.3g} | {rms['after'][j]:.3g} | {worst[j]:.3g} |"
            )
    best = np.isfinite(result.start_costs) & (result.start_costs <= result.cost_after * (1 + 1e-6) + 1e-12)
    spread = np.ptp(result.start_fits[best], axis=0) > 1e-3 * np.maximum(np.abs(result.values), 1e-12)
    others = int(np.sum(~best))
    lines += [""]
    if best.sum() > 1 and spread.any():
        lines.append(
            f"{int(best.sum())} starts reached the lowest cost at different values of "
            f"{', '.join(n for n, x in zip(result.names, spread, strict=True) if x)}: a valley, not a point "
            "(see below)."
        )
    if others:
        lines.append(f"{others} start(s) ended in a higher local minimum (calibration.json lists every start).")
    if result.unidentified:
        lines += ["", "## Not identified", ""]
        for combo in result.unidentified:
            lines.append(
                "- the targets cannot separate the combination "
                + " ".join(f"{w:+.2f} {n}" for n, w in combo.items())
                + " (relative changes; a near-zero singular value of the normalised Jacobian)"
            )
    if not result.converged:
        lines += ["", "**A steady state at the fitted values did not converge**: the values are not trustworthy."]
    return "\n".join(lines) + "\n"


def _series_residuals(c: calibration.CalibrationConfig, pred: np.ndarray) -> list[np.ndarray]:
    """Each series' normalised residuals (model - sample) / sd of the model values ``pred``."""
    return [(pred[part] - s.value) / s.sd for s, part in zip(c.series, c.series_slices(), strict=True)]


def _series_rms(c: calibration.CalibrationConfig, pred: np.ndarray) -> list[float]:
    """Each series' rms normalised residual (:func:`_series_residuals`)."""
    return [float(np.sqrt(np.mean(r**2))) for r in _series_residuals(c, pred)]


def _series_files(s: calibration.Series, before: np.ndarray, after: np.ndarray, stem: Path, source: str) -> list[Path]:
    """series_<k>.csv and .png of one record: time, wind, the record and the model before and after
    the fit, in the record's columns (history.csv's)."""
    column = s.quantity
    t = s.start_s + np.arange(s.value.size) * s.dt_s
    header = ["time_s", *records.RECORD_WIND, column, f"{column}_before", f"{column}_after"]  # a record itself
    cols = (t, s.wind[:, 0], s.wind[:, 1], s.value, before, after)
    rows = ([f"{v:.10g}" for v in row] for row in zip(*cols, strict=True))
    return [
        atomic_write_text(stem.with_suffix(".csv"), results._csv(header, rows)),
        plots.record_fit(
            t,
            s.wind,
            s.value,
            {"model before": before, "model after": after},
            stem.with_suffix(".png"),
            ylabel=column,
            title=f"{source}: {s.name} (sd {s.sd:.3g})",
        ),
    ]


def fitted_toml(parsed: dict, fitted_system: dict, target_winds: dict | None = None) -> str:
    """fitted.toml (tomli-w): the fitted [system], the [integration] it was fitted with and the file's
    grid (its [axes], its plain [wind] keys, or, for a file that gives none, ``target_winds``: the
    speed_m_s and vertical_m_s lists of its targets), so that it is a whole sweep file every command accepts."""
    doc = {"system": fitted_system}
    if "integration" in parsed:
        doc["integration"] = parsed["integration"]
    wind = {k: v for k, v in parsed.get("wind", {}).items() if not isinstance(v, dict)}
    if "axes" in parsed:
        doc["axes"] = parsed["axes"]
    elif "speed_m_s" not in wind:
        wind.update(target_winds or {})
    if wind:
        doc["wind"] = wind
    head = "# fitted by balloonjax calibrate: standard errors and correlations in calibration.json\n"
    return head + tomli_w.dumps(doc)


def _target_winds(cfg: SweepConfig) -> dict[str, list[float]]:
    """The speeds and verticals the file's grid sweeps (a calibration file without one: its targets')."""
    return {a.path[5:]: list(a.values) for a in cfg.sweep.axes if a.path in ("wind.speed_m_s", "wind.vertical_m_s")}


def write_calibration(cfg: SweepConfig, result: calibration.FitResult, out: Path) -> list[Path]:
    """calibration.json, residuals.csv, fitted.toml (a [system] every command accepts), summary.md and
    residuals.png (normalised residual of each target before and after, each series' rms); per series
    series_<k>.csv (record, model before and after, in the record's columns) and series_<k>.png."""
    import tomllib

    out = ensure_dir(out)
    c = cfg.calibration
    header = ["target", "quantity", "speed_m_s", "vertical_m_s", "over", "value", "sd", "before", "after"]
    rows = [
        [
            t.name,
            t.quantity,
            t.wind[0],
            t.wind[1],
            "" if t.over is None else f"{t.over[0]:g}/{t.over[1]:g}",
            t.value,
            t.sd,
        ]
        + [f"{result.before[k]:.10g}", f"{result.after[k]:.10g}"]
        for k, t in enumerate(c.targets)
    ]
    parsed = tomllib.loads(cfg.text) if cfg.text else {}
    system = parsed.get("system", {"preset": cfg.sweep.system})
    fitted = calibration.fitted_system(
        system, calibration.fitted_params(cfg.sweep.params, c, result.values), result.names
    )
    paths = [
        atomic_write_text(out / "calibration.json", calibration_json(result)),
        atomic_write_text(out / "residuals.csv", results._csv(header, rows)),
        atomic_write_text(out / "fitted.toml", fitted_toml(parsed, fitted, _target_winds(cfg))),
        atomic_write_text(out / "summary.md", calibration_markdown(cfg, result)),
    ]
    names = [t.name for t in c.targets] + [f"{s.name} (rms)" for s in c.series]
    sd = np.array([t.sd for t in c.targets])
    value = np.array([t.value for t in c.targets])
    bars = {}
    for label, pred in (("before", result.before), ("after", result.after)):
        r = list((pred[: len(c.targets)] - value) / sd) + _series_rms(c, pred)
        bars[label] = dict(zip(names, r, strict=True))
    for k, (s, part) in enumerate(zip(c.series, c.series_slices(), strict=True)):
        paths += _series_files(s, result.before[part], result.after[part], out / f"series_{k}", cfg.source)
    paths.append(
        plots.tornado(
            bars,
            out / "residuals.png",
            xlabel="(model - value) / sd",
            title=f"{cfg.source}: targets before and after the fit",
        )
    )
    return paths
