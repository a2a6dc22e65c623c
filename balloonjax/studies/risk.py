"""Risk classes from per-scenario metrics and the sweep's thresholds.

Utilisation u = demand / capacity for each limit: tension (peak main-node tension / allowed
tension = breaking load / safety factor), clearance (height lost / height that may be lost:
(h0 - min knot height) / (h0 - required clearance), h0 = windless knot height),
offset (peak |offset| / allowed offset), pitch (max |theta - theta0| / allowed). A scenario is
``unsafe`` when any u >= 1 or the system touched the ground, ``caution`` when any
u >= caution_fraction, ``safe`` otherwise, and ``unknown`` whenever its status is not ok (a NaN or
diverged run is never called safe). The driving limit is the one with the largest u; margin = 1 - u.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from balloonjax.io.config import RiskLimits

CLASSES = ("safe", "caution", "unsafe", "unknown")
LIMITS = ("tension", "clearance", "offset", "pitch")


def utilisation(ds: xr.Dataset, limits: RiskLimits) -> xr.Dataset:
    """u per limit (dimensionless, >= 1 means the limit is exceeded)."""
    h0 = ds["history_knot_y_m"].isel(time_s=0)
    room = h0 - limits.min_clearance_m
    lost = np.maximum(h0 - ds["min_knot_height_m"], 0.0)
    clearance = xr.where(room > 0, lost / room.where(room > 0), np.inf)
    return xr.Dataset(
        {
            "tension": ds["peak_main_tension_n"] / limits.allowed_tension_n,
            "clearance": clearance,
            "offset": ds["peak_abs_offset_m"] / limits.max_offset_m,
            "pitch": ds["max_pitch_excursion_deg"] / limits.max_pitch_excursion_deg,
        }
    )


def classify(ds: xr.Dataset, limits: RiskLimits) -> xr.Dataset:
    """Add risk_class (index into CLASSES), driving_limit (index into LIMITS) and margin_<limit>."""
    u = utilisation(ds, limits)
    stack = np.stack([np.asarray(u[k], dtype=float) for k in LIMITS], axis=-1)
    finite = np.where(np.isfinite(stack), stack, np.inf)
    worst = np.max(finite, axis=-1)
    driver = np.argmax(finite, axis=-1)
    ok = np.asarray(ds["status"]) == 0
    contact = np.asarray(ds["ground_contact"]) > 0
    cls = np.where(worst >= 1.0, 2, np.where(worst >= limits.caution_fraction, 1, 0))
    cls = np.where(contact, 2, cls)
    cls = np.where(ok, cls, 3)
    dims = ds["status"].dims
    out = ds.copy()
    out["risk_class"] = (
        dims,
        cls.astype(np.int8),
        {"units": "1", "flag_values": "0 1 2 3", "flag_meanings": " ".join(CLASSES)},
    )
    out["driving_limit"] = (dims, driver.astype(np.int8), {"units": "1", "flag_meanings": " ".join(LIMITS)})
    for k in LIMITS:
        out[f"margin_{k}"] = (
            dims,
            1.0 - np.asarray(u[k], dtype=float),
            {"units": "1", "description": f"1 - utilisation of the {k} limit"},
        )
    return out


def table_rows(ds: xr.Dataset) -> tuple[list[str], list[list]]:
    """Flat risk table: one row per scenario (grid coordinates, class, driver, margins, metrics)."""
    dims = list(ds["risk_class"].dims)
    flat = ds.stack(scenario=dims)
    cols = (
        dims
        + ["status", "risk_class", "driving_limit"]
        + [f"margin_{k}" for k in LIMITS]
        + [
            "peak_main_tension_n",
            "steady_main_tension_n",
            "peak_anchor_tension_n",
            "peak_abs_offset_m",
            "min_knot_height_m",
            "max_pitch_excursion_deg",
            "settling_time_s",
            "pivot_switch",
            "any_slack",
            "ground_contact",
        ]
    )
    rows = []
    for i in range(flat.sizes["scenario"]):
        row = []
        for c in cols:
            v = flat[c].values[i]
            if c == "status":
                v = ("ok", "nan", "diverged")[int(v)]
            elif c == "risk_class":
                v = CLASSES[int(v)]
            elif c == "driving_limit":
                v = LIMITS[int(v)] if flat["risk_class"].values[i] != 3 else ""
            row.append(v)
        rows.append(row)
    return cols, rows


def safe_envelope(ds: xr.Dataset) -> list[tuple[float, float, float | None]]:
    """For each (ramp, vertical): the largest speed such that it and every smaller speed are safe."""
    out = []
    cls = ds["risk_class"]
    speed_dim = cls.dims[0]
    other = [d for d in cls.dims if d != speed_dim]
    order = np.argsort(ds[speed_dim].values)
    speeds = ds[speed_dim].values[order]
    for r in ds[other[0]].values:
        for v in ds[other[1]].values:
            c = cls.sel({other[0]: r, other[1]: v}).values[order]
            best = None
            for s, k in zip(speeds, c, strict=True):
                if k != 0:
                    break
                best = float(s)
            out.append((float(r), float(v), best))
    return out
