"""Resumable chunk store: ``OUT/chunks/chunk_XXXXX.npz`` + ``manifest.json``, written atomically.

The manifest names the sweep (its config hash), the chunk size and the grid size, and holds the
SHA-256 of every finished chunk; a chunk file exists only once complete (temporary file + rename),
and it counts as finished only while its checksum matches, so a sweep that is interrupted, killed
or rerun keeps every finished chunk and computes only the rest, and a chunk damaged on disk (a
truncated copy, a full disk) is recomputed with a warning. Changing risk thresholds, plots or the
output path does not change the hash, so those reuse the chunks. ``OUT/chunks/lock`` (the owner's
host and PID) keeps a second sweep out of a directory in use; a lock whose process is gone is taken
over.
"""

from __future__ import annotations

import hashlib
import io as _io
import json
import math
import os
import socket
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from balloonjax.io.files import OutputError, atomic_write_bytes, atomic_write_text, ensure_dir
from balloonjax.studies.sweep import SweepSpec

_IDENTITY = ("config_hash", "chunk_size", "n_scenarios", "n_chunks")  # manifest keys naming the sweep


def _warn(message: str) -> None:
    print(f"balloonjax: warning: {message}", file=sys.stderr)


class StoreLocked(OutputError):
    """Another live sweep is writing into this output directory."""


class StoreMismatch(OutputError):
    """The output directory holds chunks of another sweep (or another chunk size)."""


class ChunkStore:
    """Finished chunks of one sweep in ``out_dir/chunks`` (``done``, ``load``, ``save`` by chunk index).

    Holds the directory's lock from construction to :meth:`close` (also a context manager).
    ``warn`` reports a damaged chunk that will be recomputed (default: one line on stderr)."""

    def __init__(
        self, out_dir: Path, spec: SweepSpec, size: int, overwrite: bool = False, warn: Callable[[str], None] = _warn
    ):
        self.dir = ensure_dir(Path(out_dir) / "chunks")
        self.size = size
        self.n_chunks = math.ceil(spec.n_scenarios / size)
        self.warn = warn
        self._lock = self.dir / "lock"
        self._acquire(out_dir)
        identity = {
            "config_hash": spec.config_hash(),
            "chunk_size": size,
            "n_scenarios": spec.n_scenarios,
            "n_chunks": self.n_chunks,
        }
        self._manifest = self.dir / "manifest.json"
        old = json.loads(self._manifest.read_text()) if self._manifest.exists() else None
        self.sums: dict[str, str] = {}
        if old is not None and {k: old.get(k) for k in _IDENTITY} != identity:
            if not overwrite:
                self.close()
                what = (
                    "a different config"
                    if old.get("config_hash") != identity["config_hash"]
                    else "a different chunk size"
                )
                raise StoreMismatch(
                    f"{out_dir}: holds results of {what} (hash {old.get('config_hash')}, "
                    f"chunk size {old.get('chunk_size')}); use --overwrite or another --out"
                )
            for f in self.dir.glob("chunk_*.npz"):
                f.unlink()
        elif old is not None:
            self.sums = dict(old.get("chunks", {}))
        self._identity = identity
        self._write_manifest()
        self._verified: dict[int, bytes] = {}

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

    def __enter__(self) -> ChunkStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- chunks -------------------------------------------------------------------------------
    def _write_manifest(self) -> None:
        manifest = {**self._identity, "chunks": dict(sorted(self.sums.items()))}
        atomic_write_text(self._manifest, json.dumps(manifest, indent=2) + "\n")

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
