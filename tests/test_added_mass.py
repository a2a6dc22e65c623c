"""The added-mass terms' energy balance (docs/model.md §17): eq 30's gyroscopic force terms do work
(m_ay - m_ax) u_r v_r omega, which the form without them does not."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import lossless

import balloonjax as bj
from balloonjax.model import dynamics
from balloonjax.model.params import preset
from balloonjax.solve import equilibrium


def _lossless(p, gyroscopic):
    """Aero, wind and cable damping off; added mass on, with or without the gyroscopic terms."""
    return lossless(p, bj.Options(added_mass_gyroscopic=gyroscopic))


@jax.jit
def _energy_rate_and_gyro_power(p, y):
    """d/dt (mechanical + added-mass energy) along the RHS, and (m_ay - m_ax) u v omega [W]."""
    m = dynamics.prepare(p)

    def energy(s):
        return dynamics.mechanical_energy_j(m, s) + dynamics.added_mass_energy_j(m, s)

    rate = jax.jvp(energy, (y,), (dynamics.rhs(0.0, y, m),))[1]
    a = m.mass.added_kg
    u, v = y.vel_body_m_s[0], y.vel_body_m_s[1]
    return rate, (a[1] - a[0]) * u * v * y.rate_rad_s


@pytest.mark.parametrize("system", ["full", "scaled"])
def test_gyroscopic_added_mass_terms_do_net_work(system):
    p0 = preset(system, 6)
    y_rest = equilibrium.polished_windless_state(p0)
    rng = np.random.default_rng(3)
    scale = 2.0 if system == "full" else 0.5
    for _ in range(5):  # random motions of hull and cable about the windless shape
        y = y_rest.replace(
            pos_m=y_rest.pos_m + rng.normal(0, 0.1 * scale, 2),
            pitch_rad=y_rest.pitch_rad + rng.normal(0, 0.1),
            vel_body_m_s=jnp.asarray(rng.normal(0, scale, 2)),
            rate_rad_s=jnp.asarray(rng.normal(0, 0.2)),
            node_vel_m_s=jnp.asarray(rng.normal(0, scale, y_rest.node_vel_m_s.shape)),
        )
        rate_kirchhoff, gyro = _energy_rate_and_gyro_power(_lossless(p0, True), y)
        rate_consistent, _ = _energy_rate_and_gyro_power(_lossless(p0, False), y)
        assert abs(float(gyro)) > 1e-4  # [W]: the motion has u v omega
        # eq 30's form: the system's energy changes by exactly the gyroscopic terms' power
        np.testing.assert_allclose(float(rate_kirchhoff), float(gyro), rtol=1e-9, atol=1e-9 * abs(float(gyro)))
        # without them the added-mass terms are conservative: no energy change at all
        assert abs(float(rate_consistent)) < 1e-9 * abs(float(gyro))
