"""The core library never imports the RL stack (brief: `shaping` stays free of it)."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import shaping

FORBIDDEN = ("gymnasium", "stable_baselines3", "torch")


def test_no_forbidden_import_statements():
    root = pathlib.Path(shaping.__file__).parent
    offenders = []
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert offenders == []


def test_importing_every_module_loads_no_rl_package():
    code = (
        "import pkgutil, sys, importlib, shaping\n"
        "for m in pkgutil.iter_modules(shaping.__path__): importlib.import_module('shaping.' + m.name)\n"
        f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_public_names_exported():
    for name in shaping.__all__:
        assert hasattr(shaping, name)
