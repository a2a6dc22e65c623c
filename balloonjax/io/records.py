"""Time-history CSV columns (history.csv, which ``balloonjax simulate`` writes) and the reader of
measured records in the same columns (calibration's series targets, docs/model.md §18)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from balloonjax.solve.simulate import HISTORIES

# history.csv's columns: the time, then every history of a run, named and in units as results.nc's
# history_<name> (solve.simulate.HISTORIES)
HISTORY_COLUMNS = ("time_s", *HISTORIES)
# the columns' earlier names: a record written with them is read as before
LEGACY_COLUMNS = {
    "main_tension_N": "main_tension_n",
    "anchor_tension_N": "anchor_tension_n",
    "pitch_rate_deg_s": "rate_deg_s",
    "main_node_x_downwind_m": "knot_x_downwind_m",
    "main_node_y_m": "knot_y_m",
    "wind_x_downwind_m_s": "wind_x_m_s",
    "wind_y_up_m_s": "wind_y_m_s",
    "pivot_index": "pivot",
}


RECORD_WIND = ("wind_x_m_s", "wind_y_m_s")  # the history keys of a record's wind columns
RECORD_MIN_SAMPLES = 4  # the wind's cubic needs four samples
RECORD_SPACING_RTOL = 1e-6  # sample times this close to an even grid count as evenly spaced


class RecordError(ValueError):
    """A record that cannot be read: the message says where (row, column) and what is allowed."""


def read_record(path: Path, key: str) -> tuple[float, float, np.ndarray, np.ndarray]:
    """A measured record in history.csv's columns (a header row names them, in any order, the earlier
    names of LEGACY_COLUMNS too; others are ignored; # comments): time_s, the wind's and the history
    ``key``'s column, evenly spaced in time. Returns (first time [s], sample spacing dt_s [s], wind
    (n, 2) (downwind, up) [m/s], values (n,) in the column's units). A ``balloonjax simulate``
    history.csv is one."""
    need = ["time_s", *RECORD_WIND, key]
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:  # -sig: a spreadsheet's byte-order mark
            rows = list(csv.reader(line for line in f if line.strip() and not line.lstrip().startswith("#")))
    except OSError as e:
        raise RecordError(f"cannot read {str(path)!r}: {e.strerror or e}") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise RecordError(f"{path}: not a CSV text file ({e})") from None
    written = [h.strip() for h in rows[0]] if rows else []
    header = [LEGACY_COLUMNS[h] if LEGACY_COLUMNS.get(h, h) not in written else h for h in written]
    missing = [col for col in need if col not in header]
    if missing:
        raise RecordError(
            f"{path}: no column {', '.join(missing)} (header: {', '.join(written) or 'none'}; "
            f"needed: {', '.join(need)})"
        )
    index = [header.index(col) for col in need]
    data = np.empty((len(rows) - 1, len(need)))
    for r, row in enumerate(rows[1:]):
        for j, (col, i) in enumerate(zip(need, index, strict=True)):
            cell = row[i].strip() if i < len(row) else ""
            try:
                data[r, j] = float(cell)
            except ValueError:
                data[r, j] = np.nan
            if not np.isfinite(data[r, j]):
                raise RecordError(f"{path}: data row {r + 1}, column {col}: {cell!r} must be a finite number")
    if data.shape[0] < RECORD_MIN_SAMPLES:
        raise RecordError(f"{path}: {data.shape[0]} samples: at least {RECORD_MIN_SAMPLES} are needed")
    steps = np.diff(data[:, 0])
    dt = (data[-1, 0] - data[0, 0]) / (data.shape[0] - 1)
    if not dt > 0 or np.any(np.abs(steps - dt) > RECORD_SPACING_RTOL * dt):
        k = int(np.argmax(np.abs(steps - dt)))
        raise RecordError(
            f"{path}: time_s must increase in even steps (mean {dt:g} s; data rows {k + 1}-{k + 2}: "
            f"{steps[k]:g} s): resample the record onto an even grid"
        )
    return float(data[0, 0]), float(dt), data[:, 1:3].copy(), data[:, 3].copy()
