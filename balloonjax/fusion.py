"""Compiler-facing helper: make XLA compute a shared intermediate once.

XLA's loop fusion evaluates each fused producer again inside every consumer kernel (and, for
a consumer that stacks components, once per component). In the coupled RHS that duplicated
``cos(theta)`` ten times per evaluation, the balloon's force vector nine times and every cable
segment's tension four times (benchmarks/README.md). :func:`materialize` ends a fusion: the
value is written once and read by its consumers.

It is the exact identity x -> prod([x, 1]): a product reduction over a length-2 axis, which
XLA emits as its own loop kernel (a sum or max reduction is handed to a library kernel that
costs more than it saves). Values are unchanged bit for bit (x * 1 == x for every float,
-0.0, inf and NaN included) and the tangent is the identity, so jit, vmap, jvp and grad see a
no-op.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


@jax.custom_jvp
def _one(x):
    return jnp.prod(jnp.stack([x, jnp.ones_like(x)]), axis=0)


@_one.defjvp
def _one_jvp(primals, tangents):
    return _one(primals[0]), tangents[0]


def materialize(*xs):
    """Return ``xs`` unchanged, each computed once by XLA (one array in, one out; several, a tuple)."""
    out = tuple(_one(jnp.asarray(x)) for x in xs)
    return out[0] if len(out) == 1 else out
