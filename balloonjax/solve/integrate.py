"""Fixed-step integrators driven by ``lax.scan``: classic RK4 (paper eq 32) and the implicit TR-BDF2
(docs/model.md §19); generic, they import no physics.

Time is t0 + k dt (k an integer step index), never accumulated. Output is decimated: the
observable ``aux`` that ``f`` returns is recorded every ``save_every`` steps, and a running
``monitor`` reduction sees it at every step, so memory does not grow with the step count.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax.model import kernels

Pytree = Any
Array = jax.Array
RK4_RADIUS = 2.0 * math.sqrt(2.0)  # RK4's stability boundary on the imaginary axis


def _axpy(a, x, y):
    """Stage state y + a x, materialised: otherwise XLA recomputes it inside every kernel that reads
    the state (~9x for the cable nodes; benchmarks/README.md)."""
    return jax.tree_util.tree_map(lambda xi, yi: kernels.materialize(yi + a * xi), x, y)


def rk4_step(f: Callable, t, y: Pytree, args: Pytree, dt) -> tuple[Pytree, Pytree]:
    """One RK4 step of dy/dt = f(t, y, args)[0] (eq 32); returns (y_next, aux at (t, y))."""
    k1, aux = f(t, y, args)
    k2, _ = f(t + 0.5 * dt, _axpy(0.5 * dt, k1, y), args)
    k3, _ = f(t + 0.5 * dt, _axpy(0.5 * dt, k2, y), args)
    k4, _ = f(t + dt, _axpy(dt, k3, y), args)
    y_next = jax.tree_util.tree_map(
        lambda yi, a, b, c, d: yi + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d), y, k1, k2, k3, k4
    )
    return y_next, aux


def rk4_scan(
    f: Callable,
    y0: Pytree,
    args: Pytree,
    *,
    dt: float,
    n_saves: int,
    save_every: int,
    monitor: Callable,
    acc0: Pytree,
    t0: float = 0.0,
    unroll: int = 1,
    checkpoint: bool = False,
) -> tuple[Pytree, Pytree, Pytree]:
    """Integrate n_saves * save_every RK4 steps from (t0, y0).

    f(t, y, args) -> (dy, aux); monitor(acc, t, aux) -> acc is applied at every step (and at the
    final state). Returns (y_final, acc_final, frames) where frames stacks aux at
    t0 + j save_every dt for j = 0..n_saves (n_saves + 1 frames, initial and final included).
    ``checkpoint`` rematerialises each block in reverse mode (bounded gradient memory).
    """
    dt = jnp.asarray(dt, dtype=jnp.float64)

    def inner(carry, k):
        y, acc = carry
        t = t0 + k.astype(jnp.float64) * dt  # k: integer step index
        y_next, aux = rk4_step(f, t, y, args, dt)
        return (y_next, monitor(acc, t, aux)), None

    def block(carry, k0):
        carry, _ = jax.lax.scan(inner, carry, k0 + jnp.arange(save_every), unroll=unroll)
        y, acc = carry
        t_end = t0 + (k0 + save_every).astype(jnp.float64) * dt
        _, aux = f(t_end, y, args)
        return (y, monitor(acc, t_end, aux)), aux

    if checkpoint:
        block = jax.checkpoint(block)
    _, aux0 = f(jnp.asarray(t0, jnp.float64), y0, args)
    acc0 = monitor(acc0, jnp.asarray(t0, jnp.float64), aux0)
    (y, acc), frames = jax.lax.scan(block, (y0, acc0), jnp.arange(n_saves) * save_every)
    frames = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), aux0, frames)
    return y, acc, frames


# TR-BDF2 (Bank et al. 1985) as an ESDIRK (Hosea & Shampine 1996): c = (0, g, 1), a trapezoidal stage to
# t + g h and a BDF2 stage to t + h, one diagonal d = g / 2 (one Newton matrix I - d h J for both), stiffly
# accurate (the last stage is the step), L-stable, second order; the embedded third-order weights B_HAT
# give the error estimate. g = 2 - sqrt(2) makes the two stages' matrices equal.
TRBDF2_GAMMA = 2.0 - math.sqrt(2.0)
TRBDF2_D = TRBDF2_GAMMA / 2.0
TRBDF2_W = math.sqrt(2.0) / 4.0
TRBDF2_B = (TRBDF2_W, TRBDF2_W, TRBDF2_D)
TRBDF2_B_HAT = ((1.0 - TRBDF2_W) / 3.0, (3.0 * TRBDF2_W + 1.0) / 3.0, TRBDF2_D / 3.0)


def trbdf2_amplification(z):
    """R(z) of TR-BDF2 for y' = lambda y, z = lambda h: y_{n+1} = R(z) y_n (|R| -> 0 as |z| -> inf)."""
    d, w = TRBDF2_D, TRBDF2_W
    stage = (1.0 + d * z) / (1.0 - d * z)  # the trapezoidal stage to t + g h
    return (1.0 + w * z * (1.0 + stage)) / (1.0 - d * z)


def _combine(y, h, ks, weights):
    return jax.tree_util.tree_map(
        lambda yi, *k: yi + h * sum(wi * ki for wi, ki in zip(weights, k, strict=True)), y, *ks
    )


def _scaled_diff(a, b, s):
    return jax.tree_util.tree_map(lambda ai, bi: (ai - bi) * s, a, b)


@dataclasses.dataclass(frozen=True)
class Newton:
    """How the implicit stages are solved: ``factor(t, y, args, h_d)`` factors I - h_d J(t, y),
    ``solve(fac, r)`` applies its inverse to a state-shaped r, ``error(t, y, es, args)`` measures a
    stack of state-shaped errors (leading axis) as one non-negative number each (the caller's units).
    ``iterations`` Newton corrections per stage; the matrix is refreshed every ``refresh_every`` steps
    and reused in between (modified Newton)."""

    factor: Callable
    solve: Callable
    error: Callable
    iterations: int = 1
    refresh_every: int = 20


def _bdf2_residual(y, psi, k, hd):
    """y - psi - h d k: how far y is from the BDF2 stage equation y = psi + h d f(y), k = f(y)."""
    return jax.tree_util.tree_map(lambda yi, pi, ki: yi - pi - hd * ki, y, psi, k)


def _tree_stack(*trees):
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *trees)


def trbdf2_step(f: Callable, t, y: Pytree, args: Pytree, dt, fac, newton: Newton, psi_prev: Pytree):
    """One TR-BDF2 step with the Newton factor ``fac`` of I - d dt J: (y_next, aux at (t, y), error, psi3).

    error: the larger of the filtered local error estimate (I - d h J)^-1 h sum (b - b_hat) k (Hosea &
    Shampine's filter: bounded for stiff components) and the filtered residual of the previous step's
    BDF2 stage, (I - d h J)^-1 (y - psi3_prev - h d f(t, y)), which this step's f(t, y) gives for free:
    it measures how far the Newton iterations left that step from its stage equation. psi3: this step's
    stage constant, for the next step's residual."""
    d, g = TRBDF2_D, TRBDF2_GAMMA
    hd = dt * d
    k1, aux = f(t, y, args)

    def stage(t_s, psi, guess):
        z = guess
        for _ in range(newton.iterations):  # z <- z + M^-1 (psi + h d f(z) - z)
            fz, _ = f(t_s, z, args)
            resid = jax.tree_util.tree_map(lambda zi, pi, fi: pi + hd * fi - zi, z, psi, fz)
            z = _axpy(1.0, newton.solve(fac, resid), z)
        return z, _scaled_diff(z, psi, 1.0 / hd)

    psi2 = _combine(y, dt, [k1], [d])
    z2, k2 = stage(t + g * dt, psi2, _combine(y, dt, [k1], [g]))
    psi3 = _combine(y, dt, [k1, k2], [TRBDF2_W, TRBDF2_W])
    z3, k3 = stage(t + dt, psi3, _combine(psi3, dt, [k2], [d]))
    zero = jax.tree_util.tree_map(jnp.zeros_like, y)
    raw = _combine(zero, dt, [k1, k2, k3], [b - bh for b, bh in zip(TRBDF2_B, TRBDF2_B_HAT, strict=True)])
    resid_prev = _bdf2_residual(y, psi_prev, k1, hd)
    errors = newton.error(t, y, _tree_stack(newton.solve(fac, raw), newton.solve(fac, resid_prev)), args)
    return z3, aux, jnp.max(errors), psi3


def trbdf2_scan(
    f: Callable,
    y0: Pytree,
    args: Pytree,
    newton: Newton,
    *,
    dt: float,
    n_saves: int,
    save_every: int,
    monitor: Callable,
    acc0: Pytree,
    t0: float = 0.0,
    checkpoint: bool = False,
) -> tuple[Pytree, Pytree, Pytree, Array]:
    """:func:`rk4_scan` for TR-BDF2 steps: also returns the largest step error (``newton.error`` units).

    The Newton matrix is built at step k = 0, refresh_every, 2 refresh_every, ... (a ``lax.cond`` on
    the step index: under vmap every scenario refreshes at the same steps, so it stays a branch) and
    carried between; it is held out of differentiation (it only sets how fast Newton converges). The
    last step's BDF2 residual is measured by one more f at the end."""
    dt = jnp.asarray(dt, dtype=jnp.float64)
    hd = TRBDF2_D * dt

    def fresh(t, y):
        return jax.lax.stop_gradient(newton.factor(t, jax.lax.stop_gradient(y), args, hd))

    def inner(carry, k):
        y, acc, fac, err, psi = carry
        t = t0 + k.astype(jnp.float64) * dt
        fac = jax.lax.cond(k % newton.refresh_every == 0, lambda: fresh(t, y), lambda: fac)
        y_next, aux, e, psi = trbdf2_step(f, t, y, args, dt, fac, newton, psi)
        return (y_next, monitor(acc, t, aux), fac, jnp.maximum(err, e), psi), None

    def block(carry, k0):
        carry, _ = jax.lax.scan(inner, carry, k0 + jnp.arange(save_every))
        t_end = t0 + (k0 + save_every).astype(jnp.float64) * dt
        _, aux = f(t_end, carry[0], args)
        return (carry[0], monitor(carry[1], t_end, aux), *carry[2:]), aux

    if checkpoint:
        block = jax.checkpoint(block)
    t0a = jnp.asarray(t0, jnp.float64)
    k0, aux0 = f(t0a, y0, args)
    acc0 = monitor(acc0, t0a, aux0)
    psi0 = jax.tree_util.tree_map(lambda yi, ki: yi - hd * ki, y0, k0)  # residual 0 before the first step
    carry0 = (y0, acc0, fresh(t0a, y0), jnp.asarray(0.0), psi0)
    (y, acc, fac, err, psi), frames = jax.lax.scan(block, carry0, jnp.arange(n_saves) * save_every)
    t_end = t0a + n_saves * save_every * dt
    k_end, _ = f(t_end, y, args)
    resid = _bdf2_residual(y, psi, k_end, hd)
    err = jnp.maximum(err, jnp.max(newton.error(t_end, y, _tree_stack(newton.solve(fac, resid)), args)))
    frames = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), aux0, frames)
    return y, acc, frames, err


def rk4_dt_limit_s(lam: np.ndarray) -> float:
    """Largest RK4 step for which every decaying eigenvalue lambda dt lies inside RK4's stability
    region |1 + z + z^2/2 + z^3/6 + z^4/24| <= 1 (growing ones cannot be made stable by any step)."""
    lam = lam[(np.real(lam) <= 0) & (np.abs(lam) > 0)]
    if lam.size == 0:
        return math.inf
    direction = lam / np.abs(lam)
    s = np.linspace(1e-3, 3.0, 3000)[:, None]  # |z| along each eigenvalue's ray
    z = s * direction[None, :]
    amp = np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
    outside = amp > 1.0 + 1e-12
    first_out = np.argmax(outside, axis=0)  # the last |z| inside is the sample before (1e-3 resolution)
    radius = np.where(outside.any(axis=0), s[np.maximum(first_out - 1, 0), 0], 3.0)
    # on (near) the imaginary axis |R| - 1 ~ -|z|^6/72 is lost in round-off: RK4's exact 2 sqrt(2)
    radius = np.where(np.abs(np.real(direction)) < 1e-6, RK4_RADIUS, radius)
    return float(np.min(radius / np.abs(lam)))
