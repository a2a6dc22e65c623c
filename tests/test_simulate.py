"""One scenario's entry points: run / scenario outputs, the pre-flight checks, status codes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.errors import ParameterError, SimulationError
from balloonjax.model.params import replace_paths
from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm

CFG = sm.SimConfig(dt_s=0.01, duration_s=6.0, output_dt_s=0.5)


@pytest.fixture(scope="module")
def windy():
    p = bj.full_system(4)
    return replace_paths(p, {"wind.speed_m_s": 8.0, "wind.start_s": 1.0, "wind.ramp_s": 2.0})


def test_run_returns_float64_histories_on_the_output_grid(windy):
    out = sm.run(windy, CFG)
    np.testing.assert_array_equal(out["time_s"], np.arange(13) * 0.5)
    for k, v in out.items():
        flag = k.startswith("summary_any") or k == "summary_inaccurate"
        assert v.dtype == (np.bool_ if flag else np.float64) or k == "status", k
    assert int(out["status"]) == sm.Status.OK
    # the running summary sees every step, the history every 50th: the peak is at least the sampled max
    assert out["summary_max_main_tension_n"] >= out["main_tension_n"].max()
    assert out["summary_max_main_tension_n"] < 1.2 * out["main_tension_n"].max()
    # before the ramp the wind is zero and the balloon sits at its windless equilibrium
    assert out["wind_x_m_s"][0] == 0.0 and out["wind_x_m_s"][-1] == pytest.approx(8.0)
    assert out["knot_y_m"][0] == pytest.approx(float(equilibrium.windless_heights_m(windy)[-1]), rel=1e-12)


def test_scenario_is_run_on_the_preset(windy):
    a = sm.scenario(
        "full", wind_m_s=8.0, start_s=1.0, ramp_s=2.0, duration_s=6.0, n_segments=4, dt_s=0.01, output_dt_s=0.5
    )
    b = sm.run(windy, CFG)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_unstable_step_and_float32_state_are_refused(windy):
    limit = sm.max_stable_dt_s(windy.cable)
    with pytest.raises(SimulationError, match="stability limit"):
        sm.run(windy, sm.SimConfig(dt_s=1.01 * limit, duration_s=1.0, output_dt_s=1.01 * limit))
    y0 = equilibrium.windless_state(windy)
    y32 = y0.replace(pitch_rad=jnp.asarray(y0.pitch_rad, jnp.float32))
    with pytest.raises(SimulationError, match="float64"):
        sm.run(windy, CFG, y32)
    with pytest.raises(SimulationError, match="output_dt_s"):
        sm.SimConfig(dt_s=0.1, duration_s=1.0, output_dt_s=0.05)
    with pytest.raises(SimulationError, match=r"output_dt_s = 0.25: .* whole multiple .* \(nearest: 0.2\)"):
        sm.SimConfig(dt_s=0.1, duration_s=1.0, output_dt_s=0.25)  # was rounded silently
    assert sm.SimConfig(dt_s=0.1, duration_s=1.0, output_dt_s=0.3).save_every == 3  # 0.3 / 0.1 = 2.9999...


def _summary(nonfinite, runaway):
    return sm._initial_summary().replace(first_nonfinite_s=jnp.asarray(nonfinite), first_runaway_s=jnp.asarray(runaway))


def test_status_code_precedence():
    inf = float("inf")
    assert int(sm.status_code(_summary(inf, inf))) == sm.Status.OK
    assert int(sm.status_code(_summary(inf, 3.0))) == sm.Status.DIVERGED
    assert int(sm.status_code(_summary(5.0, 3.0))) == sm.Status.NAN  # non-finite wins
    assert sm.Status.describe() == "0 ok, 1 nan, 2 diverged, 3 inaccurate"


def test_runaway_scenario_is_flagged_with_its_time(windy):
    # 3000 m/s: far outside the model's range, which the boundary refuses; traced (as inside a
    # sweep) it passes, and the monitor must flag the blow-up
    with pytest.raises(ParameterError, match="<= 50 m/s"):
        replace_paths(windy, {"wind.speed_m_s": 3000.0})
    s = jax.jit(lambda u: sm.simulate(replace_paths(windy, {"wind.speed_m_s": u}), CFG)[1])(3000.0)
    assert int(sm.status_code(s)) in (sm.Status.NAN, sm.Status.DIVERGED)
    first = min(float(s.first_nonfinite_s), float(s.first_runaway_s))
    assert 1.0 < first < 6.0  # after the ramp starts at 1 s


def test_python_api_refuses_bad_input_with_the_cli_errors(tmp_path):
    from balloonjax import api
    from balloonjax.errors import ConfigError

    with pytest.raises(ParameterError, match="wind_m_s = 'strong': must be a number"):
        sm.scenario(wind_m_s="strong")
    with pytest.raises(ParameterError, match="WindParams.vertical_m_s = 'up': must be a number"):
        bj.WindParams(vertical_m_s="up")
    cfg = api.load({"system": {"preset": "full", "segments": 4}, "wind": {"speed_m_s": [5.0, 10.0]}})
    assert cfg.sweep.n_scenarios == 2 and cfg.source == "<dict>"  # the parsed tables of a sweep file
    with pytest.raises(ConfigError, match="must be a path to a sweep file"):
        api.load(42)
    for bad in (-1, 0, "5", 2.5):
        with pytest.raises(ConfigError, match="chunk = .*: must be an integer >= 1"):
            api.run_sweep(cfg, chunk=bad)
