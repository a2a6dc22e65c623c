"""Lumped-mass elastic cable (paper Sec. 2.2, eqs 21-28; MODEL.md §8).

Nodes 0 (winch, fixed) .. n (knot on the balloon). Segment j joins nodes j-1 and j; its
unstretched length is l_u = L0 / n and the free nodes 1..n-1 each carry m = rho_c l_u.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from balloonjax.constants import G_M_S2
from balloonjax.params import AeroParams, CableParams

_EPS_V = 1e-8  # [m/s] smooth |v| = sqrt(v.v + eps^2): finite gradient at zero relative speed
RK4_STABILITY = 2.8  # RK4 imaginary-axis limit is 2 sqrt(2) = 2.83; 2.8 keeps a small margin


def unstretched_segment_m(c: CableParams):
    return c.length_m / c.n_segments


def node_mass_kg(c: CableParams):
    """Mass of one free node, rho_c l_u (eq 21 with g applied separately)."""
    return c.mass_per_length_kg_m * unstretched_segment_m(c)


def damping_n_s(c: CableParams):
    """ASSUMPTION (MODEL.md §8): eta = zeta_h l_u sqrt(EA rho_c) [N s] (strain-rate coefficient)."""
    return c.damping_ratio * unstretched_segment_m(c) * jnp.sqrt(c.ea_n * c.mass_per_length_kg_m)


def highest_axial_mode_rad_s(c: CableParams) -> float:
    """omega_max = 2 c_wave / l_u, c_wave = sqrt(EA / rho_c) (MODEL.md §12), host float."""
    wave = math.sqrt(float(c.ea_n) / float(c.mass_per_length_kg_m))
    return 2.0 * wave / float(unstretched_segment_m(c))


def max_stable_dt_s(c: CableParams) -> float:
    """Largest RK4 step for the highest axial mode: 2.8 / omega_max [s]."""
    return RK4_STABILITY / highest_axial_mode_rad_s(c)


def safe_norm(v: jnp.ndarray, eps: float) -> jnp.ndarray:
    """sqrt(v.v + eps^2) over the component axis 0 of v (2, ...): smooth, never zero."""
    return jnp.sqrt(v[0] * v[0] + v[1] * v[1] + eps * eps)


# Layout: node arrays are component-major, pos_m[0] = x, pos_m[1] = y, shape (2, n+1). XLA on CPU
# vectorises rows of one component far better than (n, 2) pairs (5.7x on the cable terms at a
# batch of 256, benchmarks/README.md); dynamics transposes once per RHS call.


def segment_geometry(pos_m: jnp.ndarray, vel_m_s: jnp.ndarray, l_u_m) -> tuple:
    """Length [m], unit tangent (2, n), strain and strain rate [1/s] of each segment.

    pos_m, vel_m_s: (2, n+1) node positions/velocities, winch first, knot last.
    Strain (l^2 - l_u^2) / (l_u (l + l_u)) avoids cancellation at strain ~1e-3..1e-5.
    """
    d = pos_m[:, 1:] - pos_m[:, :-1]
    dv = vel_m_s[:, 1:] - vel_m_s[:, :-1]
    l2 = d[0] * d[0] + d[1] * d[1]
    length = jnp.sqrt(jnp.maximum(l2, 1e-300))
    unit = d / length
    strain = (l2 - l_u_m**2) / (l_u_m * (length + l_u_m))
    strain_rate = (unit[0] * dv[0] + unit[1] * dv[1]) / l_u_m
    return length, unit, strain, strain_rate


def segment_tension(c: CableParams, strain, strain_rate, smooth: bool = False):
    """eq 22: T = max(EA eps + eta eps_dot, 0) when eps > 0, else exactly 0 (slack) [N].

    ``smooth``: softplus/sigmoid blend for gradients through slack (MODEL.md §8).
    """
    ea = c.ea_n
    raw = ea * strain + damping_n_s(c) * strain_rate
    if smooth:
        scale = 1e-3 * ea * 1e-3  # delta_T = 1e-3 EA eps_ref, eps_ref = 1e-3
        return scale * jax.nn.softplus(raw / scale) * jax.nn.sigmoid(strain / 1e-6)
    return jnp.where(strain > 0.0, jnp.maximum(raw, 0.0), 0.0)


def segment_aero(aero: AeroParams, c: CableParams, rho_air, vel_m_s, wind_mid_m_s, length_m, unit):
    """eqs 23-27 in cross-flow vector form (MODEL.md §8): force on each segment [N], (2, n).

    F = -1/2 rho d l [C_n |V_n| V_n + C_f |V| V], V = midpoint velocity - wind (2, n), V_n its part
    normal to the segment. Equals eq 24's C_D = 0.022 + 1.1 sin^3, C_L = 1.1 sin^2 cos with the
    lift sign following the tangent.
    """
    v_rel = 0.5 * (vel_m_s[:, 1:] + vel_m_s[:, :-1]) - wind_mid_m_s
    v_t = (v_rel[0] * unit[0] + v_rel[1] * unit[1]) * unit
    v_n = v_rel - v_t
    k = -0.5 * rho_air * c.diameter_m * length_m
    normal = aero.cable_normal_cd * safe_norm(v_n, _EPS_V) * v_n
    friction = aero.cable_friction_cd * safe_norm(v_rel, _EPS_V) * v_rel
    return k * (normal + friction)


def node_accelerations(c: CableParams, tension_n, unit, f_aero_n) -> jnp.ndarray:
    """eq 28 for free nodes 1..n-1, (2, n-1): m a = T_{i+1} e_{i+1} - T_i e_i - m g j + (F_i + F_{i+1})/2."""
    pull = tension_n * unit
    f = pull[:, 1:] - pull[:, :-1] + 0.5 * (f_aero_n[:, 1:] + f_aero_n[:, :-1])
    a = f / node_mass_kg(c)
    return jnp.stack([a[0], a[1] - G_M_S2])


def knot_force_n(tension_n, unit, f_aero_n) -> jnp.ndarray:
    """Force of the cable on the balloon at the knot (eq 29): -T_n e_n + F_n / 2 (inertial) [N], (2,)."""
    return -tension_n[-1] * unit[:, -1] + 0.5 * f_aero_n[:, -1]


def winch_force_n(c: CableParams, tension_n, unit, f_aero_n) -> jnp.ndarray:
    """Force the cable exerts on the winch [N], (2,): T_1 e_1 + F_1/2 - (m/2) g j (bottom half-segment)."""
    half_weight = 0.5 * node_mass_kg(c) * G_M_S2
    return tension_n[0] * unit[:, 0] + 0.5 * f_aero_n[:, 0] - jnp.array([0.0, half_weight])


def elastic_energy_j(c: CableParams, strain) -> jnp.ndarray:
    """Sum of 1/2 EA l_u eps^2 over taut segments [J] (the potential of eq 22 without damping)."""
    taut = jnp.where(strain > 0.0, strain, 0.0)
    return 0.5 * c.ea_n * unstretched_segment_m(c) * jnp.sum(taut * taut)
