"""Linear stability of the trimmed system (docs/model.md §17): Jacobian, modes, tracking, derivatives.

At the steady state for a steady wind (equilibrium.steady_state) the Jacobian A = df/dx of the
whole coupled RHS (the wind frozen at its steady value) comes from ``jax.jacfwd``; the derivative
of A w.r.t. named parameters through the equilibrium (implicit function theorem,
sensitivity.steady_tangent) from one more forward pass. Both are vmapped over the grid in one
compiled call. The eigen-decomposition, labels, tracking and eigenvalue derivatives
dlambda = (V^-1 dA V)_ii are host numpy: small dense matrices, and batched LAPACK is kept out of
the compiled programs (it deadlocks XLA:CPU's thread pool, solve/devices.py).

The piecewise model is differentiated on the branch the equilibrium sits on (its pivot, every
segment taut); a steady state with a slack segment is flagged, as one that did not converge.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jax.flatten_util import ravel_pytree
from scipy.optimize import linear_sum_assignment

from balloonjax.errors import ParameterError
from balloonjax.model import cable, dynamics, wind
from balloonjax.model.params import Params
from balloonjax.model.tree import Array
from balloonjax.solve import equilibrium, simulate
from balloonjax.solve.integrate import rk4_dt_limit_s
from balloonjax.studies import labels, sensitivity, sweep
from balloonjax.studies.sweep import SweepSpec

SHARES = ("balloon_translation", "balloon_pitch", "cable_transverse", "cable_axial")  # mode labels, in code order
ZETA_NEUTRAL = 1e-4  # |zeta| below this at zero wind: neutral (no aero damping at V = 0, §17), not "damped"
UNDER_RESOLVED_FLIPS = 2 / 3  # sign changes per node pair of a cable mode of wavelength <= 3 segments


@dataclasses.dataclass(frozen=True)
class StabilityConfig:
    """[stability]: damping threshold, parameters to differentiate, plots."""

    zeta_min: float = 0.02  # a mode damped below this is reported (ASSUMPTION: 2 % of critical)
    params: tuple[str, ...] = ("cl_scale", "cd_scale", "cm_scale", "rate_factor", "tail_lift_slope_rad")
    modes: int = 6  # low modes plotted and in the tornado plot
    tornado_speeds_m_s: tuple[float, ...] = ()
    smooth: bool = False

    def __post_init__(self):
        if not (isinstance(self.zeta_min, (int, float)) and math.isfinite(self.zeta_min) and self.zeta_min >= 0):
            raise ParameterError(f"StabilityConfig.zeta_min = {self.zeta_min!r}: must be a number >= 0")
        if isinstance(self.modes, bool) or not isinstance(self.modes, int) or self.modes < 1:
            raise ParameterError(f"StabilityConfig.modes = {self.modes!r}: must be an integer >= 1")


def _flat(p: Params, y: dynamics.State):
    x, unravel = ravel_pytree(y)
    t = wind.steady_time_s(p.wind)

    def f(xx, q):
        return ravel_pytree(dynamics.rhs(t, unravel(xx), dynamics.prepare(q)))[0]

    return x, unravel, f


def steady_rhs_jacobian(p: Params) -> tuple[Array, Array]:
    """The RHS Jacobian (N, N) at p's steady state and the solve's relative residual, differentiable
    in p: the steady solve's implicit adjoint carries the state's change (:func:`linearise` takes its
    parameter derivatives explicitly)."""
    y, resid = equilibrium.steady_state(p)
    x, _, f = _flat(p, y)
    return jax.jacfwd(f)(x, p), resid


def state_layout(p: Params) -> dict[str, np.ndarray]:
    """Index arrays of each State field in the flat state vector (ravel_pytree order)."""
    y = equilibrium.windless_state(p)
    _, unravel = ravel_pytree(y)
    n = sum(np.size(v) for v in jax.tree_util.tree_leaves(y))
    idx = unravel(jnp.arange(n, dtype=jnp.float64))
    return {f.name: np.asarray(getattr(idx, f.name)).astype(int) for f in dataclasses.fields(idx)}


def linearise(p: Params, names: Sequence[str] = ()) -> dict[str, Array]:
    """Jacobian (N, N) of the RHS at the steady state, its derivative (N, N, P) w.r.t. the named
    parameters through the equilibrium, and what the labels need: the knot's Jacobian (2, N), the
    node tangents (2, n-1), the hull inertia about the knot and the translation mass. Traceable."""
    names = list(names)
    eq = sensitivity.steady_tangent(p, names)
    n_free = p.cable.n_segments - 1
    y = equilibrium.unpack(eq.z, n_free)
    x, unravel, f = _flat(p, y)

    def jac(xx, c):
        return jax.jacfwd(f)(xx, sensitivity.with_values(p, names, c))

    a = jac(x, eq.c0)
    if names:
        dx = jax.vmap(lambda d: ravel_pytree(equilibrium.unpack(d, n_free))[0], in_axes=1, out_axes=1)(eq.dz)
        eye = jnp.eye(len(names))
        da = jax.vmap(lambda d, e: jax.jvp(jac, (x, eq.c0), (d, e))[1], in_axes=(1, 0), out_axes=2)(dx, eye)
    else:
        da = jnp.zeros(a.shape + (0,))
    m = dynamics.prepare(p)
    d = dynamics.rhs_with_aux(wind.steady_time_s(p.wind), y, m)[1]
    knot = jax.jacfwd(lambda xx: dynamics.node_positions(p, unravel(xx))[-1])(x)
    nodes = dynamics.node_positions(p, y)  # (n+1, 2)
    tangent = nodes[2:] - nodes[:-2]
    tangent = (tangent / jnp.linalg.norm(tangent, axis=1, keepdims=True)).T  # (2, n-1)
    mp = m.mass
    r_t = jnp.asarray(p.balloon.r_t_m)
    inertia_knot = (
        mp.inertia_o_kg_m2 + mp.added_kg[2] - 2.0 * jnp.dot(r_t, mp.first_moment_kg_m) + mp.m_t_kg * r_t @ r_t
    )
    taut = d.min_tension_n > 0.0
    return {
        "jacobian": a,
        "jacobian_gradient": da,
        "knot_jacobian": knot,
        "tangent": tangent,
        "inertia_knot_kg_m2": inertia_knot,
        "translation_mass_kg": mp.m_t_kg + 0.5 * (mp.added_kg[0] + mp.added_kg[1]),
        "node_mass_kg": cable.node_mass_kg(p.cable),
        "residual": eq.residual,
        "converged": eq.ok & taut,
        "pivot": d.pivot,
        "min_tension_n": d.min_tension_n,
    }


# ---- host side: modes of one Jacobian -------------------------------------------------------------


def mode_coordinates(lin: dict, layout: dict, vectors: np.ndarray) -> np.ndarray:
    """Mass-weighted displacement coordinates (rows) of eigenvectors (columns): sqrt(M) dK (2),
    sqrt(I_K) dtheta, sqrt(m_i) dX_i (2 (n-1)). |row|^2 splits into the four SHARES."""
    q = np.concatenate([layout["pos_m"], layout["pitch_rad"].ravel(), layout["node_pos_m"].ravel()])
    dk = lin["knot_jacobian"][:, q] @ vectors[q]  # the knot's displacement (2, modes)
    theta = vectors[layout["pitch_rad"].ravel()]
    nodes = vectors[layout["node_pos_m"]]  # (2, n-1, modes)
    return np.concatenate(
        [
            math.sqrt(lin["translation_mass_kg"]) * dk,
            math.sqrt(lin["inertia_knot_kg_m2"]) * theta,
            math.sqrt(lin["node_mass_kg"]) * nodes.reshape(-1, vectors.shape[1]),
        ]
    )


def shares(lin: dict, layout: dict, vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Energy share of each SHARES entry per mode (modes, 4) and the under-resolved flag (modes,): a
    cable mode of wavelength <= 3 segments, up to the zig-zag (UNDER_RESOLVED_NOTE, §17)."""
    return _shares_of(mode_coordinates(lin, layout, vectors), lin, layout)


def _shares_of(eta: np.ndarray, lin: dict, layout: dict) -> tuple[np.ndarray, np.ndarray]:
    """:func:`shares` from the mode coordinates ``eta`` (:func:`mode_coordinates`)."""
    n_free = layout["node_pos_m"].shape[1]
    nodes = eta[3:].reshape(2, n_free, -1)
    t = lin["tangent"][:, :, None]
    axial = nodes[0] * t[0] + nodes[1] * t[1]
    normal = -nodes[0] * t[1] + nodes[1] * t[0]
    e = np.stack(
        [
            np.sum(np.abs(eta[:2]) ** 2, axis=0),
            np.abs(eta[2]) ** 2,
            np.sum(np.abs(normal) ** 2, axis=0),
            np.sum(np.abs(axial) ** 2, axis=0),
        ],
        axis=1,
    )
    share = e / np.maximum(np.sum(e, axis=1, keepdims=True), 1e-300)
    if n_free >= 3:
        ref = normal[np.argmax(np.abs(normal), axis=0), np.arange(normal.shape[1])]
        real = np.real(normal * np.conj(ref)[None, :])  # in phase with the largest displacement
        flips = np.mean(real[1:] * real[:-1] < 0, axis=0)
        under_resolved = (flips >= UNDER_RESOLVED_FLIPS) & (share[:, 2] >= 0.5)
    else:
        under_resolved = np.zeros(eta.shape[1], dtype=bool)
    return share, under_resolved


def overlap(lam_a, eta_a, lam_b, eta_b) -> np.ndarray:
    """|<xi_a, xi_b>| / (|xi_a| |xi_b|) for the state-space vectors xi = (|lambda| eta, lambda eta):
    |cos((arg b - arg a) / 2)| |<eta_a, eta_b>| / (|eta_a||eta_b|). Conjugate partners of a lightly
    damped mode have nearly the same eta but overlap ~ zeta, so tracking keeps them apart."""
    na = eta_a / np.maximum(np.linalg.norm(eta_a, axis=0), 1e-300)
    nb = eta_b / np.maximum(np.linalg.norm(eta_b, axis=0), 1e-300)
    shape = np.abs(na.conj().T @ nb)
    phase = np.abs(np.cos(0.5 * (np.angle(lam_b)[None, :] - np.angle(lam_a)[:, None])))
    return shape * phase


def track(lams: list[np.ndarray], etas: list[np.ndarray]) -> list[np.ndarray]:
    """Column order per point that follows each eigenpair along a line of points: the assignment
    (scipy's Hungarian algorithm) maximising eigenvector overlap with the previous point, not a sort."""
    orders = [np.arange(len(lams[0]))]
    for k in range(1, len(lams)):
        prev = orders[-1]
        gap = np.abs(lams[k][None, :] - lams[k - 1][prev][:, None])
        scale = np.maximum(np.abs(lams[k][None, :]), np.abs(lams[k - 1][prev][:, None])) + 1e-12
        cost = 1.0 - overlap(lams[k - 1][prev], etas[k - 1][:, prev], lams[k], etas[k]) + gap / scale
        _, cols = linear_sum_assignment(cost)
        orders.append(cols)
    return orders


def zeta(lam: np.ndarray) -> np.ndarray:
    """Damping ratio -Re(lambda) / |lambda| (1 for a decaying real eigenvalue, -1 for a growing one)."""
    mag = np.abs(lam)
    return np.where(mag > 0, -np.real(lam) / np.where(mag > 0, mag, 1.0), 0.0)


def zeta_gradient(lam: np.ndarray, dlam: np.ndarray) -> np.ndarray:
    """d zeta / dc from d lambda / dc (..., P): zeta = -Re(l)/|l|, d|l| = Re(conj(l) dl)/|l|."""
    mag = np.maximum(np.abs(lam), 1e-300)[..., None]
    lam = lam[..., None]
    dmag = np.real(np.conj(lam) * dlam) / mag
    return -(np.real(dlam) * mag - np.real(lam) * dmag) / mag**2


def modes_of(lin: dict, layout: dict) -> dict[str, np.ndarray]:
    """Eigenvalues (N,), eigenvectors, mode coordinates, shares, zig-zag flags and eigenvalue
    derivatives (N, P) of one linearisation (host numpy arrays)."""
    a = lin["jacobian"]
    lam, v = np.linalg.eig(a)
    vinv = np.linalg.inv(v)
    dlam = np.einsum("ij,jkp,ki->ip", vinv, lin["jacobian_gradient"], v)  # (V^-1 dA V)_ii
    eta = mode_coordinates(lin, layout, v)
    share, under_resolved = _shares_of(eta, lin, layout)
    return {
        "lam": lam,
        "eta": eta,
        "share": share,
        "under_resolved": under_resolved,
        "dlam": dlam,
    }


PROGRESS_STEPS = sensitivity.PROGRESS_STEPS


def steady_axes(spec: SweepSpec) -> SweepSpec:
    """The spec without the axes a steady state ignores (ramp timing)."""
    return dataclasses.replace(spec, axes=tuple(a for a in spec.axes if a.path not in sensitivity.STEADY_IRRELEVANT))


BYTES_PER_ENTRY = 8  # float64 Jacobian entries: a batch of linearisations is sized from the memory budget


def _modes_grid(sub: SweepSpec, names, layout, on_compiled, on_points) -> tuple[list[dict], list[dict]]:
    """linearise() over every grid point in batches of one compiled program (PROGRESS_STEPS batches, fewer
    points per batch when their Jacobians (N x N x (P + 1)) would pass the memory budget); each batch's
    modes are taken on the host at once and its Jacobians dropped. Returns (modes, scalars) per point."""
    rows = sweep.grid(sub)
    n = sum(v.size for v in layout.values())  # the flat state's length
    per_point = n * n * (len(names) + 1) * BYTES_PER_ENTRY
    size = max(1, min(math.ceil(len(rows) / PROGRESS_STEPS), int(sub.memory_budget_mb * 2**20 // per_point)))

    def one(*values):
        return linearise(sweep.scenario_params(sub, values), names)

    modes, scalars = [], []
    for res in sweep.grid_batches(rows, size, one, on_compiled=on_compiled, on_points=on_points):
        for i in range(len(next(iter(res.values())))):
            lin = {k: v[i] for k, v in res.items()}
            modes.append(modes_of(lin, layout))
            scalars.append({k: float(lin[k]) for k in ("residual", "converged", "pivot", "min_tension_n")})
    return modes, scalars


# compile phase of the linearisation program (modes_at; the stability command and every sweep's mechanism)
# on 2 CPU cores the first time (benchmarks/COMPILE_NOTICE.md)
COMPILE_FIRST_S = 15.0
POINTS_PER_CALL = 8  # linearisations per compiled call of :func:`modes_at` (padded: one program per system)


def modes_at(params: Sequence[Params]) -> list[tuple[dict, dict]]:
    """(linearisation, :func:`modes_of`) at each of ``params``' steady states, the parameters passed as
    arguments of one ``jit(vmap(linearise))`` (POINTS_PER_CALL at a time), so every study of one system
    shares a compiled program and its cache entry. All ``params`` must share their static fields."""
    layout = state_layout(params[0])
    program = jax.jit(jax.vmap(linearise))
    out = []
    for lo in range(0, len(params), POINTS_PER_CALL):
        block = list(params[lo : lo + POINTS_PER_CALL])
        block += [block[-1]] * (POINTS_PER_CALL - len(block))
        batch = jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x, dtype=float) for x in xs]), *block)
        res = {k: np.asarray(v) for k, v in program(batch).items()}
        for i in range(min(POINTS_PER_CALL, len(params) - lo)):
            lin = {k: v[i] for k, v in res.items()}
            out.append((lin, modes_of(lin, layout)))
    return out


def _tracked_columns(lines: np.ndarray, modes: list[dict], ok: np.ndarray, n_state: int) -> np.ndarray:
    """Column of each point's eigen-decomposition for each reported mode (points, N), -1 where none.

    Along each line (speed ascending) the converged points are tracked from the first converged one;
    the modes are that point's eigenvalues with Im >= 0 (one per conjugate pair, and the real ones),
    in order of |lambda|. Unconverged points get no columns."""
    picks = np.full((len(modes), n_state), -1)
    for line in lines:
        line = line[ok[line]]
        if line.size == 0:
            continue
        orders = track([modes[i]["lam"] for i in line], [modes[i]["eta"] for i in line])
        lam0 = modes[line[0]]["lam"]
        upper = np.nonzero(np.imag(lam0) >= 0)[0]
        upper = upper[np.argsort(np.abs(lam0[upper]), kind="stable")]
        rank = {int(c): r for r, c in enumerate(upper)}
        for i, order in zip(line, orders, strict=True):
            for branch, col in enumerate(order):
                if branch in rank:
                    picks[i, rank[branch]] = col
    return picks


def _growing(lam: np.ndarray) -> np.ndarray:
    return np.real(lam) > 1e-9 * np.maximum(np.abs(lam), 1.0)


def stability_dataset(
    spec: SweepSpec,
    cfg: StabilityConfig,
    attrs: dict | None = None,
    *,
    on_compiled: Callable[[float], None] | None = None,
    on_points: Callable[[int], None] | None = None,
) -> xr.Dataset:
    """Modes over the sweep's grid (every axis but the ramp timing), tracked along wind speed.

    Dimensions: the axes, then ``mode`` (one per conjugate pair at the first converged wind of each
    line, in order of |lambda| there; a line with fewer modes, and an unconverged point, is NaN).
    The point variables (any_growing, least_damped_*, the step limit) use every eigenvalue of the
    point, tracked or not.
    """
    sub = steady_axes(spec)
    if sub.axis("wind.speed_m_s") is None:
        raise ParameterError('stability needs a wind speed axis ([wind] speed_m_s or [axes] "wind.speed_m_s")')
    speeds = sub.axis("wind.speed_m_s").values
    for u in cfg.tornado_speeds_m_s:
        if u not in speeds:
            raise ParameterError(f"tornado_speeds_m_s: {u!r} is not one of wind.speed_m_s {list(speeds)}")
    names = list(cfg.params)
    sensitivity.check_names(names)
    if cfg.smooth:  # the smooth options for this study only (a sweep of the same file keeps the plain model)
        sub = dataclasses.replace(sub, params=sensitivity.smoothed(sub.params))
    layout = state_layout(sub.params)
    modes, scalars = _modes_grid(sub, names, layout, on_compiled, on_points)
    rows = sweep.grid(sub)
    shape = sub.shape
    k_speed = [a.path for a in sub.axes].index("wind.speed_m_s")
    # lines along the speed axis (flat point indices), in ascending speed whatever the file's order
    lines = np.moveaxis(np.arange(len(rows)).reshape(shape), k_speed, -1).reshape(-1, shape[k_speed])
    lines = lines[:, np.argsort(speeds, kind="stable")]
    converged = np.array([bool(sc["converged"]) for sc in scalars])
    n_state = len(modes[0]["lam"])
    picks = _tracked_columns(lines, modes, converged, n_state)
    n_modes = max(1, int(np.max(np.sum(picks >= 0, axis=1))))
    picks = picks[:, :n_modes]
    have = picks >= 0

    def gather(key, extra=(), fill=np.nan):
        arr = np.stack([modes[i][key][np.maximum(picks[i], 0)] for i in range(len(rows))])
        return np.where(have.reshape(have.shape + (1,) * len(extra)), arr, fill)

    lam = gather("lam", fill=complex(np.nan, np.nan))
    share = gather("share", (4,))
    dlam = gather("dlam", (len(names),), fill=complex(np.nan, np.nan))
    zz = np.where(have, zeta(lam), np.nan)
    dzeta = np.where(have[..., None], zeta_gradient(lam, dlam), np.nan)
    params = [sweep.scenario_params(sub, r) for r in rows]
    windless = np.array([float(q.wind.speed_m_s) == 0.0 and float(q.wind.vertical_m_s) == 0.0 for q in params])
    neutral = windless[:, None] & (np.abs(zz) < ZETA_NEUTRAL) & have
    coarse = gather("under_resolved", fill=False).astype(bool) & have
    imag = np.abs(np.imag(lam))
    growing = _growing(lam) & ~neutral & have
    # point variables from all N eigenvalues (a branch not tracked, e.g. a pair split into two real ones)
    least_zeta, least_mode, any_growing = np.full(len(rows), np.nan), np.full(len(rows), -1), np.zeros(len(rows))
    for i, m in enumerate(modes):
        if not converged[i]:
            continue
        z_all = zeta(m["lam"])
        judged = ~(windless[i] & (np.abs(z_all) < ZETA_NEUTRAL)) & ~(m["under_resolved"] & (z_all >= 0))
        any_growing[i] = np.any(_growing(m["lam"]) & judged)
        if np.any(judged):
            col = int(np.flatnonzero(judged)[np.argmin(z_all[judged])])
            least_zeta[i] = z_all[col]
            conj = int(np.argmin(np.abs(m["lam"] - np.conj(m["lam"][col]))))  # its conjugate partner's column
            hit = np.nonzero((picks[i] == col) | (picks[i] == conj))[0]
            least_mode[i] = int(hit[0]) if hit.size else -1
    dt_eigen = np.array([rk4_dt_limit_s(m["lam"]) if ok else np.nan for m, ok in zip(modes, converged, strict=True)])
    dt_estimate = np.array([simulate.max_stable_dt_s(q.cable) for q in params])
    fastest = np.array([np.max(np.abs(m["lam"])) if ok else np.nan for m, ok in zip(modes, converged, strict=True)])

    def grid_of(values, tail=()):
        return values.reshape(shape + tuple(tail))

    def flag(values):
        return grid_of(values.astype(np.int8), (n_modes,))

    dims = sub.dims
    md = dims + ("mode",)
    data = {
        "eigenvalue_real": (md, grid_of(np.real(lam), (n_modes,)), {"units": "1/s"}),
        "eigenvalue_imag": (md, grid_of(np.imag(lam), (n_modes,)), {"units": "rad/s"}),
        "frequency_hz": (md, grid_of(imag / (2 * np.pi), (n_modes,)), {"units": "Hz"}),
        "period_s": (
            md,
            grid_of(
                np.where(imag > 0, 2 * np.pi / np.where(imag > 0, imag, 1.0), np.where(have, np.inf, np.nan)),
                (n_modes,),
            ),
            {"units": "s", "description": "damped period 2 pi / |Im lambda| (inf: a real eigenvalue)"},
        ),
        "damping_ratio": (
            md,
            grid_of(np.where(neutral, 0.0, zz), (n_modes,)),
            {"units": "1", "description": "-Re lambda / |lambda|; 0 where neutral (windless, see 'neutral')"},
        ),
        "neutral": (md, flag(neutral), {"description": NEUTRAL_NOTE}),
        "under_resolved": (md, flag(coarse), {"description": UNDER_RESOLVED_NOTE}),
        "growing": (md, flag(growing), {"description": "1 if Re lambda > 0"}),
        "label": (
            md,
            grid_of(np.where(have, np.argmax(np.nan_to_num(share, nan=-1.0), axis=-1), -1).astype(np.int8), (n_modes,)),
            {"description": "largest energy share: " + ", ".join(f"{i} {s}" for i, s in enumerate(SHARES))},
        ),
        "any_growing": (
            dims,
            grid_of(any_growing.astype(np.int8)),
            {"description": "1 if any eigenvalue of the point grows (tracked or not; neutral ones aside)"},
        ),
        "least_damped_zeta": (
            dims,
            grid_of(least_zeta),
            {
                "units": "1",
                "description": "smallest damping ratio of all eigenvalues, neutral ones and decaying under-resolved "
                "cable modes aside",
            },
        ),
        "least_damped_mode": (
            dims,
            grid_of(least_mode.astype(np.int16)),
            {"description": "its mode index (-1: not among the tracked modes, or none)"},
        ),
        "max_rate_rad_s": (
            dims,
            grid_of(fastest),
            {"units": "rad/s", "description": "largest |lambda| (the highest axial cable mode)"},
        ),
        "rk4_dt_limit_s": (
            dims,
            grid_of(dt_eigen),
            {
                "units": "s",
                "description": "largest RK4 step with every decaying lambda dt inside RK4's stability region",
            },
        ),
        "rk4_dt_estimate_s": (
            dims,
            grid_of(dt_estimate),
            {"units": "s", "description": "the pre-flight check's 2.8 / (2 c / l_u) (docs/model.md §12)"},
        ),
        "residual": (dims, grid_of(np.array([sc["residual"] for sc in scalars])), {"units": "1"}),
        "converged": (
            dims,
            grid_of(converged.astype(np.int8)),
            {"description": "1 if the steady state converged with every segment taut (else not linearised)"},
        ),
        "pivot": (dims, grid_of(np.array([sc["pivot"] for sc in scalars])), {"description": "0 P, 1 P1, 2 P2"}),
    }
    for k, sh in enumerate(SHARES):
        data[f"share_{sh}"] = (md, grid_of(share[..., k], (n_modes,)), {"units": "1"})
    if names:
        data["damping_ratio_gradient"] = (
            md + ("parameter",),
            grid_of(dzeta, (n_modes, len(names))),
            {"units": "per parameter unit", "method": "eigenvalue derivative through the equilibrium"},
        )
        data["eigenvalue_gradient_real"] = (
            md + ("parameter",),
            grid_of(np.real(dlam), (n_modes, len(names))),
            {"units": "1/s per parameter unit"},
        )
        data["eigenvalue_gradient_imag"] = (
            md + ("parameter",),
            grid_of(np.imag(dlam), (n_modes, len(names))),
            {"units": "rad/s per parameter unit"},
        )
    coords = {a.dim: labels.axis_coord(a.path, a.values) for a in sub.axes}
    coords["mode"] = ("mode", np.arange(n_modes))
    if names:
        coords["parameter"] = ("parameter", np.asarray(names))
        coords["parameter_value"] = ("parameter", np.asarray(sensitivity.get_values(spec.params, names)))
    return xr.Dataset(
        data,
        coords=coords,
        attrs={"zeta_min": cfg.zeta_min, "smooth": int(cfg.smooth), **labels.provenance(), **(attrs or {})},
    )


# the hull's quasi-steady tables (§3-4) hold for slow motions: a mode whose reduced frequency is above this is
# past what the aerodynamics models (reports say so beside a growing one; the scaled preset's is at k ~ 68)
QUASI_STEADY_MAX_REDUCED_FREQUENCY = 1.0


def reduced_frequency(frequency_hz: float, speed_m_s: float, hull_length_m: float) -> float:
    """k = omega L / (2 V): radians of motion per half hull length the flow travels (inf at V = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(np.divide(2.0 * np.pi * frequency_hz * hull_length_m, 2.0 * speed_m_s))


NEUTRAL_NOTE = (
    "1 where the wind is zero and |zeta| < ZETA_NEUTRAL: |V|V drag has zero slope at V = 0, so the linear "
    "model has no aerodynamic damping; what remains is the cable's structural damping or round-off"
)
UNDER_RESOLVED_NOTE = (
    "1 for a cable mode of wavelength <= 3 segments (its transverse shape changes sign at >= 2/3 of the "
    "neighbouring node pairs, up to the zig-zag): segment-mid velocities cancel, aero damping falls as "
    "cos^2 of half the phase step: a property of the lumped discretisation, not a physical risk"
)
