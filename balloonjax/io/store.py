"""Resumable chunk store: ``OUT/chunks/chunk_XXXXX.npz`` + ``manifest.json``, written atomically.

The manifest names the sweep (its config hash), the chunk size and the grid size, and holds the
SHA-256 of every finished chunk; a chunk file exists only once complete (temporary file + rename),
and it counts as finished only while its checksum matches, so a sweep that is interrupted, killed
or rerun keeps every finished chunk and computes only the rest, and a chunk damaged on disk (a
truncated copy, a full disk) is recomputed with a warning. Changing risk thresholds, plots or the
output path does not change the hash, so those reuse the chunks. ``OUT/chunks/lock`` (the owner's
host and PID) keeps a second sweep out of a directory in use; a lock whose process is gone is taken
over.

:class:`ZarrStore` keeps the same promises for sweeps whose chunks run on many processes (Dask
workers, ``io.cluster``): one Zarr v3 store ``OUT/results.zarr`` that each worker writes its chunk's
rows into, and a completion record per chunk in ``OUT/chunks/done/``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io as _io
import json
import math
import os
import shutil
import socket
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from balloonjax.io.files import OutputError, atomic_write_bytes, atomic_write_text, ensure_dir
from balloonjax.studies import labels
from balloonjax.studies.sweep import METRICS, SweepSpec, flat_shapes, grid, history_description

# the store's record of its last judgement: what judged it, its variables, the judged Dataset's attributes
_VERDICT_KEY, _VERDICT_NAMES, _VERDICT_ATTRS = "verdict_key", "verdict_variables", "verdict_attrs"
_IDENTITY = ("format", "config_hash", "chunk_size", "n_scenarios", "n_chunks")  # manifest keys naming the sweep


def _warn(message: str) -> None:
    print(f"balloonjax: warning: {message}", file=sys.stderr)


class StoreLocked(OutputError):
    """Another live sweep is writing into this output directory."""


class StoreMismatch(OutputError):
    """The output directory holds chunks of another sweep (or another chunk size)."""


class _Store:
    """What both stores share: the directory's lock, the manifest naming the sweep, and the refusal
    to mix results of another sweep, chunk size or store format (``overwrite`` clears them)."""

    FORMAT = ""  # the manifest's "format"; manifests written before the Zarr store existed are "npz"

    def __init__(self, out_dir: Path, spec: SweepSpec, size: int, overwrite: bool, warn: Callable[[str], None]):
        self.out_dir = Path(out_dir)
        self.dir = ensure_dir(self.out_dir / "chunks")
        self.size = size
        self.n_chunks = math.ceil(spec.n_scenarios / size)
        self.warn = warn
        self._lock = self.dir / "lock"
        self._acquire(out_dir)
        try:
            self._start(spec, overwrite)
        except BaseException:
            self.close()
            raise

    def _start(self, spec: SweepSpec, overwrite: bool) -> None:
        out_dir = self.out_dir
        identity = {
            "format": self.FORMAT,
            "config_hash": spec.config_hash(),
            "chunk_size": self.size,
            "n_scenarios": spec.n_scenarios,
            "n_chunks": self.n_chunks,
        }
        self._manifest = self.dir / "manifest.json"
        old = json.loads(self._manifest.read_text()) if self._manifest.exists() else None
        if old is not None:
            old.setdefault("format", "npz")
        self.sums: dict[str, str] = {}
        fresh = old is None
        if old is not None and {k: old.get(k) for k in _IDENTITY} != identity:
            if not overwrite:
                self.close()
                if old["format"] != identity["format"]:
                    what = f"a sweep stored as {old['format']} (this one: {self.FORMAT})"
                elif old.get("config_hash") != identity["config_hash"]:
                    what = "a different config"
                else:
                    what = "a different chunk size"
                raise StoreMismatch(
                    f"{out_dir}: holds results of {what} (hash {old.get('config_hash')}, "
                    f"chunk size {old.get('chunk_size')}); use --overwrite or another --out"
                )
            self._clear()
            fresh = True
        elif old is not None:
            self.sums = dict(old.get("chunks", {}))
        self._identity = identity
        self._open(spec, fresh)
        self._write_manifest()

    def _clear(self) -> None:
        """Remove the chunks of another sweep."""
        for f in self.dir.glob("chunk_*.npz"):
            f.unlink()

    def _open(self, spec: SweepSpec, fresh: bool) -> None:
        """Prepare the store's payload (``fresh``: nothing of this sweep is stored yet)."""

    # -- lock ---------------------------------------------------------------------------------
    def _acquire(self, out_dir: Path) -> None:
        me = {"host": socket.gethostname(), "pid": os.getpid()}
        for _ in range(2):
            try:
                fd = os.open(self._lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                try:
                    owner = json.loads(self._lock.read_text())
                except (OSError, ValueError):
                    owner = {}
                if owner.get("host") == me["host"] and not _alive(owner.get("pid")):
                    _warn(f"{out_dir}: taking over the lock of process {owner.get('pid')}, which is gone")
                    self._lock.unlink(missing_ok=True)
                    continue
                raise StoreLocked(
                    f"{out_dir}: in use by another sweep (host {owner.get('host', '?')}, pid {owner.get('pid', '?')}); "
                    f"wait for it to finish or use another --out (a stale lock is {self._lock})"
                ) from None
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            self._owned = True
            return
        raise StoreLocked(f"{out_dir}: could not take the lock {self._lock}")

    def close(self) -> None:
        """Release the directory's lock (idempotent)."""
        if getattr(self, "_owned", False):
            self._lock.unlink(missing_ok=True)
            self._owned = False

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _write_manifest(self) -> None:
        manifest = {**self._identity, "chunks": dict(sorted(self.sums.items()))}
        atomic_write_text(self._manifest, json.dumps(manifest, indent=2) + "\n")


class ChunkStore(_Store):
    """Finished chunks of one sweep in ``out_dir/chunks`` (``done``, ``load``, ``save`` by chunk index).

    Holds the directory's lock from construction to :meth:`close` (also a context manager).
    ``warn`` reports a damaged chunk that will be recomputed (default: one line on stderr)."""

    FORMAT = "npz"

    def __init__(
        self, out_dir: Path, spec: SweepSpec, size: int, overwrite: bool = False, warn: Callable[[str], None] = _warn
    ):
        super().__init__(out_dir, spec, size, overwrite, warn)
        self._verified: dict[int, bytes] = {}

    def path(self, i: int) -> Path:
        return self.dir / f"chunk_{i:05d}.npz"

    def done(self, i: int) -> bool:
        """True when chunk ``i`` is on disk and its checksum matches the manifest's."""
        key = f"{i:05d}"
        if not self.path(i).exists():
            return False
        data = self.path(i).read_bytes()
        if self.sums.get(key) == hashlib.sha256(data).hexdigest():
            self._verified[i] = data
            return True
        why = (
            "its checksum does not match" if key in self.sums else "it has no checksum (written by an interrupted save)"
        )
        self.warn(f"chunk {i} in {self.dir} is damaged ({why}): recomputing it")
        return False

    def save(self, i: int, arrays: dict[str, np.ndarray]) -> None:
        buf = _io.BytesIO()
        np.savez(buf, **arrays)
        data = buf.getvalue()
        # the checksum first, then the chunk: a process killed between the two leaves a checksum
        # without its file (the chunk is simply computed again), never a finished chunk without one
        self.sums[f"{i:05d}"] = hashlib.sha256(data).hexdigest()
        self._write_manifest()
        atomic_write_bytes(self.path(i), data)

    def load(self, i: int) -> dict[str, np.ndarray]:
        data = self._verified.pop(i, None)
        with np.load(_io.BytesIO(data) if data is not None else self.path(i)) as z:
            return {k: z[k] for k in z.files}


EXTRA_HINT = "pip install -e '.[distributed]'"  # the extra that brings Dask and Zarr


def _zarr_name(key: str) -> str:
    """Store variable of a chunk array: a metric by its name, ``history_<field>``, ``final_node_xy_m``."""
    if key == "nodes":
        return "final_node_xy_m"
    if key.startswith("f_"):
        return f"fatigue_{key[2:]}"
    return key[2:] if key.startswith("m_") else f"history_{key[2:]}"


def _plain(value):
    """A NumPy attribute value as JSON."""
    return value.tolist() if isinstance(value, np.ndarray | np.generic) else str(value)


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k], dtype=np.float64).tobytes())
    return h.hexdigest()


@dataclasses.dataclass(frozen=True)
class ZarrChunks:
    """The worker's side of a :class:`ZarrStore` (small and picklable): writes a chunk's rows into the
    store's arrays, then its completion record ``done/chunk_XXXXX.json`` (atomically, with the SHA-256
    of what it wrote). A chunk counts as finished only with that record, so a worker killed while
    writing leaves a chunk that is simply computed again; one rerun after its record skips it."""

    path: str  # the Zarr v3 store (a directory)
    done_dir: str
    size: int  # scenarios per chunk: chunk i holds rows [i * size, (i + 1) * size)
    keys: tuple[str, ...]  # the chunk arrays (sweep.flat_shapes)
    config_hash: str  # the sweep: a record or a store of another one (a stale task after --overwrite) is not it

    def record_path(self, i: int) -> Path:
        return Path(self.done_dir) / f"chunk_{i:05d}.json"

    def record(self, i: int) -> dict | None:
        """Chunk ``i``'s completion record, or None when it is not finished."""
        try:
            rec = json.loads(self.record_path(i).read_text())
        except (OSError, ValueError):
            return None
        if not (isinstance(rec, dict) and isinstance(rec.get("sha256"), str)):
            return None
        return rec if (rec.get("config_hash"), rec.get("chunk_size")) == (self.config_hash, self.size) else None

    def write(self, i: int, arrays: dict[str, np.ndarray]) -> dict | None:
        """Write chunk ``i`` and its record; None (nothing written) when the store now holds another sweep."""
        import zarr

        group = zarr.open_group(self.path, mode="r+")
        if group.attrs.get("config_hash") != self.config_hash:
            return None
        lo = i * self.size
        hi = lo + len(next(iter(arrays.values())))
        for k in self.keys:
            group[_zarr_name(k)][lo:hi] = arrays[k]
        rec = {
            "sha256": _digest(arrays),
            "config_hash": self.config_hash,
            "chunk_size": self.size,
            "rows": [lo, hi],
            "host": socket.gethostname(),
            "pid": os.getpid(),
        }
        atomic_write_text(self.record_path(i), json.dumps(rec) + "\n")
        return rec

    def read(self, i: int, n_scenarios: int) -> dict[str, np.ndarray]:
        import zarr

        group = zarr.open_group(self.path, mode="r")
        lo, hi = i * self.size, min((i + 1) * self.size, n_scenarios)
        return {k: np.asarray(group[_zarr_name(k)][lo:hi]) for k in self.keys}


class ZarrStore(_Store):
    """Finished chunks of one sweep in one Zarr v3 store, ``out_dir/results.zarr``: one array per
    metric, history and the final cable shape, over a ``scenario`` dimension (grid rows in C order,
    axis values as coordinates) cut into Zarr chunks of the sweep's chunk size, so each sweep chunk
    is written by whichever process computed it (:class:`ZarrChunks`) and never overlaps another.
    ``xarray.open_zarr(out_dir / "results.zarr")`` reads it lazily at any time; unfinished rows read
    as NaN. Same lock, manifest and interface (``done``, ``load``, ``save``) as :class:`ChunkStore`;
    needs the ``distributed`` extra (zarr, dask)."""

    FORMAT = "zarr"

    def __init__(
        self, out_dir: Path, spec: SweepSpec, size: int, overwrite: bool = False, warn: Callable[[str], None] = _warn
    ):
        try:
            import dask.array  # noqa: F401  (the template's lazy arrays)
            import zarr  # noqa: F401
        except ImportError as e:
            raise OutputError(f"the Zarr result store needs zarr and dask ({e}); install them: {EXTRA_HINT}") from None
        self.n_scenarios = spec.n_scenarios
        self.path = Path(out_dir) / "results.zarr"
        super().__init__(out_dir, spec, size, overwrite, warn)

    @property
    def chunks(self) -> ZarrChunks:
        return self._chunks

    def _clear(self) -> None:
        super()._clear()
        shutil.rmtree(self.path, ignore_errors=True)
        shutil.rmtree(self.dir / "done", ignore_errors=True)

    def _open(self, spec: SweepSpec, fresh: bool) -> None:
        self._chunks = ZarrChunks(
            str(self.path), str(self.dir / "done"), self.size, tuple(flat_shapes(spec)), spec.config_hash()
        )
        if fresh or not (self.path / "zarr.json").exists():
            shutil.rmtree(self.dir / "done", ignore_errors=True)
            _create_zarr(self.path, spec, self.size)
        ensure_dir(self.dir / "done")
        self.sums = {}
        for i in range(self.n_chunks):
            rec = self._chunks.record(i)
            if rec is not None:
                self.sums[f"{i:05d}"] = rec["sha256"]

    def done(self, i: int) -> bool:
        """True when chunk ``i`` has its completion record (written after its rows) and its rows match
        the record's checksum; a damaged chunk (rows rewritten or cut after the record) is recomputed
        with a warning."""
        rec = self._chunks.record(i)
        if rec is None:
            return False
        if _digest(self._chunks.read(i, self.n_scenarios)) != rec["sha256"]:
            self.warn(f"chunk {i} in {self.path} is damaged (its checksum does not match): recomputing it")
            self._chunks.record_path(i).unlink(missing_ok=True)
            self.sums.pop(f"{i:05d}", None)
            return False
        if self.sums.get(f"{i:05d}") != rec["sha256"]:
            self.note(i, rec)
        return True

    def note(self, i: int, rec: dict) -> None:
        """Enter a finished chunk's record in the manifest (the client is its only writer)."""
        self.sums[f"{i:05d}"] = rec["sha256"]
        self._write_manifest()

    def save(self, i: int, arrays: dict[str, np.ndarray]) -> None:
        rec = self._chunks.write(i, arrays)
        if rec is None:
            raise OutputError(f"{self.path}: now holds another sweep (replaced while this one ran)")
        self.note(i, rec)

    def load(self, i: int) -> dict[str, np.ndarray]:
        """Chunk ``i``'s arrays (checked by :meth:`done`)."""
        return self._chunks.read(i, self.n_scenarios)

    def save_verdicts(self, ds, key: str) -> None:
        """The judged Dataset's variables the chunks do not hold (risk class, margins, driving limit,
        mechanism, damping, the final shape by axis), one row per scenario, and its attributes: the store
        then holds every variable of results.nc. Written again at each judgement, since the thresholds
        are not in the config hash; ``key`` names what judged them (the file and its settings), and the
        previous judgement's variables that this one lacks are removed. The store's own attributes stay."""
        import xarray as xr
        import zarr

        raw = {_zarr_name(k) for k in self._chunks.keys}
        dims = [d for d in ds["risk_class"].dims]
        data = {}
        for name, v in ds.data_vars.items():
            if name in raw or "time_s" in v.dims:
                continue
            v = v.broadcast_like(ds["risk_class"]).transpose(*dims, ...)
            rest = v.dims[len(dims) :]
            values = np.asarray(v.values).reshape(self.n_scenarios, *v.shape[len(dims) :])
            data[name] = xr.Variable(("scenario", *rest), values, dict(v.attrs))
        group = zarr.open_group(self.path, mode="r+")
        kept = dict(group.attrs)  # (to_zarr's append replaces a group's attributes with the Dataset's)
        for name in json.loads(kept.get(_VERDICT_NAMES, "[]")):
            if name not in data and name in group:
                del group[name]
        kept.update({_VERDICT_KEY: key, _VERDICT_NAMES: json.dumps(sorted(data))})
        kept[_VERDICT_ATTRS] = json.dumps(ds.attrs, default=_plain)
        xr.Dataset(data, attrs=kept).to_zarr(self.path, mode="a", zarr_format=3, consolidated=False)

    def verdicts(self, key: str) -> dict[str, object] | None:
        """What :meth:`save_verdicts` wrote, when the same ``key`` judged it:
        ``{"variables": {name: (dims, values, attrs)}, "attrs": dict}``; else None (judge again)."""
        stored = open_zarr(self.path)
        if stored.attrs.get(_VERDICT_KEY) != key:
            return None
        out = {}
        for name in json.loads(stored.attrs[_VERDICT_NAMES]):
            v = stored[name]
            values, attrs = np.asarray(v.values), dict(v.attrs)
            if "flag_values" in attrs:  # (JSON in the store: typed as the variable again, CF)
                attrs["flag_values"] = np.asarray(attrs["flag_values"], dtype=values.dtype)
            out[name] = (v.dims, values, attrs)
        return {"variables": out, "attrs": json.loads(stored.attrs[_VERDICT_ATTRS])}

    def flat(self) -> dict[str, object]:
        """Every chunk array over all scenarios: metrics and cable shapes in memory (one read per Zarr
        chunk), histories as lazy dask arrays (read chunk by chunk when used)."""
        import dask.array as da
        import zarr

        group = zarr.open_group(self.path, mode="r")
        out: dict[str, object] = {}
        for k in self._chunks.keys:
            arr = group[_zarr_name(k)]
            out[k] = da.from_zarr(arr) if k.startswith("h_") else np.asarray(arr[...])
        return out


def stored_chunk_size(out_dir: Path, spec: SweepSpec) -> int | None:
    """The chunk size of this sweep's store in ``out_dir`` (a resume keeps it whatever the workers now are),
    or None when there is none."""
    try:
        m = json.loads((Path(out_dir) / "chunks" / "manifest.json").read_text())
    except (OSError, ValueError):
        return None
    same = m.get("config_hash") == spec.config_hash() and m.get("n_scenarios") == spec.n_scenarios
    return m.get("chunk_size") if same and isinstance(m.get("chunk_size"), int) else None


def open_zarr(path: Path):
    """The store at ``path`` as a lazy (dask-backed) xarray Dataset."""
    import xarray as xr

    return xr.open_zarr(path, consolidated=False)


def _create_zarr(path: Path, spec: SweepSpec, size: int) -> None:
    """The store's arrays (NaN until written, Zarr chunks of ``size`` scenarios) and coordinates."""
    import dask.array as da
    import xarray as xr

    n = spec.n_scenarios
    extra = {"h": ("time_s",), "nodes": ("node", "xy")}
    data = {}
    for k, shape in flat_shapes(spec).items():
        kind = "nodes" if k == "nodes" else k[0]
        dims = ("scenario", *extra.get(kind, ()))
        if kind == "m":
            desc = METRICS[k[2:]]
        elif kind == "h":
            desc = history_description(k[2:])
        elif kind == "f":  # a chunk's rainflow counts (sweep.chunk_fatigue)
            dims = ("scenario", *(f"fatigue_{a}_bin" for a in ("range", "mean")[: len(shape)]))
            desc = f"rainflow {k[2:]} per period, counted where the chunk ran"
        else:
            desc = "final cable node positions (x upwind-positive from the winch, y up): winch .. knot"
        name = _zarr_name(k)
        values = da.full((n, *shape), np.nan, chunks=(size, *shape))
        unit_of = "count" if kind == "f" else (k[2:] if kind != "nodes" else name)  # counts are unitless
        data[name] = labels.variable(dims, values, unit_of, desc)
    rows = grid(spec)
    coords = {"scenario": ("scenario", np.arange(n), {"description": "grid row, C order over the axes"})}
    for j, a in enumerate(spec.axes):
        dim, _, attrs = labels.axis_coord(a.path, a.values)
        coords[dim] = ("scenario", rows[:, j], attrs)
    coords["time_s"] = labels.coord("time_s", spec.sim.times_s())
    coords["node"] = ("node", np.arange(spec.params.cable.n_segments + 1), {"description": "0 winch .. n knot"})
    attrs = {"title": "balloonjax sweep store", "config_hash": spec.config_hash(), "system": spec.system}
    attrs["grid_shape"] = json.dumps(list(spec.shape))
    attrs["grid_dims"] = json.dumps(list(spec.dims))
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    ds.to_zarr(path, mode="w", compute=False, zarr_format=3, consolidated=False)


def _alive(pid) -> bool:
    """Whether process ``pid`` (on this host) still runs."""
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True
