"""How results are labelled, in one place: dimension names of axes, units from name suffixes, provenance."""

from __future__ import annotations

import importlib.metadata as md
import json

import numpy as np

# name suffix -> unit (the house naming: speed_m_s, ramp_rate_m_s2, pitch_rad, tension_n, ...)
UNIT_SUFFIXES = (
    ("_m_s2", "m/s^2"),
    ("_m_s", "m/s"),
    ("_rad_s", "rad/s"),
    ("_deg_s", "deg/s"),
    ("_rad", "rad"),
    ("_deg", "deg"),
    ("_kg_m3", "kg/m^3"),
    ("_kg_m2", "kg m^2"),
    ("_kg_m", "kg/m"),
    ("_kg", "kg"),
    ("_m3", "m^3"),
    ("_m2", "m^2"),
    ("_pa", "Pa"),
    ("_n", "N"),
    ("_m", "m"),
    ("_s", "s"),
)
PACKAGES = ("balloonjax", "jax", "jaxlib", "numpy", "optimistix", "xarray", "scipy")


def unit(name: str) -> str:
    """Unit of a quantity from its name's suffix ("1" when it has none: dimensionless)."""
    for suffix, u in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return u
    return "1"


def quantity(name: str) -> str:
    """A name without its unit suffix ("main_tension_n" -> "main_tension")."""
    for suffix, _ in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def axis_label(name: str) -> str:
    """Readable axis label with the unit: "speed_m_s" -> "speed [m/s]"."""
    u = unit(name)
    words = quantity(name).replace("_", " ")
    return words if u == "1" else f"{words} [{u}]"


def dim_name(path: str) -> str:
    """Dataset dimension of an axis: a wind field by its own name (``speed_m_s``, the names the sweep
    files and results always used), any other field as ``section_field`` (``balloon_ref_area_m2``)."""
    section, field = path.split(".", 1)
    field = field.replace("[", "_").replace("]", "")
    return field if section == "wind" else f"{section}_{field}"


def sample_name(path: str) -> str:
    """The coordinate holding a Latin-hypercube assumption's value per sample: ``sample_<dim name>``."""
    return f"sample_{dim_name(path)}"


def coord(name: str, values) -> tuple:
    return (name, np.asarray(values), {"units": unit(name)})


def axis_coord(path: str, values) -> tuple:
    """Coordinate of a sweep axis: its dimension name, values, units and the parameter path it sets."""
    name = dim_name(path)
    return (name, np.asarray(values, dtype=float), {"units": unit(path.split("[")[0]), "parameter_path": path})


def variable(dims, values, name: str, description: str) -> tuple:
    return (list(dims), values, {"units": unit(name), "description": description})


def versions() -> dict[str, str]:
    out = {}
    for pkg in PACKAGES:
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "missing"
    return out


def provenance() -> dict[str, str]:
    """Attributes every result file carries: package versions."""
    v = versions()
    return {"versions": json.dumps(v), "balloonjax_version": v["balloonjax"]}


def flat_columns(ds, dims, names) -> dict[str, np.ndarray]:
    """The grid ``dims`` of ``ds`` flattened in C order: each dim's coordinate per cell, then each of
    ``names`` (variables on exactly those dims, in any stored order) per cell, as host arrays."""
    grid = np.meshgrid(*(np.asarray(ds[d].values) for d in dims), indexing="ij")
    cols = {d: g.ravel() for d, g in zip(dims, grid, strict=True)}
    cols.update({k: np.asarray(ds[k].transpose(*dims).values).ravel() for k in names})
    return cols


def selection(ds, sel: dict, empty: str = "all") -> str:
    """``axis=value, ...`` of a scenario or condition, without the axes of one value (``empty`` when
    none is left)."""
    return ", ".join(f"{k}={v:g}" for k, v in sel.items() if ds.sizes.get(k, 2) > 1) or empty


def flag_names(codes, attrs: dict) -> np.ndarray:
    """The CF flag names (``flag_meanings``) of integer ``codes`` of a variable with ``attrs``."""
    meanings = np.array(attrs["flag_meanings"].split())
    return meanings[np.searchsorted(np.asarray(attrs["flag_values"]), np.asarray(codes))]
