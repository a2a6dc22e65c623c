"""Static equilibrium: the windless closed form (docs/model.md §11) and Newton solves under steady wind.

The Newton solve uses optimistix (implicit-function-theorem adjoint), so the equilibrium is a
differentiable function of the parameters without unrolling the iterations.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from balloonjax.model import balloon, cable, dynamics, wind
from balloonjax.model.constants import G_M_S2
from balloonjax.model.params import CableParams, Params, buoyancy_n, net_lift_n

NEWTON_TOL = 1e-13  # step tolerance (relative + absolute), near float64 resolution of 1 km


def windless_pitch_rad(p: Params):
    """theta0 from the moment balance about O with a vertical cable at R_T (docs/model.md §11).

    M(theta) = cos(theta) A - sin(theta) B = 0 with dM/dtheta < 0 (stable): theta0 = atan2(A, B).
    """
    b = p.balloon
    w = b.mass_kg * G_M_S2
    lift = buoyancy_n(b)
    down = lift - w  # cable pull + top half-segment weight, both at R_T
    r_g, r_b, r_t = (jnp.asarray(v) for v in (b.r_g_m, b.r_b_m, b.r_t_m))
    a = -w * r_g[0] + lift * r_b[0] - down * r_t[0]
    bb = -w * r_g[1] + lift * r_b[1] - down * r_t[1]
    return jnp.arctan2(a, bb)


def windless_tensions_n(p: Params) -> jnp.ndarray:
    """Segment tensions 1..n of the vertical windless cable: T_n = N - m_top g, T_j = T_{j+1} - m g."""
    c = p.cable
    m = cable.node_mass_kg(c)
    top = net_lift_n(p.balloon) - 0.5 * m * G_M_S2
    below = jnp.arange(c.n_segments - 1, -1, -1, dtype=jnp.float64)  # segments above segment j, j = 1..n
    return top - below * m * G_M_S2


@jax.jit  # one small program instead of ~20 eager ops (the config checks it on every load)
def windless_heights_m(p: Params) -> jnp.ndarray:
    """Node distances from the winch along the straight windless cable, nodes 1..n: cumulative
    stretched lengths l_u (1 + T_j / EA) [m]."""
    c = p.cable
    return jnp.cumsum(cable.unstretched_segment_m(c) * (1.0 + windless_tensions_n(p) / c.ea_n))


def windless_state(p: Params) -> dynamics.State:
    """Exact windless static equilibrium (cable vertical, theta0, stretched lengths l_u(1 + T/EA))."""
    c = p.cable
    heights = windless_heights_m(p)
    theta0 = windless_pitch_rad(p)
    knot = jnp.array([0.0, heights[-1]])
    pos_o = knot - balloon.rotation(theta0).apply(jnp.asarray(p.balloon.r_t_m))
    nodes = jnp.stack([jnp.zeros(c.n_segments - 1), heights[:-1]])
    return dynamics.State(
        pos_m=pos_o,
        pitch_rad=theta0,
        vel_body_m_s=jnp.zeros(2),
        rate_rad_s=jnp.zeros(()),
        node_pos_m=nodes,
        node_vel_m_s=jnp.zeros_like(nodes),
    )


def turbulence_heights_m(p: Params) -> jnp.ndarray:
    """Heights [m] of the points that sample a turbulent field (docs/model.md §15): the n segments'
    midpoints, then the hull's origin O, in the windless equilibrium: (n + 1,)."""
    nodes = jnp.concatenate([jnp.zeros(1), windless_heights_m(p)])  # winch, free nodes, knot
    return jnp.concatenate([0.5 * (nodes[1:] + nodes[:-1]), windless_state(p).pos_m[1:2]])


def pack(y: dynamics.State) -> jnp.ndarray:
    """Static unknowns (x_O, y_O, theta, free node x's, free node y's) as one vector (2n + 1,)."""
    return jnp.concatenate([y.pos_m, y.pitch_rad[None], y.node_pos_m.ravel()])


def unpack(z: jnp.ndarray, n_free: int) -> dynamics.State:
    nodes = z[3:].reshape(2, n_free)
    return dynamics.State(
        pos_m=z[:2],
        pitch_rad=z[2],
        vel_body_m_s=jnp.zeros(2),
        rate_rad_s=jnp.zeros(()),
        node_pos_m=nodes,
        node_vel_m_s=jnp.zeros_like(nodes),
    )


def force_residual(m: dynamics.Model, y: dynamics.State, t) -> jnp.ndarray:
    """Generalised forces at rest: M (du, dv, domega) [N, N, N m] and m_i a_i [N] (zero at equilibrium)."""
    dy = dynamics.rhs(t, y, m)
    body = m.mass.mass_matrix @ jnp.concatenate([dy.vel_body_m_s, dy.rate_rad_s[None]])
    nodes = cable.node_mass_kg(m.params.cable) * dy.node_vel_m_s.ravel()
    return jnp.concatenate([body, nodes])


def relative_residual(p: Params, y: dynamics.State, t=None) -> jnp.ndarray:
    """max |force residual| / net lift (moment row divided by the hull length too)."""
    m = dynamics.prepare(p)
    t = wind.steady_time_s(p.wind) if t is None else t
    r = force_residual(m, y, t)
    scale = jnp.concatenate([jnp.ones(2), jnp.asarray(p.balloon.length_m)[None], jnp.ones(r.shape[0] - 3)])
    return jnp.max(jnp.abs(r / scale)) / net_lift_n(p.balloon)


def _root(fn, guess, args, max_steps: int):
    """Newton's root of ``fn(z, args)`` from ``guess`` (optimistix; not thrown on non-convergence:
    callers check the residual). optimistix is imported here, not with the module: a rerun whose
    programs come from the cache never traces a solve, and the import costs ~0.4 s of its start."""
    import optimistix as optx

    newton = optx.Newton(rtol=NEWTON_TOL, atol=NEWTON_TOL)
    return optx.root_find(fn, newton, guess, args=args, max_steps=max_steps, throw=False).value


def _newton(p: Params, guess: dynamics.State, max_steps: int) -> dynamics.State:
    n_free = p.cable.n_segments - 1
    t = wind.steady_time_s(p.wind)

    def fn(z, params):
        return force_residual(dynamics.prepare(params), unpack(z, n_free), t)

    return unpack(_root(fn, pack(guess), p, max_steps), n_free)


def _scaled_wind(p: Params, fraction) -> Params:
    w = p.wind
    return p.replace(
        wind=dataclasses.replace(w, speed_m_s=fraction * w.speed_m_s, vertical_m_s=fraction * w.vertical_m_s)
    )


def steady_state(p: Params, *, continuation_steps: int = 8, max_steps: int = 40):
    """Static equilibrium under the scenario's final (steady) wind, by Newton (optimistix).

    Continuation in wind magnitude (``continuation_steps`` fractions, under stop_gradient, one
    ``lax.scan``) gives the final solve a good guess; the last solve uses the full params, so
    gradients flow through the implicit function theorem. Traceable (jit/vmap it outside).
    Returns (State, relative residual): converged when the residual is <= RESIDUAL_OK.
    """
    p_const = jax.lax.stop_gradient(p)
    y0 = jax.lax.stop_gradient(windless_state(p))
    fractions = jnp.arange(1, continuation_steps) / continuation_steps

    def step(y, frac):
        return _newton(_scaled_wind(p_const, frac), y, max_steps), None

    y, _ = jax.lax.scan(step, y0, fractions)
    y = _newton(p, jax.lax.stop_gradient(y), max_steps)
    return y, relative_residual(p, y)


RESIDUAL_OK = 1e-9  # relative force residual accepted as an equilibrium (issue requirement)


def polished_windless_state(p: Params, max_steps: int = 8) -> dynamics.State:
    """Windless closed form refined by Newton to round-off (the start of every simulation)."""
    calm = dataclasses.replace(p.wind, speed_m_s=0.0 * p.wind.speed_m_s, vertical_m_s=0.0 * p.wind.vertical_m_s)
    return _newton(p.replace(wind=calm), windless_state(p), max_steps)


def cable_under_top_force(c: CableParams, top_force_n, *, max_steps: int = 100) -> jnp.ndarray:
    """Static lumped cable (no aero) with the winch at the origin and a force on the top node.

    The top node carries its half-segment weight; returns node positions (n+1, 2) [m]. Used to
    check the lumped model against the elastic catenary (docs/model.md §13).
    """
    n = c.n_segments
    l_u = cable.unstretched_segment_m(c)
    f = jnp.asarray(top_force_n)
    direction = f / jnp.linalg.norm(f)
    s = jnp.arange(1, n + 1, dtype=jnp.float64)[:, None] * l_u * (1.0 + jnp.linalg.norm(f) / c.ea_n)
    guess = (s * direction[None, :]).ravel()

    def fn(z, _):
        pos = jnp.concatenate([jnp.zeros((1, 2)), z.reshape(n, 2)]).T  # (2, n+1)
        rest = jnp.zeros(n + 1)
        _, ex, ey, strain, rate = cable.segment_geometry(pos[0], pos[1], rest, rest, l_u)
        tension = cable.segment_tension(c, strain, rate)
        pull, no_aero = (tension * ex, tension * ey), (jnp.zeros(n), jnp.zeros(n))
        inner = jnp.stack(cable.node_accelerations(c, *pull, *no_aero), -1) * cable.node_mass_kg(c)
        knot = jnp.stack(cable.knot_force_n(*pull, *no_aero))
        top = knot + f - jnp.array([0.0, 0.5 * cable.node_mass_kg(c) * G_M_S2])
        return jnp.concatenate([inner.ravel(), top])

    return jnp.concatenate([jnp.zeros((1, 2)), _root(fn, guess, None, max_steps).reshape(n, 2)])


def irvine_top_position_m(c: CableParams, top_force_n) -> jnp.ndarray:
    """Elastic catenary (Irvine) end position for force (H, V) on the top, winch at origin (docs/model.md §13)."""
    h, v = top_force_n[0], top_force_n[1]
    w = c.mass_per_length_kg_m * G_M_S2
    l0, ea = c.length_m, c.ea_n
    v0 = v - w * l0
    x = h * l0 / ea + (h / w) * (jnp.arcsinh((v0 + w * l0) / h) - jnp.arcsinh(v0 / h))
    y = (v0 * l0 + w * l0**2 / 2) / ea + (h / w) * (
        jnp.sqrt(1 + ((v0 + w * l0) / h) ** 2) - jnp.sqrt(1 + (v0 / h) ** 2)
    )
    return jnp.stack([x, y])


def released_state(p: Params, release_deg: float) -> dynamics.State:
    """Swing-test start (paper Sec. 3.1, docs/model.md §11): the windless cable, straight and rotated by
    ``release_deg`` from vertical toward the tail (-x), balloon at its trim pitch, all at rest."""
    y = windless_state(p)
    phi = jnp.deg2rad(release_deg)
    direction = jnp.stack([-jnp.sin(phi), jnp.cos(phi)])
    heights = windless_heights_m(p)
    knot = heights[-1] * direction
    pos_o = knot - balloon.rotation(y.pitch_rad).apply(jnp.asarray(p.balloon.r_t_m))
    return y.replace(node_pos_m=direction[:, None] * heights[None, :-1], pos_m=pos_o)
