"""One scenario: equilibrium start, RK4 in ``lax.scan``, decimated history and running summaries.

:func:`simulate` is traceable in ``params`` (the sweep vmaps it over winds, sensitivity
differentiates it); :func:`run` is the eager, validated Python entry point for one scenario.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import time
import types
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax.errors import ParameterError, SimulationError
from balloonjax.model import cable, dynamics, turbulence
from balloonjax.model.params import CableParams, Params, WindParams, net_lift_n, preset
from balloonjax.model.tree import Array, data_fields, pytree
from balloonjax.solve import equilibrium, integrate, newton

METHODS = ("rk4", "trbdf2")  # the integrators a run may use (docs/model.md §19)


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Integration settings (all static: they set shapes and trip counts).

    dt_s: step [s]; duration_s: simulated time [s]; output_dt_s: history stride [s], a whole
    number of steps; unroll: ``lax.scan`` unroll of RK4's inner loop; snap_window_s [s] and
    snap_factor: what the summary calls a snap (docs/model.md §16). method: "rk4" (explicit, paper
    eq 32) or "trbdf2" (implicit, L-stable, §19) with its ``tolerance`` (a step's estimated tension
    error, fraction of the net lift, above which the run is flagged INACCURATE), ``newton_iterations``
    per stage and ``jacobian_every`` (steps between Newton matrix refreshes).
    """

    dt_s: float = 2.5e-3
    duration_s: float = 300.0
    output_dt_s: float = 0.1
    unroll: int = 1
    snap_window_s: float = 2.0  # a snap load is the largest tension this long after a slack tether goes taut
    snap_factor: float = 1.5  # ... and a snap event one above this multiple of the net lift (§16)
    method: str = "rk4"
    tolerance: float = 2e-4  # ASSUMPTION (§19): per-step tension error estimate / net lift
    newton_iterations: int = 1
    jacobian_every: int = 20

    def __post_init__(self):
        for name in ("dt_s", "duration_s", "output_dt_s", "snap_window_s", "snap_factor", "tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise SimulationError(f"{name} = {v!r}: must be a finite number > 0")
        if self.method not in METHODS:
            raise SimulationError(f"method = {self.method!r}: must be one of {', '.join(METHODS)}")
        for name in ("newton_iterations", "jacobian_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int) and v >= 1):
                raise SimulationError(f"{name} = {v!r}: must be an integer >= 1")
        steps = self.output_dt_s / self.dt_s
        if steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-9 * steps:
            near = max(1, round(steps)) * self.dt_s
            raise SimulationError(
                f"output_dt_s = {self.output_dt_s:g}: the history stride must be a whole multiple of the "
                f"RK4 step dt_s = {self.dt_s:g} (nearest: {near:g})"
            )
        if not (isinstance(self.unroll, int) and self.unroll >= 1):
            raise SimulationError(f"SimConfig.unroll = {self.unroll!r}: must be an integer >= 1")

    @property
    def save_every(self) -> int:
        return max(1, round(self.output_dt_s / self.dt_s))

    @property
    def n_saves(self) -> int:
        return max(1, math.ceil(self.duration_s / (self.save_every * self.dt_s) - 1e-9))

    @property
    def n_steps(self) -> int:
        return self.n_saves * self.save_every

    def times_s(self) -> np.ndarray:
        return np.arange(self.n_saves + 1) * self.save_every * self.dt_s


@pytree
class Summary:
    """Running per-step reductions (docs/model.md §13 terms), scalars. Offsets are of the knot from its
    windless position, downwind positive (x_downwind = -x). first_*_s = inf when it never happened."""

    max_main_tension_n: Array
    max_anchor_tension_n: Array
    max_offset_m: Array  # largest downwind offset
    min_offset_m: Array  # most upwind (negative) offset
    min_knot_height_m: Array
    min_system_height_m: Array  # lowest cable node / knot / hull bottom
    max_pitch_excursion_rad: Array
    max_abs_rate_rad_s: Array
    any_slack: Array
    any_p1: Array
    any_p2: Array
    first_nonfinite_s: Array
    first_runaway_s: Array
    # slack and snap (docs/model.md §16): the tether is slack while any segment carries no tension
    min_segment_tension_n: Array  # smallest segment tension at any step
    slack_time_s: Array  # time spent slack
    slack_episodes: Array  # taut -> slack transitions
    snap_events: Array  # re-tautenings followed within snap_window_s by a tension > snap_factor x net lift
    max_snap_tension_n: Array  # largest segment tension within snap_window_s of a re-tautening (0: none happened)
    max_error_estimate: Array  # implicit step: largest per-step tension error estimate / net lift (RK4: 0, §19)
    inaccurate: Array  # ... above SimConfig.tolerance
    # carried between steps, not results
    last_t_s: Array
    slack_now: Array
    taut_at_s: Array  # when the tether last went taut again (-inf: never slack)
    snap_armed: Array  # that re-tautening has not been counted as a snap yet


CARRIED_FIELDS = ("last_t_s", "slack_now", "taut_at_s", "snap_armed")
SUMMARY_FIELDS = tuple(k for k in data_fields(Summary) if k not in CARRIED_FIELDS)


class Status(enum.IntEnum):
    """Outcome of one scenario: every result carries it, and only OK results are ever judged safe."""

    OK = 0  # finite and bounded to the end
    NAN = 1  # the state became non-finite (first_nonfinite_s)
    DIVERGED = 2  # runaway tension or position (first_runaway_s)
    INACCURATE = 3  # the implicit step's error estimate exceeded its tolerance (max_error_estimate, §19)

    @property
    def label(self) -> str:
        return self.name.lower()

    @classmethod
    def describe(cls) -> str:
        return ", ".join(f"{s.value} {s.label}" for s in cls)

    @classmethod
    def flag_attrs(cls) -> dict:
        """CF attributes of an int8 variable holding these codes (flag_values of its type)."""
        return {
            "flag_values": np.array([s.value for s in cls], np.int8),
            "flag_meanings": " ".join(s.label for s in cls),
        }


def status_code(s: Summary) -> Array:
    """Status of a run from its summary (traceable): NAN before DIVERGED before INACCURATE before OK."""
    return jnp.where(
        jnp.isfinite(s.first_nonfinite_s),
        Status.NAN,
        jnp.where(
            jnp.isfinite(s.first_runaway_s),
            Status.DIVERGED,
            jnp.where(s.inaccurate, Status.INACCURATE, Status.OK),
        ),
    )


RUNAWAY_TENSION_FACTOR = 50.0  # runaway: main-node tension above 50x net lift ...
RUNAWAY_POSITION_FACTOR = 5.0  # ... or the knot farther than 5 cable lengths from the winch


def _initial_summary() -> Summary:
    inf, zero, false = jnp.asarray(jnp.inf), jnp.asarray(0.0), jnp.asarray(False)
    return Summary(
        max_main_tension_n=-inf,
        max_anchor_tension_n=-inf,
        max_offset_m=-inf,
        min_offset_m=inf,
        min_knot_height_m=inf,
        min_system_height_m=inf,
        max_pitch_excursion_rad=-inf,
        max_abs_rate_rad_s=-inf,
        any_slack=false,
        any_p1=false,
        any_p2=false,
        first_nonfinite_s=inf,
        first_runaway_s=inf,
        min_segment_tension_n=inf,
        slack_time_s=zero,
        slack_episodes=zero,
        snap_events=zero,
        max_snap_tension_n=zero,
        max_error_estimate=zero,
        inaccurate=false,
        last_t_s=-inf,
        slack_now=false,
        taut_at_s=-inf,
        snap_armed=false,
    )


def _monitor(theta0, x0, tension_bound, distance_bound, snap_window_s, snap_tension_n):
    """Build monitor(acc, t, diag) -> acc for integrate.rk4_scan (closes over reference values).

    The scan calls it at every step and again at each saved frame (the same instant twice): time
    sums use t - last_t, so a repeated instant adds nothing and a transition counts once."""

    def monitor(s: Summary, t, d: dynamics.Diagnostics) -> Summary:
        offset = -(d.knot_pos_m[0] - x0)
        finite = (  # every diagnostic the summary reduces: a NaN low in the cable reaches the knot steps later
            jnp.isfinite(d.main_tension_n)
            & jnp.isfinite(d.anchor_tension_n)
            & jnp.isfinite(d.min_tension_n)
            & jnp.isfinite(d.max_tension_n)
            & jnp.all(jnp.isfinite(d.knot_pos_m))
            & jnp.isfinite(d.pitch_rad)
            & jnp.isfinite(d.rate_rad_s)
            & jnp.isfinite(d.min_height_m)
        )
        runaway = (d.main_tension_n > tension_bound) | (jnp.sum(d.knot_pos_m**2) > distance_bound**2)
        slack = finite & (d.min_tension_n <= 0.0)
        went_slack = slack & ~s.slack_now
        went_taut = finite & ~slack & s.slack_now
        taut_at = jnp.where(went_taut, t, s.taut_at_s)
        in_window = finite & ~slack & (t - taut_at <= snap_window_s)
        armed = (s.snap_armed | went_taut) & ~went_slack
        snap = armed & in_window & (d.max_tension_n > snap_tension_n)
        elapsed = jnp.where(jnp.isfinite(s.last_t_s), t - s.last_t_s, 0.0)

        # NaN never wins a max/min: keep the finite history's extremes
        def mx(a, b):
            return jnp.where(finite, jnp.maximum(a, b), a)

        def mn(a, b):
            return jnp.where(finite, jnp.minimum(a, b), a)

        return Summary(
            max_main_tension_n=mx(s.max_main_tension_n, d.main_tension_n),
            max_anchor_tension_n=mx(s.max_anchor_tension_n, d.anchor_tension_n),
            max_offset_m=mx(s.max_offset_m, offset),
            min_offset_m=mn(s.min_offset_m, offset),
            min_knot_height_m=mn(s.min_knot_height_m, d.knot_pos_m[1]),
            min_system_height_m=mn(s.min_system_height_m, d.min_height_m),
            max_pitch_excursion_rad=mx(s.max_pitch_excursion_rad, jnp.abs(d.pitch_rad - theta0)),
            max_abs_rate_rad_s=mx(s.max_abs_rate_rad_s, jnp.abs(d.rate_rad_s)),
            any_slack=s.any_slack | slack,
            any_p1=s.any_p1 | (finite & (d.pivot == 1.0)),
            any_p2=s.any_p2 | (finite & (d.pivot == 2.0)),
            first_nonfinite_s=jnp.where(~finite, jnp.minimum(s.first_nonfinite_s, t), s.first_nonfinite_s),
            first_runaway_s=jnp.where(finite & runaway, jnp.minimum(s.first_runaway_s, t), s.first_runaway_s),
            min_segment_tension_n=mn(s.min_segment_tension_n, d.min_tension_n),
            slack_time_s=s.slack_time_s + jnp.where(slack, elapsed, 0.0),
            slack_episodes=s.slack_episodes + went_slack.astype(jnp.float64),
            snap_events=s.snap_events + snap.astype(jnp.float64),
            max_snap_tension_n=jnp.where(
                in_window, jnp.maximum(s.max_snap_tension_n, d.max_tension_n), s.max_snap_tension_n
            ),
            max_error_estimate=s.max_error_estimate,
            inaccurate=s.inaccurate,
            last_t_s=jnp.asarray(t, jnp.float64),
            slack_now=slack,
            taut_at_s=taut_at,
            snap_armed=armed & ~snap & in_window,
        )

    return monitor


_CABLE_FLOATS = (
    "length_m",
    "mass_per_length_kg_m",
    "diameter_m",
    "youngs_modulus_pa",
    "retardation_time_s",
    "high_mode_damping_ratio",
)


def max_stable_dt_s(c: CableParams) -> float:
    """Largest RK4 step [s] for the cable's damped axial modes (docs/model.md §12), host float; each
    distinct cable is worked out once, however many design variants share it."""
    return _rk4_limit_s(tuple(float(getattr(c, f)) for f in _CABLE_FLOATS), c.n_segments)


@functools.lru_cache(maxsize=4096)
def _rk4_limit_s(values: tuple[float, ...], n_segments: int) -> float:
    c = CableParams(**dict(zip(_CABLE_FLOATS, values, strict=True)), n_segments=n_segments)
    eta_over_ea = float(cable.damping_n_s(c)) / float(c.ea_n)
    return integrate.rk4_dt_limit_s(cable.chain_eigenvalues(cable.highest_axial_mode_rad_s(c), n_segments, eta_over_ea))


def step_limit_problem(c, dt_s: float) -> str | None:
    """Why an RK4 step dt_s [s] is unstable for cable params ``c`` ("exceeds ...", naming the remedy), or None.

    Where the tether's damping, not the mode's frequency, sets the limit (a Kelvin-Voigt retardation
    time makes the highest discrete axial modes overdamped and stiff, §8), it says so.
    """
    limit = max_stable_dt_s(c)
    if dt_s <= limit:
        return None
    undamped = integrate.RK4_RADIUS / cable.highest_axial_mode_rad_s(c)
    zeta = cable.highest_axial_mode_rad_s(c) * float(cable.damping_n_s(c)) / (2.0 * float(c.ea_n))
    text = (
        f"exceeds the RK4 stability limit {limit:.4g} s of the cable's axial modes "
        f"(highest {cable.highest_axial_mode_rad_s(c):.4g} rad/s at n_segments = {c.n_segments}, "
        f"damping ratio {zeta:.3g} there); use dt_s <= {limit:.4g} (about a third of it is advised), or "
        '[integration] method = "trbdf2", which has no stability limit (§19)'
    )
    if limit < 0.9 * undamped:  # the damping, not the frequency, binds: name the term that makes it
        material = float(c.ea_n) * float(c.retardation_time_s)
        if material >= float(cable.damping_n_s(c)) - material:
            text += (
                f"; the tether's damping makes that mode stiff: with cable.retardation_time_s = "
                f"{float(c.retardation_time_s):g} s (the material's) the remedies are the implicit step, a smaller "
                "dt_s, fewer segments, or the numerical high-mode damping instead (retardation_time_s = 0, "
                "high_mode_damping_ratio = 0.1: mesh-dependent, §8)"
            )
        else:
            text += (
                f"; cable.high_mode_damping_ratio = {float(c.high_mode_damping_ratio):g} overdamps that mode "
                "and makes it stiff: lower it (about 0.1 damps it enough), take a smaller dt_s or the implicit step"
            )
    return text


MIN_STEPS_PER_PIECE = {"rk4": 2, "trbdf2": 1}  # steps per piece of a tabulated wind's cubic (§15, §19)


def check_step(p: Params, cfg: SimConfig | float) -> None:
    """Pre-flight: refuse a dt (a SimConfig's or a number [s], RK4's) beyond RK4's stability limit for
    the cable's axial modes, or one that does not divide the turbulence grid (§15); the implicit
    step has no stability limit (§19)."""
    dt = cfg.dt_s if isinstance(cfg, SimConfig) else float(cfg)
    method = cfg.method if isinstance(cfg, SimConfig) else "rk4"
    problem = turbulence.step_problem(p.wind, dt, MIN_STEPS_PER_PIECE[method])
    if problem:
        raise SimulationError(f"wind.turbulence_dt_s = {p.wind.turbulence_dt_s:g} s: {problem}")
    if method != "rk4":
        return
    try:
        problem = step_limit_problem(p.cable, dt)
    except TypeError:  # traced cable params: checked by the caller that built them
        return
    if problem:
        raise SimulationError(f"dt_s = {dt:g} s {problem}")


def check_float64(y: dynamics.State) -> None:
    for leaf in jax.tree_util.tree_leaves(y):
        if jnp.asarray(leaf).dtype != jnp.float64:
            raise SimulationError(
                f"initial state has dtype {jnp.asarray(leaf).dtype}; float64 is required "
                "(cable strain ~1e-3 is below float32 resolution)"
            )


def simulate(
    p: Params,
    cfg: SimConfig,
    y0: dynamics.State | None = None,
    *,
    checkpoint: bool = False,
    t0: float = 0.0,
    acc0: Summary | None = None,
    reference: dynamics.State | None = None,
    field: turbulence.Field | None = None,
):
    """Integrate one scenario from ``y0`` at time ``t0`` (default: the polished windless equilibrium, t = 0).

    Traceable in ``p``. Returns (final State, Summary, frames: Diagnostics stacked over
    cfg.times_s() + t0). A run continued in segments passes the previous Summary as ``acc0``, the
    first segment's start as ``reference`` (offsets and the pitch excursion are measured from it) and
    the whole run's turbulence ``field`` (default: drawn for [0, t0 + duration]).
    """
    if field is None:
        field = field_for(p, t0 + cfg.duration_s)
    model = dynamics.prepare(p, field)
    if y0 is None:
        y0 = equilibrium.polished_windless_state(p)
    d0 = dynamics.rhs_with_aux(0.0, y0 if reference is None else reference, model)[1]
    monitor = _monitor(
        d0.pitch_rad,
        d0.knot_pos_m[0],
        RUNAWAY_TENSION_FACTOR * net_lift_n(p.balloon),
        RUNAWAY_POSITION_FACTOR * p.cable.length_m,
        cfg.snap_window_s,
        cfg.snap_factor * net_lift_n(p.balloon),
    )
    scan = dict(
        dt=cfg.dt_s,
        n_saves=cfg.n_saves,
        save_every=cfg.save_every,
        monitor=monitor,
        acc0=_initial_summary() if acc0 is None else acc0,
        t0=t0,
        checkpoint=checkpoint,
    )
    if cfg.method == "rk4":
        return integrate.rk4_scan(dynamics.rhs_with_aux, y0, model, unroll=cfg.unroll, **scan)
    y, s, frames, err = integrate.trbdf2_scan(dynamics.rhs_with_aux, y0, model, implicit_newton(p, cfg), **scan)
    err = jnp.maximum(s.max_error_estimate, err)  # a run continued in segments keeps its worst step
    return y, s.replace(max_error_estimate=err, inaccurate=s.inaccurate | (err > cfg.tolerance)), frames


FALLBACK_STEP_FRACTION = 1.0 / 3.0  # the RK4 re-run's step: about this share of the axial limit (§12, §19)


def fallback_config(p: Params, cfg: SimConfig) -> SimConfig:
    """The RK4 run that replaces an implicit run flagged INACCURATE (§19): the same frames at a step of
    dt_s / j, j >= 2 the smallest at or below FALLBACK_STEP_FRACTION of the axial limit (a whole
    fraction of the implicit step keeps the frames and the turbulence grid whole multiples of it).
    ``p``'s cable must be concrete (the host picks the step)."""
    j = max(2, math.ceil(cfg.dt_s / (FALLBACK_STEP_FRACTION * max_stable_dt_s(p.cable))))
    return dataclasses.replace(cfg, method="rk4", dt_s=cfg.dt_s / j)


def implicit_newton(p: Params, cfg: SimConfig) -> integrate.Newton:
    """The implicit step's Newton solver for these params: the block Newton matrix (newton.py) and the
    error measure, the largest change of a segment's tension a state error e makes, over the net lift."""
    scale = 1.0 / net_lift_n(p.balloon)

    def error(t, y, es, model):  # es: a stack of state errors -> one number each
        def change(e):
            return jax.jvp(lambda q: dynamics.segment_tensions_n(q, model), (y,), (e,))[1]

        return jnp.max(jnp.abs(jax.vmap(change)(es)), axis=-1) * scale

    return integrate.Newton(
        factor=newton.newton_factor,
        solve=newton.newton_solve,
        error=error,
        iterations=cfg.newton_iterations,
        refresh_every=cfg.jacobian_every,
    )


MAX_SEGMENTS = 20  # run() integrates in up to this many equal segments of the scan, for progress


def segments(cfg: SimConfig) -> int:
    """How many equal segments run() splits ``cfg`` into: the largest divisor of its number of saved
    frames up to MAX_SEGMENTS (1 when that is prime: no progress steps, same result)."""
    return max(k for k in range(1, MAX_SEGMENTS + 1) if cfg.n_saves % k == 0)


# A run's history: one name and one unit in every output (results.nc's history_<name>, results.zarr,
# history.csv's columns, calibration's series): name -> (description, the frames' values). Angles in
# degrees, as every metric; x downwind-positive, as the paper plots it.
HISTORIES = {
    "main_tension_n": ("main-node (knot) tension", lambda f: f.main_tension_n),
    "anchor_tension_n": ("winch reaction (anchor tension)", lambda f: f.anchor_tension_n),
    "pitch_deg": ("balloon pitch", lambda f: jnp.rad2deg(f.pitch_rad)),
    "rate_deg_s": ("balloon pitch rate", lambda f: jnp.rad2deg(f.rate_rad_s)),
    "knot_x_downwind_m": ("knot (main node) position downwind of the winch", lambda f: -f.knot_pos_m[:, 0]),
    "knot_y_m": ("knot (main node) height", lambda f: f.knot_pos_m[:, 1]),
    "wind_x_m_s": ("horizontal wind at the hull, downwind-positive", lambda f: -f.wind_m_s[:, 0]),
    "wind_y_m_s": ("vertical wind at the hull, up-positive", lambda f: f.wind_m_s[:, 1]),
    "beta_deg": ("flow angle at the hull", lambda f: jnp.rad2deg(f.beta_rad)),
    "pivot": ("rotation point: 0 P, 1 P1, 2 P2 (§6)", lambda f: f.pivot),
    "min_tension_n": ("smallest segment tension", lambda f: f.min_tension_n),
}


def stored_summary(out: dict) -> types.SimpleNamespace:
    """The Summary fields of a :func:`run`'s output (its summary_<field> arrays) as attributes."""
    return types.SimpleNamespace(**{k: out[f"summary_{k}"] for k in SUMMARY_FIELDS})


def history(frames: dynamics.Diagnostics, names=tuple(HISTORIES)) -> dict:
    """The named :data:`HISTORIES` of a run's frames (stacked Diagnostics; traceable)."""
    return {k: HISTORIES[k][1](frames) for k in names}


def run(
    p: Params,
    cfg: SimConfig,
    y0: dynamics.State | None = None,
    *,
    on_compiled: Callable[[float], None] | None = None,
    on_progress: Callable[[float], None] | None = None,
) -> dict[str, np.ndarray]:
    """Validated eager entry point: one scenario -> dict of NumPy arrays (time history + summary).

    Keys: time_s, every :data:`HISTORIES` name, summary_<field> and status (a :class:`Status` code).
    Integrated in :func:`segments` equal parts of the scan (one compiled program, the state and
    Summary carried over): ``on_compiled(seconds)`` after compiling, ``on_progress(simulated seconds)``
    after each part.
    """
    check_step(p, cfg)
    if y0 is not None:
        check_float64(y0)
    start = windless_start(p) if y0 is None else y0
    n = segments(cfg)
    part = dataclasses.replace(cfg, duration_s=cfg.n_saves // n * cfg.save_every * cfg.dt_s)
    span_s = part.n_steps * cfg.dt_s
    t_begin = time.perf_counter()
    field = _field_jit(p, cfg.duration_s)  # one field for the whole run: every part of the run samples it
    step = _segment_jit.lower(p, part, start, _initial_summary(), 0.0, start, field).compile()
    if on_compiled is not None:
        on_compiled(time.perf_counter() - t_begin)
    y, summary, pieces = start, _initial_summary(), []
    for k in range(n):
        y, summary, frames = step(p, y, summary, k * span_s, start, field)
        pieces.append(frames if k == 0 else jax.tree_util.tree_map(lambda a: a[1:], frames))
        if on_progress is not None:
            on_progress((k + 1) * span_s)
    frames = jax.tree_util.tree_map(lambda *a: jnp.concatenate(a), *pieces)
    out = {"time_s": cfg.times_s(), **{k: np.asarray(v) for k, v in history(frames).items()}}
    out.update({f"summary_{k}": np.asarray(getattr(summary, k)) for k in SUMMARY_FIELDS})
    out["status"] = np.asarray(status_code(summary))
    return out


# the start of every run: one compiled Newton polish (kept by the persistent compilation cache), not
# hundreds of eager dispatches; shared by run() and the sweep's runner
windless_start = jax.jit(equilibrium.polished_windless_state)


def _segment(p, cfg, y, acc, t0, reference, field):
    return simulate(p, cfg, y, t0=t0, acc0=acc, reference=reference, field=field)


def field_for(p: Params, duration_s: float) -> turbulence.Field | None:
    """The turbulence a run of ``duration_s`` needs (None without): one series per segment and the
    hull, drawn at their windless heights (docs/model.md §15)."""
    return turbulence.realize(p.wind, duration_s, equilibrium.turbulence_heights_m(p))


_field_jit = jax.jit(field_for, static_argnums=(1,))


_segment_jit = jax.jit(_segment, static_argnums=(1,))


DEFAULT_DT_S = {"full": 2.5e-3, "scaled": 80e-6}  # ~1/3 of the axial limit (docs/model.md §12)


def scenario(
    system: str = "full",
    *,
    wind_m_s: float = 10.0,
    vertical_m_s: float = 0.0,
    start_s: float = 10.0,
    ramp_s: float = 10.0,
    duration_s: float = 300.0,
    n_segments: int | None = None,
    dt_s: float | None = None,
    output_dt_s: float = 0.1,
    params: Params | None = None,
    method: str = "rk4",
    on_compiled: Callable[[float], None] | None = None,
    on_progress: Callable[[float], None] | None = None,
) -> dict[str, np.ndarray]:
    """One wind scenario on a preset, from its windless equilibrium: the Python twin of
    ``balloonjax simulate``. Returns the time-history arrays of :func:`run` (and passes it the
    progress callbacks). ``method``: a :data:`METHODS` integrator with its default settings (§19);
    an implicit run is not re-run: its status says INACCURATE where the estimate is over the tolerance."""
    base = params if params is not None else preset(system, n_segments)
    args = {"wind_m_s": wind_m_s, "vertical_m_s": vertical_m_s, "start_s": start_s, "ramp_s": ramp_s}
    for name, v in args.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ParameterError(f"{name} = {v!r}: must be a number")
    p = base.replace(
        wind=WindParams(
            speed_m_s=float(wind_m_s), vertical_m_s=float(vertical_m_s), start_s=float(start_s), ramp_s=float(ramp_s)
        )
    )
    dt = dt_s if dt_s is not None else DEFAULT_DT_S.get(system, 2.5e-3)
    # the step's own limit first (SimConfig refuses an unknown method): it is what a too-large step violates
    check_step(p, dt if method == "rk4" else SimConfig(dt_s=dt, duration_s=dt, output_dt_s=dt, method=method))
    if not start_s < duration_s:
        raise SimulationError(
            f"start_s = {start_s:g}: the wind must start before the end of the run, duration_s = {duration_s:g}"
        )
    cfg = SimConfig(dt_s=dt, duration_s=duration_s, output_dt_s=output_dt_s, method=method)
    return run(p, cfg, on_compiled=on_compiled, on_progress=on_progress)
