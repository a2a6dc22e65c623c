"""Result files: results.nc and sensitivity.nc round trips, the CSVs read back, the chunk store,
atomic writes. Made-up Datasets: the writers are tested apart from the physics."""

import csv
import errno
import io as _io
import json
import os
import re
import socket

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from balloonjax.errors import OutputError
from balloonjax.io import files, results
from balloonjax.io.store import ChunkStore
from balloonjax.studies import labels, risk, sweep


def _risk_ds():
    rng = np.random.default_rng(1)
    dims = ("speed_m_s", "vertical_m_s")
    shape = (3, 2)
    ds = xr.Dataset(
        coords={"speed_m_s": ("speed_m_s", [2.0, 6.0, 10.0], {"units": "m/s"}), "vertical_m_s": [-1.0, 2.0]}
    )
    for k in (
        "peak_main_tension_n",
        "steady_main_tension_n",
        "peak_anchor_tension_n",
        "peak_abs_offset_m",
        "max_pitch_excursion_deg",
        "settling_time_s",
        "min_segment_tension_n",
        "max_snap_tension_n",
        "slack_time_s",
    ):
        ds[k] = (dims, rng.uniform(1.0, 2e4, shape), {"units": "N"})
    ds["min_knot_height_m"] = (dims, rng.uniform(900.0, 1000.0, shape))
    for k in ("pivot_switch", "any_slack", "ground_contact", "snap_events"):
        ds[k] = (dims, np.zeros(shape))
    ds["status"] = (dims, np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]]))
    ds["history_knot_y_m"] = (dims + ("time_s",), np.full(shape + (2,), 1000.0))
    ds["history_anchor_tension_n"] = (dims + ("time_s",), np.full(shape + (2,), 2e4))
    ds.attrs["sweep_toml"] = '[wind]\nspeed_m_s = [2.0, 6.0, 10.0]  # "quoted"\n'
    return risk.classify(ds, risk.RiskLimits())


def test_netcdf_round_trip_keeps_values_units_and_attributes(tmp_path):
    ds = _risk_ds()
    path = results.write_netcdf(ds, tmp_path / "results.nc")
    back = results.open_results(path)
    for k in ds.data_vars:
        np.testing.assert_array_equal(back[k].values, ds[k].values, err_msg=k)
        assert back[k].dims == ds[k].dims
    assert back["speed_m_s"].attrs["units"] == "m/s"
    assert back["risk_class"].attrs["flag_meanings"] == "safe caution unsafe unknown"
    assert back.attrs["sweep_toml"] == ds.attrs["sweep_toml"]
    assert not list(tmp_path.glob(".*tmp*"))  # the temporary file was renamed away


def test_risk_table_csv_reads_back_to_the_dataset():
    ds = _risk_ds()
    text = results.risk_table_csv(ds)
    frame = pd.read_csv(_io.StringIO(text))  # plain CSV: a header, then the rows
    assert list(frame.columns[:5]) == ["speed_m_s", "vertical_m_s", "status", "risk_class", "driving_limit"]
    rows = list(csv.DictReader(_io.StringIO(text)))
    assert len(rows) == 6
    flat = ds.stack(s=["speed_m_s", "vertical_m_s"])
    for i, r in enumerate(rows):  # C order of the dims, 6 significant digits
        assert float(r["speed_m_s"]) == flat["speed_m_s"].values[i]
        assert float(r["peak_main_tension_n"]) == pytest.approx(flat["peak_main_tension_n"].values[i], rel=1e-5)
        assert r["status"] == ("ok", "nan", "diverged")[int(flat["status"].values[i])]
        assert r["risk_class"] == risk.CLASSES[int(flat["risk_class"].values[i])]
    assert rows[2]["risk_class"] == "unknown" and rows[2]["driving_limit"] == ""


def test_history_csv_has_the_names_and_units_of_results_nc():
    t = np.array([0.0, 0.5])
    h = {k: np.array([1.0, -2.0]) * (i + 1) for i, k in enumerate(results.HISTORY_COLUMNS)} | {"time_s": t}
    rows = list(csv.DictReader(_io.StringIO(results.history_csv(h))))
    assert list(rows[0]) == [
        *("time_s", "main_tension_n", "anchor_tension_n", "pitch_deg", "rate_deg_s", "knot_x_downwind_m"),
        *("knot_y_m", "wind_x_m_s", "wind_y_m_s", "beta_deg", "pivot", "min_tension_n"),
    ]
    for k in results.HISTORY_COLUMNS:  # the values as they are: no unit changes on the way out
        assert [float(r[k]) for r in rows] == pytest.approx(list(h[k]), rel=1e-12), k
    # every history a sweep keeps has the same name (results.nc's history_<name>) and its unit in the name
    assert set(sweep.HISTORY_FIELDS) <= set(results.HISTORY_COLUMNS)
    assert {labels.unit(k) for k in ("pitch_deg", "rate_deg_s", "beta_deg")} == {"deg", "deg/s"}


def test_chunk_store_round_trip_is_exact(tmp_path):
    from balloonjax.io.config import parse

    spec = parse({"system": {"preset": "full", "segments": 4}, "wind": {"speed_m_s": [1.0, 2.0, 3.0]}}, "s").sweep
    arrays = {"m_x": np.array([np.inf, -0.0, np.nan]), "nodes": np.arange(12.0).reshape(3, 2, 2)}
    with ChunkStore(tmp_path, spec, 2) as store:
        assert store.n_chunks == 2 and not store.done(0)
        store.save(0, arrays)
        assert store.done(0) and not store.done(1)
        assert (tmp_path / "chunks" / "lock").exists()
    with ChunkStore(tmp_path, spec, 2) as again:  # a new store on the same directory resumes
        assert again.done(0)
        back = again.load(0)
    np.testing.assert_array_equal(back["m_x"], arrays["m_x"])
    assert np.signbit(back["m_x"][1]) and back["nodes"].shape == (3, 2, 2)
    assert sorted(p.name for p in (tmp_path / "chunks").iterdir()) == ["chunk_00000.npz", "manifest.json"]
    manifest = json.loads((tmp_path / "chunks" / "manifest.json").read_text())
    assert set(manifest["chunks"]) == {"00000"} and len(manifest["chunks"]["00000"]) == 64  # SHA-256


def test_a_damaged_chunk_is_recomputed_with_a_warning(tmp_path):
    from balloonjax.io.config import parse

    spec = parse({"system": {"preset": "full", "segments": 4}, "wind": {"speed_m_s": [1.0, 2.0, 3.0]}}, "s").sweep
    with ChunkStore(tmp_path, spec, 2) as store:
        store.save(0, {"m_x": np.arange(2.0)})
        store.save(1, {"m_x": np.arange(1.0)})
    f = tmp_path / "chunks" / "chunk_00000.npz"
    f.write_bytes(f.read_bytes()[:-7])  # truncated: a full disk, a killed copy
    warnings = []
    with ChunkStore(tmp_path, spec, 2, warn=warnings.append) as store:
        assert not store.done(0) and store.done(1)
    assert len(warnings) == 1 and "chunk 0" in warnings[0] and "checksum does not match" in warnings[0]


def test_a_store_of_another_sweep_is_refused_by_name_and_overwrite_starts_afresh(tmp_path):
    from balloonjax.io.config import parse
    from balloonjax.io.store import StoreMismatch, ZarrStore

    def spec_of(speeds):
        return parse({"system": {"preset": "full", "segments": 4}, "wind": {"speed_m_s": speeds}}, "s").sweep

    spec, other = spec_of([1.0, 2.0, 3.0]), spec_of([1.0, 2.0, 4.0])  # same size, another config
    with ChunkStore(tmp_path, spec, 2) as store:
        store.save(0, {"m_x": np.arange(2.0)})
    stored = f"(hash {spec.config_hash()}, chunk size 2); use --overwrite or another --out"
    for s, size, what in ((spec, 1, "a different chunk size"), (other, 2, "a different config")):
        with pytest.raises(StoreMismatch) as e:
            ChunkStore(tmp_path, s, size)
        assert str(e.value) == f"{tmp_path}: holds results of {what} {stored}"
        assert not (tmp_path / "chunks" / "lock").exists()  # a refusal leaves the directory free
    with pytest.raises(StoreMismatch) as e:
        ZarrStore(tmp_path, spec, 2)
    assert str(e.value) == f"{tmp_path}: holds results of a sweep stored as npz (this one: zarr) {stored}"
    # a manifest written before the Zarr store existed has no "format": it is an npz store, resumed
    manifest = tmp_path / "chunks" / "manifest.json"
    old = json.loads(manifest.read_text())
    del old["format"]
    manifest.write_text(json.dumps(old))
    with ChunkStore(tmp_path, spec, 2) as store:
        assert store.done(0)
    with ChunkStore(tmp_path, other, 2, overwrite=True) as store:  # the other sweep's chunks are removed
        assert not store.done(0) and not list((tmp_path / "chunks").glob("chunk_*"))
    assert json.loads(manifest.read_text()) == {
        "format": "npz",
        "config_hash": other.config_hash(),
        "chunk_size": 2,
        "n_scenarios": 3,
        "n_chunks": 2,
        "chunks": {},
    }


def test_a_second_sweep_on_a_locked_directory_is_refused_and_a_stale_lock_taken_over(tmp_path, capsys):
    import subprocess
    import sys

    from balloonjax.io.config import parse
    from balloonjax.io.store import StoreLocked

    spec = parse({"system": {"preset": "full", "segments": 4}, "wind": {"speed_m_s": [1.0, 2.0, 3.0]}}, "s").sweep
    with ChunkStore(tmp_path, spec, 2):
        owner = re.escape(f"in use by another sweep (host {socket.gethostname()}, pid {os.getpid()})")
        with pytest.raises(StoreLocked, match=owner):
            ChunkStore(tmp_path, spec, 2)
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    lock = tmp_path / "chunks" / "lock"
    lock.write_text(json.dumps({"host": socket.gethostname(), "pid": int(gone.stdout)}))  # its process has ended
    with ChunkStore(tmp_path, spec, 2):
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    err = capsys.readouterr().err  # prefixed as every warning of the CLI
    assert err.startswith("balloonjax: warning: ") and not lock.exists()
    assert f"taking over the lock of process {int(gone.stdout)}, which is gone" in err


def test_an_unreadable_lock_is_not_taken_over_and_close_releases_only_its_own(tmp_path):
    from balloonjax.io.config import parse
    from balloonjax.io.store import StoreLocked

    spec = parse({"system": {"preset": "full", "segments": 4}, "wind": {"speed_m_s": [1.0, 2.0, 3.0]}}, "s").sweep
    lock = tmp_path / "chunks" / "lock"
    lock.parent.mkdir()
    lock.write_text("{not json")  # no owner to check: refused, the owner unknown
    with pytest.raises(StoreLocked) as e:
        ChunkStore(tmp_path, spec, 2)
    assert str(e.value) == (
        f"{tmp_path}: in use by another sweep (host ?, pid ?); "
        f"wait for it to finish or use another --out (a stale lock is {lock})"
    )
    lock.unlink()
    first = ChunkStore(tmp_path, spec, 2)
    first.close()
    with ChunkStore(tmp_path, spec, 2):  # the next sweep's lock survives a second close of the first
        first.close()
        assert lock.exists()


def test_atomic_write_replaces_and_unwritable_dir_is_one_line(tmp_path):
    p = files.atomic_write_text(tmp_path / "a.txt", "one")
    files.atomic_write_text(p, "two")
    assert p.read_text() == "two" and [q.name for q in tmp_path.iterdir()] == ["a.txt"]
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="not writable") as e:
        files.ensure_dir(blocker / "sub")
    assert "\n" not in str(e.value)


def test_program_cache_round_trip_keys_and_damage(tmp_path):
    import jax
    import jax.numpy as jnp

    from balloonjax.io.programs import ProgramCache, source_hash

    cache = ProgramCache(tmp_path / "programs")
    key = cache.key("runner", "hash-a", [(4,)])
    assert key != cache.key("runner", "hash-b", [(4,)]) and key != cache.key("runner", "hash-a", [(8,)])
    assert len(source_hash()) == 64 and cache.load(key) is None  # nothing yet: trace it

    def f(x):
        return jnp.sin(x) * 2.0

    x = jnp.linspace(0.0, 1.0, 4)
    cache.save(key, jax.export.export(jax.jit(f))(x))
    back = cache.load(key)
    np.testing.assert_array_equal(np.asarray(back.call(x)), np.asarray(f(x)))  # the same program
    cache.path(key).write_bytes(cache.path(key).read_bytes()[:50])  # damaged on disk
    assert cache.load(key) is None  # traced again, never a crash


def _full_disk(*_, **__):
    raise OSError(errno.ENOSPC, "No space left on device")


def _writes_then_fills():
    """A writer that leaves part of its file and then finds the disk full (what a 400 kB filesystem does)."""

    def write(self_or_fig, target, *_, **__):
        with open(target, "wb") as f:
            f.write(b"\0" * 1000)
        _full_disk()

    return write


def test_a_full_disk_is_one_line_naming_the_file_and_leaves_nothing_behind(tmp_path, monkeypatch):
    ds = _risk_ds()
    path = results.write_netcdf(ds, tmp_path / "results.nc")
    before = path.read_bytes()
    monkeypatch.setattr(xr.Dataset, "to_netcdf", _writes_then_fills())
    with pytest.raises(OutputError) as e:
        results.write_netcdf(ds, path)
    msg = str(e.value)
    assert "\n" not in msg and repr(str(path)) in msg and "no space left" in msg
    assert f"needs ~{ds.nbytes / 2**20:.3g} MB" in msg and "MB free" in msg
    assert sorted(q.name for q in tmp_path.iterdir()) == ["results.nc"]  # no temporary file left
    assert path.read_bytes() == before  # the results already there are untouched
    # the text writer and the plot writer take the same path
    monkeypatch.setattr(os, "fsync", _full_disk)
    text = "x" * 3_000_000
    with pytest.raises(OutputError, match=r"'.*summary\.md': no space left .*needs ~2\.86 MB"):
        files.atomic_write_text(tmp_path / "summary.md", text)
    from matplotlib.figure import Figure

    from balloonjax.io import plots

    monkeypatch.setattr(Figure, "savefig", _writes_then_fills())
    with pytest.raises(OutputError, match=r"map_risk\.png'?: no space left"):
        plots._save(Figure(), tmp_path / "map_risk.png")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["results.nc"]


def test_a_failed_read_while_writing_is_not_reported_as_the_write(tmp_path):
    # a lazy input (a Zarr chunk) that cannot be read is its own error; the temporary file goes anyway
    target = tmp_path / "results.nc"
    with pytest.raises(FileNotFoundError) as e, files.atomic_path(target) as tmp:
        tmp.write_bytes(b"partial")
        open(tmp_path / "results.zarr" / "missing_chunk", "rb")
    assert not isinstance(e.value, OutputError) and list(tmp_path.iterdir()) == []


def test_a_refused_write_names_the_file_and_its_reason(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(errno.EACCES, "Permission denied")))
    with pytest.raises(OutputError, match=r"cannot write '.*a\.txt': Permission denied$"):
        files.atomic_write_text(tmp_path / "a.txt", "one")
    assert list(tmp_path.iterdir()) == []


def test_a_long_safe_envelope_is_compact_in_summary_and_whole_in_its_csv():
    from balloonjax.io import report

    rng = np.random.default_rng(3)
    ramps, speeds = np.arange(30.0), np.array([2.0, 4.0, 6.0, 8.0])
    cls = np.where(rng.uniform(size=(30, 4)) < 0.2, risk.UNSAFE, risk.SAFE).astype(np.int8)
    judged = xr.Dataset({"risk_class": (("ramp_s", "speed_m_s"), cls)}, coords={"ramp_s": ramps, "speed_m_s": speeds})
    table = pd.read_csv(_io.StringIO(report.envelope_csv(judged)))
    assert list(table.columns) == ["ramp_s", "largest_safe_speed_m_s"] and len(table) == 30
    for _, row in table.iterrows():  # by hand: the speeds before the first unsafe one
        c = cls[int(row["ramp_s"])]
        n_safe = int(np.argmin(c == risk.SAFE)) if (c != risk.SAFE).any() else 4
        assert (np.isnan(row["largest_safe_speed_m_s"]) and n_safe == 0) or row["largest_safe_speed_m_s"] == speeds[
            n_safe - 1
        ]
    lines = report.sweep._envelope_lines(judged, "")
    body = [ln for ln in lines if ln.startswith("| ") and not ln.startswith("| ramp_s")]
    assert len(body) == report.ENVELOPE_ROWS and any("safe_envelope.csv" in ln for ln in lines)
    shown = [-np.inf if ln.split("|")[2].strip() == "none" else float(ln.split("|")[2]) for ln in body]
    worst = np.sort(np.nan_to_num(table["largest_safe_speed_m_s"].to_numpy(), nan=-np.inf))[: report.ENVELOPE_ROWS]
    np.testing.assert_array_equal(np.sort(shown), worst)  # the tightest rows, "none" first


def test_condition_table_has_a_row_per_cell_and_classes_by_name():
    cls = np.array([[0, 2, 1], [3, 0, 0]], dtype=np.int8)
    st = xr.Dataset(
        {
            "risk_class": (("speed_m_s", "ramp_s"), cls, risk.flags(risk.CLASSES)),
            "peak_p90": (("ramp_s", "speed_m_s"), np.arange(6.0).reshape(3, 2)),  # stored in the other order
            "per_seed": (("speed_m_s",), [1.0, 2.0]),  # not on the grid: not in the table
        },
        coords={"speed_m_s": [4.0, 8.0], "ramp_s": [1.0, 5.0, 10.0]},
    )
    table = pd.read_csv(_io.StringIO(results.condition_table_csv(st)))
    assert list(table.columns) == ["speed_m_s", "ramp_s", "risk_class", "peak_p90"] and len(table) == 6
    for _, row in table.iterrows():
        i, j = [4.0, 8.0].index(row["speed_m_s"]), [1.0, 5.0, 10.0].index(row["ramp_s"])
        assert row["risk_class"] == risk.CLASSES[cls[i, j]]
        assert row["peak_p90"] == st["peak_p90"].values[j, i]


def test_a_printed_utilisation_agrees_with_its_class():
    from balloonjax.io import report

    th = (0.8, 1.0)
    assert report.utilisation_text(0.7996, th) == "0.7996"  # 0.80 would read as caution
    assert report.utilisation_text(0.99999, th) == "0.99999"
    assert report.utilisation_text(1.0, th) == "1.00" and report.utilisation_text(0.5, th) == "0.50"
    rng = np.random.default_rng(5)
    for u in np.concatenate([rng.uniform(0, 2, 200), 0.8 + rng.normal(0, 1e-5, 50), 1 + rng.normal(0, 1e-6, 50)]):
        text = report.utilisation_text(u, th)
        assert all((float(text) >= t) == (u >= t) for t in th), (u, text)
