"""What does running a sweep's chunks as Dask tasks cost and gain? One grid, in one run: this process
on every CPU device (today's sweep), a LocalCluster of one worker (as many devices as cores), and one
of two single-device workers; each per-task cost (compile, compute, Zarr write, scheduling) apart.

    pip install -e '.[bench]' && python benchmarks/dask_sweep.py [--out benchmarks/DASK_SWEEP.md]

The full system at n = 10, dt = 5 ms, 120 s, 128 scenarios (16 speeds x 8 vertical winds), chunks of
16. Each engine runs the sweep twice into fresh output directories: the first run compiles (the
process's runner; a worker's, once per worker), the second is the throughput (warm: workers keep
their compiled runner, this process finds its program in the persistent compilation cache). Every
run must equal the first one to 1e-12 on every metric.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from balloonjax import api
from balloonjax.io import cluster, config
from balloonjax.io.programs import ProgramCache
from balloonjax.solve import devices
from balloonjax.studies import sweep

TABLE = {
    "system": {"preset": "full", "segments": 10},
    "integration": {"dt_s": 5e-3, "duration_s": 120.0, "output_dt_s": 0.5},
    "wind": {
        "speed_m_s": [float(v) for v in np.linspace(3.0, 18.0, 16)],
        "vertical_m_s": [float(v) for v in np.linspace(-3.0, 3.0, 8)],
        "ramp_s": 10.0,
        "start_s": 10.0,
    },
}
CHUNK = 16


def _timed(cfg, root: Path, name: str, cache: Path, client=None):
    """(wall of each of the two runs [s], each run's task timings, this process's compile phases [s], Dataset)."""
    walls, tasks, compiles, ds = [], [], [], None
    for k in range(2):
        seen: list[dict] = []
        t0 = time.perf_counter()
        ds = api.run_sweep(
            cfg,
            out_dir=root / f"{name}-{k}",
            chunk=CHUNK,
            client=client,
            on_task=seen.append,
            on_compiled=compiles.append,
            programs=ProgramCache(cache / "programs"),
            cache_dir=cache,
        )
        walls.append(time.perf_counter() - t0)
        tasks.append(seen)
    return walls, tasks, compiles, ds


def _same(a, b) -> float:
    """Largest relative difference over every metric."""
    worst = 0.0
    for k in sweep.METRICS:
        x, y = np.asarray(a[k], dtype=float), np.asarray(b[k], dtype=float)
        both = np.isfinite(x) & np.isfinite(y)
        assert np.array_equal(np.isfinite(x), np.isfinite(y)), k
        worst = max(worst, float(np.max(np.abs(x[both] - y[both]) / np.maximum(np.abs(y[both]), 1e-300), initial=0)))
    return worst


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("DASK_SWEEP.md"))
    args = ap.parse_args()
    cores = devices.use_cpu_cores() or devices.cpu_cores()
    cache = devices.use_compilation_cache(Path(tempfile.mkdtemp(prefix="balloonjax-bench-xla-")))
    cfg = config.parse(TABLE, "distributed-bench.toml")
    n = cfg.sweep.n_scenarios
    rows, ref = [], None
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        walls, _, compiles, ref = _timed(cfg, root, "process", cache)
        rows.append(("this process", f"{cores} devices", walls, None, 0.0))
        for workers in (1, 2):
            t0 = time.perf_counter()
            with cluster.connect(config.Cluster(workers=workers), dashboard=False) as client:
                up = time.perf_counter() - t0
                info = cluster.workers_of(client)
                walls, tasks, _, ds = _timed(cfg, root, f"workers{workers}", cache, client)
                slots = sum(w["nthreads"] for w in info) // max(1, min(w["nthreads"] for w in info))
            rows.append(
                (
                    f"LocalCluster, {workers} worker(s)",
                    f"{info[0]['nthreads']} device(s) each",
                    walls,
                    (tasks, slots, up),
                    _same(ds, ref),
                )
            )
    base = rows[0][2][1]
    lines = [
        "# Sweeps on Dask distributed: throughput and per-task overhead",
        "",
        f"`python benchmarks/dask_sweep.py` on {cores} CPU cores: {n} scenarios (full system, n = 10, dt = 5 ms, 120 s), "
        f"chunks of {CHUNK} ({n // CHUNK} tasks), one run. Each engine runs the sweep twice into fresh output "
        "directories: *first* includes compiling, *warm* is the throughput. Cluster start-up is apart.",
        "",
        "| engine | devices | first run [s] | warm run [s] | warm scenarios/s | vs this process | cluster start [s] | max rel. diff vs this process |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, devs, walls, extra, diff in rows:
        up = f"{extra[2]:.1f}" if extra else "-"
        lines.append(
            f"| {name} | {devs} | {walls[0]:.1f} | {walls[1]:.2f} | {n / walls[1]:.1f} | {base / walls[1]:.2f}x | {up} | {diff:.1e} |"
        )
    lines += [
        "",
        "Per task (warm run unless named): mean seconds of each part; *scheduling* is what a worker slot spent",
        "outside its tasks' own work (wall x slots - task time, per task: submission, transfer, the result's trip).",
        "",
        "| engine | compile, first run (per worker) | compute | Zarr write | scheduling | overhead / compute |",
        "|---|---|---|---|---|---|",
    ]
    for name, _, walls, extra, _ in rows:
        if extra is None:
            continue
        tasks, slots, _ = extra
        first = [t["compile_s"] for t in tasks[0] if t["compile_s"] > 0]
        warm = tasks[1]
        run = np.mean([t["run_s"] for t in warm])
        write = np.mean([t["write_s"] for t in warm])
        busy = sum(t["run_s"] + t["write_s"] + t["compile_s"] for t in warm)
        sched = max(0.0, walls[1] * slots - busy) / len(warm)
        lines.append(
            f"| {name} | {np.mean(first):.1f} s x {len(first)} | {run:.3f} | {write:.3f} | {sched:.3f} | {(write + sched) / run:.2f} |"
        )
    lines += [
        "",
        f"This process compiled for {compiles[0]:.1f} s in its first run and loaded the cached program in "
        f"{compiles[1]:.1f} s in its warm one (inside its warm run's wall time).",
        "",
        f"Compilation cache of this run: `{cache}` (shared by the workers: they start with the process's environment",
        "and are given its directory, so the second worker of a host loads what the first compiled).",
        "",
    ]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
