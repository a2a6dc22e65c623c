"""Result files: results.nc (NetCDF via xarray), risk_table.csv, history.csv, sensitivity.csv; and the
reader of results.nc. Writers only read a Dataset or a history; every file is written atomically."""

from __future__ import annotations

import csv
import io as _io
import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax.io import files
from balloonjax.io.files import atomic_write_text
from balloonjax.io.records import HISTORY_COLUMNS
from balloonjax.solve.simulate import Status
from balloonjax.studies import labels, risk, sensitivity
from balloonjax.studies.stability import SHARES


def _csv(header, rows) -> str:
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def summary_json(metrics: Mapping[str, object], status: int) -> str:
    """Strict JSON of one run's metrics (``balloonjax simulate``): results.nc's metric names, units and
    values (studies.sweep.run_metrics), "never happened" times (inf) and undefined values as null, and the
    run's status label."""
    out: dict[str, object] = {"status": Status(int(status)).label}
    for k, v in metrics.items():
        if k != "status":
            v = float(v)
            out[k] = v if math.isfinite(v) else None
    return json.dumps(out, indent=2, allow_nan=False) + "\n"


NETCDF_MAX_BYTES = 2 * 2**30  # a sweep writes results.nc at its end up to this size (netCDF3: < 4 GiB a variable)


def fits_netcdf(ds: xr.Dataset) -> bool:
    """Whether a sweep writes results.nc at its end: always when its results are in memory (a one-process
    sweep); from a Zarr store (lazy histories) up to NETCDF_MAX_BYTES (larger: ``balloonjax export``)."""
    lazy = any(v.chunks is not None for v in ds.variables.values())
    return not lazy or ds.nbytes <= NETCDF_MAX_BYTES


def write_netcdf(ds: xr.Dataset, path: Path) -> Path:
    """NetCDF (scipy engine, netCDF3 64-bit offset) written atomically (files.atomic_path)."""
    with files.atomic_path(path, ds.nbytes) as tmp:
        if any(v.chunks is not None for v in ds.variables.values()):
            import dask  # lazy (Zarr) results, so dask is loaded: read them here, whatever client is the default

            with dask.config.set(scheduler="threads"):  # scipy's writer refuses a distributed scheduler
                ds.to_netcdf(tmp, engine="scipy", format="NETCDF3_64BIT")
        else:
            ds.to_netcdf(tmp, engine="scipy", format="NETCDF3_64BIT")
    return path


RISK_TABLE_COLUMNS = (
    "margin_<limit> = 1 - u, u = demand / allowed for each limit (tension: peak main-node tension / "
    "(breaking load / safety factor); clearance: knot height lost / height that may be lost; offset: peak "
    "|offset| / allowed; pitch: excursion / allowed; slack: segment tension lost / tension that may be lost above "
    "min_tension_n, 1 for a slack tether); u >= 1 (margin <= 0) exceeds the limit. x is downwind-positive."
)  # summary.md defines risk_table.csv's columns with it: the CSV itself is a header and rows


def columns_csv(columns: Mapping[str, np.ndarray]) -> str:
    """Columns (equal length) as CSV: a header, then one row per entry; floats to 6 significant digits
    (nan, inf as such), integers and booleans as integers, strings as they are. One format string per
    row (the way numpy.savetxt writes): 1e5 rows of 25 columns in about a second."""
    names = list(columns)
    values = [np.asarray(v) for v in columns.values()]
    for name, v in zip(names, values, strict=True):
        if v.dtype.kind in "OUS" and any(("," in str(x)) or ('"' in str(x)) for x in np.unique(v)):
            raise ValueError(f"column {name!r} holds a comma or a quote: not plain CSV")  # labels never do
    fmt = ",".join("%s" if v.dtype.kind in "OUS" else "%d" if v.dtype.kind in "iub" else "%.6g" for v in values)
    rows = zip(*[v.tolist() for v in values], strict=True)
    return ",".join(names) + "\n" + "".join(fmt % r + "\n" for r in rows)


def risk_table_csv(ds: xr.Dataset) -> str:
    """The risk table: a header and one row per scenario (plain CSV: pandas.read_csv and spreadsheets
    read it as it is); its columns are defined in summary.md (RISK_TABLE_COLUMNS)."""
    return columns_csv(risk.table_columns(ds))


def condition_table_csv(ds: xr.Dataset) -> str:
    """One row per grid cell of ``ds`` (its dims first, then every variable on those dims), column-wise;
    a variable of CF flags (a class) written as its names, not its codes."""
    dims = list(ds.dims)
    names = [k for k in ds.data_vars if set(ds[k].dims) == set(dims)]
    cols = labels.flat_columns(ds, dims, names)
    for k in names:
        if "flag_meanings" in ds[k].attrs:
            cols[k] = labels.flag_names(cols[k], ds[k].attrs)
    return columns_csv(cols)


def open_results(path: Path) -> xr.Dataset:
    """Read a results.nc (or sensitivity.nc) written by :func:`write_netcdf`, loaded into memory."""
    with xr.open_dataset(path, engine="scipy") as ds:
        return ds.load()


def history_csv(history: Mapping[str, np.ndarray]) -> str:
    """CSV text of a time history: results.nc's history names and units (angles in degrees)."""
    cols = [np.asarray(history[k]) + 0.0 for k in HISTORY_COLUMNS]  # + 0.0: no '-0'
    return _csv(list(HISTORY_COLUMNS), ([f"{v:.10g}" for v in row] for row in zip(*cols, strict=True)))


def write_history_csv(path: Path, history: Mapping[str, np.ndarray]) -> Path:
    return atomic_write_text(path, history_csv(history))


def sensitivity_csv(ds: xr.Dataset, outputs) -> str:
    """One row per grid point and parameter: coordinates, value, gradient and elasticity of each output."""
    dims = [d for d in ds["residual"].dims]
    flat = ds.stack(point=dims)
    header = (
        dims
        + ["parameter", "value"]
        + [f"grad_{o}" for o in outputs]
        + [sensitivity.elasticity_name(o) for o in outputs]
        + ["finite"]
    )
    rows = []
    for i in range(flat.sizes["point"]):
        s = flat.isel(point=i)
        for j, name in enumerate(ds["parameter"].values):
            rows.append(
                [f"{float(s[d]):g}" for d in dims]
                + [name, f"{float(ds['parameter_value'].values[j]):.6g}"]
                + [f"{s[f'grad_{o}'].values[j]:.8g}" for o in outputs]
                + [f"{s[sensitivity.elasticity_name(o)].values[j]:.8g}" for o in outputs]
                + [int(s["gradient_finite"])]
            )
    return _csv(header, rows)


MODE_COLUMNS = ("frequency_hz", "period_s", "damping_ratio", "eigenvalue_real", "eigenvalue_imag")
MODE_FLAGS = ("neutral", "under_resolved", "growing")


def stability_csv(ds: xr.Dataset) -> str:
    """One row per grid point and mode: coordinates, mode, label, frequency, period, damping,
    eigenvalue, energy shares, flags (docs/model.md §17)."""
    dims = list(ds["converged"].dims)
    flat = ds.stack(point=dims)
    header = dims + ["mode", "label", *MODE_COLUMNS] + [f"share_{s}" for s in SHARES] + [*MODE_FLAGS, "converged"]
    rows = []
    for i in range(flat.sizes["point"]):
        s = flat.isel(point=i)
        for j in range(ds.sizes["mode"]):
            m = s.isel(mode=j)
            if not np.isfinite(float(m["eigenvalue_real"])) and int(s["converged"]):
                continue  # a line with fewer modes (NaN padding)
            code = int(m["label"])
            rows.append(
                [f"{float(s[d]):g}" for d in dims]
                + [j, SHARES[code] if code >= 0 else ""]
                + [f"{float(m[c]):.8g}" for c in MODE_COLUMNS]
                + [f"{float(m[f'share_{k}']):.4f}" for k in SHARES]
                + [int(m[f]) for f in MODE_FLAGS]
                + [int(s["converged"])]
            )
    return _csv(header, rows)
