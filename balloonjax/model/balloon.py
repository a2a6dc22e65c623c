"""Rigid balloon: mass properties, mass matrix, gravity/buoyancy/tether loads, pivot switching.

Paper eqs 1-11, 29-30 with docs/model.md §1-§2, §6-§7 (typo fixes: B_x -> B_y, eq 11 is M_T, CoM terms
carry the rigid mass only, centripetal x-term, CCW-positive moments).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax.model import aero, kernels
from balloonjax.model.constants import G_M_S2
from balloonjax.model.params import BalloonParams, CableParams, Options, lifted_mass_kg
from balloonjax.model.tree import Array, pytree

# Gauss-Legendre nodes for the thin-shell inertia integral over the spheroid's polar angle.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(64)


class Rotation:
    """R(theta) = L'^T (eq 1 transposed; CCW theta) on (x, y) components.

    ``to_inertial`` / ``to_body`` take and return components (no stacking: the RHS keeps x and y
    apart so XLA never fuses a stack over a shared producer); ``apply`` / ``inv`` are the same maps
    on (2, ...) arrays for the callers outside the RHS. cos and sin come from the vectorisable
    :func:`~balloonjax.model.kernels.sincos` (benchmarks/TRICKS.md: materialising them no longer pays).
    """

    def __init__(self, theta_rad):
        self.s, self.c = kernels.sincos(theta_rad)

    def to_inertial(self, x, y):
        """Body -> inertial components."""
        return self.c * x - self.s * y, self.s * x + self.c * y

    def to_body(self, x, y):
        """Inertial -> body components (L' v, eq 1)."""
        return self.c * x + self.s * y, -self.s * x + self.c * y

    def apply(self, v):
        """Body -> inertial of a (2, ...) array."""
        return jnp.stack(self.to_inertial(v[0], v[1]))

    def inv(self, v):
        """Inertial -> body of a (2, ...) array."""
        return jnp.stack(self.to_body(v[0], v[1]))


def rotation(theta_rad) -> Rotation:
    return Rotation(theta_rad)


def cross2(ax, ay, bx, by):
    """Scalar 2-D cross product a_x b_y - a_y b_x (CCW-positive moment of b about a's origin)."""
    return ax * by - ay * bx


def shell_gyration_m2(b: BalloonParams):
    """Thin prolate-spheroid shell: mean of x^2 + r^2/2 over the surface [m^2] (docs/model.md §6)."""
    a, bb = aero.semi_axes_m(b)
    t = (jnp.asarray(_GL_X) + 1.0) * (jnp.pi / 2)
    w = jnp.asarray(_GL_W) * (jnp.pi / 2)
    x, r = a * jnp.cos(t), bb * jnp.sin(t)
    da = r * jnp.sqrt((a * jnp.sin(t)) ** 2 + (bb * jnp.cos(t)) ** 2)
    return jnp.sum(w * da * (x * x + 0.5 * r * r)) / jnp.sum(w * da)


@pytree
class MassProperties:
    """Rigid-body mass data about O in body axes (docs/model.md §2): m_t, c, I_O, added masses, M, M^-1.

    Gravity acts on m_ball and m_top only: the gas weight is inside the net buoyancy (static_loads).
    """

    m_t_kg: Array
    first_moment_kg_m: Array
    inertia_o_kg_m2: Array
    added_kg: Array
    mass_matrix: Array
    mass_matrix_inv: Array
    m_top_kg: Array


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


def knot_position(b: BalloonParams, opts: Options, node_x_m, node_y_m) -> tuple:
    """Active knot K (body axes) from the first free cable node's body position (docs/model.md §7).

    beta = angle of the unit vector from that node toward R_T. beta1 <= beta <= beta2: K = R_T;
    beta < beta1: K = P1 + l1 unit(x_c - P1); beta > beta2: K = P2 + l2 unit(x_c - P2). K is
    continuous across the switch. Returns (K_x, K_y, pivot index 0/1/2 as float, beta [rad]).
    """
    rtx, rty = b.r_t_m[0], b.r_t_m[1]
    tx, ty = rtx - node_x_m, rty - node_y_m  # node -> R_T
    beta = kernels.atan2(ty, tx)
    if not opts.rotation_switching:
        zero = jnp.zeros_like(tx)
        return rtx + zero, rty + zero, zero, beta
    p1x, p1y, p2x, p2y = b.r_p1_m[0], b.r_p1_m[1], b.r_p2_m[0], b.r_p2_m[1]
    u1x, u1y, u2x, u2y = p1x - rtx, p1y - rty, p2x - rtx, p2y - rty

    def on_branch(px, py, length):
        dx, dy = node_x_m - px, node_y_m - py
        k = length / jnp.sqrt(dx * dx + dy * dy)
        return px + k * dx, py + k * dy

    k1x, k1y = on_branch(p1x, p1y, jnp.sqrt(u1x * u1x + u1y * u1y))
    k2x, k2y = on_branch(p2x, p2y, jnp.sqrt(u2x * u2x + u2y * u2y))
    if opts.smooth_switch:
        beta1, beta2 = jnp.arctan2(u1y, u1x), jnp.arctan2(u2y, u2x)
        w1 = jax.nn.sigmoid((beta1 - beta) / opts.switch_width_rad)
        w2 = jax.nn.sigmoid((beta - beta2) / opts.switch_width_rad)
        scale = jnp.minimum(1.0, 1.0 / (w1 + w2))
        w1, w2 = w1 * scale, w2 * scale
        w0 = 1.0 - w1 - w2
        pivot = jnp.where(w1 > 0.5, 1.0, jnp.where(w2 > 0.5, 2.0, 0.0))
        return w0 * rtx + w1 * k1x + w2 * k2x, w0 * rty + w1 * k1y + w2 * k2y, pivot, beta
    below1 = cross2(u1x, u1y, tx, ty) < 0.0  # beta < beta1: P2's branch slack
    above2 = cross2(tx, ty, u2x, u2y) < 0.0  # beta > beta2: P1's branch slack
    kx = jnp.where(below1, k1x, jnp.where(above2, k2x, rtx))
    ky = jnp.where(below1, k1y, jnp.where(above2, k2y, rty))
    pivot = jnp.where(below1, 1.0, jnp.where(above2, 2.0, 0.0))
    return kx, ky, pivot, beta


def branch_angles_rad(b: BalloonParams) -> tuple:
    """beta1, beta2: body-axis angles of the branch cables P->P1, P->P2 (docs/model.md §7)."""
    r_t = jnp.asarray(b.r_t_m)
    u1, u2 = jnp.asarray(b.r_p1_m) - r_t, jnp.asarray(b.r_p2_m) - r_t
    return jnp.arctan2(u1[1], u1[0]), jnp.arctan2(u2[1], u2[0])


def static_loads(b: BalloonParams, mp: MassProperties, rot: Rotation) -> tuple:
    """Gravity (m_ball at R_G, m_top at R_T) and buoyancy at R_B: body force (x, y) [N], moment [N m].

    eqs 6-9 with the gas weight inside the net buoyancy (docs/model.md §2).
    """
    gx, gy = rot.to_body(0.0, -G_M_S2)  # body components of g
    m_lift = lifted_mass_kg(b)
    m_net = b.mass_kg + mp.m_top_kg - m_lift
    moment = (
        b.mass_kg * cross2(b.r_g_m[0], b.r_g_m[1], gx, gy)
        + mp.m_top_kg * cross2(b.r_t_m[0], b.r_t_m[1], gx, gy)
        - m_lift * cross2(b.r_b_m[0], b.r_b_m[1], gx, gy)
    )
    return m_net * gx, m_net * gy, moment
