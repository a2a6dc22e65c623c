"""Scaled swing test (paper Sec. 3.1, Table 3): periods and decay of pitch and bottom tension.

Reference (docs/model.md §13): buoyant pendulum T ~ 2 pi sqrt(M_eff l_eff / F_net) = 7.9 s (5 m) and
10.7 s (10 m); checked to +-20 % (pitch/pendulum coupling shifts it). Trends of Sec. 3.1: a longer
cable gives a longer period; a smaller release angle gives the same period, smaller amplitude.
The measured numbers are reported in docs/validation.md.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm
from balloonjax.studies import analysis

DURATION_S = 30.0


def _swing(length_m, angles_deg, dt_s):
    p = bj.scaled_system(length_m, 5)
    cfg = sm.SimConfig(dt_s=dt_s, duration_s=DURATION_S, output_dt_s=0.01)
    sm.check_step(p, cfg)

    def one(angle):
        return sm.simulate(p, cfg, equilibrium.released_state(p, angle))[2]

    frames = jax.jit(jax.vmap(one))(jnp.asarray(angles_deg, dtype=float))
    t = cfg.times_s()
    out = []
    for i in range(len(angles_deg)):
        pitch = np.rad2deg(np.asarray(frames.pitch_rad[i]))
        tension = np.asarray(frames.anchor_tension_n[i])
        out.append(
            {
                # spectral peak below 1 Hz: the swing is two coupled modes (cable pendulum, hull pitch about
                # the knot), so zero crossings are irregular; the axial bounce (~10 Hz) is outside the band
                "pitch_period_s": analysis.dominant_period_s(t, pitch),
                "tension_period_s": analysis.dominant_period_s(t, tension),
                "pitch_amplitude_deg": float(np.ptp(pitch[t > 5.0])) / 2,
                "pitch_peaks_deg": analysis.peak_amplitudes(pitch),
                "mean_tension_n": float(np.mean(tension[t > 5.0])),
            }
        )
    return out


@pytest.fixture(scope="module")
def swings():
    # n = 5 as the paper; dt ~ 1/3 of the axial limit (128 us for 5 m, 256 us for 10 m)
    (five,) = _swing(5.0, [30.0], 40e-6)
    ten30, ten20 = _swing(10.0, [30.0, 20.0], 80e-6)
    return five, ten30, ten20


def test_periods_near_buoyant_pendulum(swings):
    five, ten30, _ = swings
    assert five["pitch_period_s"] == pytest.approx(7.9, rel=0.2)
    assert ten30["pitch_period_s"] == pytest.approx(10.7, rel=0.2)
    # bottom tension oscillates with the swing, about the windless value ~34.5 N
    for s in (five, ten30):
        assert s["tension_period_s"] == pytest.approx(s["pitch_period_s"], rel=0.1)  # Sec. 3.1: close
        assert s["mean_tension_n"] == pytest.approx(34.5, rel=0.1)


def test_trends_of_section_3_1(swings):
    five, ten30, ten20 = swings
    assert ten30["pitch_period_s"] > five["pitch_period_s"]  # longer cable, longer period
    assert ten20["pitch_period_s"] == pytest.approx(ten30["pitch_period_s"], rel=0.05)  # same period
    assert ten20["pitch_amplitude_deg"] < ten30["pitch_amplitude_deg"]  # smaller amplitude
    # the swing decays (aerodynamic damping): later positive peaks are smaller than the largest
    for s in swings:
        peaks = s["pitch_peaks_deg"]
        assert len(peaks) >= 2 and peaks[-1] < np.max(peaks)
