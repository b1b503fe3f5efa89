"""Running a sweep: in this process or on Dask, the expected time and the workers' memory before it
starts, the background compiles, the time limit, and any list of transfers on the same runner.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..core import budget
from ..shapes.families import ShapeSpec
from ..strategies.starts import solve_point
from .files import SweepConfig, body_key, load_sweep
from .grid import columns, point_options, point_transfer, result_row, shape_model, solve_task, tasks
from .report import load, plot
from .store import Store, require_extra


def default_out(cfg: SweepConfig) -> Path:
    return Path("out") / "sweeps" / cfg.name


def run(cfg: SweepConfig | str | Path, out: str | Path | None = None, client=None, workers: int | None = None,
        scheduler: str | None = None, resume: bool = False, progress: bool = True, plots: bool = True,
        compile_graphs: bool = True) -> Path:
    """Run a sweep into ``out`` (default ``out/sweeps/NAME``) and return that folder.

    Parameters
    ----------
    cfg
        A :class:`SweepConfig` or the path of a sweep file.
    client
        A ``dask.distributed.Client`` to use (then ``workers`` / ``scheduler`` are ignored).
    workers
        Local worker processes (default: the number of cores), forked from this process on Linux
        (:data:`FORK`), a local Dask cluster elsewhere; ``0`` solves in this process.
    scheduler
        Address of an existing Dask scheduler (``tcp://host:port``).
    resume
        Continue a sweep stored in ``out`` (its finished tasks are skipped); without it an
        existing sweep in ``out`` is an error, never overwritten.
    compile_graphs
        Compile the sweep's NLP graphs in the background when no compiled library is cached
        (:func:`schedule_compiles`); tasks switch to the library when it appears. The results do
        not depend on it. ``$SHAPING_GRAPH_CACHE`` (``off``, ``read``) overrides it.
    """
    if not isinstance(cfg, SweepConfig):
        cfg = load_sweep(cfg)
    require_extra(dask=_uses_dask(client, workers, scheduler))
    out = Path(out) if out is not None else default_out(cfg)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers: expected a whole number >= 0, got {workers!r}")
    all_tasks = tasks(cfg)
    n_workers = _worker_count(client, workers, scheduler)
    check_sweep_memory(cfg, n_workers)
    store = Store(out, cfg.name, cfg.fingerprint(), cfg.n_points, len(all_tasks), resume, cfg.source)
    done_before = sum(len(all_tasks[k]) for k in store.done) * len(cfg.tofs_days)
    if compile_graphs and len(store.done) < len(all_tasks):
        started = schedule_compiles(cfg)
        if started and progress:
            how = "low priority" if cfg.n_points < LONG_SWEEP else "normal priority (a long sweep)"
            print(f"sweep: compiling {started} NLP graph(s) in the background at {how}, about 20 s of a core "
                  "each; tasks load them when they are ready, later sweeps from the start (shaping cache)",
                  file=sys.stderr)
    if len(store.done) < len(all_tasks) and progress and cfg.n_points - done_before >= ESTIMATE_POINTS:
        print(estimate_text(cfg, cfg.n_points - done_before, n_workers), file=sys.stderr, flush=True)
    try:
        _execute(solve_task, cfg, all_tasks, store, cfg.n_points, done_before, progress, client, workers, scheduler,
                 cfg.fingerprint())
        if budget.was_cut():
            print(f"sweep: {budget.expiry_text()}: {len(store.done)} of {len(all_tasks)} tasks are stored in {out}; "
                  "run again with --resume to continue", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print(f"interrupted: {len(store.done)} of {len(all_tasks)} tasks are stored in {out}; "
              "run again with --resume to continue", file=sys.stderr)
        raise
    finally:
        store.release()
    if plots:
        try:
            plot(out)
        except Exception as exc:  # a picture must not cost the stored results
            print(f"sweep: the plots failed ({type(exc).__name__}: {exc}); the results are stored in {out}",
                  file=sys.stderr)
    return out


#: A sweep with at least this many points to solve says what it expects before it starts.
ESTIMATE_POINTS = 100


#: Grid points solved in this process to time a point before a sweep starts (:func:`estimate`).
ESTIMATE_SAMPLES = 3


def _worker_count(client, workers: int | None, scheduler: str | None) -> int:
    """The processes that will solve at once: a client's or scheduler's workers are not known
    before they are asked, so one is assumed (the estimate is then per worker)."""
    if client is not None or scheduler is not None:
        return 1
    return 1 if workers == 0 else (workers or os.cpu_count() or 1)


def worker_memory(cfg: SweepConfig) -> float:
    """The NLP memory (bytes) one worker builds: every method's graph of the sweep
    (:func:`shaping.solvers.nlp.nlp_memory`)."""
    from ..solvers.nlp import nlp_memory

    return sum(nlp_memory(sc.spec, sc.limit_nodes)
               for m in cfg.methods for sc in [cfg.scenario.shape_config(m)])


def check_sweep_memory(cfg: SweepConfig, n_workers: int) -> None:
    """Refuse a sweep whose workers would together build more NLP memory than the limit
    (:func:`shaping.core.resources.check_memory`)."""
    from ..core.resources import check_memory

    per = worker_memory(cfg)
    check_memory("--workers", n_workers * per, f"{n_workers} workers building the sweep's NLPs "
                                               f"({per / 1024.0**2:.0f} MB each)")


def estimate(cfg: SweepConfig, n_points: int, n_workers: int, samples: int = ESTIMATE_SAMPLES) -> dict:
    """What a sweep of ``n_points`` points on ``n_workers`` workers is expected to take: a few
    grid points (first, middle and last column, middle time of flight) solved here as the tasks
    solve them, their median time per point times the points over the workers, and the workers'
    NLP memory. Points differ (an infeasible one costs several times a feasible one), so this
    is a guide, not a bound."""
    from ..strategies.revolutions import search

    cols = columns(cfg)
    picks = sorted({round(i * (len(cols) - 1) / max(1, samples - 1)) for i in range(samples)})
    tof = cfg.tofs_days[len(cfg.tofs_days) // 2]
    if cfg.solver == "batch" and all(cols[i].n_rev != "auto" for i in picks):
        # the batch solves a task's points together: the sampled columns' every time of flight
        # solved as one task (the batch's cost per point falls with its size, so this errs high)
        task = [cols[i] for i in picks]
        solve_task(cfg, task)  # the first call builds the shape model and compiles the node function
        t0 = time.perf_counter()
        solve_task(cfg, task)
        per_point = (time.perf_counter() - t0) / (len(task) * len(cfg.tofs_days))
        return {"points": int(n_points), "workers": int(n_workers), "samples": len(task) * len(cfg.tofs_days),
                "per_point_s": per_point, "expected_s": per_point * n_points / n_workers,
                "memory_bytes": n_workers * worker_memory(cfg)}
    times = []
    for i in picks:
        col = cols[i]
        sc = cfg.scenario.shape_config(col.method)
        shape, opts = shape_model(sc.spec), point_options(cfg, col.method, cfg.max_iter)
        tr = point_transfer(cfg, col, tof)

        def one(tr=tr, shape=shape, opts=opts, auto=col.n_rev == "auto"):
            if auto:
                search(tr, shape, opts, screen="batch" if cfg.solver == "batch" else "ipopt")
            else:
                solve_point(tr, shape, opts, [("paper", None)], cfg.screen_iter, cfg.screen_ratio)

        t0 = time.perf_counter()  # the first sample builds the graphs too: the median leaves it out
        one()
        times.append(time.perf_counter() - t0)
    per_point = float(np.median(times))
    memory = n_workers * worker_memory(cfg)
    return {"points": int(n_points), "workers": int(n_workers), "samples": len(times), "per_point_s": per_point,
            "expected_s": per_point * n_points / n_workers, "memory_bytes": memory}


def estimate_text(cfg: SweepConfig, n_points: int, n_workers: int) -> str:
    e = estimate(cfg, n_points, n_workers)
    t = e["expected_s"]
    when = f"{t / 3600.0:.1f} h" if t >= 5400 else (f"{t / 60.0:.0f} min" if t >= 90 else f"{t:.0f} s")
    return (f"sweep: {e['points']} points to solve on {e['workers']} worker(s): expected about {when} "
            f"({e['per_point_s'] * 1e3:.0f} ms per point, from {e['samples']} points solved here first; "
            f"points differ several-fold) and about {e['memory_bytes'] / 1024.0**3:.1f} GB for the workers' NLPs")


#: from this many points a sweep compiles its graphs at normal priority: the compile (about 22 s of
#: a core) then finishes early in the run and the rest runs about 20 % faster; at the lowest
#: priority a sweep that keeps every core busy would starve it until its end. Smaller sweeps
#: compile at the lowest priority (at normal priority the 160-point benchmark grid took 25.8 s
#: on two workers against 11.8 s without the compile; docs/conventions.md, "Sweeps").
LONG_SWEEP = 2000


def schedule_compiles(cfg: SweepConfig) -> int:
    """Build the sweep's NLP graphs here (or take this process's) and start the background
    compile of each that has no compiled library yet (:mod:`shaping.solvers.graph_cache`; MX graphs,
    about 20 s of one core each); returns how many compiles were started. Nothing is compiled
    when ``$SHAPING_GRAPH_CACHE`` is ``off`` or ``read``, in mode ``off``, or without a C compiler.
    The compiled library does the virtual machine's operations in the same order, so a task gives
    the same rows with or without it."""
    from ..solvers import graph_cache
    from ..solvers.nlp import ShapingProblem

    env = os.environ.get(graph_cache.ENV_MODE, "").strip().lower()
    if (env and env != "on") or graph_cache.mode() == "off" or graph_cache.compiler() is None:
        return 0
    started, seen, graphs = 0, set(), set()
    for col in columns(cfg):
        if (col.method, col.target) in seen:
            continue
        seen.add((col.method, col.target))
        sc = cfg.scenario.shape_config(col.method)
        tr = point_transfer(cfg, col, cfg.tofs_days[0])
        if col.n_rev == "auto":
            tr = replace(tr, n_rev=0)
        g = ShapingProblem(tr, shape_model(sc.spec),
                           point_options(cfg, col.method, cfg.max_iter)).graph
        if id(g) in graphs:
            continue
        graphs.add(id(g))
        lib = g.library  # in this process's cache folder, whatever g was built with
        # a solver loaded from a library cannot write C code: the compile then builds its own
        if not lib.exists() and graph_cache.schedule(g.nlp, lib, None if g.compiled else g.solver,
                                                     low_priority=cfg.n_points < LONG_SWEEP):
            started += 1
    return started


def _execute(fn, payload, all_tasks, store, n_points, done_before, progress, client, workers, scheduler,
             key: str) -> None:
    """Run ``fn(payload, task)`` for every task not yet in ``store`` (in this process when
    ``workers == 0`` and no client or scheduler is given, on forked local workers when
    :data:`FORK` allows, else on Dask) and store each task's rows as it completes, with the
    progress bar."""
    todo = [k for k in range(len(all_tasks)) if k not in store.done]
    if not todo:
        return
    make_bar = lambda: _Progress(n_points, done_before, progress)  # noqa: E731
    if client is None and scheduler is None and workers == 0:
        bar = make_bar()
        try:
            for k in todo:
                if budget.expired():
                    break
                rows = fn(payload, all_tasks[k])
                store.write(k, rows)
                store.done.add(k)
                bar.update(rows)
        finally:
            bar.close()
        return
    if not _uses_dask(client, workers, scheduler):
        _run_forked(fn, payload, all_tasks, todo, store, make_bar, workers or os.cpu_count() or 1)
        return
    _run_dask(fn, payload, all_tasks, todo, store, make_bar, client, workers, scheduler, key)


#: The start method of the local workers: forked from this process, which has imported the
#: package and built the sweep's models, so a worker computes at once (a Dask worker spawns,
#: imports and builds them again: 2-3 s of the whole window's 32 s; docs/conventions.md,
#: "Sweeps"). Where the platform does not fork safely (not Linux) the local workers are a Dask
#: cluster.
FORK = "fork" if sys.platform.startswith("linux") else None

def _uses_dask(client, workers: int | None, scheduler: str | None) -> bool:
    """Whether the tasks run on Dask: a client or scheduler given, or local workers where the
    platform does not fork (:data:`FORK`); in this process (``workers == 0``) or forked, not."""
    return client is not None or scheduler is not None or (workers != 0 and FORK is None)


#: How often the local pool is started again after a worker dies (the tasks it held are solved
#: again; those already stored are kept).
POOL_RESTARTS = 3

_POOL_JOB: tuple = ()


def _pool_start(fn, payload, all_tasks, cache: str) -> None:
    """A forked worker's start: the sweep's function, configuration and tasks are this process's
    (inherited, never pickled); compiled graphs are read, never compiled, as on Dask."""
    global _POOL_JOB
    from ..solvers import graph_cache

    budget.detach()
    os.environ[graph_cache.ENV_MODE] = cache
    _POOL_JOB = (fn, payload, all_tasks)


def _pool_task(k: int) -> list[dict]:
    fn, payload, all_tasks = _POOL_JOB
    return fn(payload, all_tasks[k])


def _run_forked(fn, payload, all_tasks, todo, store, make_bar, n: int) -> None:
    """Run ``fn(payload, task)`` for the tasks ``todo`` on ``n`` processes forked from this one,
    at most ``n`` tasks handed out at a time (so the time limit stops the run within a task), and
    store each task's rows as it completes. A worker that dies (a kill, the memory) loses only
    its task's work: the pool starts again, up to :data:`POOL_RESTARTS` times."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from ..solvers import graph_cache

    cache = "off" if graph_cache.mode() == "off" else "read"
    ctx = multiprocessing.get_context(FORK)
    queue = list(todo)
    restarts = 0
    bar = make_bar()
    try:
        while queue:
            pool = ProcessPoolExecutor(n, mp_context=ctx, initializer=_pool_start,
                                       initargs=(fn, payload, all_tasks, cache))
            running: dict = {}
            try:
                while queue or running:
                    if budget.expired():
                        queue.clear()
                        break
                    while queue and len(running) < n:
                        k = queue.pop(0)
                        running[pool.submit(_pool_task, k)] = k
                    done, _ = wait(running, timeout=POLL_S, return_when=FIRST_COMPLETED)
                    for fut in done:
                        k = running[fut]
                        rows = fut.result()  # a dead worker's task stays in running: solved again
                        del running[fut]
                        store.write(k, rows)
                        store.done.add(k)
                        bar.update(rows)
            except BrokenProcessPool:
                restarts += 1
                if restarts > POOL_RESTARTS:
                    raise RuntimeError(f"sweep: a worker died {restarts} times; {len(store.done)} of "
                                       f"{len(all_tasks)} tasks are stored, run again with --resume") from None
                queue = sorted(set(queue) | {k for k in running.values() if k not in store.done})
                print(f"sweep: a worker died; starting the pool again ({restarts} of {POOL_RESTARTS})",
                      file=sys.stderr, flush=True)
            finally:
                if running:  # the time is up, a worker died or the run was interrupted: stop the rest
                    for proc in list((getattr(pool, "_processes", None) or {}).values()):
                        proc.terminate()
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        bar.close()


def _solver_friendly_spawn():
    """Dask's configuration for the local cluster's worker processes, less the
    ``MALLOC_TRIM_THRESHOLD_ = 65536`` its nannies set before a worker starts by default: with
    it, glibc hands freed memory back to the system at every 64 KiB, and IPOPT's and CasADi's
    many small allocations made the sweep benchmark's grid take 17.5 s in a worker against
    13.3-13.7 s without it (and 14-15 s in a plain process; docs/conventions.md,
    "Sweeps"). The rest of the setting (single-threaded BLAS) is kept."""
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    return dask.config.set({"distributed.nanny.pre-spawn-environ": env})


def _run_dask(fn, payload, all_tasks, todo, store, make_bar, client, workers, scheduler, key: str) -> None:
    """Run ``fn(payload, task)`` for the tasks ``todo`` on Dask and store each task's rows as it
    completes."""
    from dask.distributed import Client, LocalCluster, as_completed

    own = client is None
    cluster = None
    if own:
        if scheduler:
            client = Client(scheduler)
        else:
            n = workers or os.cpu_count() or 1
            from ..solvers import graph_cache

            # the workers read compiled graphs (never compile them: the client started what is needed)
            # unless this process reads none
            cache = "off" if graph_cache.mode() == "off" else "read"
            with _solver_friendly_spawn():
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                       env={"OMP_NUM_THREADS": "1", graph_cache.ENV_MODE: cache})
            client = Client(cluster)
        print(f"dask: {len(client.scheduler_info()['workers'])} workers, dashboard {client.dashboard_link}",
              file=sys.stderr)
    bar = make_bar()
    try:
        payload_f = client.scatter(payload, broadcast=True)
        futures = {client.submit(fn, payload_f, all_tasks[k], key=f"sweep-{key}-{k}", pure=False): k for k in todo}
        for fut in _completed(as_completed(futures), client, futures):
            k = futures[fut]
            rows = fut.result()
            store.write(k, rows)
            store.done.add(k)
            bar.update(rows)
    finally:
        bar.close()
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


#: How often a sweep under a time limit looks at the clock while no task completes (s).
POLL_S = 0.2


def _completed(ac, client, futures):
    """The futures of ``ac`` (a ``dask.distributed.as_completed``) as they complete; under a time
    limit (:mod:`shaping.core.budget`), polled so that at the deadline the tasks not yet finished are
    cancelled and the iteration ends (what was stored stays; ``--resume`` solves the rest)."""
    b = budget.current()
    if b is None or b.seconds is None:
        yield from ac
        return
    while not ac.is_empty():
        if budget.expired():
            client.cancel([f for f in futures if not f.done()])
            return
        batch = ac.next_batch(block=False)
        if not batch:
            time.sleep(POLL_S)
        yield from batch


@dataclass(frozen=True)
class TransferBatch:
    """A list of transfers to solve with one shape model and options (:func:`solve_transfers`)."""

    transfers: tuple
    shape: ShapeSpec
    options: object  # shaping.solvers.nlp.SolverOptions
    starts: tuple = ()  # shaping.strategies.multistart.Start per row of a transfer; () = one solve (papers' guess)
    solver: str = "solve"  # without starts: "solve" (ShapingProblem.solve) or "search" (the revolution search);
    # with starts: "solve" (IPOPT, solve_start) or "batch" (starts_by_batch)
    screen: tuple[int, float] = (60, 2.0)  # (screen_iter, screen_ratio) of the starts

    @property
    def rows_per_transfer(self) -> int:
        return max(1, len(self.starts))

    def fingerprint(self) -> str:
        desc = [self.shape.method, list(self.shape.orders), self.shape.nodes, self.options.fingerprint(), self.solver,
                [repr(s) for s in self.starts],
                list(self.screen) if self.starts else None]
        for tr in self.transfers:
            desc.append([tr.departure.name, body_key(tr.departure), tr.arrival.name, body_key(tr.arrival),
                         tr.departure_jd, list(tr.tof_days), tr.n_rev, tr.max_accel])
        return hashlib.sha256(json.dumps(desc, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _solve_transfers_task(batch: TransferBatch, ids: list[int]) -> list[dict]:
    from ..solvers.nlp import ShapingProblem

    shape = shape_model(batch.shape)
    if batch.starts and batch.solver == "batch":
        return starts_by_batch(batch, shape, ids)
    rows = []
    for i in ids:
        tr = batch.transfers[i]
        if not batch.starts:
            t0 = time.perf_counter()
            if batch.solver == "search":
                from ..strategies.revolutions import search

                res = search(tr, shape, batch.options)
                iters = res["search_iterations"]
            else:
                res = ShapingProblem(tr, shape, batch.options).solve()
                iters = res.nit
            rows.append(result_row(i, tr.arrival.name, batch.shape.method, tr.max_accel, tr.n_rev, tr.departure_jd,
                                   tr.tof_days, res, batch.solver if batch.solver == "search" else "paper", iters,
                                   time.perf_counter() - t0))
            continue
        from ..strategies.multistart import eq5_n_rev, solve_start

        n0 = eq5_n_rev(tr)
        done: dict = {}  # (class, TOF fraction) -> row: a class clipped at 0 repeats a start, solved once
        for j, start in enumerate(batch.starts):
            key = (max(0, n0 + start.offset), start.tof)
            if key in done:  # the same solve: its row (and its cost) under this start's id and label
                rows.append({**done[key], "point_id": i * len(batch.starts) + j, "start": start.label})
                continue
            t0 = time.perf_counter()
            res, n_rev, iters = solve_start(tr, shape, batch.options, start, *batch.screen)
            rows.append(result_row(i * len(batch.starts) + j, tr.arrival.name, batch.shape.method, tr.max_accel, n_rev,
                             tr.departure_jd, tr.tof_days, res, start.label, iters, time.perf_counter() - t0))
            done[key] = rows[-1]
    return rows


def starts_by_batch(batch: TransferBatch, shape, ids: list[int]) -> list[dict]:
    """The rows of transfers ``ids`` x ``batch.starts``, every start solved at once by the
    batched interior-point method (:func:`shaping.solvers.batch_nlp.solve_batch`, the time
    free, every start up to ``options.max_iter`` iterations: no screen); a start the
    batch does not pose, or leaves unconverged but physical within
    :data:`shaping.solvers.batch_nlp.RETRY_RATIO` x a_max, is solved by IPOPT: the first from its
    start as IPOPT's oracle solves it (:func:`shaping.strategies.multistart.solve_start`, with
    the screen), the second as the sweeps finish a batch point (:func:`shaping.sweep.grid.finish`:
    from the batch's end, then from the start)."""
    from ..solvers.batch_nlp import promising, solve_batch
    from ..strategies.multistart import eq5_n_rev, solve_start, start_problem
    from .grid import finish

    t0 = time.perf_counter()
    keys, posed, first = [], {}, {}
    for i in ids:
        n0 = eq5_n_rev(batch.transfers[i])
        classes: dict = {}  # the transfer's problems by revolution count, one per class
        for j, start in enumerate(batch.starts):
            key = (i, max(0, n0 + start.offset), start.tof)  # a class clipped at 0 repeats a start: solved once
            keys.append((i, j, key))
            if key not in posed:
                posed[key] = start_problem(batch.transfers[i], shape, batch.options, start, classes)
                first[key] = j
    order = list(posed)
    results = solve_batch([posed[k][0] for k in order], [posed[k][1] for k in order])
    share = (time.perf_counter() - t0) / max(1, len(order))
    done: dict = {}
    for key, res in zip(order, results, strict=True):
        i, n_rev, _ = key
        tr, start = batch.transfers[i], batch.starts[first[key]]
        t1 = time.perf_counter()
        if res is None:
            res, n_rev, iters = solve_start(tr, shape, batch.options, start, *batch.screen)
        elif res.success or not promising(res):
            iters = int(res.nit)
        else:  # IPOPT from the batch's end, then from the start (the sweeps' finish)
            p, x0, _ = posed[key]
            res, _, iters = finish(batch.screen, p.transfer, shape, p.options, res, [(start.label, x0)])
        done[key] = result_row(0, tr.arrival.name, batch.shape.method, tr.max_accel, n_rev, tr.departure_jd,
                               tr.tof_days, res, start.label, iters, share + time.perf_counter() - t1)
    return [{**done[key], "point_id": i * len(batch.starts) + j, "start": batch.starts[j].label}
            for i, j, key in keys]


def solve_transfers(transfers, shape: ShapeSpec, options=None, out: str | Path | None = None,
                    client=None, workers: int | None = 0, scheduler: str | None = None, resume: bool = False,
                    points_per_task: int = 16, progress: bool = True, starts=(), screen=(60, 2.0),
                    solver: str = "solve"):
    """Solve a list of transfers with the sweep runner: Dask when ``workers`` is not 0 or a
    ``client``/``scheduler`` is given, rows in the sweep's Parquet layout in ``out`` (resumable,
    as :func:`run`) or, without ``out``, only returned. Returns the DataFrame of the rows, in
    the order of ``transfers``.

    Without ``starts`` each transfer is one solve from the papers' guess (``ShapingProblem.solve``
    with ``options``; the agents' behaviour-cloning data), or with ``solver="search"`` the
    revolution search (:func:`shaping.strategies.revolutions.search`). With ``starts`` (a sequence of
    :class:`shaping.strategies.multistart.Start`) each transfer gives one row per start, ``point_id =
    transfer index x len(starts) + start index``, solved by
    :func:`shaping.strategies.multistart.solve_start` with the iteration ``screen`` (the multistart oracle
    and its labels), or with ``solver="batch"`` all of a task's starts at once by the batched
    solver, IPOPT for the starts it leaves (:func:`starts_by_batch`)."""
    import tempfile

    from ..solvers.nlp import SolverOptions

    require_extra(dask=_uses_dask(client, workers, scheduler))
    if not isinstance(shape, ShapeSpec):
        raise TypeError(f"shape: expected a ShapeSpec (method, orders, nodes), got {shape!r}")
    batch = TransferBatch(tuple(transfers), shape, options or SolverOptions(),
                          tuple(starts), solver, (int(screen[0]), float(screen[1])))
    if solver not in ("solve", "search", "batch"):
        raise ValueError(f"solver: 'solve', 'search' or 'batch', got {solver!r}")
    if solver == "batch" and not batch.starts:
        raise ValueError("solver: 'batch' solves the starts of a multistart (give starts)")
    if not batch.transfers:
        raise ValueError("transfers: the list is empty")
    ids = list(range(len(batch.transfers)))
    per = max(1, points_per_task // batch.rows_per_transfer)
    all_tasks = [ids[i:i + per] for i in range(0, len(ids), per)]
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory()
        out = Path(tmp.name) / "transfers"
    out = Path(out)
    try:
        n_rows, k_rows = len(ids) * batch.rows_per_transfer, batch.rows_per_transfer
        store = Store(out, "transfers", batch.fingerprint(), n_rows, len(all_tasks), resume)
        done_before = sum(len(all_tasks[k]) * k_rows for k in store.done)
        try:
            _execute(_solve_transfers_task, batch, all_tasks, store, n_rows, done_before, progress, client, workers,
                     scheduler, batch.fingerprint())
        finally:
            store.release()
        return load(out)
    finally:
        if tmp is not None:
            tmp.cleanup()


class _Progress:
    """Points done, feasible so far, points per second and ETA (tqdm on stderr)."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.feasible = 0
        self.bar = tqdm(total=total, initial=done, unit="pt", disable=not enabled, file=sys.stderr,
                        dynamic_ncols=True, desc="sweep")

    def update(self, rows: list[dict]) -> None:
        self.feasible += sum(1 for r in rows if r["success"])
        self.bar.update(len(rows))
        self.bar.set_postfix(feasible=self.feasible, refresh=False)

    def close(self) -> None:
        self.bar.close()
