"""Wind-field grids: expansion, one compiled ``jit(vmap(...))`` call per chunk, metrics, outputs.

The grid (speed x ramp x vertical) is expanded on the host, deterministically (C order). Each
scenario starts from the shared windless equilibrium; chunks are sized from a memory budget,
padded to a fixed size (one compilation) and saved atomically, so an interrupted sweep resumes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from balloonjax.model import dynamics

from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm
from balloonjax.io.config import SweepConfig

STATUS = ("ok", "nan", "diverged")

# metric name -> (unit, description); every one is a variable of results.nc
METRICS = {
    "peak_main_tension_n": ("N", "peak main-node (knot) tension"),
    "steady_main_tension_n": ("N", "mean main-node tension over the steady window"),
    "peak_anchor_tension_n": ("N", "peak winch reaction"),
    "steady_anchor_tension_n": ("N", "mean winch reaction over the steady window"),
    "max_offset_m": ("m", "largest downwind offset of the knot from its windless position"),
    "min_offset_m": ("m", "most upwind (negative) offset of the knot"),
    "peak_abs_offset_m": ("m", "largest |horizontal offset| of the knot"),
    "steady_offset_m": ("m", "mean downwind knot offset over the steady window"),
    "min_knot_height_m": ("m", "lowest knot (main node) height"),
    "steady_knot_height_m": ("m", "mean knot height over the steady window"),
    "min_clearance_m": ("m", "lowest point of the cable nodes, knot and hull bottom"),
    "max_pitch_excursion_deg": ("deg", "max |theta - theta0|"),
    "steady_pitch_deg": ("deg", "mean pitch over the steady window"),
    "peak_rate_deg_s": ("deg/s", "peak |omega|"),
    "settling_time_s": ("s", "last time the main-node tension is outside the settle band of its steady value"),
    "pivot_switch": ("1", "rotation point used: 0 only P, 1 P1 (beta < beta1), 2 P2, 3 both"),
    "any_slack": ("1", "1 if any cable segment went slack"),
    "ground_contact": ("1", "1 if any cable node, the knot or the hull reached y <= 0"),
    "status": ("1", "0 ok, 1 nan (non-finite state), 2 diverged (runaway tension or position)"),
    "first_bad_time_s": ("s", "first time of non-finite or runaway state (inf if none)"),
}
HISTORY_FIELDS = (
    "main_tension_n",
    "anchor_tension_n",
    "pitch_rad",
    "knot_x_downwind_m",
    "knot_y_m",
    "rate_rad_s",
    "wind_x_m_s",
    "wind_y_m_s",
)


def grid(cfg: SweepConfig) -> np.ndarray:
    """(n_scenarios, 3) rows of (speed_m_s, ramp value, vertical_m_s), C order over cfg.axes."""
    mesh = np.meshgrid(*[np.asarray(a.values, dtype=float) for a in cfg.axes], indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=-1)


def ramp_seconds(cfg: SweepConfig, speed, ramp, vertical):
    """Ramp duration [s]: the axis value, or |amplitude| / rate (amplitude = |(speed, vertical)|)."""
    if not cfg.ramp_is_rate:
        return ramp
    amp = jnp.sqrt(speed**2 + vertical**2)
    return jnp.where(amp > 0, amp / ramp, 1.0)


def sim_config(cfg: SweepConfig) -> sm.SimConfig:
    return sm.SimConfig(dt_s=cfg.dt_s, duration_s=cfg.duration_s, output_dt_s=cfg.output_dt_s, unroll=cfg.unroll)


def scenario_params(cfg: SweepConfig, speed, ramp, vertical):
    base = cfg.params
    wind = dataclasses.replace(
        base.wind,
        speed_m_s=speed,
        vertical_m_s=vertical,
        start_s=cfg.start_s,
        ramp_s=ramp_seconds(cfg, speed, ramp, vertical),
        smooth_ramp=cfg.smooth_ramp,
        shear_exponent=cfg.shear_exponent,
    )
    return base.replace(wind=wind)


def scenario_metrics(cfg: SweepConfig, y0: dynamics.State, speed, ramp, vertical):
    """Simulate one scenario and reduce it on device: (metrics dict, decimated history, final nodes)."""
    p = scenario_params(cfg, speed, ramp, vertical)
    scfg = sim_config(cfg)
    y_final, s, fr = sm.simulate(p, scfg, y0)
    t = jnp.asarray(scfg.times_s())
    steady = t >= t[-1] - cfg.steady_window_s

    def steady_mean(x):
        return jnp.sum(jnp.where(steady, x, 0.0)) / jnp.sum(steady)

    offset = -(fr.knot_pos_m[:, 0] - fr.knot_pos_m[0, 0])
    t_steady = steady_mean(fr.main_tension_n)
    outside = jnp.abs(fr.main_tension_n - t_steady) > cfg.settle_band * jnp.abs(t_steady)
    nonfinite = jnp.isfinite(s.first_nonfinite_s)
    runaway = jnp.isfinite(s.first_runaway_s)
    metrics = {
        "peak_main_tension_n": s.max_main_tension_n,
        "steady_main_tension_n": t_steady,
        "peak_anchor_tension_n": s.max_anchor_tension_n,
        "steady_anchor_tension_n": steady_mean(fr.anchor_tension_n),
        "max_offset_m": s.max_offset_m,
        "min_offset_m": s.min_offset_m,
        "peak_abs_offset_m": jnp.maximum(jnp.abs(s.max_offset_m), jnp.abs(s.min_offset_m)),
        "steady_offset_m": steady_mean(offset),
        "min_knot_height_m": s.min_knot_height_m,
        "steady_knot_height_m": steady_mean(fr.knot_pos_m[:, 1]),
        "min_clearance_m": s.min_clearance_m,
        "max_pitch_excursion_deg": jnp.rad2deg(s.max_pitch_excursion_rad),
        "steady_pitch_deg": jnp.rad2deg(steady_mean(fr.pitch_rad)),
        "peak_rate_deg_s": jnp.rad2deg(s.max_abs_rate_rad_s),
        "settling_time_s": jnp.max(jnp.where(outside, t, 0.0)),
        "pivot_switch": s.any_p1.astype(jnp.float64) + 2.0 * s.any_p2.astype(jnp.float64),
        "any_slack": s.any_slack.astype(jnp.float64),
        "ground_contact": (s.min_clearance_m <= 0.0).astype(jnp.float64),
        "status": jnp.where(nonfinite, 1.0, jnp.where(runaway, 2.0, 0.0)),
        "first_bad_time_s": jnp.minimum(s.first_nonfinite_s, s.first_runaway_s),
    }
    history = {
        "main_tension_n": fr.main_tension_n,
        "anchor_tension_n": fr.anchor_tension_n,
        "pitch_rad": fr.pitch_rad,
        "knot_x_downwind_m": -fr.knot_pos_m[:, 0],
        "knot_y_m": fr.knot_pos_m[:, 1],
        "rate_rad_s": fr.rate_rad_s,
        "wind_x_m_s": -fr.wind_m_s[:, 0],
        "wind_y_m_s": fr.wind_m_s[:, 1],
    }
    return metrics, history, dynamics.node_positions(p, y_final)


def batched_runner(cfg: SweepConfig, devices=None, block: int | None = None):
    """``jit(vmap(scenario_metrics))`` over (speed, ramp, vertical) with a shared start state, split
    over ``devices`` and vmapped ``block`` scenarios at a time on each (default: cache-sized on CPU,
    :func:`balloonjax.devices.blocked_vmap`)."""
    from balloonjax.solve.devices import blocked_vmap

    y0 = equilibrium.polished_windless_state(cfg.params)
    return jax.jit(blocked_vmap(lambda a, b, c: scenario_metrics(cfg, y0, a, b, c), devices, block))


def bytes_per_scenario(cfg: SweepConfig) -> int:
    """Rough device memory per scenario: stacked frames (Diagnostics + history) and the state
    with its RK4 stages and temporaries (x 64)."""
    frames = (sim_config(cfg).n_saves + 1) * (16 + len(HISTORY_FIELDS))
    state = 6 + 4 * cfg.params.cable.n_segments
    return 8 * (frames + 64 * state)


NOMINAL_US_PER_SCENARIO_STEP = 0.11  # per cable segment and core: the benchmark grid, n = 10, monitor on (RESULTS.md, Xeon 2.6 GHz)
MAX_AUTO_CHUNK = 512  # for progress and checkpoints: the cost per scenario is flat in the chunk (devices.BLOCK_PER_DEVICE)


def estimate(cfg: SweepConfig, size: int, n_devices: int = 1) -> tuple[float, float]:
    """(device memory per chunk [MB], rough CPU run time [s] on ``n_devices`` cores) before anything compiles."""
    steps = sim_config(cfg).n_steps * cfg.n_scenarios
    seconds = steps * NOMINAL_US_PER_SCENARIO_STEP * cfg.params.cable.n_segments * 1e-6 / n_devices
    return size * bytes_per_scenario(cfg) / 2**20, seconds


def chunk_size(cfg: SweepConfig) -> int:
    """Scenarios per compiled call: the override, else what fits the memory budget, at most
    MAX_AUTO_CHUNK (several chunks also give progress updates and resumable checkpoints)."""
    if cfg.chunk_size is not None:
        return min(cfg.chunk_size, cfg.n_scenarios)
    fit = int(cfg.memory_budget_mb * 2**20 // bytes_per_scenario(cfg))
    return max(1, min(cfg.n_scenarios, fit, MAX_AUTO_CHUNK))


# ---- chunk store (atomic, resumable) --------------------------------------------------------


class ChunkStore:
    """``out/chunks/chunk_XXXXX.npz`` files + ``manifest.json`` keyed by the config hash."""

    def __init__(self, out_dir: Path, cfg: SweepConfig, size: int, overwrite: bool):
        from balloonjax.io import files as io

        self.dir = io.ensure_dir(Path(out_dir) / "chunks")
        self.size = size
        self.n_chunks = math.ceil(cfg.n_scenarios / size)
        manifest = {
            "config_hash": cfg.config_hash(),
            "chunk_size": size,
            "n_scenarios": cfg.n_scenarios,
            "n_chunks": self.n_chunks,
        }
        path = self.dir / "manifest.json"
        if path.exists():
            old = json.loads(path.read_text())
            if old != manifest:
                if not overwrite:
                    from balloonjax.io.config import ConfigError

                    what = (
                        "a different config"
                        if old.get("config_hash") != manifest["config_hash"]
                        else "a different chunk size"
                    )
                    raise ConfigError(
                        f"{out_dir}: holds results of {what} (hash {old.get('config_hash')}, "
                        f"chunk size {old.get('chunk_size')}); use --overwrite or another --out"
                    )
                for f in self.dir.glob("chunk_*.npz"):
                    f.unlink()
        io.atomic_write_text(path, json.dumps(manifest, indent=2) + "\n")

    def path(self, i: int) -> Path:
        return self.dir / f"chunk_{i:05d}.npz"

    def done(self, i: int) -> bool:
        return self.path(i).exists()

    def save(self, i: int, arrays: dict[str, np.ndarray]) -> None:
        import io as _io

        from balloonjax.io import files as io

        buf = _io.BytesIO()
        np.savez(buf, **arrays)
        io.atomic_write_bytes(self.path(i), buf.getvalue())

    def load(self, i: int) -> dict[str, np.ndarray]:
        with np.load(self.path(i)) as z:
            return {k: z[k] for k in z.files}


def _flatten(metrics, history, nodes) -> dict[str, np.ndarray]:
    out = {f"m_{k}": np.asarray(v) for k, v in metrics.items()}
    out.update({f"h_{k}": np.asarray(v) for k, v in history.items()})
    out["nodes"] = np.asarray(nodes)
    return out


class _StopFlag:
    """SIGINT/SIGTERM set a flag: the running chunk finishes and is saved, then the sweep stops."""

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
        if self.stop:  # second signal: stop now
            raise KeyboardInterrupt
        self.stop = True

    def __exit__(self, *exc):
        for sig, h in self._old.items():
            signal.signal(sig, h)


class SweepInterrupted(Exception):
    """The sweep stopped on a signal after saving ``done`` of ``total`` chunks."""


def compute(
    cfg: SweepConfig,
    *,
    out_dir: Path | None = None,
    overwrite: bool = False,
    progress: bool = True,
    chunk: int | None = None,
    devices: int | None = None,
) -> dict[str, np.ndarray]:
    """Run (or resume) the grid; returns flat arrays over scenarios (C order of the grid).

    Each chunk is split over ``devices`` devices (default: all of the default backend's, see
    :mod:`balloonjax.devices`); results do not depend on the split.
    """
    from balloonjax.solve.devices import batch_devices, shard_batch

    rows = grid(cfg)
    size = chunk if chunk is not None else chunk_size(cfg)
    devs = batch_devices(devices)
    padded = math.ceil(size / len(devs)) * len(devs)  # every device gets the same share
    n_chunks = math.ceil(len(rows) / size)
    store = ChunkStore(out_dir, cfg, size, overwrite) if out_dir is not None else None
    runner = None
    results: list[dict[str, np.ndarray] | None] = [None] * n_chunks
    bar = _progress(progress, len(rows), n_chunks)
    with _StopFlag() as flag:
        for i in range(n_chunks):
            lo, hi = i * size, min((i + 1) * size, len(rows))
            if store is not None and store.done(i):
                results[i] = store.load(i)
                bar.update(hi - lo, resumed=True)
                continue
            if flag.stop:
                bar.close()
                raise SweepInterrupted(
                    f"interrupted: {sum(r is not None for r in results)} of {n_chunks} "
                    f"chunks saved in {out_dir}; run the same command again to resume"
                )
            if runner is None:
                runner = batched_runner(cfg, devs)
            block = rows[lo:hi]
            pad = np.concatenate([block, np.repeat(block[-1:], padded - len(block), axis=0)])
            out = _flatten(*runner(*shard_batch([pad[:, k] for k in range(3)], devs)))
            out = {k: v[: hi - lo] for k, v in out.items()}
            if store is not None:
                store.save(i, out)
            results[i] = out
            bar.update(hi - lo)
    bar.close()
    return {k: np.concatenate([r[k] for r in results]) for k in results[0]}


class _progress:
    """tqdm bar over scenarios (chunks, scenarios/s, ETA); silent when disabled."""

    def __init__(self, enabled: bool, total: int, n_chunks: int):
        self.bar = None
        self.t0 = time.perf_counter()
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="scen", desc=f"sweep ({n_chunks} chunks)", mininterval=1.0)

    def update(self, n: int, resumed: bool = False):
        if self.bar is not None:
            self.bar.update(n)
            if resumed:
                self.bar.set_postfix_str("resumed chunk")

    def close(self):
        if self.bar is not None:
            self.bar.close()


def to_dataset(cfg: SweepConfig, flat: dict[str, np.ndarray]) -> xr.Dataset:
    """Labelled results: dims = grid axes; metrics with units; histories over time; final cable shape."""
    import balloonjax

    dims = [a.name for a in cfg.axes]
    shape = cfg.shape
    coords = {a.name: (a.name, np.asarray(a.values), {"units": _unit(a.name)}) for a in cfg.axes}
    coords["time_s"] = ("time_s", sim_config(cfg).times_s(), {"units": "s"})
    coords["node"] = ("node", np.arange(cfg.params.cable.n_segments + 1), {"description": "0 winch .. n knot"})
    data = {}
    for k, (unit, desc) in METRICS.items():
        data[k] = (dims, flat[f"m_{k}"].reshape(shape), {"units": unit, "description": desc})
    for k in HISTORY_FIELDS:
        data[f"history_{k}"] = (
            dims + ["time_s"],
            flat[f"h_{k}"].reshape(shape + (-1,)),
            {"units": _unit(k), "description": f"decimated time history of {k}"},
        )
    nodes = flat["nodes"].reshape(shape + flat["nodes"].shape[1:])
    data["final_node_x_m"] = (dims + ["node"], nodes[..., 0], {"units": "m", "description": "final cable x (upwind +)"})
    data["final_node_y_m"] = (dims + ["node"], nodes[..., 1], {"units": "m", "description": "final cable height"})
    attrs = {
        "title": "balloonjax wind-field sweep",
        "sweep_file": cfg.source,
        "sweep_toml": cfg.text,
        "config_hash": cfg.config_hash(),
        "system": cfg.system,
        "dt_s": cfg.dt_s,
        "duration_s": cfg.duration_s,
        "steady_window_s": cfg.steady_window_s,
        "versions": json.dumps(_versions()),
        "balloonjax_version": balloonjax.__version__,
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _unit(name: str) -> str:
    for suffix, unit in (
        ("_m_s2", "m/s^2"),
        ("_m_s", "m/s"),
        ("_rad_s", "rad/s"),
        ("_rad", "rad"),
        ("_deg", "deg"),
        ("_n", "N"),
        ("_m", "m"),
        ("_s", "s"),
    ):
        if name.endswith(suffix):
            return unit
    return "1"


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {}
    for pkg in ("balloonjax", "jax", "jaxlib", "numpy", "optimistix", "xarray", "scipy"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "missing"
    return out


def run_sweep(
    config: SweepConfig | str | Path,
    *,
    out_dir: Path | None = None,
    progress: bool = False,
    chunk: int | None = None,
    overwrite: bool = False,
    devices: int | None = None,
) -> xr.Dataset:
    """Python API: run a sweep (a SweepConfig or a TOML path) and return the labelled Dataset with
    risk classes. With ``out_dir`` finished chunks are stored there and a rerun resumes."""
    from balloonjax.io import config as C
    from balloonjax.studies import risk

    cfg = config if isinstance(config, SweepConfig) else C.load(config)
    flat = compute(cfg, out_dir=out_dir, overwrite=overwrite, progress=progress, chunk=chunk, devices=devices)
    return risk.classify(to_dataset(cfg, flat), cfg.risk)


def cli_sweep(args) -> int:
    """``balloonjax sweep FILE``: run, then write results.nc, risk_table.csv, summary.md, plots."""
    from balloonjax.io import config as C
    from balloonjax.io import files as io, report

    cfg = C.load(args.config)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise C.ConfigError(f"--chunk-size = {args.chunk_size}: must be an integer >= 1")
    out = io.ensure_dir(args.out if args.out is not None else cfg.out_dir)
    size = args.chunk_size if args.chunk_size is not None else chunk_size(cfg)
    from balloonjax.solve.devices import batch_devices

    n_dev = len(batch_devices(args.devices))
    mem_mb, eta_s = estimate(cfg, size, n_dev)
    print(
        f"{cfg.source}: {cfg.n_scenarios} scenarios {cfg.shape} x {cfg.duration_s:g} s at dt "
        f"{cfg.dt_s:g} s, {math.ceil(cfg.n_scenarios / size)} chunk(s) of {size} (~{mem_mb:.0f} MB each) "
        f"on {n_dev} {jax.default_backend()} device(s), estimated ~{f'{eta_s:.0f} s' if eta_s < 90 else f'{eta_s / 60:.1f} min'} "
        f"+ compilation -> {out}",
        flush=True,
    )
    t0 = time.perf_counter()
    try:
        ds = run_sweep(
            cfg, out_dir=out, progress=not args.no_progress, chunk=size, overwrite=args.overwrite, devices=args.devices
        )
    except SweepInterrupted as e:
        print(f"balloonjax: {e}")
        return 130
    wall = time.perf_counter() - t0
    ds.attrs["wall_time_s"] = wall
    report.write_all(cfg, ds, out)
    counts = {c: int((ds["risk_class"] == i).sum()) for i, c in enumerate(("safe", "caution", "unsafe", "unknown"))}
    print(f"done in {wall:.1f} s ({cfg.n_scenarios / wall:.2f} scenarios/s): {counts}; see {out / 'summary.md'}")
    return 0
