"""Python entry points that mirror the commands: a sweep file in, a labelled Dataset out.

``run_sweep`` is what ``balloonjax sweep`` runs (without writing the report); ``run_sensitivity``
what ``balloonjax sensitivity`` runs; ``run_stability`` and ``run_calibration`` what ``balloonjax
stability`` and ``balloonjax calibrate`` run. Call
``balloonjax.solve.devices.use_cpu_cores()`` first to use every core, as the CLI does.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import xarray as xr

from balloonjax.errors import OutputError, UserError
from balloonjax.io import cluster, config, html, page_studies, page_sweep, results
from balloonjax.io.config import ConfigError, SweepConfig
from balloonjax.io.config.site import load_site
from balloonjax.io.files import atomic_write_text
from balloonjax.io.store import ChunkStore, ZarrStore, stored_chunk_size
from balloonjax.solve.devices import batch_devices
from balloonjax.studies import calibration, mechanism, risk, seeds, sensitivity, site, stability, sweep
from balloonjax.studies.site import SiteConfig


def load(source: SweepConfig | str | Path | dict, *, steady_only: bool = False) -> SweepConfig:
    """A validated sweep: a path is read and checked, a dict is taken as the file's parsed TOML tables,
    a SweepConfig passes through. ``steady_only``: for a study that takes no time step, an RK4 step
    past its limit is not refused (:func:`balloonjax.io.config.parse`)."""
    if isinstance(source, SweepConfig):
        return source
    if isinstance(source, dict):
        return config.parse(source, "<dict>", steady_only=steady_only)
    if isinstance(source, (str, Path)):
        return config.load(source, steady_only=steady_only)
    raise ConfigError(
        f"sweep source = {source!r}: must be a path to a sweep file, a dict of its tables or a SweepConfig"
    )


def file_attrs(cfg: SweepConfig) -> dict[str, str]:
    """Attributes naming the sweep file a result came from (its path and its text)."""
    return {"sweep_file": cfg.source, "sweep_toml": cfg.text}


def run_sweep(
    source: SweepConfig | str | Path | dict,
    *,
    out_dir: Path | None = None,
    chunk: int | None = None,
    overwrite: bool = False,
    devices: int | None = None,
    on_chunk: Callable[[int, bool], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_compiled: Callable[[float], None] | None = None,
    programs=None,
    client=None,
    on_task: Callable[[dict], None] | None = None,
    cache_dir: Path | None = None,
    on_mechanism: Callable[[int], None] | None = None,
) -> xr.Dataset:
    """Run (or, with ``out_dir``, resume) a sweep and return its Dataset with risk classes (and, when
    the file has a [stability] table, each steady wind's least-damped damping ratio).

    With ``out_dir`` finished chunks are stored in ``out_dir/chunks`` and a rerun computes only the
    rest. ``on_chunk`` / ``should_stop`` / ``on_compiled`` / ``programs`` (a
    :class:`balloonjax.io.programs.ProgramCache`): see :func:`balloonjax.studies.sweep.compute`.
    ``client`` (a Dask ``Client``, :func:`balloonjax.io.cluster.connect`) runs the chunks as tasks on
    its cluster into the Zarr store ``out_dir/results.zarr`` (``chunk`` default: sized from the
    workers' memory; ``on_task``: each task's timings; ``cache_dir``: the workers' compilation cache,
    as :func:`balloonjax.solve.devices.use_compilation_cache`); the Dataset's histories then stay lazy.
    ``on_mechanism(n_points)``: before the linear modes of the caution and unsafe verdicts' steady winds
    are computed (:func:`balloonjax.studies.mechanism.attribute`).
    """
    cfg = load(source)
    cfg.require_steps()
    spec = cfg.sweep
    if client is not None and out_dir is None:
        raise ConfigError("a sweep on a Dask cluster needs out_dir: its workers write into out_dir/results.zarr")
    size = chunk_size(cfg, chunk, devices=devices, client=client, out_dir=out_dir)
    if client is not None:
        with ZarrStore(out_dir, spec, size, overwrite) as store:
            cluster.compute(
                spec,
                client,
                store,
                cache_dir=str(cache_dir) if cache_dir is not None else None,
                on_chunk=on_chunk,
                should_stop=should_stop,
                on_task=on_task,
            )
            ds = _judged(cfg, store.flat(), on_mechanism)
            store.save_verdicts(ds, _verdict_key(cfg))
        return ds
    store = ChunkStore(out_dir, spec, size, overwrite) if out_dir is not None else None
    try:
        flat = sweep.compute(
            spec,
            chunk=size,
            devices=devices,
            store=store,
            on_chunk=on_chunk,
            should_stop=should_stop,
            on_compiled=on_compiled,
            programs=programs,
        )
    finally:
        if store is not None:
            store.close()
    return _judged(cfg, flat, on_mechanism)


def chunk_size(cfg: SweepConfig, chunk: int | None = None, *, devices=None, client=None, out_dir=None) -> int:
    """Scenarios per chunk: ``chunk``; else, on a Dask cluster, the size its store in ``out_dir`` was made
    with (a resume on other workers keeps it) or one sized from the workers' memory; else from this
    process's devices (:func:`balloonjax.studies.sweep.chunk_size`)."""
    spec = cfg.sweep
    if chunk is None and client is not None:
        stored = stored_chunk_size(out_dir, spec) if out_dir is not None else None
        chunk = stored if stored is not None else cluster.chunk_size(spec, cluster.workers_of(client))
    elif chunk is None:
        chunk = sweep.chunk_size(spec, len(batch_devices(devices)))
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ConfigError(f"chunk = {chunk!r}: must be an integer >= 1 (scenarios per compiled call)")
    return chunk


def stored_sweep(source: SweepConfig | str | Path | dict, out_dir: Path, *, mechanism: bool = True) -> xr.Dataset:
    """The Dataset of a finished sweep in the Zarr store ``out_dir/results.zarr`` (histories lazy), with
    the verdicts the store holds when this same file judged them (:meth:`ZarrStore.save_verdicts`); else
    judged again, with each verdict's mechanism and a [stability] table's damping unless ``mechanism``
    is false (the store holds the simulation)."""
    cfg = load(source)
    key = _verdict_key(cfg)  # (the file's own settings, before any is switched off here)
    if not mechanism:  # (nor the [stability] table's damping: neither is in the store)
        cfg = dataclasses.replace(cfg, mechanism=dataclasses.replace(cfg.mechanism, enabled=False), stability=None)
    size = stored_chunk_size(out_dir, cfg.sweep)
    if size is None:
        raise ConfigError(f"{out_dir}: holds no store of {cfg.source} (no matching chunks/manifest.json)")
    with ZarrStore(out_dir, cfg.sweep, size) as store:
        missing = [i for i in range(store.n_chunks) if not store.done(i)]
        if missing:
            raise ConfigError(
                f"{out_dir}: {len(missing)} of {store.n_chunks} chunks are not finished (first: {missing[0]}); "
                "run the sweep again to finish them"
            )
        flat, kept = store.flat(), store.verdicts(key)
    if kept is None:
        return _judged(cfg, flat)
    spec = cfg.sweep
    ds = sweep.to_dataset(spec, flat, file_attrs(cfg))
    for name, (dims, values, attrs) in kept["variables"].items():
        if name not in ds:  # (the final shape by axis: to_dataset makes it)
            ds[name] = ((*spec.dims, *dims[1:]), values.reshape(*spec.shape, *values.shape[1:]), attrs)
    ds.attrs.update(kept["attrs"])
    return ds


def _verdict_key(cfg: SweepConfig) -> str:
    """What judges a sweep's results: the file's text and its thresholds, mechanism and stability settings
    (a dict or an edited config has no text of its own; the file's path is left out: `balloonjax report`
    reads the output directory's copy of it)."""
    judge = (cfg.text, cfg.risk, cfg.mechanism, cfg.stability)
    return hashlib.sha256(repr(judge).encode()).hexdigest()[:16]


def _judged(cfg: SweepConfig, flat, on_mechanism: Callable[[int], None] | None = None) -> xr.Dataset:
    """A sweep's flat chunk arrays as the labelled Dataset with risk classes (and damping, with [stability])
    and each verdict's mechanism (its seconds in the attribute ``mechanism_time_s``)."""
    spec = cfg.sweep
    ds = risk.classify(sweep.to_dataset(spec, flat, file_attrs(cfg)), cfg.risk)
    if cfg.stability is not None:  # the least-damped mode of each scenario's steady wind, as one more column
        modes = stability.stability_dataset(spec, dataclasses.replace(cfg.stability, params=()))
        ds["least_damped_zeta"] = modes["least_damped_zeta"].broadcast_like(ds["risk_class"])
    t0 = time.perf_counter()
    ds = mechanism.attribute(ds, spec, cfg.mechanism, on_mechanism)
    ds.attrs["mechanism_time_s"] = time.perf_counter() - t0
    return ds


def run_site(source: str | Path, sweep_dir: Path | None = None) -> tuple[xr.Dataset, SiteConfig, Path]:
    """A site climate (a file's [climate] and [fatigue]) weighting a finished seed sweep in ``sweep_dir``
    (default: the file's own [output].dir when it is a sweep file): (the site Dataset, its config, the
    sweep directory). The sweep is read from its results.nc, else its Zarr store, never recomputed."""
    path = Path(source)
    data, site_cfg = load_site(path)
    if sweep_dir is None:
        if "system" not in data:
            raise ConfigError(f"{path}: holds no sweep ([system]): give the finished sweep's directory (--sweep DIR)")
        sweep_dir = load(path).out_dir
    sweep_dir = Path(sweep_dir)
    if not (sweep_dir / "sweep.toml").is_file():
        raise ConfigError(f"{sweep_dir}: no sweep.toml: not the output directory of a finished sweep")
    cfg = load(sweep_dir / "sweep.toml")
    if (sweep_dir / "results.nc").is_file():
        ds = results.open_results(sweep_dir / "results.nc")
    elif (sweep_dir / "results.zarr").exists():
        ds = stored_sweep(cfg, sweep_dir)
    else:
        raise ConfigError(f"{sweep_dir}: neither results.nc nor results.zarr: the sweep has not finished")
    wind = cfg.sweep.params.wind
    site_ds = site.site_dataset(ds, site_cfg, cfg.risk, float(wind.turbulence_intensity), site.transient_of(wind))
    return site_ds, site_cfg, sweep_dir


def run_sensitivity(
    source: SweepConfig | str | Path | dict,
    *,
    on_compiled: Callable[[float], None] | None = None,
    on_points: Callable[[int], None] | None = None,
) -> xr.Dataset:
    """Gradients of the steady outputs over the file's grid (its [sensitivity] table, else the defaults:
    every parameter, the tornado at the highest speed); the callbacks:
    see :func:`balloonjax.studies.sensitivity.sensitivity_dataset`."""
    cfg = with_sensitivity(load(source, steady_only=True))
    return sensitivity.sensitivity_dataset(
        cfg.sweep, cfg.sensitivity, file_attrs(cfg), on_compiled=on_compiled, on_points=on_points
    )


def run_stability(
    source: SweepConfig | str | Path | dict,
    *,
    on_compiled: Callable[[float], None] | None = None,
    on_points: Callable[[int], None] | None = None,
) -> xr.Dataset:
    """Modes of the linearised system over the file's steady winds (its [stability] table; without
    one, the defaults of :class:`~balloonjax.studies.stability.StabilityConfig`). Callbacks: as
    :func:`run_sensitivity`."""
    cfg = with_stability(load(source, steady_only=True))
    return stability.stability_dataset(
        cfg.sweep, cfg.stability, file_attrs(cfg), on_compiled=on_compiled, on_points=on_points
    )


def with_sensitivity(cfg: SweepConfig) -> SweepConfig:
    """The config, with the default [sensitivity] table when it has none (every parameter, the tornado
    at the highest speed; checked as the file's would be)."""
    if cfg.sensitivity is not None:
        return cfg
    return dataclasses.replace(cfg, sensitivity=config.default_sensitivity(cfg))


def with_stability(cfg: SweepConfig) -> SweepConfig:
    """The config, with the default [stability] table when it has none (checked as the file's would be)."""
    if cfg.stability is not None:
        return cfg
    return dataclasses.replace(cfg, stability=config.default_stability(cfg))


def run_calibration(
    source: SweepConfig | str | Path | dict,
    *,
    on_start: Callable[[int, float], None] | None = None,
    on_step: Callable[[int, int, float], None] | None = None,
) -> calibration.FitResult:
    """Fit the file's [calibration] free parameters to its targets (Levenberg-Marquardt from each
    start; ``on_step(k, i, cost)`` after its step i of start k, ``on_start(k, cost)`` after start k)."""
    cfg = load(source, steady_only=True)  # (refused still when a peak target or a series steps in time)
    if cfg.calibration is None:
        raise ConfigError(f"{cfg.source}: [calibration] table missing ([[calibration.free]], [[calibration.target]])")
    sim = cfg.sweep.sim
    return calibration.fit(
        cfg.sweep.params,
        cfg.calibration,
        dt_s=sim.dt_s,
        output_dt_s=sim.output_dt_s,
        method=sim.method,
        on_start=on_start,
        on_step=on_step,
    )


# what each study leaves in its directory for the page (the sweep's results.nc or its Zarr store)
_PAGE_SOURCES = ("results.nc", "results.zarr", "modes.nc", "sensitivity.nc", "calibration.json", "climate.nc")


def _read(path: Path, reader):
    """``reader(path)``, or one line naming the file when it cannot be read."""
    try:
        return reader(path)
    except UserError:
        raise
    except Exception as e:  # a damaged file: netCDF, JSON and CSV readers raise their own kinds
        raise OutputError(f"{path}: cannot be read ({type(e).__name__}: {e}); run the study again") from None


def _needs(ds, path: Path, names) -> None:
    missing = [k for k in names if k not in ds]
    if missing:
        raise OutputError(f"{path}: has no {', '.join(missing)}: not a finished balloonjax output")


def _built(path: Path | str, build, *args) -> html.Section:
    """``build(*args)``, or one line naming the file when it lacks a variable or attribute the page reads."""
    try:
        return build(*args)
    except KeyError as e:  # xarray's message names the variable first, among suggestions
        what = re.search(r"'([^']+)'", str(e.args[0] if e.args else e))
        name = repr(what.group(1)) if what else str(e)
        raise OutputError(f"{path}: has no {name}: not a finished balloonjax output (run the study again)") from None


def _sweep_config(out_dir: Path) -> SweepConfig:
    """The sweep's copy of its file, for its thresholds; a relative path in it (a means CSV, a record) is
    read from where the command runs when it is not beside the copy (as the sweep itself read it)."""
    path = out_dir / "sweep.toml"
    if not path.is_file():
        raise OutputError(f"{path}: missing (the sweep's thresholds are read from it)")
    try:
        return load(path)
    except ConfigError as first:
        text = path.read_text(encoding="utf-8")
        try:
            return config.parse(tomllib.loads(text), str(path), text, base_dir=Path.cwd())
        except (ConfigError, tomllib.TOMLDecodeError):
            raise OutputError(f"{first}") from None


def page_sections(out_dir: Path, max_histories: int = page_sweep.MAX_HISTORIES) -> list[html.Section]:
    """The sections of report.html from what a finished study left in ``out_dir`` (read, never
    recomputed or modified); one line naming what is missing or damaged."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise OutputError(f"{out_dir}: no such directory")
    found = [n for n in _PAGE_SOURCES if (out_dir / n).exists()]
    if not found:
        raise OutputError(f"{out_dir}: holds no study output (none of {', '.join(_PAGE_SOURCES)})")
    sections = []
    if "results.nc" in found or "results.zarr" in found:
        cfg = _sweep_config(out_dir)
        where = out_dir / ("results.nc" if "results.nc" in found else "results.zarr")
        if "results.nc" in found:
            ds = _read(where, results.open_results)
        else:
            ds = _read(out_dir, lambda d: stored_sweep(cfg, d, mechanism=False))
        _needs(ds, where, ["risk_class", "status", "driving_limit", *(f"margin_{k}" for k in risk.LIMITS)])
        st = None
        if seeds.SEED_DIM in ds.dims:
            if not (out_dir / "seed_statistics.nc").is_file():
                raise OutputError(f"{out_dir / 'seed_statistics.nc'}: missing (the sweep has a seed axis)")
            st = _read(out_dir / "seed_statistics.nc", results.open_results)
        label = where if st is None else f"{where} or {out_dir / 'seed_statistics.nc'}"
        sections.append(_built(label, page_sweep.section, ds, cfg.risk, st, max_histories))
    for name, study in (
        ("modes.nc", page_studies.stability_section),
        ("sensitivity.nc", page_studies.sensitivity_section),
        ("climate.nc", page_studies.climate_section),
    ):
        if name in found:
            sections.append(_built(out_dir / name, study, _read(out_dir / name, results.open_results)))
    if "calibration.json" in found:
        if not (out_dir / "residuals.csv").is_file():
            raise OutputError(f"{out_dir / 'residuals.csv'}: missing (calibration.json is there)")
        fit = _read(out_dir / "calibration.json", lambda p: json.loads(p.read_text()))
        table = _read(out_dir / "residuals.csv", pd.read_csv)
        sections.append(_built(out_dir / "calibration.json", page_studies.calibration_section, fit, table))
    return sections


def write_report(out_dir: Path, max_histories: int = page_sweep.MAX_HISTORIES) -> Path:
    """report.html in ``out_dir``: one self-contained page of every study there (docs/model.md §23)."""
    if isinstance(max_histories, bool) or not isinstance(max_histories, int) or max_histories < 1:
        raise ConfigError(f"max_histories = {max_histories!r}: must be an integer >= 1 (scenarios with histories)")
    sections = page_sections(out_dir, max_histories)
    return atomic_write_text(
        Path(out_dir) / html.PAGE_NAME, html.page(f"balloonjax report: {Path(out_dir).name}", sections)
    )
