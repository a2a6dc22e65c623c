"""First vs second run of the README's quick sweep, with a fresh persistent compilation cache.

    python benchmarks/first_run.py [--pairs 2]

Each pair runs ``balloonjax sweep sweeps/quick.toml`` twice in child processes sharing one new cache
directory (BALLOONJAX_CACHE_DIR), each into its own output directory, and reads the wall time and
the "compiled in" line of each. The first run compiles; the second finds the compiled programs.
Writes benchmarks/FIRST_RUN.md; nothing is asserted (the goal is second >= 3x faster).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(cache: Path, out: Path) -> tuple[float, float]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["BALLOONJAX_CACHE_DIR"] = str(cache)
    argv = [sys.executable, "-m", "balloonjax.cli", "sweep", "sweeps/quick.toml", "--out", str(out), "--no-progress"]
    t0 = time.perf_counter()
    r = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    compiled = float(re.search(r"compiled in (\d+(?:\.\d+)?) s", r.stdout).group(1))
    return wall, compiled


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=2)
    args = ap.parse_args()
    rows = []
    for k in range(args.pairs):
        with tempfile.TemporaryDirectory(prefix="bj-first-run-") as tmp:
            cache = Path(tmp) / "cache"
            first = _run(cache, Path(tmp) / "a")
            second = _run(cache, Path(tmp) / "b")
        rows.append((first, second))
        print(f"pair {k}: first {first[0]:.1f} s (compile {first[1]:g} s), ", end="")
        print(f"second {second[0]:.1f} s (compile {second[1]:g} s)")
    best_first = min(r[0][0] for r in rows)
    best_second = min(r[1][0] for r in rows)
    lines = [
        "# First vs second run of the quick sweep",
        "",
        "`python benchmarks/first_run.py`: " + " ".join(__doc__.split("\n\n")[2].split()),
        "",
        "| pair | first run wall [s] | first: compile phase [s] | second run wall [s] | second: compile phase [s] |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {k} | {a[0]:.1f} | {a[1]:g} | {b[0]:.1f} | {b[1]:g} |" for k, (a, b) in enumerate(rows)]
    lines += [
        "",
        f"Best of each: first {best_first:.1f} s, second {best_second:.1f} s: {best_first / best_second:.2f}x.",
        "",
    ]
    (ROOT / "benchmarks" / "FIRST_RUN.md").write_text("\n".join(lines))
    print(f"first / second = {best_first / best_second:.2f}x -> benchmarks/FIRST_RUN.md")


if __name__ == "__main__":
    main()
