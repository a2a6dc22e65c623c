"""Known-wrong models, each against the default tests meant to catch it (docs/testing.md).

    python tests/mutants.py [INDEX ...]

Clones this repository's HEAD into a temporary directory, applies one single-line mutation at a
time there (a sign, a dropped term, a reversed axis, a limit read from the wrong metric), runs the
named default test files with ``-x`` and prints CAUGHT or SURVIVED with the first failing test.
The working tree is never touched. Not collected by pytest (no test_ prefix).
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

M = [
    (
        "Table 1 moment sign flipped",
        "balloonjax/model/aero.py",
        "m = cm * q * b.volume_m3 - rate * l_ro",
        "m = -cm * q * b.volume_m3 - rate * l_ro",
        ["tests/test_golden.py"],
    ),
    (
        "added-mass wind terms dropped from the RHS",
        "balloonjax/model/dynamics.py",
        "+ max_ * (om * wby + awbx)",
        "",
        ["tests/test_dynamics.py"],
    ),
    (
        "added mass dropped from the mass matrix",
        "balloonjax/model/balloon.py",
        "added = aero.added_mass(b) if opts.added_mass else jnp.zeros(3)",
        "added = jnp.zeros(3)",
        ["tests/test_balloon.py"],
    ),
    (
        "lift sign flipped",
        "balloonjax/model/aero.py",
        "fy = cl * q * b.ref_area_m2 + rate",
        "fy = -cl * q * b.ref_area_m2 + rate",
        ["tests/test_golden.py"],
    ),
    (
        "cable cross-flow drag removed",
        "balloonjax/model/cable.py",
        "kn = k * aero.cable_normal_cd * jnp.abs(cross) * cross",
        "kn = 0.0 * cross",
        ["tests/test_golden.py"],
    ),
    (
        "buoyancy moment about the wrong point",
        "balloonjax/model/balloon.py",
        "- m_lift * cross2(b.r_b_m[0], b.r_b_m[1], gx, gy)",
        "- m_lift * cross2(b.r_g_m[0], b.r_g_m[1], gx, gy)",
        ["tests/test_golden.py"],
    ),
    (
        "vertical-wind axis reversed when results are written",
        "balloonjax/studies/labels.py",
        "return (name, np.asarray(values, dtype=float), {",
        'return (name, np.asarray(values, dtype=float)[::-1] if name == "vertical_m_s" else np.asarray(values, dtype=float), {',
        ["tests/test_results.py"],
    ),
    (
        "safe envelope counts caution as safe",
        "balloonjax/studies/risk.py",
        ".values[..., order] != SAFE, axis=-1)",
        ".values[..., order] > CAUTION, axis=-1)",
        ["tests/test_risk.py"],
    ),
    (
        "clearance limit ignored",
        "balloonjax/studies/risk.py",
        '"clearance": clearance,',
        '"clearance": clearance * 0.0,',
        ["tests/test_risk.py"],
    ),
    (
        "tension limit on the steady value",
        "balloonjax/studies/risk.py",
        '"tension": ds["peak_main_tension_n"] / limits.allowed_tension_n,',
        '"tension": ds["steady_main_tension_n"] / limits.allowed_tension_n if "steady_main_tension_n" in ds else ds["peak_main_tension_n"] / limits.allowed_tension_n,',
        ["tests/test_risk.py"],
    ),
    (
        "ground contact never set",
        "balloonjax/studies/sweep.py",
        '"ground_contact": jnp.asarray(s.min_system_height_m <= 0.0, jnp.float64),',
        '"ground_contact": 0.0 * s.min_system_height_m,',
        ["tests/test_metrics.py"],
    ),
]


def main(only: set[int]) -> int:
    root = Path(__file__).resolve().parents[1]
    survived = 0
    with tempfile.TemporaryDirectory(prefix="balloonjax-mutants-") as tmp:
        clone = Path(tmp) / "repo"
        subprocess.run(["git", "clone", "-q", str(root), str(clone)], check=True)
        for i, (name, path, old, new, tests) in enumerate(M):
            if only and i not in only:
                continue
            f = clone / path
            text = f.read_text()
            assert text.count(old) == 1, (name, old)
            f.write_text(text.replace(old, new))
            t0 = time.time()
            try:
                r = subprocess.run(
                    [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                    cwd=clone,
                    capture_output=True,
                    text=True,
                    timeout=1800,
                )
            finally:
                f.write_text(text)
            caught = r.returncode != 0
            survived += not caught
            first = next((line for line in r.stdout.splitlines() if line.startswith(("FAILED", "ERROR"))), "")
            print(
                f"{'CAUGHT' if caught else 'SURVIVED':8s} {time.time() - t0:5.0f} s  {i:2d} {name} [{' '.join(tests)}] {first}"
            )
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main({int(a) for a in sys.argv[1:]}))
