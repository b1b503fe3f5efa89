"""Parquet storage that resumes: one part per finished task, renamed into place whole, the folder's
manifest and lock, damaged parts set aside.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from pathlib import Path

from ..core.io import write_text
from .grid import row_schema

MANIFEST = "sweep.json"


PART = re.compile(r"^part-(\d{6})\.parquet$")


TMP = re.compile(r"^\..+\.tmp(\.[a-z]+)?$")  # our own unfinished writes (shaping.core.io and the parts)


LOCK = ".lock"  # the running sweep's pid, host and start, while it writes the folder


DAMAGED = re.compile(r"^part-\d{6}\.parquet\.damaged$")  # a part that failed its check, kept aside


# ---------------------------------------------------------------------------- storage
class SweepStoreError(RuntimeError):
    """The output folder holds something a sweep must not touch (reported, never overwritten)."""


class Store:
    """The Parquet dataset of one sweep: ``sweep.json`` (the manifest) and one part per task."""

    def __init__(self, out: Path, name: str, fingerprint: str, n_points: int, n_tasks: int, resume: bool,
                 source: str = "") -> None:
        self.out = out
        self.n_tasks = n_tasks
        self.locked = False
        manifest = out / MANIFEST
        if out.exists() and not out.is_dir():
            raise SweepStoreError(f"{out}: exists and is not a folder")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepStoreError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from None
        self._lock()  # first: a folder another sweep is writing is refused before it is read
        try:
            self._open(manifest, name, fingerprint, n_points, n_tasks, resume, source)
        except BaseException:
            self.release()
            raise

    def _open(self, manifest: Path, name: str, fingerprint: str, n_points: int, n_tasks: int, resume: bool,
              source: str) -> None:
        out = self.out
        entries = sorted(p.name for p in out.iterdir() if p.name != LOCK)
        if entries and not manifest.is_file():
            raise SweepStoreError(f"{out}: holds files that are not a sweep's ({', '.join(entries[:3])}); "
                                  "choose another --out")
        if manifest.is_file():
            try:
                meta = json.loads(manifest.read_text())
                stored = meta["fingerprint"]
            except (ValueError, KeyError, TypeError) as exc:
                raise SweepStoreError(f"{manifest}: not a sweep manifest ({exc}); choose another --out") from exc
            if stored != fingerprint:
                raise SweepStoreError(f"{out}: holds the results of another sweep ({meta.get('name')!r}, a different "
                                      "grid or settings); choose another --out")
            if not resume:
                raise SweepStoreError(f"{out}: already holds this sweep's results; pass --resume to continue it, "
                                      "or choose another --out")
        foreign = [n for n in entries if n != MANIFEST and not PART.match(n) and not TMP.match(n)
                   and not DAMAGED.match(n) and n not in OUTPUTS]
        if foreign:
            raise SweepStoreError(f"{out}: holds files that are not this sweep's ({', '.join(foreign[:3])}); "
                                  "move them away or choose another --out")
        for n in entries:  # our own unfinished writes (a kill during a write)
            if TMP.match(n):
                (out / n).unlink()
        self.done = self._check_parts()
        if not manifest.is_file():
            write_text(manifest, json.dumps({
                "name": name, "fingerprint": fingerprint, "source": source, "points": n_points,
                "tasks": n_tasks, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            }, indent=1))

    def _lock(self) -> None:
        """Take the folder for this process (``.lock``: pid, host, start), or refuse while another
        live sweep holds it; a lock left by a dead process of this host is taken over. Creating
        the lock is also the first write, so an unwritable folder is reported before the grid."""
        import socket

        lock = self.out / LOCK
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                          time.gmtime())}
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    owner = json.loads(lock.read_text())
                    pid, host = int(owner["pid"]), str(owner["host"])
                except (OSError, ValueError, KeyError, TypeError):
                    owner, pid, host = {}, -1, me["host"]  # unreadable: a write killed half way
                if host == me["host"] and pid > 0 and alive(pid):
                    raise SweepStoreError(f"{self.out}: another sweep is writing this folder (pid {pid} on {host}, "
                                          f"since {owner.get('started', '?')}); wait for it to end or choose "
                                          "another --out") from None
                if host != me["host"]:
                    since = owner.get("started", "?")
                    raise SweepStoreError(f"{self.out}: a sweep on {host} (pid {pid}, since {since}) holds this "
                                          f"folder; if it has ended, remove {lock}") from None
                lock.unlink(missing_ok=True)  # its owner is gone
                continue
            except OSError as exc:
                raise SweepStoreError(f"{self.out}: cannot write there ({exc.strerror or exc}); nothing was "
                                      "solved") from None
            with os.fdopen(fd, "w") as fh:
                fh.write(json.dumps(me))
            self.locked = True
            return
        raise SweepStoreError(f"{self.out}: could not take {lock}; try again")

    def release(self) -> None:
        """Give the folder back (the lock removed if it is still this process's)."""
        if not self.locked:
            return
        self.locked = False
        lock = self.out / LOCK
        try:
            if json.loads(lock.read_text()).get("pid") == os.getpid():
                lock.unlink()
        except (OSError, ValueError, AttributeError):
            pass

    def _check_parts(self) -> set[int]:
        import pyarrow.parquet as pq

        done = set()
        schema = row_schema()
        n_tasks = self.n_tasks
        for p in sorted(self.out.glob("part-*.parquet")):
            m = PART.match(p.name)
            if not m:
                continue
            k = int(m.group(1))
            try:
                got = pq.read_schema(p)
                if k < n_tasks and got.equals(schema):
                    pq.read_table(p)  # the whole file, not only its footer: a damaged body fails here
            except Exception as exc:  # noqa: BLE001 (pyarrow raises several types for a damaged file)
                aside = p.with_name(p.name + ".damaged")
                os.replace(p, aside)
                print(f"sweep: {p.name} is damaged ({type(exc).__name__}); kept as {aside.name}, its points are "
                      "solved again", file=sys.stderr)
                continue
            if k >= n_tasks or not got.equals(schema):
                raise SweepStoreError(f"{p}: not a part of this sweep (task {k} of {n_tasks}, or another "
                                      "layout); move it away")
            done.add(k)
        return done

    def write(self, k: int, rows: list[dict]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist(rows, schema=row_schema())
        final = self.out / f"part-{k:06d}.parquet"
        tmp = self.out / f".part-{k:06d}.parquet.{os.getpid()}.tmp"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, final)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise SweepStoreError(f"{final}: could not be written ({exc.strerror or exc}); the {len(self.done)} "
                                  f"tasks stored before are kept: free the space and run again with --resume") from None


OUTPUTS = {"contour.png", "porkchop.png", "targets.png", "refined.json"}


def alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class MissingExtraError(ImportError):
    """A sweep needs the ``sweep`` extra (Dask, pyarrow, pandas, tqdm)."""


def require_extra(dask: bool = False) -> None:
    """Raise :class:`MissingExtraError` with the install command when a package of the extra is missing."""
    import importlib.util

    names = ["pyarrow", "pandas", "tqdm"] + (["distributed"] if dask else [])
    missing = [n for n in names if importlib.util.find_spec(n) is None]
    if missing:
        raise MissingExtraError(f"sweep: needs {', '.join(missing)}; install them with "
                           "pip install 'lowthrust-shaping[sweep]' (or pip install -e \".[sweep]\")")
