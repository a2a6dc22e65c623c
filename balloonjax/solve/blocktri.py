"""Block-tridiagonal linear systems with a bordered last block, by a block-Thomas sweep; pure linear algebra.

The matrix (m node blocks of size b, then one end block of size e, coupled to the last node block only):

    [ D_0  U_0                          ]
    [ L_1  D_1  U_1                     ]
    [      ...  ...  ...                ]
    [           L_m-1  D_m-1   V        ]   V (b, e): last node block on the end block
    [                  H       E        ]   H (e, b): end block on the last node block

:func:`factor` eliminates downwards (D'_0 = D_0, D'_i = D_i - L_i D'_{i-1}^-1 U_{i-1}, then the end block's
Schur complement E - H D'_{m-1}^-1 V) and keeps the inverses, so every :func:`solve` with that factor is
two O(m) sweeps of small matrix-vector products. No pivoting across blocks: the systems solved here,
I - h gamma J of a damped chain, are block diagonally dominant for the steps used (docs/model.md §19),
and tests/test_blocktri.py checks the solve against a dense LAPACK one.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from balloonjax.model.tree import Array, pytree


@pytree
class Blocks:
    """The matrix by blocks: lower (m, b, b) (row 0 unused), diag (m, b, b), upper (m, b, b) (row m-1
    unused), border_up V (b, e), border_low H (e, b), end E (e, e)."""

    lower: Array
    diag: Array
    upper: Array
    border_up: Array
    border_low: Array
    end: Array


@pytree
class Factor:
    """What :func:`solve` needs: D'_i^-1 (m, b, b), L_i D'_{i-1}^-1 (m, b, b) (row 0 zero), U_i (m, b, b),
    V (b, e), H D'_{m-1}^-1 (e, b) and the end block's Schur complement inverse (e, e)."""

    diag_inv: Array
    down: Array
    upper: Array
    border_up: Array
    end_down: Array
    end_inv: Array


UNROLL = 1


def _mv(a, x):
    """a x over the last two axes, as products and a sum: XLA fuses it (a dot_general of 2 x 2 blocks
    is a library call per block)."""
    return jnp.sum(a * x[..., None, :], axis=-1)


def _inv(a):
    """Inverse of (..., k, k): written out for 2 x 2 blocks (LAPACK's batched call costs more), else LU."""
    if a.shape[-1] != 2:
        return jnp.linalg.inv(a)
    p, q, r, s = a[..., 0, 0], a[..., 0, 1], a[..., 1, 0], a[..., 1, 1]
    inv_det = 1.0 / (p * s - q * r)
    return jnp.stack([jnp.stack([s, -q], -1), jnp.stack([-r, p], -1)], -2) * inv_det[..., None, None]


def factor(m: Blocks) -> Factor:
    """Block-Thomas elimination of ``m`` (m >= 1 node blocks)."""

    def down(d_prev_inv, lu):
        low, diag, up_prev = lu
        w = low @ d_prev_inv
        d_inv = _inv(diag - w @ up_prev)
        return d_inv, (d_inv, w)

    d0_inv = _inv(m.diag[0])
    last_inv, (rest_inv, rest_w) = jax.lax.scan(down, d0_inv, (m.lower[1:], m.diag[1:], m.upper[:-1]))
    diag_inv = jnp.concatenate([d0_inv[None], rest_inv])
    w = jnp.concatenate([jnp.zeros_like(d0_inv)[None], rest_w])
    end_down = m.border_low @ last_inv
    end_inv = jnp.linalg.inv(m.end - end_down @ m.border_up)
    return Factor(diag_inv, w, m.upper, m.border_up, end_down, end_inv)


def solve(f: Factor, r_nodes: Array, r_end: Array) -> tuple[Array, Array]:
    """x with M x = r for r = (r_nodes (m, b), r_end (e,)): the forward and backward sweeps."""

    def forward(prev, wr):
        w, r = wr
        cur = r - _mv(w, prev)
        return cur, cur

    last, rest = jax.lax.scan(forward, r_nodes[0], (f.down[1:], r_nodes[1:]), unroll=UNROLL)
    r_fwd = jnp.concatenate([r_nodes[0][None], rest])
    x_end = _mv(f.end_inv, r_end - _mv(f.end_down, last))
    x_last = _mv(f.diag_inv[-1], r_fwd[-1] - _mv(f.border_up, x_end))

    def backward(nxt, dur):
        d_inv, up, r = dur
        x = _mv(d_inv, r - _mv(up, nxt))
        return x, x

    _, xs = jax.lax.scan(backward, x_last, (f.diag_inv[:-1], f.upper[:-1], r_fwd[:-1]), reverse=True, unroll=UNROLL)
    return jnp.concatenate([xs, x_last[None]]), x_end


def dense(m: Blocks) -> Array:
    """The full matrix (for tests and small checks): ((m b + e), (m b + e))."""
    nb, b, _ = m.diag.shape
    e = m.end.shape[0]
    out = jnp.zeros((nb * b + e, nb * b + e))
    for i in range(nb):
        s = slice(i * b, (i + 1) * b)
        out = out.at[s, s].set(m.diag[i])
        if i > 0:
            out = out.at[s, (i - 1) * b : i * b].set(m.lower[i])
        if i < nb - 1:
            out = out.at[s, (i + 1) * b : (i + 2) * b].set(m.upper[i])
    last = slice((nb - 1) * b, nb * b)
    out = out.at[last, nb * b :].set(m.border_up)
    out = out.at[nb * b :, last].set(m.border_low)
    return out.at[nb * b :, nb * b :].set(m.end)
