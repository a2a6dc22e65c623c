"""Wind fields W(t, y) as pure functions of (time, height, scenario) (docs/model.md §10).

Inertial x points upwind (where the nose points), so a horizontal wind of speed U is (-U, 0);
updraft (0, +w), downdraft (0, -w). Ramp shape r(t) in [0, 1] shared by both components.
"""

from __future__ import annotations

import jax.numpy as jnp

from balloonjax.model.params import WindParams


def ramp(w: WindParams, t_s) -> tuple:
    """Ramp r(t) and dr/dt [1/s]: linear clip((t - t0)/t_r, 0, 1) or C1 smoothstep 3s^2 - 2s^3."""
    s = jnp.clip((t_s - w.start_s) / w.ramp_s, 0.0, 1.0)
    # right-continuous slope: a step starting exactly at a corner sees the piece it enters
    inside = (t_s >= w.start_s) & (t_s < w.start_s + w.ramp_s)
    if w.smooth_ramp:
        return s * s * (3.0 - 2.0 * s), jnp.where(inside, 6.0 * s * (1.0 - s) / w.ramp_s, 0.0)
    return s, jnp.where(inside, 1.0 / w.ramp_s, 0.0)


def _shear(w: WindParams, y_m):
    """Power-law profile factor (max(y, 1)/y_ref)^p; exactly 1 for p = 0 (uniform, the paper)."""
    ratio = jnp.maximum(y_m, 1.0) / w.ref_height_m
    return jnp.where(w.shear_exponent == 0.0, 1.0, ratio**w.shear_exponent)


def components(w: WindParams, t_s, y_m, rate: bool = False) -> tuple:
    """(W_x, W_y) at time t and height(s) y [m/s], or with ``rate`` the local acceleration dW/dt at
    fixed height [m/s^2] (needed by added mass, §2); each shaped like y."""
    r, dr = ramp(w, t_s)
    f = dr if rate else r
    y_m = jnp.asarray(y_m)
    return -w.speed_m_s * f * _shear(w, y_m), jnp.broadcast_to(w.vertical_m_s * f, jnp.shape(y_m))


def velocity(w: WindParams, t_s, y_m) -> jnp.ndarray:
    """Wind velocity (inertial) at time t and height(s) y: shape y.shape + (2,) [m/s]."""
    return jnp.stack(components(w, t_s, y_m), axis=-1)


def acceleration(w: WindParams, t_s, y_m) -> jnp.ndarray:
    """Local wind acceleration dW/dt at fixed height(s) y [m/s^2], shape y.shape + (2,)."""
    return jnp.stack(components(w, t_s, y_m, rate=True), axis=-1)


def steady_time_s(w: WindParams):
    """A time at which the ramp is complete (r = 1, dr/dt = 0): for steady-state solves."""
    return w.start_s + w.ramp_s + 1.0
