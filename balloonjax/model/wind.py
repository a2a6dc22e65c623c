"""Wind fields W(t, y) as pure functions of (time, height, scenario) (docs/model.md §10, §15).

Inertial x points upwind (where the nose points), so a horizontal wind of speed U is (-U, 0);
updraft (0, +w), downdraft (0, -w). The mean wind ramps in by r(t) in [0, 1]; a discrete gust and
turbulence (a sampled :class:`~balloonjax.model.turbulence.Field`) add to it.
"""

from __future__ import annotations

import jax.numpy as jnp

from balloonjax.model import turbulence
from balloonjax.model.params import WindParams

MIN_GUST_SPEED_M_S = turbulence.MIN_TAYLOR_SPEED_M_S  # a gust given as a length passes at least this fast


def ramp(w: WindParams, t_s) -> tuple:
    """Ramp r(t) and dr/dt [1/s]: linear clip((t - t0)/t_r, 0, 1) or C1 smoothstep 3s^2 - 2s^3."""
    s = jnp.clip((t_s - w.start_s) / w.ramp_s, 0.0, 1.0)
    # right-continuous slope: a step starting exactly at a corner sees the piece it enters
    inside = (t_s >= w.start_s) & (t_s < w.start_s + w.ramp_s)
    if w.smooth_ramp:
        return s * s * (3.0 - 2.0 * s), jnp.where(inside, 6.0 * s * (1.0 - s) / w.ramp_s, 0.0)
    return s, jnp.where(inside, 1.0 / w.ramp_s, 0.0)


def gust_duration_s(w: WindParams):
    """The gust's duration T [s]: gust_length_m / speed (frozen, passing at the mean speed) when the
    length is given (> 0), else gust_duration_s."""
    return jnp.where(
        w.gust_length_m > 0, w.gust_length_m / jnp.maximum(w.speed_m_s, MIN_GUST_SPEED_M_S), w.gust_duration_s
    )


def gust(w: WindParams, t_s) -> tuple:
    """Gust shape g(t) and dg/dt [1/s], zero outside [t_g, t_g + T] and C1 at its ends (tau = (t - t_g)/T):
    "1-cosine" g = (1 - cos 2 pi tau) / 2 (peak 1 at tau = 1/2); "iec-eog" (IEC 61400-1 extreme operating
    gust) g = -0.37 sin(3 pi tau)(1 - cos 2 pi tau) (dips of -0.268 at tau = 0.234 and 0.766 around a
    peak of 0.74 at 1/2)."""
    big_t = gust_duration_s(w)
    tau = (t_s - w.gust_start_s) / big_t
    inside = (tau >= 0.0) & (tau < 1.0)
    c2, s2 = jnp.cos(2 * jnp.pi * tau), jnp.sin(2 * jnp.pi * tau)
    if w.gust == "1-cosine":
        g, dg = 0.5 * (1.0 - c2), jnp.pi * s2
    else:
        s3, c3 = jnp.sin(3 * jnp.pi * tau), jnp.cos(3 * jnp.pi * tau)
        g, dg = -0.37 * s3 * (1.0 - c2), -0.37 * (3 * jnp.pi * c3 * (1.0 - c2) + 2 * jnp.pi * s3 * s2)
    return jnp.where(inside, g, 0.0), jnp.where(inside, dg / big_t, 0.0)


def _shear(w: WindParams, y_m):
    """Profile factor s(y), 1 at the reference height: power law (max(y, 1)/y_ref)^p, exactly 1 for
    p = 0 (uniform, the paper); or logarithmic ln(max(y, 1, z0)/z0) / ln(y_ref/z0) (0 at and below z0)."""
    if w.shear == "log":
        z0 = w.roughness_m
        return jnp.log(jnp.maximum(jnp.maximum(y_m, 1.0), z0) / z0) / jnp.log(w.ref_height_m / z0)
    ratio = jnp.maximum(y_m, 1.0) / w.ref_height_m
    return jnp.where(w.shear_exponent == 0.0, 1.0, ratio**w.shear_exponent)


def components(w: WindParams, t_s, y_m, rate: bool = False, gusts: tuple | None = None) -> tuple:
    """(W_x, W_y) at time t and height(s) y [m/s], or with ``rate`` the local acceleration dW/dt at
    fixed height [m/s^2] (needed by added mass, §2); each shaped like y. ``gusts``: the turbulence at
    those points at t, ((u', w'), (du'/dt, dw'/dt)) shaped like y (:func:`turbulence.at_points`; the
    rates are read only with ``rate``); None: the mean wind and gust only, as steady solves use."""
    r, dr = ramp(w, t_s)
    f = dr if rate else r
    y_m = jnp.asarray(y_m)
    wx = -w.speed_m_s * f * _shear(w, y_m)
    wy = jnp.broadcast_to(w.vertical_m_s * f, jnp.shape(y_m))
    if w.gust != "none":
        g = gust(w, t_s)[1 if rate else 0]
        wx, wy = wx - w.gust_speed_m_s * g, wy + w.gust_vertical_m_s * g
    if gusts is not None:
        (u, v), rates = gusts
        if rate:  # d(r u')/dt at fixed height
            u, v = dr * u + r * rates[0], dr * v + r * rates[1]
        else:
            u, v = r * u, r * v
        wx, wy = wx - u, wy + v
    return wx, wy


def velocity(w: WindParams, t_s, y_m) -> jnp.ndarray:
    """The mean wind and gust at time t and height(s) y: shape y.shape + (2,) [m/s]."""
    return jnp.stack(components(w, t_s, y_m), axis=-1)


def acceleration(w: WindParams, t_s, y_m) -> jnp.ndarray:
    """Their local acceleration dW/dt at fixed height(s) y [m/s^2], shape y.shape + (2,)."""
    return jnp.stack(components(w, t_s, y_m, rate=True), axis=-1)


def steady_time_s(w: WindParams):
    """A time at which the ramp (and any gust) is over (r = 1, dr/dt = 0, g = 0): for steady-state solves."""
    end = w.start_s + w.ramp_s
    if w.gust != "none":
        end = jnp.maximum(end, w.gust_start_s + gust_duration_s(w))
    return end + 1.0
