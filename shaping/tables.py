"""The text tables the ``shaping`` command prints: a shaping result, a refinement beside its
shape, and an Earth-Moon transfer with its continuous flight (from the JSON payloads)."""

from __future__ import annotations

import math


def excess_text(p: dict) -> str | None:
    """The ends' v-infinity of a payload (``vinf_departure`` / ``vinf_arrival``), or None."""
    parts = []
    for end in ("departure", "arrival"):
        v = p.get(f"vinf_{end}")
        if v:
            on = ", on it" if v["at_bound"] else ""
            bound = "" if v["bound_km_s"] is None else f" (bound {v['bound_km_s']:.4g}{on})"
            parts.append(f"{end} {v['speed_km_s']:.4f} km/s{bound}")
    if not parts:
        return None
    return ", ".join(parts) + (f"; C3 {p['c3_km2_s2']:.4f} km^2/s^2" if "c3_km2_s2" in p else "")


def power_text(pv: dict) -> str | None:
    """A power-limited flight's check (``verify.power``), or None."""
    pw = pv.get("power")
    if not pw:
        return None
    own = f" against {pw['propellant_kg']:.3f} kg collocated ({100 * pw['propellant_rel_error']:.3f} %)" \
        if "propellant_kg" in pw else ""
    return (f"flown with the rocket equation: {pw['propellant_flown_kg']:.3f} kg of propellant{own}; thrust at most "
            f"{pw['thrust_law_ratio_max']:.5f} x what the array gives")


def shaping_table(p: dict) -> str:
    def fmt(v, spec):
        return "n/a" if v is None else format(v, spec)

    rows = [
        ("scenario", p["scenario"]),
        ("method", f"{p['method']} (orders {'/'.join(map(str, p['orders']))}, {p['nodes']} nodes)"),
        ("success", f"{p['success']}  ({p['message']})"),
        ("delta-V", f"{fmt(p['delta_v_km_s'], '.4f')} km/s"),
        ("time of flight", f"{fmt(p['tof_days'], '.2f')} days" + (
            f" ({p['tof_days'] * 86400.0:,.0f} s)" if p['tof_days'] is not None and math.isfinite(p['tof_days'])
            and p['tof_days'] < 10 else "")),
        ("N_rev", str(p["n_rev"])),
        ("departure", f"{p['departure_date']} (JD {p['departure_jd']:.2f})"),
        ("a_max", "unconstrained" if p["accel_limit_m_s2"] is None else f"{p['accel_limit_m_s2']:.3e} m/s^2"),
        ("max |a|/a_max", f"{fmt(p['max_accel_ratio'], '.6f')} at nodes, "
                          f"{fmt(p['max_accel_ratio_dense'], '.6f')} dense"),
        ("iterations", str(p["iterations"])),
        ("solve time", f"{p['solve_time_s']:.3f} s (setup {p['setup_time_s']:.3f} s)"),
        ("verification", f"{fmt(p['verify']['position_error_km'], '.3e')} km, "
                         f"{fmt(p['verify']['velocity_error_m_s'], '.3e')} m/s at arrival"),
    ]
    if excess_text(p):
        rows.append(("v-infinity", excess_text(p)))
    if power_text(p.get("verify") or {}):
        rows.append(("thrust law", power_text(p["verify"])))
    off = (p.get("verify") or {}).get("approx_vs_de421")
    if off:
        rows.append(("approx vs DE421", ", ".join(f"{k.replace('_km', '')} {v:,.0f} km" for k, v in off.items())
                     + " (the approximate elements' own error)"))
    ends = (p.get("verify") or {}).get("de421_endpoints")
    if ends:
        rows.append(("ends vs DE421", ", ".join(f"{k} {ends[k + '_km']:.3f} km" for k in ("departure", "arrival")
                                                 if k + "_km" in ends)))
    if p.get("n_rev_candidates"):
        rows.append(("classes tried", ", ".join(f"{c['n_rev']}: " + (f"{c['delta_v_km_s']:.4f} km/s" if c["success"]
                                                                    else "failed") for c in p["n_rev_candidates"])))
    if p.get("on_off"):
        o = p["on_off"]
        ve = o["verify"] or {}
        rows.append(("on/off", f"{o['success']}  ({o['message']})"))
        rows.append(("on/off delta-V", f"{fmt(o['delta_v_km_s'], '.4f')} km/s in {len(o['intervals'])} intervals, "
                                       f"{o['iterations']} iterations, {o['solve_time_s']:.2f} s"))
        rows.append(("on/off intervals", " ".join({1: "+", 0: "0", -1: "-"}[i["value"]] for i in o["intervals"])))
        rows.append(("on/off arrival", f"{fmt(ve.get('position_error_km'), '.3e')} km, "
                                       f"{fmt(ve.get('velocity_error_m_s'), '.3e')} m/s (integrated)"))
    if "reference" in p:
        ref = p["reference"]
        vals = ", ".join(f"{k} {v}" for k, v in ref.items() if k != "source")
        rows.append(("paper", f"{vals} ({ref.get('source', '')})"))
    if p.get("radius_min_km") is not None and p.get("central_body_radius_km"):
        rows.append(("lowest altitude", f"{p['radius_min_km'] - p['central_body_radius_km']:.1f} km"))
    if p.get("theta_f_rad") is not None:
        rows.append(("final angle", f"{p['theta_f_rad']:.4f} rad ({math.degrees(p['theta_f_rad']) % 360.0:.2f} deg "
                                    "past whole turns; free)"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def earth_moon_table(p: dict) -> str:
    ref = p.get("reference") or {}
    lines = [f"{p['scenario']}: {'feasible' if p['success'] else 'NOT feasible'} ({p['message']})",
             f"{'phase':<13}{'N_rev':>6}{'TOF [d]':>10}{'peak/limit':>12}{'dense':>8}{'dV [km/s]':>11}"
             f"{'end error [km]':>16}"]
    for name, ph in p["phases"].items():
        err = ph["end_error_km"]
        lines.append(f"{name:<13}{ph['n_rev']:>6}{ph['tof_days']:>10.4f}{(ph['max_accel_ratio'] or math.nan):>12.4f}"
                     f"{(ph['max_accel_ratio_dense'] or math.nan):>8.4f}{ph['delta_v_km_s']:>11.4f}"
                     f"{(math.nan if err is None else err):>16.4g}")
    total_dv = sum(ph["delta_v_km_s"] for ph in p["phases"].values())
    lines.append(f"{'total':<13}{'':>6}{p['tof_days']:>10.4f}{'':>12}{'':>8}{total_dv:>11.4f}")
    if ref:
        lines.append(f"dissertation ({ref.get('source', '')}): N_rev {ref.get('n_rev_e')}/{ref.get('n_rev_c')}, "
                     f"T_e {ref.get('T_e_days')} d, T_m {ref.get('T_m_days')} d, T_c {ref.get('T_c_days')} d, "
                     f"total {ref.get('tof_days')} d")
    lines.append(f"outer level: {p['evaluations']} points in {p['time_s']:.1f} s; theta_f,e "
                 f"{p['theta_fe_deg']:.0f} deg, theta_f,c {p['theta_fc_deg']:.0f} deg")
    for name, f in (p.get("continuous") or {}).items():
        a = f.get("arrival") or {}
        lines.append(f"one continuous flight, {name} ({f['steering']} thrust): "
                     f"{'flies' if f['success'] else 'does NOT fly'}, {f['tof_days']:.4f} d (table "
                     f"{f.get('reference_tof_days')} d); arrival radius off by "
                     f"{a.get('radius_error_km', math.nan):.3g} km, e {a.get('eccentricity', math.nan):.2g}, "
                     "lowest altitude "
                     f"{a.get('periapsis_alt_km', math.nan):.1f} km; peak {f['peak_accel_ratio']:.6f} x the limit")
    return "\n".join(lines)


def refine_table(p: dict) -> str:
    def fmt(v, spec):
        return "n/a" if v is None else format(v, spec)

    g = p.get("guess")
    rows = [("", "shaped" if g else "", "refined (GPM)")]
    rows.append(("method / problem", g["method"] if g else "naive guess", p["problem"]))
    rows.append(("success", str(g["success"]) if g else "", f"{p['success']} ({p['message']})"))
    rows.append(("delta-V [km/s]", fmt(g and g["delta_v_km_s"], ".4f"), fmt(p["delta_v_km_s"], ".4f")))
    rows.append(("TOF [days]", fmt(g and g["tof_days"], ".2f"), fmt(p["tof_days"], ".2f")))
    # the revolutions flown: a refinement with the TOF free may fly another class than its start's
    rows.append(("N_rev (flown)", fmt(g and g.get("n_rev"), "d"), fmt(p.get("n_rev"), "d")))
    rows.append(("final mass [kg]", "", fmt(p["final_mass_kg"], ".2f")))
    rows.append(("iterations", str(g["iterations"]) if g else "", str(p["iterations"])))
    rows.append(("solve time [s]", fmt(g and g["solve_time_s"], ".3f"), fmt(p["solve_time_s"], ".3f")))
    pv = p["verify"]
    rows.append(("verification", fmt(g and g["verify"]["position_error_km"], ".2e") + " km" if g else "",
                 f"{fmt(pv['position_error_km'], '.2e')} km, {fmt(pv['velocity_error_m_s'], '.2e')} m/s"))
    ends = pv.get("de421_endpoints")
    if ends:
        rows.append(("ends vs DE421", "", ", ".join(f"{k} {ends[k + '_km']:.3f} km" for k in ("departure", "arrival")
                                                     if k + "_km" in ends)))
    if excess_text(p):
        rows.append(("v-infinity", excess_text(g) if g and excess_text(g) else "", excess_text(p)))
    if power_text(pv):
        rows.append(("thrust law", "", power_text(pv)))
    rows.append(("route", "", p.get("route", "")))
    rows.append(("mesh", "", f"{p['segments']} segments x {p['nodes']} LG points"))
    if p.get("refine_candidates"):  # each class on the mesh it was judged on (the best is then adapted)
        rows.append(("classes refined (start)", "", ", ".join(
            f"{c['n_rev']}: {fmt(c['delta_v_km_s'], '.4f')} km/s" for c in p["refine_candidates"])))
    if "reference" in p:
        ref = p["reference"]
        rows.append(("paper", "", ", ".join(f"{k} {v}" for k, v in ref.items())))
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    return "\n".join(f"{a:<{w0}}  {b:<{w1}}  {c}" for a, b, c in rows)
