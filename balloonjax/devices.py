"""Which devices a batch runs on: every CPU core as its own XLA device, the batch split across them.

XLA runs one scenario batch's kernels on one thread; on an n-core CPU the grid is faster when
the batch is sharded over n CPU devices (one compiled SPMD program, each device a thread): 2.0x
on 2 cores (benchmarks/RESULTS.md). JAX decides the CPU device count when its backend starts,
so :func:`use_cpu_cores` must run before the first computation; the CLI calls it first thing.
"""

from __future__ import annotations

import os

import jax
import numpy as np


def cpu_cores() -> int:
    """Cores this process may run on (its affinity where the OS reports one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def use_cpu_cores(n: int | None = None) -> int | None:
    """Ask JAX for ``n`` CPU devices (default: this machine's cores). Returns the count set, or None
    when JAX's backend has already started (then the existing devices are used) or the user chose
    a count already (``JAX_NUM_CPU_DEVICES`` / ``jax_num_cpu_devices``)."""
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized() or jax.config.jax_num_cpu_devices > 0:
        return None
    n = max(1, int(n)) if n is not None else cpu_cores()
    jax.config.update("jax_num_cpu_devices", n)
    return n


def batch_devices(limit: int | None = None) -> list:
    """Devices of the default backend to split a batch over (at most ``limit``)."""
    devs = jax.local_devices()
    return devs[: max(1, limit)] if limit is not None else devs


def shard_batch(arrays, devices):
    """Place 1-D batch arrays split along axis 0 over ``devices`` (length a multiple of their count)."""
    if len(devices) == 1:
        return [jax.device_put(a, devices[0]) for a in arrays]
    mesh = jax.sharding.Mesh(np.asarray(devices), ("scenario",))
    spec = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("scenario"))
    return [jax.device_put(a, spec) for a in arrays]
