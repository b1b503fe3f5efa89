"""Launch-window and target screening: many shaping solves over a grid, on Dask, into Parquet.

A sweep file is TOML: a base scenario (its shape settings, spacecraft and departure body) and a
``[sweep]`` table with the grid.

.. code-block:: toml

    name = "earth-mars-window"
    scenario = "earth-mars-ffs"          # built-in name, or a path relative to this file
    [sweep]
    departure = {start = "2015-01-01", stop = "2030-01-01", step_days = 50}   # or a list of dates
    tof_days = {start = 500, stop = 2000, step = 50}  # or a list; omitted: the scenario's tof_days
    n_rev = [1, 2, 3, 4]                 # or "auto" (the revolution search per point)
    targets = ["mars"]                   # bodies (names or tables); omitted: the scenario's arrival
    catalogue = "../catalogues/neas-sbdb.csv"   # or a JPL SBDB CSV export (one body per row)
    methods = ["fourier"]                # omitted: the scenario's method
    max_accel_m_s2 = [1.5e-4]            # omitted: the scenario's limit
    max_iter = 300                       # IPOPT iterations per start
    points_per_task = 64                 # grid points per Dask task (whole TOF columns; default: the
                                         # smaller of 64 and 1/32 of the grid, so small grids spread)
    continuation = true                  # warm-start each point from its solved TOF neighbour
    screen_iter = 60                     # first iterations of a start; 0: every start runs to max_iter
    screen_ratio = 2.0                   # ... after which it goes on only if within this x a_max
    ipopt = {mumps_scaling = 77}         # IPOPT options over the sweep's SWEEP_IPOPT (77: MUMPS' own)

Every grid point (target x method x limit x n_rev x departure x TOF) is one shaping solve with the
time of flight fixed (or free over the scenario's range when ``tof_days`` is omitted and the
scenario's is a range). A task solves whole columns along the TOF axis in increasing order, each
point warm-started from its solved neighbour (continuation: the previous point's coefficients
with the new T), falling back to the papers' guess when that start fails; one CasADi graph per
shape model and worker process serves every point. Points stream into a Parquet dataset, one
file per task written atomically (``part-NNNNNN.parquet``), so a kill loses only the tasks in
flight and ``resume`` skips the tasks already stored; the grid is deterministic, so a resumed
sweep equals an uninterrupted one.

Public API: :func:`load_sweep`, :func:`run`, :func:`load`, :func:`best`, :func:`plot`,
:func:`read_catalogue`, and :func:`solve_transfers` for a list of problems that is not a grid
(the agents' behaviour-cloning data).
"""

from .files import MAX_POINTS, SWEEP_IPOPT, SweepConfig, builtin_sweeps, load_sweep, parse_sweep, read_catalogue
from .grid import Column, columns, point_options, point_transfer, shape_model, solve_task, tasks
from .report import best, load, plot, refine_best, summary
from .runner import (
    ESTIMATE_POINTS,
    ESTIMATE_SAMPLES,
    LONG_SWEEP,
    POLL_S,
    TransferBatch,
    check_sweep_memory,
    default_out,
    estimate,
    estimate_text,
    run,
    schedule_compiles,
    solve_transfers,
)
from .store import LOCK, MANIFEST, MissingExtraError, Store, SweepStoreError, require_extra

__all__ = [
    "MAX_POINTS", "SWEEP_IPOPT", "SweepConfig", "builtin_sweeps", "load_sweep", "parse_sweep",
    "read_catalogue", "Column", "columns", "tasks", "point_options", "shape_model", "point_transfer",
    "solve_task", "MANIFEST", "LOCK", "SweepStoreError", "Store", "load", "best", "summary", "refine_best",
    "plot", "MissingExtraError", "require_extra", "default_out", "run", "ESTIMATE_POINTS", "ESTIMATE_SAMPLES",
    "check_sweep_memory", "estimate", "estimate_text", "LONG_SWEEP", "schedule_compiles", "POLL_S",
    "TransferBatch", "solve_transfers",
]
