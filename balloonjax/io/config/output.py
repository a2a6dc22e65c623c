"""[output] and [run]: where results go, which scenarios the history plot shows, how chunks are sized."""

from __future__ import annotations

from pathlib import Path

from balloonjax.io.config.fields import Src, integer, number
from balloonjax.studies.sweep import Axis


def parse_output(
    src: Src, o: dict, source: str, base_dir: Path | None, axes: tuple[Axis, ...]
) -> tuple[Path, tuple[tuple[float, ...], ...]]:
    """(the output directory, the history plot's scenarios as coordinates in the order of the axes)."""
    out = o.get("dir", f"runs/{Path(source).stem}")
    if not isinstance(out, str) or not out:
        src.fail("output.dir", out, "must be a non-empty path string")
    out_dir = Path(out)
    if not out_dir.is_absolute() and base_dir is not None:
        out_dir = Path.cwd() / out_dir
    hist = o.get("history_scenarios", [])
    dims = ", ".join(a.dim for a in axes)
    if not isinstance(hist, list):
        src.fail("output.history_scenarios", hist, f"must be a list of [{dims}]")
    hs = []
    for i, h in enumerate(hist):
        if not (isinstance(h, list) and len(h) == len(axes)):
            src.fail(f"output.history_scenarios[{i}]", h, f"must be [{dims}] (one value per axis)")
        hs.append(tuple(number(src, f"output.history_scenarios[{i}][{j}]", x) for j, x in enumerate(h)))
    return out_dir, tuple(hs)


def parse_run(src: Src, rn: dict) -> tuple[int | None, float]:
    """(scenarios per chunk, None: sized by the sweep; the memory budget [MB])."""
    chunk = rn.get("chunk_size")
    chunk = None if chunk is None or chunk == 0 else integer(src, "run.chunk_size", chunk, 1)
    budget = number(src, "run.memory_budget_mb", rn.get("memory_budget_mb", 2048.0), minimum=1.0)
    return chunk, budget
