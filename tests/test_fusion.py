"""fusion.materialize: an exact identity that XLA computes once for all its consumers."""

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax.model.kernels import materialize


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
