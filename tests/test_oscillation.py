"""Scaled swing test (paper Sec. 3.1, Table 3) against an independent simulator's periods.

tests/data/reference/scaled_periods.json: the windless release of the scaled system from a tilted
straight cable (5 m / 8 segments / 30 deg, 10 m / 5 segments / 30 and 20 deg), simulated by a
separate program written from the modelling note alone; the two strongest spectral lines of pitch
and of the bottom tension of a 60 s record (zero-padded Hann FFT, which resolves about +-0.1 s at
10.7 s). The periods depend on the masses, the added mass, the buoyancy lever arms and the cable
stiffness: a dropped added-mass term shortens them by ~20 %, far outside the resolution.
Trends of Sec. 3.1: a longer cable gives a longer period; a smaller release angle gives the same
period, smaller amplitude; the swing decays. The numbers are reported in docs/validation.md.
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm
from balloonjax.studies import analysis

REF = json.loads((Path(__file__).parent / "data" / "reference" / "scaled_periods.json").read_text())
RESOLUTION_S = 0.1  # the reference's FFT resolution at ~10 s (its README)


def _swing(length_m, segments, angles_deg, record_s):
    p = bj.scaled_system(length_m, segments)
    # at most 3/4 of the axial step limit, a whole number of steps per 10 ms frame: RK4's error on
    # the < 1 Hz swing is ~(omega dt)^4 ~ 1e-12, far below the FFT's resolution
    steps = np.ceil(0.01 / (0.75 * sm.max_stable_dt_s(p.cable)))
    cfg = sm.SimConfig(dt_s=0.01 / steps, duration_s=record_s, output_dt_s=0.01)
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
                "pitch_lines": analysis.spectral_lines(t, pitch, 2),
                "tension_period_s": analysis.dominant_period_s(t, tension),
                "pitch_amplitude_deg": float(np.ptp(pitch[t > 5.0])) / 2,
                "pitch_peaks_deg": analysis.peak_amplitudes(pitch),
                "mean_tension_n": float(np.mean(tension[t > 5.0])),
            }
        )
    return out


@pytest.fixture(scope="module")
def swings():
    five, ten = REF["5m30"], REF["10m30"]
    assert REF["10m20"]["segments"] == ten["segments"] and REF["10m20"]["record_s"] == ten["record_s"]
    (s5,) = _swing(five["cable_length_m"], five["segments"], [five["release_angle_deg"]], five["record_s"])
    angles = [ten["release_angle_deg"], REF["10m20"]["release_angle_deg"]]
    s10, s10_20 = _swing(ten["cable_length_m"], ten["segments"], angles, ten["record_s"])
    return {"5m30": s5, "10m30": s10, "10m20": s10_20}


@pytest.mark.slow  # 60 s records at the reference's step: about a minute (the default suite's budget)
@pytest.mark.parametrize("case", sorted(REF))
def test_periods_match_the_independent_simulator(swings, case):
    ref, got = REF[case], swings[case]
    (p1, _), (p2, a2) = got["pitch_lines"]
    (r1, _), (r2, ra2) = ref["pitch_fft_peaks_period_s_rel_amp"]
    assert p1 == pytest.approx(r1, abs=RESOLUTION_S), "pitch: strongest line (the swing)"
    assert p2 == pytest.approx(r2, abs=RESOLUTION_S), "pitch: second line (hull pitch about the knot)"
    assert a2 == pytest.approx(ra2, abs=0.05), "relative strength of the second line"
    assert got["tension_period_s"] == pytest.approx(ref["bottom_tension_period_fft_s"], abs=RESOLUTION_S)
    # the bottom tension swings about the windless value ~34.5 N (docs/model.md §13)
    assert got["mean_tension_n"] == pytest.approx(34.5, rel=0.1)


@pytest.mark.slow  # two compiled TR-BDF2 release runs (10m20 diverges as 10m30 does): ~40 s
@pytest.mark.parametrize("case", ["5m30", "10m30"])
def test_trbdf2_flags_the_scaled_release_it_cannot_follow(case):
    # a known limit of the implicit step (docs/validation.md): on the scaled system's release (axial step
    # limit 0.08-0.27 ms) one Newton correction per stage diverges at 0.05 s, the recommended step, within
    # a second; the run must say so (non-finite or inaccurate), never report a period
    ref = REF[case]
    p = bj.scaled_system(ref["cable_length_m"], ref["segments"])
    cfg = sm.SimConfig(dt_s=0.05, duration_s=ref["record_s"], output_dt_s=0.05, method="trbdf2")
    _, summary, frames = sm.simulate(p, cfg, equilibrium.released_state(p, ref["release_angle_deg"]))
    assert sm.Status(int(sm.status_code(summary))) != sm.Status.OK, "a diverged implicit run must be flagged"
    assert not np.all(np.isfinite(np.asarray(frames.pitch_rad))) or float(summary.max_error_estimate) > cfg.tolerance


@pytest.mark.slow
def test_trends_of_section_3_1(swings):
    five, ten30, ten20 = swings["5m30"], swings["10m30"], swings["10m20"]
    assert ten30["pitch_lines"][0][0] > five["pitch_lines"][0][0]  # longer cable, longer period
    assert ten20["pitch_lines"][0][0] == pytest.approx(ten30["pitch_lines"][0][0], rel=0.01)  # same period
    assert ten20["pitch_amplitude_deg"] < ten30["pitch_amplitude_deg"]  # smaller amplitude
    # the swing decays (aerodynamic damping): later positive peaks are smaller than the largest
    for s in swings.values():
        peaks = s["pitch_peaks_deg"]
        assert len(peaks) >= 2 and peaks[-1] < np.max(peaks)
