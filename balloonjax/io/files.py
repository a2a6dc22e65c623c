"""Files: atomic writes (temporary file, fsync, rename) and writable output directories."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from balloonjax.errors import OutputError


def ensure_dir(path: Path) -> Path:
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write_probe"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise OutputError(f"output directory {str(path)!r} is not writable: {e.strerror or e}") from None
    return path


def _megabytes(n_bytes: float) -> str:
    return f"{n_bytes / 2**20:.3g} MB"


def write_failure(path: Path, error: OSError, size_bytes: int | None = None) -> str:
    """One line for a write that failed: the file, the reason, and for a full disk the space it needs
    (``size_bytes``, where known) against the space left on its filesystem."""
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        try:
            free = _megabytes(shutil.disk_usage(path.parent).free)
        except OSError:
            free = "unknown"
        need = f"needs ~{_megabytes(size_bytes)}" if size_bytes is not None else "needs more space"
        return f"cannot write {str(path)!r}: no space left on its filesystem ({need}, {free} free)"
    return f"cannot write {str(path)!r}: {error.strerror or error}"


@contextlib.contextmanager
def atomic_path(path: Path, size_bytes: int | None = None) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, so writers that read it pick the format) renamed
    over ``path`` when the block succeeds. On any failure the temporary file is removed and ``path`` is
    left as it was; an OSError (a full disk, a permission) becomes one OutputError naming the file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        ours = getattr(e, "filename", None) in (None, str(tmp), tmp)  # not a file read while writing
        if isinstance(e, OSError) and not isinstance(e, OutputError) and ours:
            raise OutputError(write_failure(path, e, size_bytes)) from None
        raise


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write to a temporary file in the same directory, fsync, then rename over ``path``."""
    with atomic_path(path, len(data)) as tmp, open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    return Path(path)


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))
