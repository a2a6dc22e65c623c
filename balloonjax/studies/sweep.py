"""Scenario grids over any parameter: axes, one compiled ``jit(vmap(...))`` call per chunk, metrics.

Pure: a :class:`SweepSpec` in, flat arrays or a labelled ``xarray.Dataset`` out; nothing here touches a
file. An axis names a field path of :class:`~balloonjax.model.params.Params` (``wind.speed_m_s``,
``balloon.ref_area_m2``, ``cable.length_m``, ...) and its values; each scenario's parameters are the
base parameters with those fields replaced (:func:`~balloonjax.model.params.replace_paths`). The grid
is expanded on the host, deterministically (C order over the axes). Chunks are padded to one size
(one compilation); a caller may pass a store (finished chunks are saved and skipped on resume), a
progress callback and a stop predicate (``io.store``, the CLI).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from balloonjax.model import dynamics, turbulence
from balloonjax.model.params import Params, replace_paths
from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm
from balloonjax.solve.devices import batch_devices, blocked_vmap, shard_batch
from balloonjax.studies import climate as C
from balloonjax.studies import labels

# Axes that are not fields: ``wind.ramp_rate_m_s2`` sets wind.ramp_s = |(speed, vertical)| / rate.
RAMP_RATE = "wind.ramp_rate_m_s2"
# a Latin-hypercube sample of assumptions: the axis value is the sample's index into SweepSpec.samples
SAMPLE_AXIS = "assumption.sample"
DERIVED_AXES = (RAMP_RATE, SAMPLE_AXIS)


@dataclasses.dataclass(frozen=True)
class Axis:
    """One grid axis: a parameter ``path`` and its ``values`` (the Dataset dimension is :attr:`dim`)."""

    path: str
    values: tuple[float, ...]

    @property
    def dim(self) -> str:
        return labels.dim_name(self.path)


@dataclasses.dataclass(frozen=True)
class MetricSettings:
    """How a history is reduced: the steady window (last ``steady_window_s`` seconds) and the settling band
    (relative, of the steady main-node tension)."""

    steady_window_s: float
    settle_band: float = 0.02

    @classmethod
    def default(cls, duration_s: float) -> MetricSettings:
        """A file's [metrics] without keys: the steady window is the run's last tenth."""
        return cls(steady_window_s=duration_s / 10)


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """Everything that determines a sweep's results: the base parameters, integration, axes, metrics.

    ``chunk_size`` (None: from ``memory_budget_mb``) only sets how the grid is cut into compiled calls.
    """

    system: str
    params: Params
    sim: sm.SimConfig
    axes: tuple[Axis, ...]
    metrics: MetricSettings
    chunk_size: int | None = None
    memory_budget_mb: float = 2048.0
    samples: tuple[tuple[str, tuple[float, ...]], ...] = ()  # SAMPLE_AXIS: each field's value per sample
    # a site's [fatigue]: each chunk counts its tension histories' cycles where it runs (docs/model.md §22)
    fatigue: C.FatigueCount | None = None

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(a.dim for a in self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def n_scenarios(self) -> int:
        return int(np.prod(self.shape))

    @property
    def shares_start_state(self) -> bool:
        """True when only the wind varies: every scenario then starts from one windless equilibrium."""
        return all(a.path.startswith("wind.") for a in self.axes)

    def axis(self, path: str) -> Axis | None:
        return next((a for a in self.axes if a.path == path), None)

    def config_hash(self) -> str:
        """Hash of everything that changes the simulated chunks (not chunking: changing it reuses nothing,
        the store checks the chunk size itself)."""
        d = {
            "system": self.system,
            "sim": dataclasses.asdict(self.sim),
            "axes": [(a.path, a.values) for a in self.axes],
            "metrics": dataclasses.asdict(self.metrics),
            "arrays": [*METRICS, *HISTORY_FIELDS],  # what a chunk holds: a store of another layout is not reused
            "params": _params_fingerprint(self.params),
            **({"samples": [list(s) for s in self.samples]} if self.samples else {}),
            **({"fatigue": dataclasses.asdict(self.fatigue)} if self.fatigue is not None else {}),
        }
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _params_fingerprint(p: Params) -> str:
    leaves, tree = jax.tree_util.tree_flatten(p)
    parts = [str(tree)] + [np.asarray(x, dtype=float).tobytes().hex() for x in leaves]
    return hashlib.sha256("|".join(parts).encode()).hexdigest()


# metric name -> description; units follow the name's suffix (labels.unit)
METRICS = {
    "peak_main_tension_n": "peak main-node (knot) tension",
    "steady_main_tension_n": "mean main-node tension over the steady window",
    "peak_anchor_tension_n": "peak winch reaction",
    "steady_anchor_tension_n": "mean winch reaction over the steady window",
    "max_offset_m": "largest downwind offset of the knot from its windless position",
    "min_offset_m": "most upwind (negative) offset of the knot",
    "peak_abs_offset_m": "largest |horizontal offset| of the knot",
    "steady_offset_m": "mean downwind knot offset over the steady window",
    "min_knot_height_m": "lowest knot (main node) height",
    "steady_knot_height_m": "mean knot height over the steady window",
    "min_system_height_m": "height of the lowest point of the whole system: cable nodes, knot and hull bottom",
    "max_pitch_excursion_deg": "max |theta - theta0|",
    "steady_pitch_deg": "mean pitch over the steady window",
    "peak_rate_deg_s": "peak |omega|",
    "settling_time_s": "last time the main-node tension is outside the settle band of its steady value (NaN under "
    "turbulence)",
    "pivot_switch": "rotation point used: 0 only P, 1 P1 (beta < beta1), 2 P2, 3 both",
    "any_slack": "1 if any cable segment went slack",
    "min_segment_tension_n": "smallest tension of any cable segment at any time (0: slack)",
    "slack_time_s": "time the tether spent slack (a segment without tension)",
    "slack_episodes": "times the tether went slack",
    "snap_events": "re-tautenings followed by a tension above snap_factor x net lift within snap_window_s",
    "max_snap_tension_n": "largest segment tension within snap_window_s of a re-tautening (0: none)",
    "ground_contact": "1 if any cable node, the knot or the hull reached y <= 0",
    "max_error_estimate": "implicit step: largest per-step tension error estimate / net lift (rk4: 0, §19)",
    "rerun": "1 if the implicit run was not ok (over the tolerance, non-finite or runaway) and was re-run with RK4",
    "status": sm.Status.describe(),
    "first_bad_time_s": "first time of non-finite or runaway state (inf if none)",
}
HISTORY_FIELDS = (  # the run's histories a sweep keeps (solve.simulate.HISTORIES: names, units, meaning)
    "main_tension_n",
    "anchor_tension_n",
    "pitch_deg",
    "knot_x_downwind_m",
    "knot_y_m",
    "rate_deg_s",
    "wind_x_m_s",
    "wind_y_m_s",
)


def history_description(name: str) -> str:
    return f"decimated time history: {sm.HISTORIES[name][0]}"


def grid(spec: SweepSpec) -> np.ndarray:
    """(n_scenarios, n_axes) rows of axis values, C order over spec.axes."""
    mesh = np.meshgrid(*[np.asarray(a.values, dtype=float) for a in spec.axes], indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=-1)


def axis_changes(spec: SweepSpec, path: str, value) -> dict:
    """The fields an axis value sets: its own, or for SAMPLE_AXIS every sampled field's value of that
    sample (traceable: the index may be a tracer)."""
    if path != SAMPLE_AXIS:
        return {path: value}
    i = jnp.asarray(value).astype(jnp.int32)
    return {field: jnp.asarray(vals, dtype=jnp.float64)[i] for field, vals in spec.samples}


def scenario_params(spec: SweepSpec, values) -> Params:
    """The base parameters with each axis' field set to this scenario's value (traceable)."""
    changes = {}
    for a, v in zip(spec.axes, values, strict=True):
        if a.path != RAMP_RATE:
            changes.update(axis_changes(spec, a.path, v))
    p = replace_paths(spec.params, changes)
    for a, rate in zip(spec.axes, values, strict=True):
        if a.path == RAMP_RATE:  # ramp duration [s] = |amplitude| / rate, amplitude = |(speed, vertical)|
            amp = jnp.sqrt(p.wind.speed_m_s**2 + p.wind.vertical_m_s**2)
            p = replace_paths(p, {"wind.ramp_s": jnp.where(amp > 0, amp / rate, 1.0)})
    return p


def scenario_metrics(spec: SweepSpec, y0: dynamics.State | None, values):
    """Simulate one scenario and reduce it on device: (metrics dict, decimated history, final nodes).

    ``y0`` None: the scenario's own windless equilibrium (design axes change it)."""
    p = scenario_params(spec, values)
    y_final, s, fr = sm.simulate(p, spec.sim, y0)
    history = sm.history(fr, HISTORY_FIELDS)
    metrics = run_metrics(s, history, spec.sim.times_s(), spec.metrics, p.wind.turbulence != "none")
    return metrics, history, dynamics.node_positions(p, y_final)


def run_metrics(s, history: dict, times_s, settings: MetricSettings, turbulent: bool) -> dict:
    """The METRICS of one run from its Summary ``s`` (its fields as attributes) and its histories
    (HISTORY_FIELDS at ``times_s``): the one reduction of every sweep's scenarios and of ``balloonjax
    simulate``'s summary.json. Traceable; NumPy arrays in give the same values."""
    t = jnp.asarray(times_s)
    steady = t >= t[-1] - settings.steady_window_s

    def steady_mean(x):
        return jnp.sum(jnp.where(steady, x, 0.0)) / jnp.sum(steady).astype(jnp.float64)

    x = history["knot_x_downwind_m"]
    t_steady = steady_mean(history["main_tension_n"])
    outside = jnp.abs(history["main_tension_n"] - t_steady) > settings.settle_band * jnp.abs(t_steady)
    return {
        "peak_main_tension_n": s.max_main_tension_n,
        "steady_main_tension_n": t_steady,
        "peak_anchor_tension_n": s.max_anchor_tension_n,
        "steady_anchor_tension_n": steady_mean(history["anchor_tension_n"]),
        "max_offset_m": s.max_offset_m,
        "min_offset_m": s.min_offset_m,
        "peak_abs_offset_m": jnp.maximum(jnp.abs(s.max_offset_m), jnp.abs(s.min_offset_m)),
        "steady_offset_m": steady_mean(x - x[0]),
        "min_knot_height_m": s.min_knot_height_m,
        "steady_knot_height_m": steady_mean(history["knot_y_m"]),
        "min_system_height_m": s.min_system_height_m,
        "max_pitch_excursion_deg": jnp.rad2deg(s.max_pitch_excursion_rad),
        "steady_pitch_deg": steady_mean(history["pitch_deg"]),
        "peak_rate_deg_s": jnp.rad2deg(s.max_abs_rate_rad_s),
        # a turbulent tension never settles into a band: no settling time there (NaN)
        "settling_time_s": jnp.max(jnp.where(outside, t, 0.0)) if not turbulent else jnp.nan,
        "pivot_switch": jnp.asarray(s.any_p1, jnp.float64) + 2.0 * jnp.asarray(s.any_p2, jnp.float64),
        "any_slack": jnp.asarray(s.any_slack, jnp.float64),
        "min_segment_tension_n": s.min_segment_tension_n,
        "slack_time_s": s.slack_time_s,
        "slack_episodes": s.slack_episodes,
        "snap_events": s.snap_events,
        "max_snap_tension_n": s.max_snap_tension_n,
        "ground_contact": jnp.asarray(s.min_system_height_m <= 0.0, jnp.float64),
        "max_error_estimate": s.max_error_estimate,
        "rerun": jnp.zeros(()),  # set by ChunkRunner on the host
        "status": jnp.asarray(sm.status_code(s), jnp.float64),
        "first_bad_time_s": jnp.minimum(s.first_nonfinite_s, s.first_runaway_s),
    }


def batched_runner(spec: SweepSpec, devices=None, block: int | None = None):
    """``jit(vmap(scenario_metrics))`` over one array per axis, split over ``devices`` and vmapped ``block``
    scenarios at a time on each (default: cache-sized on CPU, :func:`~balloonjax.solve.devices.blocked_vmap`).

    When design axes change the start state, the runner takes the batched start states as a last
    argument (:func:`start_states`)."""
    if spec.shares_start_state:
        y0 = sm.windless_start(spec.params)
        return jax.jit(blocked_vmap(lambda *values: scenario_metrics(spec, y0, values), devices, block))
    return jax.jit(blocked_vmap(lambda *args: scenario_metrics(spec, args[-1], args[:-1]), devices, block))


def start_states(spec: SweepSpec):
    """``jit(vmap(...))``: each scenario's windless equilibrium from one array per axis (for design axes).

    Solved before the device split: inside ``shard_map`` lineax's linear solve in optimistix's Newton
    fails its pytree-structure check ("pytree does not match out_structure", seen with JAX 0.10)."""
    return jax.jit(jax.vmap(lambda *values: equilibrium.polished_windless_state(scenario_params(spec, values))))


def bytes_per_scenario(spec: SweepSpec) -> int:
    """Rough device memory per scenario: stacked frames (Diagnostics + history), the state with its
    RK4 stages and temporaries (x 64) and a turbulence field with its synthesis (§15)."""
    frames = (spec.sim.n_saves + 1) * (16 + len(HISTORY_FIELDS))
    state = 6 + 4 * spec.params.cable.n_segments
    n = spec.params.cable.n_segments
    field = turbulence.field_bytes(spec.params.wind, spec.sim.duration_s, n + 1)  # its synthesis needs ~4x
    if spec.sim.method != "rk4":  # the Newton factor carried between steps and its 18 JVP tangents
        state *= 2
    return 8 * (frames + 64 * state) + 4 * field


NOMINAL_US_PER_SCENARIO_STEP = (
    0.11  # per cable segment and core: the benchmark grid, n = 10, monitor on (RESULTS.md, Xeon 2.6 GHz)
)
IMPLICIT_STEP_COST = 3.4  # a TR-BDF2 step (jacobian_every = 20) against an RK4 step, n = 20-80 (benchmarks/IMPLICIT.md)
TURBULENCE_COST_FACTOR = 1.35  # a turbulent scenario-step against a clean ramp's (benchmarks/TURBULENCE_COST.md)
MAX_AUTO_CHUNK = 512  # for progress and checkpoints: past EFFICIENT_PER_DEVICE per device the cost per scenario is flat


# compile phase of a sweep's runner on 2 CPU cores (benchmarks/FIRST_RUN.md, the quick sweep, n = 10):
# tracing and XLA compilation the first time; loading the exported program and a cache hit after
COMPILE_FIRST_S = 15.0
COMPILE_CACHED_S = 1.0


def estimate(spec: SweepSpec, size: int, n_devices: int = 1) -> tuple[float, float]:
    """(device memory per chunk [MB], rough CPU run time [s] on ``n_devices`` cores) before anything compiles."""
    steps = spec.sim.n_steps * spec.n_scenarios
    seconds = steps * NOMINAL_US_PER_SCENARIO_STEP * spec.params.cable.n_segments * 1e-6 / n_devices
    if spec.sim.method != "rk4":
        seconds *= IMPLICIT_STEP_COST
    if spec.params.wind.turbulence != "none":
        seconds *= TURBULENCE_COST_FACTOR
    return size * bytes_per_scenario(spec) / 2**20, seconds


TARGET_CHUNK_S = 5.0  # default chunks run about this long: Ctrl-C waits at most that, then saves
EFFICIENT_PER_DEVICE = 64  # narrower vmapped batches cost more per scenario-step (benchmarks/README.md)
MAX_CHUNK_S = 30.0  # ... but a chunk widened to EFFICIENT_PER_DEVICE runs no longer than this


def chunk_size(spec: SweepSpec, n_devices: int = 1) -> int:
    """Scenarios per compiled call: the override, else what runs in about TARGET_CHUNK_S on
    ``n_devices`` (by :func:`estimate`; at least one scenario per device), widened to
    EFFICIENT_PER_DEVICE per device where such a chunk runs within MAX_CHUNK_S, within the memory
    budget, at most MAX_AUTO_CHUNK. Several chunks give progress updates, resumable checkpoints and
    an interrupt that stops within seconds; a batch of 18 scenarios per device costs 1.4x more per
    scenario-step than one of 64 (sweeps/turbulence_vertical.toml on the height-grid field: 175 s
    against 128 s end to end)."""
    if spec.chunk_size is not None:
        return min(spec.chunk_size, spec.n_scenarios)
    fit = int(spec.memory_budget_mb * 2**20 // bytes_per_scenario(spec))
    per_scenario_s = max(estimate(spec, 1, 1)[1] / spec.n_scenarios, 1e-9)
    quick = n_devices * max(1, int(TARGET_CHUNK_S / per_scenario_s))
    efficient = n_devices * min(EFFICIENT_PER_DEVICE, int(MAX_CHUNK_S / per_scenario_s))
    return max(1, min(spec.n_scenarios, fit, max(quick, efficient), MAX_AUTO_CHUNK))


RERUN_BLOCK = 8  # scenarios per compiled RK4 re-run call: a few per chunk are expected (§19)


class SweepInterrupted(Exception):
    """The sweep stopped on request after ``done`` of ``total`` chunks were finished (and stored)."""

    def __init__(self, done: int, total: int):
        super().__init__(f"interrupted after {done} of {total} chunks")
        self.done, self.total = done, total


def _flatten(metrics, history, nodes) -> dict[str, np.ndarray]:
    out = {f"m_{k}": np.asarray(v) for k, v in metrics.items()}
    out.update({f"h_{k}": np.asarray(v) for k, v in history.items()})
    out["nodes"] = np.asarray(nodes)
    return out


class ChunkRunner:
    """The sweep's compiled chunk program: a block of grid rows (at most ``size``) in, host arrays out.

    Every block is padded to one shape (``size`` rounded up to a multiple of the devices), so the
    program compiles once, ahead of the first block it runs; ``on_compiled(seconds)`` reports that
    phase. ``programs``: see :func:`compute`. A Dask worker keeps one per sweep and chunk size."""

    def __init__(self, spec: SweepSpec, size: int, devices=None, programs=None, on_compiled=None):
        self.spec, self.size, self.programs, self.on_compiled = spec, size, programs, on_compiled
        self.devices = devices
        self.devs = batch_devices(devices)
        self.padded = math.ceil(size / len(self.devs)) * len(self.devs)  # every device gets the same share
        self._runner = self._start = None
        self._reruns: dict[sm.SimConfig, ChunkRunner] = {}  # the RK4 re-runs' programs, by their config

    def __call__(self, block: np.ndarray) -> dict[str, np.ndarray]:
        pad = np.concatenate([block, np.repeat(block[-1:], self.padded - len(block), axis=0)])
        columns = [pad[:, k] for k in range(pad.shape[1])]
        compiling = self._runner is None
        if compiling:
            t0 = time.perf_counter()
            if not self.spec.shares_start_state:
                self._start = start_states(self.spec).lower(*columns).compile()
        if self._start is not None:
            columns.append(self._start(*columns))
        args = shard_batch(columns, self.devs)
        if compiling:
            self._runner = _compiled_runner(self.spec, self.devs, args, self.programs)
            if self.on_compiled is not None:
                self.on_compiled(time.perf_counter() - t0)
        out = _flatten(*self._runner(*args))
        out = {k: v[: len(block)] for k, v in out.items()}
        out = self._rerun_inaccurate(block, out) if self.spec.sim.method != "rk4" else out
        return out | chunk_fatigue(self.spec, out) if self.spec.fatigue is not None else out

    def _rerun_inaccurate(self, block: np.ndarray, out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Re-run with RK4 (:func:`~balloonjax.solve.simulate.fallback_config` at the smallest axial
        limit among them) the scenarios whose implicit run was not OK: flagged INACCURATE, or gone
        non-finite or runaway (a slack episode the one Newton step per stage could not follow, §19).
        Their ``max_error_estimate`` stays the implicit run's (why they were re-run; inf where it was
        not finite), ``rerun`` is 1, and the rest is RK4's, its status included."""
        bad = np.flatnonzero(out["m_status"] != sm.Status.OK)
        if bad.size == 0:
            return out
        out = {k: np.array(v) for k, v in out.items()}  # the device's buffers are read-only
        sims = [sm.fallback_config(scenario_params(self.spec, row), self.spec.sim) for row in block[bad]]
        sim = min(sims, key=lambda c: c.dt_s)
        runner = self._reruns.get(sim)
        if runner is None:
            size = min(RERUN_BLOCK, self.size)
            # (no fatigue count of its own: the chunk counts the re-run histories with the rest)
            runner = ChunkRunner(
                dataclasses.replace(self.spec, sim=sim, fatigue=None), size, self.devices, self.programs
            )
            self._reruns[sim] = runner
        estimate = out["m_max_error_estimate"][bad]
        estimate = np.where(np.isfinite(estimate), estimate, np.inf)
        for lo in range(0, bad.size, runner.size):
            rows = bad[lo : lo + runner.size]
            again = runner(block[rows])
            for k, v in again.items():
                out[k][rows] = v
        out["m_max_error_estimate"][bad] = estimate
        out["m_rerun"][bad] = 1.0
        return out


FATIGUE_HISTORIES = ("main_tension_n", "anchor_tension_n")  # the tensions a chunk counts cycles of


def chunk_fatigue(spec: SweepSpec, out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A chunk's rainflow counts, made where it ran: per scenario the damage per period and the
    range-mean histogram of each tension (``f_damage_*``, ``f_cycles_*``), so the site needs none of the
    histories and nothing it reads grows with the run length."""
    ok = out["m_status"] == sm.Status.OK
    counts = {}
    for name in FATIGUE_HISTORIES:
        dmg, hist = C.count_runs(spec.fatigue, spec.sim.times_s(), out[f"h_{name}"], ok)
        # the histogram in float32 (half-cycle counts times a period scale: 7 digits are plenty), half the bytes
        counts[f"f_damage_{name}"], counts[f"f_cycles_{name}"] = dmg, hist.astype(np.float32)
    return counts


def chunk_rows(spec: SweepSpec, size: int) -> list[tuple[int, int]]:
    """[lo, hi) grid rows of each chunk of ``size`` scenarios (the last one shorter)."""
    n = spec.n_scenarios
    return [(lo, min(lo + size, n)) for lo in range(0, n, size)]


def flat_shapes(spec: SweepSpec) -> dict[str, tuple[int, ...]]:
    """Shape per scenario of each array a chunk returns (``m_*`` metrics, ``h_*`` histories, ``nodes``)."""
    n_t = len(spec.sim.times_s())
    shapes = {f"m_{k}": () for k in METRICS}
    shapes.update({f"h_{k}": (n_t,) for k in HISTORY_FIELDS})
    shapes["nodes"] = (spec.params.cable.n_segments + 1, 2)
    if spec.fatigue is not None:
        bins = spec.fatigue.fatigue.range_bins
        shapes.update({f"f_damage_{k}": () for k in FATIGUE_HISTORIES})
        shapes.update({f"f_cycles_{k}": (bins, bins) for k in FATIGUE_HISTORIES})
    return shapes


def compute(
    spec: SweepSpec,
    *,
    chunk: int | None = None,
    devices: int | None = None,
    store=None,
    on_chunk: Callable[[int, bool], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_compiled: Callable[[float], None] | None = None,
    programs=None,
) -> dict[str, np.ndarray]:
    """Run the grid; returns flat arrays over scenarios (C order of the grid).

    Each chunk is split over ``devices`` devices (default: all of the default backend's); results do
    not depend on the split. ``store`` (``done(i)``, ``load(i)``, ``save(i, arrays)``) keeps finished
    chunks; ``on_chunk(n_scenarios, resumed)`` reports each chunk; when ``should_stop()`` turns true
    before a chunk starts, :class:`SweepInterrupted` is raised (the finished chunks are in the store).
    The runner is compiled ahead of the first chunk it runs (:class:`ChunkRunner`);
    ``on_compiled(seconds)`` reports that phase (a persistent compilation cache makes it short).
    ``programs`` (``key(...)``, ``load(key)``, ``save(key, exported)``) keeps the traced runner
    (``jax.export``) so that a rerun skips tracing too.
    """
    rows = grid(spec)
    size = chunk if chunk is not None else chunk_size(spec)
    run = ChunkRunner(spec, size, devices, programs, on_compiled)
    ranges = chunk_rows(spec, size)
    results: list[dict[str, np.ndarray] | None] = [None] * len(ranges)
    for i, (lo, hi) in enumerate(ranges):
        if store is not None and store.done(i):
            results[i] = store.load(i)
            if on_chunk is not None:
                on_chunk(hi - lo, True)
            continue
        if should_stop is not None and should_stop():
            raise SweepInterrupted(sum(r is not None for r in results), len(ranges))
        results[i] = run(rows[lo:hi])
        if store is not None:
            store.save(i, results[i])
        if on_chunk is not None:
            on_chunk(hi - lo, False)
    return {k: np.concatenate([r[k] for r in results]) for k in results[0]}


def _compiled_runner(spec: SweepSpec, devs, args, programs):
    """The batched runner compiled for ``args``' shapes; with ``programs``, traced only when no
    exported copy of it exists (the key names the sweep, the batch and the devices)."""
    if programs is None:
        return batched_runner(spec, devs).lower(*args).compile()
    key = programs.key("sweep-runner", spec.config_hash(), [np.shape(a) for a in args], [str(d) for d in devs])
    program = programs.load(key)
    if program is None:
        program = jax.export.export(batched_runner(spec, devs))(*args)
        programs.save(key, program)
    return jax.jit(program.call).lower(*args).compile()


def to_dataset(spec: SweepSpec, flat: dict[str, np.ndarray], attrs: dict | None = None) -> xr.Dataset:
    """Labelled results: dims = the axes; metrics with units; histories over time; final cable shape."""
    dims = list(spec.dims)
    shape = spec.shape
    coords = {a.dim: labels.axis_coord(a.path, a.values) for a in spec.axes}
    for field, vals in spec.samples:  # each sampled assumption's value along the sample axis
        coords[labels.sample_name(field)] = (
            labels.dim_name(SAMPLE_AXIS),
            np.asarray(vals),
            {"units": labels.unit(field), "parameter_path": field},
        )
    coords["time_s"] = labels.coord("time_s", spec.sim.times_s())
    coords["node"] = ("node", np.arange(spec.params.cable.n_segments + 1), {"description": "0 winch .. n knot"})
    data = {k: labels.variable(dims, flat[f"m_{k}"].reshape(shape), k, desc) for k, desc in METRICS.items()}
    dims_s, values_s, attrs_s = data["status"]
    data["status"] = (dims_s, values_s.astype(np.int8), {**attrs_s, **sm.Status.flag_attrs()})  # codes
    for k in HISTORY_FIELDS:
        data[f"history_{k}"] = labels.variable(
            dims + ["time_s"], flat[f"h_{k}"].reshape(shape + (-1,)), k, history_description(k)
        )
    nodes = flat["nodes"].reshape(shape + flat["nodes"].shape[1:])
    data["final_node_x_downwind_m"] = labels.variable(
        dims + ["node"], -nodes[..., 0], "final_node_x_downwind_m", "final cable x from the winch, downwind +"
    )
    data["final_node_y_m"] = labels.variable(dims + ["node"], nodes[..., 1], "final_node_y_m", "final cable height")
    if spec.fatigue is not None:
        data.update(_fatigue_variables(spec, flat, dims, coords))
    attrs = {
        "title": "balloonjax sweep",
        "config_hash": spec.config_hash(),
        "system": spec.system,
        "dt_s": spec.sim.dt_s,
        "duration_s": spec.sim.duration_s,
        "steady_window_s": spec.metrics.steady_window_s,
        **labels.provenance(),
        **(attrs or {}),
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _fatigue_variables(spec: SweepSpec, flat: dict, dims: list[str], coords: dict) -> dict:
    """The chunks' rainflow counts as variables; their attributes say how they were counted."""
    f = spec.fatigue
    how = f.settings()
    for axis, e in zip(("range", "mean"), f.edges(), strict=True):
        coords[f"fatigue_{axis}_bin"] = (
            f"fatigue_{axis}_bin",
            0.5 * (e[1:] + e[:-1]),
            {"units": "N", "description": f"tension {axis} bin centre"},
        )
    data = {}
    for k in FATIGUE_HISTORIES:
        data[f"fatigue_damage_{k}"] = (
            tuple(dims),
            flat[f"f_damage_{k}"].reshape(spec.shape),
            {"units": "1", "description": f"Miner sum of {k}'s rainflow cycles per period (NaN: not ok)", **how},
        )
        data[f"fatigue_cycles_{k}"] = (
            (*dims, "fatigue_range_bin", "fatigue_mean_bin"),
            flat[f"f_cycles_{k}"].reshape(spec.shape + flat[f"f_cycles_{k}"].shape[1:]),
            {
                "units": "1",
                "description": f"{k}'s rainflow cycles per period by range and mean bin",
                **how,
            },
        )
    return data


def grid_batches(
    rows: np.ndarray,
    size: int,
    one: Callable,
    *,
    on_compiled: Callable[[float], None] | None = None,
    on_points: Callable[[int], None] | None = None,
):
    """Yield ``one`` vmapped over ``rows`` (points x axes) in batches of ``size`` points, as host numpy
    dicts trimmed to the batch (the last batch is padded with its last row, so one compiled program
    serves all): the steady studies' loop. ``on_compiled(seconds)`` after compiling, ``on_points(n)``
    after each batch."""
    program = None
    for lo in range(0, len(rows), size):
        block = rows[lo : lo + size]
        pad = np.concatenate([block, np.repeat(block[-1:], size - len(block), axis=0)])
        columns = [jnp.asarray(pad[:, k]) for k in range(rows.shape[1])]
        if program is None:
            t0 = time.perf_counter()
            program = jax.jit(jax.vmap(one)).lower(*columns).compile()
            if on_compiled is not None:
                on_compiled(time.perf_counter() - t0)
        yield {k: np.asarray(v)[: len(block)] for k, v in program(*columns).items()}
        if on_points is not None:
            on_points(len(block))
