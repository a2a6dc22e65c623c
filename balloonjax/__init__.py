"""balloonjax: JAX-accelerated batch wind-scenario sweeps for tethered balloon systems.

Model: "Analysis of Wind Field Response Characteristics of Tethered Balloon Systems"
(2-D longitudinal rigid balloon + lumped-mass elastic cable, RK4). Importing the package
enables float64 in JAX: cable strain is ~1e-3 and float32 cannot resolve it.
"""

import os

# A failed linear solve inside one scenario's Newton iteration must give NaN (flagged in the
# results), not abort the whole batch: equinox/lineax runtime checks return NaN instead of raising.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from balloonjax.model.params import (  # noqa: E402
    AeroParams,
    BalloonParams,
    CableParams,
    Options,
    ParameterError,
    Params,
    WindParams,
    full_system,
    scaled_system,
)

__version__ = "0.1.0"

__all__ = [
    "AeroParams",
    "BalloonParams",
    "CableParams",
    "Options",
    "ParameterError",
    "Params",
    "WindParams",
    "full_system",
    "scaled_system",
    "__version__",
]
