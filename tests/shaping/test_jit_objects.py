"""The caching compiler of CasADi's JIT (shaping.solvers.jit_objects, the continuous Earth-Moon
flight's interval functions, issue 34): a source compiled once is copied, not compiled, by a
later compile with the same compiler and flags; a damaged object is compiled again; a cache
that cannot be written never fails the compile."""

from __future__ import annotations

import shutil
import stat

import casadi as ca
import pytest

from shaping.solvers import graph_cache, jit_objects

CC = shutil.which("gcc") or shutil.which("cc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

SOURCE = "double twice(double x) { return 2.0 * x; }\n"


@pytest.fixture
def counting(tmp_path):
    """A compiler that logs each run and then runs the system's."""
    log = tmp_path / "runs.log"
    cc = tmp_path / "cc.sh"
    cc.write_text(f'#!/bin/sh\necho run >> "{log}"\nexec "{CC}" "$@"\n')
    cc.chmod(cc.stat().st_mode | stat.S_IEXEC)
    return str(cc), (lambda: len(log.read_text().splitlines()) if log.exists() else 0)


def _compile(folder, cc, src, obj, *flags):
    return jit_objects.main(["--dir", str(folder), cc, *flags, "-fPIC", "-c", str(src), "-o", str(obj)])


def test_a_second_compile_of_the_same_source_is_a_copy(tmp_path, counting):
    cc, runs = counting
    folder = tmp_path / "jit"
    a, b = tmp_path / "a.c", tmp_path / "b.c"  # CasADi names each file at random: the bytes are the key
    a.write_text(SOURCE)
    b.write_text(SOURCE)
    assert _compile(folder, cc, a, tmp_path / "a.o", "-O1") == 0
    assert runs() == 1 and len(list(folder.glob("*.o"))) == 1
    assert _compile(folder, cc, b, tmp_path / "b.o", "-O1") == 0
    assert runs() == 1
    assert (tmp_path / "a.o").read_bytes() == (tmp_path / "b.o").read_bytes()
    assert _compile(folder, cc, b, tmp_path / "c.o", "-O0") == 0  # other flags: another object
    assert runs() == 2 and len(list(folder.glob("*.o"))) == 2


def _kept_once(tmp_path, cc):
    """One source compiled into a fresh cache: its folder, source and kept object."""
    folder, src = tmp_path / "jit", tmp_path / "a.c"
    src.write_text(SOURCE)
    assert _compile(folder, cc, src, tmp_path / "a.o", "-O1") == 0
    return folder, src, next(folder.glob("*.o"))


def test_a_damaged_object_is_compiled_again(tmp_path, counting):
    cc, runs = counting
    folder, src, kept = _kept_once(tmp_path, cc)
    kept.write_bytes(kept.read_bytes()[:100])  # truncated, as by a full disk
    assert _compile(folder, cc, src, tmp_path / "b.o", "-O1") == 0
    assert runs() == 2
    assert (tmp_path / "b.o").read_bytes() == (tmp_path / "a.o").read_bytes()
    assert jit_objects.cached(folder, kept.stem) is not None  # the cache holds a good copy again


def test_an_object_whose_checksum_is_not_yet_written_is_not_used_nor_removed(tmp_path, counting):
    cc, runs = counting
    folder, src, kept = _kept_once(tmp_path, cc)
    (folder / (kept.name + ".sha256")).unlink()  # as between the writer's two renames
    assert jit_objects.cached(folder, kept.stem) is None and kept.exists()
    assert _compile(folder, cc, src, tmp_path / "b.o", "-O1") == 0
    assert runs() == 2 and jit_objects.cached(folder, kept.stem) is not None


def test_a_cache_that_cannot_be_written_does_not_fail_the_compile(tmp_path, counting):
    cc, runs = counting
    blocked = tmp_path / "jit"
    blocked.write_text("a file where the folder would be")
    src = tmp_path / "a.c"
    src.write_text(SOURCE)
    assert _compile(blocked, cc, src, tmp_path / "a.o", "-O1") == 0
    assert (tmp_path / "a.o").stat().st_size > 0
    # a missing source: the compiler's own error, not the cache's
    assert _compile(tmp_path / "jit", cc, tmp_path / "missing.c", tmp_path / "m.o", "-O1") != 0


def test_casadi_jit_through_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(graph_cache.ENV_DIR, str(tmp_path))
    monkeypatch.setenv(graph_cache.ENV_MODE, "read")
    x = ca.SX.sym("x", 2)
    opts = {"jit": True, "compiler": "shell", "jit_cleanup": True,
            "jit_options": {"flags": ["-O0"], "verbose": False, "directory": str(tmp_path) + "/",
                            "compiler": graph_cache.jit_compiler(CC)}}
    for _ in range(2):  # the second function's object comes from the cache
        f = ca.Function("jit_cache_test", [x], [ca.sin(x[0]) * x[1]], opts)
        assert float(f([0.5, 3.0])) == pytest.approx(3.0 * 0.479425538604203, rel=1e-15)
    assert len(list(graph_cache.jit_folder().glob("*.o"))) == 1


def test_mode_off_compiles_without_the_cache(monkeypatch):
    monkeypatch.setenv(graph_cache.ENV_MODE, "off")
    assert graph_cache.jit_compiler("gcc") == "gcc"
    monkeypatch.setenv(graph_cache.ENV_MODE, "read")
    assert "jit_objects.py" in graph_cache.jit_compiler("gcc")
