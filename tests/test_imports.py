"""The architecture, checked from the source: every package import points down the layers, none hides
inside a function (except the CLI's deferred command imports), and every module has a place.

Layers, bottom to top (docs/architecture in the README): errors / tree / constants / kernels ->
params -> {aero, wind} -> {cable, balloon} -> dynamics -> {integrate, devices, least_squares} -> equilibrium ->
simulate -> {labels, analysis, climate} -> sweep -> {risk, sensitivity, validation} -> {seeds, stability}
-> {calibration, mechanism, assumptions, site} -> files -> config.fields -> {plots, records, config.site}
-> the other config tables (system, wind, sensitivity, calibration, mechanism; then grid, stability,
assumptions) -> {config, store, results} -> {report, cluster, site_report} -> api -> cli. An import must go
to a strictly lower rank, so a cycle is impossible.
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "balloonjax"

RANK = {
    "errors": 0,
    "model.tree": 0,
    "model.constants": 0,
    "model.kernels": 0,
    "model.params": 1,
    "model.turbulence": 1,
    "model.aero": 2,
    "model.wind": 2,
    "model.cable": 3,
    "model.balloon": 3,
    "model.dynamics": 4,
    "solve.integrate": 5,
    "solve.least_squares": 5,
    "solve.devices": 5,
    "solve.blocktri": 5,
    "solve.newton": 6,
    "solve.equilibrium": 6,
    "solve.simulate": 7,
    "studies.labels": 8,
    "studies.analysis": 8,
    "studies.sweep": 9,
    "studies.risk": 10,
    "studies.seeds": 11,
    "studies.stability": 11,
    "studies.calibration": 12,
    "studies.climate": 8,
    "studies.mechanism": 12,
    "studies.assumptions": 12,
    "studies.site": 12,
    "studies.sensitivity": 10,
    "studies.validation": 10,
    "io.files": 13,
    "io.plots": 14,
    "io.records": 14,
    "io.config.fields": 13.5,
    "io.config.site": 14,
    "io.config.system": 14.1,
    "io.config.integration": 14.1,
    "io.config.output": 14.1,
    "io.config.risk": 14.2,
    "io.config.wind": 14.1,
    "io.config.sensitivity": 14.1,
    "io.config.calibration": 14.1,
    "io.config.mechanism": 14.1,
    "io.config.grid": 14.2,
    "io.config.stability": 14.2,
    "io.config.assumptions": 14.2,
    "io.config": 15,
    "io.store": 15,
    "io.programs": 15,
    "io.results": 15,
    "io.report.common": 15.5,
    "io.report.mechanism": 15.6,
    "io.report.assumptions": 15.6,
    "io.report.seeds": 15.6,
    "io.report.stability": 15.6,
    "io.report.sensitivity": 15.6,
    "io.report.calibration": 15.6,
    "io.report.sweep": 15.7,
    "io.report": 16,
    "io.cluster": 16,
    "io.site_report": 16,
    "io.html": 15,
    "io.page_sweep": 16,
    "io.page_studies": 16,
    "api": 17,
    "cli": 18,
}
FOLDER_ORDER = ("model", "solve", "studies", "io")  # the folders show the layers
DEFERRED_OK = {"cli"}  # the CLI imports a command's modules when it runs (fast --help)


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        yield ".".join(parts), path


def _imports(path: Path):
    """(target module relative to the package, line, at module level?) for every balloonjax import."""
    tree = ast.parse(path.read_text())
    top = {id(n) for n in tree.body}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("balloonjax"):
            base = node.module.removeprefix("balloonjax").lstrip(".")
            for alias in node.names:
                sub = f"{base}.{alias.name}" if base else alias.name
                target = sub if sub in RANK else base
                yield target, node.lineno, id(node) in top
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("balloonjax"):
                    yield alias.name.removeprefix("balloonjax").lstrip("."), node.lineno, id(node) in top


def test_every_module_has_a_layer():
    names = {m for m, _ in _modules() if m and m.split(".")[-1] != "__init__"}
    packages = {"model", "solve", "studies", "io"}
    assert names - packages == set(RANK), "place new modules in RANK (and in the right folder)"


@pytest.mark.parametrize("module,path", [(m, p) for m, p in _modules() if m in RANK], ids=lambda x: str(x))
def test_imports_point_down(module, path):
    for target, line, at_top in _imports(path):
        assert target in RANK, f"{path.name}:{line} imports balloonjax.{target}, which has no layer"
        assert RANK[target] < RANK[module], (
            f"{module} ({RANK[module]}) imports {target} ({RANK[target]}) at line {line}"
        )
        assert at_top or module in DEFERRED_OK, f"{module}:{line}: import of {target} inside a function"


def test_package_root_imports_only_the_model():
    for target, line, _ in _imports(PKG / "__init__.py"):
        assert target.startswith("model."), f"balloonjax/__init__.py:{line} imports {target}"


def test_folders_follow_the_layers():
    # every module of an earlier folder ranks below every module of a later one
    by_folder = {f: [r for m, r in RANK.items() if m.startswith(f + ".")] for f in FOLDER_ORDER}
    for lower, upper in zip(FOLDER_ORDER, FOLDER_ORDER[1:], strict=False):
        assert max(by_folder[lower]) < min(by_folder[upper]), (lower, upper)


def test_the_checker_sees_an_upward_import(tmp_path):
    # the test above would be blind if the parser missed imports: feed it a known bad module
    bad = tmp_path / "bad.py"
    bad.write_text("from balloonjax.studies import sweep\n\ndef f():\n    from balloonjax.io import config\n")
    found = list(_imports(bad))
    assert found == [("studies.sweep", 1, True), ("io.config", 4, False)]
