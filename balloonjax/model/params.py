"""Frozen parameter pytrees and the paper's two presets (Tables 3 and 4).

Every value the paper gives is carried exactly; every value it omits is marked
``ASSUMPTION`` with its source (a docs/model.md section) and is a field the user can
override with :func:`dataclasses.replace` or the ``overrides`` of the presets.

Invalid concrete values raise :class:`ParameterError` at construction, naming the
field. Values that are JAX tracers (inside ``jit``/``vmap``/``grad``) are not checked:
the boundary already did.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax.errors import ParameterError
from balloonjax.model.constants import G_M_S2, MAX_WIND_M_S
from balloonjax.model.tree import ArrayLike, data_fields, pytree

__all__ = [
    "ParameterError",
    "BalloonParams",
    "CableParams",
    "AeroParams",
    "WindParams",
    "Options",
    "Params",
    "scaled_system",
    "full_system",
    "windless_cable_length_m",
    "net_lift_n",
    "check_path",
    "get_path",
    "replace_paths",
    "data_paths",
    "N_POLY",
]

N_POLY = 8  # polynomial coefficient slots a0..a7 (Table 1 has at most 8)

# Table 1 (paper): polynomial coefficients, variable = angle of attack in degrees (docs/model.md §3).
TABLE1_CL = (-0.01738, 0.02925, 4.082e-5, -2.148e-6, -2.507e-9, 5.951e-11, 3.765e-14, -6.211e-16)
TABLE1_CD = (-0.02959, 3.02e-4, 1.169e-4, 1.041e-7, -7.532e-9, -4.566e-12, 1.236e-13, 0.0)
TABLE1_CM = (7.619e-3, -4.99e-3, -2.246e-5, -3.623e-7, 8.454e-10, 1.641e-11, 0.0, 0.0)


def _is_concrete(value: Any) -> bool:
    if isinstance(value, (jax.core.Tracer, bool, np.bool_)):
        return False
    return isinstance(value, (int, float, tuple, list, np.floating, np.integer, np.ndarray, jax.Array))


def _check(cls_name: str, name: str, value: Any, ok, allowed: str) -> None:
    """Raise ParameterError unless ``ok(value)`` holds for a concrete ``value``."""
    if isinstance(value, (str, bytes)):
        raise ParameterError(f"{cls_name}.{name} = {value!r}: must be a number")
    if not _is_concrete(value):
        return
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{cls_name}.{name} = {_fmt(value)}: must be finite")
    if not np.all(ok(arr)):
        raise ParameterError(f"{cls_name}.{name} = {_fmt(value)}: must be {allowed}")


SEED_LIMIT = 2**32  # turbulence seeds are whole numbers below this (a 32-bit PRNG key)


def _seed(x):
    return (x >= 0) & (x < SEED_LIMIT) & (x == np.floor(x))


def vertical_turbulence_intensity(vertical_intensity, vertical_ratio, turbulence_intensity):
    """sigma_w / U (docs/model.md §15): vertical_intensity + vertical_ratio x turbulence_intensity."""
    return vertical_intensity + vertical_ratio * turbulence_intensity


def _fmt(value: Any) -> str:
    arr = np.asarray(value)
    return repr(float(arr)) if arr.ndim == 0 else np.array2string(arr, precision=6)


def _positive(x):
    return x > 0


def _nonneg(x):
    return x >= 0


@pytree
class BalloonParams:
    """Rigid balloon (paper Sec. 2.1, Tables 3-4). Body axes: x_b to the nose, y_b up (docs/model.md §1).

    Vectors are body-axis positions relative to the body centre O, shape (2,) [m].
    """

    volume_m3: ArrayLike
    length_m: ArrayLike
    mass_kg: ArrayLike  # m_ball: skin + payload, without the lifting gas
    r_g_m: ArrayLike  # centre of mass of m_ball
    r_b_m: ArrayLike  # centre of buoyancy
    r_t_m: ArrayLike  # main tether point P (sign-fixed, docs/model.md §1)
    rho_air_kg_m3: ArrayLike
    rho_gas_kg_m3: ArrayLike
    # ASSUMPTION (docs/model.md §3): reference area S = V_b^(2/3).
    ref_area_m2: ArrayLike
    # ASSUMPTION (docs/model.md §6): envelope share of m_ball (thin shell at O), rest a payload point mass.
    envelope_mass_fraction: ArrayLike = 0.5
    # ASSUMPTION (docs/model.md §6): gas moves rigidly with the hull (1.0); ideal-fluid value ~0.67.
    gas_inertia_factor: ArrayLike = 1.0
    # ASSUMPTION (docs/model.md §4): inverted-Y tail, fin root/tip radius, chord, axial station.
    fin_root_m: ArrayLike = 3.40
    fin_tip_m: ArrayLike = 8.50
    fin_chord_m: ArrayLike = 7.00
    fin_x_m: ArrayLike = -13.7
    # ASSUMPTION (docs/model.md §5): scale on the strip-theory fin added mass.
    fin_added_mass_scale: ArrayLike = 1.0
    # ASSUMPTION (docs/model.md §7): branch-cable attachment points P1 (head), P2 (tail).
    r_p1_m: ArrayLike = None
    r_p2_m: ArrayLike = None

    def __post_init__(self):
        n = "BalloonParams"
        if (self.r_p1_m is None or self.r_p2_m is None) and _is_concrete(self.volume_m3):
            p1, p2 = _branch_points(float(self.volume_m3), float(self.length_m))
            object.__setattr__(self, "r_p1_m", np.array(p1) if self.r_p1_m is None else self.r_p1_m)
            object.__setattr__(self, "r_p2_m", np.array(p2) if self.r_p2_m is None else self.r_p2_m)
        for f in ("volume_m3", "length_m", "mass_kg", "rho_air_kg_m3", "ref_area_m2", "fin_chord_m", "fin_tip_m"):
            _check(n, f, getattr(self, f), _positive, "> 0")
        for f in ("rho_gas_kg_m3", "gas_inertia_factor", "fin_added_mass_scale", "fin_root_m"):
            _check(n, f, getattr(self, f), _nonneg, ">= 0")
        _check(n, "envelope_mass_fraction", self.envelope_mass_fraction, lambda x: (x >= 0) & (x < 1), "in [0, 1)")
        for f in ("r_g_m", "r_b_m", "r_t_m", "r_p1_m", "r_p2_m", "fin_x_m"):
            _check(n, f, getattr(self, f), lambda x: np.ones_like(x, bool), "finite")
        if _is_concrete(self.rho_gas_kg_m3) and _is_concrete(self.rho_air_kg_m3):
            if np.any(np.asarray(self.rho_gas_kg_m3) >= np.asarray(self.rho_air_kg_m3)):
                raise ParameterError(
                    f"{n}.rho_gas_kg_m3 = {_fmt(self.rho_gas_kg_m3)}: must be < rho_air_kg_m3 "
                    f"= {_fmt(self.rho_air_kg_m3)} (gas heavier than air gives no lift)"
                )
        if _is_concrete(self.fin_root_m) and _is_concrete(self.fin_tip_m):
            if np.any(np.asarray(self.fin_root_m) >= np.asarray(self.fin_tip_m)):
                raise ParameterError(f"{n}.fin_root_m = {_fmt(self.fin_root_m)}: must be < fin_tip_m")
        if _is_concrete(self.volume_m3) and _is_concrete(self.length_m):
            a = np.asarray(self.length_m) / 2
            if np.any(3 * np.asarray(self.volume_m3) / (4 * np.pi * a) >= a**2):
                raise ParameterError(
                    f"{n}.volume_m3 = {_fmt(self.volume_m3)}: must be below a sphere of diameter "
                    f"length_m (the hull is a prolate spheroid, docs/model.md §5)"
                )


@pytree(meta=("n_segments",))
class CableParams:
    """Lumped-mass main tether (paper Sec. 2.2): unstretched length, linear density, diameter, E."""

    length_m: ArrayLike
    mass_per_length_kg_m: ArrayLike
    diameter_m: ArrayLike
    youngs_modulus_pa: ArrayLike
    # ASSUMPTION (docs/model.md §8): the tether's damping. Kelvin-Voigt T = EA (eps + tau eps_dot) with
    # the material's retardation time tau [s] (mesh-independent: mode k damped by zeta = omega_k tau / 2),
    # plus an optional numerical damping of ratio zeta_h on the highest discrete axial mode only.
    retardation_time_s: ArrayLike = 0.0
    high_mode_damping_ratio: ArrayLike = 0.1
    n_segments: int = 20

    def __post_init__(self):
        n = "CableParams"
        for f in ("length_m", "mass_per_length_kg_m", "diameter_m", "youngs_modulus_pa"):
            _check(n, f, getattr(self, f), _positive, "> 0")
        for f in ("retardation_time_s", "high_mode_damping_ratio"):
            _check(n, f, getattr(self, f), _nonneg, ">= 0")
        seg = self.n_segments
        if not isinstance(seg, (int, np.integer)) or isinstance(seg, bool) or seg < 1:
            raise ParameterError(f"CableParams.n_segments = {seg!r}: must be an integer >= 1")

    @property
    def ea_n(self):
        """Axial stiffness EA [N], A = pi d^2 / 4."""
        return self.youngs_modulus_pa * math.pi * self.diameter_m**2 / 4


@pytree
class AeroParams:
    """Balloon and cable aerodynamics (eqs 12-15, 24).

    ``cl``, ``cd``, ``cm``: Table 1 coefficients a0..a7, shape (8,), variable alpha in degrees,
    body-axis normal/axial force reading (docs/model.md §3). ``*_scale`` multiply the coefficient.
    """

    cl: ArrayLike = TABLE1_CL
    cd: ArrayLike = TABLE1_CD
    cm: ArrayLike = TABLE1_CM
    cl_scale: ArrayLike = 1.0
    cd_scale: ArrayLike = 1.0
    cm_scale: ArrayLike = 1.0
    rate_factor: ArrayLike = 1.8  # eq 15's factor 1.8 (docs/model.md §4)
    # ASSUMPTION (docs/model.md §4): tail lift-curve slope [1/rad], Helmbold for AR ~ 1.26.
    tail_lift_slope_rad: ArrayLike = 1.82
    cable_normal_cd: ArrayLike = 1.1  # eq 24 C_Dbasic
    cable_friction_cd: ArrayLike = 0.022  # eq 24 C_Df

    def __post_init__(self):
        n = "AeroParams"
        for f in ("cl", "cd", "cm"):
            v = getattr(self, f)
            if _is_concrete(v) and np.shape(v)[-1:] != (N_POLY,):
                raise ParameterError(f"{n}.{f}: must have {N_POLY} coefficients a0..a7, got {np.shape(v)}")
            if isinstance(v, (tuple, list)):
                object.__setattr__(self, f, np.asarray(v, dtype=float))
            _check(n, f, v, lambda x: np.ones_like(x, bool), "finite")
        for f in ("rate_factor", "tail_lift_slope_rad", "cable_normal_cd", "cable_friction_cd"):
            _check(n, f, getattr(self, f), _nonneg, ">= 0")
        for f in ("cl_scale", "cd_scale", "cm_scale"):
            _check(n, f, getattr(self, f), lambda x: np.ones_like(x, bool), "finite")


GUSTS = ("none", "1-cosine", "iec-eog")  # discrete gust shapes (docs/model.md §15)
TURBULENCE = ("none", "dryden", "von-karman")
COHERENCES = ("frozen", "davenport", "iec")
SHEARS = ("power", "log")  # mean-wind profiles over height (docs/model.md §10)


@pytree(meta=("smooth_ramp", "shear", "gust", "turbulence", "coherence", "turbulence_dt_s"))
class WindParams:
    """One wind scenario (docs/model.md §10, §15): a mean wind ramped in, a discrete gust and
    turbulence on top; x upwind, so the mean is W(t) = (-speed r(t) s(y), vertical r(t)).

    speed_m_s >= 0 blows toward -x (downwind); vertical_m_s > 0 updraft, < 0 downdraft.
    r(t) = clip((t - start_s)/ramp_s, 0, 1), or a C1 smoothstep when ``smooth_ramp``.
    ``shear`` "power": s(y) = (max(y, 1)/ref_height_m)^p with p = ``shear_exponent`` (0: uniform, the
    paper); "log": s(y) = ln(max(y, 1, z0)/z0) / ln(ref_height_m/z0) with z0 = ``roughness_m``.
    ``gust`` ("1-cosine" or IEC's "iec-eog") adds gust_speed_m_s (downwind) and gust_vertical_m_s (up)
    times its shape over [gust_start_s, + duration], the duration gust_length_m / speed when that is
    > 0, else gust_duration_s; uniform in height. ``turbulence`` ("dryden" or "von-karman") adds a
    field of intensities sigma_u / speed = turbulence_intensity and sigma_w / speed = vertical_intensity
    + vertical_ratio turbulence_intensity (give one of the two: a ratio follows an intensity axis) and
    length scales length_u_m, length_w_m,
    drawn from ``turbulence_seed`` at each cable segment's and the hull's windless height, coherent
    between them by ``coherence`` (coherence_decay, coherence_length_m), on a time grid of
    ``turbulence_dt_s``; it ramps in with r(t).
    """

    speed_m_s: ArrayLike = 0.0
    vertical_m_s: ArrayLike = 0.0
    start_s: ArrayLike = 10.0
    ramp_s: ArrayLike = 10.0
    shear_exponent: ArrayLike = 0.0
    ref_height_m: ArrayLike = 1000.0
    roughness_m: ArrayLike = 0.03  # open flat terrain (WMO / Eurocode category II: z0 = 0.03-0.05 m)
    gust_speed_m_s: ArrayLike = 0.0
    gust_vertical_m_s: ArrayLike = 0.0
    gust_start_s: ArrayLike = 30.0
    gust_duration_s: ArrayLike = 10.5  # IEC 61400-1's EOG period
    gust_length_m: ArrayLike = 0.0
    turbulence_intensity: ArrayLike = 0.0
    vertical_intensity: ArrayLike = 0.0
    vertical_ratio: ArrayLike = 0.0  # sigma_w / sigma_u, added to vertical_intensity (config: MIL-HDBK-1797's)
    length_u_m: ArrayLike = 533.4  # MIL-HDBK-1797 Dryden from 2000 ft: 1750 ft
    length_w_m: ArrayLike = 533.4
    turbulence_seed: ArrayLike = 0.0
    coherence_decay: ArrayLike = 12.0  # IEC 61400-1: a = 12
    coherence_length_m: ArrayLike = 340.2  # IEC 61400-1: L_c = 8.1 x 42 m
    smooth_ramp: bool = False
    shear: str = "power"
    gust: str = "none"
    turbulence: str = "none"
    coherence: str = "iec"
    turbulence_dt_s: float = 0.1

    def __post_init__(self):
        n = "WindParams"
        top = f"<= {MAX_WIND_M_S:g} m/s, the model's range (balloonjax.model.constants.MAX_WIND_M_S)"
        _check(n, "speed_m_s", self.speed_m_s, _nonneg, ">= 0 (direction is fixed: toward -x)")
        _check(n, "speed_m_s", self.speed_m_s, lambda x: x <= MAX_WIND_M_S, top)
        for f in ("vertical_m_s", "gust_speed_m_s", "gust_vertical_m_s"):
            _check(n, f, getattr(self, f), lambda x: np.abs(x) <= MAX_WIND_M_S, f"in magnitude {top}")
        for f in ("start_s", "shear_exponent", "gust_start_s", "gust_length_m"):
            _check(n, f, getattr(self, f), _nonneg, ">= 0")
        _check(n, "turbulence_seed", self.turbulence_seed, _seed, f"a whole number in [0, {SEED_LIMIT}) (a PRNG key)")
        for f in ("turbulence_intensity", "vertical_intensity"):
            _check(n, f, getattr(self, f), lambda x: (x >= 0) & (x <= 1), "in [0, 1] (sigma / mean speed)")
        _check(n, "vertical_ratio", self.vertical_ratio, _nonneg, ">= 0 (sigma_w / sigma_u)")
        sigma_w = (self.vertical_intensity, self.vertical_ratio, self.turbulence_intensity)
        if all(_is_concrete(x) for x in sigma_w):
            total = vertical_turbulence_intensity(*(np.asarray(x, dtype=float) for x in sigma_w))
            if not np.all(total <= 1):
                raise ParameterError(
                    f"{n}.vertical_ratio = {_fmt(self.vertical_ratio)}: vertical_intensity + vertical_ratio *"
                    f" turbulence_intensity = {_fmt(total)}: must be <= 1 (sigma_w / mean speed)"
                )
        for f in ("ramp_s", "ref_height_m", "gust_duration_s", "length_u_m", "length_w_m"):
            _check(n, f, getattr(self, f), _positive, "> 0")
        for f in ("coherence_decay", "coherence_length_m", "roughness_m"):
            _check(n, f, getattr(self, f), _positive, "> 0")
        _check(n, "roughness_m", self.roughness_m, lambda z: z < self.ref_height_m, "< ref_height_m")
        for f, allowed in (("shear", SHEARS), ("gust", GUSTS), ("turbulence", TURBULENCE), ("coherence", COHERENCES)):
            if getattr(self, f) not in allowed:
                raise ParameterError(f"{n}.{f} = {getattr(self, f)!r}: must be one of {', '.join(allowed)}")
        dt = self.turbulence_dt_s
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not 0 < dt < math.inf:
            raise ParameterError(f"{n}.turbulence_dt_s = {dt!r}: must be a number > 0 [s]")


@pytree(
    meta=(
        "rotation_switching",
        "smooth_switch",
        "added_mass",
        "added_mass_gyroscopic",
        "froude_krylov",
        "smooth_tension",
        "compression",
    )
)
class Options:
    """Static model switches (they set the traced program, not differentiable values).

    rotation_switching: pivot P/P1/P2 by beta (paper Sec. 2); off = knot always at R_T.
    smooth_switch: sigmoid blend of the pivots over ``switch_width_rad`` (for gradients, docs/model.md §7).
    added_mass: include eqs 18-20. added_mass_gyroscopic: keep eq 30's gyroscopic added-mass force
    terms (m_ay omega v_r, -m_ax omega u_r); off = the energy-consistent form without them (docs/model.md §17).
    froude_krylov: add rho_A V_b dW/dt (off, paper omits it).
    smooth_tension: softplus tension law for gradients near slack (docs/model.md §8).
    compression: segments carry compression, T = EA eps + eta eps_dot at every strain (a rod, not a
    tether); off for every physical run. The implicit step's Newton matrix is built with it (§19): a
    slack segment keeps its axial stiffness there, so Newton across a re-tautening does not overshoot.
    """

    switch_width_rad: ArrayLike = math.radians(1.0)
    rotation_switching: bool = True
    smooth_switch: bool = False
    added_mass: bool = True
    added_mass_gyroscopic: bool = True
    froude_krylov: bool = False
    smooth_tension: bool = False
    compression: bool = False

    def __post_init__(self):
        _check("Options", "switch_width_rad", self.switch_width_rad, _positive, "> 0")


@pytree
class Params:
    """Everything one scenario needs: the system, its aerodynamics, its wind, the switches."""

    balloon: BalloonParams
    cable: CableParams
    aero: AeroParams = AeroParams()
    wind: WindParams = WindParams()
    options: Options = Options()


def _branch_points(volume_m3: float, length_m: float) -> tuple[tuple, tuple]:
    """ASSUMPTION (docs/model.md §7): P1/P2 on the lower hull at x_b = +-a/2."""
    a = length_m / 2
    b = math.sqrt(3 * volume_m3 / (4 * math.pi * a))
    y = -b * math.sqrt(3) / 2
    return (a / 2, y), (-a / 2, y)


def _apply_overrides(obj, overrides: dict[str, Any] | None, where: str):
    if not overrides:
        return obj
    names = {f.name for f in dataclasses.fields(obj)}
    bad = sorted(set(overrides) - names)
    if bad:
        raise ParameterError(f"{where}: unknown field(s) {bad}; allowed: {sorted(names)}")
    return dataclasses.replace(obj, **overrides)


def _balloon(volume, length, mass, r_g, r_b, r_t, rho_a, fin_scale_len, overrides):
    p1, p2 = _branch_points(volume, length)
    k = fin_scale_len / 36.0  # fin geometry scaled with hull length (docs/model.md §4)
    b = BalloonParams(
        volume_m3=volume,
        length_m=length,
        mass_kg=mass,
        r_g_m=np.array(r_g),
        r_b_m=np.array(r_b),
        r_t_m=np.array(r_t),
        rho_air_kg_m3=rho_a,
        rho_gas_kg_m3=0.229,
        ref_area_m2=volume ** (2.0 / 3.0),
        fin_root_m=3.40 * k,
        fin_tip_m=8.50 * k,
        fin_chord_m=7.00 * k,
        fin_x_m=-13.7 * k,
        r_p1_m=np.array(p1),
        r_p2_m=np.array(p2),
    )
    return _apply_overrides(b, overrides, "balloon")


def scaled_system(
    cable_length_m: float = 10.0,
    n_segments: int = 5,
    *,
    balloon: dict | None = None,
    cable: dict | None = None,
    aero: dict | None = None,
    wind: dict | None = None,
) -> Params:
    """Table 3: the scaled oscillation-test system (indoor, no wind by default).

    R_T printed as (-1.085, +1.12) is sign-fixed to (+1.085, -1.12) (docs/model.md §1: the printed value
    puts the knot above the envelope and has no stable trim).
    """
    b = _balloon(9.4, 5.6, 5.614, (-0.613, -0.367), (0.0, 0.0), (1.085, -1.12), 1.204, 5.6, balloon)
    c = _apply_overrides(
        CableParams(
            length_m=cable_length_m,
            mass_per_length_kg_m=5.9e-3,
            diameter_m=3e-3,
            youngs_modulus_pa=100e9,
            n_segments=n_segments,
        ),
        cable,
        "cable",
    )
    return Params(
        balloon=b,
        cable=c,
        aero=_apply_overrides(AeroParams(), aero, "aero"),
        wind=_apply_overrides(WindParams(speed_m_s=0.0), wind, "wind"),
    )


def full_system(
    n_segments: int = 20,
    *,
    knot_height_m: float = 1000.0,
    balloon: dict | None = None,
    cable: dict | None = None,
    aero: dict | None = None,
    wind: dict | None = None,
) -> Params:
    """Table 4: the full system stationed at 1 km.

    R_T printed as (1.956, +12.22) is sign-fixed to (1.956, -12.22) (docs/model.md §1). The cable's
    unstretched length defaults to the value that puts the windless knot at ``knot_height_m``
    (docs/model.md §11: 998.3455 m for 1 km); a ``cable={"length_m": ...}`` override wins.
    """
    b = _balloon(2439.0, 36.0, 643.4, (-2.754, -3.08), (0.4, 0.973), (1.956, -12.22), 1.112, 36.0, balloon)
    c = CableParams(
        length_m=1000.0, mass_per_length_kg_m=0.095, diameter_m=10.5e-3, youngs_modulus_pa=100e9, n_segments=n_segments
    )
    c = _apply_overrides(c, {k: v for k, v in (cable or {}).items() if k != "length_m"}, "cable")
    if cable and "length_m" in cable:
        c = dataclasses.replace(c, length_m=cable["length_m"])
    else:
        c = dataclasses.replace(c, length_m=windless_cable_length_m(b, c, knot_height_m))
    return Params(
        balloon=b,
        cable=c,
        aero=_apply_overrides(AeroParams(), aero, "aero"),
        wind=_apply_overrides(WindParams(), wind, "wind"),
    )


def lifted_mass_kg(b: BalloonParams):
    """Air displaced minus lifting gas, (rho_A - rho_b) V_b [kg]: buoyancy / g net of the gas weight
    (eq 8; the gas weight is inside the buoyancy, docs/model.md §2)."""
    return (b.rho_air_kg_m3 - b.rho_gas_kg_m3) * b.volume_m3


def buoyancy_n(b: BalloonParams):
    """Net buoyancy (rho_A - rho_b) g V_b [N] (eq 8)."""
    return lifted_mass_kg(b) * G_M_S2


def net_lift_n(b: BalloonParams):
    """Buoyancy minus balloon weight, (rho_A - rho_b) g V_b - m_ball g [N] (eqs 6, 8)."""
    return buoyancy_n(b) - b.mass_kg * G_M_S2


def windless_cable_length_m(b: BalloonParams, c: CableParams, knot_height_m: float) -> float:
    """Unstretched L0 whose windless stretched length is ``knot_height_m`` (docs/model.md §11).

    Sum of stretched segment lengths = L0 + L0 (N - rho_c g L0 / 2) / EA, for any n (the top
    half-segment carried by the balloon and the per-node weights add up to exactly this), so L0
    is the smaller root of a quadratic.
    """
    nl = float(net_lift_n(b))
    ea = float(c.ea_n)
    w = float(c.mass_per_length_kg_m) * G_M_S2
    qa, qb = w / (2 * ea), 1 + nl / ea
    if nl - w * knot_height_m <= 0:
        raise ParameterError(
            f"knot_height_m = {knot_height_m}: net lift {nl:.1f} N cannot hold {w * knot_height_m:.1f} N of cable"
        )
    return float((qb - math.sqrt(qb * qb - 4 * qa * knot_height_m)) / (2 * qa))


PRESETS = {"full": full_system, "scaled": scaled_system}
DEFAULT_SEGMENTS = {"full": 20, "scaled": 5}


def preset(name: str, n_segments: int | None = None, **overrides) -> Params:
    """Build a named preset ("full": Table 4, "scaled": Table 3) with optional section overrides."""
    if name not in PRESETS:
        raise ParameterError(f"system = {name!r}: must be one of {sorted(PRESETS)}")
    n = DEFAULT_SEGMENTS[name] if n_segments is None else n_segments
    if name == "scaled":
        return scaled_system(n_segments=n, **overrides)
    return full_system(n, **overrides)


# ---- field paths: "section.field" or "section.field[k]" --------------------------------------

SECTIONS = ("balloon", "cable", "aero", "wind", "options")


def _parse_path(path: str) -> tuple[str, str, int | None]:
    if not isinstance(path, str) or path.count(".") != 1:
        raise ParameterError(f"parameter path {path!r}: must be 'section.field' (sections: {', '.join(SECTIONS)})")
    section, field = path.split(".")
    index = None
    if field.endswith("]") and "[" in field:
        field, k = field[:-1].split("[", 1)
        if not k.isdigit():
            raise ParameterError(f"parameter path {path!r}: the index in [] must be a non-negative integer")
        index = int(k)
    return section, field, index


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, sorted(options), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def data_paths(p: Params) -> tuple[str, ...]:
    """Every field of ``p`` a sweep axis or a gradient may address (leaf fields, not static switches)."""
    return tuple(f"{s}.{n}" for s in SECTIONS for n in data_fields(getattr(p, s)))


def check_path(p: Params, path: str) -> None:
    """Raise ParameterError naming the allowed fields (with "did you mean") unless ``path`` addresses a
    scalar leaf of ``p``: 'section.field', or 'section.field[k]' for a coefficient vector."""
    section, field, index = _parse_path(path)
    if section not in SECTIONS:
        raise ParameterError(f"parameter path {path!r}: unknown section {section!r}{_suggest(section, SECTIONS)}")
    sub = getattr(p, section)
    names = [f.name for f in dataclasses.fields(sub)]
    if field not in names:
        allowed = ", ".join(f"{section}.{n}" for n in data_fields(sub))
        raise ParameterError(f"parameter path {path!r}: unknown field{_suggest(field, names)} (allowed: {allowed})")
    if field not in data_fields(sub):
        raise ParameterError(
            f"parameter path {path!r}: a static switch (it sets the compiled program); run one sweep per value"
        )
    shape = np.shape(getattr(sub, field))
    if index is None and shape != ():
        raise ParameterError(f"parameter path {path!r}: has shape {shape}; address one entry as {path}[k]")
    if index is not None and (len(shape) != 1 or index >= shape[0]):
        raise ParameterError(f"parameter path {path!r}: index out of range for shape {shape}")


def get_path(p: Params, path: str):
    """Value of the field at ``path`` (see :func:`check_path`)."""
    section, field, index = _parse_path(path)
    value = getattr(getattr(p, section), field)
    return value if index is None else jnp.asarray(value)[index]


def replace_paths(p: Params, changes: Mapping[str, ArrayLike]) -> Params:
    """``p`` with the fields at the given paths set (traceable: values may be tracers). Only the named
    fields change; defaults derived from others at construction (reference area from the volume,
    branch points, the cable length for a knot height) are not recomputed."""
    by_section: dict[str, dict[str, Any]] = {}
    for path, value in changes.items():
        section, field, index = _parse_path(path)
        fields = by_section.setdefault(section, {})
        if index is not None:
            base = fields.get(field, jnp.asarray(getattr(getattr(p, section), field), dtype=jnp.float64))
            value = base.at[index].set(value)
        fields[field] = value
    return p.replace(**{s: dataclasses.replace(getattr(p, s), **f) for s, f in by_section.items()})
