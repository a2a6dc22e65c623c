"""The site climate's post-processing against the sweep it reads (docs/model.md §22): seconds and peak
memory of `studies.site.site_dataset` on hand-made seed sweeps of 1e3 and 1e4 scenarios (600 s histories
every 0.5 s, as fatigue needs them), and of 1e4 and 1e5 scenarios whose chunks counted their own rainflow
cycles (a sweep with [climate]: no history is read) beside the sweep's own estimated time for as many
scenarios (sweep.estimate, n = 10, turbulence), one process. Writes benchmarks/CLIMATE_COST.md.

    python benchmarks/climate_cost.py
"""

from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import xarray as xr

from balloonjax import api
from balloonjax.io.config.site import parse_site
from balloonjax.studies import risk, seeds, site, sweep

HERE = Path(__file__).parent
SEEDS = 20
INTENSITIES = np.array([0.05, 0.10, 0.15, 0.20, 0.25])


def synthetic(n_speeds: int, counted: bool = False) -> xr.Dataset:
    """A classified seed sweep by hand; ``counted``: with each chunk's rainflow counts (as a sweep with
    [climate] makes them, sweep.chunk_fatigue) instead of histories."""
    rng = np.random.default_rng(0)
    speeds = np.linspace(2.0, 20.0, n_speeds)
    t = np.arange(0.0, 600.25, 0.5)
    shape = (n_speeds, INTENSITIES.size, SEEDS)
    u = np.meshgrid(speeds, INTENSITIES, np.arange(SEEDS), indexing="ij")[0]
    util = 0.04 * u + rng.uniform(0.0, 0.2, shape)
    dims = ("speed_m_s", "turbulence_intensity", seeds.SEED_DIM)
    zero = np.zeros(shape)
    data = {f"margin_{k}": (dims, 1.0 - util if k == "tension" else zero + 1.0) for k in risk.LIMITS}
    data.update(status=(dims, zero.astype(np.int8)), ground_contact=(dims, zero))
    data["risk_class"] = (dims, risk.class_of(util, risk.RiskLimits()).astype(np.int8))
    for name, scale in (("peak_main_tension_n", 2e4), ("peak_anchor_tension_n", 1.9e4), ("peak_abs_offset_m", 100.0)):
        data[name] = (dims, scale * (1.0 + util))
    for name in ("max_pitch_excursion_deg", "min_knot_height_m", "max_snap_tension_n", "slack_time_s"):
        data[name] = (dims, zero)
    phase = rng.uniform(0.0, 2 * np.pi, shape + (2,))  # a bounce ring on a slow gust, per scenario
    wave = (
        1.5e4 + 2e3 * np.sin(2 * np.pi * t / 4.4 + phase[..., :1]) + 5e2 * np.sin(2 * np.pi * t / 37.0 + phase[..., 1:])
    )
    if counted:
        count = site.fatigue_count(CFG, LIMITS, 0.0)
        how = count.settings()
        bins = count.fatigue.range_bins
        for name in site.FATIGUE_HISTORIES:
            data[f"fatigue_damage_{name}"] = (dims, rng.uniform(0.0, 1e-6, shape), how)
            cells = rng.poisson(2.0, shape + (bins, bins)).astype(np.float32)
            data[f"fatigue_cycles_{name}"] = (dims + ("fatigue_range_bin", "fatigue_mean_bin"), cells, how)
        del wave
    else:
        data["history_main_tension_n"] = (dims + ("time_s",), wave)
        data["history_anchor_tension_n"] = (dims + ("time_s",), 0.95 * wave)
    return xr.Dataset(
        data,
        coords={
            "speed_m_s": speeds,
            "turbulence_intensity": INTENSITIES,
            seeds.SEED_DIM: np.arange(SEEDS, dtype=float),
            "time_s": t,
        },
    )


CFG = parse_site(
    {
        "climate": {
            "weibull_k": 2.0,
            "weibull_a_m_s": 8.0,
            "intensity_model": "lognormal",
            "intensity": 0.12,
            "intensity_sd": 0.04,
        }
    },
    "bench",
)
LIMITS = risk.RiskLimits(breaking_load_n=6e4)


def main() -> int:
    cfg = CFG
    spec = api.load(HERE.parent / "sweeps" / "turbulence.toml").sweep
    rows = [
        "| scenarios | fatigue from | climate post-processing [s] | peak memory [MB] | the sweep, estimated [s] "
        "| ratio |",
        "|---|---|---|---|---|---|",
    ]
    for n_speeds, counted in ((10, False), (100, False), (100, True), (1000, True)):
        ds = synthetic(n_speeds, counted)
        n = ds["risk_class"].size
        tracemalloc.start()
        t0 = time.perf_counter()
        site.site_dataset(ds, cfg, LIMITS, 0.1)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        scaled = dataclasses_replace_axes(spec, n)
        est = sweep.estimate(scaled, 64, 2)[1]
        source = "the chunks' counts" if counted else "histories"
        rows.append(f"| {n} | {source} | {seconds:.1f} | {peak:.0f} | {est:.0f} | {seconds / est:.3f} |")
        print(rows[-1], flush=True)
    text = (
        "# Climate post-processing against the sweep\n\n" + __doc__.split("\n\n")[0] + "\n\n" + "\n".join(rows) + "\n"
    )
    (HERE / "CLIMATE_COST.md").write_text(text)
    return 0


def dataclasses_replace_axes(spec, n):
    import dataclasses

    return dataclasses.replace(spec, axes=(sweep.Axis("wind.speed_m_s", tuple(np.linspace(2.0, 20.0, n))),))


if __name__ == "__main__":
    sys.exit(main())
