"""Each study command's compile notice against the compile time it then takes.

    python benchmarks/compile_notice.py [--only sweep stability ...]

Every command that compiles says so before it starts: "compiling ~N s the first time for this system,
cached next time" (the sweep: "+ compilation (~N s, ~M s once cached)"). Here each command runs twice
on its preset, in child processes sharing one new cache directory (BALLOONJAX_CACHE_DIR). The
first run compiles; the second finds the compiled programs. The compile time is the first wall time
less the second, and it is set against the sum of the notices' estimates (a sweep prints two: its
runner's and the mechanism's linearisation). The sweep's estimate of its whole wall
time (the simulation + the first compile) is checked too. Writes benchmarks/COMPILE_NOTICE.md;
nothing is asserted (the goal: each estimate within a factor of 2 on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = {  # command: its preset
    "sweep": "sweeps/quick.toml",
    "stability": "sweeps/stability_scaled.toml",
    "sensitivity": "sweeps/sensitivity.toml",
    "calibrate": "sweeps/calibrate_paper.toml",
}
_SECONDS = r"(\d+(?:\.\d+)?) (s|min)"


def _seconds(match: re.Match, at: int = 1) -> float:
    value, unit = float(match.group(at)), match.group(at + 1)
    return value * 60.0 if unit == "min" else value


def _run(command: str, preset: str, cache: Path, out: Path) -> tuple[float, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["BALLOONJAX_CACHE_DIR"] = str(cache)
    argv = [sys.executable, "-m", "balloonjax.cli", command, preset, "--out", str(out), "--no-progress"]
    t0 = time.perf_counter()
    r = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, r.stdout


def measure(command: str, preset: str) -> dict:
    """Both runs of one command, the notice's estimates and the measured compile time."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        first, text = _run(command, preset, tmp / "cache", tmp / "a")
        second, _ = _run(command, preset, tmp / "cache", tmp / "b")
    row = {"command": command, "preset": preset, "first_s": first, "second_s": second, "compile_s": first - second}
    # every notice the run printed (a sweep: its runner's, then the mechanism's linearisation)
    row["estimate_s"] = sum(_seconds(m) for m in re.finditer(r"compil(?:ing |ation \()~" + _SECONDS, text))
    if command == "sweep":
        row["wall_estimate_s"] = _seconds(re.search(r"estimated ~" + _SECONDS, text)) + row["estimate_s"]
    return row


def _kept_rows() -> list[dict]:
    """The rows of the last COMPILE_NOTICE.md (the sweep's wall estimate from its closing sentence)."""
    path = ROOT / "benchmarks" / "COMPILE_NOTICE.md"
    text = path.read_text() if path.exists() else ""
    rows = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 7 and cells[0] in COMMANDS:
            first, second, compile_s, notice = (float(c) for c in cells[2:6])
            row = {"command": cells[0], "preset": cells[1], "first_s": first, "second_s": second}
            rows.append(row | {"compile_s": compile_s, "estimate_s": notice})
    wall = re.search(r"compilation\): (\d+) s against", text)
    for r in rows:
        if r["command"] == "sweep" and wall:
            r["wall_estimate_s"] = float(wall.group(1))
    return rows


def markdown(rows: list[dict]) -> str:
    lines = [
        "# Compile notices against the measured compile time",
        "",
        f"`python benchmarks/compile_notice.py`: {' '.join(__doc__.split(chr(10) + chr(10))[2].split())}",
        "",
        "| command | preset | first run [s] | second run [s] | compile = first - second [s] | notice [s] "
        "| measured / notice |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['command']} | {r['preset']} | {r['first_s']:.1f} | {r['second_s']:.1f} | {r['compile_s']:.1f} | "
            f"{r['estimate_s']:.0f} | {r['compile_s'] / r['estimate_s']:.2f} |"
        )
    for r in rows:
        if "wall_estimate_s" in r:
            lines += [
                "",
                f"The sweep's estimate of its first run (simulation + compilation): {r['wall_estimate_s']:.0f} s "
                f"against {r['first_s']:.1f} s measured ({r['first_s'] / r['wall_estimate_s']:.2f}x; the measured "
                "run also includes Python's start, the imports and the report).",
            ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", choices=sorted(COMMANDS), default=list(COMMANDS))
    args = ap.parse_args()
    rows = {r["command"]: r for r in _kept_rows()}  # a run of --only keeps the other commands' rows
    for command in args.only:
        rows[command] = measure(command, COMMANDS[command])
        print(rows[command], flush=True)
    text = markdown([rows[c] for c in COMMANDS if c in rows])
    (ROOT / "benchmarks" / "COMPILE_NOTICE.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
