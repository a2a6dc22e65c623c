"""Calibration: fit free parameters to observed quantities by bounded least squares.

Each target is a steady-state quantity of one steady wind, or a peak of a ramp run from the windless
start (RK4 in lax.scan, differentiated in forward mode), or the ratio of either to the same quantity in
a second wind, with a value and a standard deviation; or a measured history (a series: samples of a
quantity under a measured wind, from its steady start). Free parameters are field paths with bounds,
fitted in the unconstrained coordinate theta (p = lo + (hi - lo) sigmoid(theta)), optionally with
Gaussian priors (one more residual each). The solver is optimistix's Levenberg-Marquardt, stepped from
the host (solve/least_squares.py: optx.least_squares's iterates to round-off) so that every step of
every start reports its cost; the Jacobian goes through the steady-state Newton solve by the implicit
function theorem (optimistix's adjoint), so no iteration is unrolled. Several starts (the nominal values and a
Latin hypercube in the box) guard against local minima. Standard errors and correlations come from
(J^T J)^-1 of the normalised residuals at the optimum, in the physical parameters; near-singular
directions of J^T J are reported as combinations the targets cannot separate (docs/model.md §18).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import qmc

from balloonjax.errors import SimulationError
from balloonjax.model import turbulence
from balloonjax.model.params import Params, _parse_path, get_path, replace_paths
from balloonjax.solve import equilibrium, least_squares
from balloonjax.solve import simulate as sm
from balloonjax.studies import sensitivity, stability

# steady quantities a target may name: index into the per-scenario vector of _steady_quantities
QUANTITIES = (
    "steady_main_tension_n",
    "steady_anchor_tension_n",
    "steady_offset_m",
    "steady_height_m",
    "steady_pitch_deg",
)
# peak quantities of a time simulation (a ramp from the windless start): name -> Summary field
PEAKS = {
    "peak_main_tension_n": "max_main_tension_n",
    "peak_anchor_tension_n": "max_anchor_tension_n",
    "peak_offset_m": "max_offset_m",
    "min_knot_height_m": "min_knot_height_m",
}
# quantities of one mode of the linearised system at a steady wind (docs/model.md §17), named by its label
MODES = ("mode_period_s", "mode_damping_ratio")
# quantities of a measured history (a series target): history.csv's columns (simulate.HISTORIES)
SERIES = ("main_tension_n", "anchor_tension_n", "knot_x_downwind_m", "knot_y_m", "pitch_deg")
IDENTIFIABLE_RCOND = 1e-6  # singular value of the normalised Jacobian below this x the largest: not separable
AT_BOUND = 1e-3  # a fitted value within this fraction of its range from a bound is "at the bound"
LM_RTOL, LM_ATOL = 1e-10, 1e-12  # optimistix's Cauchy test of a Levenberg-Marquardt step (theta and residuals)


@dataclasses.dataclass(frozen=True)
class Free:
    """A fitted parameter: its field path, bounds and an optional Gaussian prior (mean, sd)."""

    path: str
    lower: float
    upper: float
    prior: tuple[float, float] | None = None


@dataclasses.dataclass(frozen=True)
class Target:
    """An observed steady quantity at (speed_m_s, vertical_m_s), or its ratio to the same quantity at
    ``over`` = (speed, vertical); value and standard deviation in the quantity's units (1 for a ratio)."""

    name: str
    quantity: str
    wind: tuple[float, float]
    value: float
    sd: float
    over: tuple[float, float] | None = None
    # a peak quantity (PEAKS) is of a run of duration_s from the windless start, the wind ramped in over
    # ramp_s from start_s (the same for ``over``'s run)
    start_s: float = 10.0
    ramp_s: float = 10.0
    duration_s: float = 0.0
    # a mode quantity (MODES) is of the slowest oscillatory mode with this label (stability.SHARES) at
    # the nominal parameters, followed to the nearest eigenvalue as the parameters move
    mode: str | None = None

    @property
    def dynamic(self) -> bool:
        return self.quantity in PEAKS

    @property
    def modal(self) -> bool:
        return self.quantity in MODES

    def runs(self) -> list[tuple]:
        """The (speed, vertical[, start, ramp, duration] or [, mode label]) keys of the solves this
        target needs."""
        tail = (self.start_s, self.ramp_s, self.duration_s) if self.dynamic else (self.mode,) if self.modal else ()
        return [w + tail for w in (self.wind, self.over) if w is not None]


@dataclasses.dataclass(frozen=True, eq=False)
class Series:
    """A measured history: samples ``value`` (n,) of ``quantity`` (SERIES) at times k dt_s under the
    measured wind (n, 2) (downwind horizontal, up) [m/s] at the same times, each sample with standard
    deviation ``sd``. The model starts from the steady state of the first sample's wind; the wind's
    departures from it act at every height (a frozen column, C1 in time, no shear: docs/model.md §18)."""

    name: str
    quantity: str
    dt_s: float
    wind: np.ndarray
    value: np.ndarray
    sd: float
    start_s: float = 0.0  # the record's own time of its first sample (reports only)

    @property
    def duration_s(self) -> float:
        return (self.value.shape[0] - 1) * self.dt_s

    def problem(self, dt_s: float, min_steps: int = 2) -> str | None:
        """Why steps of dt_s (at least ``min_steps`` per sample: 2 for RK4, 1 implicit, §19) cannot follow
        this record's wind (its sample spacing), or None."""
        return turbulence.grid_step_problem(self.dt_s, dt_s, min_steps)

    def spacing_s(self, dt_s: float) -> float:
        """The sample spacing as the model runs it: the whole number of steps of dt_s nearest to it
        (the record's own times may carry round-off)."""
        return round(self.dt_s / dt_s) * dt_s


@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
    """[calibration]: free parameters, targets, measured series, number of starts (nominal + Latin
    hypercube), seed."""

    free: tuple[Free, ...]
    targets: tuple[Target, ...]
    starts: int = 4
    seed: int = 0
    max_steps: int = 64
    series: tuple[Series, ...] = ()

    def series_slices(self) -> list[slice]:
        """Where each series' samples lie in the residual vector (after the targets')."""
        ends = len(self.targets) + np.cumsum([x.value.shape[0] for x in self.series], dtype=int)
        return [slice(int(e) - x.value.shape[0], int(e)) for e, x in zip(ends, self.series, strict=True)]


def winds(cfg: CalibrationConfig) -> list[tuple[float, float]]:
    """The distinct steady winds the steady targets need, in first-use order."""
    return list(dict.fromkeys(k for t in cfg.targets if not (t.dynamic or t.modal) for k in t.runs()))


def mode_keys(cfg: CalibrationConfig) -> list[tuple[float, float, str]]:
    """The distinct (speed, vertical, mode label) the mode targets need."""
    return list(dict.fromkeys(k for t in cfg.targets if t.modal for k in t.runs()))


def dynamic_runs(cfg: CalibrationConfig) -> list[tuple[float, ...]]:
    """The distinct (speed, vertical, start, ramp, duration) runs the peak targets need."""
    return list(dict.fromkeys(k for t in cfg.targets if t.dynamic for k in t.runs()))


def _steady_quantities(p: Params) -> jnp.ndarray:
    """QUANTITIES at the steady state of p's wind (5,), and the solve's relative residual."""
    y, resid = equilibrium.steady_state(p)
    out = sensitivity._outputs(p, y)  # main, anchor tension, offset, height
    return jnp.concatenate([out, jnp.rad2deg(y.pitch_rad)[None]]), resid


class Problem:
    """The residual function of one calibration file (host-built index arrays, traceable maps)."""

    def __init__(
        self,
        base: Params,
        cfg: CalibrationConfig,
        dt_s: float = 5e-3,
        output_dt_s: float = 0.5,
        method: str = "rk4",
    ):
        self.base, self.cfg = base, cfg
        self.dt_s, self.output_dt_s, self.method = dt_s, output_dt_s, method  # the runs' integrator (§19)
        self.winds = winds(cfg)
        self.runs = dynamic_runs(cfg)
        self.modes = mode_keys(cfg)
        self.lower = np.array([f.lower for f in cfg.free])
        self.upper = np.array([f.upper for f in cfg.free])
        self.nominal = np.array([float(get_path(base, f.path)) for f in cfg.free])

        steady_block = len(self.winds) * len(QUANTITIES)
        peak_block = steady_block + len(self.runs) * len(PEAKS)

        def index(key, t):  # position in the flat vector (winds x QUANTITIES, runs x PEAKS, modes x MODES)
            if t.dynamic:
                return steady_block + self.runs.index(key) * len(PEAKS) + list(PEAKS).index(t.quantity)
            if t.modal:
                return peak_block + self.modes.index(key) * len(MODES) + MODES.index(t.quantity)
            return self.winds.index(key) * len(QUANTITIES) + QUANTITIES.index(t.quantity)

        keys = [t.runs() for t in cfg.targets]
        self._num = np.array([index(k[0], t) for k, t in zip(keys, cfg.targets, strict=True)], dtype=int)
        self._den = np.array([index(k[1], t) if len(k) > 1 else -1 for k, t in zip(keys, cfg.targets, strict=True)])
        for s in cfg.series:
            problem = s.problem(dt_s, sm.MIN_STEPS_PER_PIECE[method])
            if problem:
                raise SimulationError(f"series {s.name!r}: its sample spacing {s.dt_s:g} s {problem}")
        # residuals: the targets', then every series' samples
        self.value = np.concatenate([[t.value for t in cfg.targets]] + [s.value for s in cfg.series])
        self.sd = np.concatenate([[t.sd for t in cfg.targets]] + [np.full(s.value.shape, s.sd) for s in cfg.series])
        priors = [(i, f.prior) for i, f in enumerate(cfg.free) if f.prior is not None]
        self._prior_index = np.array([i for i, _ in priors], dtype=int)
        self._prior_mean = np.array([m for _, (m, _) in priors])
        self._prior_sd = np.array([s for _, (_, s) in priors])
        self.mode_eigenvalues = np.array([_nominal_eigenvalue(base, key) for key in self.modes], dtype=complex)

    # -- coordinates
    def to_box(self, theta):
        return self.lower + (self.upper - self.lower) * jax.nn.sigmoid(theta)

    def from_box(self, values) -> np.ndarray:
        u = (np.asarray(values) - self.lower) / (self.upper - self.lower)
        u = np.clip(u, 1e-9, 1 - 1e-9)
        return np.log(u) - np.log1p(-u)

    # -- model
    def params(self, values) -> Params:
        return fitted_params(self.base, self.cfg, values)

    def predictions(self, values):
        """Each target's model value (T,) then each series' samples, and each steady solve's residual
        (winds, mode keys, series starts) (a run that blows up shows as non-finite predictions)."""
        p = self.params(values)
        parts, resid = [], jnp.zeros((0,))
        if self.winds:
            w = jnp.asarray(self.winds, dtype=jnp.float64)

            def one(speed, vertical):
                return _steady_quantities(replace_paths(p, {"wind.speed_m_s": speed, "wind.vertical_m_s": vertical}))

            q, resid = jax.vmap(one)(w[:, 0], w[:, 1])
            parts.append(q.ravel())
        if self.runs:
            parts.append(self._peaks(p).ravel())
        if self.modes:
            values, mode_resid = self._mode_values(p)
            parts.append(values.ravel())
            resid = jnp.concatenate([resid, mode_resid])
        out = []
        if self.cfg.targets:
            flat = jnp.concatenate(parts)
            den = jnp.where(self._den >= 0, flat[np.maximum(self._den, 0)], 1.0)
            out.append(flat[self._num] / den)
        runs = {}  # series of one record (the same wind and spacing) share its run
        for s in self.cfg.series:
            key = (s.dt_s, s.wind.tobytes())
            if key not in runs:
                runs[key] = self._record_run(p, s)
                resid = jnp.concatenate([resid, runs[key][1][None]])
            out.append(runs[key][0][s.quantity])
        return jnp.concatenate(out), resid

    def _record_run(self, p: Params, s: Series):
        """The model's histories (SERIES: (n,) each) at the record's sample times, and the steady
        start's residual: RK4 from the steady state of the first wind, the departures from it as a
        frozen field, no shear (the record's wind is the wind it flew in). Differentiated in forward
        mode like every target (one tangent per free parameter: no tape, so no checkpoints)."""
        first, spacing = s.wind[0], s.spacing_s(self.dt_s)
        # the mean wind is the first sample's, ramped in over one record step from t = 0: the record's
        # sample k is at t = (k + 1) spacing, after the ramp
        ramp = {"wind.speed_m_s": first[0], "wind.vertical_m_s": first[1], "wind.start_s": 0.0, "wind.ramp_s": spacing}
        q = replace_paths(p, ramp)
        uniform = {"gust": "none", "turbulence": "none", "shear": "power", "shear_exponent": 0.0}
        q = q.replace(wind=dataclasses.replace(q.wind, **uniform))
        y0, resid = equilibrium.steady_state(q)
        n = s.value.shape[0]
        cfg = sm.SimConfig(dt_s=self.dt_s, duration_s=(n - 1) * spacing, output_dt_s=spacing, method=self.method)
        if cfg.n_saves + 1 != n:  # a guard on the float arithmetic of the frame count
            raise SimulationError(f"series {s.name!r}: {cfg.n_saves + 1} frames for {n} samples")
        field = turbulence.tabulated(s.wind - first, spacing, lead=1)
        frames = sm.simulate(q, cfg, y0, t0=spacing, field=field)[2]
        return sm.history(frames, SERIES), resid

    def _peaks(self, p: Params):
        """PEAKS of each dynamic run (runs, 4): RK4 from the windless start, runs of one duration vmapped."""
        out = [None] * len(self.runs)
        for duration in dict.fromkeys(r[4] for r in self.runs):
            group = [i for i, r in enumerate(self.runs) if r[4] == duration]
            cfg = sm.SimConfig(dt_s=self.dt_s, duration_s=duration, output_dt_s=self.output_dt_s, method=self.method)
            keys = jnp.asarray([self.runs[i][:4] for i in group], dtype=jnp.float64)

            def run(k, cfg=cfg):
                changes = {"wind.speed_m_s": k[0], "wind.vertical_m_s": k[1], "wind.start_s": k[2], "wind.ramp_s": k[3]}
                summary = sm.simulate(replace_paths(p, changes), cfg)[1]
                return jnp.stack([getattr(summary, f) for f in PEAKS.values()])

            peaks = jax.vmap(run)(keys)
            for j, i in enumerate(group):
                out[i] = peaks[j]
        return jnp.stack(out)

    def _mode_values(self, p: Params):
        """MODES of each mode key (keys, 2): the eigenvalue of the RHS Jacobian at the steady state
        nearest the key's nominal one (its index is piecewise constant; the derivative goes through
        the eigenvalue, the Jacobian and the steady solve), and each steady solve's residual (keys,)."""
        out, resid = [], []
        for (speed, vertical, _), lam0 in zip(self.modes, self.mode_eigenvalues, strict=True):
            q = replace_paths(p, {"wind.speed_m_s": speed, "wind.vertical_m_s": vertical})
            a, r = stability.steady_rhs_jacobian(q)
            lam = jnp.linalg.eigvals(a)
            resid.append(r)
            one = lam[jnp.argmin(jnp.abs(lam - lam0))]
            out.append(jnp.stack([2.0 * jnp.pi / jnp.abs(jnp.imag(one)), -jnp.real(one) / jnp.abs(one)]))
        return jnp.stack(out), jnp.stack(resid)

    def residuals(self, values, observed=None):
        """Normalised residuals: (model - observed) / sd per target (observed: the targets' values unless
        given), then (p - mean) / sd per prior."""
        pred, _ = self.predictions(values)
        r = (pred - (self.value if observed is None else observed)) / self.sd
        if self._prior_index.size:
            r = jnp.concatenate([r, (values[self._prior_index] - self._prior_mean) / self._prior_sd])
        return r

    def prior_residuals(self, values) -> np.ndarray:
        """(p - mean) / sd of the priors (host numpy)."""
        return (np.asarray(values)[self._prior_index] - self._prior_mean) / self._prior_sd

    def theta_residuals(self, theta, observed=None):
        return self.residuals(self.to_box(theta), observed)

    def evaluate(self, values):
        """(predictions, steady residuals, normalised residuals, d r / d p) at ``values`` (one compiled
        program for every call; the fit itself does not need it)."""
        if not hasattr(self, "_evaluate"):

            def both(v):
                pred, resid = self.predictions(v)
                return pred, resid, self.residuals(v), jax.jacfwd(self.residuals)(v)

            self._evaluate = jax.jit(both)
        return tuple(np.asarray(a) for a in self._evaluate(jnp.asarray(values, dtype=jnp.float64)))

    def solve(self, start, observed=None, on_step: Callable[[int, float], None] | None = None) -> dict[str, np.ndarray]:
        """Levenberg-Marquardt from ``start`` (values inside the bounds), for the targets' values or
        ``observed``: fitted ``values``, ``cost``, ``steps`` (optimistix's count), the predictions at the
        start (``start_pred``) and at the fit (``pred``), the fit's steady residuals and ``jacobian``
        d r / d p. Stepped from the host (solve/least_squares.py), ``on_step(i, cost)`` after step i with
        the cost at the last accepted point; two compiled programs (a step, the fit's evaluation) and a
        small one (the start's state) for every start and every observed vector."""
        if not hasattr(self, "_solve"):

            def run(theta, theta0, obs):
                values = self.to_box(theta)
                r = self.residuals(values, obs)
                pred, resid = self.predictions(values)
                return {
                    "values": values,
                    "cost": 0.5 * jnp.sum(r * r),
                    "start_pred": self.predictions(self.to_box(theta0))[0],
                    "pred": pred,
                    "steady_residual": resid,
                    "jacobian": jax.jacfwd(self.residuals)(values, obs),
                }

            self._lm = least_squares.LevenbergMarquardt(
                self.theta_residuals, rtol=LM_RTOL, atol=LM_ATOL, max_steps=self.cfg.max_steps
            )
            self._solve = jax.jit(run)
        obs = jnp.asarray(self.value if observed is None else observed, dtype=jnp.float64)
        theta0 = jnp.asarray(self.from_box(start))
        sol = self._lm.solve(theta0, obs, on_step)
        out = {k: np.asarray(v) for k, v in self._solve(sol.value, theta0, obs).items()}
        return out | {"steps": np.asarray(sol.num_steps)}


def fitted_params(base: Params, cfg: CalibrationConfig, values) -> Params:
    """``base`` with the free parameters of ``cfg`` set to ``values`` (P,)."""
    return replace_paths(base, {f.path: values[i] for i, f in enumerate(cfg.free)})


def _nominal_eigenvalue(base: Params, key: tuple[float, float, str]) -> complex:
    """The eigenvalue (Im > 0) of the slowest oscillatory mode labelled ``key[2]`` at the steady wind
    (key[0], key[1]) of the base parameters (host: stability.modes_of)."""
    speed, vertical, label = key
    p = replace_paths(base, {"wind.speed_m_s": speed, "wind.vertical_m_s": vertical})
    lin = jax.jit(stability.linearise)(p)
    m = stability.modes_of({k: np.asarray(v) for k, v in lin.items()}, stability.state_layout(p))
    code = stability.SHARES.index(label)
    pick = (np.imag(m["lam"]) > 0) & (np.argmax(m["share"], axis=1) == code)
    if not pick.any():
        found = sorted({stability.SHARES[c] for c in np.argmax(m["share"][np.imag(m["lam"]) > 0], axis=1)})
        raise SimulationError(
            f"mode target at wind ({speed:g}, {vertical:g}) m/s: no oscillatory {label} mode at the nominal "
            f"parameters (oscillatory modes there: {', '.join(found) or 'none'})"
        )
    lam = m["lam"][pick]
    return complex(lam[np.argmin(np.imag(lam))])


def latin_hypercube(lower: np.ndarray, upper: np.ndarray, n: int, seed: int) -> np.ndarray:
    """n points (n, d) in the box, one per stratum of every coordinate (scipy.stats.qmc, ``seed``)."""
    return lower + (upper - lower) * qmc.LatinHypercube(d=lower.size, seed=seed).random(n)


@dataclasses.dataclass(frozen=True)
class FitResult:
    """The fit: values, standard errors, correlation, the model's values of every target, then of every
    series sample (CalibrationConfig.series_slices), before (at the first start: the nominal values,
    clipped into the bounds) and after, the starts' costs, flags.
    cost = 1/2 sum of squared normalised residuals (targets and priors)."""

    names: tuple[str, ...]
    nominal: np.ndarray
    values: np.ndarray
    std_error: np.ndarray
    correlation: np.ndarray
    before: np.ndarray
    after: np.ndarray
    cost_before: float
    cost_after: float
    start_values: np.ndarray  # (starts, P)
    start_fits: np.ndarray  # (starts, P)
    start_costs: np.ndarray  # (starts,)
    start_steps: np.ndarray  # (starts,) Levenberg-Marquardt steps (optimistix's count: rejected trials too)
    at_bound: np.ndarray  # (P,) bool
    unidentified: list[dict[str, float]]  # parameter combinations with a near-zero singular value
    converged: bool  # every steady solve of the final evaluation converged
    jacobian: np.ndarray  # (R, P) d normalised residual / d parameter at the optimum


# the first start's compile phase on 2 CPU cores: steady and mode targets (benchmarks/COMPILE_NOTICE.md), and
# with a peak target or a series (their runs and tangents; sweeps/calibrate_paper.toml, TR-BDF2 at 0.1 s: ~200 s)
COMPILE_FIRST_S = 30.0
COMPILE_RUNS_FIRST_S = 200.0


def compile_first_s(cfg: CalibrationConfig) -> float:
    """The compile estimate of a fit of ``cfg`` the first time (its runs in time cost most of it)."""
    return COMPILE_RUNS_FIRST_S if cfg.series or any(t.dynamic for t in cfg.targets) else COMPILE_FIRST_S


def fit(
    base: Params,
    cfg: CalibrationConfig,
    *,
    dt_s: float = 5e-3,
    output_dt_s: float = 0.5,
    method: str = "rk4",
    on_start: Callable[[int, float], None] | None = None,
    on_step: Callable[[int, int, float], None] | None = None,
) -> FitResult:
    """Levenberg-Marquardt from each start (the nominal values clipped into the box, then a Latin
    hypercube); the lowest cost wins. dt_s, output_dt_s, method: the step, stride and integrator
    (simulate.METHODS: forward-mode tangents go through either) of the peak targets' and the series'
    runs. ``on_step(k, i, cost)`` after step i = 1, 2, ... of start k = 0, 1, ... (cost: 1/2 sum r^2 at
    its last accepted point; start k's last i is start_steps[k]), ``on_start(k, cost)`` after each start."""
    prob = Problem(base, cfg, dt_s, output_dt_s, method)
    inside = np.clip(prob.nominal, prob.lower, prob.upper)
    starts = [inside]
    if cfg.starts > 1:
        starts += list(latin_hypercube(prob.lower, prob.upper, cfg.starts - 1, cfg.seed))
    runs = []
    for k, s in enumerate(starts):
        step = None if on_step is None else lambda i, cost, k=k: on_step(k, i, cost)
        runs.append(prob.solve(s, on_step=step))
        if on_start is not None:
            on_start(k, float(runs[-1]["cost"]))
    costs = np.array([float(r["cost"]) if np.isfinite(r["cost"]) else np.inf for r in runs])
    best = int(np.argmin(costs))
    run = runs[best]
    values, j = run["values"], run["jacobian"]
    sd = prob.sd
    r_before = np.concatenate([(runs[0]["start_pred"] - prob.value) / sd, prob.prior_residuals(starts[0])])
    span = prob.upper - prob.lower
    scale = np.maximum(np.abs(values), 1e-3 * span)  # relative changes (a value at 0: a thousandth of its range)
    cov, unidentified = _covariance(j, [f.path for f in cfg.free], scale)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    at_bound = (values - prob.lower < AT_BOUND * span) | (prob.upper - values < AT_BOUND * span)
    return FitResult(
        names=tuple(f.path for f in cfg.free),
        nominal=prob.nominal,
        values=values,
        std_error=se,
        correlation=corr,
        before=runs[0]["start_pred"],
        after=run["pred"],
        cost_before=0.5 * float(np.sum(r_before**2)),
        cost_after=float(costs[best]),
        start_values=np.array(starts),
        start_fits=np.array([r["values"] for r in runs]),
        start_costs=costs,
        start_steps=np.array([int(r["steps"]) for r in runs]),
        at_bound=at_bound,
        unidentified=unidentified,
        converged=bool(np.all(run["steady_residual"] <= equilibrium.RESIDUAL_OK)),
        jacobian=j,
    )


def _covariance(j: np.ndarray, names: list[str], scale: np.ndarray) -> tuple[np.ndarray, list[dict[str, float]]]:
    """(J^T J)^-1 of the normalised Jacobian (R, P) by SVD, in parameters scaled by ``scale`` (their
    values: the columns then compare relative changes, so metres and multipliers weigh alike). A
    direction whose singular value is below IDENTIFIABLE_RCOND x the largest carries no information:
    it is reported as {path: weight} of its unit vector in relative changes, and every parameter it
    involves gets an infinite variance (NaN covariances)."""
    js = j * scale[None, :]
    _, s, vt = np.linalg.svd(js, full_matrices=False)
    keep = s > IDENTIFIABLE_RCOND * (s[0] if s.size else 1.0)
    if vt.shape[0] < len(names):  # fewer residuals than parameters: the missing directions are unidentified
        _, _, vfull = np.linalg.svd(js, full_matrices=True)
        vt = vfull
        s = np.concatenate([s, np.zeros(len(names) - s.size)])
        keep = np.concatenate([keep, np.zeros(len(names) - keep.size, dtype=bool)])
    inv = np.where(keep, 1.0 / np.where(keep, s, 1.0) ** 2, 0.0)
    cov = scale[:, None] * ((vt.T * inv) @ vt) * scale[None, :]
    weak = [{n: float(w) for n, w in zip(names, vt[k], strict=True) if abs(w) > 0.05} for k in np.nonzero(~keep)[0]]
    if np.any(~keep):
        involved = np.any(np.abs(vt[~keep]) > 0.05, axis=0)
        eye = np.eye(len(names), dtype=bool)
        cov[involved, :] = np.where(eye[involved], np.inf, np.nan)
        cov[:, involved] = np.where(eye[:, involved], np.inf, np.nan)
    return cov, weak


def fitted_system(system: dict, fitted: Params, names: tuple[str, ...]) -> dict:
    """The file's [system] table with the fitted fields written into its [system.<section>] tables; an
    indexed path (balloon.r_t_m[1]) writes its whole vector."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in system.items()}
    for name in names:
        section, field, _ = _parse_path(name)
        v = np.asarray(getattr(getattr(fitted, section), field), dtype=float)
        out.setdefault(section, {})[field] = float(v) if v.ndim == 0 else [float(x) for x in v]
    return out
