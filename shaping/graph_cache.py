"""Compiled NLP graphs kept between processes, so a second process does not pay the build.

Building an IPOPT solver over an SX graph (``casadi.nlpsol``) is most of what a short command
waits for: CasADi derives the constraint Jacobian and the Hessian of the Lagrangian of the
Earth-Mars Bezier NLP in about 0.45 s, and IPOPT then takes about 0.1 s. The derivatives do not
depend on the transfer (it enters as parameters), so this module keeps them as compiled C:

- :func:`nlpsol` is what the NLPs call instead of ``casadi.nlpsol``. It keys the problem by a
  SHA-256 of the serialised ``(x, p) -> (f, g)`` function (the same expressions give the same
  key, in any process), loads ``<name>-<key>.so`` from the cache folder when it is there (a few
  milliseconds), and otherwise builds the solver as before.
- With the cache mode ``on`` (``shaping solve|refine --compile-graphs`` or
  ``SHAPING_GRAPH_CACHE=on``) a miss also starts a detached background process (``shaping.graph_cache._main
  compile ...``) that rebuilds the solver from the serialised function,
  writes its C code (``generate_dependencies``), compiles it with the system C compiler at
  :data:`COMPILE_FLAGS` and moves the library into place atomically. The process that asked
  waits for none of it; a later process loads the library.
- The compiled functions do the operations of CasADi's SX virtual machine in the same order, so
  a compiled solver takes the same IPOPT path, iteration for iteration, to the same digits (a
  test compares them on a small problem; ``benchmarks/end_to_end.py`` on Earth-Mars).

Where it lives: ``$SHAPING_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/lowthrust-shaping`` (by
default ``~/.cache/lowthrust-shaping``), in a subfolder per CasADi version. ``shaping cache``
lists it, ``shaping cache --clear`` empties it (or delete the folder).

Modes (``$SHAPING_GRAPH_CACHE``, which overrides :func:`set_mode`): ``off`` (build every time,
``--no-graph-cache``), ``read`` (load compiled graphs, never compile: the default of the library
and of the command) and ``on`` (load, and compile a miss in the background: ``--compile-graphs``).
Compiling is opt-in because one compile takes minutes of a core and several GB of memory (the
GPM's graphs of a refinement with many segments: 6-18 minutes each, and the test suite's
commands would otherwise leave compiles running after it). Without a C compiler ``on`` behaves
as ``read``.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca

ENV_DIR = "SHAPING_CACHE_DIR"
ENV_MODE = "SHAPING_GRAPH_CACHE"
MODES = ("off", "read", "on")
#: ``-O1``: 110 s for the Earth-Mars Bezier NLP's 17 MB of C on this project's machines, 15 %
#: faster per IPOPT iteration than the SX virtual machine; ``-O0`` compiles in 24 s but
#: evaluates 35 % slower than the virtual machine (docs/conventions.md, "What a user waits for").
COMPILE_FLAGS = ("-O1",)
#: a compile lock older than this is taken for the remains of a killed compile
STALE_LOCK_S = 3600.0

_mode = "read"
#: what :func:`nlpsol` did in this process: solvers loaded compiled, built, compiles started
counts = {"loaded": 0, "built": 0, "scheduled": 0}
_CHILD = "import sys; from shaping.graph_cache import _main; sys.exit(_main(sys.argv[1:]))"


def set_mode(mode: str) -> None:
    """The default mode of this process (``$SHAPING_GRAPH_CACHE`` still overrides it)."""
    global _mode
    if mode not in MODES:
        raise ValueError(f"graph cache mode: expected one of {', '.join(MODES)}, got {mode!r}")
    _mode = mode


def mode() -> str:
    env = os.environ.get(ENV_MODE, "").strip().lower()
    if env:
        if env not in MODES:
            raise ValueError(f"{ENV_MODE}: expected one of {', '.join(MODES)}, got {env!r}")
        return env
    return _mode


def cache_dir() -> Path:
    """The folder of this CasADi version's compiled graphs (not created here)."""
    root = os.environ.get(ENV_DIR)
    if root:
        base = Path(root).expanduser()
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "lowthrust-shaping"
    return base / f"casadi-{ca.__version__}"


def graph_key(nlp: dict) -> str:
    """SHA-256 of the serialised ``(x, p) -> (f, g)`` function of an NLP dict."""
    return hashlib.sha256(_oracle(nlp).serialize().encode()).hexdigest()[:32]


def _oracle(nlp: dict) -> ca.Function:
    x, p = nlp["x"], nlp.get("p", ca.SX(0, 1))
    return ca.Function("oracle", [x, p], [nlp["f"], nlp["g"]])


def compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def nlpsol(name: str, nlp: dict, options: dict) -> ca.Function:
    """``casadi.nlpsol(name, "ipopt", nlp, options)``, from the compiled cache when it can be."""
    m = mode()
    if m == "off" or not isinstance(nlp["x"], ca.SX):
        counts["built"] += 1
        return ca.nlpsol(name, "ipopt", nlp, options)
    key = graph_key(nlp)
    lib = cache_dir() / f"{name}-{key}.so"
    if lib.exists():
        try:
            solver = ca.nlpsol(name, "ipopt", str(lib), options)
            counts["loaded"] += 1
            return solver
        except RuntimeError:  # unreadable library (foreign, truncated): build as if it were not there
            pass
    solver = ca.nlpsol(name, "ipopt", nlp, options)
    counts["built"] += 1
    if m == "on" and compiler() is not None and schedule(nlp, lib):
        counts["scheduled"] += 1
    return solver


def schedule(nlp: dict, lib: Path) -> bool:
    """Start the detached compile of ``nlp`` into ``lib`` unless one is under way."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    lock = lib.with_suffix(".lock")
    try:
        if time.time() - lock.stat().st_mtime < STALE_LOCK_S:
            return False
        lock.unlink()
    except FileNotFoundError:
        pass
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    os.close(fd)
    spec = lib.with_suffix(".casadi")
    _oracle(nlp).save(str(spec))
    log = open(lib.with_suffix(".log"), "w")  # noqa: SIM115 (handed to the child)
    subprocess.Popen([sys.executable, "-c", _CHILD, "compile", str(spec), str(lib)],
                     stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True,
                     env={**os.environ, ENV_MODE: "off"})
    log.close()
    return True


def compile_graph(spec: Path, lib: Path, flags: tuple[str, ...] = COMPILE_FLAGS) -> Path:
    """Rebuild the solver of a saved oracle, generate its C code and compile it to ``lib``."""
    oracle = ca.Function.load(str(spec))
    x = ca.SX.sym("x", oracle.size1_in(0))
    p = ca.SX.sym("p", oracle.size1_in(1))
    f, g = oracle(x, p)
    solver = ca.nlpsol(lib.stem.split("-")[0], "ipopt", {"x": x, "p": p, "f": f, "g": g})
    work = lib.parent / f".{lib.stem}-{os.getpid()}"
    work.mkdir(parents=True)
    try:
        cwd = os.getcwd()
        os.chdir(work)
        try:
            solver.generate_dependencies("nlp.c")
        finally:
            os.chdir(cwd)
        tmp = work / "nlp.so"
        subprocess.run([compiler() or "cc", "-fPIC", "-shared", *flags, str(work / "nlp.c"), "-o", str(tmp)],
                       check=True)
        os.replace(tmp, lib)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return lib


def entries() -> list[Path]:
    d = cache_dir()
    return sorted(d.glob("*.so")) if d.is_dir() else []


def clear() -> int:
    """Remove the cache folder of every CasADi version; returns the files removed."""
    root = cache_dir().parent
    n = sum(1 for f in root.rglob("*") if f.is_file()) if root.is_dir() else 0
    if root.is_dir():
        shutil.rmtree(root)
    return n


def _main(argv: list[str]) -> int:
    if len(argv) == 3 and argv[0] == "compile":
        spec, lib = Path(argv[1]), Path(argv[2])
        try:
            t0 = time.perf_counter()
            compile_graph(spec, lib)
            print(f"compiled {lib} in {time.perf_counter() - t0:.1f} s")
            return 0
        finally:
            lib.with_suffix(".lock").unlink(missing_ok=True)
            spec.unlink(missing_ok=True)
    print("usage: python -m shaping.graph_cache compile SPEC LIB", file=sys.stderr)
    return 2
