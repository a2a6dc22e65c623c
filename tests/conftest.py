"""Shared fixtures. Importing balloonjax enables float64 (jax_enable_x64)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402
import pytest  # noqa: E402

import balloonjax as bj  # noqa: E402

assert jax.config.jax_enable_x64, "balloonjax must enable float64 on import"


@pytest.fixture(scope="session")
def full20():
    """Table 4 system, 20 segments, knot at 1 km windless (the default sweep system)."""
    return bj.full_system(20)


@pytest.fixture(scope="session")
def full10():
    return bj.full_system(10)
