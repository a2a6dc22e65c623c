"""Command line: ``balloonjax simulate | sweep | sensitivity | stability | calibrate | validate``: every
argparse and every command.

Errors are one line (``--debug``: traceback). Progress bars and Ctrl-C handling live here, not in the library.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np

from balloonjax.errors import UserError

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class CliError(UserError):
    """A command-line request that cannot be honoured (a missing input file, ...)."""


def _positive(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a number") from None
        if not np.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a finite number > 0")
        return v

    return parse


def _finite(name, minimum=None):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a number") from None
        if not np.isfinite(v) or (minimum is not None and v < minimum):
            bound = "" if minimum is None else f" >= {minimum:g}"
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a finite number{bound}")
        return v

    return parse


def _positive_int(name):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be an integer >= 1") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be an integer >= 1")
        return v

    return parse


_segments = _positive_int("--segments")


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line (and exit status 2)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def _version() -> str:
    """The installed package's version (its metadata: pyproject.toml's, one place)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("balloonjax")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def _parser() -> argparse.ArgumentParser:
    # default SUPPRESS: given before or after the command name, neither parser resets the other's value
    common = argparse.ArgumentParser(add_help=False, argument_default=argparse.SUPPRESS)
    common.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    common.add_argument(
        "--no-cache",
        action="store_true",
        help="do not use the persistent compilation cache ($BALLOONJAX_CACHE_DIR, else $XDG_CACHE_HOME/balloonjax/"
        "xla, else ~/.cache/balloonjax/xla): every run compiles afresh",
    )
    carried = argparse.ArgumentParser(add_help=False)  # what report.html carries
    carried.add_argument(
        "--max-histories",
        type=_positive_int("--max-histories"),
        default=None,
        help="scenarios whose histories report.html carries (default: 100, the worst half and a sample)",
    )
    page = argparse.ArgumentParser(add_help=False, parents=[carried])  # every study command writes report.html
    page.add_argument("--no-report", action="store_true", help="do not write report.html (e.g. for a huge run)")
    ap = _Parser(prog="balloonjax", description="Tethered-balloon wind-scenario simulator.", parents=[common])
    ap.add_argument("--version", action="version", version=f"balloonjax {_version()}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub_parser = sub.add_parser

    def add_parser(*a, parents=(), **kw):  # every command takes --debug and --no-cache after its name too
        return sub_parser(*a, parents=[common, *parents], **kw)

    sub.add_parser = add_parser

    s = sub.add_parser("simulate", help="one wind scenario: time history CSV + Figure-10 style PNG")
    s.add_argument("--system", choices=["full", "scaled"], default="full", help="Table 4 (full) or Table 3 (scaled)")
    s.add_argument(
        "--params",
        type=Path,
        default=None,
        help="take the system (preset, segments, overrides), dt and method from this sweep file's [system] and "
        "[integration], e.g. a calibration's fitted.toml (instead of --system / --segments)",
    )
    s.add_argument("--wind", type=_finite("--wind", 0.0), default=10.0, help="horizontal wind amplitude [m/s]")
    s.add_argument(
        "--updraft",
        type=_finite("--updraft"),
        default=0.0,
        help="vertical wind amplitude [m/s], > 0 updraft, < 0 downdraft",
    )
    s.add_argument("--start", type=_finite("--start", 0.0), default=10.0, help="ramp start time [s]")
    s.add_argument("--ramp", type=_positive("--ramp"), default=10.0, help="ramp duration [s]")
    s.add_argument("--duration", type=_positive("--duration"), default=300.0, help="simulated time [s]")
    s.add_argument("--dt", type=_positive("--dt"), default=None, help="RK4 step [s] (default: preset's)")
    s.add_argument("--output-dt", type=_positive("--output-dt"), default=0.1, help="history stride [s]")
    s.add_argument("--segments", type=_segments, default=None, help="cable segments (default: preset's)")
    s.add_argument("--out", type=Path, required=True, help="output directory")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")

    w = sub.add_parser("sweep", help="a wind-field grid from a sweep TOML file", parents=[page])
    w.add_argument("config", type=Path, help="sweep file (sweeps/*.toml)")
    w.add_argument("--out", type=Path, default=None, help="output directory (default: the file's [output].dir)")
    w.add_argument(
        "--chunk-size",
        type=_positive_int("--chunk-size"),
        default=None,
        help="scenarios per compiled call (default: from memory budget)",
    )
    w.add_argument("--overwrite", action="store_true", help="replace results of a different config in --out")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.add_argument(
        "--devices",
        type=_positive_int("--devices"),
        default=None,
        help="split each chunk over this many devices (default: all; on CPU one device per core)",
    )
    where = w.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the chunks as tasks on the Dask cluster of this scheduler (tcp://host:8786; docs/cluster.md)",
    )
    where.add_argument(
        "--workers",
        type=_positive_int("--workers"),
        default=None,
        help="run the chunks as tasks on a local Dask cluster of this many worker processes",
    )

    x = sub.add_parser("export", help="results.nc of a sweep stored in Zarr (a Dask sweep too large for it at the end)")
    x.add_argument("config", type=Path, help="the sweep file")
    x.add_argument("--out", type=Path, default=None, help="the sweep's output directory (default: [output].dir)")

    z = sub.add_parser(
        "sensitivity", help="gradients of steady tension w.r.t. aero coefficients over winds", parents=[page]
    )
    z.add_argument("config", type=Path, help="sensitivity file (sweeps/*.toml with a [sensitivity] table)")
    z.add_argument("--out", type=Path, default=None, help="output directory")
    z.add_argument("--no-progress", action="store_true", help="no progress bar")

    b = sub.add_parser(
        "stability", help="modes of the linearised system about steady winds: frequency, damping", parents=[page]
    )
    b.add_argument("config", type=Path, help="sweep file (sweeps/stability_*.toml; its [stability] table, if any)")
    b.add_argument("--out", type=Path, default=None, help="output directory (default: the file's [output].dir)")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")

    c = sub.add_parser(
        "calibrate", help="fit free parameters to observed numbers and records (least squares)", parents=[page]
    )
    c.add_argument(
        "config",
        type=Path,
        help="file with [[calibration.free]] and [[calibration.target]] or [[calibration.series]] tables",
    )
    c.add_argument("--out", type=Path, default=None, help="output directory (default: the file's [output].dir)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")

    k = sub.add_parser(
        "climate", help="a site climate over a finished seed sweep: operability, return levels, fatigue", parents=[page]
    )
    k.add_argument("config", type=Path, help="a file with [climate] (and [fatigue]): its own, or the sweep file")
    k.add_argument(
        "--sweep", type=Path, default=None, help="the finished sweep's output directory (default: the file's)"
    )
    k.add_argument("--out", type=Path, default=None, help="where to write (default: the sweep's directory)")

    r = sub.add_parser(
        "report",
        help="report.html from a finished study's output directory (nothing recomputed or changed)",
        parents=[carried],
    )
    r.add_argument(
        "dir", type=Path, help="the output directory of a sweep, stability, sensitivity, calibrate or climate run"
    )

    v = sub.add_parser("validate", help="the paper's wind-field claims checked on the four paper sweeps")
    v.add_argument("runs", type=Path, help="directory holding paper_{amplitude,ramp,updraft,downdraft}/results.nc")
    return ap


# Each command imports the package's heavy modules (JAX, xarray, matplotlib) itself, so that --help and
# usage errors answer at once.


def _cmd_simulate(args) -> int:
    from balloonjax.io import files, plots, results
    from balloonjax.solve import simulate as sm
    from balloonjax.studies import sweep

    out = files.ensure_dir(args.out)
    system, params, dt, method, file_metrics = args.system, None, args.dt, "rk4", None
    if args.params is not None:
        from balloonjax import api

        if args.segments is not None:
            raise CliError("--segments: give the segments in the --params file's [system] instead")
        cfg = api.load(args.params)
        system, params = cfg.sweep.system, cfg.sweep.params
        dt = dt if dt is not None else cfg.sweep.sim.dt_s
        method = cfg.sweep.sim.method  # the file's integrator (docs/model.md §19)
        file_metrics = cfg.sweep.metrics  # ... and its [metrics], where its steady window fits this run
    bar = _TimeBar(not args.no_progress, args.duration)
    hist = sm.scenario(
        system,
        wind_m_s=args.wind,
        vertical_m_s=args.updraft,
        start_s=args.start,
        ramp_s=args.ramp,
        duration_s=args.duration,
        n_segments=args.segments,
        dt_s=dt,
        output_dt_s=args.output_dt,
        params=params,
        method=method,
        on_compiled=bar.compiled,
        on_progress=bar.advance,
    )
    bar.close()
    results.write_history_csv(out / "history.csv", hist)
    label = f"{args.params or system}: wind {args.wind:g} m/s, vertical {args.updraft:+g} m/s, ramp {args.ramp:g} s"
    plots.time_histories([(label, hist)], out / "history.png", title=label)
    settings = sweep.MetricSettings.default(args.duration)  # a sweep's metrics, names and values (one vocabulary)
    if file_metrics is not None and file_metrics.steady_window_s <= args.duration - args.start:
        settings = file_metrics
    metrics = sweep.run_metrics(sm.stored_summary(hist), hist, hist["time_s"], settings, turbulent=False)
    files.atomic_write_text(out / "summary.json", results.summary_json(metrics, hist["status"]))
    status = sm.Status(int(hist["status"])).label
    print(
        f"{label}: peak main-node tension {float(metrics['peak_main_tension_n']):.1f} N, peak offset "
        f"{float(metrics['peak_abs_offset_m']):.1f} m, status {status} -> {out}"
    )
    return 0


class _StopFlag:
    """SIGINT/SIGTERM set a flag: the running chunk finishes and is saved, then the sweep stops; a
    second signal stops at once."""

    def __init__(self):
        self.stop = False
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread
                pass
        return self

    def _handle(self, signum, frame):
        if self.stop:
            raise KeyboardInterrupt
        self.stop = True

    def __exit__(self, *exc):
        for sig, h in self._old.items():
            signal.signal(sig, h)


class _Progress:
    """tqdm bar over scenarios (chunks, scenarios/s, ETA), opened when the work starts (so an input
    error prints alone); "compiling" until the compile phase reports; silent when disabled."""

    def __init__(self, enabled: bool, total: float, n_chunks: int, unit: str = "scen", desc: str = ""):
        self.enabled, self.total, self.unit = enabled, total, unit
        self.desc = desc or f"sweep ({n_chunks} chunks)"
        self.bar = None

    def _open(self, desc: str) -> None:
        if self.enabled and self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit=self.unit, desc=desc, mininterval=1.0, **self._format())

    def _format(self) -> dict:
        return {}

    def compiled(self, seconds: float) -> None:
        """The compile phase ended: say how long it took (short when the cache had it)."""
        line = f"compiled in {_seconds(seconds)}"
        self._open(self.desc)
        if self.bar is not None:
            self.bar.write(line)
        else:
            print(line, flush=True)

    def __call__(self, n: float, resumed: bool) -> None:
        self._open(self.desc)
        if self.bar is not None:
            self.bar.update(n)
            if resumed:
                self.bar.set_postfix_str("resumed chunk")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _TimeBar(_Progress):
    """tqdm bar over simulated seconds (one scenario, in segments of its scan)."""

    def __init__(self, enabled: bool, duration_s: float):
        super().__init__(enabled, duration_s, 1, unit="s", desc="simulated")
        self.done = 0.0

    def _format(self) -> dict:
        return {"bar_format": "{desc}: {percentage:3.0f}% {n:.0f}/{total:.0f} s [{elapsed}<{remaining}]"}

    def advance(self, simulated_s: float) -> None:
        self(simulated_s - self.done, False)
        self.done = simulated_s


class _StartBar(_Progress):
    """tqdm bar over a calibration's starts; its postfix follows the running start's Levenberg-Marquardt
    steps ("start 2/4, step 7, cost 12.5": optimistix's step count, cost 1/2 sum r^2 at the last accepted
    point), redrawn at most once a mininterval (a step of a steady fit takes milliseconds)."""

    def __init__(self, enabled: bool, starts: int):
        super().__init__(enabled, starts, 1, unit="start", desc="Levenberg-Marquardt")
        self.drawn = -math.inf

    def step(self, k: int, i: int, cost: float) -> None:
        self._open(self.desc)
        if self.bar is not None:
            self.bar.set_postfix_str(f"start {k + 1}/{self.total}, step {i}, cost {cost:.4g}", refresh=False)
            if time.monotonic() - self.drawn >= self.bar.mininterval:
                self.bar.refresh()
                self.drawn = time.monotonic()


def _seconds(s: float) -> str:
    return f"{s:.0f} s" if s < 90 else f"{s / 60:.1f} min"


def _prefetch(module: str):
    """Import ``module`` on a thread while the caller goes on (its Python runs while compiled code
    runs in XLA; a cached rerun of the quick sweep starts ~0.5 s sooner); returns a function that
    waits for the import and gives the module (or raises the import's error)."""
    import importlib
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=1)
    future = pool.submit(importlib.import_module, module)
    pool.shutdown(wait=False)
    return future.result


def _compiling(first_s: float) -> str:
    """The notice a command prints before it compiles (benchmarks/COMPILE_NOTICE.md checks the estimates)."""
    return f"compiling ~{_seconds(first_s)} the first time for this system, cached next time"


def _cmd_sweep(args) -> int:
    from balloonjax import api
    from balloonjax.io import config

    cfg = api.load(args.config)
    report = _prefetch("balloonjax.io.report")  # matplotlib loads while the sweep computes
    if cfg.sensitivity is not None:
        print(
            f"note: {cfg.source}'s [sensitivity] table is for `balloonjax sensitivity {args.config}`; a sweep does "
            "not use it",
            file=sys.stderr,
        )
    where = cfg.distributed
    if args.scheduler is not None or args.workers is not None:
        where = config.Cluster(scheduler=args.scheduler, workers=args.workers)
    if where is None:
        return _sweep_here(args, cfg, report)
    from balloonjax.io import cluster

    with cluster.connect(where) as client:
        return _sweep_here(args, cfg, report, client)


def _sweep_here(args, cfg, report, client=None) -> int:
    """The sweep on this process's devices, or (``client``) as tasks on its Dask cluster; the report is
    read from the Zarr store by this process (the cluster only computes)."""
    import jax

    from balloonjax import api
    from balloonjax.io import files
    from balloonjax.io.programs import ProgramCache
    from balloonjax.solve import devices
    from balloonjax.studies import stability, sweep

    spec = cfg.sweep
    out = files.ensure_dir(args.out if args.out is not None else cfg.out_dir)
    size = api.chunk_size(cfg, args.chunk_size, devices=args.devices, client=client, out_dir=out)
    if client is None:
        n_dev = len(devices.batch_devices(args.devices))
        where = f"{n_dev} {jax.default_backend()} device(s)"
    else:
        from balloonjax.io import cluster

        workers = cluster.workers_of(client)
        n_dev = sum(w.get("nthreads", 1) for w in workers)
        where = f"{len(workers)} Dask worker(s) with {n_dev} thread(s) (dashboard: {cluster.dashboard(client)})"
    n_chunks = math.ceil(spec.n_scenarios / size)
    mem_mb, eta_s = sweep.estimate(spec, size, n_dev)
    compile_s = f"~{_seconds(sweep.COMPILE_FIRST_S)}, ~{_seconds(sweep.COMPILE_CACHED_S)} once cached"
    print(
        f"{cfg.source}: {spec.n_scenarios} scenarios {spec.shape} x {spec.sim.duration_s:g} s at dt "
        f"{spec.sim.dt_s:g} s, {n_chunks} chunk(s) of {size} (~{mem_mb:.0f} MB each) on {where}, "
        f"estimated ~{_seconds(eta_s)} + compilation ({compile_s}) -> {out}",
        flush=True,
    )
    t0 = time.perf_counter()
    bar = _Progress(not args.no_progress, spec.n_scenarios, n_chunks)
    compile_s = []

    def compiled(seconds: float) -> None:
        compile_s.append(seconds)
        bar.compiled(seconds)

    def mechanism_notice(n_points: int) -> None:
        bar.close()
        print(
            f"mechanism: the linear modes at {n_points} steady wind(s) for the caution and unsafe verdicts "
            f"({_compiling(stability.COMPILE_FIRST_S)})",
            flush=True,
        )

    try:
        with _StopFlag() as flag:
            ds = api.run_sweep(
                cfg,
                out_dir=out,
                chunk=size,
                overwrite=args.overwrite,
                devices=args.devices,
                on_chunk=bar,
                should_stop=lambda: flag.stop,
                on_compiled=compiled,
                programs=ProgramCache(args.cache_dir / "programs") if args.cache_dir else None,
                client=client,
                cache_dir=args.cache_dir,
                on_mechanism=mechanism_notice,
            )
    except sweep.SweepInterrupted as e:  # finished chunks are in out/chunks (or out/results.zarr)
        bar.close()
        print(f"balloonjax: interrupted: {e.done} of {e.total} chunks saved in {out}; run the same command to resume")
        return EXIT_INTERRUPTED
    bar.close()
    run_s = time.perf_counter() - t0
    ds.attrs["compile_time_s"] = sum(compile_s)
    mech_s = ds.attrs.get("mechanism_time_s", 0.0)
    ds.attrs["simulate_time_s"] = run_s - sum(compile_s) - mech_s
    t_write = time.perf_counter()
    with _local_dask() if client is not None else contextlib.nullcontext():
        report().write_sweep(cfg, ds, out)
        if cfg.site is not None:  # a [climate] table: the site's long-term results beside the sweep's
            from balloonjax.io import site_report
            from balloonjax.studies import site

            w = spec.params.wind
            long_term = site.site_dataset(ds, cfg.site, cfg.risk, float(w.turbulence_intensity), site.transient_of(w))
            site_report.write_site(cfg.source, out, long_term, cfg.site, out)
        page = _page(args, out)
    write_s = time.perf_counter() - t_write
    counts = report().class_counts_text(ds, cfg.risk)
    sim_s = ds.attrs["simulate_time_s"]
    print(
        f"done in {run_s + write_s:.1f} s (compile {sum(compile_s):.1f} s, simulate {sim_s:.1f} s, mechanism "
        f"{mech_s:.1f} s, write {write_s:.1f} s; {spec.n_scenarios / max(sim_s, 1e-9):.2f} scenarios/s simulated): "
        f"{counts}; see {out / 'summary.md'}{page}"
    )
    return 0


def _page(args, out: Path) -> str:
    """report.html in ``out`` unless --no-report: the final line's mention of it."""
    if getattr(args, "no_report", False):
        return ""
    from balloonjax import api

    try:
        path = api.write_report(out, _histories(args))
    except UserError as e:  # the study's own results are written: say why the page is not, and go on
        print(f"balloonjax: warning: report.html not written: {e}", file=sys.stderr)
        return ""
    return f" and {path}"


def _histories(args) -> int:
    from balloonjax.io import page_sweep

    return args.max_histories if args.max_histories is not None else page_sweep.MAX_HISTORIES


def _cmd_report(args) -> int:
    from balloonjax import api

    t0 = time.perf_counter()
    path = api.write_report(args.dir, _histories(args))
    print(f"{path}: {path.stat().st_size / 1e6:.1f} MB, written in {time.perf_counter() - t0:.1f} s")
    return 0


def _local_dask():
    """Lazy results read by this process's threads, not through the cluster's workers."""
    import dask

    return dask.config.set(scheduler="threads")


def _cmd_export(args) -> int:
    from balloonjax import api
    from balloonjax.io import results

    cfg = api.load(args.config)
    out = args.out if args.out is not None else cfg.out_dir
    path = results.write_netcdf(api.stored_sweep(cfg, out), out / "results.nc")
    print(f"wrote {path}")
    return 0


def _cmd_climate(args) -> int:
    from balloonjax import api
    from balloonjax.io import site_report

    t0 = time.perf_counter()
    site, cfg, sweep_dir = api.run_site(args.config, args.sweep)
    out = args.out if args.out is not None else sweep_dir
    site_report.write_site(str(args.config), sweep_dir, site, cfg, out)
    a = site.attrs
    print(
        f"operability {a['operability']:.4f} [{a['operability_lo']:.4f}, {a['operability_hi']:.4f}], downtime "
        f"{a['downtime_hours_per_year']:.0f} h/year, {a['uncovered_mass']:.2%} of the climate outside the sweep; "
        f"done in {time.perf_counter() - t0:.1f} s: see {out / 'climate.md'}{_page(args, out)}"
    )
    return 0


def _cmd_sensitivity(args) -> int:
    from balloonjax import api
    from balloonjax.io import files, report
    from balloonjax.studies import sensitivity

    cfg = api.with_sensitivity(api.load(args.config, steady_only=True))
    out = files.ensure_dir(args.out if args.out is not None else cfg.out_dir)
    n = int(np.prod([len(a.values) for a in cfg.sweep.axes if a.path not in sensitivity.STEADY_IRRELEVANT]))
    print(
        f"{cfg.source}: {len(cfg.sensitivity.params)} parameters x {n} steady winds -> {out} "
        f"({_compiling(sensitivity.COMPILE_FIRST_S)})",
        flush=True,
    )
    bar = _Progress(not args.no_progress, n, 1, unit="wind", desc="steady winds")
    ds = api.run_sensitivity(cfg, on_compiled=bar.compiled, on_points=lambda k: bar(k, False))
    bar.close()
    report.write_sensitivity(cfg, ds, out)
    bad = int((ds["gradient_finite"] == 0).sum())
    print(
        f"done: {ds['residual'].size} winds, {bad} flagged (non-finite or unconverged) -> {out / 'sensitivity.csv'}"
        + _page(args, out)
    )
    return 0


def _cmd_stability(args) -> int:
    from balloonjax import api
    from balloonjax.io import files, report
    from balloonjax.studies import stability

    cfg = api.with_stability(api.load(args.config, steady_only=True))
    out = files.ensure_dir(args.out if args.out is not None else cfg.out_dir)
    n = stability.steady_axes(cfg.sweep).n_scenarios
    print(
        f"{cfg.source}: linearising about {n} steady winds -> {out} ({_compiling(stability.COMPILE_FIRST_S)})",
        flush=True,
    )
    bar = _Progress(not args.no_progress, n, 1, unit="wind", desc="steady winds")
    ds = api.run_stability(cfg, on_compiled=bar.compiled, on_points=lambda k: bar(k, False))
    bar.close()
    report.write_stability(cfg, ds, out)
    growing = int(ds["any_growing"].sum())
    low = int(((ds["least_damped_zeta"] < ds.attrs["zeta_min"]) & (ds["least_damped_zeta"] >= 0)).sum())
    failed = int((ds["converged"] == 0).sum())
    print(
        f"done: {n} winds, {growing} with a growing mode, {low} more damped below zeta_min = "
        f"{ds.attrs['zeta_min']:g}, {failed} not converged -> {out / 'summary.md'}{_page(args, out)}"
    )
    return 0


def _cmd_calibrate(args) -> int:
    from balloonjax import api
    from balloonjax.io import files, report
    from balloonjax.studies import calibration

    cfg = api.load(args.config, steady_only=True)  # (refused still when a peak target or a series steps in time)
    if cfg.calibration is None:
        raise CliError(f"{cfg.source}: no [calibration] table ([[calibration.free]], [[calibration.target]])")
    out = files.ensure_dir(args.out if args.out is not None else cfg.out_dir)
    c = cfg.calibration
    print(
        f"{cfg.source}: {len(c.free)} free parameters, {len(c.targets)} targets, {len(c.series)} series, "
        f"{c.starts} starts -> {out} ({_compiling(calibration.compile_first_s(c))})",
        flush=True,
    )
    bar = _StartBar(not args.no_progress, c.starts)
    result = api.run_calibration(cfg, on_start=lambda k, cost: bar(1, False), on_step=bar.step)
    bar.close()
    report.write_calibration(cfg, result, out)
    print(
        f"done: cost {result.cost_before:.4g} -> {result.cost_after:.4g}"
        + (
            f"; at a bound: {', '.join(n for n, b in zip(result.names, result.at_bound, strict=True) if b)}"
            if result.at_bound.any()
            else ""
        )
        + (f"; {len(result.unidentified)} parameter combination(s) not identified" if result.unidentified else "")
        + f" -> {out / 'summary.md'}{_page(args, out)}"
    )
    return 0


def _cmd_validate(args) -> int:
    from balloonjax.io import results
    from balloonjax.studies import validation

    runs = Path(args.runs)
    found = {}
    for name in validation.PRESETS:
        path = runs / f"paper_{name}" / "results.nc"
        if not path.exists():
            raise CliError(f"{path}: missing; run balloonjax sweep sweeps/paper_{name}.toml --out {path.parent}")
        found[name] = results.open_results(path)
    print(validation.markdown(found), end="")
    return 0


COMMANDS = {
    "climate": _cmd_climate,
    "simulate": _cmd_simulate,
    "sweep": _cmd_sweep,
    "export": _cmd_export,
    "sensitivity": _cmd_sensitivity,
    "stability": _cmd_stability,
    "calibrate": _cmd_calibrate,
    "validate": _cmd_validate,
    "report": _cmd_report,
}


# the options of `simulate` set these fields: its errors name the option the user typed
_SIMULATE_FLAGS = {
    "output_dt_s": "--output-dt",
    "duration_s": "--duration",
    "vertical_m_s": "--updraft",
    "wind_m_s": "--wind",
    "speed_m_s": "--wind",
    "start_s": "--start",
    "ramp_s": "--ramp",
    "dt_s": "--dt",
}


def _as_flags(message: str, command: str) -> str:
    if command != "simulate":
        return message
    for field, flag in _SIMULATE_FLAGS.items():
        message = re.sub(rf"(WindParams\.)?\b{field}\b", f"{flag} ({field})", message, count=1)
    return message


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = _parser().parse_args(argv)
    from balloonjax.solve.devices import use_compilation_cache, use_cpu_cores  # before JAX starts its backend

    use_cpu_cores()  # one CPU device per core; --devices picks how many of them a sweep uses
    args.cache_dir = None if getattr(args, "no_cache", False) else use_compilation_cache()
    try:
        return COMMANDS[args.command](args)
    except UserError as e:
        if getattr(args, "debug", False):
            raise
        print(f"balloonjax: error: {_as_flags(str(e), args.command)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("balloonjax: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
