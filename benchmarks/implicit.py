"""Work-precision of the implicit TR-BDF2 step against RK4, by cable segment count, in one run.

    python benchmarks/implicit.py [--out benchmarks/IMPLICIT.md] [--segments 10 20 40 80] [--no-diffrax]

A batch of 8 scenarios of the full system (Table 4): 10 s linear ramps from 5 s to 5, 7, ..., 19 m/s with
a 2 m/s updraft (the tension rises to its peak), 60 s, vmapped in one compiled call per row, at n = 10,
20, 40, 80. Reference: RK4 at a third of its axial limit. Rows: RK4 at 0.9 x its limit (the fastest it
can go), TR-BDF2 (one Newton iteration, the matrix every 20 steps) at dt = 0.025-0.25 s, and at n = 20
diffrax's Kvaerno5 (adaptive, PID controller, vmapped) on the same RHS as a peer. Error: the largest
over the batch of |peak main-node tension - reference| / reference, and the same for the last frame's
(steady) tension. Wall time: the best of 3 runs of the compiled batch.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import study_report  # benchmarks/ is on the path of a script run from it

import balloonjax as bj
from balloonjax.model import dynamics
from balloonjax.model.params import replace_paths
from balloonjax.solve import devices
from balloonjax.solve import simulate as sm

SPEEDS = np.arange(5.0, 20.0, 2.0)  # 8 scenarios
DURATION_S, OUTPUT_DT_S = 60.0, 0.5
WIND = {"wind.start_s": 5.0, "wind.ramp_s": 10.0, "wind.vertical_m_s": 2.0}
IMPLICIT_DT_S = (0.025, 0.05, 0.1, 0.25)
REPEATS = 3


def _params(n: int):
    return replace_paths(bj.full_system(n), WIND)


def _whole_step(limit_s: float, fraction: float) -> float:
    """The largest step at or below fraction x limit that divides the output stride."""
    return OUTPUT_DT_S / np.ceil(OUTPUT_DT_S / (fraction * limit_s))


def _batch_program(p, cfg):
    y0 = sm.windless_start(p)

    def one(speed):
        _, s, frames = sm.simulate(replace_paths(p, {"wind.speed_m_s": speed}), cfg, y0)
        return s.max_main_tension_n, frames.main_tension_n[-1], s.max_error_estimate

    return jax.jit(jax.vmap(one))


def _timed(build, speeds):
    t0 = time.perf_counter()
    compiled = build().lower(speeds).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    temp = getattr(mem, "temp_size_in_bytes", 0) if mem is not None else 0
    out = jax.block_until_ready(compiled(speeds))  # warm
    best = np.inf
    for _ in range(REPEATS):  # the best of a few: the machine is shared
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(speeds))
        best = min(best, time.perf_counter() - t0)
    return [np.asarray(o) for o in out], compile_s, best, temp


def _diffrax_program(p, rtol: float):
    import diffrax

    y0 = sm.windless_start(p)

    def one(speed):
        model = dynamics.prepare(replace_paths(p, {"wind.speed_m_s": speed}), None)
        times = jnp.asarray(sm.SimConfig(dt_s=OUTPUT_DT_S, duration_s=DURATION_S, output_dt_s=OUTPUT_DT_S).times_s())
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(lambda t, y, m: dynamics.rhs(t, y, m)),
            diffrax.Kvaerno5(),
            t0=0.0,
            t1=DURATION_S,
            dt0=0.01,
            y0=y0,
            args=model,
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=rtol * 1e-2),
            saveat=diffrax.SaveAt(ts=times),
            max_steps=200_000,
        )
        tension = jax.vmap(lambda y: dynamics.rhs_with_aux(0.0, y, model)[1].main_tension_n)(sol.ys)
        return tension.max(), tension[-1], sol.stats["num_steps"].astype(jnp.float64)

    return jax.jit(jax.vmap(one))


def main() -> int:
    devices.use_cpu_cores()
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("IMPLICIT.md"))
    ap.add_argument("--segments", type=int, nargs="+", default=[10, 20, 40, 80])
    ap.add_argument("--no-diffrax", action="store_true")
    args = ap.parse_args()
    speeds = jnp.asarray(SPEEDS)
    rows = []
    for n in args.segments:
        p = _params(n)
        limit = sm.max_stable_dt_s(p.cable)
        runs = [("RK4 (reference)", "rk4", _whole_step(limit, 1 / 3)), ("RK4", "rk4", _whole_step(limit, 0.9))]
        runs += [("TR-BDF2", "trbdf2", dt) for dt in IMPLICIT_DT_S]
        ref = None
        for name, method, dt in runs:
            cfg = sm.SimConfig(dt_s=dt, duration_s=DURATION_S, output_dt_s=OUTPUT_DT_S, method=method)
            out, compile_s, run_s, temp = _timed(lambda p=p, cfg=cfg: _batch_program(p, cfg), speeds)
            ref = out if ref is None else ref
            rows.append((n, name, dt, compile_s, run_s, temp, out, ref, "max estimate"))
            print(rows[-1][:6], flush=True)
        if n == 20 and not args.no_diffrax:
            for rtol in (1e-4, 1e-6):
                out, compile_s, run_s, temp = _timed(lambda p=p, r=rtol: _diffrax_program(p, r), speeds)
                rows.append((n, f"diffrax Kvaerno5 rtol {rtol:g}", np.nan, compile_s, run_s, temp, out, ref, "steps"))
                print(rows[-1][:6], flush=True)
    lines = [
        *study_report.preamble("Implicit TR-BDF2 against RK4: work and precision", __file__, __doc__),
        f"Device: {jax.devices()[0].device_kind}, {len(jax.devices())} device(s); the batch runs on one.",
        "",
        "| n | method | dt [ms] | compile [s] | wall per scenario [ms] | speed-up vs RK4 at 0.9 x limit"
        " | peak tension error | steady tension error | largest estimate / steps | temp memory [MB] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    fastest_rk4 = {}
    for n, name, dt, compile_s, run_s, temp, out, ref, _ in rows:
        per = run_s / len(SPEEDS)
        if name == "RK4":
            fastest_rk4[n] = per
        peak = np.max(np.abs(out[0] - ref[0]) / ref[0])
        steady = np.max(np.abs(out[1] - ref[1]) / ref[1])
        speed_up = fastest_rk4.get(n, np.nan) / per
        if not np.all(np.isfinite(out[2])):  # the estimate: NaN once a state went non-finite
            name += " (non-finite: a sweep re-runs it with RK4)"
        lines.append(
            f"| {n} | {name} | {dt * 1e3:.4g} | {compile_s:.1f} | {per * 1e3:.1f} | {speed_up:.2f} | {peak:.2e} "
            f"| {steady:.2e} | {np.max(out[2]):.3g} | {temp / 2**20:.1f} |"
        )
    return study_report.publish(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())
