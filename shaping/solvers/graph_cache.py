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
  ``SHAPING_GRAPH_CACHE=on``) a miss also starts a detached background process (``shaping.solvers.graph_cache._main
  compile ...``) that rebuilds the solver from the serialised function,
  writes its C code (``generate_dependencies``), compiles it with the system C compiler at
  :data:`COMPILE_FLAGS` and moves the library into place atomically. The process that asked
  waits for none of it; a later process loads the library. The compile runs at the lowest
  priority (nice 19, its session's autogroup too), so it takes only idle cores.
- Nothing is loaded that was not verified: when a library is renamed into place, its SHA-256 and
  size go into ``<name>-<key>.sha256`` beside it, and :func:`load` checks them before CasADi opens
  the file. A damaged library (truncated by a full disk, a bad copy) or one without its checksum
  is removed with one warning, and the solve goes on with the graph built in memory; the next
  compile writes a good one. (Opening a truncated library crashes the process with a bus error.)
- The compiled functions do the operations of CasADi's SX virtual machine in the same order, so
  a compiled solver takes the same IPOPT path, iteration for iteration, to the same digits (a
  test compares them on a small problem; ``benchmarks/end_to_end.py`` on Earth-Mars).
- MX graphs (``SolverOptions(graph="mx")``, the sweeps' NLPs) are cached the same way. Their C
  code is about 1 MB (the SX Earth-Mars NLP's is 17 MB), so it is written in the asking process
  from the solver it built (0.14 s) and only the compile runs detached, at
  :data:`MX_COMPILE_FLAGS` (this CPU's vector instructions, no fused multiply-add; the key of an
  MX graph names the CPU); the library evaluates the MX virtual machine's operations in the
  same order (the same iterations and bits on the sweep benchmark's 160 points; tests on a small
  problem). :func:`solver` says whether it loaded, so a long-lived process can switch to a
  library that appeared after its build (:func:`shaping.solvers.nlp_graph.refresh_compiled`, called by the
  sweep's tasks).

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

import functools
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import casadi as ca

from .jit_objects import digest as _digest

ENV_DIR = "SHAPING_CACHE_DIR"
ENV_MODE = "SHAPING_GRAPH_CACHE"
MODES = ("off", "read", "on")
#: ``-O1``: 110 s for the Earth-Mars Bezier NLP's 17 MB of C on this project's machines, 15 %
#: faster per IPOPT iteration than the SX virtual machine; ``-O0`` compiles in 24 s but
#: evaluates 35 % slower than the virtual machine (docs/conventions.md, "The shaping NLP").
COMPILE_FLAGS = ("-O1",)
#: MX graphs' C (about 1 MB for the sweep's Earth-Mars Bezier NLP): ``-O3`` for this machine's
#: vector instructions (``-march=native``) compiles in about 34 s and runs the sweep benchmark's
#: grid about 10 % faster than ``-O2`` (22 s; itself 20-25 % faster than the MX virtual machine;
#: ``-O3`` alone is no faster than ``-O2``). ``-ffp-contract=off`` keeps the compiler from fusing a
#: multiply and an add into one FMA instruction, which would round differently from the virtual
#: machine; ``-fno-math-errno`` only drops the ``errno`` branch of ``sqrt``: the library still does
#: the virtual machine's operations in the same order, to the same bits (docs/conventions.md,
#: "Screening at scale"). A library built with them runs only on CPUs like the one it was
#: compiled on, so :func:`graph_key` names the CPU for MX graphs.
MX_COMPILE_FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno")
#: what an MX compile falls back to when the compiler rejects :data:`MX_COMPILE_FLAGS`
MX_PORTABLE_FLAGS = ("-O2",)
#: a compile lock older than this is taken for the remains of a killed compile
STALE_LOCK_S = 3600.0
#: a library whose checksum file has not appeared this long after it was written is removed (a
#: compile writes the checksum right after renaming the library into place)
UNVERIFIED_S = 60.0

_mode = "read"
#: held while the working folder is changed for CasADi's code generator
_CWD = threading.Lock()
#: what :func:`nlpsol` did in this process: solvers loaded compiled, built, compiles started
counts = {"loaded": 0, "built": 0, "scheduled": 0}
_CHILD = "import sys; from shaping.solvers.graph_cache import _main; sys.exit(_main(sys.argv[1:]))"
_ENV_PRIORITY = "SHAPING_COMPILE_PRIORITY"  # set by schedule for its child: "low" or "normal"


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
    """SHA-256 of the serialised ``(x, p) -> (f, g)`` function of an NLP dict; for an MX graph,
    of the compile flags and this CPU too (its library is built for this CPU's instructions, so
    a cache folder shared by different machines keeps one library per kind of CPU)."""
    text = _oracle(nlp).serialize()
    if isinstance(nlp["x"], ca.MX):
        text += "\0" + " ".join(MX_COMPILE_FLAGS) + "\0" + cpu_tag()
    return hashlib.sha256(text.encode()).hexdigest()[:32]


@functools.lru_cache(maxsize=1)
def cpu_tag() -> str:
    """What identifies this CPU's instruction set: the model and feature flags of its first
    processor in ``/proc/cpuinfo`` (Linux), else the platform's machine and processor names."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    keys = ("model name", "flags", "features", "cpu implementer", "cpu part", "isa")
    first = text.split("\n\n", 1)[0]
    lines = sorted(ln.strip() for ln in first.splitlines() if ln.split(":", 1)[0].strip().lower() in keys)
    return "\n".join(lines) or f"{platform.machine()} {platform.processor()}"


def _oracle(nlp: dict) -> ca.Function:
    x, p = nlp["x"], nlp.get("p", ca.SX(0, 1))
    return ca.Function("oracle", [x, p], [nlp["f"], nlp["g"]])


def compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def nlpsol(name: str, nlp: dict, options: dict) -> ca.Function:
    """``casadi.nlpsol(name, "ipopt", nlp, options)``, from the compiled cache when it can be."""
    return solver(name, nlp, options)[0]


def solver(name: str, nlp: dict, options: dict) -> tuple[ca.Function, str | None, bool]:
    """:func:`nlpsol`, with the NLP's :func:`graph_key` (None in mode ``off``, where it is not
    computed) and whether the solver was loaded from its library."""
    m = mode()
    if m == "off":
        counts["built"] += 1
        return ca.nlpsol(name, "ipopt", nlp, options), None, False
    key = graph_key(nlp)
    lib = library(name, key)
    loaded = load(name, lib, options)
    if loaded is not None:
        return loaded, key, True
    built = ca.nlpsol(name, "ipopt", nlp, options)
    counts["built"] += 1
    if m == "on" and compiler() is not None and schedule(nlp, lib, built):
        counts["scheduled"] += 1
    return built, key, False


def library(name: str, key: str) -> Path:
    """Where the compiled solver of an NLP with :func:`graph_key` ``key`` is kept, in this
    process's cache folder: ``<cache_dir>/<name>-<key>.so``."""
    return cache_dir() / f"{name}-{key}.so"


def checksum_file(lib: Path) -> Path:
    """Where the SHA-256 and size of ``lib`` are recorded."""
    return lib.with_suffix(".sha256")


def _record(lib: Path) -> None:
    """Write the checksum file of ``lib`` (atomically: a reader sees the whole line or none)."""
    line = f"{_digest(lib)} {lib.stat().st_size} casadi-{ca.__version__}\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{lib.name}.", dir=lib.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(line)
    os.replace(tmp, checksum_file(lib))


def _discard(lib: Path, why: str) -> None:
    """Remove a library that failed its check (and its checksum file), with one warning."""
    for f in (lib, checksum_file(lib)):
        f.unlink(missing_ok=True)
    warnings.warn(f"graph cache: removed {lib.name} ({why}); building the NLP in memory instead "
                  "(the next compile writes a new library)", RuntimeWarning, stacklevel=3)


def verified(lib: Path) -> bool:
    """Whether ``lib`` matches the checksum recorded when it was put in place. A library that
    does not, or has had no checksum for ``UNVERIFIED_S``, is removed (:func:`_discard`); one whose
    checksum is still being written is left for later."""
    try:
        digest, size, *_ = checksum_file(lib).read_text().split()
        stat = lib.stat()
    except FileNotFoundError:
        if lib.exists() and time.time() - lib.stat().st_mtime > UNVERIFIED_S:
            _discard(lib, "it has no checksum")
        return False
    except (OSError, ValueError):
        _discard(lib, "its checksum file is unreadable")
        return False
    if stat.st_size != int(size) or _digest(lib) != digest:
        _discard(lib, f"it does not match its checksum: {stat.st_size} bytes against {size}")
        return False
    return True


def load(name: str, lib: Path, options: dict) -> ca.Function | None:
    """The solver compiled into ``lib``, or None when it is not there, fails its checksum
    (:func:`verified`) or is not readable; the caller then builds as if it were not there."""
    if not lib.exists() or not verified(lib):
        return None
    try:
        loaded = ca.nlpsol(name, "ipopt", str(lib), options)
    except RuntimeError:
        return None
    counts["loaded"] += 1
    return loaded


def schedule(nlp: dict, lib: Path, built: ca.Function | None = None, low_priority: bool = True) -> bool:
    """Start the detached compile of ``nlp`` into ``lib`` unless one is under way. An MX graph's
    C code is written here from ``built`` (its solver) and only compiled in the child, which runs
    at the lowest priority unless ``low_priority`` is False (a long sweep that gains from the
    library within its own run)."""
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
    if isinstance(nlp["x"], ca.SX):
        spec = lib.with_suffix(".casadi")
        _oracle(nlp).save(str(spec))
        job = ["compile", str(spec), str(lib)]
    else:
        try:
            source = _write_c(built if built is not None else ca.nlpsol(lib.stem.split("-")[0], "ipopt", nlp), lib)
        except Exception:  # noqa: BLE001 (no code, no compile: the caller keeps its built solver)
            lock.unlink(missing_ok=True)
            return False
        job = ["compile-c", str(source), str(lib)]
    log = open(lib.with_suffix(".log"), "w")  # noqa: SIM115 (handed to the child)
    subprocess.Popen([sys.executable, "-c", _CHILD, *job],
                     stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True,
                     env={**os.environ, ENV_MODE: "off", _ENV_PRIORITY: "low" if low_priority else "normal"})
    log.close()
    return True


def _write_c(built: ca.Function, lib: Path, dependencies: bool = True) -> Path:
    """Write the C code of a solver (its functions and dependencies; ``dependencies=False``:
    of a plain function itself) into a fresh work folder beside ``lib``; returns the file."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{lib.stem}-", dir=lib.parent))
    with _CWD:  # CasADi writes into the working folder and wants a bare file name
        cwd = os.getcwd()
        os.chdir(work)
        try:
            if dependencies:
                built.generate_dependencies("nlp.c")
            else:
                built.generate("nlp.c")
        finally:
            os.chdir(cwd)
    return work / "nlp.c"


def _compile_c(source: Path, lib: Path, flags: tuple[str, ...], fallback: tuple[str, ...] | None = None) -> Path:
    """Compile ``source`` into ``lib`` (renamed into place: a killed compile leaves no library)
    and remove its work folder; if the compiler fails with ``flags``, once more with
    ``fallback`` when given."""
    try:
        tmp = source.parent / "nlp.so"
        attempts = [flags] if fallback is None else [flags, fallback]
        for i, f in enumerate(attempts):
            try:
                subprocess.run([compiler() or "cc", "-fPIC", "-shared", *f, str(source), "-o", str(tmp)], check=True)
                break
            except subprocess.CalledProcessError:
                if i == len(attempts) - 1:
                    raise
                print(f"the compiler rejected {' '.join(f)}; compiling with {' '.join(attempts[i + 1])}", flush=True)
        os.replace(tmp, lib)
        _record(lib)
    finally:
        shutil.rmtree(source.parent, ignore_errors=True)
    return lib


def compiled_function(fn: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> Path | None:
    """A shared library of ``fn``'s C code (CasADi's calling convention, symbol ``fn.name()``),
    compiled once into the cache folder under a key of its serialised form; None without a C
    compiler or when the compile fails (the caller evaluates ``fn`` itself)."""
    if compiler() is None:
        return None
    key = hashlib.sha256(fn.serialize().encode() + " ".join(flags).encode()).hexdigest()[:24]
    lib = cache_dir() / f"{fn.name()}-{key}.so"
    if lib.exists() and verified(lib):
        return lib
    try:
        return _compile_c(_write_c(fn, lib, dependencies=False), lib, flags)
    except (OSError, subprocess.CalledProcessError):
        return None


def compile_graph(spec: Path, lib: Path, flags: tuple[str, ...] = COMPILE_FLAGS) -> Path:
    """Rebuild the solver of a saved SX oracle, generate its C code and compile it to ``lib``."""
    oracle = ca.Function.load(str(spec))
    x = ca.SX.sym("x", oracle.size1_in(0))
    p = ca.SX.sym("p", oracle.size1_in(1))
    f, g = oracle(x, p)
    solver = ca.nlpsol(lib.stem.split("-")[0], "ipopt", {"x": x, "p": p, "f": f, "g": g})
    return _compile_c(_write_c(solver, lib), lib, flags)


def compile_mx(built: ca.Function, lib: Path, flags: tuple[str, ...] | None = None) -> Path:
    """Compile the solver ``built`` over an MX graph into ``lib`` in this process (what the
    detached child of :func:`schedule` does from the code written beside the library): at
    ``flags``, or by default at :data:`MX_COMPILE_FLAGS`, falling back to
    :data:`MX_PORTABLE_FLAGS`."""
    fallback = None if flags is not None else MX_PORTABLE_FLAGS
    return _compile_c(_write_c(built, lib), lib, MX_COMPILE_FLAGS if flags is None else flags, fallback)


def entries() -> list[Path]:
    d = cache_dir()
    return sorted(d.glob("*.so")) if d.is_dir() else []


def jit_folder() -> Path:
    """Where :func:`jit_compiler` keeps the objects of CasADi's just-in-time compiles."""
    return cache_dir() / "jit"


def jit_entries() -> list[Path]:
    d = jit_folder()
    return sorted(d.glob("*.o")) if d.is_dir() else []


def jit_compiler(cc: str) -> str:
    """The ``compiler`` of CasADi's shell JIT (``jit_options``): the C compiler ``cc`` through
    :mod:`shaping.solvers.jit_objects`, which keeps each object in :func:`jit_folder` and copies it
    when a later process compiles the same source; ``cc`` itself with the cache mode ``off``."""
    import shlex

    from . import jit_objects

    if mode() == "off":
        return cc
    return " ".join(shlex.quote(v) for v in (sys.executable, jit_objects.__file__, "--dir", str(jit_folder()), cc))


def clear() -> int:
    """Remove the cache folder of every CasADi version; returns the files removed."""
    root = cache_dir().parent
    n = sum(1 for f in root.rglob("*") if f.is_file()) if root.is_dir() else 0
    if root.is_dir():
        shutil.rmtree(root)
    return n


def _lowest_priority() -> None:
    """Give this (compile) process only what the machine leaves idle, so a sweep's workers come
    first: nice 19, and, where Linux groups a session's processes for scheduling (autogroup, and
    this process leads its own session), the group's nice too; otherwise nice would only rank it
    within its own session and the compile would take a whole core from the workers."""
    try:
        os.nice(19)
    except (AttributeError, OSError):
        pass
    try:
        Path("/proc/self/autogroup").write_text("19")
    except OSError:
        pass


def _main(argv: list[str]) -> int:
    if os.environ.get(_ENV_PRIORITY, "low") == "low":
        _lowest_priority()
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
    if len(argv) == 3 and argv[0] == "compile-c":
        source, lib = Path(argv[1]), Path(argv[2])
        try:
            t0 = time.perf_counter()
            _compile_c(source, lib, MX_COMPILE_FLAGS, MX_PORTABLE_FLAGS)
            print(f"compiled {lib} in {time.perf_counter() - t0:.1f} s")
            return 0
        finally:
            lib.with_suffix(".lock").unlink(missing_ok=True)
    print("usage: python -m shaping.solvers.graph_cache compile SPEC LIB | compile-c SOURCE LIB", file=sys.stderr)
    return 2
