"""The coupled balloon + cable right-hand side for ONE scenario (paper eqs 28-30; MODEL.md §2, §9).

``rhs(t, state, model)`` is pure and jittable; batching (vmap) happens in sweep/sensitivity.
``model`` is :func:`prepare` applied to :class:`~balloonjax.params.Params`: the params plus the
quantities that are constant for a parameter set (mass matrix inverse, damping), computed once.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from balloonjax import aero, balloon, cable, wind
from balloonjax.constants import G_M_S2
from balloonjax.params import Params


def _register(cls, data):
    return jax.tree_util.register_dataclass(dataclasses.dataclass(frozen=True)(cls), data_fields=data, meta_fields=[])


class State:
    """Dynamic state (MODEL.md §1).

    pos_m (2,): inertial position of the body centre O; pitch_rad: theta (CCW, nose up);
    vel_body_m_s (2,): body-axis (u, v) of O's inertial velocity; rate_rad_s: omega;
    node_pos_m, node_vel_m_s (n-1, 2): free cable nodes 1..n-1, inertial.
    """

    pos_m: jnp.ndarray
    pitch_rad: jnp.ndarray
    vel_body_m_s: jnp.ndarray
    rate_rad_s: jnp.ndarray
    node_pos_m: jnp.ndarray
    node_vel_m_s: jnp.ndarray

    def replace(self, **kw) -> State:
        return dataclasses.replace(self, **kw)


State = _register(State, ["pos_m", "pitch_rad", "vel_body_m_s", "rate_rad_s", "node_pos_m", "node_vel_m_s"])


class Diagnostics:
    """Observables at one instant (all float64): tensions [N], knot position [m], angles [rad]...

    main_tension_n: top segment at the knot; anchor_tension_n: |winch reaction|;
    anchor_force_n (2,); knot_pos_m (2,); pitch_rad; rate_rad_s; beta_rad; pivot (0 P, 1 P1, 2 P2);
    min_tension_n: smallest segment tension (0 = a slack segment); min_height_m: lowest of the
    cable nodes, the knot and the hull bottom (y_O - b); wind_m_s (2,) at the balloon.
    """

    main_tension_n: jnp.ndarray
    anchor_tension_n: jnp.ndarray
    anchor_force_n: jnp.ndarray
    knot_pos_m: jnp.ndarray
    pitch_rad: jnp.ndarray
    rate_rad_s: jnp.ndarray
    beta_rad: jnp.ndarray
    pivot: jnp.ndarray
    min_tension_n: jnp.ndarray
    min_height_m: jnp.ndarray
    wind_m_s: jnp.ndarray


Diagnostics = _register(
    Diagnostics,
    [
        "main_tension_n",
        "anchor_tension_n",
        "anchor_force_n",
        "knot_pos_m",
        "pitch_rad",
        "rate_rad_s",
        "beta_rad",
        "pivot",
        "min_tension_n",
        "min_height_m",
        "wind_m_s",
    ],
)


class Model:
    """Params plus per-parameter-set constants (mass matrix and its inverse, cable damping)."""

    params: Params
    mass: balloon.MassProperties


Model = _register(Model, ["params", "mass"])


def prepare(p: Params) -> Model:
    """Compute the constant mass properties once (traceable: gradients flow through it)."""
    return Model(params=p, mass=balloon.mass_properties(p.balloon, p.cable, p.options))


def _knot_kinematics(p: Params, y: State, rot, last_pos, last_vel):
    """Knot K (eliminated node n, eq 29): inertial position and velocity, plus pivot data."""
    v_o = rot.apply(y.vel_body_m_s)
    node_body = rot.inv(last_pos - y.pos_m)
    omega = y.rate_rad_s
    node_body_dot = rot.inv(last_vel - v_o) - omega * jnp.array([-node_body[1], node_body[0]])

    def k_of(x):
        return balloon.knot_position(p.balloon, p.options, x)

    (k, pivot, beta), (k_dot, _, _) = jax.jvp(k_of, (node_body,), (node_body_dot,))
    x_k = y.pos_m + rot.apply(k)
    v_k = rot.apply(y.vel_body_m_s + omega * jnp.array([-k[1], k[0]]) + k_dot)
    return k, x_k, v_k, pivot, beta


def _balloon_accelerations(m: Model, y: State, t, f_cable_inertial, knot_body, rot):
    """Body-axis (du/dt, dv/dt, domega/dt) from the MODEL.md §2 mass-matrix form of eq 30."""
    p, mp = m.params, m.mass
    b, w = p.balloon, p.wind
    height = y.pos_m[1:2]
    w_b = rot.inv(wind.velocity(w, t, height)[0])
    a_w = rot.inv(wind.acceleration(w, t, height)[0])
    rel = y.vel_body_m_s - w_b
    f_aero, m_aero = aero.steady_and_rate_loads(b, p.aero, rel, y.rate_rad_s)
    f_static, m_static = balloon.static_loads(b, mp, y.pitch_rad)
    f_c = rot.inv(f_cable_inertial)
    force = f_static + f_aero + f_c
    moment = m_static + m_aero + balloon.cross2(knot_body, f_c)
    if p.options.froude_krylov:
        force = force + b.rho_air_kg_m3 * b.volume_m3 * a_w
    u, v = y.vel_body_m_s[0], y.vel_body_m_s[1]
    om = y.rate_rad_s
    cx, cy = mp.first_moment_kg_m[0], mp.first_moment_kg_m[1]
    max_, may = mp.added_kg[0], mp.added_kg[1]
    rhs = jnp.stack(
        [
            force[0] + mp.m_t_kg * om * v + om * om * cx + may * om * rel[1] + max_ * (om * w_b[1] + a_w[0]),
            force[1] - mp.m_t_kg * om * u + om * om * cy - max_ * om * rel[0] + may * (-om * w_b[0] + a_w[1]),
            moment - cx * om * u - cy * om * v,
        ]
    )
    return balloon.matvec(mp.mass_matrix_inv, rhs), w_b


def rhs_with_aux(t, y: State, m: Model) -> tuple[State, Diagnostics]:
    """dY/dt for one scenario and the diagnostics at (t, Y). Pure; no Python control flow on values."""
    p = m.params
    c = p.cable
    rot = balloon.rotation(y.pitch_rad)
    zero = jnp.zeros((1, 2))
    pos_free = jnp.concatenate([zero, y.node_pos_m])
    vel_free = jnp.concatenate([zero, y.node_vel_m_s])
    knot_body, x_k, v_k, pivot, beta = _knot_kinematics(p, y, rot, pos_free[-1], vel_free[-1])
    pos = jnp.concatenate([pos_free, x_k[None]]).T  # (2, n+1): component-major for the cable
    vel = jnp.concatenate([vel_free, v_k[None]]).T
    length, unit, strain, strain_rate = cable.segment_geometry(pos, vel, cable.unstretched_segment_m(c))
    tension = cable.segment_tension(c, strain, strain_rate, p.options.smooth_tension)
    mid_height = 0.5 * (pos[1, 1:] + pos[1, :-1])
    f_aero = cable.segment_aero(
        p.aero, c, p.balloon.rho_air_kg_m3, vel, wind.velocity(p.wind, t, mid_height).T, length, unit
    )
    node_acc = cable.node_accelerations(c, tension, unit, f_aero).T
    f_knot = cable.knot_force_n(tension, unit, f_aero)
    body_acc, w_b = _balloon_accelerations(m, y, t, f_knot, knot_body, rot)
    dy = State(
        pos_m=rot.apply(y.vel_body_m_s),
        pitch_rad=y.rate_rad_s,
        vel_body_m_s=body_acc[:2],
        rate_rad_s=body_acc[2],
        node_pos_m=y.node_vel_m_s,
        node_vel_m_s=node_acc,
    )
    anchor = cable.winch_force_n(c, tension, unit, f_aero)
    _, semi_b = aero.semi_axes_m(p.balloon)
    lowest = jnp.minimum(jnp.min(pos[1, 1:]), y.pos_m[1] - semi_b)
    diag = Diagnostics(
        main_tension_n=tension[-1],
        anchor_tension_n=jnp.sqrt(jnp.sum(anchor * anchor)),
        anchor_force_n=anchor,
        knot_pos_m=x_k,
        pitch_rad=y.pitch_rad,
        rate_rad_s=y.rate_rad_s,
        beta_rad=beta,
        pivot=pivot,
        min_tension_n=jnp.min(tension),
        min_height_m=lowest,
        wind_m_s=rot.apply(w_b),
    )
    return dy, diag


def node_positions(p: Params, y: State) -> jnp.ndarray:
    """All cable node positions, winch (origin) to knot K: (n+1, 2) [m]."""
    rot = balloon.rotation(y.pitch_rad)
    last = y.node_pos_m[-1] if y.node_pos_m.shape[0] else jnp.zeros(2)
    knot_body, _, _ = balloon.knot_position(p.balloon, p.options, rot.inv(last - y.pos_m))
    return jnp.concatenate([jnp.zeros((1, 2)), y.node_pos_m, (y.pos_m + rot.apply(knot_body))[None]])


def rhs(t, y: State, m: Model) -> State:
    """dY/dt = f(t, Y) for one scenario (eq 30 as corrected in MODEL.md §2, eqs 28-29)."""
    return rhs_with_aux(t, y, m)[0]


def mechanical_energy_j(m: Model, y: State) -> jnp.ndarray:
    """Kinetic + gravity/buoyancy potential + elastic energy [J] (rigid masses, no added mass).

    Conserved when cable damping, aerodynamics, added mass and wind are all off.
    """
    p, mp = m.params, m.mass
    b, c = p.balloon, p.cable
    u, v = y.vel_body_m_s[0], y.vel_body_m_s[1]
    om = y.rate_rad_s
    cx, cy = mp.first_moment_kg_m[0], mp.first_moment_kg_m[1]
    ke_b = 0.5 * mp.m_t_kg * (u * u + v * v) + om * (cx * v - cy * u) + 0.5 * mp.inertia_o_kg_m2 * om**2
    ke_c = 0.5 * cable.node_mass_kg(c) * jnp.sum(y.node_vel_m_s**2)
    rot = balloon.rotation(y.pitch_rad)

    def height(r):
        return y.pos_m[1] + rot.apply(jnp.asarray(r))[1]

    lift = (b.rho_air_kg_m3 - b.rho_gas_kg_m3) * b.volume_m3 * G_M_S2
    pe = (
        b.mass_kg * G_M_S2 * height(b.r_g_m)
        + mp.m_top_kg * G_M_S2 * height(b.r_t_m)
        - lift * height(b.r_b_m)
        + cable.node_mass_kg(c) * G_M_S2 * jnp.sum(y.node_pos_m[:, 1])
    )
    pos = node_positions(p, y)
    _, _, strain, _ = cable.segment_geometry(pos.T, jnp.zeros_like(pos.T), cable.unstretched_segment_m(c))
    return ke_b + ke_c + pe + cable.elastic_energy_j(c, strain)


rhs_jit = jax.jit(rhs)  # convenience for tests and single evaluations
