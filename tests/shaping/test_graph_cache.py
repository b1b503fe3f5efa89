"""Compiled NLP graphs between processes (shaping.solvers.graph_cache, issue 9): the same IPOPT path
from the compiled library as from the SX virtual machine, modes, locks and bad files."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from shaping import ShapingProblem, SolverOptions, Transfer, build_shape, get_body
from shaping.solvers import graph_cache, nlp_graph

pytestmark = pytest.mark.skipif(graph_cache.compiler() is None, reason="no C compiler")


def _problem() -> ShapingProblem:
    # a small NLP (Bezier 5/5/4 on 12 nodes: 16 iterations to 6.29 km/s) so its C code compiles in seconds
    tr = Transfer(departure=get_body("earth"), arrival=get_body("mars"), departure_jd=2461102.0,
                  tof_days=(500.0, 1500.0), n_rev=1, max_accel=1.5e-4, name="cache-test")
    return ShapingProblem(tr, build_shape("bezier", (5, 5, 4), 12), SolverOptions(n_app=40))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(graph_cache.ENV_DIR, str(tmp_path))
    monkeypatch.setenv(graph_cache.ENV_MODE, "read")
    monkeypatch.setattr(nlp_graph, "GRAPHS", {})
    return tmp_path


def _lib_of(p: ShapingProblem):
    return graph_cache.cache_dir() / f"shaping-{graph_cache.graph_key(p.graph.nlp)}.so"


def test_compiled_graph_takes_the_same_ipopt_path(cache, monkeypatch):
    built = _problem()
    r_built = built.solve()
    assert graph_cache.counts["built"] >= 1
    spec = cache / "spec.casadi"
    graph_cache._oracle(built.graph.nlp).save(str(spec))
    lib = graph_cache.compile_graph(spec, _lib_of(built), flags=("-O0",))
    assert lib.exists()
    monkeypatch.setattr(nlp_graph, "GRAPHS", {})
    loaded_before = graph_cache.counts["loaded"]
    again = _problem()
    assert graph_cache.counts["loaded"] == loaded_before + 1
    r_loaded = again.solve()
    assert r_loaded.nit == r_built.nit
    assert r_loaded.delta_v == r_built.delta_v  # the same operations in the same order
    assert r_loaded.success and r_built.success


def test_off_mode_never_reads_and_a_bad_library_is_rebuilt(cache, monkeypatch):
    p = _problem()
    lib = _lib_of(p)
    lib.parent.mkdir(parents=True, exist_ok=True)
    lib.write_bytes(b"not a shared library")
    monkeypatch.setattr(nlp_graph, "GRAPHS", {})
    before = dict(graph_cache.counts)
    q = _problem()  # a foreign file under the key: built as if it were not there
    assert graph_cache.counts["built"] == before["built"] + 1
    assert q.solve().success
    monkeypatch.setenv(graph_cache.ENV_MODE, "off")
    monkeypatch.setattr(nlp_graph, "GRAPHS", {})
    _problem()
    assert graph_cache.counts["loaded"] == before["loaded"]


def test_the_key_depends_on_the_expressions_not_the_process(cache):
    a, b = _problem(), _problem()
    assert graph_cache.graph_key(a.graph.nlp) == graph_cache.graph_key(b.graph.nlp)
    other = ShapingProblem(a.transfer, build_shape("bezier", (5, 5, 5), 12), SolverOptions(n_app=40))
    assert graph_cache.graph_key(other.graph.nlp) != graph_cache.graph_key(a.graph.nlp)


def test_a_compile_under_way_is_not_started_twice(cache, monkeypatch):
    p = _problem()
    lib = _lib_of(p)
    lib.parent.mkdir(parents=True, exist_ok=True)
    lib.with_suffix(".lock").touch()
    started = []
    monkeypatch.setattr(graph_cache.subprocess, "Popen", lambda *a, **k: started.append(a))
    assert not graph_cache.schedule(p.graph.nlp, lib)
    old = time.time() - 2 * graph_cache.STALE_LOCK_S  # a killed compile's lock is taken over
    os.utime(lib.with_suffix(".lock"), (old, old))
    assert graph_cache.schedule(p.graph.nlp, lib)
    assert len(started) == 1


def test_bad_mode_is_named(monkeypatch):
    monkeypatch.setenv(graph_cache.ENV_MODE, "sometimes")
    with pytest.raises(ValueError, match="SHAPING_GRAPH_CACHE"):
        graph_cache.mode()
    with pytest.raises(ValueError, match="graph cache mode"):
        graph_cache.set_mode("always")


def test_cache_command_lists_and_clears(cache, capsys):
    from shaping.cli import main

    d = graph_cache.cache_dir()
    d.mkdir(parents=True)
    (d / "shaping-0123.so").write_bytes(b"x" * 1000)
    graph_cache.jit_folder().mkdir()
    (graph_cache.jit_folder() / "ab12.o").write_bytes(b"x" * 2000)  # a kept JIT object (jit_objects)
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert str(d) in out and "shaping-0123.so" in out and "1 compiled graphs" in out
    assert "1 objects of CasADi's JIT compiles" in out
    assert main(["cache", "--clear"]) == 0
    assert "removed 2 files" in capsys.readouterr().out
    assert not d.exists()


def _mx_problem() -> ShapingProblem:
    tr = _problem().transfer
    return ShapingProblem(tr, build_shape("bezier", (5, 5, 4), 12), SolverOptions(n_app=40, graph="mx"))


def test_compiled_mx_graph_takes_the_same_ipopt_path_and_is_picked_up_later(cache):
    p = _mx_problem()
    assert not p.graph.compiled and p.graph.library is not None
    r_vm = p.solve()
    assert nlp_graph.refresh_compiled() == 0  # nothing compiled yet
    graph_cache.compile_mx(p.graph.solver, p.graph.library, flags=("-O0",))
    assert nlp_graph.refresh_compiled() == 1 and p.graph.compiled  # the same graph object switches
    r_lib = _mx_problem().solve()
    assert r_lib.nit == r_vm.nit and r_lib.success
    assert r_lib.delta_v == r_vm.delta_v and np.array_equal(r_lib.x, r_vm.x)  # bit for bit
    assert not any(graph_cache.cache_dir().glob(".*"))  # the work folder is gone


def test_an_mx_compile_writes_its_code_here_and_compiles_detached(cache, monkeypatch):
    p = _mx_problem()
    started = []
    monkeypatch.setattr(graph_cache.subprocess, "Popen", lambda *a, **k: started.append(a[0]))
    assert graph_cache.schedule(p.graph.nlp, p.graph.library, p.graph.solver)
    (cmd,) = started
    assert cmd[-3] == "compile-c" and Path(cmd[-2]).read_text().startswith("/* This file was automatically generated")
    assert cmd[-1] == str(p.graph.library) and p.graph.library.with_suffix(".lock").exists()


def test_mx_graph_compiled_at_the_shipped_flags_keeps_the_virtual_machines_bits(cache):
    # -O3 -march=native with no fused multiply-add (graph_cache.MX_COMPILE_FLAGS): vector
    # instructions, but the same roundings as CasADi's MX virtual machine
    p = _mx_problem()
    r_vm = p.solve()
    graph_cache.compile_mx(p.graph.solver, p.graph.library)
    assert nlp_graph.refresh_compiled() == 1 and p.graph.compiled
    r_lib = _mx_problem().solve()
    assert r_lib.nit == r_vm.nit and r_lib.success
    assert r_lib.delta_v == r_vm.delta_v and np.array_equal(r_lib.x, r_vm.x)


def test_an_mx_key_names_the_cpu_and_an_sx_key_does_not(cache, monkeypatch):
    mx, sx = _mx_problem().graph.nlp, _problem().graph.nlp
    here_mx, here_sx = graph_cache.graph_key(mx), graph_cache.graph_key(sx)
    monkeypatch.setattr(graph_cache, "cpu_tag", lambda: "another CPU")
    assert graph_cache.graph_key(mx) != here_mx  # a library for other instructions is not loaded
    assert graph_cache.graph_key(sx) == here_sx  # portable -O1 code: one library for all


def test_an_mx_compile_falls_back_to_portable_flags(cache, monkeypatch, capsys):
    p = _mx_problem()
    monkeypatch.setattr(graph_cache, "MX_COMPILE_FLAGS", ("-fno-such-option-anywhere",))
    monkeypatch.setattr(graph_cache, "MX_PORTABLE_FLAGS", ("-O0",))
    lib = graph_cache.compile_mx(p.graph.solver, p.graph.library)
    assert lib.exists() and "compiling with -O0" in capsys.readouterr().out
    assert not any(graph_cache.cache_dir().glob(".*"))  # the work folder is gone


def test_a_damaged_library_is_removed_with_one_warning_and_the_solve_goes_on(cache, monkeypatch):
    """A library truncated as a full disk or a bad copy leaves it is never opened (CasADi
    crashed the process with a bus error on one): its checksum does not match, it is removed
    with one warning, the NLP is built in memory with the same answer, and the next compile
    puts a good library back."""
    built = _problem()
    r_built = built.solve()
    spec = cache / "spec.casadi"
    graph_cache._oracle(built.graph.nlp).save(str(spec))
    lib = graph_cache.compile_graph(spec, _lib_of(built), flags=("-O0",))
    assert graph_cache.checksum_file(lib).exists()
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 2])
    monkeypatch.setattr(nlp_graph, "GRAPHS", {})
    with pytest.warns(RuntimeWarning, match="does not match its checksum") as record:
        again = _problem()
    assert len([w for w in record if "graph cache" in str(w.message)]) == 1
    assert not lib.exists() and not graph_cache.checksum_file(lib).exists()
    r = again.solve()
    assert r.success and r.nit == r_built.nit and r.delta_v == r_built.delta_v
    graph_cache._oracle(built.graph.nlp).save(str(spec))
    graph_cache.compile_graph(spec, lib, flags=("-O0",))
    monkeypatch.setattr(nlp_graph, "GRAPHS", {})
    loaded = graph_cache.counts["loaded"]
    _problem()
    assert graph_cache.counts["loaded"] == loaded + 1


def test_a_library_without_its_checksum_is_not_trusted(cache, monkeypatch):
    """A fresh library whose checksum is still being written is left for later; one that never
    got a checksum (an old cache, a copied file) is removed once it is older than UNVERIFIED_S."""
    p = _problem()
    lib = _lib_of(p)
    lib.parent.mkdir(parents=True, exist_ok=True)
    lib.write_bytes(b"\x7fELF truncated")
    assert not graph_cache.verified(lib) and lib.exists()
    old = time.time() - 2 * graph_cache.UNVERIFIED_S
    os.utime(lib, (old, old))
    with pytest.warns(RuntimeWarning, match="no checksum"):
        assert not graph_cache.verified(lib)
    assert not lib.exists()
