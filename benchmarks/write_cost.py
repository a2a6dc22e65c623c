"""What writing risk_table.csv costs against the grid's size: the column-wise writer against a loop over cells.

    python benchmarks/write_cost.py [--out benchmarks/WRITE_COST.md]

A made-up classified sweep of n scenarios (a speed x ramp x vertical grid, every metric the table
holds), n = 1e3, 1e4, 1e5, 1e6: the seconds `results.risk_table_csv` takes, and, up to 1e4, the
seconds of the loop the writer replaced (one xarray lookup per cell of the stacked grid, what
`risk.table_rows` did). One process, one after the other; nothing is asserted.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import study_report  # benchmarks/ is on the path of a script run from it
import xarray as xr

from balloonjax.io import results
from balloonjax.studies import risk

SIZES = (1_000, 10_000, 100_000, 1_000_000)
LOOP_UP_TO = 10_000


def made_up(n: int) -> xr.Dataset:
    """A classified dataset of about n scenarios on a (n/100) x 10 x 10 grid."""
    rng = np.random.default_rng(0)
    shape = (n // 100, 10, 10)
    dims = ("speed_m_s", "ramp_s", "vertical_m_s")
    coords = {d: np.arange(k, dtype=float) for d, k in zip(dims, shape, strict=True)}
    ds = xr.Dataset(coords=coords)
    flags = ("pivot_switch", "any_slack", "ground_contact", "snap_events")
    for k in (*risk.TABLE_METRICS, "min_segment_tension_n"):
        ds[k] = (dims, np.zeros(shape) if k in flags else rng.uniform(0.0, 2e4, shape))
    ds["status"] = (dims, np.zeros(shape))
    ds["history_knot_y_m"] = (dims + ("time_s",), np.full(shape + (1,), 1000.0))
    ds["history_anchor_tension_n"] = (dims + ("time_s",), np.full(shape + (1,), 2e4))
    return risk.classify(ds, risk.RiskLimits())


def cell_loop(ds: xr.Dataset) -> int:
    """The replaced writer's access pattern: every cell read through the stacked Dataset."""
    cols = list(risk.table_columns(ds.isel({d: slice(0, 1) for d in ds["risk_class"].dims})))
    flat = ds.stack(scenario=list(ds["risk_class"].dims))
    rows = [[flat[c].values[i] for c in cols] for i in range(flat.sizes["scenario"])]
    return len(rows)


def seconds(f, *a) -> float:
    t0 = time.perf_counter()
    f(*a)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("WRITE_COST.md"))
    args = ap.parse_args()
    lines = [
        *study_report.preamble("risk_table.csv: column-wise against a loop over cells", __file__, __doc__),
        "| scenarios | risk_table_csv [s] | MB written | loop over cells [s] |",
        "|---|---|---|---|",
    ]
    for n in SIZES:
        ds = made_up(n)
        t0 = time.perf_counter()
        text = results.risk_table_csv(ds)
        new = time.perf_counter() - t0
        old = f"{seconds(cell_loop, ds):.2f}" if n <= LOOP_UP_TO else "-"
        lines.append(f"| {n:,} | {new:.2f} | {len(text) / 2**20:.1f} | {old} |")
        print(lines[-1], flush=True)
    return study_report.publish(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())
