"""The Newton matrix I - h gamma J of the coupled RHS by blocks (docs/model.md §19), for the implicit step.

The cable couples each free node only to its neighbours and the balloon only to the last free node
(eqs 28-29), so the Jacobian is block-tridiagonal over the nodes, 4 x 4 blocks of (x, y, v_x, v_y),
bordered by the balloon's 6 x 6 block of (x_O, y_O, theta, u, v, omega). It is built from 18 JVPs
whatever the segment count: nodes coloured by index mod 3 (neighbours never share a colour), one JVP
per colour and node component (12), one per balloon component (6), and factored by block-Thomas
(:mod:`balloonjax.solve.blocktri`), so that a step costs O(n).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from balloonjax.model import dynamics
from balloonjax.model.tree import Array, pytree
from balloonjax.solve import blocktri

NODE = 4  # x, y, v_x, v_y of a free node
BODY = 6  # x_O, y_O, theta, u, v, omega
COLOURS = 3


def pack(y: dynamics.State):
    """State -> (nodes (m, 4), body (6,)); m = n - 1 free nodes."""
    nodes = jnp.stack([y.node_pos_m[0], y.node_pos_m[1], y.node_vel_m_s[0], y.node_vel_m_s[1]], axis=-1)
    body = jnp.concatenate([y.pos_m, y.pitch_rad[None], y.vel_body_m_s, y.rate_rad_s[None]])
    return nodes, body


def unpack(nodes, body) -> dynamics.State:
    return dynamics.State(
        pos_m=body[0:2],
        pitch_rad=body[2],
        vel_body_m_s=body[3:5],
        rate_rad_s=body[5],
        node_pos_m=nodes[:, 0:2].T,
        node_vel_m_s=nodes[:, 2:4].T,
    )


def jacobian_blocks(t, y: dynamics.State, model: dynamics.Model) -> blocktri.Blocks | jax.Array:
    """df/dy at (t, y) by blocks of (x, y, v_x, v_y) from 18 coloured JVPs (the 6 x 6 body block alone
    when n = 1)."""
    nodes, body = pack(y)
    m = nodes.shape[0]

    def f(nd, bd):
        return pack(dynamics.rhs(t, unpack(nd, bd), model))

    if m == 0:
        return jax.jacfwd(lambda bd: f(nodes, bd)[1])(body)
    rows = jnp.arange(m)
    colour = rows % COLOURS
    node_t = (colour[None, None, :, None] == jnp.arange(COLOURS)[:, None, None, None]) & (
        jnp.arange(NODE)[None, :, None, None] == jnp.arange(NODE)[None, None, None, :]
    )  # (colour, component, m, 4)
    node_t = node_t.reshape(COLOURS * NODE, m, NODE).astype(nodes.dtype)
    tan_nodes = jnp.concatenate([node_t, jnp.zeros((BODY, m, NODE))])
    tan_body = jnp.concatenate([jnp.zeros((COLOURS * NODE, BODY)), jnp.eye(BODY)])
    _, (dn, db) = jax.vmap(lambda tn, tb: jax.jvp(f, (nodes, body), (tn, tb)))(tan_nodes, tan_body)
    by_colour = dn[: COLOURS * NODE].reshape(COLOURS, NODE, m, NODE)  # [colour, column comp, row i, row comp]

    def block(col_of_row):  # (m, 4 rows, 4 columns): d f_i / d x_j with j's colour col_of_row[i]
        return jnp.transpose(by_colour[col_of_row, :, rows, :], (0, 2, 1))

    return blocktri.Blocks(
        lower=block((rows - 1) % COLOURS),
        diag=block(colour),
        upper=block((rows + 1) % COLOURS),
        border_up=dn[COLOURS * NODE :, m - 1, :].T,  # (4, 6): last node on the body
        border_low=db[: COLOURS * NODE].reshape(COLOURS, NODE, BODY)[(m - 1) % COLOURS].T,  # (6, 4)
        end=db[COLOURS * NODE :].T,  # (6, 6)
    )


@pytree
class NewtonFactor:
    """I - h J by blocks with the node positions eliminated (docs/model.md §19): a node's position rows
    are dx/dt = v, so dx = r_x + h dv and the velocities solve (I - h A_v - h^2 A_x) dv = r_v + h A_x r_x,
    2 x 2 blocks, bordered by the body's 6 x 6. A_x, A_v: d(node acceleration)/d(node position, velocity)."""

    h: Array
    reduced: blocktri.Factor
    ax_lower: Array  # (m, 2, 2) A_x on the node below
    ax_diag: Array
    ax_upper: Array  # (m, 2, 2) A_x on the node above
    body_on_x: Array  # (6, 2) d(body rates)/d(last node's position)


def newton_factor(t, y: dynamics.State, model: dynamics.Model, h):
    """The factor of I - h J(t, y) (a :class:`NewtonFactor`; the 6 x 6 inverse when n = 1), J that of
    the cable with Options.compression: a slack segment keeps its axial stiffness in the matrix (the
    true J has none there, and one Newton step from it across a re-tautening overshoots to NaN)."""
    p = model.params
    stiff = model.replace(params=p.replace(options=dataclasses.replace(p.options, compression=True)))
    j = jacobian_blocks(t, y, stiff)
    if not isinstance(j, blocktri.Blocks):
        return jnp.linalg.inv(jnp.eye(BODY) - h * j)
    p, v = slice(0, 2), slice(2, 4)  # position and velocity components of a node block
    eye2 = jnp.eye(2)[None]  # broadcast over the m node blocks

    def velocity_rows(b):  # acceleration rows of a node block: (A_x, A_v)
        return b[..., v, p], b[..., v, v]

    (xl, vl), (xd, vd), (xu, vu) = velocity_rows(j.lower), velocity_rows(j.diag), velocity_rows(j.upper)
    reduced = blocktri.Blocks(
        lower=-h * vl - h * h * xl,
        diag=eye2 - h * vd - h * h * xd,
        upper=-h * vu - h * h * xu,
        border_up=-h * j.border_up[v, :],  # (2, 6) last node's acceleration on the body
        border_low=-h * j.border_low[:, v] - h * h * j.border_low[:, p],  # (6, 2)
        end=jnp.eye(BODY) - h * j.end,
    )
    return NewtonFactor(h, blocktri.factor(reduced), xl, xd, xu, j.border_low[:, p])


def newton_solve(fac, r: dynamics.State) -> dynamics.State:
    """dy with (I - h J) dy = r, for a factor from :func:`newton_factor`."""
    nodes, body = pack(r)
    if not isinstance(fac, NewtonFactor):
        return unpack(nodes, fac @ body)
    rx, rv = nodes[:, 0:2], nodes[:, 2:4]
    ax_rx = _mv(fac.ax_diag, rx)  # A_x r_x, block-tridiagonal
    ax_rx = ax_rx.at[1:].add(_mv(fac.ax_lower[1:], rx[:-1])).at[:-1].add(_mv(fac.ax_upper[:-1], rx[1:]))
    dv, d_body = blocktri.solve(fac.reduced, rv + fac.h * ax_rx, body + fac.h * (fac.body_on_x @ rx[-1]))
    return unpack(jnp.concatenate([rx + fac.h * dv, dv], axis=1), d_body)


def _mv(a, x):
    return jnp.einsum("...ij,...j->...i", a, x)
