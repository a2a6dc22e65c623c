"""The performance seam (model/kernels.py): materialize is an exact identity that XLA computes once;
sin/cos and atan2 from arithmetic only agree with libm (NumPy) to 2 ulp with exact derivatives;
matvec3 is a matrix product."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from balloonjax.model import kernels
from balloonjax.model.kernels import materialize


def _ulps(got, ref):
    got, ref = np.asarray(got, np.float64), np.asarray(ref, np.float64)
    return np.abs(got - ref) / np.spacing(np.abs(ref))


def test_sincos_agrees_with_libm_to_two_ulp():
    rng = np.random.default_rng(0)
    theta = np.concatenate(
        [
            rng.uniform(-4.0, 4.0, 20_000),  # pitch angles
            rng.uniform(-1e5, 1e5, 5_000),  # far quadrants: the reduction stays exact
            rng.normal(0.0, 1e-6, 1_000),  # tiny angles (sin x = x to the last bit)
            np.arange(-40, 41) * (np.pi / 4),  # octant boundaries
        ]
    )
    s, c = jax.jit(kernels.sincos)(theta)
    assert np.max(_ulps(s, np.sin(theta))) <= 2.0
    assert np.max(_ulps(c, np.cos(theta))) <= 2.0


def test_atan2_agrees_with_libm_in_every_octant_and_scale():
    rng = np.random.default_rng(1)
    n = 50_000
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, n)
    y = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, n)
    got = jax.jit(kernels.atan2)(y, x)
    assert np.max(_ulps(got, np.arctan2(y, x))) <= 2.0


@pytest.mark.parametrize(
    "y, x",
    [
        (0.0, 0.0),
        (-0.0, 0.0),
        (0.0, -0.0),
        (-0.0, -0.0),
        (1.0, 0.0),
        (-1.0, 0.0),
        (0.0, -1.0),
        (-0.0, -1.0),
        (1.0, 1.0),
        (1.0, -1.0),
        (-3.0, -3.0),
    ],
)
def test_atan2_signed_zeros_and_axes_match_libm(y, x):
    got = float(kernels.atan2(jnp.float64(y), jnp.float64(x)))
    ref = float(np.arctan2(y, x))
    assert got == ref and np.signbit(got) == np.signbit(ref)


def test_nan_propagates():
    assert np.isnan(float(kernels.atan2(jnp.nan, 1.0)))
    assert all(np.isnan(float(v)) for v in kernels.sincos(jnp.nan))


def test_derivatives_are_exact_and_batch():
    theta = jnp.linspace(-3.0, 3.0, 13)
    ds = jax.vmap(jax.grad(lambda t: kernels.sincos(t)[0]))(theta)
    dc = jax.vmap(jax.grad(lambda t: kernels.sincos(t)[1]))(theta)
    np.testing.assert_allclose(ds, np.cos(theta), rtol=0, atol=4e-16)
    np.testing.assert_allclose(dc, -np.sin(theta), rtol=0, atol=4e-16)
    y, x = jnp.array([0.3, -2.0, 5.0]), jnp.array([-1.0, 0.5, 2.0])
    gy, gx = jax.vmap(jax.grad(kernels.atan2, argnums=(0, 1)))(y, x)
    r2 = x * x + y * y
    np.testing.assert_allclose(gy, x / r2, rtol=1e-15)
    np.testing.assert_allclose(gx, -y / r2, rtol=1e-15)
    # finite at the origin (the RHS guards V_a = 0 the same way)
    assert np.all(np.isfinite(jax.grad(kernels.atan2, argnums=(0, 1))(0.0, 0.0)))


def test_compiled_rhs_calls_no_scalar_libm():
    # the point of the module: XLA sees no sine / cosine / atan2 op in the coupled RHS
    import balloonjax as bj
    from balloonjax.model import dynamics
    from balloonjax.solve import equilibrium

    p = bj.full_system(10).replace(wind=bj.WindParams(speed_m_s=8.0))
    y0 = equilibrium.polished_windless_state(p)
    hlo = jax.jit(dynamics.rhs).lower(11.0, y0, dynamics.prepare(p)).compile().as_text()
    for op in (" sine(", " cosine(", " atan2("):
        assert op not in hlo


def test_values_are_unchanged_bit_for_bit():
    x = jnp.array([0.0, -0.0, 1e-310, -3.5, 1e300, np.inf, -np.inf, np.nan])
    y = jax.jit(materialize)(x)
    np.testing.assert_array_equal(np.asarray(y).view(np.int64), np.asarray(x).view(np.int64))
    a, b = materialize(jnp.float64(2.0), jnp.ones((3, 2)))
    assert float(a) == 2.0 and b.shape == (3, 2)


def test_tangent_is_identity_under_grad_jvp_and_vmap():
    f = lambda x: jnp.sum(jnp.sin(materialize(x)) ** 2)  # noqa: E731
    x = jnp.linspace(-1.0, 2.0, 5)
    np.testing.assert_array_equal(jax.grad(f)(x), jax.grad(lambda x: jnp.sum(jnp.sin(x) ** 2))(x))
    _, t = jax.jvp(materialize, (x,), (jnp.arange(5.0),))
    np.testing.assert_array_equal(t, jnp.arange(5.0))
    np.testing.assert_array_equal(jax.vmap(materialize)(x[:, None] * jnp.ones((1, 3))), x[:, None] * jnp.ones((1, 3)))


def test_shared_value_is_computed_once_in_the_compiled_program():
    # the reason it exists: without it XLA fuses cos into both consumers and evaluates it twice
    def two_users(x):
        c = materialize(jnp.cos(x) * x)
        return c * 2.0, c * 3.0

    hlo = jax.jit(jax.vmap(two_users)).lower(jnp.ones((64, 8))).compile().as_text()
    assert hlo.count(" cosine(") == 1


def test_matvec3_is_the_matrix_product():
    a = jnp.arange(9.0).reshape(3, 3) - 4.0
    x = jnp.array([0.5, -2.0, 3.0])
    np.testing.assert_allclose(jnp.stack(kernels.matvec3(a, *x)), a @ x, rtol=1e-15)
