"""Balloon aerodynamics: Table 1 polynomials (eqs 12-14), rate derivatives (eq 15), added mass
(eqs 18-20). Pure functions of params and relative air velocity.

Paper: "Analysis of Wind Field Response Characteristics of Tethered Balloon Systems".
Conventions, typo fixes and assumptions: docs/model.md §3-§5.
"""

from __future__ import annotations

import jax.numpy as jnp

from balloonjax.model import kernels
from balloonjax.model.params import AeroParams, BalloonParams

_TINY_V2 = 1e-24  # [m^2/s^2] below this the relative air speed is treated as zero


def polyval_ascending(coeffs: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
    """eq 14: C = a0 + a1 x + a2 x^2 + ... (Horner, coefficients ascending)."""
    acc = jnp.zeros_like(x)
    for k in range(coeffs.shape[-1] - 1, -1, -1):
        acc = acc * x + coeffs[..., k]
    return acc


def coefficients(aero: AeroParams, alpha_rad: jnp.ndarray) -> tuple:
    """Steady (C_l, C_d, C_m) at ``alpha_rad`` in (-pi, pi] (Table 1, variable in degrees)."""
    alpha_deg = jnp.rad2deg(alpha_rad)
    cl = aero.cl_scale * polyval_ascending(jnp.asarray(aero.cl), alpha_deg)
    cd = aero.cd_scale * polyval_ascending(jnp.asarray(aero.cd), alpha_deg)
    cm = aero.cm_scale * polyval_ascending(jnp.asarray(aero.cm), alpha_deg)
    return cl, cd, cm


def speed_and_alpha(ua_m_s, va_m_s) -> tuple:
    """|V_a| [m/s] and alpha = atan2(-v_a, u_a) [rad] of the body-axis air-relative velocity (u_a, v_a).

    Double-where guards keep value and gradient finite at V_a = 0 (windless trim): there the
    forces vanish through q anyway (docs/model.md §3).
    """
    v2 = ua_m_s * ua_m_s + va_m_s * va_m_s
    still = v2 < _TINY_V2
    ua_s = jnp.where(still, 1.0, ua_m_s)
    va_s = jnp.where(still, 0.0, va_m_s)
    speed = jnp.where(still, 0.0, jnp.sqrt(jnp.where(still, 1.0, v2)))
    return speed, kernels.atan2(-va_s, ua_s)


def tail_geometry(b: BalloonParams) -> tuple:
    """Tail horizontal reference area S_e [m^2] (two lower fins at 30 deg) and arm L_ro [m]."""
    s_e = 2.0 * (b.fin_tip_m - b.fin_root_m) * b.fin_chord_m * jnp.cos(jnp.deg2rad(30.0))
    return s_e, -b.fin_x_m


def steady_and_rate_loads(b: BalloonParams, aero: AeroParams, ua_m_s, va_m_s, omega_rad_s) -> tuple:
    """Aerodynamic force (body x, y) [N] and moment about O [N m] (eqs 12, 13, 15).

    (ua, va): body-axis velocity of O relative to the air. Body-axis reading of Table 1: C_d along
    +x_b, C_l along +y_b (docs/model.md §3). Rate terms use the dimensional tail-strip form of eq 15
    (docs/model.md §4): no 1/V_a singularity.
    """
    # materialised: fx, fy and m each end in their own kernel (dynamics), which would otherwise
    # recompute |V_a| and atan2 (benchmarks/README.md)
    speed, alpha = kernels.materialize(*speed_and_alpha(ua_m_s, va_m_s))
    cl, cd, cm = coefficients(aero, alpha)
    half_rho = 0.5 * b.rho_air_kg_m3
    q = half_rho * speed * speed
    s_e, l_ro = tail_geometry(b)
    rate = aero.rate_factor * half_rho * speed * s_e * aero.tail_lift_slope_rad * l_ro * omega_rad_s
    fx = cd * q * b.ref_area_m2
    fy = cl * q * b.ref_area_m2 + rate  # eq 15: C_l' term, + along y_b
    m = cm * q * b.volume_m3 - rate * l_ro  # eq 15: C_m' term opposes omega
    return fx, fy, m


def semi_axes_m(b: BalloonParams) -> tuple:
    """Equivalent prolate spheroid: a = L/2, b = sqrt(3 V / (4 pi a)) (docs/model.md §5)."""
    a = 0.5 * b.length_m
    return a, jnp.sqrt(3.0 * b.volume_m3 / (4.0 * jnp.pi * a))


def hull_added_mass(b: BalloonParams) -> tuple:
    """eq 18 (Lamb's coefficients for a prolate spheroid): m_1x, m_1y [kg], I_1z [kg m^2].

    I_1z = k' rho_A V_b (a^2 + b^2)/5: the paper's extra (a^2+b^2)/5 factor double counts (docs/model.md §5).
    """
    a, bb = semi_axes_m(b)
    e = jnp.sqrt(1.0 - (bb / a) ** 2)
    log_term = jnp.log((1.0 + e) / (1.0 - e))
    alpha0 = (1.0 - e**2) / e**3 * (log_term - 2.0 * e)
    beta0 = 1.0 / e**2 - (1.0 - e**2) / (2.0 * e**3) * log_term
    kx = alpha0 / (2.0 - alpha0)
    ky = beta0 / (2.0 - beta0)
    k3 = e**4 * (beta0 - alpha0) / ((2.0 - e**2) * (2.0 * e**2 - (2.0 - e**2) * (beta0 - alpha0)))
    m_air = b.rho_air_kg_m3 * b.volume_m3
    return kx * m_air, ky * m_air, k3 * m_air * (a**2 + bb**2) / 5.0


def fin_added_mass(b: BalloonParams) -> tuple:
    """eq 19 with constant r1, r2 over the chord: m_2y [kg], I_2z [kg m^2] (m_2x = 0)."""
    r1, r2, c = b.fin_tip_m, b.fin_root_m, b.fin_chord_m
    m2y = jnp.pi * b.rho_air_kg_m3 * c * (r1**2 - r2**2) ** 2 / r1**2
    i2z = m2y * (b.fin_x_m**2 + c**2 / 12.0)
    return b.fin_added_mass_scale * m2y, b.fin_added_mass_scale * i2z


def added_mass(b: BalloonParams) -> jnp.ndarray:
    """eq 20: diag(m_x^add, m_y^add, I_z^add) as a (3,) array [kg, kg, kg m^2]."""
    m1x, m1y, i1z = hull_added_mass(b)
    m2y, i2z = fin_added_mass(b)
    return jnp.stack([m1x, m1y + m2y, i1z + i2z])
