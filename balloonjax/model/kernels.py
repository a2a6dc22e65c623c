"""The performance seam: every compiler-facing trick of the RHS lives here, and only here.

The physics modules call these through the module (``kernels.materialize(...)``), so each trick can
be switched back to plain JAX in one place; ``benchmarks/tricks.py`` does exactly that, one trick at
a time, and a trick stays only while its measured win does (table in benchmarks/README.md).

**materialize** (make XLA compute a shared intermediate once).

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

**sincos, atan2** (sin/cos and atan2 in float64 from + - * / only, so XLA vectorises them over a batch.

XLA:CPU calls scalar libm for ``sin``, ``cos`` and ``atan2`` (one call per element: ~47 cycles for
atan2 on the benchmark CPU); the coupled RHS needs one sin/cos pair (pitch) and one atan2 (angle
of attack) per scenario and stage, ~10 % of a step (benchmarks/README.md). These versions are
polynomials after an exact range reduction and agree with libm to <= 2 ulp (tests/test_vecmath.py):

- ``sincos``: theta = k pi/2 + r with pi/2 split in three parts (Cody-Waite; exact for
  |theta| < 1.6e6 rad, beyond that the reduction loses bits gradually), then Taylor series to r^17 /
  r^18 on |r| <= pi/4 (truncation < 1e-19).
- ``atan2``: z = (n - h d) / (d + h n) with n = min(|x|, |y|), d = max(...), h = 1 above tan(pi/8)
  (one division), atan(z) = z P(z^2) with P the degree-11 Chebyshev fit of atan(sqrt u)/sqrt u on
  [0, tan^2(pi/8)] (fit error 1.3e-18, mpmath.chebyfit), then the octant and signs. atan2(0, 0) = 0
  as libm (for +0 x); infinite arguments are not supported (they give NaN, never a silent value).

Derivatives are exact (custom JVP: d sin = cos, d atan2 = (x dy - y dx) / (x^2 + y^2)).

**matvec3**: a 3x3 matrix-vector product written out (a reduction over 3 fuses badly).

**ROW_MULTIPLE** (rows padded to a multiple of 4).

XLA:CPU vectorises a row whose length is a multiple of 4 (one AVX2 register of float64) and
handles the remainder element by element: segment rows of 10 cost as much as rows of 20. The
RHS therefore pads the segment rows to a multiple of 4 with zero-length "ghost" segments beyond
the knot (all their nodes at the knot): a ghost is slack (T = 0, pull exactly 0), its aero force
only reaches ghost nodes, whose accelerations are dropped, so the result is unchanged bit for
bit (tests/test_dynamics.py) and n = 10 runs 1.7x faster (benchmarks/README.md). A turbulence
field's series (one per segment and the hull) are padded the same way (the last one repeated,
read only by ghost rows): its time cubic on 11 unpadded columns costs 2.3x that on 12
(benchmarks/README.md).

"""

from __future__ import annotations

import math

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


_PIO2 = (1.5707963267341256, 6.077100506303966e-11, 2.0222662487959506e-21)  # 33 + 33 + 53 bits
_TWO_OVER_PI = 0.6366197723675814
_PI = 3.141592653589793
_PI_4 = 0.7853981633974483
_TAN_PI_8 = 0.41421356237309503
_INV_FACT = [1 / math.factorial(n) for n in range(20)]  # int true division: correctly rounded
_ATAN_P = (
    1.0,
    -0.3333333333333312,
    0.19999999999940837,
    -0.14285714279244968,
    0.11111110744657099,
    -0.09090896801472813,
    0.07692045194561481,
    -0.06662950246036792,
    0.05846866752275139,
    -0.05035049795312439,
    0.03796390316111083,
    -0.017803896394812564,
)


def _horner(coeffs, x):
    acc = jnp.full_like(x, coeffs[-1])
    for c in coeffs[-2::-1]:
        acc = acc * x + c
    return acc


def _sincos_values(theta):
    theta = jnp.asarray(theta, jnp.float64)
    k = jnp.round(theta * _TWO_OVER_PI)
    r = ((theta - k * _PIO2[0]) - k * _PIO2[1]) - k * _PIO2[2]
    r2 = r * r
    s = r + r * r2 * _horner([-_INV_FACT[n] if n % 4 == 3 else _INV_FACT[n] for n in range(3, 18, 2)], r2)
    c = 1.0 + r2 * _horner([-_INV_FACT[n] if n % 4 == 2 else _INV_FACT[n] for n in range(2, 19, 2)], r2)
    q = jnp.mod(k, 4.0)  # quadrant 0..3 (k is an integer-valued float)
    sin = jnp.where(q == 0.0, s, jnp.where(q == 1.0, c, jnp.where(q == 2.0, -s, -c)))
    cos = jnp.where(q == 0.0, c, jnp.where(q == 1.0, -s, jnp.where(q == 2.0, -c, s)))
    return sin, cos


@jax.custom_jvp
def sincos(theta):
    """(sin theta, cos theta) [theta in rad], float64, vectorisable."""
    return _sincos_values(theta)


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    s, c = sincos(primals[0])
    (dt,) = tangents
    return (s, c), (c * dt, -s * dt)


@jax.custom_jvp
def atan2(y, x):
    """atan2(y, x) in (-pi, pi] [rad], float64, vectorisable (finite arguments)."""
    y, x = jnp.asarray(y, jnp.float64), jnp.asarray(x, jnp.float64)
    ax, ay = jnp.abs(x), jnp.abs(y)
    swap = ay > ax
    n, d = jnp.where(swap, ax, ay), jnp.where(swap, ay, ax)
    high = n > _TAN_PI_8 * d
    h = jnp.where(high, 1.0, 0.0)
    den = d + h * n
    z = (n - h * d) / jnp.where(den == 0.0, 1.0, den)  # x = y = 0: z = 0
    a = jnp.where(high, _PI_4, 0.0) + z * _horner(_ATAN_P, z * z)  # atan(n / d) in [0, pi/4]
    a = jnp.where(swap, 0.5 * _PI - a, a)
    a = jnp.where(jnp.signbit(x), _PI - a, a)
    return jnp.where(jnp.signbit(y), -a, a)


@atan2.defjvp
def _atan2_jvp(primals, tangents):
    y, x = primals
    dy, dx = tangents
    r2 = x * x + y * y
    inv = 1.0 / jnp.where(r2 == 0.0, 1.0, r2)
    return atan2(y, x), (x * dy - y * dx) * inv


def matvec3(a, x0, x1, x2) -> tuple:
    """a @ (x0, x1, x2) for a (3, 3) matrix, written out component by component."""
    return tuple(a[i, 0] * x0 + a[i, 1] * x1 + a[i, 2] * x2 for i in range(3))


ROW_MULTIPLE = 4  # see the module docstring


def padded_length(n: int) -> int:
    """n rounded up to a multiple of :data:`ROW_MULTIPLE`."""
    return n + (-n % ROW_MULTIPLE)
