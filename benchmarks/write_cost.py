"""What writing a sweep's outputs costs against the grid's size, beside the simulation's own time.

    python benchmarks/write_cost.py [--out benchmarks/WRITE_COST.md]

First, end to end: `balloonjax sweep` on grids of 1e3, 1e4 and 1e5 scenarios (speed x ramp x vertical,
full system, n = 10, 4 s runs at dt 5 ms, outputs every 0.5 s), each in a fresh directory; its final
line's compile, simulate and write seconds. Then the risk table alone on a made-up classified sweep
of n = 1e3 .. 1e6 scenarios: `results.risk_table_csv`, and up to 1e4 the loop over cells it replaced
(one xarray lookup per cell of the stacked grid). One after the other; nothing is asserted.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import study_report  # benchmarks/ is on the path of a script run from it
import xarray as xr

from balloonjax.io import results
from balloonjax.studies import risk

SIZES = (1_000, 10_000, 100_000, 1_000_000)
GRIDS = {1_000: (10, 10, 10), 10_000: (100, 10, 10), 100_000: (100, 10, 100)}  # speeds, ramps, verticals
SWEEP = """[system]
preset = "full"
segments = 10
[integration]
dt_s = 5e-3
duration_s = 4.0
output_dt_s = 0.5
[wind]
speed_m_s = {{ start = 1.0, stop = 20.0, num = {0} }}
ramp_s = {{ start = 0.5, stop = 3.0, num = {1} }}
vertical_m_s = {{ start = -5.0, stop = 5.0, num = {2} }}
start_s = 0.5
[metrics]
steady_window_s = 1.0
[risk]
breaking_load_n = 60000.0
"""
DONE = re.compile(r"done in ([\d.]+) s \(compile ([\d.]+) s, simulate ([\d.]+) s, write ([\d.]+) s")


def end_to_end(shape, work: Path) -> tuple[float, ...]:
    """(total, compile, simulate, write) seconds of one sweep as its final line reports them."""
    toml = work / f"grid_{'x'.join(map(str, shape))}.toml"
    toml.write_text(SWEEP.format(*shape))
    argv = [sys.executable, "-m", "balloonjax.cli", "sweep", str(toml), "--out", str(work / toml.stem), "--no-progress"]
    out = subprocess.run(argv, capture_output=True, text=True, check=True).stdout
    return tuple(float(v) for v in DONE.search(out).groups())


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
        *study_report.preamble("Writing a sweep's outputs against simulating it", __file__, __doc__),
        "| scenarios | compile [s] | simulate [s] | write [s] | write / simulate |",
        "|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as work:
        for n, shape in GRIDS.items():
            _, c, sim, w = end_to_end(shape, Path(work))
            lines.append(f"| {n:,} | {c:.1f} | {sim:.1f} | {w:.1f} | {w / sim:.0%} |")
            print(lines[-1], flush=True)
    lines += ["", "| scenarios | risk_table_csv [s] | MB written | loop over cells [s] |", "|---|---|---|---|"]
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
