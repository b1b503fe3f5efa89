"""The grid as tasks: columns of points (target, method, limit, class, departure) over the flight
times, each point's transfer and options, and one task's solve into rows.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from ..core.constants import DAY
from ..ephem.epochs import jd_to_iso
from ..shapes.families import ShapeSpec
from ..solvers.batch_nlp import promising
from ..solvers.status import within_limit
from ..strategies.starts import better, solve_point
from .files import SweepConfig


# ---------------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class Column:
    """One column of the grid: every TOF of one (target, method, limit, n_rev, departure)."""

    first_id: int
    target: int
    method: str
    limit: float | None
    n_rev: int | str
    departure_jd: float


def columns(cfg: SweepConfig) -> list[Column]:
    """The grid's columns in point order (point id = first_id + TOF index)."""
    out, k, n_t = [], 0, len(cfg.tofs_days)
    for ti in range(len(cfg.targets)):
        for m in cfg.methods:
            for lim in cfg.limits:
                for nr in cfg.n_revs:
                    for jd in cfg.departures_jd:
                        out.append(Column(k, ti, m, lim, nr, jd))
                        k += n_t
    return out


def tasks(cfg: SweepConfig) -> list[list[Column]]:
    """Columns grouped into tasks of about ``points_per_task`` points (whole columns, in order:
    deterministic, so a resumed sweep rebuilds the same tasks)."""
    # the batched solver wants many points per call; IPOPT's tasks stay small for the balance
    if cfg.solver == "batch":
        ppt = cfg.points_per_task or max(1, min(BATCH_POINTS, max(64, cfg.n_points // 8)))
    else:
        ppt = cfg.points_per_task or max(1, min(64, cfg.n_points // 32))
    per = max(1, ppt // len(cfg.tofs_days))
    cols = columns(cfg)
    return [cols[i:i + per] for i in range(0, len(cols), per)]


#: Points per task for the batched solver (one batch per task).
BATCH_POINTS = 512


def point_options(cfg: SweepConfig, method: str, max_iter: int):
    from ..solvers.nlp import SolverOptions

    sc = cfg.scenario.shape_config(method)
    # a grid point has its time of flight fixed; the limit check (a second solve without the
    # limit) is left out: a failing point still says how far over the limit it ended
    return SolverOptions(n_app=sc.n_app, limit_nodes=sc.limit_nodes, max_iter=max_iter, limit_check=False,
                         graph="mx", ipopt=cfg.ipopt_options)


@functools.lru_cache(maxsize=32)
def shape_model(spec: ShapeSpec):
    """The shape model of ``spec``, built once per process (its basis matrices at the nodes and
    at the dense check's grid are then computed once, not per task)."""
    return spec.build()


def point_transfer(cfg: SweepConfig, col: Column, tof: tuple[float, float]):
    return replace(cfg.scenario.transfer, arrival=cfg.targets[col.target], departure_jd=col.departure_jd,
                   tof_days=tof, n_rev=col.n_rev, max_accel=col.limit)


def solve_task(cfg: SweepConfig, task: list[Column]) -> list[dict]:
    """Solve the points of one task (runs on a worker): the rows to store."""
    from ..solvers.nlp_graph import refresh_compiled
    from ..strategies.revolutions import search

    refresh_compiled()  # a graph compiled since this worker built it (same results, faster)
    rows = []
    models: dict[str, tuple] = {}  # per method: the shape model (one per process) and the options
    batched = batch_results(cfg, task, models) if cfg.solver == "batch" else {}
    for col in task:
        shape, opts = _model(cfg, col.method, models)
        target = cfg.targets[col.target]
        prev = None
        for i, tof in enumerate(cfg.tofs_days):
            t0 = time.perf_counter()
            got = batched.get(col.first_id + i)
            if got is not None and got.success and got.problem.on_tof_bound(got.x):
                got = None  # T free and on a bound: IPOPT's solve, with its fallback starts
            if got is not None and (got.success or not promising(got)):
                res, start, iters = got, "batch", int(got.nit)
                wall = float(got.solve_time) + time.perf_counter() - t0
                prev = res.x if res.success else None
                rows.append(result_row(col.first_id + i, target.name, col.method, col.limit, col.n_rev,
                                       col.departure_jd, tof, res, start, iters, wall))
                continue
            tr = got.problem.transfer if got is not None else point_transfer(cfg, col, tof)
            if col.n_rev == "auto":  # the batch's screens where batch_results left the classes (T free)
                by = "batch" if cfg.solver == "batch" and tof[0] != tof[1] else "ipopt"
                res, start = search(tr, shape, opts, screen=by), "revolution search"
                iters = res["search_iterations"]
                wall = time.perf_counter() - t0
            else:
                starts = []
                if prev is not None and tof[0] == tof[1] and cfg.continuation:
                    x0 = prev.copy()
                    x0[-1] = tof[0] * DAY / tr.units.TIME
                    starts.append(("neighbour", x0))
                starts.append(("paper", None))
                if got is None:
                    res, start, iters = solve_point(tr, shape, opts, starts, cfg.screen_iter, cfg.screen_ratio)
                else:
                    res, start, iters = finish((cfg.screen_iter, cfg.screen_ratio), tr, shape, opts, got, starts)
                wall = time.perf_counter() - t0
            prev = res.x if res.success else None
            rows.append(result_row(col.first_id + i, target.name, col.method, col.limit, col.n_rev, col.departure_jd,
                                   tof, res, start, iters, wall))
    return rows


def _model(cfg: SweepConfig, method: str, models: dict):
    if method not in models:
        sc = cfg.scenario.shape_config(method)
        models[method] = (shape_model(sc.spec), point_options(cfg, method, cfg.max_iter))
    return models[method]



#: IPOPT's iterations from an unconverged batch point's end (the points it finishes converge in
#: a median of 30 and at most about 100; one that is not converged by then is not near an optimum).
FINISH_ITER = 150


def finish(screen: tuple[int, float], tr, shape, opts, got, starts: list):
    """IPOPT after an unconverged batch point within :data:`shaping.solvers.batch_nlp.RETRY_RATIO` x a_max: from the
    batch's end (at most :data:`FINISH_ITER` iterations), then, for a point within the limit
    (which the batch found but did not converge), from ``starts`` as a point the batch did not
    pose, with the iteration ``screen`` ``(iterations, ratio)``. Returns ``(result, start
    label, iterations)``, the batch's iterations counted."""
    quick = replace(opts, max_iter=min(opts.max_iter, FINISH_ITER))
    res, start, iters = solve_point(tr, shape, quick, [("batch", got.x)], 0)
    if not res.success and within_limit(got.get("max_accel_ratio")):
        more, label, n = solve_point(tr, shape, opts, starts, *screen)
        iters += n
        more["n_solves"] = int(more.get("n_solves", 1)) + int(res.get("n_solves", 1))
        if better(more, res):
            res, start = more, label
        else:
            res["n_solves"] = more["n_solves"]
    return res, start, iters + int(got.nit)


#: Rounds of the batched continuation (each: the unsolved points beside a solved one).
CONTINUATION_ROUNDS = 4


def _same_column(task: list[Column], a: int, b: int, n: int) -> bool:
    """Whether point ids ``a`` and ``b`` lie in the same column of ``task`` (``n`` points each)."""
    return any(c.first_id <= a and b < c.first_id + n for c in task)


def batch_results(cfg: SweepConfig, task: list[Column], models: dict) -> dict:
    """The task's points that the batched solver poses (a fixed class, the time of flight fixed
    or free; or, at a fixed time, every class of the revolution search: :func:`class_screen`),
    solved together per method: point id -> result."""
    from ..shapes.boundary import BoundaryModel
    from ..solvers.batch_nlp import solve_batch, supported
    from ..solvers.nlp import ShapingProblem

    out = {}
    for method in sorted({c.method for c in task}):
        shape, opts = _model(cfg, method, models)
        ids, problems, searched = [], [], []
        for col in task:
            if col.method != method:
                continue
            for i, tof in enumerate(cfg.tofs_days):
                tr = point_transfer(cfg, col, tof)
                if col.n_rev == "auto":  # the revolution search's classes, each one problem
                    if tof[0] != tof[1]:
                        continue
                    classes = BoundaryModel(tr).revolution_classes()
                    searched.append((col.first_id + i, [ShapingProblem(replace(tr, n_rev=k), shape, opts)
                                                         for k in classes]))
                    continue
                p = ShapingProblem(tr, shape, opts)
                if supported(p) is None:
                    ids.append(col.first_id + i)
                    problems.append(p)
        searched = [(pid, ps) for pid, ps in searched if all(supported(p) is None for p in ps)]
        n_fixed = len(problems)
        problems += [p for _, ps in searched for p in ps]
        if not problems:
            continue
        solved = solve_batch(problems, guess_ratio=cfg.guess_ratio)
        out.update(class_screen(searched, solved[n_fixed:]))
        problems, solved = problems[:n_fixed], solved[:n_fixed]
        got = dict(zip(ids, solved, strict=True))
        # the sweep's continuation, batched: a point the batch left unsolved starts again from
        # its solved neighbour in the column (the previous time of flight), while that solves more
        by_id = dict(zip(ids, problems, strict=True))
        fresh = {pid for pid in ids if got[pid].success}  # solved points whose neighbour has not started from them
        for _ in range(CONTINUATION_ROUNDS if cfg.continuation else 0):
            again = [(pid, got[pid - 1].x) for pid in ids
                     if not got[pid].success and pid - 1 in fresh and not by_id[pid].transfer.tof_free
                     and _same_column(task, pid - 1, pid, len(cfg.tofs_days))]
            if not again:
                break
            retry = solve_batch([by_id[pid] for pid, _ in again],
                                [np.concatenate([x[:-1], [by_id[pid].x_paper[-1]]]) for pid, x in again])
            fresh = set()
            for (pid, _), r in zip(again, retry, strict=True):
                if r.success:
                    r["nit"] = int(r.nit) + int(got[pid].nit)
                    got[pid] = r
                    fresh.add(pid)
        out.update(got)
    return out


def class_screen(searched: list, results: list) -> dict:
    """The revolution search of fixed-TOF points done by the batch: ``searched`` holds each
    point's id and its problems, one per class of :meth:`BoundaryModel.revolution_classes`
    (in that order), ``results`` the batch's results of those problems in the same order. A
    point with a feasible class gets the best one (lowest delta-V), with the search's fields:
    ``n_rev_candidates`` (every class, each solved once), ``class_results``, ``n_rev_class``,
    ``search_iterations`` and ``n_solves``, ``nit`` counting every class's iterations. A point
    with none is left out (the caller's revolution search solves it with IPOPT)."""
    import copy

    from ..strategies.revolutions import candidate

    out, j = {}, 0
    for pid, ps in searched:
        rs = dict(zip((p.boundary.n_rev for p in ps), results[j:j + len(ps)], strict=True))
        j += len(ps)
        feasible = [k for k, r in rs.items() if r.success]
        if not feasible:
            continue
        k_best = min(feasible, key=lambda k: (rs[k].delta_v, k))
        best = copy.copy(rs[k_best])
        total = sum(int(r.nit) for r in rs.values())
        best["n_rev_candidates"] = [{**candidate(k, r), "screen_only": False} for k, r in sorted(rs.items())]
        best["class_results"] = dict(sorted(rs.items()))
        best["n_rev_class"], best["search_iterations"], best["nit"] = k_best, total, total
        best["n_solves"] = len(rs)
        out[pid] = best
    return out


def finite(v) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def result_row(pid: int, target: str, method: str, limit, n_rev, jd: float, tof, res, start: str, iters: int,
         wall: float) -> dict:
    """One stored point: its inputs, the outcome and the decision vector (the Parquet schema)."""
    ok = bool(res.success)
    return {
        "point_id": pid, "target": target, "method": method, "max_accel_m_s2": limit,
        "n_rev_set": None if n_rev == "auto" else int(n_rev), "departure_jd": jd,
        "departure_date": jd_to_iso(jd)[:10], "tof_min_days": float(tof[0]), "tof_max_days": float(tof[1]),
        "success": ok, "status": int(res.status), "message": str(res.message),
        "delta_v_km_s": finite(res.delta_v / 1e3) if ok else None,
        "tof_days": float(res.tof / DAY), "n_rev": int(res.n_rev),
        "max_accel_ratio": finite(res.max_accel_ratio), "max_accel_ratio_dense": finite(res.max_accel_ratio_dense),
        "iterations": int(iters), "solve_time_s": float(res.solve_time), "wall_time_s": float(wall), "start": start,
        "x": [float(v) for v in res.x], "solves": int(res.get("n_solves", 1)),
    }


def row_schema():
    import pyarrow as pa

    return pa.schema([
        ("point_id", pa.int64()), ("target", pa.string()), ("method", pa.string()),
        ("max_accel_m_s2", pa.float64()), ("n_rev_set", pa.int32()), ("departure_jd", pa.float64()),
        ("departure_date", pa.string()), ("tof_min_days", pa.float64()), ("tof_max_days", pa.float64()),
        ("success", pa.bool_()), ("status", pa.int32()), ("message", pa.string()), ("delta_v_km_s", pa.float64()),
        ("tof_days", pa.float64()), ("n_rev", pa.int32()), ("max_accel_ratio", pa.float64()),
        ("max_accel_ratio_dense", pa.float64()), ("iterations", pa.int32()), ("solve_time_s", pa.float64()),
        ("wall_time_s", pa.float64()), ("start", pa.string()), ("x", pa.list_(pa.float64())),
        ("solves", pa.int32()),
    ])
