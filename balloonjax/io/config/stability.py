"""[stability] (docs/model.md §17)."""

from __future__ import annotations

from balloonjax.io.config.fields import (
    Src,
    boolean,
    integer,
    number,
)
from balloonjax.io.config.sensitivity import param_names, steady_speeds, tornado_speeds
from balloonjax.model import params as P
from balloonjax.studies.stability import StabilityConfig
from balloonjax.studies.sweep import Axis


def parse_stability(src: Src, t: dict, axes: tuple[Axis, ...], p: P.Params) -> StabilityConfig:
    """[stability] (docs/model.md §17): about a steady wind only, so no gust or turbulence kind."""
    speeds = steady_speeds(src, "stability", t, axes)
    if p.wind.gust != "none" or p.wind.turbulence != "none":
        kinds = [k for k in (p.wind.gust, p.wind.turbulence) if k != "none"]
        src.fail("wind.kind", kinds, 'stability linearises about a steady wind: use kind = "ramp" in a stability file')
    d = StabilityConfig()
    return StabilityConfig(
        zeta_min=number(src, "stability.zeta_min", t.get("zeta_min", d.zeta_min), minimum=0.0),
        params=param_names(src, "stability", t.get("params", list(d.params)), axes, empty=True),
        modes=integer(src, "stability.modes", t.get("modes", d.modes), 1),
        tornado_speeds_m_s=tornado_speeds(src, "stability", t, speeds),
        smooth=boolean(src, "stability.smooth", t.get("smooth", d.smooth)),
    )
