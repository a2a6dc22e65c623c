"""Spatial convergence of the lumped cable: 20 vs 40 segments on a 10 m/s horizontal ramp."""

import pytest

import balloonjax as bj
from balloonjax.solve import simulate as sm


@pytest.mark.slow
def test_segments_20_and_40_agree_on_peaks():
    # anchor tension is independent of n (docs/model.md §13); the main-node tension is not (m_top)
    out = {}
    for n, dt in ((20, 2.5e-3), (40, 1.25e-3)):
        p = bj.full_system(n).replace(wind=bj.WindParams(speed_m_s=10.0))
        out[n] = sm.run(p, sm.SimConfig(dt_s=dt, duration_s=120.0, output_dt_s=0.5))
    for key in ("summary_max_anchor_tension_n", "summary_max_offset_m"):
        assert float(out[40][key]) == pytest.approx(float(out[20][key]), rel=0.01), key
