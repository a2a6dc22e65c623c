"""Sweeps on Dask distributed and the Zarr store: the same numbers as one process, a killed worker
loses only its chunk, an interrupted client resumes from the store, bad cluster requests get one line.

The cluster tests (slow) start a two-process LocalCluster once; its workers inherit the test session's
XLA cache (conftest), so they compile each program once between them. The default ones drive
cluster.compute on an in-process cluster with a stand-in chunk runner (no compile)."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from balloonjax import api, cli
from balloonjax.io import cluster, config
from balloonjax.io.store import StoreMismatch, ZarrStore, open_zarr
from balloonjax.studies import risk, sweep

TOML = {
    "system": {"preset": "full", "segments": 4},
    "integration": {"dt_s": 0.02, "duration_s": 12.0, "output_dt_s": 0.5},
    "wind": {"speed_m_s": [4.0, 8.0, 12.0, 16.0], "vertical_m_s": [-2.0, 2.0], "start_s": 1.0, "ramp_s": 3.0},
}
CHUNK = 2  # 8 scenarios: 4 chunks
# the same grid on the TR-BDF2 step (docs/model.md §19) at 2.5x the RK4 step, a 1 s ramp and +-6 m/s: the
# downdrafts go slack, and their error estimates (measured 1.9e-2 to 2.4e-2) are over the tolerance, the
# updrafts' (2.2e-3) under it, a factor > 2 either side; vertical is the fastest axis, so every chunk holds
# one scenario that ChunkRunner re-runs with RK4 (rerun = 1) and one it keeps
IMPLICIT = {
    **TOML,
    "integration": {**TOML["integration"], "dt_s": 0.05, "method": "trbdf2", "tolerance": 5e-3},
    "wind": {**TOML["wind"], "vertical_m_s": [-6.0, 6.0], "ramp_s": 1.0},
}


@pytest.fixture(scope="module")
def cfg():
    return config.parse(TOML, "dist.toml")


@pytest.fixture(scope="module")
def reference(cfg):
    """The single-process sweep (one device: the workers' split), no store."""
    return api.run_sweep(cfg, chunk=CHUNK, devices=1)


@pytest.fixture(scope="module")
def implicit_cfg():
    return config.parse(IMPLICIT, "implicit.toml")


@pytest.fixture(scope="module")
def implicit_reference(implicit_cfg):
    """The single-process TR-BDF2 sweep (one device), its flagged scenarios re-run with RK4, no store."""
    return api.run_sweep(implicit_cfg, chunk=CHUNK, devices=1)


def _assert_same(ds, ref, rtol=1e-12, atol=1e-12):
    for k in [*sweep.METRICS, *(f"history_{h}" for h in sweep.HISTORY_FIELDS), "final_node_y_m"]:
        np.testing.assert_allclose(np.asarray(ds[k]), np.asarray(ref[k]), rtol=rtol, atol=atol, err_msg=k)


def _assert_reruns_some(ds, cfg):
    """Both paths ran: the scenarios over the tolerance (and only those) were re-run, each chunk has one."""
    rerun, estimate = ds["rerun"].values.ravel(), ds["max_error_estimate"].values.ravel()
    np.testing.assert_array_equal(rerun, np.tile([1.0, 0.0], rerun.size // 2))
    np.testing.assert_array_equal(rerun == 1.0, estimate > cfg.sweep.sim.tolerance)
    np.testing.assert_array_equal(ds["status"].values, 0)  # the re-runs are OK (RK4's status)


# -- the store, in one process ---------------------------------------------------------------------


@pytest.mark.slow
def test_zarr_store_resumes_skips_recorded_chunks_and_recomputes_a_half_written_one(tmp_path, cfg, reference):
    spec, out = cfg.sweep, tmp_path / "o"
    with ZarrStore(out, spec, CHUNK) as store:
        first = sweep.compute(spec, chunk=CHUNK, devices=1, store=store)
    # a worker killed after writing chunk 2's rows but before its record: the rows alone do not count
    (out / "chunks" / "done" / "chunk_00002.json").unlink()
    seen = []
    with ZarrStore(out, spec, CHUNK) as store:
        assert [store.done(i) for i in range(4)] == [True, True, False, True]
        again = sweep.compute(spec, chunk=CHUNK, devices=1, store=store, on_chunk=lambda n, r: seen.append(r))
        lazy = store.flat()
    assert seen == [True, True, False, True]
    for k in first:
        np.testing.assert_array_equal(again[k], first[k], err_msg=k)
        np.testing.assert_array_equal(np.asarray(lazy[k]), first[k], err_msg=k)
    assert type(lazy["h_main_tension_n"]).__module__.startswith("dask")  # histories stay on disk until used
    # xarray opens it lazily, labelled: axis values as coordinates of each scenario row
    ds = open_zarr(out / "results.zarr")
    np.testing.assert_array_equal(ds["speed_m_s"].values, sweep.grid(spec)[:, 0])
    np.testing.assert_allclose(
        ds["peak_main_tension_n"].values, reference["peak_main_tension_n"].values.ravel(), rtol=1e-12
    )
    # the store names its sweep: another config, or the npz store, is refused
    with pytest.raises(StoreMismatch, match="different chunk size"):
        ZarrStore(out, spec, 3)
    with pytest.raises(StoreMismatch, match="stored as zarr"):
        from balloonjax.io.store import ChunkStore

        ChunkStore(out, spec, CHUNK)


@pytest.mark.slow  # compiling the implicit program takes ~40 s on two cores, the RK4 re-run's ~10 s more
def test_an_interrupted_implicit_sweep_resumes_to_the_numbers_of_an_uninterrupted_one(
    tmp_path, implicit_cfg, implicit_reference
):
    # stopped after two chunks (each with a re-run scenario), resumed from the chunk store: the two
    # stored chunks are read back, the other two computed, and every value is the uninterrupted sweep's
    out, seen = tmp_path / "o", []
    with pytest.raises(sweep.SweepInterrupted) as e:
        api.run_sweep(
            implicit_cfg,
            out_dir=out,
            chunk=CHUNK,
            devices=1,
            should_stop=lambda: len(seen) >= 2,
            on_chunk=lambda n, r: seen.append(r),
        )
    assert (e.value.done, e.value.total) == (2, 4)
    seen.clear()
    ds = api.run_sweep(implicit_cfg, out_dir=out, chunk=CHUNK, devices=1, on_chunk=lambda n, r: seen.append(r))
    assert seen == [True, True, False, False]
    _assert_reruns_some(ds, implicit_cfg)
    _assert_same(ds, implicit_reference, rtol=0.0, atol=0.0)
    np.testing.assert_array_equal(ds["risk_class"].values, implicit_reference["risk_class"].values)


def test_a_damaged_zarr_chunk_is_recomputed_and_a_stale_task_writes_nothing(tmp_path, cfg):
    spec, out = cfg.sweep, tmp_path / "o"
    arrays = {k: np.full((CHUNK, *s), float(i)) for i, (k, s) in enumerate(sweep.flat_shapes(spec).items())}
    with ZarrStore(out, spec, CHUNK) as store:
        store.save(1, arrays)
        assert store.done(1) and store.load(1)["m_status"].tolist() == arrays["m_status"].tolist()
        stale = store.chunks
    import zarr

    zarr.open_group(out / "results.zarr", mode="r+")["status"][2] = 7.0  # bit rot after the record
    warned = []
    with ZarrStore(out, spec, CHUNK, warn=warned.append) as store:
        assert not store.done(1) and len(warned) == 1 and "chunk 1" in warned[0]  # computed again
        store.save(1, arrays)
        assert store.done(1)
    # a task of this sweep still running after --overwrite replaced it by another: it writes nothing
    other = config.parse({**TOML, "wind": {**TOML["wind"], "start_s": 2.0}}, "other.toml").sweep
    with ZarrStore(out, other, CHUNK, overwrite=True) as store:
        assert stale.write(0, arrays) is None and not store.done(0)
        assert stale.record(0) is None  # and the new sweep's records are not its


def test_the_store_keeps_the_verdicts_of_the_file_that_judged_them(tmp_path, cfg):
    # synthetic chunks: the round trip of what results.nc holds beyond the simulation, with no compile
    rng = np.random.default_rng(3)
    spec, out = cfg.sweep, tmp_path / "o"
    with ZarrStore(out, spec, CHUNK) as store:
        for i in range(4):
            arrays = {k: rng.uniform(0.0, 2e4, (CHUNK, *s)) for k, s in sweep.flat_shapes(spec).items()}
            arrays["m_status"] = np.where(np.arange(CHUNK) == i % 2, 0.0, float(max(risk.Status)))  # two classes
            arrays["m_ground_contact"] = np.zeros(CHUNK)
            store.save(i, arrays)
        ds = risk.classify(sweep.to_dataset(spec, store.flat(), api.file_attrs(cfg)), cfg.risk)
        ds["least_damped_zeta"] = ds["speed_m_s"] * 0.01  # one grid axis only: stored for every scenario
        ds.attrs["mechanism_time_s"] = np.float64(1.5)
        store.save_verdicts(ds.assign(stale=ds["risk_class"] * 0), api._verdict_key(cfg))  # an earlier judgement
        store.save_verdicts(ds, api._verdict_key(cfg))
        assert store.verdicts("another judgement") is None
        # other thresholds in the same (text-less) dict config: another key, so judged again
        stricter = dataclasses.replace(cfg, risk=dataclasses.replace(cfg.risk, safety_factor=4.0))
        assert api._verdict_key(stricter) != api._verdict_key(cfg)
        assert store.verdicts(api._verdict_key(stricter)) is None
    assert len(set(ds["risk_class"].values.ravel())) > 1
    stored = open_zarr(out / "results.zarr")
    assert set(ds.data_vars) <= set(stored.data_vars) and "stale" not in stored  # every variable of results.nc
    # the store still names its sweep (its own attributes kept)
    assert stored.attrs["config_hash"] == spec.config_hash()
    assert json.loads(stored.attrs["grid_dims"]) == list(spec.dims)
    np.testing.assert_array_equal(stored["risk_class"].values, ds["risk_class"].values.ravel())  # C order
    again = api.stored_sweep(cfg, out, mechanism=False)
    assert set(again.data_vars) == set(ds.data_vars)
    for k, v in ds.data_vars.items():
        w = again[k]
        assert w.dtype == v.dtype, k
        np.testing.assert_array_equal(w.values, v.broadcast_like(w).transpose(*w.dims).values, err_msg=k)
    flags = again["risk_class"].attrs["flag_values"]
    assert flags.dtype == ds["risk_class"].dtype and flags.tolist() == list(range(len(risk.CLASSES)))
    assert again.attrs == {**ds.attrs, "mechanism_time_s": 1.5}
    with ZarrStore(out, spec, CHUNK) as store:  # ... so a chunk can be written again (a damaged one recomputed)
        store.save(0, arrays)
        assert store.done(0)


def test_a_zarr_store_whose_manifest_is_lost_starts_afresh(tmp_path, cfg):
    # no manifest: nothing of this sweep is known to be stored, so a Zarr store left there (here of
    # another config) is replaced, not written into
    spec, out = cfg.sweep, tmp_path / "o"
    arrays = {k: np.full((CHUNK, *s), 1.0) for k, s in sweep.flat_shapes(spec).items()}
    other = config.parse({**TOML, "wind": {**TOML["wind"], "start_s": 2.0}}, "other.toml").sweep
    with ZarrStore(out, other, CHUNK) as store:
        store.save(1, arrays)
    (out / "chunks" / "manifest.json").unlink()
    with ZarrStore(out, spec, CHUNK) as store:
        assert not store.done(1)
        store.save(1, arrays)
        assert store.done(1)
    assert open_zarr(out / "results.zarr").attrs["config_hash"] == spec.config_hash()


def test_a_site_sweep_store_names_its_fatigue_counts_as_results_nc_does(tmp_path, cfg):
    # a site's sweep counts fatigue cycles chunk by chunk: the store holds them under results.nc's names
    # and dimensions (xarray.open_zarr of a running sweep reads them), its scenarios numbered in C order
    from balloonjax.studies import climate

    count = climate.FatigueCount(climate.Fatigue(range_bins=3), 3e4, 2.0, 600.0)
    spec = dataclasses.replace(cfg.sweep, fatigue=count)
    arrays = {k: np.full((CHUNK, *s), 1.0) for k, s in sweep.flat_shapes(spec).items()}
    with ZarrStore(tmp_path / "o", spec, CHUNK) as store:
        store.save(0, arrays)
        assert store.done(0)
    stored = open_zarr(tmp_path / "o" / "results.zarr")
    for k in sweep.FATIGUE_HISTORIES:
        assert stored[f"fatigue_damage_{k}"].dims == ("scenario",)
        assert stored[f"fatigue_cycles_{k}"].dims == ("scenario", "fatigue_range_bin", "fatigue_mean_bin")
        assert stored[f"fatigue_cycles_{k}"].shape == (8, 3, 3)
    scenario = stored.coords["scenario"]  # the store's own coordinate, not xarray's default index
    assert scenario.values.tolist() == list(range(8)) and scenario.attrs["description"].startswith("grid row")
    assert stored["node"].attrs["description"] == "0 winch .. n knot"


def test_chunks_are_sized_from_the_workers_memory_and_count(cfg):
    big = {"nthreads": 1, "memory_limit": 64 * 2**30}
    spec = cfg.sweep
    per = sweep.bytes_per_scenario(spec)
    assert cluster.chunk_size(spec, [big]) == sweep.chunk_size(spec, 1)  # memory to spare: as one machine
    assert cluster.chunk_size(spec, [big] * 4) == 2  # 8 scenarios, 4 workers: every worker gets a chunk
    small = {"nthreads": 1, "memory_limit": int(3.5 * per / cluster.WORKER_MEMORY_SHARE)}
    assert cluster.chunk_size(spec, [big, small]) == 3  # the smallest worker bounds the chunk
    assert cluster.chunk_size(spec, [{"nthreads": 1, "memory_limit": 0}]) == sweep.chunk_size(spec, 1)  # no limit


def test_a_worker_with_more_threads_gets_the_chunk_of_as_many_devices():
    # a long, fine-stepped grid: a chunk is sized by its run time, so per device (sweep.chunk_size)
    toml = {
        **TOML,
        "integration": {"dt_s": 0.005, "duration_s": 3600.0, "output_dt_s": 0.5},
        "wind": {"speed_m_s": np.linspace(4.0, 16.0, 400).tolist(), "start_s": 1.0, "ramp_s": 3.0},
    }
    spec = config.parse(toml, "long.toml").sweep
    one_device = sweep.chunk_size(spec, 1)
    assert sweep.chunk_size(spec, 2) == 2 * one_device < 400  # sized by run time, not by the grid or memory
    two = {"nthreads": 2, "memory_limit": 64 * 2**30}
    assert cluster.chunk_size(spec, [two, two]) == 2 * one_device  # two threads: two JAX devices a worker
    assert cluster.chunk_size(spec, [two, {**two, "nthreads": 1}]) == one_device  # the fewest threads decide


def test_a_resume_keeps_the_stored_chunk_size_whatever_the_workers(tmp_path, cfg):
    ZarrStore(tmp_path, cfg.sweep, 3).close()
    never = object()  # a client that is not asked: the store's size wins (a resume on 4 workers after 2)
    assert api.chunk_size(cfg, None, client=never, out_dir=tmp_path) == 3
    assert api.chunk_size(cfg, 2, client=never, out_dir=tmp_path) == 2  # --chunk-size still decides


class _FakeRunner:
    """A stand-in for sweep.ChunkRunner (no compile): every chunk array of a block of grid rows is
    ``_fake_rows`` of it; reports a compile of 0.125 s; raises when ``fail`` is set."""

    made: list = []
    fail = False

    def __init__(self, spec, size, programs=None, on_compiled=None):
        self.spec, self.on_compiled = spec, on_compiled
        _FakeRunner.made.append({"size": size, "programs": programs})

    def __call__(self, block):
        if _FakeRunner.fail:
            raise RuntimeError("out of memory\n(traceback)")
        self.on_compiled(0.125)
        return _fake_rows(self.spec, block)


def _fake_rows(spec, rows):
    """Chunk arrays of grid rows: key j's entries are j + speed + 10 vertical of each row."""
    base = rows[:, 0] + 10.0 * rows[:, 1]
    return {
        k: np.broadcast_to((j + base).reshape(-1, *[1] * len(s)), (len(rows), *s)).copy()
        for j, (k, s) in enumerate(sweep.flat_shapes(spec).items())
    }


@pytest.fixture
def fake_runner(monkeypatch):
    """sweep.ChunkRunner replaced by _FakeRunner, with no runner kept from another test."""
    monkeypatch.setattr(sweep, "ChunkRunner", _FakeRunner)
    monkeypatch.setattr(cluster, "_RUNNERS", {})
    monkeypatch.setattr(_FakeRunner, "made", [])
    return _FakeRunner


def test_compute_on_an_in_process_cluster_stores_every_chunk_and_a_resume_equals_a_fresh_run(
    tmp_path, cfg, monkeypatch, fake_runner
):
    """cluster.compute and run_chunk on two in-process Dask workers, the runner a stand-in (no compile):
    every chunk lands in the store as the runner gave it; a resume runs only the missing chunks, reports
    the stored ones as resumed, stops on request only while chunks remain, and ends with the numbers of an
    uninterrupted run; a failed task is one line that says the finished chunks are kept."""
    distributed = pytest.importorskip("distributed")
    monkeypatch.delenv(cluster.PIN_ENV, raising=False)  # the in-process workers must not pin pytest's threads
    spec = cfg.sweep
    want = _fake_rows(spec, sweep.grid(spec))  # 8 scenarios, 4 chunks of 2

    def part(i):
        return {k: v[i * CHUNK : (i + 1) * CHUNK] for k, v in want.items()}

    with distributed.Client(processes=False, n_workers=2, threads_per_worker=1, dashboard_address=None) as client:
        assert [w["nthreads"] for w in cluster.workers_of(client)] == [1, 1]
        chunks, tasks = [], []
        with ZarrStore(tmp_path / "fresh", spec, CHUNK) as store:
            cluster.compute(spec, client, store, on_chunk=lambda n, r: chunks.append((n, r)), on_task=tasks.append)
            assert chunks == [(2, False)] * 4 and sorted(t["chunk"] for t in tasks) == [0, 1, 2, 3]
            assert all(not t["skipped"] and t["compile_s"] in (0.0, 0.125) for t in tasks)
            assert sum(t["compile_s"] for t in tasks) == 0.125 * len(_FakeRunner.made)  # compiled once per worker
            for i in range(4):
                assert store.done(i)
                for k, v in store.load(i).items():
                    np.testing.assert_array_equal(v, part(i)[k], err_msg=k)
            fresh = {k: np.asarray(v) for k, v in store.flat().items()}

        out = tmp_path / "resumed"
        with ZarrStore(out, spec, CHUNK) as store:  # a run that had stored chunks 1 and 3, asked to stop
            store.save(1, part(1))
            store.save(3, part(3))
            chunks = []
            with pytest.raises(sweep.SweepInterrupted) as e:
                cluster.compute(
                    spec, client, store, on_chunk=lambda n, r: chunks.append((n, r)), should_stop=lambda: True
                )
            assert (e.value.done, e.value.total) == (3, 4) and chunks == [(2, True), (2, True), (2, False)]
        with ZarrStore(out, spec, CHUNK) as store:  # the interrupted run's other task may have stored its chunk
            chunks = []
            cluster.compute(spec, client, store, on_chunk=lambda n, r: chunks.append((n, r)))
            assert len(chunks) == 4 and chunks.count((2, True)) >= 3 and set(chunks) <= {(2, True), (2, False)}
            resumed = {k: np.asarray(v) for k, v in store.flat().items()}
        for k, v in fresh.items():
            np.testing.assert_array_equal(resumed[k], v, err_msg=k)

        out = tmp_path / "last"
        with ZarrStore(out, spec, CHUNK) as store:
            for i in (0, 1, 3):
                store.save(i, part(i))
            monkeypatch.setattr(_FakeRunner, "fail", True)
            with pytest.raises(cluster.ClusterError) as e:
                cluster.compute(spec, client, store)
            assert str(e.value) == (
                "chunk 2 failed on the cluster (RuntimeError: out of memory); finished chunks are kept in "
                f"{out / 'results.zarr'}: the same command resumes"
            )
            monkeypatch.setattr(_FakeRunner, "fail", False)
            chunks = []  # one chunk left: a stop asked after it is no interruption
            cluster.compute(spec, client, store, on_chunk=lambda n, r: chunks.append((n, r)), should_stop=lambda: True)
            assert chunks == [(2, True)] * 3 + [(2, False)] and store.done(2)


def test_run_chunk_skips_a_recorded_chunk_and_times_the_one_it_computes(tmp_path, cfg, fake_runner):
    spec = cfg.sweep
    with ZarrStore(tmp_path / "o", spec, CHUNK) as store:
        t0 = time.perf_counter()
        done = cluster.run_chunk(spec, 2, CHUNK, store.chunks, cache_dir=str(tmp_path / "cache"))
        wall = time.perf_counter() - t0
        assert (
            done["chunk"] == 2
            and done["skipped"] is False
            and done["compile_s"] == 0.125
            and done["pid"] == os.getpid()
        )
        # run_s: the call's time less the compile it reports (0.125 s the stand-in never spends)
        assert 0.0 <= done["write_s"] <= wall and -0.125 <= done["run_s"] <= wall - 0.125
        (made,) = _FakeRunner.made
        assert made["size"] == CHUNK and made["programs"].dir == tmp_path / "cache" / "programs"
        assert (
            store.done(2)
            and store.load(2)["m_status"].tolist() == _fake_rows(spec, sweep.grid(spec)[4:6])["m_status"].tolist()
        )
        again = cluster.run_chunk(spec, 2, CHUNK, store.chunks)  # a rerun of a finished task: nothing computed
        assert again == {
            "chunk": 2,
            "skipped": True,
            "compile_s": 0.0,
            "run_s": 0.0,
            "write_s": 0.0,
            "pid": os.getpid(),
        }
        assert len(_FakeRunner.made) == 1


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/task")
def test_a_local_worker_pins_its_threads_to_its_own_cores(monkeypatch):
    pinned = []
    monkeypatch.setattr(cluster.os, "sched_setaffinity", lambda tid, cores: pinned.append((tid, cores)), raising=False)
    monkeypatch.setattr(cluster, "_PINNED", [])
    monkeypatch.delenv(cluster.PIN_ENV, raising=False)
    cluster._pin(2, 1)  # not on a LocalCluster: left alone
    assert pinned == [] and cluster._PINNED == []
    monkeypatch.setenv(cluster.PIN_ENV, "4,5,6,7")
    cluster._pin(2, "tcp://w")  # a worker not named by its index: left alone
    assert pinned == []
    cluster._pin(2, 1)  # worker 1 of two-thread workers: cores 6 and 7, for every thread of the process
    assert pinned and all(cores == {6, 7} for _, cores in pinned)
    n = len(pinned)
    cluster._pin(2, 0)  # once per process
    assert len(pinned) == n


def test_a_scheduler_that_does_not_answer_in_10_s_is_one_line_and_the_dashboard_says_where(monkeypatch):
    import importlib.util
    import types

    asked = []

    def client(address, timeout):
        asked.append((address, timeout))
        raise OSError("Timed out trying to connect to tcp://x:1 after 10 s\n(details)")

    monkeypatch.setattr(cluster, "_distributed", lambda: types.SimpleNamespace(Client=client))
    with pytest.raises(cluster.ClusterError) as e:
        with cluster.connect(config.Cluster(scheduler="tcp://x:1")):
            pass
    assert asked == [("tcp://x:1", 10.0)]
    assert str(e.value) == (
        "--scheduler tcp://x:1: no Dask scheduler answered within 10 s "
        "(Timed out trying to connect to tcp://x:1 after 10 s)"
    )
    link = types.SimpleNamespace(dashboard_link="http://127.0.0.1:8787/status")
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert cluster.dashboard(link) == "none: pip install bokeh for it"
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: object())
    assert cluster.dashboard(link) == "http://127.0.0.1:8787/status"


def test_a_local_cluster_is_asked_for_its_workers_threads_and_pinning(monkeypatch):
    import types

    made = []

    class LocalCluster:
        def __init__(self, **kw):
            made.append(kw)
            self.closed = False

        def close(self):
            self.closed = True

    class Client:
        def __init__(self, c):
            self.cluster = c

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return None

    monkeypatch.setattr(
        cluster, "_distributed", lambda: types.SimpleNamespace(LocalCluster=LocalCluster, Client=Client)
    )
    monkeypatch.setattr(cluster.devices, "cpu_cores", lambda: 8)
    for affinity, workers, dashboard, threads, env in [
        (set(range(8)), 2, True, 4, {cluster.PIN_ENV: "0,1,2,3,4,5,6,7"}),
        ({5, 1, 3}, 3, False, 2, {}),  # fewer cores allowed than 3 x 2 threads: not pinned
    ]:
        monkeypatch.setattr(cluster.os, "sched_getaffinity", lambda pid, a=affinity: a, raising=False)
        with cluster.connect(config.Cluster(workers=workers), dashboard=dashboard) as client:
            assert not client.cluster.closed
        assert client.cluster.closed
        kw = made.pop()
        assert kw["n_workers"] == workers and kw["threads_per_worker"] == threads and kw["processes"] is True
        assert kw["dashboard_address"] == (":8787" if dashboard else None) and kw["env"] == env


# -- bad requests ------------------------------------------------------------------------------------


def _sweep_file(tmp_path, extra=""):
    toml = tmp_path / "s.toml"
    toml.write_text(
        '[system]\npreset = "full"\nsegments = 4\n[wind]\nspeed_m_s = [4.0, 8.0]\n'
        f'[output]\ndir = "{tmp_path / "out"}"\n{extra}'
    )
    return toml


def test_unreachable_scheduler_and_zero_workers_get_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    toml = _sweep_file(tmp_path)
    assert cli.main(["sweep", str(toml), "--scheduler", "tcp://127.0.0.1:9"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "tcp://127.0.0.1:9" in err and "no Dask scheduler answered" in err
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", str(toml), "--workers", "0"])
    assert e.value.code == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--workers = '0': must be an integer >= 1" in err
    assert not (tmp_path / "out").exists()  # nothing started


def test_without_dask_the_flags_say_how_to_install_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` now fails
    assert cli.main(["sweep", str(_sweep_file(tmp_path)), "--workers", "2"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install -e '.[distributed]'" in err


@pytest.mark.parametrize(
    "table,expect",
    [
        ("workers = 0", "distributed.workers = 0: must be an integer >= 1"),
        ('workers = 2\nscheduler = "tcp://h:8786"', "give exactly one"),
        ("nodes = 2", "distributed.nodes"),
        ('scheduler = ""', "distributed.scheduler = '': must be an address"),
    ],
)
def test_distributed_table_is_validated(table, expect):
    import tomllib

    data = {**TOML, "distributed": tomllib.loads(table)}
    with pytest.raises(config.ConfigError, match=expect.replace("(", r"\(").replace(")", r"\)")):
        config.parse(data, "bad.toml")


def test_a_sweep_without_cluster_flags_imports_no_dask():
    code = (
        "import sys, balloonjax.cli, balloonjax.api, balloonjax.io.report\n"
        "from balloonjax.io import config\n"
        "config.load('sweeps/quick.toml')\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed', 'zarr'))\n"
        "assert not bad, bad\n"
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    r = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


# -- on a two-process LocalCluster (slow) ---------------------------------------------------------


@pytest.fixture(scope="module")
def client():
    with cluster.connect(config.Cluster(workers=2), dashboard=False) as c:
        yield c


@pytest.mark.slow
def test_two_worker_sweep_equals_the_single_process_sweep(tmp_path, cfg, reference, client):
    tasks = []
    ds = api.run_sweep(cfg, out_dir=tmp_path / "o", chunk=CHUNK, client=client, on_task=tasks.append)
    _assert_same(ds, reference)
    assert sorted(t["chunk"] for t in tasks) == [0, 1, 2, 3] and not any(t["skipped"] for t in tasks)
    assert len({t["pid"] for t in tasks}) == 2  # both workers computed
    assert sum(t["compile_s"] > 0 for t in tasks) <= 2  # each worker compiled once, then reused its runner
    np.testing.assert_array_equal(ds["risk_class"].values, reference["risk_class"].values)
    _assert_same(api.stored_sweep(cfg, tmp_path / "o"), reference)  # what `balloonjax export` writes


@pytest.mark.slow  # a LocalCluster, and each worker compiles the implicit program (~40 s here) and the RK4 re-run's
def test_two_worker_implicit_sweep_reruns_on_the_workers_as_the_single_process_sweep(
    tmp_path, implicit_cfg, implicit_reference, client
):
    # every chunk's implicit run flags one scenario, and the worker re-runs it with RK4 in the same
    # compiled programs as one process: the same numbers to the last bit, rerun and the estimates included
    tasks = []
    ds = api.run_sweep(implicit_cfg, out_dir=tmp_path / "o", chunk=CHUNK, client=client, on_task=tasks.append)
    _assert_reruns_some(implicit_reference, implicit_cfg)
    _assert_reruns_some(ds, implicit_cfg)
    assert sorted(t["chunk"] for t in tasks) == [0, 1, 2, 3] and not any(t["skipped"] for t in tasks)
    _assert_same(ds, implicit_reference, rtol=0.0, atol=0.0)
    np.testing.assert_array_equal(ds["risk_class"].values, implicit_reference["risk_class"].values)
    _assert_same(api.stored_sweep(implicit_cfg, tmp_path / "o"), implicit_reference, rtol=0.0, atol=0.0)


@pytest.mark.slow
def test_the_sweep_command_on_two_local_workers_writes_the_report_and_export_the_netcdf(tmp_path):
    from balloonjax.io import results

    toml = _sweep_file(tmp_path, "[integration]\ndt_s = 0.02\nduration_s = 30.0\noutput_dt_s = 0.5\n")
    r = subprocess.run(
        [sys.executable, "-m", "balloonjax.cli", "sweep", str(toml), "--workers", "2", "--no-progress"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert "2 Dask worker(s)" in r.stdout
    out = tmp_path / "out"
    for name in ("results.nc", "summary.md", "risk_table.csv", "histories.png", "results.zarr", "report.html"):
        assert (out / name).exists(), name
    first = results.open_results(out / "results.nc")
    (out / "results.nc").unlink()
    # the store holds every variable of results.nc, the verdicts and their mechanism included
    stored = open_zarr(out / "results.zarr")
    for k in ("risk_class", "driving_limit", "mechanism", "mode_kind", "margin_tension"):
        np.testing.assert_array_equal(stored[k].values, first[k].values.ravel(), err_msg=k)
    assert set(first.data_vars) <= set(stored.data_vars)
    # the page again from the Zarr store alone: the same classes as results.nc
    (out / "report.html").unlink()
    assert cli.main(["report", str(out)]) == 0
    page = (out / "report.html").read_text()
    for k, name in enumerate(risk.CLASSES):
        assert f"<td>{name}</td><td>{int((first['risk_class'] == k).sum())}</td>" in page
    assert cli.main(["export", str(toml)]) == 0
    again = results.open_results(out / "results.nc")
    _assert_same(again, first, rtol=0.0)
    for k in first.data_vars:  # the export's verdicts are the sweep's, not judged again without the mechanism
        np.testing.assert_array_equal(again[k].values, first[k].values, err_msg=k)


@pytest.mark.slow
def test_a_worker_killed_mid_chunk_loses_only_that_chunk(tmp_path, client):
    # a sweep the workers have not compiled yet: each task spends seconds tracing and compiling, so the
    # SIGKILL lands inside a running task
    other = config.parse({**TOML, "wind": {**TOML["wind"], "start_s": 1.5}}, "other.toml")
    pids = client.run(os.getpid)
    killed = {}

    def kill_a_busy_worker():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not killed:
            busy = {w: keys for w, keys in client.processing().items() if keys}
            if busy:
                time.sleep(0.5)
                worker, keys = next(iter(busy.items()))
                killed.update(pid=pids[worker], keys=list(keys))
                os.kill(pids[worker], signal.SIGKILL)
            time.sleep(0.05)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    ds = api.run_sweep(other, out_dir=tmp_path / "killed", chunk=CHUNK, client=client)
    killer.join()
    assert killed, "no worker was busy"
    with pytest.raises(ProcessLookupError):
        os.kill(killed["pid"], 0)
    with ZarrStore(tmp_path / "killed", other.sweep, CHUNK) as store:
        recs = [store.chunks.record(i) for i in range(4)]
    assert all(r is not None for r in recs)  # every scenario is present
    lost = [int(k.rsplit("-", 1)[1]) for k in killed["keys"]]
    assert lost and all(recs[i]["pid"] != killed["pid"] for i in lost)  # its chunks ran elsewhere
    client.wait_for_workers(2, timeout=120)  # the nanny restarted it
    uninterrupted = api.run_sweep(other, out_dir=tmp_path / "whole", chunk=CHUNK, client=client)
    _assert_same(ds, uninterrupted, rtol=0.0)


def _wait_until_idle(client, timeout_s=120.0):
    """Until no worker runs a task, cancelled ones included (a thread cannot be stopped mid-task), twice in a row."""

    def running(dask_worker):
        return len(dask_worker.state.all_running_tasks)

    deadline, idle = time.monotonic() + timeout_s, 0
    while idle < 2:
        assert time.monotonic() < deadline, "workers still busy after the interrupt"
        idle = idle + 1 if not any(client.run(running).values()) else 0
        time.sleep(0.2)


@pytest.mark.slow  # (TR-BDF2's re-runs on workers and its resume are the two tests above: not repeated here, CI's time)
def test_an_interrupted_client_resumes_from_the_store_without_recomputing(tmp_path, cfg, reference, client):
    out, seen = tmp_path / "o", []
    with pytest.raises(sweep.SweepInterrupted) as e:
        api.run_sweep(
            cfg,
            out_dir=out,
            chunk=CHUNK,
            client=client,
            should_stop=lambda: len(seen) >= 1,
            on_chunk=lambda n, r: seen.append(r),
        )
    finished = e.value.done
    assert 1 <= finished < 4
    # (a task already running when the client stopped still finishes on its worker and records itself:
    # wait for those before reading the store, or the resume may find one more chunk done than was read)
    _wait_until_idle(client)
    with ZarrStore(out, cfg.sweep, CHUNK) as store:
        recorded = {i for i in range(4) if store.done(i)}
    assert len(recorded) >= finished
    seen.clear()
    tasks = []
    ds = api.run_sweep(
        cfg, out_dir=out, chunk=CHUNK, client=client, on_chunk=lambda n, r: seen.append(r), on_task=tasks.append
    )
    assert seen.count(True) == len(recorded) and seen.count(False) == 4 - len(recorded)
    # finished chunks are not computed again, and the rest are computed once each
    computed = [t["chunk"] for t in tasks if not t["skipped"]]
    assert sorted(computed) == sorted(set(range(4)) - recorded)
    _assert_same(ds, reference)
