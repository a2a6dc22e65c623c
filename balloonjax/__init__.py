"""balloonjax: JAX-accelerated batch wind-scenario sweeps for tethered balloon systems.

Model: "Analysis of Wind Field Response Characteristics of Tethered Balloon Systems"
(2-D longitudinal rigid balloon + lumped-mass elastic cable, RK4). Importing the package
enables float64 in JAX: cable strain is ~1e-3 and float32 cannot resolve it.
"""

import jax

jax.config.update("jax_enable_x64", True)

from balloonjax.params import (  # noqa: E402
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
