"""End-to-end timing: what a user waits for. Whole-process medians of `shaping solve earth-mars
--json` and `shaping refine earth-mars --json`, and in-process medians of a first solve (graph
build included), a second solve of a new transfer on the same shape model (cached graph) and
the verification; writes the `end-to-end` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, median, update_section  # noqa: E402


def whole_process(args: list[str], repeats: int, env: dict | None = None) -> tuple[float, list[float], dict]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", **(env or {})}
    times, payload = [], {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "shaping.cli", *args], capture_output=True, text=True, env=env,
                              check=False)
        times.append(time.perf_counter() - t0)
        payload = json.loads(proc.stdout.strip().splitlines()[-1])
    return median(times), times, payload


def warm_cache(cache: Path, commands: list[list[str]], timeout_s: float = 3600.0) -> list[str]:
    """Run each command once with the compiled-graph cache on (it starts the background
    compiles), wait for them, and return their log lines (the compile times)."""
    for cmd in commands:
        subprocess.run([sys.executable, "-m", "shaping.cli", *cmd], capture_output=True, check=False,
                       env={**os.environ, "SHAPING_CACHE_DIR": str(cache), "SHAPING_GRAPH_CACHE": "on"})
    t0 = time.perf_counter()
    while any(cache.rglob("*.lock")) and time.perf_counter() - t0 < timeout_s:
        time.sleep(2.0)
    return [line.strip() for f in sorted(cache.rglob("*.log")) for line in f.read_text().splitlines()
            if line.startswith("compiled")]


def in_process(repeats: int, graph: str = "sx", env: dict | None = None) -> dict:
    """Fresh interpreter: import, first solve with the build, then second solves and verifications."""
    code = f"""
import json, time
from dataclasses import replace
t0 = time.perf_counter()
from shaping import ShapingProblem, SolverOptions, load_scenario, verify
t_import = time.perf_counter() - t0
sc = load_scenario("earth-mars")
cfg = sc.shape_config("bezier")
opts = SolverOptions(n_app=cfg.n_app, limit_nodes=cfg.limit_nodes, graph="{graph}")
t0 = time.perf_counter(); first = sc.problem("bezier", opts).solve(); t_first = time.perf_counter() - t0
second, verif, errs = [], [], None
for k in range({repeats}):
    tr = replace(sc.transfer, departure_jd=sc.transfer.departure_jd + 5.0 * (k + 1))
    t0 = time.perf_counter()
    r = ShapingProblem(tr, first.problem.shape, first.problem.options).solve()
    st = r.problem.graph.solver.stats()  # the last IPOPT run's own clocks
    evals = sum(st[k] for k in st if k.startswith("t_wall_nlp_"))
    second.append([time.perf_counter() - t0, r.setup_time, r.solve_time, r.nit, bool(r.success),
                   st["t_wall_nlp_hess_l"], evals - st["t_wall_nlp_hess_l"], r.solve_time - evals,
                   int(st["n_call_nlp_hess_l"]), int(r["n_solves"])])
    t0 = time.perf_counter(); v = verify(first); verif.append(time.perf_counter() - t0)
    errs = [v.position_error_km, v.velocity_error_m_s]
print(json.dumps({{"import": t_import, "first": t_first, "first_setup": first.setup_time,
                  "first_solve": first.solve_time, "first_nit": first.nit, "second": second, "verify": verif,
                  "errors": errs, "delta_v": first.delta_v}}))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={**os.environ, "OMP_NUM_THREADS": "1", "SHAPING_GRAPH_CACHE": "off", **(env or {})})
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    out = Path("out") / "end-to-end"
    cache = out / "graph-cache"
    shutil.rmtree(cache, ignore_errors=True)
    commands = [("`shaping solve earth-mars --json`", ["solve", "earth-mars", "--json", "--out", str(out)]),
                ("`shaping refine earth-mars --json`", ["refine", "earth-mars", "--json", "--out", str(out)])]
    rows = []

    def command_rows(suffix: str, env: dict) -> None:
        for label, cmd in commands:
            med, times, payload = whole_process(cmd, args.repeats, env)
            rows.append([label + suffix, f"{med:.2f}", " / ".join(f"{t:.2f}" for t in times),
                         f"{payload['delta_v_km_s']:.4f} km/s, {payload['iterations']} iterations"])
            print(" | ".join(rows[-1]), flush=True)

    command_rows(", graph built (cache off)", {"SHAPING_GRAPH_CACHE": "off"})
    compiled = warm_cache(cache, [cmd for _, cmd in commands])
    print("\n".join(compiled), flush=True)
    command_rows(", compiled graphs cached", {"SHAPING_CACHE_DIR": str(cache)})
    ip = in_process(args.repeats)
    sec = ip["second"]
    rows.append(["in-process: `import shaping`", f"{ip['import']:.2f}", "", ""])
    rows.append(["in-process: first Earth-Mars Bezier solve (graph build included)", f"{ip['first']:.3f}", "",
                 f"setup {ip['first_setup']:.3f} s, IPOPT {ip['first_solve']:.3f} s, {ip['first_nit']} iterations"])
    rows.append(["in-process: second solve, new transfer (departure +5k days), cached graph",
                 f"{median([s[0] for s in sec]):.3f}", " / ".join(f"{s[0]:.3f}" for s in sec),
                 f"setup {median([s[1] for s in sec]):.3f} s, IPOPT {median([s[2] for s in sec]):.3f} s, "
                 f"{int(median([s[3] for s in sec]))} iterations, {sum(s[4] for s in sec)}/{len(sec)} succeed"])
    rows.append(["in-process: second solve, inside IPOPT (CasADi's clocks of its last run)",
                 f"{median([s[2] for s in sec]):.3f}", "",
                 f"Hessian of the Lagrangian {median([s[5] for s in sec]):.3f} s "
                 f"({int(median([s[8] for s in sec]))} evaluations), other evaluations "
                 f"{median([s[6] for s in sec]):.3f} s, IPOPT's own work (linear algebra, barrier; "
                 "the call's wall time less the evaluations) "
                 f"{median([s[7] for s in sec]):.3f} s; {int(median([s[9] for s in sec]))} IPOPT run(s) per solve"])
    rows.append(["in-process: verification of the Earth-Mars shape", f"{median(ip['verify']):.3f}",
                 " / ".join(f"{t:.3f}" for t in ip["verify"]),
                 f"arrival error {ip['errors'][0]:.2e} km, {ip['errors'][1]:.2e} m/s"])
    cc = in_process(args.repeats, env={"SHAPING_CACHE_DIR": str(cache), "SHAPING_GRAPH_CACHE": "read"})
    sec = cc["second"]
    rows.append(["in-process, compiled graph cached: first solve (library load included)", f"{cc['first']:.3f}", "",
                 f"setup {cc['first_setup']:.3f} s, IPOPT {cc['first_solve']:.3f} s, {cc['first_nit']} iterations, "
                 f"{cc['delta_v'] / 1e3:.4f} km/s"])
    rows.append(["in-process, compiled graph cached: second solve, new transfer",
                 f"{median([s[0] for s in sec]):.3f}", " / ".join(f"{s[0]:.3f}" for s in sec),
                 f"setup {median([s[1] for s in sec]):.3f} s, IPOPT {median([s[2] for s in sec]):.3f} s, "
                 f"{int(median([s[3] for s in sec]))} iterations, {sum(s[4] for s in sec)}/{len(sec)} succeed"])
    mx = in_process(args.repeats, graph="mx")
    sec = mx["second"]
    rows.append(["in-process, `SolverOptions(graph=\"mx\")`: first solve (graph build included)", f"{mx['first']:.3f}",
                 "", f"setup {mx['first_setup']:.3f} s, IPOPT {mx['first_solve']:.3f} s, {mx['first_nit']} iterations, "
                 f"{mx['delta_v'] / 1e3:.4f} km/s"])
    rows.append(["in-process, `graph=\"mx\"`: second solve, new transfer, cached graph",
                 f"{median([s[0] for s in sec]):.3f}", " / ".join(f"{s[0]:.3f}" for s in sec),
                 f"setup {median([s[1] for s in sec]):.3f} s, IPOPT {median([s[2] for s in sec]):.3f} s, "
                 f"{int(median([s[3] for s in sec]))} iterations, {sum(s[4] for s in sec)}/{len(sec)} succeed"])
    for r in rows[-9:]:
        print(" | ".join(r), flush=True)
    body = ("## End to end: what a user waits for\n\n"
            f"`python benchmarks/end_to_end.py` (median of {args.repeats}, one core, `OMP_NUM_THREADS=1`). Whole "
            "process: interpreter start, imports, scenario, graph build, solve, verification, JSON (no plots: "
            "JSON mode writes them only with `--plots`). In-process rows run in one fresh interpreter. A pykep "
            "column is not included here (its point-to-point problems fix the arrival state, while Earth-Mars "
            "is time free against Mars's ephemeris; the literature section compares pykep on fixed-point "
            "problems). The MX rows build the same NLP as CasADi matrix operations (the graph the sweeps use; "
            "not the default: docs/conventions.md, \"The shaping NLP\"). "
            "Compiled graphs (`shaping.solvers.graph_cache`): "
            "the rows \"graph built\" set `SHAPING_GRAPH_CACHE=off`; the script then runs each command once with the "
            "cache on in a fresh folder, waits for the background compiles ("
            + "; ".join(c.replace("compiled ", "").replace(str(cache) + "/", "") for c in compiled)
            + ") and times the commands again, loading them.\n\n"
            + markdown_table(["what", "median [s]", "runs [s]", "result"], rows))
    if not args.no_write:
        print(f"wrote {update_section('end-to-end', body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
