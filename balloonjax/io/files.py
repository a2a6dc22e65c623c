"""Results out: atomic file writes, time-history CSV with units in the column names."""

from __future__ import annotations

import csv
import io as _io
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

# (history key, CSV column with unit, scale)
HISTORY_COLUMNS = (
    ("time_s", "time_s", 1.0),
    ("main_tension_n", "main_tension_N", 1.0),
    ("anchor_tension_n", "anchor_tension_N", 1.0),
    ("pitch_rad", "pitch_deg", 180.0 / np.pi),
    ("rate_rad_s", "pitch_rate_deg_s", 180.0 / np.pi),
    ("knot_x_downwind_m", "main_node_x_downwind_m", 1.0),
    ("knot_y_m", "main_node_y_m", 1.0),
    ("wind_x_m_s", "wind_x_downwind_m_s", 1.0),
    ("wind_y_m_s", "wind_y_up_m_s", 1.0),
    ("beta_rad", "beta_deg", 180.0 / np.pi),
    ("pivot", "pivot_index", 1.0),
)


class OutputError(OSError):
    """An output path cannot be written; the message names it."""


def ensure_dir(path: Path) -> Path:
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write_probe"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise OutputError(f"output directory {str(path)!r} is not writable: {e.strerror or e}") from None
    return path


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write to a temporary file in the same directory, fsync, then rename over ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def history_csv(history: Mapping[str, np.ndarray]) -> str:
    """CSV text of a time history (units in the column names; angles in degrees)."""
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([col for _, col, _ in HISTORY_COLUMNS])
    cols = [np.asarray(history[k]) * s + 0.0 for k, _, s in HISTORY_COLUMNS]  # + 0.0: no '-0'
    for row in zip(*cols, strict=True):
        w.writerow([f"{v:.10g}" for v in row])
    return buf.getvalue()


def write_history_csv(path: Path, history: Mapping[str, np.ndarray]) -> Path:
    return atomic_write_text(path, history_csv(history))
