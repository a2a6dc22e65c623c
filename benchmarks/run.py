"""Side-by-side throughput of the coupled model: NumPy loop, NumPy batch, SciPy solve_ivp,
diffrax (vmapped constant-step RK4) and balloonjax's lax.scan sweep, all in ONE run.

    python benchmarks/run.py [--quick] [--out benchmarks/RESULTS.md]

Each engine runs in its own child process (spawned one after another) so its peak RSS can be
reported; ratios are taken within this run only (the machine is shared and noisy). Every engine
integrates the same scenarios (full system, N = 20, dt = 2.5 ms) and must agree on the final
main-node tension to 1e-6 relative.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import resource
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
N_SEG, DT, STEPS = 20, 2.5e-3, 400  # 1 s of simulated time per scenario
RAMP_S = 0.5
# C1 ramp: the linear ramp's corner makes fixed-step RK4 first order (benchmarks/DT_STUDY.md), ~6e-6
# off the adaptive solve_ivp in final tension; with the smooth ramp all engines solve the same ODE to
# well within the 1e-6 the comparison asks for
SMOOTH = True


def _wind(speed_m_s=10.0):
    import balloonjax as bj

    return bj.WindParams(speed_m_s=speed_m_s, start_s=0.0, ramp_s=RAMP_S, smooth_ramp=SMOOTH)


BATCH = {"full": 256, "quick": 64}
OURS = "balloonjax lax.scan, vmapped"
DFX = "diffrax RK4 const. step, vmap(diffeqsolve)"
DFX_B = "diffrax RK4 const. step, one solve of the batched state (RHS vmapped)"
SPLIT = "batch split over"
ENGINES = {DFX: "diffrax", DFX_B: "diffrax-batched", OURS: "balloonjax"}  # row name -> _build engine


def _speeds(b):
    """The first b winds of the batch grid (per-scenario engines run a prefix of the same grid)."""
    import numpy as np

    return np.linspace(6.0, 18.0, BATCH[os.environ.get("BJ_BENCH_MODE", "full")])[:b]


def _problem(b):
    import balloonjax as bj
    from balloonjax.solve import equilibrium

    p = bj.full_system(N_SEG).replace(wind=_wind())
    return p, equilibrium.polished_windless_state(p), _speeds(b)


def _one_core():
    """Pin this child to one core before JAX starts: a one-device row is then one core, as labelled.

    Unpinned, XLA:CPU's thread pool also takes the second core for large kernels, which makes a
    one-device batch of 512+ about 2x *slower* here (benchmarks/README.md).
    """
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def _rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _result(run_s: float, b: int, tension, **extra) -> dict:
    return {
        "compile_s": 0.0,
        "run_s": run_s,
        "scenarios": b,
        "steps": STEPS,
        "tension": list(map(float, tension)),
        "rss_mb": _rss_mb(),
        **extra,
    }


def _numpy(batched: bool, b: int):
    _one_core()
    import numpy as np

    sys.path.insert(0, str(HERE))
    import numpy_model as nm

    p, y0, speeds = _problem(b)
    k = nm.consts(p)
    y = nm.flatten_state(y0)
    ones = np.ones(b)
    t0 = time.perf_counter()
    if batched:
        _, ten = nm.rk4(np.tile(y, (b, 1)), k, (speeds, 0 * ones, 0 * ones, RAMP_S * ones), DT, STEPS)
    else:
        ten = np.empty(b)
        for i in range(b):
            _, ti = nm.rk4(y[None], k, (speeds[i : i + 1], np.zeros(1), np.zeros(1), np.full(1, RAMP_S)), DT, STEPS)
            ten[i] = ti[0]
    return _result(time.perf_counter() - t0, b, ten)


def _scipy(b: int):
    _one_core()
    import numpy as np
    from scipy.integrate import solve_ivp

    sys.path.insert(0, str(HERE))
    import numpy_model as nm

    p, y0, speeds = _problem(b)
    k = nm.consts(p)
    y = nm.flatten_state(y0)
    ten, nfev = np.empty(b), 0
    t0 = time.perf_counter()
    for i in range(b):
        w = (speeds[i : i + 1], np.zeros(1), np.zeros(1), np.full(1, RAMP_S))
        sol = solve_ivp(
            lambda t, x, w=w: nm.rhs(t, x[None], k, w)[0][0],
            (0.0, STEPS * DT),
            y,
            method="RK45",
            rtol=1e-11,
            atol=1e-9,
            first_step=DT / 4,
            max_step=DT,
        )
        nfev += sol.nfev
        ten[i] = nm.rhs(STEPS * DT, sol.y[:, -1][None], k, w)[1][0]
    return _result(time.perf_counter() - t0, b, ten, nfev_per_scenario=nfev / b)


def _diffrax_solver(dt: float, steps: int):
    """``solve(rhs, y0, args) -> y(steps dt)``: diffeqsolve with classic RK4 at a constant step."""
    import diffrax
    import numpy as np

    class RK4(diffrax.AbstractERK):
        """Classic RK4 (diffrax ships no solver of that name): its Butcher tableau."""

        tableau = diffrax.ButcherTableau(
            c=np.array([0.5, 0.5, 1.0]),
            b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
            b_error=np.zeros(4),
            a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
        )
        interpolation_cls = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

        def order(self, terms):
            return 4

    def solve(rhs, y0, args):
        import jax

        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(rhs),
            RK4(),
            0.0,
            steps * dt,
            dt,
            y0,
            args=args,
            stepsize_controller=diffrax.ConstantStepSize(),
            saveat=diffrax.SaveAt(t1=True),
            max_steps=steps + 1,
        )
        return jax.tree_util.tree_map(lambda a: a[-1], sol.ys)

    return solve


def _build(engine: str, b: int, n_seg: int, steps: int):
    """Compile one engine's batched run (jax must already be configured): (compiled, speeds, compile
    time, dt, devices, model_for, y0)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import balloonjax as bj
    from balloonjax.model import cable, dynamics
    from balloonjax.solve import devices, equilibrium, integrate

    p = bj.full_system(n_seg).replace(wind=_wind())
    dt = DT if n_seg == N_SEG else min(DT, 2.8 / cable.highest_axial_mode_rad_s(p.cable) / 3)  # as RESULTS.md was run
    y0 = equilibrium.polished_windless_state(p)
    speeds = jnp.asarray(
        _speeds(b) if b <= BATCH[os.environ.get("BJ_BENCH_MODE", "full")] else np.linspace(6.0, 18.0, b)
    )

    def model_for(u):
        return dynamics.prepare(p.replace(wind=_wind(u)))

    devs = devices.batch_devices() if jax.default_backend() == "cpu" else jax.local_devices()[:1]
    (speeds,) = devices.shard_batch([speeds], devs)  # n_dev > 1: the batch split over CPU cores
    if engine == "balloonjax":

        def one(u):
            m = model_for(u)
            y, _, _ = integrate.rk4_scan(
                dynamics.rhs_with_aux,
                y0,
                m,
                dt=dt,
                n_saves=1,
                save_every=steps,
                monitor=lambda a, t, d: a,
                acc0=jnp.zeros(()),
            )
            return dynamics.rhs_with_aux(steps * dt, y, m)[1].main_tension_n

        f = jax.jit(devices.blocked_vmap(one, devs))  # as the sweep runs it
    else:
        solve = _diffrax_solver(dt, steps)
        if engine == "diffrax":  # vmap(diffeqsolve): diffrax's documented way to batch

            def one(u):
                m = model_for(u)
                yf = solve(dynamics.rhs, y0, m)
                return dynamics.rhs_with_aux(steps * dt, yf, m)[1].main_tension_n

            f = jax.jit(jax.vmap(one))
        else:  # "diffrax-batched": ONE solve whose state is the whole batch, the RHS vmapped inside

            def batch(us):
                ms = jax.vmap(model_for)(us)
                yb = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, us.shape + a.shape), y0)
                if len(devs) > 1:  # the batched state split like the winds
                    yb = jax.lax.with_sharding_constraint(yb, speeds.sharding)
                vrhs = jax.vmap(dynamics.rhs, in_axes=(None, 0, 0))
                yf = solve(vrhs, yb, ms)
                return jax.vmap(lambda y, m: dynamics.rhs_with_aux(steps * dt, y, m)[1].main_tension_n)(yf, ms)

            f = jax.jit(batch)
    t0 = time.perf_counter()
    compiled = f.lower(speeds).compile()
    comp = time.perf_counter() - t0
    return compiled, speeds, comp, dt, devs, model_for, y0


def _jax_batched(
    b: int, n_seg: int = N_SEG, steps: int = STEPS, engine: str = "balloonjax", repeat: int = 3, n_dev: int = 1
):
    if n_dev == 1:
        _one_core()
    import jax

    jax.config.update("jax_num_cpu_devices", n_dev)  # fresh child: before the backend starts
    import jax.numpy as jnp

    from balloonjax.model import dynamics

    compiled, speeds, comp, dt, devs, model_for, y0 = _build(engine, b, n_seg, steps)
    out = compiled(speeds).block_until_ready()  # warm-up
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = compiled(speeds).block_until_ready()
        runs.append(time.perf_counter() - t0)
    res = {
        "compile_s": comp,
        "run_s": min(runs),
        "scenarios": b,
        "steps": steps,
        "tension": [float(x) for x in out],
        "rss_mb": _rss_mb(),
        "dt_s": dt,
        "n_segments": n_seg,
        "device": jax.devices()[0].device_kind,
        "n_devices": len(devs),
    }
    if engine == "balloonjax" and n_seg == N_SEG and b <= 256:
        m = model_for(jnp.asarray(10.0))
        cost = jax.jit(dynamics.rhs).lower(0.5, y0, m).compile().cost_analysis()
        cost = cost[0] if isinstance(cost, list) else cost
        res["rhs_cost"] = {k: float(v) for k, v in cost.items() if k in ("flops", "transcendentals", "bytes accessed")}
    return res


VERSUS = tuple(ENGINES.values())


def _versus(b: int, steps: int, rounds: int = 5) -> tuple[float, ...]:
    """Both diffrax forms and balloonjax compiled in ONE pinned child and timed in alternation (best
    of ``rounds`` each), so a change in the machine's load hits all three: us per scenario-step, in
    the order of :data:`VERSUS`."""
    _one_core()
    import jax

    jax.config.update("jax_num_cpu_devices", 1)
    built = {eng: _build(eng, b, N_SEG, steps) for eng in VERSUS}
    best = {eng: float("inf") for eng in built}
    for compiled, speeds, *_ in built.values():
        compiled(speeds).block_until_ready()  # warm-up
    for _ in range(rounds):
        for eng, (compiled, speeds, *_) in built.items():
            t0 = time.perf_counter()
            compiled(speeds).block_until_ready()
            best[eng] = min(best[eng], time.perf_counter() - t0)
    return tuple(best[eng] / (b * steps) * 1e6 for eng in VERSUS)


def _grid(n_scen: int, n_dev: int) -> dict:
    """The user-facing job: sweep.compute on a speed x ramp x vertical grid of 300 s scenarios with
    the fast-sweep settings (n = 10, dt = 5 ms), wall time including compilation."""
    import jax

    jax.config.update("jax_num_cpu_devices", n_dev)
    from balloonjax.io import config
    from balloonjax.studies import sweep

    side = round(n_scen ** (1 / 3))
    toml = {
        "system": {"preset": "full", "segments": 10},
        "integration": {"dt_s": 5e-3, "duration_s": 300.0, "output_dt_s": 1.0},
        "wind": {
            "speed_m_s": {"start": 2.0, "stop": 20.0, "num": side},
            "ramp_s": {"start": 2.0, "stop": 40.0, "num": side},
            "vertical_m_s": {"start": -6.0, "stop": 6.0, "num": n_scen // side**2},
            "start_s": 10.0,
        },
    }
    spec = config.parse(toml, "benchmark grid").sweep
    t0 = time.perf_counter()
    flat = sweep.compute(spec)
    wall = time.perf_counter() - t0
    steps = spec.n_scenarios * spec.sim.n_steps
    return {
        "scenarios": spec.n_scenarios,
        "duration_s": spec.sim.duration_s,
        "wall_s": wall,
        "n_devices": len(jax.local_devices()),
        "us_per_scenario_step": wall / steps * 1e6,
        "status_ok": int((flat["m_status"] == 0).sum()),
        "rss_mb": _rss_mb(),
    }


def _backend() -> str:
    import jax

    return jax.default_backend()


def _in_child(fn, *args):
    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as ex:
        return ex.submit(fn, *args).result()


def _flops_per_cycle(info: str) -> tuple[int, str]:
    """FP64 flops per cycle and core from /proc/cpuinfo: 2 FMA pipes x vector width x 2.

    AVX2 + FMA: 16, also on AVX-512 CPUs: XLA:CPU compiles for 256-bit vectors there
    ("prefer-vector-width"="256" in its LLVM IR), so 32 is out of its reach; except AMD Zen 1 / Zen+
    (family 23, model < 0x30), whose FP pipes are 128 bits wide (a 256-bit op is split in two): 8;
    no FMA: 4.
    """
    flags = next((line for line in info.splitlines() if line.startswith("flags")), "")

    def field(name):
        return next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith(name)), "")

    if "avx512f" in flags:
        return 16, "AVX-512 CPU, XLA emits 256-bit FMA"
    if "fma" not in flags:
        return 4, "no FMA"
    if field("vendor_id") == "AuthenticAMD" and field("cpu family") == "23" and int(field("model") or 0) < 0x30:
        return 8, "AVX2 FMA on 128-bit pipes (Zen 1)"
    return 16, "AVX2 FMA"


def _cpu_peak_gflops() -> tuple[float, str]:
    """Nominal FP64 peak: cores x clock x flops/cycle (:func:`_flops_per_cycle`)."""
    info = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    model = next(
        (line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")),
        platform.processor(),
    )
    mhz = [float(line.split(":", 1)[1]) for line in info.splitlines() if line.startswith("cpu MHz")]
    per_cycle, how = _flops_per_cycle(info)
    cores = os.cpu_count() or 1
    ghz = (max(mhz) if mhz else 2000.0) / 1000
    return cores * ghz * per_cycle, f"{model}, {cores} cores x {ghz:.2f} GHz x {per_cycle} flop/cycle ({how})"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller batches and scaling sweep")
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    ap.add_argument("--render", type=Path, help="rewrite --out from the .json of an earlier run (no timing)")
    args = ap.parse_args()
    if args.render:
        saved = json.loads(args.render.read_text())
        peak, cpu = _cpu_peak_gflops()
        b = saved.get("batch", BATCH["full"])
        write_results(
            args.out,
            saved["rows"],
            saved["scaling_batch"],
            saved["scaling_segments"],
            peak,
            cpu,
            b,
            saved["grid"],
            saved.get("versus", []),
            saved.get("rev", "?"),
            saved.get("date", "?"),
        )
        return 0
    os.environ["BJ_BENCH_MODE"] = "quick" if args.quick else "full"  # inherited by the children
    b = BATCH[os.environ["BJ_BENCH_MODE"]]
    b_loop, b_ivp = 4, 2
    from balloonjax.solve.devices import cpu_cores

    cores = cpu_cores()
    on_cpu = _in_child(_backend) == "cpu"  # the parent never starts a backend (a GPU's memory stays free)
    rows = {}
    print(f"engines on the same problem: full system, N = {N_SEG}, dt = {DT} s, {STEPS} steps; batch {b}", flush=True)
    for name, fn, arg in (
        [
            ("numpy loop (per scenario)", _numpy, (False, b_loop)),
            ("numpy batch-vectorised", _numpy, (True, b)),
            ("scipy solve_ivp RK45 (per scenario)", _scipy, (b_ivp,)),
        ]
        + [(name, _jax_batched, (b, N_SEG, STEPS, engine)) for name, engine in ENGINES.items()]
        + [
            (f"{name}, {SPLIT} {cores} CPU devices", _jax_batched, (b, N_SEG, STEPS, engine, 3, cores))
            for name, engine in ENGINES.items()
            if on_cpu and cores > 1
        ]
    ):
        r = _in_child(fn, *arg)
        r["scenario_steps_per_s"] = r["scenarios"] * r["steps"] / r["run_s"]
        r["sim_s_per_wall_s_per_scenario"] = r["steps"] * DT * r["scenarios"] / r["run_s"] / r["scenarios"]
        rows[name] = r
        print(
            f"  {name:40s} {r['scenario_steps_per_s']:12.0f} scenario-steps/s  compile {r['compile_s']:.1f} s  "
            f"rss {r['rss_mb']:.0f} MB",
            flush=True,
        )
    ref = rows[OURS]
    for r in rows.values():
        n = len(r["tension"])
        dev = max(abs(a - c) / abs(c) for a, c in zip(r["tension"], ref["tension"][:n], strict=True))
        r["max_rel_diff_tension"] = dev
    scaling_b, scaling_n = [], []
    batches = [1, 16, 64, 256] if args.quick else [1, 16, 64, 256, 1024, 4096]
    for bb in batches:
        r = _in_child(_jax_batched, bb, N_SEG, 200, "balloonjax", 2)
        scaling_b.append((bb, r["run_s"] / (bb * 200) * 1e6, r["compile_s"], r["rss_mb"]))
        print(f"  batch {bb:5d}: {scaling_b[-1][1]:.2f} us per scenario-step", flush=True)
    for ns in [10, 20, 40] if args.quick else [10, 20, 40, 80]:
        r = _in_child(_jax_batched, 64, ns, 200, "balloonjax", 2)
        scaling_n.append((ns, r["run_s"] / (64 * 200) * 1e6, r["compile_s"], r["dt_s"]))
        print(f"  segments {ns:3d}: {scaling_n[-1][1]:.2f} us per scenario-step", flush=True)
    versus = []  # balloonjax vs diffrax by batch size, one device each, side by side
    for bb in [64, 256] if args.quick else [256, 512, 1024, 2048]:
        us = _in_child(_versus, bb, 200)
        versus.append((bb, *us))
        print(
            f"  batch {bb:5d}: "
            + ", ".join(f"{e} {u:.2f}" for e, u in zip(VERSUS, us, strict=True))
            + " us per scenario-step",
            flush=True,
        )
    grid = _in_child(_grid, 100 if args.quick else 1000, cores)
    print(f"  grid {grid['scenarios']} x {grid['duration_s']:g} s: {grid['wall_s']:.1f} s", flush=True)
    peak, cpu = _cpu_peak_gflops()
    write_results(args.out, rows, scaling_b, scaling_n, peak, cpu, b, grid, versus)
    print(f"wrote {args.out}")
    return 0


def write_results(path, rows, scaling_b, scaling_n, peak, cpu, b, grid, versus, rev=None, date=None):
    """Write the markdown report at ``path`` and, beside it, its plot (.png) and raw numbers (.json):
    a second report (RESULTS_GPU.md) never overwrites the first one's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = rows[OURS]
    loop = rows["numpy loop (per scenario)"]["scenario_steps_per_s"]
    rate = {name: r["scenario_steps_per_s"] for name, r in rows.items()}
    split = {name.split(f", {SPLIT}")[0]: r for name, r in rows.items() if SPLIT in name}
    n_dev = split[OURS]["n_devices"] if OURS in split else 1
    rate_n = {name: r["scenario_steps_per_s"] for name, r in split.items()}
    cost = ref.get("rhs_cost", {})
    flops = cost.get("flops", float("nan"))
    evals_per_s = 4 * ref["scenario_steps_per_s"]
    per_core = peak / (os.cpu_count() or 1)
    achieved = flops * evals_per_s / 1e9
    # both diffrax forms call the same RHS: a faster RHS speeds them up as well. With the RHS at this
    # core's FP64 peak (r_min per scenario-step) the ratio cannot exceed (r_min + D) / r_min, where D is
    # diffrax's own per-step work (its time minus balloonjax's) in the side-by-side timing.
    on_cpu = ref.get("device", "cpu") == "cpu"
    if not on_cpu:  # a CPU's peak says nothing of a GPU's
        per_core = float("nan")
    r_min = 4 * flops / (per_core * 1e3)  # us per scenario-step
    bound = [(v[0], (r_min + v[1] - v[3]) / r_min, (r_min + v[2] - v[3]) / r_min) for v in versus]
    if rev is None:
        try:
            rev = subprocess.run(
                ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE
            ).stdout.strip()
        except OSError:
            rev = "?"
    date = date or time.strftime("%Y-%m-%d")
    lines = [
        "# Benchmark results",
        "",
        f"`python benchmarks/run.py` at commit `{rev}`, {date}; device: {ref['device']}; CPU: {cpu}.",
        f"Problem: full system, N = {N_SEG} segments, dt = {DT} s, {STEPS} RK4 steps (1 s), winds 6-18 m/s ramped (C1 smoothstep) over "
        f"{RAMP_S} s; batch {b} for batched engines, fewer scenarios for the per-scenario loops (rates are per scenario-step).",
        "",
        "| engine | scenarios | scenario-steps/s | sim s per wall s per scenario | compile [s] | peak RSS [MB] | vs numpy loop | max rel. diff of final tension |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {r['scenarios']} | {r['scenario_steps_per_s']:.3g} | {r['sim_s_per_wall_s_per_scenario']:.3g} | "
            f"{r['compile_s']:.1f} | {r['rss_mb']:.0f} | {r['scenario_steps_per_s'] / loop:.1f}x | {r['max_rel_diff_tension']:.1e} |"
        )
    ivp = rows["scipy solve_ivp RK45 (per scenario)"]
    lines += (
        [
            "",
            f"One device ({'one core' if on_cpu else ref['device']}) each: balloonjax vs numpy loop **{rate[OURS] / loop:.0f}x**; vs diffrax on the same "
            f"RHS **{rate[OURS] / rate[DFX]:.2f}x** against vmap(diffeqsolve), the batching diffrax documents, and "
            f"**{rate[OURS] / rate[DFX_B]:.2f}x** against one diffeqsolve of the whole batch as one state with the RHS "
            "vmapped inside (possible here because every scenario shares the time grid; diffrax then runs one "
            "unbatched loop instead of a vmapped while loop)"
            + (
                f". Batch split over {n_dev} CPU devices (what `balloonjax sweep` does): balloonjax vs numpy loop "
                f"**{rate_n[OURS] / loop:.0f}x**, vs the two diffrax forms split the same way "
                f"**{rate_n[OURS] / rate_n[DFX]:.2f}x** and **{rate_n[OURS] / rate_n[DFX_B]:.2f}x**"
                if OURS in rate_n
                else ""
            )
            + f". solve_ivp RK45 (rtol 1e-11, atol 1e-9, max step = dt) used {ivp['nfev_per_scenario']:.0f} RHS "
            f"evaluations per scenario vs {4 * STEPS} for RK4.",
            "",
            f"## balloonjax vs diffrax by batch size ({'one core' if on_cpu else ref['device']}, all three in one "
            "process, timed in alternation, 200 steps)",
            "",
            "us per scenario-step; the ratios are diffrax's time over balloonjax's. The bound columns: the largest "
            + (
                "ratio possible if the shared RHS ran at this core's FP64 peak "
                f"({r_min:.2f} us per scenario-step for {flops:.0f} flops x 4 stages), given diffrax's own per-step work."
                if on_cpu
                else "ratio possible at a CPU core's FP64 peak: n/a on this device."
            ),
            "",
            "| batch | vmap(diffeqsolve) | batched-state solve | balloonjax | ratio vs vmap(diffeqsolve) | ratio vs batched-state | bound vs vmap(diffeqsolve) | bound vs batched-state |",
            "|---|---|---|---|---|---|---|---|",
        ]
        + [
            f"| {v[0]} | {v[1]:.2f} | {v[2]:.2f} | {v[3]:.2f} | {v[1] / v[3]:.2f}x | {v[2] / v[3]:.2f}x | "
            + (f"{bv:.1f}x | {bb_:.1f}x |" if on_cpu else "n/a | n/a |")
            for v, (_, bv, bb_) in zip(versus, bound, strict=True)
        ]
        + [
            "",
            "vmap(diffeqsolve) turns diffrax's step loop into a vmapped while loop that carries and selects its "
            "whole solver state (stacked stage derivatives, dense-output data) per scenario; the batched-state solve "
            "keeps one loop for the whole batch and pays its bookkeeping once per step. balloonjax vmaps at most "
            "256 scenarios at once per device (`devices.blocked_vmap`: a loop over cache-sized blocks inside the "
            "compiled call), so its cost per scenario-step is flat in the batch "
            f"({versus[0][3]:.2f} at {versus[0][0]}, {versus[-1][3]:.2f} at {versus[-1][0]}); diffrax's vmapped "
            f"state is not blocked and its cost grows ({versus[0][1]:.2f} -> {versus[-1][1]:.2f} and "
            f"{versus[0][2]:.2f} -> {versus[-1][2]:.2f}).",
            "",
            "## A whole grid",
            "",
            f"`sweep.compute` on {grid['scenarios']} scenarios x {grid['duration_s']:g} s (n = 10, dt = 5 ms, "
            f"summaries every step, history every 1 s) on {grid['n_devices']} CPU device(s): **{grid['wall_s']:.0f} s** "
            f"wall including compilation ({grid['us_per_scenario_step']:.2f} us per scenario-step, "
            f"{grid['status_ok']} of {grid['scenarios']} status ok, peak RSS {grid['rss_mb']:.0f} MB).",
            "",
            "## Scaling (balloonjax, 200 steps)",
            "",
            "| batch | us per scenario-step | compile [s] | peak RSS [MB] |",
            "|---|---|---|---|",
        ]
        + [f"| {bb} | {us:.2f} | {c:.1f} | {m:.0f} |" for bb, us, c, m in scaling_b]
        + [
            "",
            "| segments (batch 64) | us per scenario-step | compile [s] | dt [s] |",
            "|---|---|---|---|",
        ]
        + [f"| {ns} | {us:.2f} | {c:.1f} | {dt:.4g} |" for ns, us, c, dt in scaling_n]
        + [
            "",
            f"![scaling]({Path(path).with_suffix('.png').name})",
            "",
            "## Roofline",
            "",
            f"XLA cost analysis of one RHS evaluation (N = {N_SEG}): {flops:.0f} flops, {cost.get('transcendentals', float('nan')):.0f} "
            f"transcendentals, {cost.get('bytes accessed', float('nan')):.0f} bytes accessed. At {evals_per_s:.3g} RHS evaluations/s "
            + (
                f"(batch {b}, one device, so one core) that is {achieved:.2f} GFLOP/s: {100 * achieved / per_core:.1f} % of "
                f"one core's nominal FP64 peak ({per_core:.0f} GFLOP/s; the machine's: {peak:.0f}). The rest goes to "
                "the two square roots and one division per segment and stage (not pipelined like a multiply: several "
                "cycles per vector) and to the loads and stores between XLA's kernels: each of the ~180 kernels per "
                "step reads its operands and writes its result, ~60 array reads and 17 writes per segment and stage "
                "against ~90 flops, so the core's load/store ports and the cache, not its FMA units, set the pace "
                "(vmapping 1024 or 4096 scenarios at once instead of blocks of 256 costs 1.3x and 2.6x more per "
                "scenario-step: benchmarks/README.md)."
                if on_cpu
                else f"(batch {b}, one {ref['device']}) that is {achieved:.2f} GFLOP/s (the CPU's FP64 peak does not apply)."
            ),
            "",
        ]
    )
    Path(path).write_text("\n".join(lines) + "\n")
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].loglog([s[0] for s in scaling_b], [s[1] for s in scaling_b], "o-")
    ax[0].set_xlabel("batch size")
    ax[0].set_ylabel("us per scenario-step")
    ax[1].plot([s[0] for s in scaling_n], [s[1] for s in scaling_n], "o-")
    ax[1].set_xlabel("cable segments (batch 64)")
    ax[1].set_ylabel("us per scenario-step")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(Path(path).with_suffix(".png"), dpi=100)
    saved = json.dumps(
        {
            "rows": rows,
            "scaling_batch": scaling_b,
            "scaling_segments": scaling_n,
            "grid": grid,
            "versus": versus,
            "batch": b,
            "rev": rev,
            "date": date,
        },
        indent=1,
        default=str,
    )
    Path(path).with_suffix(".json").write_text(saved + "\n")


if __name__ == "__main__":
    sys.exit(main())
