"""Every section the code cites ("docs/model.md §N", or "§N" alone) exists in docs/model.md, the
modelling note users have; and the README starts with the two commands CI runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOTE = ROOT / "docs" / "model.md"


def _sections() -> set[int]:
    return {int(m) for m in re.findall(r"^## (\d+)\. ", NOTE.read_text(), flags=re.M)}


def _citations():
    for folder in ("balloonjax", "tests", "benchmarks", "sweeps"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix in (".py", ".toml", ".md") and path.is_file():
                for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                    for n in re.findall(r"§\s?(\d+)", line):
                        yield path.relative_to(ROOT), i, int(n)


def test_the_note_is_numbered_without_gaps():
    # 1-14 follow the modelling note; 15-23 (winds, slack, modes, calibration, the implicit step, the mechanism
    # of a verdict, assumptions as uncertain inputs, the site climate, the report page) are the package's
    assert sorted(_sections()) == list(range(1, 24))


def test_every_citation_resolves():
    sections = _sections()
    cites = list(_citations())
    assert len(cites) > 50  # the code cites the note throughout; an empty scan would pass vacuously
    bad = [f"{p}:{i} cites §{n}" for p, i, n in cites if n not in sections]
    assert not bad, bad


def test_no_citation_of_a_file_users_do_not_have():
    for folder in ("balloonjax", "benchmarks", "sweeps", "docs"):
        for path in (ROOT / folder).rglob("*.py"):
            assert "MODEL.md" not in path.read_text(encoding="utf-8"), path


def test_readme_starts_with_the_two_commands():
    blocks = re.findall(r"```bash\n(.*?)\n```", (ROOT / "README.md").read_text(), flags=re.S)
    assert blocks[0] == "pip install -e '.[test]' && balloonjax sweep sweeps/quick.toml"
    assert blocks[1] == "pip install -e '.[test]' && python -m pytest"
    assert (ROOT / "sweeps" / "quick.toml").exists()


def test_the_readme_states_the_risk_defaults_the_code_uses():
    import dataclasses

    from balloonjax.studies.risk import RiskLimits

    rows = re.findall(r"^\| `(\w+)` \| ([\d.]+|true|false) \|", (ROOT / "README.md").read_text(), flags=re.M)
    documented = {
        k: v == "true" if v in ("true", "false") else float(v)
        for k, v in rows
        if k in {f.name for f in dataclasses.fields(RiskLimits)}
    }
    assert documented == {f.name: f.default for f in dataclasses.fields(RiskLimits)}


def test_every_known_wrong_model_still_finds_its_line():
    """tests/mutants.py (docs/testing.md's known-wrong models) edits one source line per model: each line is
    still there, once, and each model's tests exist, so the script runs to its end as the doc says."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("mutants", ROOT / "tests" / "mutants.py")
    mutants = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mutants)
    assert len(mutants.M) >= 11
    for name, path, old, new, tests in mutants.M:
        assert (ROOT / path).read_text().count(old) == 1, (name, old)
        assert new != old and all((ROOT / t.split("::")[0]).is_file() for t in tests), name
