"""The implicit step's gates (docs/validation.md): TR-BDF2 against RK4 on the same cases, by metric.

    python benchmarks/implicit_gates.py [--out benchmarks/IMPLICIT_GATES.md]

The full system (Table 4) at n = 20, 150 s: ramps of 1, 10 and 40 s from 10 s to 5, 10, 15 and 20 m/s with
5 m/s downdrafts, none and updrafts (36 scenarios), and 1-cosine vertical gusts of -6 and +6 m/s (10.5 s, at
60 s) in a settled 5 m/s wind. Reference: RK4 at dt 2.5 ms; TR-BDF2 at dt 0.05 and 0.1 s with the default
Newton settings and tolerance, each a sweep: what it reports, its RK4 re-runs of the scenarios it flagged
included (how many: the re-run column). Each cell is the largest deviation over the scenarios; a gate
holds when it is within its bound. The last column: the same peak-tension deviation over the flagged
scenarios' own implicit numbers (re-runs off): what the re-runs replaced.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import study_report  # benchmarks/ is on the path of a script run from it

from balloonjax.io import config
from balloonjax.solve import devices
from balloonjax.studies import sweep
from balloonjax.studies.seeds import PEAKS

DURATION_S, OUTPUT_DT_S, SEGMENTS, REFERENCE_DT_S = 150.0, 0.5, 20, 2.5e-3
IMPLICIT_DT_S = (0.05, 0.1)
CASES = {
    "ramps": {
        "wind": {"speed_m_s": [5.0, 10.0, 15.0, 20.0], "ramp_s": [1.0, 10.0, 40.0], "vertical_m_s": [-5.0, 0.0, 5.0]}
    },
    "1-cosine gusts": {
        "wind": {"kind": "1-cosine", "speed_m_s": 5.0, "ramp_s": 10.0, "gust": {"start_s": 60.0, "duration_s": 10.5}},
        "axes": {"wind.gust_vertical_m_s": [-6.0, 6.0]},
    },
    "turbulence": {
        "wind": {
            "kind": "turbulence",
            "ramp_s": 10.0,
            "turbulence": {"spectrum": "von-karman", "intensity": 0.15, "coherence": "iec", "seeds": 5},
        },
        "axes": {"wind.speed_m_s": [8.0, 16.0]},
        "integration": {"duration_s": 600.0, "output_dt_s": 1.0},
    },
}
# metric: (label, bound, relative?) -- docs/validation.md's gates
GATES = {
    "peak_main_tension_n": ("peak main tension", 5e-3, True),
    "steady_main_tension_n": ("steady main tension", 5e-4, True),
    "peak_abs_offset_m": ("peak offset", 5e-3, True),
    "min_knot_height_m": ("lowest knot height [m]", 0.5, False),
    "max_pitch_excursion_deg": ("pitch excursion", 2e-2, True),
}


def spec(case: str, method: str, dt_s: float):
    integration = {"duration_s": DURATION_S, "output_dt_s": OUTPUT_DT_S, **CASES[case].get("integration", {})}
    table = {
        "system": {"preset": "full", "segments": SEGMENTS},
        **{k: v for k, v in CASES[case].items()},
        "integration": {**integration, "dt_s": dt_s, "method": method},
    }
    table["wind"] = {"start_s": 10.0, **table["wind"]}
    return config.parse(table, f"{case}.toml").sweep


def bad_tail(values: np.ndarray, high_is_bad: bool, q: float) -> np.ndarray:
    """The sweep's seed quantile of the bad tail (seeds.seed_quantile: the order statistic "higher",
    of -x for a minimum) over the last axis."""
    sign = 1.0 if high_is_bad else -1.0
    return sign * np.nanquantile(sign * values, q, axis=-1, method="higher")  # NaN seeds left out, as there


def seed_noise(got: np.ndarray, ref: np.ndarray, high_is_bad: bool, q: float = 0.9, draws: int = 4000) -> float:
    """Largest |P90(got) - P90(ref)| over the conditions (rows) in units of the seeds' own sampling noise:
    the bootstrap standard deviation of the reference's P90 over resampled seeds (columns)."""
    rng = np.random.default_rng(0)
    picks = rng.integers(0, ref.shape[-1], size=(draws, ref.shape[-1]))
    noise = np.std(bad_tail(ref[:, picks], high_is_bad, q), axis=-1)
    diff = np.abs(bad_tail(got, high_is_bad, q) - bad_tail(ref, high_is_bad, q))
    return float(np.max(np.where(diff == 0.0, 0.0, diff / noise)))  # no noise and no difference: 0


def gate_deviations(got: dict, ref: dict, seeds: int | None = None) -> dict[str, float]:
    """Largest deviation of each GATES metric of ``got`` from ``ref`` (flat arrays by metric name, relative
    where the gate is) and, with ``seeds`` (the grid's last axis), ``p90_noise``: the largest P90 over seeds
    deviation in units of the seeds' noise (:func:`seed_noise`), NaN without."""
    out = {}
    for key, (_, _, relative) in GATES.items():
        a, b = np.asarray(got[key]), np.asarray(ref[key])
        out[key] = float(np.max(np.abs(a - b) / (np.abs(b) if relative else 1.0)))
    high = dict(PEAKS)
    out["p90_noise"] = (
        np.nan
        if seeds is None
        else max(
            seed_noise(np.reshape(got[k], (-1, seeds)), np.reshape(ref[k], (-1, seeds)), high.get(k, True))
            for k in GATES
        )
    )
    return out


def deviations(case: str, dt_s: float) -> dict[str, float]:
    """Largest deviation of each GATES metric of the TR-BDF2 sweep at dt_s (its RK4 re-runs included)
    from RK4 on ``case`` (relative where the gate is); ``rerun``: how many it re-ran; ``flagged_peak``:
    the peak-tension deviation of those scenarios' implicit runs (0 when none)."""
    implicit = spec(case, "trbdf2", dt_s)
    got, ref = sweep.compute(implicit), sweep.compute(spec(case, "rk4", REFERENCE_DT_S))
    seeds = CASES[case]["wind"].get("turbulence", {}).get("seeds")  # the seed axis is the grid's last
    out = gate_deviations({k: got[f"m_{k}"] for k in GATES}, {k: ref[f"m_{k}"] for k in GATES}, seeds)
    flagged = got["m_rerun"] == 1.0
    out["rerun"] = int(flagged.sum())
    out["flagged_peak"] = 0.0
    if flagged.any():
        loose = dataclasses.replace(implicit.sim, tolerance=1e9)  # only a non-finite run is re-run (inf here)
        raw = sweep.compute(dataclasses.replace(implicit, sim=loose))
        a = np.where(raw["m_rerun"] == 1.0, np.inf, raw["m_peak_main_tension_n"])[flagged]
        b = ref["m_peak_main_tension_n"][flagged]
        out["flagged_peak"] = float(np.max(np.abs(a - b) / b))
    return out


def cells_of(d: dict[str, float]) -> str:
    """The GATES cells of a table row, each marked "(over)" when outside its bound."""
    return " | ".join(f"{d[k]:.2e}{'' if d[k] <= bound else ' (over)'}" for k, (_, bound, _) in GATES.items())


def main() -> int:
    devices.use_cpu_cores()
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("IMPLICIT_GATES.md"))
    args = ap.parse_args()
    head = " | ".join(f"{label} (gate {bound:g})" for label, bound, _ in GATES.values())
    lines = [
        *study_report.preamble("Implicit TR-BDF2 against RK4: the gates", __file__, __doc__),
        f"| case | dt [s] | {head} | P90 over seeds / seeds' noise (gate 1) | re-run with RK4 "
        "| their implicit peak tension |",
        "|---|---|" + "---|" * (len(GATES) + 3),
    ]
    for case in CASES:
        for dt in IMPLICIT_DT_S:
            d = deviations(case, dt)
            cells = cells_of(d)
            p90 = "-" if np.isnan(d["p90_noise"]) else f"{d['p90_noise']:.2e}{'' if d['p90_noise'] <= 1 else ' (over)'}"
            lines.append(f"| {case} | {dt:g} | {cells} | {p90} | {d['rerun']} | {d['flagged_peak']:.2e} |")
            print(lines[-1], flush=True)
    return study_report.publish(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())
