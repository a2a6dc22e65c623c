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
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from balloonjax.model import dynamics, wind

from balloonjax.solve import equilibrium
from balloonjax.solve import simulate as sm
from balloonjax.model.params import N_POLY, Params

# name -> (section, field). Polynomial coefficients are addressed as "cl[k]".
_SCALAR = {
    "cl_scale": ("aero", "cl_scale"),
    "cd_scale": ("aero", "cd_scale"),
    "cm_scale": ("aero", "cm_scale"),
    "cable_normal_cd": ("aero", "cable_normal_cd"),  # eq 24: 1.1
    "cable_friction_cd": ("aero", "cable_friction_cd"),  # eq 24: 0.022
    "rate_factor": ("aero", "rate_factor"),  # eq 15: 1.8 (dynamic derivative)
    "tail_lift_slope_rad": ("aero", "tail_lift_slope_rad"),  # eq 15: C_y^alpha
    "fin_added_mass_scale": ("balloon", "fin_added_mass_scale"),  # eq 19
    "ref_area_m2": ("balloon", "ref_area_m2"),
}
N_TABLE1 = {"cl": 8, "cd": 7, "cm": 6}  # coefficients Table 1 actually gives
SENS_PARAMS = tuple([f"{c}[{k}]" for c, n in N_TABLE1.items() for k in range(n)] + list(_SCALAR))
STEADY_ZERO = ("rate_factor", "tail_lift_slope_rad", "fin_added_mass_scale")  # no effect at rest
OUTPUTS = ("main_tension_n", "anchor_tension_n", "offset_m", "height_m")


def _split(name: str) -> tuple[str, int | None]:
    if "[" in name:
        base, k = name[:-1].split("[")
        return base, int(k)
    return name, None


def get_values(p: Params, names: Sequence[str]) -> jnp.ndarray:
    """Current values of the named parameters, (len(names),)."""
    out = []
    for n in names:
        base, k = _split(n)
        if k is not None:
            out.append(jnp.asarray(getattr(p.aero, base))[k])
        else:
            sec, field = _SCALAR[base]
            out.append(jnp.asarray(getattr(getattr(p, sec), field)))
    return jnp.stack(out).astype(jnp.float64)


def with_values(p: Params, names: Sequence[str], values: jnp.ndarray) -> Params:
    """Params with the named parameters set to ``values`` (traceable)."""
    aero, bal = {}, {}
    for i, n in enumerate(names):
        base, k = _split(n)
        if k is not None:
            arr = aero.get(base, jnp.asarray(getattr(p.aero, base), dtype=jnp.float64))
            aero[base] = arr.at[k].set(values[i])
        else:
            sec, field = _SCALAR[base]
            (aero if sec == "aero" else bal)[field] = values[i]
    pa = dataclasses.replace(p.aero, **aero) if aero else p.aero
    pb = dataclasses.replace(p.balloon, **bal) if bal else p.balloon
    return p.replace(aero=pa, balloon=pb)


def check_names(names: Sequence[str]) -> None:
    for n in names:
        if n not in SENS_PARAMS:
            raise ValueError(f"sensitivity parameter {n!r}: must be one of {', '.join(SENS_PARAMS)}")


def _outputs(p: Params, y: dynamics.State) -> jnp.ndarray:
    d = dynamics.rhs_with_aux(0.0, y, dynamics.prepare(p))[1]
    return jnp.stack([d.main_tension_n, d.anchor_tension_n, -d.knot_pos_m[0], d.knot_pos_m[1]])


def steady_outputs(p: Params) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(main-node tension [N], anchor tension [N], downwind knot offset [m], knot height [m]) at the
    steady-wind equilibrium, and the solve's relative residual."""
    y, resid = equilibrium.steady_state(p)
    return _outputs(p, y), resid


def steady_jacobian(p: Params, names: Sequence[str]) -> dict[str, jnp.ndarray]:
    """Implicit-function gradients d outputs / d params at the steady state (traceable, vmappable).

    The equilibrium z*(c) solves R(z, c) = 0 (equilibrium.force_residual), so
    dz/dc = -(dR/dz)^-1 dR/dc and d out/dc = d out/dz dz/dc + d out/dc|_z: one dense solve, no
    unrolled Newton. A scenario whose solve failed is evaluated at a safe point and flagged
    (finite = False, gradients NaN), so it cannot contaminate the rest of a vmapped batch.
    Returns outputs (4,), jacobian (4, P), elasticity (4, P) = (c / y) dy/dc, residual, finite.
    """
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

    def outputs(zz, c):
        return _outputs(with_values(p, names, c), equilibrium.unpack(zz, n_free))

    dz = -jnp.linalg.solve(jax.jacfwd(residual, 0)(z, c0), jax.jacfwd(residual, 1)(z, c0))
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
        wind = dataclasses.replace(p.wind, speed_m_s=u, vertical_m_s=w)
        return steady_jacobian(p.replace(wind=wind), names)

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


__all__ = [
    "SENS_PARAMS",
    "OUTPUTS",
    "N_POLY",
    "steady_jacobian",
    "grid_jacobians",
    "scan_gradient",
    "steady_outputs",
    "get_values",
    "with_values",
]


def sensitivity_dataset(cfg):
    """Gradients over the sweep file's (speed, vertical) grid as a labelled Dataset."""
    import xarray as xr

    names = list(cfg.sensitivity.params)
    speeds = np.asarray(cfg.axes[0].values)
    verts = np.asarray(cfg.axes[2].values)
    uu, ww = np.meshgrid(speeds, verts, indexing="ij")
    out = grid_jacobians(cfg.params, names, uu.ravel(), ww.ravel())
    shape = uu.shape
    dims = ("speed_m_s", "vertical_m_s")
    units = {"main_tension_n": "N", "anchor_tension_n": "N", "offset_m": "m", "height_m": "m"}
    data = {}
    for i, o in enumerate(OUTPUTS):
        data[f"steady_{o}"] = (dims, out["outputs"][:, i].reshape(shape), {"units": units[o]})
        data[f"grad_{o}"] = (
            dims + ("parameter",),
            out["jacobian"][:, i, :].reshape(shape + (-1,)),
            {"units": f"{units[o]} per parameter unit", "method": "implicit function theorem"},
        )
        data[f"elasticity_{o}"] = (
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
    coords = {"speed_m_s": speeds, "vertical_m_s": verts, "parameter": np.asarray(names)}
    return xr.Dataset(
        data,
        coords=coords,
        attrs={"sweep_file": cfg.source, "sweep_toml": cfg.text, "smooth": int(cfg.sensitivity.smooth)},
    )


def cli_sensitivity(args) -> int:
    """``balloonjax sensitivity FILE``: gradient table (CSV + NetCDF), tornado plots, elasticity curves."""
    import csv
    import io as _io

    from balloonjax.io import config as C
    from balloonjax.io import files as io, plots, report

    cfg = C.load(args.config)
    if cfg.sensitivity is None:
        raise C.ConfigError(f"{cfg.source}: [sensitivity] table missing (params, tornado_speeds_m_s, smooth)")
    out = io.ensure_dir(args.out if args.out is not None else cfg.out_dir)
    print(
        f"{cfg.source}: {len(cfg.sensitivity.params)} parameters x {len(cfg.axes[0].values)} speeds x "
        f"{len(cfg.axes[2].values)} vertical winds -> {out}",
        flush=True,
    )
    ds = sensitivity_dataset(cfg)
    report.write_netcdf(ds.assign_coords(parameter=ds["parameter"].astype(str)), out / "sensitivity.nc")
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["speed_m_s", "vertical_m_s", "parameter", "value"]
        + [f"d_{o}" for o in OUTPUTS]
        + [f"elasticity_{o}" for o in OUTPUTS]
        + ["finite"]
    )
    values = np.asarray(get_values(cfg.params, list(ds["parameter"].values)))
    for u in ds["speed_m_s"].values:
        for v in ds["vertical_m_s"].values:
            s = ds.sel(speed_m_s=u, vertical_m_s=v)
            for j, name in enumerate(ds["parameter"].values):
                w.writerow(
                    [f"{u:g}", f"{v:g}", name, f"{values[j]:.6g}"]
                    + [f"{s[f'grad_{o}'].values[j]:.8g}" for o in OUTPUTS]
                    + [f"{s[f'elasticity_{o}'].values[j]:.8g}" for o in OUTPUTS]
                    + [int(s["gradient_finite"])]
                )
    io.atomic_write_text(out / "sensitivity.csv", buf.getvalue())
    v0 = float(ds["vertical_m_s"].values[np.argmin(np.abs(ds["vertical_m_s"].values))])
    for u in cfg.sensitivity.tornado_speeds_m_s:
        e = ds["elasticity_main_tension_n"].sel(speed_m_s=u, vertical_m_s=v0).values
        plots.bars(
            list(ds["parameter"].values),
            e,
            out / f"tornado_main_tension_{u:g}ms.png",
            xlabel="elasticity d ln T / d ln c",
            title=f"steady main-node tension, wind {u:g} m/s, vertical {v0:g} m/s",
        )
    e = ds["elasticity_main_tension_n"].sel(vertical_m_s=v0)
    top = np.argsort(-np.max(np.abs(e.values), axis=0))[:8]
    plots.curves(
        ds["speed_m_s"].values,
        {str(ds["parameter"].values[j]): e.values[:, j] for j in top},
        out / "elasticity_vs_wind.png",
        xlabel="wind speed [m/s]",
        ylabel="d ln T / d ln c",
        title="steady main-node tension elasticities (8 largest)",
    )
    bad = int((ds["gradient_finite"] == 0).sum())
    print(
        f"done: {ds.sizes['speed_m_s'] * ds.sizes['vertical_m_s']} winds, {bad} flagged (non-finite or "
        f"unconverged) -> {out / 'sensitivity.csv'}"
    )
    return 0
