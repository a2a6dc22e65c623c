"""Classic fixed-step RK4 (paper eq 32) driven by ``lax.scan``; generic, imports no physics.

Time is t0 + k dt (k an integer step index), never accumulated. Output is decimated: the
observable ``aux`` that ``f`` returns is recorded every ``save_every`` steps, and a running
``monitor`` reduction sees it at every step, so memory does not grow with the step count.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax.model import kernels

Pytree = Any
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
