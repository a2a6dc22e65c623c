"""Resumable chunk store: ``OUT/chunks/chunk_XXXXX.npz`` + ``manifest.json``, written atomically.

The manifest names the sweep (its config hash), the chunk size and the grid size; a chunk file exists
only once complete (temporary file + rename), so a sweep that is interrupted, killed or rerun keeps
every finished chunk and computes only the rest. Changing risk thresholds, plots or the output path
does not change the hash, so those reuse the chunks.
"""

from __future__ import annotations

import io as _io
import json
import math
from pathlib import Path

import numpy as np

from balloonjax.io.files import OutputError, atomic_write_bytes, atomic_write_text, ensure_dir
from balloonjax.studies.sweep import SweepSpec


class StoreMismatch(OutputError):
    """The output directory holds chunks of another sweep (or another chunk size)."""


class ChunkStore:
    """Finished chunks of one sweep in ``out_dir/chunks`` (``done``, ``load``, ``save`` by chunk index)."""

    def __init__(self, out_dir: Path, spec: SweepSpec, size: int, overwrite: bool = False):
        self.dir = ensure_dir(Path(out_dir) / "chunks")
        self.size = size
        self.n_chunks = math.ceil(spec.n_scenarios / size)
        manifest = {
            "config_hash": spec.config_hash(),
            "chunk_size": size,
            "n_scenarios": spec.n_scenarios,
            "n_chunks": self.n_chunks,
        }
        path = self.dir / "manifest.json"
        if path.exists():
            old = json.loads(path.read_text())
            if old != manifest:
                if not overwrite:
                    what = (
                        "a different config"
                        if old.get("config_hash") != manifest["config_hash"]
                        else "a different chunk size"
                    )
                    raise StoreMismatch(
                        f"{out_dir}: holds results of {what} (hash {old.get('config_hash')}, "
                        f"chunk size {old.get('chunk_size')}); use --overwrite or another --out"
                    )
                for f in self.dir.glob("chunk_*.npz"):
                    f.unlink()
        atomic_write_text(path, json.dumps(manifest, indent=2) + "\n")

    def path(self, i: int) -> Path:
        return self.dir / f"chunk_{i:05d}.npz"

    def done(self, i: int) -> bool:
        return self.path(i).exists()

    def save(self, i: int, arrays: dict[str, np.ndarray]) -> None:
        buf = _io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(self.path(i), buf.getvalue())

    def load(self, i: int) -> dict[str, np.ndarray]:
        with np.load(self.path(i)) as z:
            return {k: z[k] for k in z.files}
