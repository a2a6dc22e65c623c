"""The coupled balloon + cable right-hand side for ONE scenario (paper eqs 28-30; docs/model.md §2, §9).

``rhs(t, state, model)`` is pure and jittable; batching (vmap) happens in sweep/sensitivity.
``model`` is :func:`prepare` applied to :class:`~balloonjax.params.Params`: the params plus the
quantities that are constant for a parameter set (mass matrix inverse, damping), computed once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from balloonjax.errors import ParameterError
from balloonjax.model import aero, balloon, cable, kernels, turbulence, wind
from balloonjax.model.constants import G_M_S2
from balloonjax.model.params import Params, buoyancy_n
from balloonjax.model.tree import Array, pytree


@pytree
class State:
    """Dynamic state (docs/model.md §1).

    pos_m (2,): inertial position of the body centre O; pitch_rad: theta (CCW, nose up);
    vel_body_m_s (2,): body-axis (u, v) of O's inertial velocity; rate_rad_s: omega;
    node_pos_m, node_vel_m_s (2, n-1): free cable nodes 1..n-1, inertial, component-major
    (row 0 = x, row 1 = y).
    """

    pos_m: Array
    pitch_rad: Array
    vel_body_m_s: Array
    rate_rad_s: Array
    node_pos_m: Array
    node_vel_m_s: Array


@pytree
class Diagnostics:
    """Observables at one instant (all float64): tensions [N], knot position [m], angles [rad]...

    main_tension_n: top segment at the knot; anchor_tension_n: |winch reaction|;
    anchor_force_n (2,); knot_pos_m (2,); pitch_rad; rate_rad_s; beta_rad; pivot (0 P, 1 P1, 2 P2);
    min_tension_n / max_tension_n: smallest (0 = a slack segment) / largest segment tension; min_height_m: lowest of the
    cable nodes, the knot and the hull bottom (y_O - b); wind_m_s (2,) at the balloon.
    """

    main_tension_n: Array
    anchor_tension_n: Array
    anchor_force_n: Array
    knot_pos_m: Array
    pitch_rad: Array
    rate_rad_s: Array
    beta_rad: Array
    pivot: Array
    min_tension_n: Array
    max_tension_n: Array
    min_height_m: Array
    wind_m_s: Array


@pytree
class Model:
    """Params plus per-parameter-set constants (mass matrix and its inverse, cable damping)."""

    params: Params
    mass: balloon.MassProperties
    field: turbulence.Field | None = None


def prepare(p: Params, field: turbulence.Field | None = None) -> Model:
    """Compute the constant mass properties once (traceable: gradients flow through it); ``field``:
    the scenario's sampled turbulence (:func:`turbulence.realize`: one series for all, or one per
    segment and the hull, n + 1), None for the mean wind. Only the count of its series is checked:
    the heights it was drawn at are the caller's choice (simulate.field_for: the windless ones; a
    sweep draws each scenario's own inside the compiled call)."""
    n = p.cable.n_segments
    if field is not None and field.n_heights not in (1, n + 1):
        raise ParameterError(
            f"field: drawn for {field.n_heights} points, but a cable of {n} segments samples it at {n + 1} "
            "(its segments and the hull: simulate.field_for) or at one (a frozen field)"
        )
    return Model(params=p, mass=balloon.mass_properties(p.balloon, p.cable, p.options), field=field)


def _last_free_node(y: State):
    """Position and velocity (2,) of the node below the knot: node n-1, or the winch when n = 1."""
    if y.node_pos_m.shape[1] == 0:
        return jnp.zeros(2), jnp.zeros(2)
    return y.node_pos_m[:, -1], y.node_vel_m_s[:, -1]


def _knot_kinematics(p: Params, y: State, rot: balloon.Rotation):
    """Knot K (eliminated node n, eq 29): body (K_x, K_y), inertial position and velocity, pivot, beta."""
    u, v, om = y.vel_body_m_s[0], y.vel_body_m_s[1], y.rate_rad_s
    vox, voy = rot.to_inertial(u, v)
    last_pos, last_vel = _last_free_node(y)
    nbx, nby = rot.to_body(last_pos[0] - y.pos_m[0], last_pos[1] - y.pos_m[1])
    rvx, rvy = rot.to_body(last_vel[0] - vox, last_vel[1] - voy)
    node_dot = (rvx + om * nby, rvy - om * nbx)  # body-frame rate of the node's body position

    def k_of(nx, ny):
        return balloon.knot_position(p.balloon, p.options, nx, ny)

    (kx, ky, pivot, beta), (kdx, kdy, _, _) = jax.jvp(k_of, (nbx, nby), node_dot)
    dx, dy = rot.to_inertial(kx, ky)
    vkx, vky = rot.to_inertial(u - om * ky + kdx, v + om * kx + kdy)
    return (kx, ky), (y.pos_m[0] + dx, y.pos_m[1] + dy), (vkx, vky), pivot, beta


def _balloon_accelerations(m: Model, y: State, t, f_cable, knot_body, rot: balloon.Rotation, gusts=None):
    """Body-axis (du/dt, dv/dt, domega/dt) from the docs/model.md §2 mass-matrix form of eq 30.

    f_cable: inertial (x, y) cable force at the knot; knot_body: (K_x, K_y); gusts: the turbulence at
    t (a :class:`turbulence.Column`: the hull is point n, after the n segments). Also returns the
    inertial wind at the balloon (x, y).
    """
    p, mp = m.params, m.mass
    b, w = p.balloon, p.wind
    n = p.cable.n_segments
    hull = None if gusts is None else tuple(turbulence.at_point(gusts, n, rate=r) for r in (False, True))
    wx, wy = wind.components(w, t, y.pos_m[1], gusts=hull)
    awx, awy = wind.components(w, t, y.pos_m[1], rate=True, gusts=hull)
    wbx, wby = rot.to_body(wx, wy)
    awbx, awby = rot.to_body(awx, awy)
    u, v, om = y.vel_body_m_s[0], y.vel_body_m_s[1], y.rate_rad_s
    relx, rely = u - wbx, v - wby
    fax, fay, m_aero = aero.steady_and_rate_loads(b, p.aero, relx, rely, om)
    fsx, fsy, m_static = balloon.static_loads(b, mp, rot)
    fcx, fcy = rot.to_body(*f_cable)
    fx, fy = fsx + fax + fcx, fsy + fay + fcy
    moment = m_static + m_aero + balloon.cross2(knot_body[0], knot_body[1], fcx, fcy)
    if p.options.froude_krylov:
        m_air = b.rho_air_kg_m3 * b.volume_m3
        fx, fy = fx + m_air * awbx, fy + m_air * awby
    cx, cy = mp.first_moment_kg_m[0], mp.first_moment_kg_m[1]
    max_, may = mp.added_kg[0], mp.added_kg[1]
    gyro = om if p.options.added_mass_gyroscopic else 0.0  # eq 30's m_ay w v_r, -m_ax w u_r (§17)
    r0 = fx + mp.m_t_kg * om * v + om * om * cx + may * gyro * rely + max_ * (om * wby + awbx)
    r1 = fy - mp.m_t_kg * om * u + om * om * cy - max_ * gyro * relx + may * (-om * wbx + awby)
    r2 = moment - cx * om * u - cy * om * v
    acc = kernels.matvec3(mp.mass_matrix_inv, *kernels.materialize(r0, r1, r2))
    return acc, (wx, wy)


def _tension_law(p: Params, strain, strain_rate):
    """eq 22 with the model's switches (Options.smooth_tension, compression) [N]."""
    return cable.segment_tension(p.cable, strain, strain_rate, p.options.smooth_tension, p.options.compression)


def _cable_loads(p: Params, t, pos, vel, gusts=None):
    """Tension [N], pull T e and aero force (x, y) per segment [N] for nodes pos, vel ((x, y), one row
    each: winch, free nodes, knot, ghost nodes); gusts: the turbulence at t (a :class:`turbulence.Column`:
    segment j is point j, the ghosts read the columns past the segments)."""
    c = p.cable
    length, ex, ey, strain, strain_rate = cable.segment_geometry(*pos, *vel, cable.unstretched_segment_m(c))
    ex, ey = kernels.materialize(ex, ey)  # the square root is a kernel of its own already (XLA keeps it apart)
    tension = kernels.materialize(_tension_law(p, strain, strain_rate))
    mid_y = 0.5 * (pos[1][1:] + pos[1][:-1])
    rows = None if gusts is None else (turbulence.at_points(gusts, mid_y.shape[0]), None)
    wx, wy = wind.components(p.wind, t, mid_y, gusts=rows)
    f_aero = kernels.materialize(*cable.segment_aero(p.aero, c, p.balloon.rho_air_kg_m3, *vel, wx, wy, length, ex, ey))
    return tension, (tension * ex, tension * ey), f_aero


def _node_rows(p: Params, y: State, rot: balloon.Rotation):
    """The knot's kinematics and every node row (x, y) of positions and velocities: winch (0), free
    nodes, knot, ghost nodes at the knot, (n + 1 + ghosts,) each."""
    n = p.cable.n_segments
    ghosts = kernels.padded_length(n) - n  # ghost segments beyond the knot
    knot = _knot_kinematics(p, y, rot)
    x_k, v_k = knot[1], knot[2]
    zero = jnp.zeros((1,))

    def full(free, at_knot):
        return jnp.concatenate([zero, free, jnp.broadcast_to(at_knot, (1 + ghosts,))])

    pos = (full(y.node_pos_m[0], x_k[0]), full(y.node_pos_m[1], x_k[1]))
    vel = (full(y.node_vel_m_s[0], v_k[0]), full(y.node_vel_m_s[1], v_k[1]))
    return knot, pos, vel


def segment_tensions_n(y: State, m: Model) -> Array:
    """Tension of each segment (n,) [N], winch first (eq 22): what the implicit step's error is measured in."""
    p = m.params
    _, pos, vel = _node_rows(p, y, balloon.rotation(y.pitch_rad))
    _, _, _, strain, strain_rate = cable.segment_geometry(*pos, *vel, cable.unstretched_segment_m(p.cable))
    return _tension_law(p, strain, strain_rate)[: p.cable.n_segments]


def rhs_with_aux(t, y: State, m: Model) -> tuple[State, Diagnostics]:
    """dY/dt for one scenario and the diagnostics at (t, Y). Pure; no Python control flow on values.

    Written on separate x / y components with :func:`~balloonjax.model.kernels.materialize` at the values
    several kernels share (cos/sin, segment geometry, tension and aero force, balloon forces), segment
    rows padded to a multiple of :data:`~balloonjax.model.kernels.ROW_MULTIPLE` with ghost segments
    (benchmarks/README.md).
    """
    p = m.params
    c = p.cable
    n = c.n_segments
    rot = balloon.rotation(y.pitch_rad)
    (knot_body, x_k, v_k, pivot, beta), pos, vel = _node_rows(p, y, rot)
    gusts = turbulence.column(m.field, t)  # the turbulence at t, sampled once for hull and cable
    tension, pull, f_aero = _cable_loads(p, t, pos, vel, gusts)
    ax, ay = cable.node_accelerations(c, *pull, *f_aero)
    ax, ay = ax[: n - 1], ay[: n - 1]  # free nodes 1..n-1 (drops the knot and the ghosts)
    tension, pull, f_aero = tension[:n], (pull[0][:n], pull[1][:n]), (f_aero[0][:n], f_aero[1][:n])
    f_knot = cable.knot_force_n(*pull, *f_aero)
    (du, dv, dom), w_i = _balloon_accelerations(m, y, t, f_knot, knot_body, rot, gusts)
    dy = State(
        pos_m=jnp.stack(rot.to_inertial(y.vel_body_m_s[0], y.vel_body_m_s[1])),
        pitch_rad=y.rate_rad_s,
        vel_body_m_s=jnp.stack([du, dv]),
        rate_rad_s=dom,
        node_pos_m=y.node_vel_m_s,
        node_vel_m_s=jnp.stack([ax, ay]),
    )
    anchor = jnp.stack(cable.winch_force_n(c, *pull, *f_aero))
    _, semi_b = aero.semi_axes_m(p.balloon)
    lowest = jnp.minimum(jnp.min(pos[1][1 : n + 1]), y.pos_m[1] - semi_b)
    diag = Diagnostics(
        main_tension_n=tension[-1],
        anchor_tension_n=jnp.sqrt(jnp.sum(anchor * anchor)),
        anchor_force_n=anchor,
        knot_pos_m=jnp.stack(x_k),
        pitch_rad=y.pitch_rad,
        rate_rad_s=y.rate_rad_s,
        beta_rad=beta,
        pivot=pivot,
        min_tension_n=jnp.min(tension),
        max_tension_n=jnp.max(tension),
        min_height_m=lowest,
        wind_m_s=jnp.stack(w_i),
    )
    return dy, diag


def node_positions(p: Params, y: State) -> Array:
    """All cable node positions, winch (origin) to knot K: (n+1, 2) [m]."""
    _, x_k, _, _, _ = _knot_kinematics(p, y, balloon.rotation(y.pitch_rad))
    return jnp.concatenate([jnp.zeros((2, 1)), y.node_pos_m, jnp.stack(x_k)[:, None]], axis=1).T


def rhs(t, y: State, m: Model) -> State:
    """dY/dt = f(t, Y) for one scenario (eq 30 as corrected in docs/model.md §2, eqs 28-29)."""
    return rhs_with_aux(t, y, m)[0]


def mechanical_energy_j(m: Model, y: State) -> Array:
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

    lift = buoyancy_n(b)
    pe = (
        b.mass_kg * G_M_S2 * height(b.r_g_m)
        + mp.m_top_kg * G_M_S2 * height(b.r_t_m)
        - lift * height(b.r_b_m)
        + cable.node_mass_kg(c) * G_M_S2 * jnp.sum(y.node_pos_m[1])
    )
    px, py = node_positions(p, y).T
    _, _, _, strain, _ = cable.segment_geometry(px, py, 0.0 * px, 0.0 * py, cable.unstretched_segment_m(c))
    return ke_b + ke_c + pe + cable.elastic_energy_j(c, strain)


def added_mass_energy_j(m: Model, y: State, t=0.0) -> Array:
    """Kinetic energy of the entrained air, 1/2 (m_ax u_r^2 + m_ay v_r^2 + I_az omega^2) [J] (docs/model.md §17).

    Without wind, aerodynamics and dissipation, mechanical_energy_j + this is conserved by the form
    without the gyroscopic terms; eq 30's form changes it at the rate (m_ay - m_ax) u_r v_r omega
    (the power of those terms, which the omitted Munk moment would cancel).
    """
    p = m.params
    rot = balloon.rotation(y.pitch_rad)
    wbx, wby = rot.to_body(*wind.components(p.wind, t, y.pos_m[1]))
    relx, rely = y.vel_body_m_s[0] - wbx, y.vel_body_m_s[1] - wby
    a = m.mass.added_kg
    return 0.5 * (a[0] * relx**2 + a[1] * rely**2 + a[2] * y.rate_rad_s**2)
