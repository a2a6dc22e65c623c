"""Reliability: broken scenarios are flagged not hidden; sweeps are atomic, resumable after a kill,
and deterministic."""

import dataclasses
import signal
import subprocess
import sys
import time

import jax.numpy as jnp
import numpy as np
import pytest

from balloonjax import api
from balloonjax.io import config
from balloonjax.io.store import ChunkStore, StoreMismatch
from balloonjax.model.params import replace_paths
from balloonjax.studies import risk, sweep

MINI = """
[system]
preset = "full"
segments = 4

[integration]
dt_s = 0.01
duration_s = {duration}
output_dt_s = 0.5

[wind]
speed_m_s = [3.0, 6.0, 9.0, 12.0, 15.0, 18.0]
ramp_s = 5.0
vertical_m_s = 0.0
start_s = 2.0

[run]
chunk_size = 1
"""


@pytest.fixture(scope="module")
def small_cfg():
    import tomllib

    return config.parse(tomllib.loads(MINI.format(duration=20.0)), "mini.toml").sweep


def test_forced_divergence_is_flagged_and_neighbours_unaffected(small_cfg):
    run = sweep.batched_runner(small_cfg)
    speed = jnp.array([5.0, jnp.nan, 6.0, 3000.0])  # a NaN scenario and a runaway one among good ones
    ramp = jnp.full(4, 5.0)
    vert = jnp.zeros(4)
    m, _, _ = run(speed, ramp, vert)
    good, _, _ = run(jnp.array([5.0, 6.0, 5.0, 6.0]), ramp, vert)
    status = np.asarray(m["status"])
    assert status[0] == 0 and status[2] == 0
    assert status[1] == 1  # nan
    assert status[3] in (1, 2)  # runaway tension, or non-finite right after
    assert np.isfinite(m["first_bad_time_s"][1]) and np.isfinite(m["first_bad_time_s"][3])
    for k in m:
        np.testing.assert_array_equal(np.asarray(m[k])[[0, 2]], np.asarray(good[k])[[0, 1]], err_msg=k)
    # the risk table counts them as unknown, never safe
    flat = {f"m_{k}": np.asarray(v) for k, v in m.items()}
    assert flat["m_status"][3] != 0 and flat["m_status"][1] == 1
    cfg4 = config.parse(
        {
            "system": {"preset": "full", "segments": 4},
            "integration": {"dt_s": 0.01, "duration_s": 20.0, "output_dt_s": 0.5},
            "wind": {"speed_m_s": [1.0, 2.0, 3.0, 4.0], "ramp_s": 5.0, "start_s": 2.0},
        },
        "x.toml",
    )
    _, h, n = run(speed, ramp, vert)
    flat.update({f"h_{k}": np.asarray(v) for k, v in h.items()})
    flat["nodes"] = np.asarray(n)
    ds = risk.classify(sweep.to_dataset(cfg4.sweep, flat), cfg4.risk)
    assert list(ds["risk_class"].values.ravel()[[1, 3]]) == [3, 3]


def _sweep_cmd(toml, out):
    return [sys.executable, "-m", "balloonjax.cli", "sweep", str(toml), "--out", str(out), "--no-progress"]


def _chunks(out):
    d = out / "chunks"
    return sorted(d.glob("chunk_*.npz")) if d.exists() else []


@pytest.mark.parametrize(
    "sig",
    [  # the default suite resumes in-process (test_store_resumes_...); the real signals run as slow
        pytest.param(signal.SIGKILL, marks=pytest.mark.slow),
        pytest.param(signal.SIGINT, marks=pytest.mark.slow),
        pytest.param(signal.SIGTERM, marks=pytest.mark.slow),
    ],
)
def test_killed_sweep_resumes_without_recomputing(tmp_path, sig):
    toml = tmp_path / "mini.toml"
    toml.write_text(MINI.format(duration=300.0))  # ~0.5 s per chunk even with a warm XLA cache
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _sweep_cmd(toml, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True
    )
    deadline = time.time() + 400
    while len(_chunks(out)) < 2 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "sweep finished before it could be interrupted"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    if sig in (signal.SIGINT, signal.SIGTERM):
        assert proc.returncode == 130 and "resume" in err + _  # clean stop, says how to resume
    done = {p.name: (p.stat().st_mtime_ns, p.stat().st_ino) for p in _chunks(out)}
    assert 2 <= len(done) < 6
    for p in _chunks(out):  # every saved chunk is complete (atomic write)
        with np.load(p) as z:
            assert "m_status" in z.files
    r = subprocess.run(_sweep_cmd(toml, out), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    after = {p.name: (p.stat().st_mtime_ns, p.stat().st_ino) for p in _chunks(out)}
    assert len(after) == 6
    for name, stamp in done.items():
        assert after[name] == stamp, f"{name} was recomputed"
    # identical to an uninterrupted run, bitwise
    ref = tmp_path / "ref"
    r2 = subprocess.run(_sweep_cmd(toml, ref), capture_output=True, text=True, timeout=600)
    assert r2.returncode == 0, r2.stderr
    for a, b in zip(_chunks(out), _chunks(ref), strict=True):
        with np.load(a) as za, np.load(b) as zb:
            for k in za.files:
                np.testing.assert_array_equal(za[k], zb[k], err_msg=k)


def test_different_config_refuses_to_mix(tmp_path, small_cfg):
    out = tmp_path / "o"
    with ChunkStore(out, small_cfg, 3) as store:
        sweep.compute(small_cfg, chunk=3, store=store)
    other = dataclasses.replace(small_cfg, params=replace_paths(small_cfg.params, {"wind.start_s": 3.0}))
    with pytest.raises(StoreMismatch, match="different config"):
        ChunkStore(out, other, 3)
    with pytest.raises(StoreMismatch, match="different chunk size"):
        ChunkStore(out, small_cfg, 2)
    with ChunkStore(out, other, 3, overwrite=True) as store:
        again = sweep.compute(other, chunk=3, store=store)
    assert again["m_status"].shape == (6,)


def test_store_resumes_in_process_and_stop_request_keeps_finished_chunks(tmp_path, small_cfg):
    # a stop request after the first chunk: it is stored, the rerun computes only the second
    # (chunks of 3: the compiled program test_rerun_is_bitwise_deterministic uses)
    out, seen = tmp_path / "o", []
    with pytest.raises(sweep.SweepInterrupted) as e, ChunkStore(out, small_cfg, 3) as store:
        sweep.compute(
            small_cfg,
            chunk=3,
            store=store,
            on_chunk=lambda n, resumed: seen.append((n, resumed)),
            should_stop=lambda: len(seen) >= 1,
        )
    assert (e.value.done, e.value.total) == (1, 2) and seen == [(3, False)]
    seen.clear()
    with ChunkStore(out, small_cfg, 3) as store:
        resumed = sweep.compute(small_cfg, chunk=3, store=store, on_chunk=lambda n, r: seen.append((n, r)))
    assert seen == [(3, True), (3, False)]
    fresh = sweep.compute(small_cfg, chunk=3)
    for k in fresh:
        np.testing.assert_array_equal(resumed[k], fresh[k], err_msg=k)
    ds = api.run_sweep(config.SweepConfig("mini", "", small_cfg, risk.RiskLimits(), out), out_dir=out, chunk=3)
    assert ds.sizes["speed_m_s"] == 6


def test_rerun_is_bitwise_deterministic(small_cfg):
    a = sweep.compute(small_cfg, chunk=3)
    b = sweep.compute(small_cfg, chunk=3)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    c = sweep.compute(small_cfg, chunk=4)
    for k in a:
        np.testing.assert_allclose(c[k], a[k], rtol=1e-10, atol=1e-9, err_msg=k)


def test_a_truncated_chunk_of_a_finished_sweep_is_recomputed_on_resume(tmp_path, small_cfg):
    out = tmp_path / "o"
    with ChunkStore(out, small_cfg, 3) as store:
        first = sweep.compute(small_cfg, chunk=3, store=store)
    chunk = out / "chunks" / "chunk_00001.npz"
    chunk.write_bytes(chunk.read_bytes()[: chunk.stat().st_size // 2])  # a full disk, a killed copy
    seen, warned = [], []
    with ChunkStore(out, small_cfg, 3, warn=warned.append) as store:
        again = sweep.compute(small_cfg, chunk=3, store=store, on_chunk=lambda n, r: seen.append(r))
    assert seen == [True, False] and len(warned) == 1 and "chunk 1" in warned[0]  # only the bad one ran
    for k in first:
        np.testing.assert_array_equal(again[k], first[k], err_msg=k)
