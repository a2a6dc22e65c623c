"""A sweep's chunks as tasks on Dask distributed: a cluster of local processes or any existing one.

Each chunk is one task, :func:`run_chunk`: it runs on a worker, compiles the sweep's runner once per
worker process and chunk size (kept in :data:`_RUNNERS`; JAX's persistent compilation cache lets
workers on one host share the machine code), writes its rows into the sweep's Zarr store
(:class:`~balloonjax.io.store.ZarrStore`) and returns only its timings, so no history passes through
the client. A worker process runs one chunk at a time on as many JAX CPU devices as it has Dask
threads. Dask reruns the task of a worker that dies; a task whose chunk is already recorded returns
at once, so a finished chunk is not computed again, and a client that stops resumes from the store. Dask is
imported only here, and only when a cluster is asked for.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import logging
import math
import os
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import jax
import numpy as np

from balloonjax.errors import UserError
from balloonjax.io.config import Cluster
from balloonjax.io.programs import ProgramCache
from balloonjax.io.store import EXTRA_HINT, ZarrChunks, ZarrStore
from balloonjax.solve import devices
from balloonjax.studies import sweep

PIN_ENV = "BALLOONJAX_LOCAL_CORES"  # a LocalCluster's workers share these cores, each pinned to its own slice
CONNECT_TIMEOUT_S = 10.0  # an unreachable scheduler is reported after this long
WORKER_MEMORY_SHARE = 0.5  # of a worker's memory limit, for one chunk's device arrays (the rest: Python, copies)


class ClusterError(UserError):
    """A Dask cluster that cannot be used: the extra is missing, the scheduler does not answer, ..."""


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ClusterError(f"running on a Dask cluster needs the distributed extra: {EXTRA_HINT}") from None
    return distributed


@contextlib.contextmanager
def connect(where: Cluster, dashboard: bool = True) -> Iterator:
    """A Dask ``Client``: of a new ``LocalCluster`` (``where.workers`` processes sharing this machine's
    cores, one thread each unless there are cores to spare) or of the scheduler at ``where.scheduler``."""
    distributed = _distributed()
    if where.workers is not None:
        threads = max(1, devices.cpu_cores() // where.workers)
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        cluster = distributed.LocalCluster(
            n_workers=where.workers,
            threads_per_worker=threads,
            processes=True,
            dashboard_address=":8787" if dashboard else None,
            silence_logs=logging.ERROR,
            env={PIN_ENV: ",".join(map(str, cores))} if where.workers * threads <= len(cores) else {},
        )
        try:
            with distributed.Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = distributed.Client(where.scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ClusterError(
            f"--scheduler {where.scheduler}: no Dask scheduler answered within {CONNECT_TIMEOUT_S:g} s ({first})"
        ) from None
    with client:
        yield client


def dashboard(client) -> str:
    """Where the cluster's dashboard is (Dask serves it only where bokeh is installed)."""
    if importlib.util.find_spec("bokeh") is None:
        return "none: pip install bokeh for it"
    return client.dashboard_link


def workers_of(client) -> list[dict]:
    """The cluster's workers as the scheduler reports them (``nthreads``, ``memory_limit`` [bytes])."""
    return list(client.scheduler_info(n_workers=-1)["workers"].values())


def chunk_size(spec: sweep.SweepSpec, workers: list[dict]) -> int:
    """Scenarios per task: as :func:`~balloonjax.studies.sweep.chunk_size` on one worker's devices,
    within :data:`WORKER_MEMORY_SHARE` of the smallest worker memory, and small enough that every
    worker gets a chunk."""
    limits = [w.get("memory_limit") or 0 for w in workers]
    budget = spec.memory_budget_mb
    if any(limits):
        budget = min(budget, WORKER_MEMORY_SHARE * min(m for m in limits if m) / 2**20)
    threads = min((w.get("nthreads") or 1 for w in workers), default=1)
    size = sweep.chunk_size(dataclasses.replace(spec, memory_budget_mb=budget), threads)
    return max(1, min(size, math.ceil(spec.n_scenarios / max(1, len(workers)))))


def host_spec(spec: sweep.SweepSpec) -> sweep.SweepSpec:
    """The spec with numpy leaves: unpickling it on a worker must not start JAX before the worker has
    chosen its CPU device count."""
    return dataclasses.replace(spec, params=jax.tree_util.tree_map(np.asarray, spec.params))


# -- on the worker ----------------------------------------------------------------------------------

_RUNNERS: dict[tuple, sweep.ChunkRunner] = {}  # per worker process: (config hash, chunk size) -> runner
MAX_RUNNERS = 4  # a long-lived worker keeps the runners of its last few sweeps (each holds compiled code)
_ONE_AT_A_TIME = threading.Lock()  # a worker's Dask threads are its JAX devices: one chunk uses all


_PINNED: list[bool] = []


def _worker() -> tuple[int, object]:
    """(Dask threads, name) of the worker running this task ((1, None) outside one)."""
    try:
        from distributed import get_worker

        w = get_worker()
        return w.state.nthreads, w.name
    except (ImportError, ValueError, AttributeError):
        return 1, None


def _pin(threads: int, name) -> None:
    """On a LocalCluster (PIN_ENV set): pin this worker process's threads to its own ``threads`` cores
    before XLA starts its thread pool. Unpinned, each single-device worker's XLA pool spreads over
    every core and the workers slow each other by ~1.4x (benchmarks/DASK_SWEEP.md)."""
    cores = [int(c) for c in os.environ.get(PIN_ENV, "").split(",") if c]
    if _PINNED or not cores or not isinstance(name, int):
        return
    mine = set(cores[name * threads : (name + 1) * threads])
    if len(mine) == threads:
        for tid in os.listdir("/proc/self/task"):
            with contextlib.suppress(OSError):
                os.sched_setaffinity(int(tid), mine)
    _PINNED.append(True)


def run_chunk(spec: sweep.SweepSpec, i: int, size: int, chunks: ZarrChunks, cache_dir: str | None = None) -> dict:
    """Compute chunk ``i`` (rows ``[i * size, (i + 1) * size)``) and write it into the store; returns
    ``{"chunk", "skipped", "compile_s", "run_s", "write_s", "pid"}``. Skips a chunk already recorded."""
    timings = {"chunk": i, "skipped": True, "compile_s": 0.0, "run_s": 0.0, "write_s": 0.0, "pid": os.getpid()}
    if chunks.record(i) is not None:
        return timings
    with _ONE_AT_A_TIME:
        if chunks.record(i) is not None:  # finished while this task waited (a rerun of a lost worker's task)
            return timings
        threads, name = _worker()
        _pin(threads, name)
        devices.use_cpu_cores(threads)  # both before this process's first JAX computation
        programs = None
        if cache_dir is not None and devices.use_compilation_cache(Path(cache_dir)) is not None:
            programs = ProgramCache(Path(cache_dir) / "programs")
        key = (spec.config_hash(), size)
        compiled: list[float] = []
        if key not in _RUNNERS:
            while len(_RUNNERS) >= MAX_RUNNERS:
                _RUNNERS.pop(next(iter(_RUNNERS)))  # the oldest
            _RUNNERS[key] = sweep.ChunkRunner(spec, size, programs=programs, on_compiled=compiled.append)
        lo, hi = sweep.chunk_rows(spec, size)[i]
        t0 = time.perf_counter()
        arrays = _RUNNERS[key](sweep.grid(spec)[lo:hi])
        t1 = time.perf_counter()
        chunks.write(i, arrays)
        timings.update(skipped=False, write_s=time.perf_counter() - t1)
        timings.update(compile_s=sum(compiled), run_s=t1 - t0 - sum(compiled))
    return timings


# -- on the client ----------------------------------------------------------------------------------


def compute(
    spec: sweep.SweepSpec,
    client,
    store: ZarrStore,
    *,
    cache_dir: str | None = None,
    on_chunk: Callable[[int, bool], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_task: Callable[[dict], None] | None = None,
) -> None:
    """Run every chunk the store lacks as a task on ``client``'s cluster; on return all are stored.

    ``on_chunk(n_scenarios, resumed)`` as :func:`balloonjax.studies.sweep.compute`; ``on_task(timings)``
    with each task's :func:`run_chunk` timings; ``should_stop()`` is asked after each finished task:
    true cancels the rest and raises :class:`~balloonjax.studies.sweep.SweepInterrupted`."""
    distributed = _distributed()
    ranges = sweep.chunk_rows(spec, store.size)
    todo = []
    for i, (lo, hi) in enumerate(ranges):
        if store.done(i):
            if on_chunk is not None:
                on_chunk(hi - lo, True)
        else:
            todo.append(i)
    if not todo:
        return
    shared = client.scatter(host_spec(spec), broadcast=True)
    run = uuid.uuid4().hex[:8]
    futures = {
        client.submit(
            run_chunk, shared, i, store.size, store.chunks, cache_dir, key=f"balloonjax-chunk-{run}-{i:05d}"
        ): i
        for i in todo
    }
    finished = len(ranges) - len(todo)
    try:
        for future in distributed.as_completed(futures):
            i = futures[future]
            try:
                timings = future.result()
            except UserError:
                raise
            except Exception as e:  # lost workers (KilledWorker), a lost scheduler, a worker without balloonjax or
                # without the output directory (not on a shared file system), ...
                first = (str(e).splitlines() or [""])[0]
                raise ClusterError(
                    f"chunk {i} failed on the cluster ({type(e).__name__}: {first}); finished chunks are kept in "
                    f"{store.path}: the same command resumes"
                ) from None
            rec = store.chunks.record(i)
            if rec is None:  # the task returned without its record: never expected, never hidden
                raise ClusterError(f"chunk {i}: its task finished but {store.chunks.record_path(i)} is missing")
            store.note(i, rec)
            finished += 1
            if on_task is not None:
                on_task(timings)
            if on_chunk is not None:
                lo, hi = ranges[i]
                on_chunk(hi - lo, False)
            if should_stop is not None and should_stop() and finished < len(ranges):
                raise sweep.SweepInterrupted(finished, len(ranges))
    finally:
        client.cancel(list(futures))
