"""How the GPM's verification errors fall as the mesh grows (min-dV, from the Bezier shape).

    python benchmarks/refine_convergence.py                      # Earth-Mars
    python benchmarks/refine_convergence.py earth-dionysus --n-rev 5 --meshes 8x15,12x10,16x10,24x10,32x10

Each run rewrites its own section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

from shaping import load_scenario  # noqa: E402

MESHES = [(4, 10), (8, 10), (16, 10), (32, 10), (8, 20)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="earth-mars")
    ap.add_argument("--n-rev", type=int, help="revolutions of the shape (default: the scenario's)")
    ap.add_argument("--meshes", help="comma-separated SEGMENTSxNODES (default: 4x10,8x10,16x10,32x10,8x20)")
    args = ap.parse_args(argv)
    meshes = MESHES if not args.meshes else [tuple(int(v) for v in m.split("x")) for m in args.meshes.split(",")]
    sc = load_scenario(args.scenario)
    if args.n_rev is not None:
        sc = sc.with_transfer(n_rev=args.n_rev)
    shaped = sc.problem("bezier").solve()
    rows = []
    for segments, nodes in meshes:
        gpm = sc.gpm_problem(segments=segments, nodes=nodes)
        r = gpm.solve(gpm.guess_from_shaping(shaped))
        v = r.get("verification")  # computed for every converged transcription, also under-resolved ones
        rows.append([f"{segments} x {nodes}", str(segments * nodes), f"{r.delta_v / 1e3:.4f}", f"{r.tof_days:.2f}",
                     str(r.nit), f"{r.solve_time:.2f}", "n/a" if v is None else f"{v.position_error_km:.2e}",
                     "n/a" if v is None else f"{v.velocity_error_m_s:.2e}", "yes" if r.success else "no"])
        print(rows[-1], flush=True)
    tag = "" if args.n_rev is None else f", N_rev {args.n_rev}"
    cmd = " ".join(["python benchmarks/refine_convergence.py", *(argv if argv is not None else sys.argv[1:])])
    body = (f"## GPM mesh convergence ({sc.name}{tag}, min-dV, from the Bezier shape)\n\n"
            f"`{cmd}`: arrival errors of the forward integration of the "
            "Lagrange-interpolated control (DOP853) against the target; `success` needs IPOPT's convergence and "
            "an error below 1.5e5 km (status 6, under-resolved, otherwise). The integration restarts at each "
            "segment edge (the control jumps there). The control is bang-bang and its polynomial interpolant "
            "rings at the switches, so the errors fall with the number of segments but not spectrally with the "
            "points per segment: a switch that falls badly inside a segment costs accuracy. The objective is "
            "flat in T, so the TOF moves with the mesh.\n\n"
            + markdown_table(["segments x LG nodes", "total nodes", "dV [km/s]", "TOF [d]", "iter", "time [s]",
                              "position error [km]", "velocity error [m/s]", "success"], rows))
    update_section(f"refine-convergence-{sc.name}" + ("" if args.n_rev is None else f"-nrev{args.n_rev}"), body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
