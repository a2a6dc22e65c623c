"""[risk]: the limits a scenario is judged by, checked against what the system does without wind."""

from __future__ import annotations

from balloonjax.io.config.fields import Src, boolean, number
from balloonjax.io.config.system import lift_and_cable_weight_n
from balloonjax.model import params as P
from balloonjax.studies.risk import RiskLimits


def parse_risk(src: Src, r: dict, variants: list[tuple[str, P.Params]], h0: float) -> RiskLimits:
    """[risk]; a minimum tension at or above any variant's windless anchor tension, or a clearance at or
    above the windless knot height ``h0`` [m], would make every scenario unsafe: refused."""
    bounds = {
        "breaking_load_n": {"minimum": 0, "strict": True},
        "safety_factor": {"minimum": 1.0},
        "min_clearance_m": {"minimum": 0, "strict": True},
        "max_offset_m": {"minimum": 0, "strict": True},
        "max_pitch_excursion_deg": {"minimum": 0, "strict": True, "maximum": 180},
        "caution_fraction": {"minimum": 0, "strict": True, "maximum": 1.0},
        "seed_quantile": {"minimum": 0, "strict": True, "maximum": 1.0},
        "min_tension_n": {"minimum": 0},
    }
    risk = RiskLimits(
        **{k: number(src, f"risk.{k}", r.get(k, getattr(RiskLimits, k)), **b) for k, b in bounds.items()},
        slack_limit=boolean(src, "risk.slack_limit", r.get("slack_limit", RiskLimits.slack_limit)),
    )
    for where, q in variants if risk.slack_limit else ():
        lift, cable_n = lift_and_cable_weight_n(q)
        anchor0 = lift - cable_n
        if risk.min_tension_n >= anchor0:
            src.fail(
                "risk.min_tension_n",
                risk.min_tension_n,
                f"must be below the windless anchor tension {anchor0:.0f} N (net lift - cable weight"
                f"{'; ' + where if where else ''}): at or above it every scenario is unsafe",
            )
    if risk.min_clearance_m >= h0:
        src.fail(
            "risk.min_clearance_m",
            risk.min_clearance_m,
            f"must be below the windless knot height {h0:.1f} m: it is the lowest allowed knot height, "
            "so at or above it every scenario is unsafe",
        )
    return risk
