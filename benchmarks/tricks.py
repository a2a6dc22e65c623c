"""Does each compiler trick of the RHS still earn its place? One pinned process, one run.

Every trick lives behind one seam, ``balloonjax.model.kernels`` (plus the ghost-row padding
``kernels.ROW_MULTIPLE``). This script builds the sweep's engine (run.py's ``balloonjax`` engine:
full system, N = 20, batch 256, 400 RK4 steps, ``devices.blocked_vmap``) once with every trick on and
once with each trick replaced by plain JAX, compiles them all in one process pinned to one core, and
times them in alternation (best of ``--rounds``), so a change of the machine's load hits every
variant alike. Each ``materialize`` call site is switched off on its own (sites are named by the
function and line that calls it). It writes ``TRICKS.md`` here.

    python benchmarks/tricks.py [--rounds 7] [--out benchmarks/TRICKS.md]
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import run as bench  # noqa: E402  (the benchmark problem, one definition)

B = bench.BATCH["full"]
ALL = "all tricks on (as shipped)"
N10 = "N = 10: all tricks on (as shipped)"


def _site(frame) -> str:
    return f"{Path(frame.f_code.co_filename).stem}.{frame.f_code.co_name}:{frame.f_lineno}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--out", type=Path, default=HERE / "TRICKS.md")
    args = ap.parse_args()
    bench._one_core()
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_num_cpu_devices", 1)
    from balloonjax.model import kernels

    original = {name: getattr(kernels, name) for name in ("materialize", "sincos", "atan2", "matvec3")}
    row_multiple = kernels.ROW_MULTIPLE

    def materialize_except(off: set[str]):
        def m(*xs):
            if "*" in off or _site(sys._getframe(1)) in off:
                return xs[0] if len(xs) == 1 else xs
            return original["materialize"](*xs)

        return m

    sites: list[str] = []

    def record(*xs):
        site = _site(sys._getframe(1))
        if site not in sites:
            sites.append(site)
        return original["materialize"](*xs)

    plain = {
        "sincos": lambda t: (jnp.sin(t), jnp.cos(t)),
        "atan2": jnp.arctan2,
        "matvec3": lambda a, x0, x1, x2: tuple(a @ jnp.stack([x0, x1, x2])),
    }

    def build(label, materialize=None, swap=(), rows=row_multiple, n_seg=bench.N_SEG):
        kernels.materialize = materialize or original["materialize"]
        for name in ("sincos", "atan2", "matvec3"):
            setattr(kernels, name, plain[name] if name in swap else original[name])
        kernels.ROW_MULTIPLE = rows
        try:
            t0 = time.perf_counter()
            compiled, speeds, *_ = bench._build("balloonjax", B, n_seg, bench.STEPS)
            print(f"  built {label} ({time.perf_counter() - t0:.1f} s)", flush=True)
            return compiled, speeds
        finally:
            kernels.materialize = original["materialize"]
            for name in ("sincos", "atan2", "matvec3"):
                setattr(kernels, name, original[name])
            kernels.ROW_MULTIPLE = row_multiple

    variants = {ALL: build("all on", materialize=record)}
    variants["materialize off (every site)"] = build("materialize off", materialize_except({"*"}))
    for site in sites:
        variants[f"materialize off at {site}"] = build(site, materialize_except({site}))
    variants["sincos/atan2: jnp (libm) instead of kernels' polynomials"] = build("libm", swap=("sincos", "atan2"))
    variants["matvec3: a @ x instead of written out"] = build("matmul", swap=("matvec3",))
    variants["plain JAX (every trick off)"] = build(
        "plain", materialize_except({"*"}), swap=("sincos", "atan2", "matvec3"), rows=1
    )
    # the ghost rows only act where N is not a multiple of ROW_MULTIPLE: N = 10, the fast-sweep default
    variants[N10] = build("N = 10", n_seg=10)
    variants["N = 10: segment rows not padded (ROW_MULTIPLE = 1)"] = build("N = 10 no ghosts", rows=1, n_seg=10)

    outs = {}
    best = {k: float("inf") for k in variants}
    for k, (compiled, speeds) in variants.items():
        outs[k] = compiled(speeds).block_until_ready()  # warm-up
    for _ in range(args.rounds):
        for k, (compiled, speeds) in variants.items():
            t0 = time.perf_counter()
            compiled(speeds).block_until_ready()
            best[k] = min(best[k], time.perf_counter() - t0)
    base, ref = best[ALL], outs[ALL]
    lines = [
        "# Compiler tricks, each against plain JAX (`python benchmarks/tricks.py`)",
        "",
        f"One process pinned to one core of {platform.processor() or platform.machine()} "
        f"({jax.devices()[0].device_kind}), JAX {jax.__version__}; the sweep's engine on the benchmark "
        f"problem (full system, N = {bench.N_SEG}, batch {B}, {bench.STEPS} RK4 steps, blocks of 256); "
        f"every variant compiled in the same process and timed in alternation, best of {args.rounds}. "
        "*cost of removing* = time without the trick / time with every trick - 1: positive means the trick "
        "earns its place.",
        "",
        "| variant | us per scenario-step | cost of removing | max rel. diff. in final tension |",
        "|---|---|---|---|",
    ]
    for k, t in best.items():
        if k == N10:  # the N = 10 rows compare with their own baseline
            base, ref = best[N10], outs[N10]
        diff = float(jnp.max(jnp.abs(outs[k] - ref) / jnp.abs(ref)))
        lines.append(f"| {k} | {t / (B * bench.STEPS) * 1e6:.3f} | {t / base - 1:+.1%} | {diff:.1e} |")
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
