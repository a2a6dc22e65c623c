"""Risk classes from per-scenario metrics and the sweep's thresholds.

Utilisation u = demand / capacity for each limit: tension (peak main-node tension / allowed
tension = breaking load / safety factor), clearance (height lost / height that may be lost:
(h0 - min knot height) / (h0 - required clearance), h0 = windless knot height),
offset (peak |offset| / allowed offset), pitch (max |theta - theta0| / allowed), slack (tension lost
/ tension that may be lost: (T0 - smallest segment tension) / (T0 - min_tension_n), T0 = windless
anchor tension; with min_tension_n = 0 a slack tether is u = 1, unsafe; 0 when slack_limit is off). A scenario is
``unsafe`` when any u >= 1 or the system touched the ground, ``caution`` when any
u >= caution_fraction, ``safe`` otherwise, and ``unknown`` whenever its status is not ok (a NaN or
diverged run is never called safe). The driving limit is the one with the largest u; margin = 1 - u.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import xarray as xr

from balloonjax.solve.simulate import Status
from balloonjax.studies import labels

CLASSES = ("safe", "caution", "unsafe", "unknown")
LIMITS = ("tension", "clearance", "offset", "pitch", "slack")
SAFE, CAUTION, UNSAFE, UNKNOWN = range(len(CLASSES))


@dataclasses.dataclass(frozen=True)
class RiskLimits:
    """Thresholds of the risk table. Allowed tension = breaking load / safety factor;
    ``min_clearance_m`` is the lowest allowed knot height [m] (not the cable's lowest point,
    the metric ``min_system_height_m``)."""

    breaking_load_n: float = 1.2e5
    safety_factor: float = 3.0
    min_clearance_m: float = 700.0
    max_offset_m: float = 300.0
    max_pitch_excursion_deg: float = 20.0
    caution_fraction: float = 0.8
    seed_quantile: float = 0.9  # with a seed axis, a condition's class is that of this quantile over seeds
    min_tension_n: float = 0.0  # lowest allowed segment tension [N]: at 0 a slack tether is unsafe
    slack_limit: bool = True  # False: slack and low tension never drive the class

    @property
    def allowed_tension_n(self) -> float:
        return self.breaking_load_n / self.safety_factor


def utilisation(ds: xr.Dataset, limits: RiskLimits) -> xr.Dataset:
    """u per limit (dimensionless, >= 1 means the limit is exceeded)."""
    h0 = ds["history_knot_y_m"].isel(time_s=0)
    room = h0 - limits.min_clearance_m
    lost = np.maximum(h0 - ds["min_knot_height_m"], 0.0)
    clearance = xr.where(room > 0, lost / room.where(room > 0), np.inf)
    t0 = ds["history_anchor_tension_n"].isel(time_s=0)
    spare = t0 - limits.min_tension_n
    drop = np.maximum(t0 - ds["min_segment_tension_n"], 0.0)
    slack = xr.where(spare > 0, drop / spare.where(spare > 0), np.inf) if limits.slack_limit else 0.0 * drop
    return xr.Dataset(
        {
            "tension": ds["peak_main_tension_n"] / limits.allowed_tension_n,
            "clearance": clearance,
            "offset": ds["peak_abs_offset_m"] / limits.max_offset_m,
            "pitch": ds["max_pitch_excursion_deg"] / limits.max_pitch_excursion_deg,
            "slack": slack,
        }
    )


def class_of(worst, limits: RiskLimits) -> np.ndarray:
    """Class of a largest utilisation: unsafe from 1, caution from caution_fraction, else safe."""
    return np.where(worst >= 1.0, UNSAFE, np.where(worst >= limits.caution_fraction, CAUTION, SAFE))


def classify(ds: xr.Dataset, limits: RiskLimits) -> xr.Dataset:
    """Add risk_class (index into CLASSES), driving_limit (index into LIMITS) and margin_<limit>."""
    u = utilisation(ds, limits)
    stack = np.stack([np.asarray(u[k], dtype=float) for k in LIMITS], axis=-1)
    finite = np.where(np.isfinite(stack), stack, np.inf)
    worst = np.max(finite, axis=-1)
    driver = np.argmax(finite, axis=-1)
    ok = np.asarray(ds["status"]) == Status.OK
    contact = np.asarray(ds["ground_contact"]) > 0
    cls = np.where(contact, UNSAFE, class_of(worst, limits))
    cls = np.where(ok, cls, UNKNOWN)
    dims = ds["status"].dims
    out = ds.copy()
    out["risk_class"] = (
        dims,
        cls.astype(np.int8),
        {"units": "1", **flags(CLASSES)},
    )
    out["driving_limit"] = (dims, driver.astype(np.int8), {"units": "1", **flags(LIMITS)})
    for k in LIMITS:
        out[f"margin_{k}"] = (
            dims,
            1.0 - np.asarray(u[k], dtype=float),
            {"units": "1", "description": f"1 - utilisation of the {k} limit"},
        )
    return out


def severity(ds: xr.Dataset) -> np.ndarray:
    """Largest utilisation of each classified scenario (1 - smallest margin; inf for a ground contact
    or a status that is not ok): the order in which reports list the worst cases."""
    margins = np.stack([np.asarray(ds[f"margin_{k}"], dtype=float) for k in LIMITS], axis=-1)
    worst = 1.0 - np.min(np.where(np.isnan(margins), -np.inf, margins), axis=-1)
    bad = (np.asarray(ds["ground_contact"]) > 0) | (np.asarray(ds["status"]) != Status.OK)
    return np.where(bad, np.inf, worst)


def class_counts(classes) -> dict[str, int]:
    """How many cells of ``classes`` (risk_class codes, any shape) fall in each of CLASSES."""
    codes = np.asarray(classes)
    return {c: int((codes == i).sum()) for i, c in enumerate(CLASSES)}


def flags(names) -> dict:
    """CF flag attributes of an int8 variable holding codes 0..len(names)-1 (flag_values of its type)."""
    return {"flag_values": np.arange(len(names), dtype=np.int8), "flag_meanings": " ".join(names)}


TABLE_METRICS = (  # the metrics risk_table.csv carries after the margins, in its column order
    "peak_main_tension_n",
    "steady_main_tension_n",
    "peak_anchor_tension_n",
    "peak_abs_offset_m",
    "min_knot_height_m",
    "max_pitch_excursion_deg",
    "settling_time_s",
    "pivot_switch",
    "any_slack",
    "slack_time_s",
    "snap_events",
    "max_snap_tension_n",
    "ground_contact",
)
# in the table when the sweep computed them: a [stability] table's damping; the mechanism (docs/model.md §20)
OPTIONAL_COLUMNS = (
    "least_damped_zeta",
    "mechanism",
    "response_period_s",
    "mode_kind",
    "mode_period_s",
    "mode_damping_ratio",
)


def table_columns(ds: xr.Dataset) -> dict[str, np.ndarray]:
    """Flat risk table as columns, one entry per scenario in C order of the grid (coordinates, status,
    class, driver as names, margins, metrics); vectorised: no Python object per cell."""
    dims = list(ds["risk_class"].dims)
    margins = [f"margin_{k}" for k in LIMITS]
    names = ["status", "risk_class", "driving_limit", *margins, *TABLE_METRICS]
    cols = labels.flat_columns(ds, dims, names + [c for c in OPTIONAL_COLUMNS if c in ds])
    cls = cols["risk_class"].astype(int)
    status = np.array([s.label for s in sorted(Status)])  # Status codes are 0..k-1
    cols["status"] = status[cols["status"].astype(int)]
    cols["driving_limit"] = np.where(cls != UNKNOWN, np.array(LIMITS)[cols["driving_limit"].astype(int)], "")
    cols["risk_class"] = np.array(CLASSES)[cls]
    for k in OPTIONAL_COLUMNS:  # coded ones (the mechanism, the mode's kind) by name
        if k in cols and "flag_meanings" in ds[k].attrs:
            cols[k] = labels.flag_names(cols[k], ds[k].attrs)
    return cols


def envelope_dim(ds: xr.Dataset) -> str:
    """The axis a safe envelope runs along: the wind speed when it is an axis, else the first axis."""
    dims = list(ds["risk_class"].dims)
    return "speed_m_s" if "speed_m_s" in dims else dims[0]


def envelope_is_signed(ds: xr.Dataset) -> bool:
    """Whether the envelope's axis holds values of both signs (a vertical wind, a gust amplitude): its
    envelope is then in magnitude, the largest |value| such that every value at most that far from 0 is safe."""
    v = np.asarray(ds[envelope_dim(ds)].values)
    return bool(v.min() < 0.0 < v.max())


def safe_envelope(ds: xr.Dataset) -> list[tuple[dict[str, float], float | None]]:
    """For each combination of the other axes (C order): the largest value of :func:`envelope_dim` such
    that it and every smaller value are safe (None: not even the smallest); on a signed axis the
    largest magnitude A such that every value with |v| <= A is safe (:func:`envelope_is_signed`), at most
    the largest magnitude the grid reaches on both sides (an untested -6 m/s is never called safe)."""
    cls = ds["risk_class"]
    along = envelope_dim(ds)
    other = [d for d in cls.dims if d != along]
    v = np.asarray(ds[along].values, dtype=float)
    key = np.abs(v) if envelope_is_signed(ds) else v
    order = np.argsort(key, kind="stable")
    key = key[order]
    bad = np.cumsum(cls.transpose(*other, along).values[..., order] != SAFE, axis=-1)  # not safe up to here
    levels, first = np.unique(key[::-1], return_index=True)  # each distinct key and its last position
    last = len(key) - 1 - first
    n_ok = np.sum(bad[..., last] == 0, axis=-1)  # the levels whose every value, and all below, are safe
    if envelope_is_signed(ds):  # no claim past the magnitudes the grid reaches on both sides
        n_ok = np.minimum(n_ok, np.sum(levels <= min(-v.min(), v.max())))
    out = []
    for idx in np.ndindex(*[ds.sizes[d] for d in other]):
        sel = {d: float(ds[d].values[i]) for d, i in zip(other, idx, strict=True)}
        k = int(n_ok[idx])
        out.append((sel, float(levels[k - 1]) if k else None))
    return out
