"""Gradients of steady tension, offset and height w.r.t. the aerodynamic coefficients.

Path 1 (default): the steady-wind static equilibrium (equilibrium.steady_state, optimistix Newton)
differentiated by the implicit function theorem: d y*/d c = -(dR/dy)^-1 dR/dc, no unrolled
iterations. Path 2 (check): reverse mode through the ``lax.scan`` RK4 of a damped dynamic run
to late time, with ``jax.checkpoint`` per output block so memory stays bounded.

Parameters are addressed by name (``SENS_PARAMS``); each maps to one field of Params. Gradients
are vmapped over wind grids in one compiled call. Non-smooth points (pivot switch, slack) can be
smoothed with ``Options(smooth_switch=True, smooth_tension=True)``; a non-finite gradient is never
returned silently: ``finite`` flags it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from balloonjax.model import dynamics, wind
from balloonjax.model.params import Params, get_path, replace_paths
from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm
from balloonjax.studies import labels, sweep
from balloonjax.studies.sweep import RAMP_RATE, SweepSpec

# name -> parameter path. Polynomial coefficients are addressed as "cl[k]" (aero.cl[k]).
_SCALAR = {
    "cl_scale": "aero.cl_scale",
    "cd_scale": "aero.cd_scale",
    "cm_scale": "aero.cm_scale",
    "cable_normal_cd": "aero.cable_normal_cd",  # eq 24: 1.1
    "cable_friction_cd": "aero.cable_friction_cd",  # eq 24: 0.022
    "rate_factor": "aero.rate_factor",  # eq 15: 1.8 (dynamic derivative)
    "tail_lift_slope_rad": "aero.tail_lift_slope_rad",  # eq 15: C_y^alpha
    "fin_added_mass_scale": "balloon.fin_added_mass_scale",  # eq 19
    "ref_area_m2": "balloon.ref_area_m2",
}
N_TABLE1 = {"cl": 8, "cd": 7, "cm": 6}  # coefficients Table 1 actually gives
SENS_PARAMS = tuple([f"{c}[{k}]" for c, n in N_TABLE1.items() for k in range(n)] + list(_SCALAR))
STEADY_ZERO = ("rate_factor", "tail_lift_slope_rad", "fin_added_mass_scale")  # no effect at rest
OUTPUTS = ("main_tension_n", "anchor_tension_n", "offset_m", "height_m")


def elasticity_name(output: str) -> str:
    """Variable of an output's elasticity: dimensionless, so without the unit suffix."""
    return f"elasticity_{labels.quantity(output)}"


# axes a steady state does not depend on (the ramp only shapes the transient)
STEADY_IRRELEVANT = ("wind.ramp_s", RAMP_RATE, "wind.start_s")


@dataclasses.dataclass(frozen=True)
class SensitivityConfig:
    """[sensitivity]: parameters to differentiate, winds for the tornado plots, smoothing."""

    params: tuple[str, ...]
    tornado_speeds_m_s: tuple[float, ...]
    smooth: bool


def smoothed(p: Params) -> Params:
    """p with the smooth pivot switch and tension law (docs/model.md §7, §8): for gradients through the
    non-smooth points. Applied by the studies that ask for it, never to a sweep's own runs."""
    return p.replace(options=dataclasses.replace(p.options, smooth_switch=True, smooth_tension=True))


def path_of(name: str) -> str:
    """Parameter path of a sensitivity name ("cl[3]" -> "aero.cl[3]", "ref_area_m2" -> "balloon.ref_area_m2")."""
    return _SCALAR.get(name, f"aero.{name}")


def get_values(p: Params, names: Sequence[str]) -> jnp.ndarray:
    """Current values of the named parameters, (len(names),)."""
    if not names:
        return jnp.zeros((0,))
    return jnp.stack([jnp.asarray(get_path(p, path_of(n))) for n in names]).astype(jnp.float64)


def with_values(p: Params, names: Sequence[str], values: jnp.ndarray) -> Params:
    """Params with the named parameters set to ``values`` (traceable)."""
    return replace_paths(p, {path_of(n): values[i] for i, n in enumerate(names)})


def check_names(names: Sequence[str]) -> None:
    for n in names:
        if n not in SENS_PARAMS:
            raise ValueError(f"sensitivity parameter {n!r}: must be one of {', '.join(SENS_PARAMS)}")


def _outputs(p: Params, y: dynamics.State) -> jnp.ndarray:
    # at a time when the steady wind blows: the winch reaction carries half the bottom segment's
    # aero force (docs/model.md §8), which t = 0 (before the ramp) would leave out
    d = dynamics.rhs_with_aux(wind.steady_time_s(p.wind), y, dynamics.prepare(p))[1]
    return jnp.stack([d.main_tension_n, d.anchor_tension_n, -d.knot_pos_m[0], d.knot_pos_m[1]])


def steady_outputs(p: Params) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(main-node tension [N], anchor tension [N], downwind knot offset [m], knot height [m]) at the
    steady-wind equilibrium, and the solve's relative residual."""
    y, resid = equilibrium.steady_state(p)
    return _outputs(p, y), resid


class SteadyTangent(NamedTuple):
    """The steady state z* (equilibrium.pack) and its tangent dz*/dc (2n+1, P) w.r.t. the named
    parameters at c0; ok: the solve converged (else z is the windless state, a safe point)."""

    z: jnp.ndarray
    dz: jnp.ndarray
    c0: jnp.ndarray
    ok: jnp.ndarray
    residual: jnp.ndarray


def steady_tangent(p: Params, names: Sequence[str]) -> SteadyTangent:
    """Newton's steady state and, by the implicit function theorem, dz/dc = -(dR/dz)^-1 dR/dc
    (equilibrium.force_residual R): one dense solve, no unrolled Newton. Traceable."""
    c0 = get_values(p, names)
    y, resid = equilibrium.steady_state(jax.lax.stop_gradient(p))
    z = equilibrium.pack(y)
    ok = jnp.all(jnp.isfinite(z)) & (resid <= equilibrium.RESIDUAL_OK)
    z = jnp.where(ok, z, equilibrium.pack(equilibrium.windless_state(p)))
    n_free = p.cable.n_segments - 1
    t = wind.steady_time_s(p.wind)

    def residual(zz, c):
        q = with_values(p, names, c)
        return equilibrium.force_residual(dynamics.prepare(q), equilibrium.unpack(zz, n_free), t)

    dz = -jnp.linalg.solve(jax.jacfwd(residual, 0)(z, c0), jax.jacfwd(residual, 1)(z, c0))
    return SteadyTangent(z=z, dz=dz, c0=c0, ok=ok, residual=resid)


def steady_jacobian(p: Params, names: Sequence[str]) -> dict[str, jnp.ndarray]:
    """Implicit-function gradients d outputs / d params at the steady state (traceable, vmappable).

    With dz/dc from :func:`steady_tangent`, d out/dc = d out/dz dz/dc + d out/dc|_z. A scenario whose
    solve failed is evaluated at a safe point and flagged (finite = False, gradients NaN), so it
    cannot contaminate the rest of a vmapped batch.
    Returns outputs (4,), jacobian (4, P), elasticity (4, P) = (c / y) dy/dc, residual, finite.
    """
    eq = steady_tangent(p, names)
    z, dz, c0, ok, resid = eq.z, eq.dz, eq.c0, eq.ok, eq.residual
    n_free = p.cable.n_segments - 1

    def outputs(zz, c):
        return _outputs(with_values(p, names, c), equilibrium.unpack(zz, n_free))

    out = outputs(z, c0)
    jac = jax.jacfwd(outputs, 0)(z, c0) @ dz + jax.jacfwd(outputs, 1)(z, c0)
    nan = jnp.nan
    out, jac = jnp.where(ok, out, nan), jnp.where(ok, jac, nan)
    # elasticity is defined for nonzero outputs; the windless offset is 0 -> report 0, not inf
    nonzero = jnp.abs(out[:, None]) > 1e-9
    elast = jnp.where(nonzero, jac * c0[None, :] / jnp.where(nonzero, out[:, None], 1.0), 0.0)
    elast = jnp.where(ok, elast, nan)
    finite = ok & jnp.all(jnp.isfinite(jac))
    return {"outputs": out, "jacobian": jac, "elasticity": elast, "residual": resid, "finite": finite}


def steady_jacobian_autodiff(p: Params, names: Sequence[str]) -> jnp.ndarray:
    """Same Jacobian by forward-mode AD through optimistix's implicit adjoint (cross-check)."""
    c0 = get_values(p, names)
    return jax.jacfwd(lambda c: steady_outputs(with_values(p, names, c))[0])(c0)


def grid_jacobians(p: Params, names: Sequence[str], speeds, verticals) -> dict[str, np.ndarray]:
    """steady_jacobian vmapped over (speed, vertical) pairs in one compiled call."""
    check_names(names)

    def one(u, w):
        return steady_jacobian(replace_paths(p, {"wind.speed_m_s": u, "wind.vertical_m_s": w}), names)

    out = jax.jit(jax.vmap(one))(jnp.asarray(speeds, dtype=float), jnp.asarray(verticals, dtype=float))
    return {k: np.asarray(v) for k, v in out.items()}


def late_time_tension(p: Params, names: Sequence[str], values, cfg: sm.SimConfig, y_start: dynamics.State):
    """Main-node tension at the end of a dynamic run from ``y_start`` under the steady wind
    (reverse-mode friendly: checkpointed scan). ``values`` set the named parameters."""
    q = with_values(p, names, values)
    _, _, frames = sm.simulate(q, cfg, y_start, checkpoint=True, t0=wind.steady_time_s(q.wind))
    return frames.main_tension_n[-1]


def scan_gradient(p: Params, names: Sequence[str], cfg: sm.SimConfig) -> tuple[jnp.ndarray, jnp.ndarray]:
    """d T_main(t_end) / d params by reverse mode through the RK4 scan, started from the nominal
    steady state (held fixed): at late time it converges to the implicit gradient."""
    y_start, _ = equilibrium.steady_state(jax.lax.stop_gradient(p))
    y_start = jax.lax.stop_gradient(y_start)
    c0 = get_values(p, names)
    return jax.value_and_grad(lambda c: late_time_tension(p, names, c, cfg, y_start))(c0)


COMPILE_FIRST_S = 10.0  # compile phase of the steady-gradient program on 2 CPU cores (benchmarks/COMPILE_NOTICE.md)
PROGRESS_STEPS = 10  # sensitivity_dataset works through its grid in about this many equal batches


def sensitivity_dataset(
    spec: SweepSpec,
    sens: SensitivityConfig,
    attrs: dict | None = None,
    *,
    on_compiled: Callable[[float], None] | None = None,
    on_points: Callable[[int], None] | None = None,
) -> xr.Dataset:
    """Gradients over the sweep's grid (every axis but those a steady state ignores) as a labelled
    Dataset: steady outputs, gradients (``grad_*``) and elasticities per parameter.

    The grid runs in PROGRESS_STEPS equal batches of one compiled program (the last padded):
    ``on_compiled(seconds)`` after compiling, ``on_points(n)`` after each batch of n grid points."""
    axes = tuple(a for a in spec.axes if a.path not in STEADY_IRRELEVANT)
    sub = dataclasses.replace(spec, axes=axes, params=smoothed(spec.params) if sens.smooth else spec.params)
    rows = sweep.grid(sub)
    names = list(sens.params)
    check_names(names)

    def one(*values):
        return steady_jacobian(sweep.scenario_params(sub, values), names)

    size = math.ceil(len(rows) / PROGRESS_STEPS)
    parts = list(sweep.grid_batches(rows, size, one, on_compiled=on_compiled, on_points=on_points))
    out = {k: np.concatenate([part[k] for part in parts]) for k in parts[0]}
    shape, dims = sub.shape, sub.dims
    data = {}
    for i, o in enumerate(OUTPUTS):
        data[f"steady_{o}"] = (dims, out["outputs"][:, i].reshape(shape), {"units": labels.unit(o)})
        data[f"grad_{o}"] = (
            dims + ("parameter",),
            out["jacobian"][:, i, :].reshape(shape + (-1,)),
            {"units": f"{labels.unit(o)} per parameter unit", "method": "implicit function theorem"},
        )
        data[elasticity_name(o)] = (
            dims + ("parameter",),
            out["elasticity"][:, i, :].reshape(shape + (-1,)),
            {"units": "1", "description": "d ln y / d ln c"},
        )
    data["residual"] = (dims, out["residual"].reshape(shape), {"units": "1"})
    data["gradient_finite"] = (
        dims,
        out["finite"].reshape(shape).astype(np.int8),
        {"description": "1 if every gradient is finite and the solve converged"},
    )
    coords = {a.dim: labels.axis_coord(a.path, a.values) for a in axes}
    coords["parameter"] = ("parameter", np.asarray(names), {"parameter_paths": " ".join(path_of(n) for n in names)})
    coords["parameter_value"] = (
        "parameter",
        np.asarray(get_values(spec.params, names)),
        {"description": "value at which the gradients are taken"},
    )
    return xr.Dataset(data, coords=coords, attrs={"smooth": int(sens.smooth), **labels.provenance(), **(attrs or {})})
