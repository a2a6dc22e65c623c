"""[integration] and the step-level [metrics] keys (snap window and factor): the run's SimConfig."""

from __future__ import annotations

from balloonjax.errors import SimulationError
from balloonjax.io.config.fields import Src, choice, integer, number, toml_keys
from balloonjax.model import params as P
from balloonjax.solve import simulate as S
from balloonjax.solve.simulate import DEFAULT_DT_S, SimConfig


def parse_integration(src: Src, data: dict, system: str, p: P.Params) -> SimConfig:
    """The step, span, stride and integrator of [integration], the snap detector of [metrics]; an RK4
    step past its limit goes to ``src.step`` (refused, or kept for a steady study)."""
    it = data.get("integration", {})
    method = choice(src, "integration.method", it.get("method", SimConfig.method), S.METHODS)
    dt = number(src, "integration.dt_s", it.get("dt_s", DEFAULT_DT_S[system]), minimum=0, strict=True)
    problem = S.step_limit_problem(p.cable, dt) if method == "rk4" else None  # the implicit step has none (§19)
    if problem:
        src.step("integration.dt_s", dt, toml_keys(problem))
    duration = number(src, "integration.duration_s", it.get("duration_s", 300.0), minimum=0, strict=True)
    out_dt = number(src, "integration.output_dt_s", it.get("output_dt_s", 0.5), minimum=0, strict=True)
    if out_dt < dt:
        src.fail("integration.output_dt_s", out_dt, f"must be >= dt_s = {dt:g}")
    if out_dt > duration / 4:
        src.fail("integration.output_dt_s", out_dt, f"must be <= duration_s / 4 = {duration / 4:g}")
    if duration / dt > 5e7:
        src.fail("integration.duration_s", duration, f"{duration / dt:.3g} steps of dt_s: must be <= 5e7")
    unroll = integer(src, "integration.unroll", it.get("unroll", 1), 1)
    implicit = {
        "method": method,
        "tolerance": number(
            src, "integration.tolerance", it.get("tolerance", SimConfig.tolerance), minimum=0, strict=True
        ),
        **{
            k: integer(src, f"integration.{k}", it.get(k, getattr(SimConfig, k)), 1)
            for k in ("newton_iterations", "jacobian_every")
        },
    }
    m = data.get("metrics", {})
    snap = {
        k: number(src, f"metrics.{k}", m.get(k, getattr(SimConfig, k)), minimum=0, strict=True)
        for k in ("snap_window_s", "snap_factor")
    }
    if snap["snap_window_s"] < 2 * dt:
        src.fail("metrics.snap_window_s", snap["snap_window_s"], f"must be >= 2 dt_s = {2 * dt:g} to hold a snap")
    try:  # SimConfig holds the rules between its fields (a whole number of steps per frame)
        sim = SimConfig(dt_s=dt, duration_s=duration, output_dt_s=out_dt, unroll=unroll, **snap, **implicit)
    except SimulationError as e:
        src.fail("integration.output_dt_s", out_dt, str(e).split(": ", 1)[1])
    return sim
