"""Which devices a batch runs on: every CPU core as its own XLA device, the batch split across them.

XLA runs one scenario batch's kernels on one thread; on an n-core CPU the grid is faster when
the batch is sharded over n CPU devices (``shard_map``: one compiled program, each device a thread):
1.9x on 2 cores (benchmarks/RESULTS.md). JAX decides the CPU device count when its backend starts,
so :func:`use_cpu_cores` must run before the first computation; the CLI calls it first thing.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax._src import xla_bridge  # backends_are_initialized: no public API tells it

from balloonjax.errors import SimulationError

BLOCK_PER_DEVICE = 256
"""Scenarios vmapped at once on one device. A block of 256 keeps each (256, n) float64 kernel
operand in the core's L1/L2 cache; vmapping 1024 at once costs 1.3x more per scenario-step, 4096
2.6x (benchmarks/README.md). Larger batches run as a loop over blocks inside the compiled call."""


def cpu_cores() -> int:
    """Cores this process may run on (its affinity where the OS reports one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def use_cpu_cores(n: int | None = None) -> int | None:
    """Ask JAX for ``n`` CPU devices (default: this machine's cores). Returns the count set, or None
    when JAX's backend has already started (then the existing devices are used) or the user chose
    a count already (``JAX_NUM_CPU_DEVICES`` / ``jax_num_cpu_devices``)."""
    if xla_bridge.backends_are_initialized() or jax.config.jax_num_cpu_devices > 0:
        return None
    n = max(1, int(n)) if n is not None else cpu_cores()
    jax.config.update("jax_num_cpu_devices", n)
    return n


CACHE_ENV = "BALLOONJAX_CACHE_DIR"  # overrides the per-user compilation cache directory


def default_cache_dir() -> Path:
    """$BALLOONJAX_CACHE_DIR, else $XDG_CACHE_HOME/balloonjax/xla, else ~/.cache/balloonjax/xla."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "balloonjax" / "xla"


def use_compilation_cache(path: Path | None = None) -> Path | None:
    """Keep compiled programs in JAX's persistent compilation cache (``path``, default
    :func:`default_cache_dir`), so a second run of the same sweep, or any sweep of the same shapes,
    skips compilation. A cache chosen through JAX's own setting (JAX_COMPILATION_CACHE_DIR) is kept.
    Returns the directory in use, or None when it cannot be created (then nothing is cached)."""
    if jax.config.jax_compilation_cache_dir:
        return Path(jax.config.jax_compilation_cache_dir)
    path = Path(path) if path is not None else default_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)  # small programs: not worth a file
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def batch_devices(limit: int | None = None) -> list:
    """Devices of the default backend to split a batch over (``limit``: that many, at most all)."""
    devs = jax.local_devices()
    if limit is None:
        return devs
    if isinstance(limit, bool) or not isinstance(limit, int) or not 1 <= limit <= len(devs):
        raise SimulationError(
            f"devices = {limit!r}: must be an integer from 1 to {len(devs)}, the {devs[0].platform.upper()} "
            "devices this process has (on CPU one per core used: balloonjax.solve.devices.use_cpu_cores)"
        )
    return devs[:limit]


def _mesh(devices) -> jax.sharding.Mesh:
    return jax.sharding.Mesh(np.asarray(devices), ("scenario",))


def blocked_vmap(f, devices=None, block: int | None = None):
    """``jax.vmap(f)`` over axis 0 of every argument, split over ``devices`` (``shard_map``, each device
    one equal share) and, on each device, vmapped ``block`` scenarios at a time: a ``lax.map`` over
    blocks inside the same compiled call (the share padded by repeating its last scenario, the padding
    dropped from the result). Results equal ``jax.vmap(f)``'s to rounding (XLA may contract a block's
    arithmetic differently, ~1e-13 relative); the cache traffic is what differs. The batch length
    must be a multiple of the device count (see :func:`shard_batch`). ``block`` defaults to
    :data:`BLOCK_PER_DEVICE` on CPU devices and to no blocking elsewhere (a GPU wants the whole batch
    at once)."""
    if block is None:
        platform = devices[0].platform if devices else jax.default_backend()
        block = BLOCK_PER_DEVICE if platform == "cpu" else None
    elif block < 1:
        raise ValueError(f"block = {block!r}: must be a positive number of scenarios")

    def local(*args):  # one device's share of the batch (arguments may be pytrees)
        per = jax.tree_util.tree_leaves(args)[0].shape[0]
        if block is None or per <= block:
            return jax.vmap(f)(*args)
        n_blocks = -(-per // block)
        sub = -(-per // n_blocks)  # equal blocks, less padding than blocks of exactly ``block``

        def split(a):
            padded = jnp.concatenate([a, jnp.repeat(a[-1:], n_blocks * sub - per, axis=0)])
            return padded.reshape(n_blocks, sub, *a.shape[1:])

        blocks = jax.tree_util.tree_map(split, args)
        out = jax.lax.map(lambda xs: jax.vmap(f)(*xs), blocks)
        return jax.tree_util.tree_map(lambda o: o.reshape(n_blocks * sub, *o.shape[2:])[:per], out)

    if devices is None or len(devices) == 1:
        return local
    spec = jax.sharding.PartitionSpec("scenario")
    # check_vma off: the scans inside start from device-invariant carries (zeros, the shared start
    # state) that become per-device values, which the check would reject
    return jax.shard_map(local, mesh=_mesh(devices), in_specs=spec, out_specs=spec, check_vma=False)


def shard_batch(arrays, devices):
    """Place batch arrays (a list of arrays or pytrees) split along axis 0 over ``devices`` (length a
    multiple of their count)."""
    if len(devices) == 1:
        target = devices[0]
    else:
        target = jax.sharding.NamedSharding(_mesh(devices), jax.sharding.PartitionSpec("scenario"))
    return [jax.tree_util.tree_map(lambda a: jax.device_put(a, target), x) for x in arrays]
