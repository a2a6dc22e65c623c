"""The benchmarks' NumPy reference is the same model as dynamics.rhs (equal work, benchmarks/README.md).

The benchmark compares engines on final tension after 400 steps; this checks the RHS itself, term by
term, at a state away from equilibrium (cable and balloon moving, wind ramping, vertical gust on), so
a drift in either model shows here and not as an unexplained benchmark mismatch.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model import dynamics
from balloonjax.model.params import preset
from balloonjax.solve import equilibrium

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import numpy_model as nm  # noqa: E402

# perturbation scale per state field: [m], [rad], [m/s], [rad/s], [m], [m/s]
_SCALE = dict(pos_m=0.5, pitch_rad=0.05, vel_body_m_s=1.0, rate_rad_s=0.05, node_pos_m=0.3, node_vel_m_s=0.5)


def _perturbed(y0: dynamics.State, seed: int) -> dynamics.State:
    rng = np.random.default_rng(seed)
    return y0.replace(
        **{k: np.asarray(getattr(y0, k)) + s * rng.standard_normal(np.shape(getattr(y0, k))) for k, s in _SCALE.items()}
    )


@pytest.mark.parametrize(
    "system, n, smooth", [("full", 20, False), ("full", 20, True), ("full", 7, False), ("scaled", 10, True)]
)
def test_numpy_reference_rhs_equals_dynamics_rhs(system, n, smooth):
    speed, vert, ramp, t = 12.0, 1.5, 0.5, 0.2  # mid-ramp: the wind's time derivative is nonzero
    w = bj.WindParams(speed_m_s=speed, vertical_m_s=vert, start_s=0.0, ramp_s=ramp, smooth_ramp=smooth)
    p = preset(system, n).replace(wind=w)
    y = _perturbed(equilibrium.polished_windless_state(p), seed=n)
    dy = dynamics.rhs(t, y, dynamics.prepare(p))
    want = nm.flatten_state(dy)
    w_np = tuple(np.array([x]) for x in (speed, vert, 0.0, ramp))  # the reference's (B,) wind arrays
    got, _ = nm.rhs(t, nm.flatten_state(y)[None], nm.consts(p), w_np)
    scale = np.maximum(np.abs(want), 1e-3 * np.max(np.abs(want)))
    np.testing.assert_array_less(np.abs(got[0] - want) / scale, 1e-10)
    assert np.max(np.abs(want[6 + 2 * (n - 1) :])) > 1.0  # the node accelerations are not trivially zero
