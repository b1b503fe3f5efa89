"""A caching C compiler for CasADi's just-in-time compiles: the object of a source compiled once
is kept, and a later process that compiles the same source with the same compiler and flags
copies it instead of running the compiler.

CasADi's ``"shell"`` JIT writes each function's (and each derivative's) C code to a file with a
random name and runs ``<compiler> <flags> -c <source> -o <object>``; the code itself is the
same in every process for the same expressions. The continuous Earth-Moon flight
(:mod:`shaping.solvers.cr3bp_flight`) spends most of its build there: gcc -O1 takes 30-35 s on
the free-steering interval's Hessian (one straight-line function of some 55,000 lines, three
quarters of it register allocation). With this module as the compiler
(:func:`shaping.solvers.graph_cache.jit_compiler`) a second process loads the same object in
milliseconds, and evaluates the same instructions.

Run as a script (it imports nothing but the standard library, so a compile does not pay for
importing the package): ``python jit_objects.py --dir <folder> <compiler> <arguments...>``. The
key is the SHA-256 of the compiler (its path, size and modification time), the arguments with
the source and object paths left out, and the source's bytes. Each object is recorded with its
own SHA-256 and size beside it (``<key>.o.sha256``, written after the object is renamed into
place) and copied only when it matches; one that does not is removed and compiled again. A
cache that cannot be written (a full disk, no permission) never fails the compile.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def digest(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def key(command: list[str]) -> str | None:
    """The cache key of one compile command (None: not a ``-c <source>.c -o <object>`` compile)."""
    if "-c" not in command or "-o" not in command[:-1]:
        return None
    out = command.index("-o") + 1
    sources = [i for i, a in enumerate(command) if a.endswith(".c")]
    if len(sources) != 1:
        return None
    exe = shutil.which(command[0]) or command[0]
    try:
        st = os.stat(exe)
    except OSError:
        return None
    h = hashlib.sha256(f"{exe}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())
    h.update("\0".join(a for i, a in enumerate(command[1:], 1) if i not in (out, sources[0])).encode())
    h.update(b"\0")
    try:
        with open(command[sources[0]], "rb") as fh:
            h.update(fh.read())
    except OSError:  # the compiler reports it
        return None
    return h.hexdigest()


def _checksum(obj: Path) -> Path:
    return obj.with_name(obj.name + ".sha256")


def cached(folder: Path, k: str) -> Path | None:
    """The kept object of key ``k`` when it matches its checksum. One that does not is removed;
    one without a checksum is left (its writer may be between its two renames, and the next
    :func:`keep` replaces it)."""
    obj = folder / f"{k}.o"
    try:
        digest_, size = _checksum(obj).read_text().split()[:2]
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        digest_, size = "", "-1"
    try:
        if obj.stat().st_size == int(size) and digest(obj) == digest_:
            return obj
    except (OSError, ValueError):
        pass
    for f in (obj, _checksum(obj)):
        try:
            f.unlink()
        except OSError:
            pass
    return None


def keep(folder: Path, k: str, made: Path) -> None:
    """Put the object ``made`` in the cache under ``k``: the copy renamed into place, then its
    checksum (so a reader that finds the checksum finds the whole object). A write that fails
    leaves no temporary file behind."""
    obj = folder / f"{k}.o"
    tmp = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{k}.", dir=folder)
        os.close(fd)
        shutil.copyfile(made, tmp)
        os.replace(tmp, obj)
        fd, tmp = tempfile.mkstemp(prefix=f".{k}.", dir=folder)
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{digest(obj)} {obj.stat().st_size}\n")
        os.replace(tmp, _checksum(obj))
        tmp = None
    except OSError:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def main(argv: list[str]) -> int:
    """``--dir <folder> <compiler> <arguments...>``: the compile, from the cache when it holds it."""
    if len(argv) < 3 or argv[0] != "--dir":
        print("usage: jit_objects.py --dir <folder> <compiler> <arguments...>", file=sys.stderr)
        return 2
    folder, command = Path(argv[1]), argv[2:]
    k = key(command)
    obj = Path(command[command.index("-o") + 1]) if k is not None else None
    if k is not None:
        hit = cached(folder, k)
        if hit is not None:
            try:
                shutil.copyfile(hit, obj)
                return 0
            except OSError:
                pass
    rc = subprocess.call(command)
    if rc == 0 and k is not None and obj.is_file():
        keep(folder, k, obj)
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
