"""CI: ``shaping solve NAME --json`` for every built-in that ``shaping list --json`` expects to
finish within ``--max-time`` seconds, as a user runs it (the installed command, an empty
folder), two at a time. Each must exit 0 with ``success`` true and a forward flight that
meets the target within 10 km (heliocentric) or 1 km (geocentric; an Earth-Moon case: one
continuous flight from the initial orbit to the lunar orbit's radius, eccentricity below
0.005). Prints one row per scenario; exits 1 when any fails."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

#: Largest arrival miss of the forward flight (km), by centre.
TOL_KM = {"heliocentric": 10.0, "geocentric": 1.0}


def run(name: str, timeout: float) -> dict:
    with tempfile.TemporaryDirectory() as cwd:
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(["shaping", "solve", name, "--json"], cwd=cwd, capture_output=True, text=True,
                                  timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"name": name, "ok": False, "why": f"no answer within {timeout:.0f} s", "time": timeout}
        dt = time.perf_counter() - t0
    row = {"name": name, "time": dt, "rc": proc.returncode}
    try:
        p = json.loads(proc.stdout)
    except json.JSONDecodeError:
        return {**row, "ok": False, "why": f"rc {proc.returncode}, no JSON: {proc.stderr.strip()[-300:]}"}
    if "phases" in p:  # the Earth-Moon CR3BP cases: the phases made one continuous flight per problem
        row["ok"], texts = proc.returncode == 0 and bool(p["success"]), []
        for problem in ("free-steering", "dissertation"):
            flight = (p.get("continuous") or {}).get(problem) or {}
            a = flight.get("arrival") or {}
            err = a.get("radius_error_km")
            texts.append(f"{problem}: not flown as one trajectory" if err is None else
                         f"{problem}: one flight of {flight['tof_days']:.3f} d, lunar orbit radius off by "
                         f"{err:.3g} km, e {a['eccentricity']:.2g}")
            row["ok"] = row["ok"] and (flight.get("success") is True and abs(err) < TOL_KM["geocentric"]
                                       and a["eccentricity"] < 0.005)
        row["verify"] = "; ".join(texts) + " (< 1 km, 0.005)"
        row["why"] = "" if row["ok"] else p.get("message", "")
        return row
    centre = "geocentric" if p.get("central_body_radius_km") or (p.get("guess") or {}).get(
        "central_body_radius_km") else "heliocentric"
    err = (p.get("verify") or {}).get("position_error_km")
    tol = TOL_KM[centre]
    row["verify"] = f"{err:.3g} km ({centre}, < {tol:g})" if err is not None else "not flown"
    row["ok"] = proc.returncode == 0 and bool(p.get("success")) and err is not None and err < tol
    row["why"] = "" if row["ok"] else p.get("message", "")[:300]
    if p.get("solved_by"):
        row["verify"] += f"; {p['solved_by']}"
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-time", type=float, default=60.0, help="skip scenarios listed as slower (s)")
    ap.add_argument("--timeout", type=float, default=240.0, help="per scenario (s)")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    listed = json.loads(subprocess.run(["shaping", "list", "--json"], capture_output=True, text=True,
                                       check=True).stdout)
    names = [r["name"] for r in listed if r["expected_time_s"] is None or r["expected_time_s"] <= args.max_time]
    skipped = [r["name"] for r in listed if r["name"] not in names]
    # the longest first (an Earth-Moon case takes minutes; the rest share the other worker meanwhile)
    expected = {r["name"]: r["expected_time_s"] or 0.0 for r in listed}
    order = sorted(names, key=lambda n: -expected[n])
    with ThreadPoolExecutor(args.jobs) as pool:
        done = dict(zip(order, pool.map(lambda n: run(n, args.timeout), order), strict=True))
    rows = [done[n] for n in names]
    for r in rows:
        print(f"{'ok  ' if r['ok'] else 'FAIL'} {r['name']:<24} {r['time']:7.1f} s  {r.get('verify', '')}"
              + (f"  <- {r['why']}" if not r["ok"] else ""), flush=True)
    if skipped:
        print(f"skipped (listed as slower than {args.max_time:g} s): {', '.join(skipped)}")
    failed = [r["name"] for r in rows if not r["ok"]]
    print(f"built-ins: {len(rows) - len(failed)} solved and verified, {len(failed)} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
