"""Rigid balloon: mass properties, mass matrix, gravity/buoyancy/tether loads, pivot switching.

Paper eqs 1-11, 29-30 with MODEL.md §1-§2, §6-§7 (typo fixes: B_x -> B_y, eq 11 is M_T, CoM terms
carry the rigid mass only, centripetal x-term, CCW-positive moments).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax import aero
from balloonjax.constants import G_M_S2
from balloonjax.params import BalloonParams, CableParams, Options

# Gauss-Legendre nodes for the thin-shell inertia integral over the spheroid's polar angle.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(64)


class Rotation:
    """R(theta) = L'^T (eq 1 transposed; CCW theta), applied elementwise (no dot ops: on CPU a
    2x2 ``dot`` is a separate kernel call, elementwise math fuses)."""

    def __init__(self, theta_rad):
        self.c, self.s = jnp.cos(theta_rad), jnp.sin(theta_rad)

    def apply(self, v):
        """Body -> inertial components of v (..., 2)."""
        return jnp.stack([self.c * v[..., 0] - self.s * v[..., 1], self.s * v[..., 0] + self.c * v[..., 1]], -1)

    def inv(self, v):
        """Inertial -> body components (L' v, eq 1) of v (..., 2)."""
        return jnp.stack([self.c * v[..., 0] + self.s * v[..., 1], -self.s * v[..., 0] + self.c * v[..., 1]], -1)


def rotation(theta_rad) -> Rotation:
    return Rotation(theta_rad)


def matvec(a, x):
    """a @ x for a small dense matrix, as a fusable elementwise product and row sum."""
    return jnp.sum(a * x[None, :], axis=-1)


def cross2(a, b):
    """Scalar 2-D cross product a_x b_y - a_y b_x (CCW-positive moment of b about a's origin)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def shell_gyration_m2(b: BalloonParams):
    """Thin prolate-spheroid shell: mean of x^2 + r^2/2 over the surface [m^2] (MODEL.md §6)."""
    a, bb = aero.semi_axes_m(b)
    t = (jnp.asarray(_GL_X) + 1.0) * (jnp.pi / 2)
    w = jnp.asarray(_GL_W) * (jnp.pi / 2)
    x, r = a * jnp.cos(t), bb * jnp.sin(t)
    da = r * jnp.sqrt((a * jnp.sin(t)) ** 2 + (bb * jnp.cos(t)) ** 2)
    return jnp.sum(w * da * (x * x + 0.5 * r * r)) / jnp.sum(w * da)


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=[
        "m_t_kg",
        "first_moment_kg_m",
        "inertia_o_kg_m2",
        "added_kg",
        "mass_matrix",
        "mass_matrix_inv",
        "m_top_kg",
    ],
    meta_fields=[],
)
@dataclasses.dataclass(frozen=True)
class MassProperties:
    """Rigid-body mass data about O in body axes (MODEL.md §2): m_t, c, I_O, added masses, M, M^-1.

    Gravity acts on m_ball and m_top only: the gas weight is inside the net buoyancy (static_loads).
    """

    m_t_kg: jnp.ndarray
    first_moment_kg_m: jnp.ndarray
    inertia_o_kg_m2: jnp.ndarray
    added_kg: jnp.ndarray
    mass_matrix: jnp.ndarray
    mass_matrix_inv: jnp.ndarray
    m_top_kg: jnp.ndarray


def mass_properties(b: BalloonParams, c: CableParams, opts: Options) -> MassProperties:
    """Build m_t, c, I_O and the constant body-axis mass matrix (factored once per parameter set)."""
    m_top = 0.5 * c.mass_per_length_kg_m * c.length_m / c.n_segments  # top half-segment (§8)
    m_he = b.rho_gas_kg_m3 * b.volume_m3
    r_g, r_b, r_t = (jnp.asarray(v) for v in (b.r_g_m, b.r_b_m, b.r_t_m))
    m_t = b.mass_kg + m_he + m_top
    first = b.mass_kg * r_g + m_he * r_b + m_top * r_t
    a, bb = aero.semi_axes_m(b)
    f = b.envelope_mass_fraction
    i_ball = f * b.mass_kg * shell_gyration_m2(b) + b.mass_kg * jnp.sum(r_g * r_g) / (1.0 - f)
    i_he = b.gas_inertia_factor * m_he * (a * a + bb * bb) / 5.0
    i_o = i_ball + i_he + m_top * jnp.sum(r_t * r_t)
    added = aero.added_mass(b) if opts.added_mass else jnp.zeros(3)
    mm = jnp.array(
        [
            [m_t + added[0], 0.0, -first[1]],
            [0.0, m_t + added[1], first[0]],
            [-first[1], first[0], i_o + added[2]],
        ]
    )
    return MassProperties(m_t, first, i_o, added, mm, _inverse3(mm), m_top)


def _inverse3(a):
    """Closed-form 3x3 inverse (adjugate / determinant): fusable and batchable, unlike LAPACK calls."""
    cof = jnp.stack([jnp.cross(a[1], a[2]), jnp.cross(a[2], a[0]), jnp.cross(a[0], a[1])])
    return cof.T / jnp.dot(a[0], cof[0])


def knot_position(b: BalloonParams, opts: Options, node_body_m) -> tuple:
    """Active knot K (body axes) from the first free cable node's body position (MODEL.md §7).

    beta = angle of the unit vector from that node toward R_T. beta1 <= beta <= beta2: K = R_T;
    beta < beta1: K = P1 + l1 unit(x_c - P1); beta > beta2: K = P2 + l2 unit(x_c - P2). K is
    continuous across the switch. Returns (K, pivot index 0/1/2 as float, beta [rad]).
    """
    r_t = jnp.asarray(b.r_t_m)
    to_knot = r_t - node_body_m
    beta = jnp.arctan2(to_knot[1], to_knot[0])
    if not opts.rotation_switching:
        return r_t, jnp.zeros(()), beta
    p1, p2 = jnp.asarray(b.r_p1_m), jnp.asarray(b.r_p2_m)
    u1, u2 = p1 - r_t, p2 - r_t

    def on_branch(p, length):
        d = node_body_m - p
        return p + length * d / jnp.sqrt(jnp.sum(d * d))

    k1 = on_branch(p1, jnp.sqrt(jnp.sum(u1 * u1)))
    k2 = on_branch(p2, jnp.sqrt(jnp.sum(u2 * u2)))
    if opts.smooth_switch:
        beta1, beta2 = jnp.arctan2(u1[1], u1[0]), jnp.arctan2(u2[1], u2[0])
        w1 = jax.nn.sigmoid((beta1 - beta) / opts.switch_width_rad)
        w2 = jax.nn.sigmoid((beta - beta2) / opts.switch_width_rad)
        scale = jnp.minimum(1.0, 1.0 / (w1 + w2))
        w1, w2 = w1 * scale, w2 * scale
        knot = (1.0 - w1 - w2) * r_t + w1 * k1 + w2 * k2
        pivot = jnp.where(w1 > 0.5, 1.0, jnp.where(w2 > 0.5, 2.0, 0.0))
        return knot, pivot, beta
    below1 = cross2(u1, to_knot) < 0.0  # beta < beta1: P2's branch slack
    above2 = cross2(to_knot, u2) < 0.0  # beta > beta2: P1's branch slack
    knot = jnp.where(below1, k1, jnp.where(above2, k2, r_t))
    pivot = jnp.where(below1, 1.0, jnp.where(above2, 2.0, 0.0))
    return knot, pivot, beta


def branch_angles_rad(b: BalloonParams) -> tuple:
    """beta1, beta2: body-axis angles of the branch cables P->P1, P->P2 (MODEL.md §7)."""
    r_t = jnp.asarray(b.r_t_m)
    u1, u2 = jnp.asarray(b.r_p1_m) - r_t, jnp.asarray(b.r_p2_m) - r_t
    return jnp.arctan2(u1[1], u1[0]), jnp.arctan2(u2[1], u2[0])


def static_loads(b: BalloonParams, mp: MassProperties, theta_rad) -> tuple:
    """Gravity (m_ball at R_G, m_top at R_T) and buoyancy at R_B: body force [N], moment [N m].

    eqs 6-9 with the gas weight inside the net buoyancy (MODEL.md §2).
    """
    down = rotation(theta_rad).inv(jnp.array([0.0, -G_M_S2]))  # body components of g
    g_ball = b.mass_kg * down
    g_top = mp.m_top_kg * down
    buoy = -(b.rho_air_kg_m3 - b.rho_gas_kg_m3) * b.volume_m3 * down
    force = g_ball + g_top + buoy
    moment = (
        cross2(jnp.asarray(b.r_g_m), g_ball) + cross2(jnp.asarray(b.r_t_m), g_top) + cross2(jnp.asarray(b.r_b_m), buoy)
    )
    return force, moment
