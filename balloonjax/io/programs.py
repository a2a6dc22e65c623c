"""Compiled-program cache: a sweep's runner exported once (``jax.export``: the traced, lowered
program as serialized StableHLO) into the user's cache directory, so that a later run of the same
sweep skips tracing; JAX's persistent compilation cache then supplies the machine code.

A program is found by a key of everything it depends on: the sweep's config hash, the batch shape
and devices, the JAX version and a hash of this package's source, so an edited model never runs
a stale program. A damaged or unreadable entry is ignored (the program is traced again).
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

import jax
from jax import export

from balloonjax.io.files import atomic_write_bytes

PACKAGE = Path(__file__).resolve().parents[1]


@functools.cache
def source_hash() -> str:
    """SHA-256 over this package's Python sources (names and contents)."""
    h = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        h.update(str(path.relative_to(PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class ProgramCache:
    """Exported programs in ``directory`` (``key``, ``load``, ``save``)."""

    def __init__(self, directory: Path):
        self.dir = Path(directory)

    def key(self, *parts) -> str:
        payload = json.dumps([source_hash(), jax.__version__, *parts], default=str)
        return hashlib.sha256(payload.encode()).hexdigest()[:32]

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.jaxexport"

    def load(self, key: str) -> export.Exported | None:
        try:
            return export.deserialize(bytearray(self.path(key).read_bytes()))
        except Exception:  # missing, truncated or from another JAX: trace again
            return None

    def save(self, key: str, program: export.Exported) -> None:
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(self.path(key), bytes(program.serialize()))
        except OSError:  # a read-only or full cache only costs the next run its tracing
            pass
