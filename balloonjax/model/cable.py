"""Lumped-mass elastic cable (paper Sec. 2.2, eqs 21-28; docs/model.md §8).

Nodes 0 (winch, fixed) .. n (knot on the balloon). Segment j joins nodes j-1 and j; its
unstretched length is l_u = L0 / n and the free nodes 1..n-1 each carry m = rho_c l_u.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax.model import kernels
from balloonjax.model.constants import G_M_S2
from balloonjax.model.params import AeroParams, CableParams

_EPS_V = 1e-8  # [m/s] regularises |V| at zero relative speed (segment_aero)


def unstretched_segment_m(c: CableParams):
    return c.length_m / c.n_segments


def node_mass_kg(c: CableParams):
    """Mass of one free node, rho_c l_u (eq 21 with g applied separately)."""
    return c.mass_per_length_kg_m * unstretched_segment_m(c)


def damping_n_s(c: CableParams):
    """ASSUMPTION (docs/model.md §8): eta = EA tau + zeta_h l_u sqrt(EA rho_c) [N s] (strain-rate coefficient).

    EA tau is the tether's Kelvin-Voigt damping (T = EA (eps + tau eps_dot)), the same for every mesh;
    zeta_h l_u sqrt(EA rho_c) damps the highest discrete axial mode at ratio zeta_h and shrinks with l_u.
    """
    numerical = c.high_mode_damping_ratio * unstretched_segment_m(c) * jnp.sqrt(c.ea_n * c.mass_per_length_kg_m)
    return c.ea_n * c.retardation_time_s + numerical


def highest_axial_mode_rad_s(c: CableParams) -> float:
    """omega_max = 2 c_wave / l_u, c_wave = sqrt(EA / rho_c) (docs/model.md §12), host float."""
    wave = math.sqrt(float(c.ea_n) / float(c.mass_per_length_kg_m))
    return 2.0 * wave / float(unstretched_segment_m(c))


AXIAL_MODE_SAMPLES = 64  # modes k taken evenly from 1..n (all of them up to n = 64): the limit is smooth in k


def chain_eigenvalues(omega_max_rad_s: float, n: int, eta_over_ea_s: float) -> np.ndarray:
    """Eigenvalues [1/s] of a chain's discrete axial modes, host complex (2 min(n, 64),) (docs/model.md §12).

    The chain's modes omega_k = omega_max sin(k pi / 2n), k = 1..n (a fixed-fixed chain's, the top
    one at omega_max: a bound on the coupled system's); the damping is stiffness-proportional, so
    each mode keeps its shape with zeta_k = omega_k eta / (2 EA): lambda = omega (-zeta +- sqrt(zeta^2 - 1)).
    Beyond 64 segments, 64 of the modes, the top one included (memory stays bounded at any n).
    """
    k = np.unique(np.round(np.linspace(1, n, min(n, AXIAL_MODE_SAMPLES))))
    omega = omega_max_rad_s * np.sin(k * np.pi / (2 * n))
    zeta = omega * eta_over_ea_s / 2.0
    root = np.sqrt(zeta.astype(complex) ** 2 - 1.0)
    return np.concatenate([omega * (-zeta + root), omega * (-zeta - root)])


# Layout: every function takes and returns x and y components as separate arrays over segments
# (n,) or nodes (n+1,), winch first, knot last. XLA then vectorises each component row and never
# fuses a component stack over a shared producer (benchmarks/README.md).


def segment_geometry(px_m, py_m, vx_m_s, vy_m_s, l_u_m) -> tuple:
    """Length [m], unit tangent (e_x, e_y), strain and strain rate [1/s] of each segment (n,).

    Strain (l - l_u) / l_u: for -1/2 <= strain <= 1 the difference l - l_u is exact (Sterbenz),
    so the error is the rounding of l, ~1e-16 absolute, as for the (l^2 - l_u^2) / (l_u (l + l_u))
    form, at one division less.
    """
    dx, dy = px_m[1:] - px_m[:-1], py_m[1:] - py_m[:-1]
    length = jnp.sqrt(jnp.maximum(dx * dx + dy * dy, 1e-300))
    inv_length = 1.0 / length
    ex, ey = dx * inv_length, dy * inv_length
    inv_lu = 1.0 / l_u_m
    strain = (length - l_u_m) * inv_lu
    strain_rate = (ex * (vx_m_s[1:] - vx_m_s[:-1]) + ey * (vy_m_s[1:] - vy_m_s[:-1])) * inv_lu
    return length, ex, ey, strain, strain_rate


def segment_tension(c: CableParams, strain, strain_rate, smooth: bool = False, compression: bool = False):
    """eq 22: T = max(EA eps + eta eps_dot, 0) when eps > 0, else exactly 0 (slack) [N].

    ``smooth``: softplus/sigmoid blend for gradients through slack (docs/model.md §8). ``compression``:
    the linear law EA eps + eta eps_dot at every strain (Options.compression, the Newton matrix's, §19).
    """
    ea = c.ea_n
    raw = ea * strain + damping_n_s(c) * strain_rate
    if compression:
        return raw
    if smooth:
        scale = 1e-3 * ea * 1e-3  # delta_T = 1e-3 EA eps_ref, eps_ref = 1e-3
        return scale * jax.nn.softplus(raw / scale) * jax.nn.sigmoid(strain / 1e-6)
    return jnp.where(strain > 0.0, jnp.maximum(raw, 0.0), 0.0)


def segment_aero(aero: AeroParams, c: CableParams, rho_air, vx_m_s, vy_m_s, wind_x_m_s, wind_y_m_s, length_m, ex, ey):
    """eqs 23-27 in cross-flow vector form (docs/model.md §8): force (x, y) on each segment [N], (n,).

    F = -1/2 rho d l [C_n |V_n| V_n + C_f |V| V], V = midpoint velocity - wind, V_n its part normal
    to the segment. Equals eq 24's C_D = 0.022 + 1.1 sin^3, C_L = 1.1 sin^2 cos with the lift sign
    following the tangent. Wind is given at the segment midpoints (n,) or as a scalar.

    In 2-D, V_n = c (-e_y, e_x) with c = e x V = e_x V_y - e_y V_x, so |V_n| V_n = |c| c (-e_y, e_x):
    no projection and no square root (|c| c is C^1, so it needs no regularisation; docs/model.md's
    sqrt(V_n.V_n + eps^2) differs from it by < eps |V_n|). |V| keeps sqrt(V.V + eps^2).
    """
    rx = 0.5 * (vx_m_s[1:] + vx_m_s[:-1]) - wind_x_m_s
    ry = 0.5 * (vy_m_s[1:] + vy_m_s[:-1]) - wind_y_m_s
    cross = ex * ry - ey * rx
    k = -0.5 * rho_air * c.diameter_m * length_m
    kn = k * aero.cable_normal_cd * jnp.abs(cross) * cross
    kf = k * aero.cable_friction_cd * jnp.sqrt(rx * rx + ry * ry + _EPS_V * _EPS_V)
    kn, kf = kernels.materialize(kn, kf)
    return kf * rx - kn * ey, kf * ry + kn * ex


def node_accelerations(c: CableParams, pull_x_n, pull_y_n, f_aero_x_n, f_aero_y_n) -> tuple:
    """eq 28 for free nodes 1..n-1, (n-1,) each: m a = T_{i+1} e_{i+1} - T_i e_i - m g j + (F_i + F_{i+1})/2.

    pull = T e per segment (n,).
    """
    inv_m = 1.0 / node_mass_kg(c)
    ax = (pull_x_n[1:] - pull_x_n[:-1] + 0.5 * (f_aero_x_n[1:] + f_aero_x_n[:-1])) * inv_m
    ay = (pull_y_n[1:] - pull_y_n[:-1] + 0.5 * (f_aero_y_n[1:] + f_aero_y_n[:-1])) * inv_m - G_M_S2
    return ax, ay


def knot_force_n(pull_x_n, pull_y_n, f_aero_x_n, f_aero_y_n) -> tuple:
    """Force of the cable on the balloon at the knot (eq 29): -T_n e_n + F_n / 2 (inertial) [N]."""
    return -pull_x_n[-1] + 0.5 * f_aero_x_n[-1], -pull_y_n[-1] + 0.5 * f_aero_y_n[-1]


def winch_force_n(c: CableParams, pull_x_n, pull_y_n, f_aero_x_n, f_aero_y_n) -> tuple:
    """Force the cable exerts on the winch [N]: T_1 e_1 + F_1/2 - (m/2) g j (bottom half-segment)."""
    half_weight = 0.5 * node_mass_kg(c) * G_M_S2
    return pull_x_n[0] + 0.5 * f_aero_x_n[0], pull_y_n[0] + 0.5 * f_aero_y_n[0] - half_weight


def elastic_energy_j(c: CableParams, strain) -> jnp.ndarray:
    """Sum of 1/2 EA l_u eps^2 over taut segments [J] (the potential of eq 22 without damping)."""
    taut = jnp.where(strain > 0.0, strain, 0.0)
    return 0.5 * c.ea_n * unstretched_segment_m(c) * jnp.sum(taut * taut)
