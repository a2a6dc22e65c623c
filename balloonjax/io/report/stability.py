"""A stability run's report: modes.nc, modes.csv, summary.md and the mode plots (docs/model.md §17)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import plots, results
from balloonjax.io.config import SweepConfig
from balloonjax.io.files import atomic_write_text, ensure_dir
from balloonjax.studies import stability


def _stability_view(ds: xr.Dataset) -> tuple[xr.Dataset, str]:
    """The points the plots show: the vertical wind nearest 0, every other non-speed axis at its first value."""
    rest = {d: ds[d].values[0] for d in ds["converged"].dims if d not in ("speed_m_s", "vertical_m_s")}
    if "vertical_m_s" in ds.dims:
        rest["vertical_m_s"] = ds["vertical_m_s"].values[np.argmin(np.abs(ds["vertical_m_s"].values))]
    where = "".join(f", {d} {float(v):g}" for d, v in rest.items())
    return ds.sel(rest), where


def _mode_name(view: xr.Dataset, j: int) -> str:
    """``3 cable_transverse`` from the mode's label at the first wind (the line starts there)."""
    code = int(view["label"].isel(mode=j).values.ravel()[0])
    return f"{j} {stability.SHARES[code] if code >= 0 else '?'}"


def _mode_line(s: xr.Dataset, j: int) -> str:
    """``3 cable_transverse (ζ = 0.004, 9.7 Hz)`` of mode j at one grid point."""
    m = s.isel(mode=j)
    code = int(m["label"])
    zig = ", under-resolved" if int(m["under_resolved"]) else ""
    kind = stability.SHARES[code] if code >= 0 else "?"
    return f"{j} {kind} (ζ = {float(m['damping_ratio']):.3g}, {float(m['frequency_hz']):.4g} Hz{zig})"


def _quasi_steady_caveat(s: xr.Dataset, j: int, hull_m: float) -> str:
    """For a growing mode too fast for the quasi-steady aerodynamics: its reduced frequency and what
    that means (docs/model.md §17); else ''."""
    k = stability.reduced_frequency(float(s["frequency_hz"].isel(mode=j)), float(s["speed_m_s"]), hull_m)
    if not (np.isfinite(k) and k > stability.QUASI_STEADY_MAX_REDUCED_FREQUENCY):  # (no wind: no aerodynamics)
        return ""
    return (
        f" — its reduced frequency ωL/2V = {k:.3g} lies far outside the quasi-steady aerodynamics of §3–4 "
        "(tables for k below ~1): a limit of the model, not a prediction (docs/model.md §17)"
    )


def stability_markdown(cfg: SweepConfig, ds: xr.Dataset) -> str:
    """summary.md of a stability run: what was linearised, the fastest mode against the step, and
    one line per grid point with a growing mode or one damped below zeta_min."""
    zmin = float(ds.attrs["zeta_min"])
    hull_m = float(cfg.sweep.params.balloon.length_m)
    dims = list(ds["converged"].dims)
    flat = ds.stack(point=dims)
    view, where = _stability_view(ds)
    dt = cfg.sweep.sim.dt_s
    lim = float(ds["rk4_dt_limit_s"].min())
    est = float(ds["rk4_dt_estimate_s"].min())
    lines = [
        f"# Stability: {cfg.source}",
        "",
        f"{int(ds['converged'].size)} steady winds, {ds.sizes['mode']} modes each (one per conjugate pair, "
        "tracked along wind speed by eigenvector overlap; docs/model.md §17).",
        f"Linearised on the branch each steady state sits on (its pivot, taut segments){'' if not ds.attrs['smooth'] else ', smooth options on'}.",
        "",
        "## Step size",
        "",
        f"Fastest eigenvalue |λ| = {float(ds['max_rate_rad_s'].max()):.6g} rad/s (the highest axial cable mode): RK4 is "
        f"stable for dt <= {lim:.4g} s; the pre-flight estimate 2.8 / (2 c / l_u) gives {est:.4g} s "
        f"({est / lim:.3f} of it). This file's dt_s = {dt:g} s is {dt / lim:.2f} of the eigenvalue limit"
        + (" — **beyond it: the run would be unstable**." if dt > lim else "."),
        "",
        f"## Modes damped below ζ_min = {zmin:g} or growing",
        "",
    ]
    flagged = 0
    for i in range(flat.sizes["point"]):
        s = flat.isel(point=i)
        at = ", ".join(f"{d} {float(s[d]):g}" for d in dims)
        if not int(s["converged"]):
            lines.append(
                f"- {at}: **steady state not converged** (residual {float(s['residual']):.2e}), not linearised"
            )
            flagged += 1
            continue
        z = s["damping_ratio"].values
        bad = (z < zmin) & (s["neutral"].values == 0) & np.isfinite(z)
        parts = []
        if int(s["neutral"].sum()):
            parts.append(
                f"{int(s['neutral'].sum())} modes neutral (no wind, so no aerodynamic damping: |V|V drag has "
                "zero slope at V = 0)"
            )

        coarse = s["under_resolved"].values == 1
        growing = [_mode_line(s, j) + _quasi_steady_caveat(s, j, hull_m) for j in np.nonzero(bad & (z < 0))[0]]
        light = np.nonzero(bad & (z >= 0) & ~coarse)[0]
        if growing:
            parts.append("**growing**: mode " + "; ".join(growing))
        elif int(s["any_growing"]):
            parts.append("**growing**: an eigenvalue outside the tracked modes (a pair split into two real ones)")
        if light.size:
            least = light[np.argmin(z[light])]
            parts.append(
                f"{light.size} mode{'s' if light.size > 1 else ''} below ζ_min, the least {_mode_line(s, least)}"
            )
        if np.any(bad & coarse):
            parts.append(
                f"{int(np.sum(bad & coarse))} under-resolved cable modes below it (a discretisation property, §17)"
            )
        flagged_here = bool(growing) or bool(light.size) or bool(int(s["any_growing"]))
        if parts:
            lines.append(f"- {at}: " + ". ".join(parts))
            flagged += flagged_here
    if not flagged:
        lines.append("none")
    lines += [
        "",
        f"## Least-damped mode against wind{where}",
        "",
        "| speed [m/s] | mode | ζ | f [Hz] |",
        "|---|---|---|---|",
    ]
    for k, u in enumerate(view["speed_m_s"].values):
        j = int(view["least_damped_mode"].values.ravel()[k])
        z = float(view["least_damped_zeta"].values.ravel()[k])
        if not np.isfinite(z):
            lines.append(f"| {u:g} | not converged | | |")
            continue
        f = float(view["frequency_hz"].isel(mode=j).values.ravel()[k]) if j >= 0 else np.nan
        lines.append(f"| {u:g} | {_mode_name(view, j) if j >= 0 else 'untracked'} | {z:.4g} | {f:.4g} |")
    return "\n".join(lines) + "\n"


def write_stability(cfg: SweepConfig, ds: xr.Dataset, out: Path) -> list[Path]:
    """modes.nc, modes.csv, summary.md, frequency and damping against wind, the root locus and a
    tornado of the low modes' damping derivatives per tornado speed."""
    out = ensure_dir(out)
    view, where = _stability_view(ds)
    n_low = min(cfg.stability.modes, ds.sizes["mode"])
    speed = view["speed_m_s"].values
    paths = [
        results.write_netcdf(ds, out / "modes.nc"),
        atomic_write_text(out / "modes.csv", results.stability_csv(ds)),
        atomic_write_text(out / "summary.md", stability_markdown(cfg, ds)),
    ]
    if cfg.text:
        paths.append(atomic_write_text(out / "sweep.toml", cfg.text))
    low = [
        (
            _mode_name(view, j),
            view["frequency_hz"].isel(mode=j).values.ravel(),
            view["damping_ratio"].isel(mode=j).values.ravel(),
        )
        for j in range(n_low)
    ]
    zmin = float(ds.attrs["zeta_min"])
    paths.append(
        plots.modes_vs_wind(
            speed,
            low,
            out / "modes_vs_wind.png",
            zeta_min=zmin,
            title=f"{cfg.source}: the {n_low} slowest modes{where}",
        )
    )
    lam = (view["eigenvalue_real"] + 1j * view["eigenvalue_imag"]).transpose("speed_m_s", "mode").values
    paths.append(
        plots.root_locus(
            speed,
            lam.reshape(len(speed), -1),
            out / "root_locus.png",
            zeta_min=zmin,
            title=f"{cfg.source}: eigenvalues{where}",
        )
    )
    if "damping_ratio_gradient" in ds:
        names = [str(n) for n in ds["parameter"].values]
        scale = ds["parameter_value"].values
        for u in cfg.stability.tornado_speeds_m_s:
            g = view["damping_ratio_gradient"].sel(speed_m_s=u)
            panels = {
                _mode_name(view, j): dict(zip(names, (g.isel(mode=j).values.ravel() * scale).tolist(), strict=True))
                for j in range(n_low)
            }
            paths.append(
                plots.tornado(
                    panels,
                    out / f"tornado_damping_{u:g}ms.png",
                    xlabel="c dζ/dc (change of ζ per relative change of c)",
                    title=f"the slowest modes' damping ratios: derivatives, wind {u:g} m/s{where}",
                )
            )
    return paths
