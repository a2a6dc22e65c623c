"""Generic RK4 scan: order on an analytic oscillator, time as k dt, decimation, monitor."""

import jax.numpy as jnp
import numpy as np
import pytest

from balloonjax.solve import integrate


def _sho(t, y, args):
    return jnp.stack([y[1], -(args**2) * y[0]]), y[0]


def test_rk4_order_on_harmonic_oscillator():
    # exact x(t) = cos(w t); RK4 global error ~ C dt^4: halving dt cuts it ~16x
    w, T = 2.0, 5.0
    errs = []
    for dt in (0.1, 0.05, 0.025, 0.0125):
        n = round(T / dt)
        y, _, _ = integrate.rk4_scan(
            _sho, jnp.array([1.0, 0.0]), w, dt=dt, n_saves=1, save_every=n, monitor=lambda a, t, x: a, acc0=0.0
        )
        errs.append(abs(float(y[0]) - np.cos(w * T)))
    slopes = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(slopes - 4.0) < 0.3), slopes


def test_frames_times_and_monitor():
    # frames at t = j * save_every * dt (initial and final included); monitor sees every step
    dt, every, saves = 0.01, 7, 5
    y, acc, frames = integrate.rk4_scan(
        _sho,
        jnp.array([1.0, 0.0]),
        1.0,
        dt=dt,
        n_saves=saves,
        save_every=every,
        monitor=lambda a, t, x: jnp.maximum(a, t),
        acc0=-1.0,
    )
    assert frames.shape == (saves + 1,)
    t = np.arange(saves + 1) * every * dt
    np.testing.assert_allclose(frames, np.cos(t), atol=1e-9)
    assert float(acc) == pytest.approx(saves * every * dt, rel=1e-15)  # final time k * dt, exact
    assert float(y[0]) == pytest.approx(float(frames[-1]), abs=1e-15)
