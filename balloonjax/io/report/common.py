"""Text shared by the reports: a scenario's axis=value label, a utilisation as its class reads it."""

from __future__ import annotations

from balloonjax.studies import labels


def selection_label(ds, sel: dict) -> str:
    return labels.selection(ds, sel)


def utilisation_text(u: float, thresholds: tuple[float, ...]) -> str:
    """u with two decimals, or as many more as it takes to sit on the same side of every class threshold
    as u itself (0.7996 below a caution threshold of 0.8 reads 0.7996, not 0.80)."""
    for digits in range(2, 10):
        text = f"{u:.{digits}f}"
        if all((float(text) >= th) == (u >= th) for th in thresholds):
            return text
    return repr(float(u))
