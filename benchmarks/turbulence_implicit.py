"""The 1000-scenario turbulence study end to end: RK4 against TR-BDF2, against the gates.

    python benchmarks/turbulence_implicit.py [--segments 10] [--out benchmarks/TURBULENCE_IMPLICIT.md]

sweeps/turbulence.toml (50 conditions x 20 seeds, 600 s; n = 10 by default) run by ``balloonjax sweep``
in a child process per variant, each into a fresh output directory with one fresh compilation cache:
RK4 at 2.5 ms (the gates' reference), RK4 at the preset's 5 ms, TR-BDF2 at 0.05 and 0.1 s (default
Newton settings and tolerance; its flagged scenarios re-run with RK4 as a sweep does). The times are the
command's own final line (compile, simulate, mechanism, write); the accuracy columns are the gates of
benchmarks/implicit_gates.py against the reference's results.nc (largest deviation over the scenarios,
and the P90 over seeds in units of the seeds' own bootstrap noise).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import implicit_gates  # benchmarks/ is on the path of a script run from it
import study_report
import tomli_w
import xarray as xr

from balloonjax.studies.seeds import SEED_DIM

ROOT = Path(__file__).resolve().parents[1]
PRESET = ROOT / "sweeps" / "turbulence.toml"
VARIANTS = (("rk4", 2.5e-3), ("rk4", 5e-3), ("trbdf2", 0.05), ("trbdf2", 0.1))  # the first is the reference
_TIMES = r"done in ([\d.]+) s \(compile ([\d.]+) s, simulate ([\d.]+) s, mechanism ([\d.]+) s, write ([\d.]+) s"


def run(method: str, dt_s: float, segments: int, tmp: Path) -> tuple[dict, xr.Dataset]:
    table = tomllib.loads(PRESET.read_text())
    table["system"]["segments"] = segments
    table["integration"].update(method=method, dt_s=dt_s)
    out = tmp / f"{method}_{dt_s:g}"
    table["output"]["dir"] = str(out)
    path = tmp / f"{method}_{dt_s:g}.toml"
    path.write_text(tomli_w.dumps(table))
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["BALLOONJAX_CACHE_DIR"] = str(tmp / f"cache_{method}_{dt_s:g}")
    argv = [sys.executable, "-m", "balloonjax.cli", "sweep", str(path), "--no-progress"]
    text = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, check=True).stdout
    total, compile_s, sim, mech, write = map(float, re.search(_TIMES, text).groups())
    times = {"total": total, "compile": compile_s, "simulate": sim, "mechanism": mech, "write": write}
    return times, xr.load_dataset(out / "results.nc")


def accuracy(got: xr.Dataset, ref: xr.Dataset) -> dict[str, float]:
    def flat(ds):  # the seed axis last, as implicit_gates.gate_deviations reads it
        return {k: ds[k].transpose(..., SEED_DIM).values for k in implicit_gates.GATES}

    out = implicit_gates.gate_deviations(flat(got), flat(ref), ref.sizes[SEED_DIM])
    out["rerun"] = int(got["rerun"].sum()) if "rerun" in got else 0
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--segments", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("TURBULENCE_IMPLICIT.md"))
    args = ap.parse_args()
    gates = " | ".join(f"{label}" for label, _, _ in implicit_gates.GATES.values())
    lines = [
        *study_report.preamble("Turbulence study end to end: RK4 against TR-BDF2", __file__, __doc__),
        f"n = {args.segments}.",
        "",
        "| method | dt [s] | total [s] | compile | simulate | mechanism | write | speed-up over the preset's RK4 "
        f"| {gates} | P90 / seeds' noise | re-run with RK4 |",
        "|---|---|---|---|---|---|---|---|" + "---|" * (len(implicit_gates.GATES) + 2),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        runs = [(m, dt, *run(m, dt, args.segments, Path(tmp))) for m, dt in VARIANTS]
    ref = runs[0][3]
    preset_total = next(t["total"] for m, dt, t, _ in runs if (m, dt) == ("rk4", 5e-3))
    for method, dt, t, ds in runs:
        a = accuracy(ds, ref)
        cells = implicit_gates.cells_of(a)
        lines.append(
            f"| {method} | {dt:g} | {t['total']:.1f} | {t['compile']:.1f} | {t['simulate']:.1f} | {t['mechanism']:.1f} "
            f"| {t['write']:.1f} | {preset_total / t['total']:.2f}x | {cells} | {a['p90_noise']:.2e} | {a['rerun']} |"
        )
        print(lines[-1], flush=True)
    return study_report.publish(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())
