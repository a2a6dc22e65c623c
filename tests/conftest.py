"""Shared fixtures. Importing balloonjax enables float64 (jax_enable_x64)."""

import os
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")
# one persistent XLA cache for this test session and the CLI subprocesses it starts (the resume
# tests run the same sweep three times): compile once, reuse the executable
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="balloonjax-xla-"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

import jax  # noqa: E402
import pytest  # noqa: E402

import balloonjax as bj  # noqa: E402
from balloonjax.solve.devices import use_cpu_cores  # noqa: E402

assert jax.config.jax_enable_x64, "balloonjax must enable float64 on import"
# no silent promotion in the tests: mixing int and float arrays, or implicit rank broadcasting, raises
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")
use_cpu_cores(2)  # as the CLI does on a 2-core machine: sweeps run split over two CPU devices


@pytest.fixture(scope="session")
def full20():
    """Table 4 system, 20 segments, knot at 1 km windless (the default sweep system)."""
    return bj.full_system(20)


@pytest.fixture(scope="session")
def full10():
    return bj.full_system(10)
