"""A sensitivity run's report: sensitivity.nc, sensitivity.csv, tornado and elasticity plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import plots, results
from balloonjax.io.config import SweepConfig
from balloonjax.io.files import atomic_write_text, ensure_dir
from balloonjax.studies import labels, sensitivity


def write_sensitivity(cfg: SweepConfig, ds: xr.Dataset, out: Path) -> list[Path]:
    """sensitivity.nc, sensitivity.csv, tornado plots at the chosen speeds (the vertical wind nearest 0,
    other axes at their first value) and the elasticities against wind speed."""
    out = ensure_dir(out)
    paths = [
        results.write_netcdf(ds, out / "sensitivity.nc"),
        atomic_write_text(out / "sensitivity.csv", results.sensitivity_csv(ds, sensitivity.OUTPUTS)),
    ]
    rest = {d: ds[d].values[0] for d in ds["residual"].dims if d not in ("speed_m_s", "vertical_m_s")}
    if "vertical_m_s" in ds.dims:
        rest["vertical_m_s"] = ds["vertical_m_s"].values[np.argmin(np.abs(ds["vertical_m_s"].values))]
    where = "".join(f", {d} {float(v):g}" for d, v in rest.items())
    e = ds[sensitivity.elasticity_name("main_tension_n")].sel(rest)
    names = [str(n) for n in ds["parameter"].values]
    for u in cfg.sensitivity.tornado_speeds_m_s:
        panels = {}
        for o in sensitivity.OUTPUTS:
            values = ds[sensitivity.elasticity_name(o)].sel(rest).sel(speed_m_s=u).values
            panels[labels.quantity(o).replace("_", " ")] = dict(zip(names, values.tolist(), strict=True))
        paths.append(
            plots.tornado(
                panels,
                out / f"tornado_{u:g}ms.png",
                xlabel="elasticity d ln y / d ln c",
                title=f"steady outputs' elasticities, wind {u:g} m/s{where}",
            )
        )
    curves = e.transpose("speed_m_s", "parameter").values
    top = np.argsort(-np.max(np.abs(curves), axis=0))[:8]
    paths.append(
        plots.curves(
            ds["speed_m_s"].values,
            {str(names[j]): curves[:, j] for j in top},
            out / "elasticity_vs_wind.png",
            xlabel="wind speed [m/s]",
            ylabel="d ln T / d ln c",
            title="steady main-node tension elasticities (8 largest)",
        )
    )
    return paths
