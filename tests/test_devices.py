"""Batch placement: blocked_vmap == vmap (any block, any device split, padding dropped), input checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from balloonjax.solve import devices


def _f(a, b):
    """A scan from a device-invariant carry (as rk4_scan) and a pytree output."""

    def step(c, k):
        c = c * 0.5 + a * jnp.sin(b + k)
        return c, c

    c, hist = jax.lax.scan(step, jnp.zeros(()), jnp.arange(5.0))
    return {"final": c, "hist": hist, "pair": (a + b, a * b)}


@pytest.mark.parametrize("n_dev, block", [(1, 4), (1, 14), (1, 100), (2, 4), (2, 3), (2, 1)])
def test_blocked_vmap_equals_vmap(n_dev, block):
    assert len(jax.local_devices()) == 2  # conftest: two CPU devices
    devs = devices.batch_devices(n_dev)
    a, b = np.linspace(-1.0, 2.0, 14), np.linspace(0.3, 0.9, 14)  # 7 per device on 2: padded blocks
    want = jax.vmap(_f)(a, b)
    got = jax.jit(devices.blocked_vmap(_f, devs, block))(*devices.shard_batch([a, b], devs))
    for w, g in zip(jax.tree_util.tree_leaves(want), jax.tree_util.tree_leaves(got), strict=True):
        assert g.shape == w.shape
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-14, atol=1e-15)


def test_default_blocks_on_cpu_equal_vmap():
    # 300 per device > BLOCK_PER_DEVICE: two padded blocks of 150 each
    devs = devices.batch_devices()
    assert devs[0].platform == "cpu" and 300 > devices.BLOCK_PER_DEVICE
    a, b = np.linspace(-1.0, 2.0, 600), np.linspace(0.3, 0.9, 600)
    want = jax.vmap(_f)(a, b)["final"]
    got = jax.jit(devices.blocked_vmap(_f, devs))(*devices.shard_batch([a, b], devs))["final"]
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-14, atol=1e-15)


def test_blocked_vmap_rejects_a_bad_block():
    with pytest.raises(ValueError, match="block = 0"):
        devices.blocked_vmap(_f, None, 0)
