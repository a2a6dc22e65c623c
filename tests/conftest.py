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


def lossless(p, options=None):
    """Cable damping, aerodynamics and wind off (docs/model.md §2 energy invariant); ``options`` (default:
    added mass off too) are the model switches."""
    import dataclasses

    zero_aero = bj.AeroParams(
        cl_scale=0.0, cd_scale=0.0, cm_scale=0.0, rate_factor=0.0, cable_normal_cd=0.0, cable_friction_cd=0.0
    )
    return p.replace(
        aero=zero_aero,
        cable=dataclasses.replace(p.cable, high_mode_damping_ratio=0.0),
        options=bj.Options(added_mass=False) if options is None else options,
        wind=bj.WindParams(),
    )


def richardson_column(f, at, k, rel=1e-3):
    """d f / d at[k] by central differences at steps h and h/2 (h = rel |at[k]|), Richardson-extrapolated."""
    import numpy as np

    h = rel * abs(at[k])
    e = np.zeros_like(at)
    e[k] = h

    def central(step):
        return (np.asarray(f(at + step * e)) - np.asarray(f(at - step * e))) / (2 * step * h)

    return (4 * central(0.5) - central(1.0)) / 3
