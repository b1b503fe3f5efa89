"""The wheel a user installs holds every module and data file of the source tree.

An editable install imports from the source folder, so a subpackage or data file the wheel
leaves out stays invisible to the rest of the suite; this test builds the wheel from the
tracked files alone and compares its contents with ``git ls-files``.
"""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGES = ("shaping", "envs", "agents")


def _tracked() -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: no tracked-file list to compare the wheel with")
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    return [p for p in out.decode().split("\0") if p]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> pathlib.Path:
    tracked = _tracked()
    src = tmp_path_factory.mktemp("src")
    for rel in tracked:  # the tracked tree only: an untracked file must not make the wheel look whole
        target = src / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if (ROOT / rel).is_file():
            shutil.copy2(ROOT / rel, target)
    dist = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(dist), str(src)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (whl,) = dist.glob("lowthrust_shaping-*.whl")
    return whl


@pytest.fixture(scope="module")
def wheel_names(wheel) -> set[str]:
    with zipfile.ZipFile(wheel) as z:
        return set(z.namelist())


def test_wheel_holds_every_tracked_package_file(wheel_names):
    tracked = [p for p in _tracked() if p.split("/")[0] in PACKAGES]
    missing = sorted(p for p in tracked if p not in wheel_names)
    assert missing == []


def test_wheel_holds_nothing_but_the_packages(wheel_names):
    tops = {n.split("/")[0] for n in wheel_names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == set(PACKAGES)


def test_wheel_declares_the_commands(wheel, wheel_names):
    (entry,) = [n for n in wheel_names if n.endswith(".dist-info/entry_points.txt")]
    with zipfile.ZipFile(wheel) as z:
        text = z.read(entry).decode()
    assert "shaping = shaping.cli:main" in text
    assert "shaping-rl = agents.cli:main" in text
