"""[mechanism] (docs/model.md §20)."""

from __future__ import annotations

from balloonjax.io.config.fields import (
    Src,
    boolean,
    number,
)
from balloonjax.studies.mechanism import MechanismConfig


def parse_mechanism(src: Src, t: dict) -> MechanismConfig:
    """[mechanism] (docs/model.md §20): the window, the match tolerance and the quasi-static fraction."""
    d = MechanismConfig()

    def fraction(key: str) -> float:
        return number(src, f"mechanism.{key}", t.get(key, getattr(d, key)), minimum=0.0, strict=True, maximum=1.0)

    return MechanismConfig(
        enabled=boolean(src, "mechanism.enabled", t.get("enabled", d.enabled)),
        window_s=number(src, "mechanism.window_s", t.get("window_s", d.window_s), minimum=0.0, strict=True),
        match_tolerance=fraction("match_tolerance"),
        quasi_static_fraction=fraction("quasi_static_fraction"),
    )
