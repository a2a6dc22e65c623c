"""Is this tree slower than an earlier commit? The one-core engine benchmark of both, alternated.

    python benchmarks/against_commit.py REV [--pairs 3]

Checks REV out into a temporary git worktree and runs run.py's balloonjax engine (full system, N = 20,
batch 256, 400 RK4 steps, one core) from it and from this tree in alternating child processes
(A B A B ...), each the best of 5 runs after a warm-up, so that load drift on a shared machine hits
both alike. Prints both timings and their ratio; nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1] + "/benchmarks")
import run as bench
bench._one_core()
import jax
jax.config.update("jax_num_cpu_devices", 1)
compiled, speeds, *_ = bench._build("balloonjax", 256, bench.N_SEG, bench.STEPS)
out = compiled(speeds).block_until_ready()
best = float("inf")
for _ in range(5):
    t0 = time.perf_counter()
    out = compiled(speeds).block_until_ready()
    best = min(best, time.perf_counter() - t0)
print(json.dumps({"us": best / (256 * bench.STEPS) * 1e6, "tension": [float(x) for x in out]}))
"""


def _run(tree: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    r = subprocess.run([sys.executable, "-c", CHILD, str(tree)], capture_output=True, text=True, env=env, cwd=tree)
    if r.returncode != 0:
        raise SystemExit(f"{tree}: the benchmark child failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev")
    ap.add_argument("--pairs", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(old), args.rev], check=True)
        try:
            best = {"old": float("inf"), "new": float("inf")}
            for i in range(args.pairs):
                for name, tree in (("old", old), ("new", ROOT)) if i % 2 == 0 else (("new", ROOT), ("old", old)):
                    res = _run(tree)
                    best[name] = min(best[name], res["us"])
                    print(f"  {name}: {res['us']:.3f} us per scenario-step", flush=True)
                    if name == "new":
                        tension_new = res["tension"]
                    else:
                        tension_old = res["tension"]
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=True)
    diff = max(abs(a - b) / abs(b) for a, b in zip(tension_new, tension_old, strict=True))
    print(
        f"{args.rev}: {best['old']:.3f}, this tree: {best['new']:.3f} us per scenario-step "
        f"(this / {args.rev} = {best['new'] / best['old']:.3f}); final tensions agree to {diff:.1e}"
    )


if __name__ == "__main__":
    main()
