"""Outputs equal those of the code before the layered architecture (commit b5114a4).

tests/data/before_refactor.json was written by that commit: the quick preset's sweep (every metric,
final cable shapes, a decimated tension history, risk classes), one simulate run and a 2 x 2
sensitivity grid. A restructuring must not change a number: 1e-10 relative (the arithmetic is the
same; only XLA's fusion choices may reorder a sum, ~1e-13).

One deliberate change: the sensitivity outputs' anchor (winch) tension was evaluated at t = 0, before
the wind ramp, so it left out half the bottom segment's aero force (3e-5 relative at 20 m/s). The
independent solver's golden values showed it (tests/test_golden.py); those fields are checked there.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from balloonjax import api
from balloonjax.solve import simulate as sm
from balloonjax.studies import sensitivity, sweep
from balloonjax.studies.sweep import Axis

ROOT = Path(__file__).resolve().parents[1]
BEFORE = json.loads((ROOT / "tests" / "data" / "before_refactor.json").read_text())
# metrics renamed since (same values): the lowest point is not the clearance limit's quantity
RENAMED = {"min_clearance_m": "min_system_height_m"}
IN_DEGREES = {"pitch_rad": "pitch_deg", "rate_rad_s": "rate_deg_s", "beta_rad": "beta_deg"}  # histories
RTOL = 1e-10


def _close(got, want, what):
    got, want = np.asarray(got, dtype=float).ravel(), np.asarray(want, dtype=float).ravel()
    assert got.shape == want.shape, what
    same_inf = np.isinf(want) & (got == want)
    np.testing.assert_allclose(
        np.where(same_inf, 0.0, got), np.where(same_inf, 0.0, want), rtol=RTOL, atol=1e-9, err_msg=what
    )


@pytest.fixture(scope="module")
def quick():
    return api.run_sweep(ROOT / "sweeps" / "quick.toml")


def test_quick_sweep_metrics_unchanged(quick):
    q = BEFORE["quick"]
    assert list(quick["status"].dims) == q["dims"]
    for d in q["dims"]:
        np.testing.assert_array_equal(quick[d].values, q["coords"][d])
    dims = q["dims"]
    for k, want in q["metrics"].items():
        k = RENAMED.get(k, k)
        _close(quick[k].transpose(*dims).values, want, k)
    _close(-quick["final_node_x_downwind_m"].transpose(*dims, "node").values, q["final_node_x_m"], "node x (upwind +)")
    _close(quick["final_node_y_m"].transpose(*dims, "node").values, q["final_node_y_m"], "node y")
    _close(
        quick["history_main_tension_n"].transpose(*dims, "time_s").values[..., ::20],
        q["history_main_tension_n"],
        "history",
    )
    np.testing.assert_array_equal(quick["risk_class"].transpose(*dims).values.ravel(), q["risk_class"])


def test_simulate_unchanged():
    s = BEFORE["simulate"]
    h = sm.scenario(**s["args"])
    for k, want in s["history"].items():
        if k in IN_DEGREES:  # an angle's history, in degrees since (the same values)
            k, want = IN_DEGREES[k], np.rad2deg(want)
        k = RENAMED.get(k.removeprefix("summary_"), k.removeprefix("summary_"))
        k = k if k in h else f"summary_{k}"
        _close(h[k], want, k)


@pytest.mark.slow  # the sensitivity command's values are checked against central differences by default
def test_sensitivity_unchanged():
    s = BEFORE["sensitivity"]
    cfg = api.load(ROOT / "sweeps" / "sensitivity.toml")
    spec = cfg.sweep
    spec = dataclasses.replace(
        spec, axes=(Axis("wind.speed_m_s", tuple(s["speeds"])), Axis("wind.vertical_m_s", tuple(s["verticals"])))
    )
    ds = sensitivity.sensitivity_dataset(spec, cfg.sensitivity)
    assert list(ds["parameter"].values) == s["parameters"]
    fixed = ("steady_anchor_tension_n", "grad_anchor_tension_n", "elasticity_anchor_tension")
    old_names = {sensitivity.elasticity_name(o): f"elasticity_{o}" for o in sensitivity.OUTPUTS}  # had a unit suffix
    for k in ds.data_vars:
        if k not in fixed:
            _close(ds[k].values, s[old_names.get(k, k)], k)
    # the corrected winch reaction differs from the old by half the bottom segment's aero force only
    old = np.asarray(s["steady_anchor_tension_n"]).reshape(ds["steady_anchor_tension_n"].shape)
    rel = np.abs(ds["steady_anchor_tension_n"].values / old - 1.0)
    assert np.all(rel < 1e-4) and rel[1, 0] > 1e-7  # 12 m/s, no vertical wind: a visible change


def test_quick_preset_axes_are_the_legacy_wind_axes(quick):
    # the [wind] keys of the original sweep files are aliases of these paths
    spec = api.load(ROOT / "sweeps" / "quick.toml").sweep
    assert [a.path for a in spec.axes] == ["wind.speed_m_s", "wind.ramp_s", "wind.vertical_m_s"]
    assert quick["speed_m_s"].attrs["parameter_path"] == "wind.speed_m_s"
    assert sweep.grid(spec).shape == (15, 3)
