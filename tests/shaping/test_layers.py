"""The layer contract (``[tool.importlinter]`` in pyproject.toml) holds, and no module of the
project imports, directly or through others, a module that imports it back."""

from __future__ import annotations

import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGES = ("shaping", "envs", "agents")


def test_import_linter_contracts_are_kept():
    exe = shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter is not installed (the test extra installs it)")
    proc = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "BROKEN" not in proc.stdout and " 0 broken" in proc.stdout


def test_the_layers_cover_every_module_and_subpackage():
    """Every module and subpackage directly in ``shaping/`` sits in one layer of the contract, and
    every module of a layered subpackage in one layer of that subpackage's contract."""
    import tomllib

    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]

    def names(layers):
        return {n.strip() for layer in layers for n in layer.split("|")}

    by_container = {c: names(k["layers"]) for k in contracts for c in k.get("containers", ())}
    for container, declared in by_container.items():
        folder = ROOT.joinpath(*container.split("."))
        present = {f.stem for f in folder.glob("*.py") if f.stem != "__init__"}
        present |= {d.name for d in folder.iterdir() if (d / "__init__.py").is_file()}
        assert present == declared, (container, present ^ declared)
    subpackages = {d.name for d in (ROOT / "shaping").iterdir() if (d / "__init__.py").is_file()}
    assert {f"shaping.{n}" for n in subpackages} <= set(by_container), "a subpackage without a contract"


def test_no_import_cycle():
    grimp = pytest.importorskip("grimp")
    graph = grimp.build_graph(*PACKAGES)
    cycles = []
    for importer in sorted(graph.modules):
        for imported in sorted(graph.find_modules_directly_imported_by(importer)):
            if imported.split(".")[0] not in PACKAGES or imported == importer:
                continue
            if imported in ("shaping", "envs", "agents") or importer.startswith(imported + "."):
                continue  # a package's own __init__ re-exporting its modules is not a cycle
            if graph.chain_exists(importer=imported, imported=importer):
                cycles.append(f"{importer} <-> {imported}")
    assert cycles == []
