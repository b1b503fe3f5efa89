"""The batch's interior-point iterations compiled whole: :func:`solve_arrays` is
:func:`shaping.solvers.batch_nlp._solve_arrays` (the same method, settings and statuses) as one
XLA program per shape model, model of motion and kind of time, built by JAX (``pip install
"lowthrust-shaping[batch]"``).

Where the numpy iterations pay Python's and numpy's per-call cost some 860 times an iteration,
here one call runs every iteration of a problem (``lax.while_loop``), its line search and its
inertia correction inside compiled code. The equations are the model's own: the node values
come from ``dynamics.control`` and the boundary conditions from
:func:`shaping.shapes.boundary.arrival_cylindrical` evaluated on :func:`jax_ops` (a math
backend of :mod:`shaping.core.backend` on JAX arrays, symbolic so the Kepler solve takes the
NLP's fixed Newton steps), and their exact first and second derivatives are JAX's (forward
over forward), chained with the shape's blocks as the numpy path chains them. One problem's
iterations are a function of its arrays; a batch maps it (``jax.vmap``), the same code on an
accelerator. The numpy path stays the reference: a problem takes the same steps on either (up
to rounding: the step here is solved by the Cholesky factor the inertia test computed).
"""

from __future__ import annotations

import functools

import numpy as np

from ..core.backend import Ops
from ..shapes.boundary import arrival_cylindrical, conditions
from ..shapes.shape import ShapedStates
from . import batch_settings as settings


def available() -> bool:
    """Whether JAX is installed (the ``batch`` extra)."""
    try:
        import jax  # noqa: F401
    except ImportError:
        return False
    return True


@functools.lru_cache(maxsize=1)
def _jax():
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    return jax, jnp


@functools.lru_cache(maxsize=1)
def jax_ops() -> Ops:
    """:class:`shaping.core.backend.Ops` on JAX's arrays (traced, so ``symbolic``: the Kepler
    solve takes a fixed number of Newton steps, as in the CasADi graph)."""
    _, jnp = _jax()
    return Ops("jax", jnp.sin, jnp.cos, jnp.sqrt, jnp.arctan2, jnp.floor, jnp.sign, True, jnp.fmin, jnp.fmax,
               jnp.where)


def _max_step(jnp, v, dv, tau):
    """The largest step in (0, 1] keeping ``v + alpha dv >= (1 - tau) v`` (fraction to the boundary)."""
    neg = dv < 0
    r = jnp.where(neg, -tau * v / jnp.where(neg, dv, -1.0), jnp.inf)
    return jnp.minimum(1.0, jnp.min(r))


@functools.lru_cache(maxsize=16)
def _program(maps, shape, dynamics, free: bool, kind: str | None):
    """The compiled solve of one problem (and its batched map) for a shape model (``maps``: its
    maps at the nodes, :class:`shaping.solvers.batch_nlp._Maps`), a model of motion and a kind
    of time (fixed, or free with the arrival ``kind``)."""
    jax, jnp = _jax()
    lax = jax.lax
    ops = jax_ops()
    m, n, nu = maps.m, maps.n, maps.nu
    nc = len(maps.G)
    nz = n + int(free)
    coords = tuple(shape.coordinates)
    Hflat = jnp.asarray(maps.Hflat)
    G = jnp.asarray(np.stack(maps.G))  # (nc, m, 3, 4): each coordinate's offsets per condition
    n_q = 12 if kind == "orbit" else 6

    def conditions_at(P, T):
        """The boundary conditions (nc, 4) at T: the boundary model's own functions."""
        arrival = arrival_cylindrical(kind, P[6:6 + n_q], P[6 + n_q], T, ops)
        rows = conditions(dynamics, [P[k] for k in range(6)], arrival, T)
        return jnp.stack([jnp.stack([jnp.asarray(v, dtype=float) + 0.0 * T for v in row]) for row in rows])

    def offsets_of(C):
        """The shaped states' offsets (..., m, nu) of conditions ``C`` (..., nc, 4)."""
        U = jnp.einsum("qkdj,...qj->...kqd", G, C)
        return U.reshape(*C.shape[:-2], m, nu)

    def offsets(P, T):
        return offsets_of(conditions_at(P, T))

    def node_values(Z, d):
        """psi (m,) (|a|^2 / a_ref^2 at the nodes), the radius (m,) and T at scaled ``Z``."""
        Zp = Z * d["scale"]
        if free:
            X, T = Zp[:n], Zp[n]
            U0 = offsets(d["P"], T)
        else:
            X, T, U0 = Zp, d["T"], d["U0"]
        u = U0 + (Hflat @ X).reshape(m, nu)
        st = ShapedStates(coords, [u[:, i] for i in range(nu)])
        a = dynamics.control(st, T, ops)
        psi = sum(c * c for c in a) * d["inv_a2"]
        return psi, st.r, T

    nv = nu + int(free)  # the node function's variables: the shaped states (and T)
    cols = [int(c) for c in np.cumsum([0, *shape.sizes])]
    blocks = [jnp.asarray(np.transpose(maps.H[:, 3 * q:3 * q + 3, cols[q]:cols[q + 1]], (2, 1, 0)))
              for q in range(nc)]  # coordinate q's rows of H: (n_q, 3, m)

    def psi_rows(rows):
        """|a|^2 at every node from ``rows``: the shaped states' rows (m,) and T's, the model's
        ``control`` on whole rows (so a derivative along one row is every node's own)."""
        a = dynamics.control(ShapedStates(coords, rows[:nu]), rows[nu], ops)
        return sum(c * c for c in a)

    def node_derivatives(V):
        """Every node's gradient (nv, m) and Hessian (nv, nv, m) of |a|^2 in its ``nv``
        variables (``V`` (nu + 1, m): the states and T): forward over forward, one pair of
        rows at a time with the other rows constant (the Hessian's upper half)."""
        rows = [V[i] for i in range(nu + 1)]
        ones = jnp.ones(m)

        def put(rs, i, x):
            rs = list(rs)
            rs[i] = x
            return rs

        def along(rs, i):
            return jax.jvp(lambda x: psi_rows(put(rs, i, x)), (rs[i],), (ones,))[1]

        g, H = [None] * nv, [[None] * nv for _ in range(nv)]
        for i in range(nv):
            for j in range(i, nv):
                g[i], H[i][j] = jax.jvp(lambda y, i=i, j=j: along(put(rows, j, y), i), (rows[j],), (ones,))
                H[j][i] = H[i][j]
        return jnp.stack(g), jnp.stack([jnp.stack(r) for r in H])

    def derivatives(Z, w, d):
        """psi (m,) and T at scaled ``Z`` (as :func:`node_values`), psi's Jacobian (m, nz) in the
        scaled variables and the Hessian of ``w . psi``: each
        node's derivatives in (its states, T), chained with the shape's maps coordinate by
        coordinate (a coordinate's states depend on its own coefficients only) and (a free T)
        with the offsets' first two T-derivatives."""
        Zp = Z * d["scale"]
        sc = d["scale"]
        if free:
            X, T = Zp[:n], Zp[n]
            f = functools.partial(conditions_at, d["P"])
            one = jnp.ones(())

            def first(t):
                c0, c1 = jax.jvp(f, (t,), (one,))
                return c1, c0

            C1, C2, C0 = jax.jvp(first, (T,), (one,), has_aux=True)
            U0, U1, U2 = offsets_of(jnp.stack([C0, C1, C2]))
        else:
            X, T, U0 = Zp, d["T"], d["U0"]
        u = U0 + (Hflat @ X).reshape(m, nu)
        V = jnp.concatenate([u.T, jnp.full((1, m), T)], axis=0)
        g, H = node_derivatives(V)
        psi = psi_rows([V[i] for i in range(nu + 1)]) * d["inv_a2"]
        g, M = g * d["inv_a2"], H * (d["inv_a2"] * w)
        Bq = [blocks[q] * sc[cols[q]:cols[q + 1]][:, None, None] for q in range(nc)]  # (n_q, 3, m), scaled
        Jq = [jnp.sum(g[3 * q:3 * q + 3][None] * Bq[q], axis=1).T for q in range(nc)]
        Wb = [[None] * nc for _ in range(nc)]
        for p in range(nc):
            for q in range(p, nc):
                Mpq = M[3 * p:3 * p + 3, 3 * q:3 * q + 3]  # (3, 3, m)
                T1 = sum(Mpq[None, :, b, :] * Bq[q][:, b, None, :] for b in range(3))  # (n_q, 3, m)
                Wb[p][q] = Bq[p].reshape(-1, 3 * m) @ T1.reshape(-1, 3 * m).T
                Wb[q][p] = Wb[p][q].T
        W = jnp.block(Wb)
        if not free:
            return psi, T, jnp.concatenate(Jq, axis=1), W
        sT = sc[n]
        AT = jnp.concatenate([U1.T, jnp.ones((1, m))], axis=0) * sT  # d (states, T) / d Z_T: (nu + 1, m)
        JT = jnp.sum(g * AT, axis=0)
        y = jnp.einsum("abk,bk->ak", M, AT)  # (nu + 1, m)
        WXT = jnp.concatenate([Bq[q].reshape(-1, 3 * m) @ y[3 * q:3 * q + 3].reshape(-1) for q in range(nc)])
        WTT = jnp.sum(AT * y) + jnp.sum(w * jnp.sum(g[:nu] * U2.T, axis=0)) * sT * sT  # with the offsets' curvature
        J = jnp.concatenate([*Jq, JT[:, None]], axis=1)
        W = jnp.block([[W, WXT[:, None]], [WXT[None, :], WTT[None, None]]])
        return psi, T, J, W

    def barrier(cs, mu, t, s):
        return jnp.sum(cs * s) - mu * (jnp.sum(jnp.log(t)) + jnp.sum(jnp.log(s)) + jnp.sum(jnp.log(1.0 - s)))

    def primal_step(t, sg, tau, dt, ds, dX, d, Z):
        out = jnp.minimum(jnp.minimum(_max_step(jnp, t, dt, tau), _max_step(jnp, sg, ds, tau)),
                          _max_step(jnp, 1.0 - sg, -ds, tau))
        if free:
            dlo, dhi = Z[-1] - d["lo"], d["hi"] - Z[-1]
            out = jnp.minimum(out, jnp.minimum(_max_step(jnp, dlo[None], dX[-1:], tau),
                                               _max_step(jnp, dhi[None], -dX[-1:], tau)))
        return out

    def solve_step(system, J, sg, rhs_s, rho_c, r_n):
        L, P, dsr, q, e = system
        w_ = (q / P) * (dsr * rho_c + 2.0 * sg * rhs_s)
        rhs = -r_n + w_ @ J
        if free:
            rhs = rhs.at[-1].add(-jnp.sum(e * (rhs_s - 2.0 * sg * q * rho_c) / P))
        dX = jax.scipy.linalg.cho_solve((L, True), rhs)
        JdX = J @ dX
        num = rhs_s + 2.0 * sg * q * (JdX - rho_c)
        if free:
            num = num - e * dX[-1]
        ds = num / P
        dl = q * (JdX - 2.0 * sg * ds - rho_c)
        return dX, dl, ds

    def newton(W, J, d_s, sg, la, ta, delta_last, e):
        """The condensed system (its Cholesky factor), regularised by IPOPT's inertia
        correction until it is positive definite (at most 20 tries: else no step)."""
        q = la / ta

        def build(delta):
            dsr = d_s + delta
            P = dsr + 4.0 * sg ** 2 * q
            K = (J.T * (q * dsr / P)) @ J + W + delta * jnp.eye(nz)
            if free:
                v = 2.0 * ((sg * q * e / P) @ J)
                K = K.at[:, -1].add(v).at[-1, :].add(v).at[-1, -1].add(-jnp.sum(e * e / P))
            L = jnp.linalg.cholesky(K)
            good = (jnp.min(P) > 0) & jnp.all(jnp.isfinite(L))
            return L, P, dsr, good

        def cond(c):
            return (~c[5]) & (c[0] < 20)

        def body(c):
            k, delta, *_ = c
            delta = jnp.maximum(jnp.maximum(1e-4, delta_last / 3.0), 8.0 * delta)
            L, P, dsr, good = build(delta)
            return k + 1, delta, L, P, dsr, good

        L0, P0, dsr0, g0 = build(0.0)
        init = (jnp.asarray(1), jnp.asarray(0.0), L0, P0, dsr0, g0)
        _, delta, L, P, dsr, good = lax.while_loop(cond, body, init)
        return (L, P, dsr, q, e), delta, ~good

    def judge(d, it, step, dX, ds, dt, alpha_0):
        st, tt, Zt = it["sg"] + step * ds, it["ta"] + step * dt, it["Za"] + step * dX
        pt, rt, Tt = node_values(Zt, d)
        okt = jnp.all(rt > 0) & jnp.all(jnp.isfinite(pt))
        resid = pt - st * st + tt
        tht = jnp.sum(jnp.abs(resid))
        pht = barrier(Tt * d["cw"], it["mu"], tt, st)
        if free:
            pht = pht - it["mu"] * (jnp.log(Zt[-1] - d["lo"]) + jnp.log(d["hi"] - Zt[-1]))
        th0, ph0, dphi, f_th, f_ph = it["th0"], it["ph0"], it["dphi"], it["f_th"], it["f_ph"]
        fin = okt & jnp.isfinite(pht) & jnp.isfinite(tht) & (tht <= it["th_max"])
        in_filter = jnp.any((tht >= (1 - settings.GAMMA_TH) * f_th) & (pht >= f_ph - settings.GAMMA_PH * f_th))
        switch = (dphi < 0) & (alpha_0 * jnp.maximum(-dphi, 0.0) ** settings.S_PHI > th0 ** settings.S_THETA) & (
            th0 <= it["th_min"])
        armijo = pht <= ph0 + settings.ARMIJO * alpha_0 * dphi + 1e-14 * jnp.abs(ph0)
        decrease = (tht <= (1 - settings.GAMMA_TH) * th0) | (pht <= ph0 - settings.GAMMA_PH * th0)
        ok_f = fin & ~in_filter & switch & armijo
        return resid, tht, ok_f, ok_f | (fin & ~in_filter & ~switch & decrease)

    def iteration(s, d):
        """One iteration of one problem (:func:`batch_nlp._solve_arrays`' loop body)."""
        tol, max_iter = d["tol"], d["max_iter"]
        Z, sg, ta, la, zl, zu = s["Z"], s["sig"], s["t"], s["lam"], s["zl"], s["zu"]
        mu = s["mu"]
        psi, T, J, W_L = derivatives(Z, la, d)
        cw = d["cw"]
        ca_ = T * cw
        r_x = la @ J
        comps = jnp.maximum(jnp.maximum(jnp.max(jnp.abs(la * ta)), jnp.max(jnp.abs(zl * sg))),
                            jnp.max(jnp.abs(zu * (1 - sg))))
        mult = jnp.sum(jnp.abs(la)) + jnp.sum(zl) + jnp.sum(zu)
        if free:
            zTl, zTu = s["zTl"], s["zTu"]
            sT = d["scale"][-1]
            gfT = sT * jnp.sum(cw * sg)
            r_x = r_x.at[-1].add(gfT)
            dlo, dhi = Z[-1] - d["lo"], d["hi"] - Z[-1]
            r_xd = r_x.at[-1].add(zTu - zTl)
            comps = jnp.maximum(comps, jnp.maximum(jnp.abs(zTl * dlo), jnp.abs(zTu * dhi)))
            mult = mult + zTl + zTu
        else:
            r_xd = r_x
        c = psi - sg * sg
        r_s = ca_ - 2.0 * la * sg - zl + zu
        r_c = c + ta
        s_d = jnp.maximum(settings.S_MAX, mult / (3 * m + 2 * int(free))) / settings.S_MAX
        dual = jnp.maximum(jnp.max(jnp.abs(r_xd)), jnp.max(jnp.abs(r_s))) / s_d
        prim = jnp.max(jnp.abs(r_c))
        err0 = jnp.maximum(jnp.maximum(dual, prim), comps / s_d)
        done = err0 <= tol
        near = err0 <= settings.ACCEPTABLE_TOL
        acc_count = jnp.where(near, s["acc_count"] + 1, 0)
        enough = ~done & (acc_count >= settings.ACCEPTABLE_ITER)
        status = jnp.where(enough, 1, jnp.where(done, 0, s["status"]))
        done = done | enough
        status = jnp.where(~done & (s["it"] >= max_iter), 3, status)
        s = {**s, "acc_count": acc_count, "last_err": err0, "status": status}

        def advance(s):
            mua = mu
            fm = s["free_mode"]
            free_mode = fm
            err_hist = s["err_hist"]
            adaptive = free and settings.MU_ADAPTIVE
            if adaptive:
                avg = (jnp.sum(la * ta) + jnp.sum(zl * sg) + jnp.sum(zu * (1.0 - sg)) + zTl * dlo + zTu * dhi) / (
                    3 * m + 2)
                stalled = fm & jnp.all(jnp.isfinite(err_hist)) & (err0 > settings.KKT_RED * jnp.max(err_hist))
                mua = jnp.where(stalled, jnp.maximum(tol / 10, settings.MONOTONE_FACTOR * avg), mua)
                free_mode = fm & ~stalled
                fm = free_mode
                err_hist = jnp.where(fm, jnp.concatenate([err_hist[1:], err0[None]]), jnp.inf)
                low = jnp.min(jnp.stack([jnp.min(la * ta), jnp.min(zl * sg), jnp.min(zu * (1 - sg)), zTl * dlo,
                                         zTu * dhi]))
                xi = low / avg
                loqo = 0.1 * jnp.minimum(0.05 * (1 - xi) / xi, 2.0) ** 3 * avg
                mua = jnp.where(fm & jnp.isfinite(loqo), jnp.clip(loqo, tol / 10, settings.MU_INIT), mua)

            def errm_of(mv):
                cm = jnp.maximum(jnp.maximum(jnp.max(jnp.abs(la * ta - mv)), jnp.max(jnp.abs(zl * sg - mv))),
                                 jnp.max(jnp.abs(zu * (1 - sg) - mv)))
                if free:
                    cm = jnp.maximum(cm, jnp.maximum(jnp.abs(zTl * dlo - mv), jnp.abs(zTu * dhi - mv)))
                return jnp.maximum(jnp.maximum(dual, prim), cm / s_d)

            def mu_cond(c):
                k, mv, _ = c
                return (k < 4) & (errm_of(mv) <= settings.KAPPA_EPS * mv) & (mv > tol / 10) & ~fm

            def mu_body(c):
                k, mv, fmode = c
                return (k + 1, jnp.maximum(tol / 10, jnp.minimum(settings.KAPPA_MU * mv, mv ** settings.THETA_MU)),
                        fmode | adaptive)

            _, mua, free_mode = lax.while_loop(mu_cond, mu_body, (jnp.asarray(0), mua, free_mode))

            W, e = W_L, None
            if free:
                W = W.at[-1, -1].add(zTl / dlo + zTu / dhi)
                e = sT * cw
            d_s = -2.0 * la + zl / sg + zu / (1.0 - sg)
            mc = mua
            rhs_s = -ca_ + 2.0 * la * sg + mc / sg - mc / (1.0 - sg)
            rho_c = -c - mc / la
            r_n = r_x.at[-1].add(mua / dhi - mua / dlo) if free else r_x
            system, delta, no_step = newton(W, J, d_s, sg, la, ta, s["delta_last"], e)
            dX, dl, ds = solve_step(system, J, sg, rhs_s, rho_c, r_n)
            zero = jnp.zeros(())
            dX, dl, ds = (jnp.where(no_step, zero, v) for v in (dX, dl, ds))
            delta_last = jnp.where(delta > 0, delta, s["delta_last"])
            reset = mua != mu
            f_th = jnp.where(reset, -jnp.inf, s["f_th"])
            f_ph = jnp.where(reset, 0.0, s["f_ph"])
            tau = jnp.maximum(settings.TAU_MIN, 1.0 - mua)

            def dual_parts(dX, dl, ds):
                dt = (mua - la * ta - ta * dl) / la
                dzl = (mua - zl * sg - zl * ds) / sg
                dzu = (mua - zu * (1.0 - sg) + zu * ds) / (1.0 - sg)
                a_d = jnp.minimum(jnp.minimum(_max_step(jnp, la, dl, tau), _max_step(jnp, zl, dzl, tau)),
                                  _max_step(jnp, zu, dzu, tau))
                dT = ()
                if free:
                    dzTl = (mua - zTl * dlo - zTl * dX[-1]) / dlo
                    dzTu = (mua - zTu * dhi + zTu * dX[-1]) / dhi
                    a_d = jnp.minimum(a_d, jnp.minimum(_max_step(jnp, zTl[None], dzTl[None], tau),
                                                       _max_step(jnp, zTu[None], dzTu[None], tau)))
                    dT = (dzTl, dzTu)
                return dt, dzl, dzu, a_d, dT

            dt, dzl, dzu, a_d, dT = dual_parts(dX, dl, ds)
            a_p = primal_step(ta, sg, tau, dt, ds, dX, d, Z)
            th0 = jnp.sum(jnp.abs(c + ta))
            ph0 = barrier(ca_, mua, ta, sg)
            dphi = jnp.sum(ca_ * ds) - mua * (jnp.sum(dt / ta) + jnp.sum(ds / sg) - jnp.sum(ds / (1.0 - sg)))
            if free:
                ph0 = ph0 - mua * (jnp.log(dlo) + jnp.log(dhi))
                dphi = dphi + dX[-1] * (gfT - mua / dlo + mua / dhi)
            ls = {"sg": sg, "ta": ta, "Za": Z, "mu": mua, "th_max": 1e4 * jnp.maximum(1.0, th0),
                  "th_min": 1e-4 * jnp.maximum(1.0, th0), "f_th": f_th, "f_ph": f_ph, "dphi": dphi, "th0": th0,
                  "ph0": ph0}
            # the first trial: the full step (fraction to the boundary)
            resid, tht, ok_f, ok = judge(d, ls, a_p, dX, ds, dt, a_p)
            accepted, f_type = ok & ~no_step, ok_f & ok & ~no_step
            corrected = jnp.asarray(False)
            if settings.SOC:  # IPOPT's second-order correction of a rejected full step
                bad = ~accepted & ~no_step & jnp.isfinite(tht) & (tht >= th0)

                def soc(_):
                    c_soc = a_p * (c + ta) + resid
                    rho_soc = -c_soc - mua / la + ta
                    dXs, dls, dss = solve_step(system, J, sg, rhs_s, rho_soc, r_n)
                    dts = (mua - la * ta - ta * dls) / la
                    a_s = primal_step(ta, sg, tau, dts, dss, dXs, d, Z)
                    _, _, okf, take = judge(d, ls, a_s, dXs, dss, dts, a_p)
                    return take, okf & take, a_s, dXs, dls, dss, dts

                def no_soc(_):
                    return jnp.asarray(False), jnp.asarray(False), a_p, dX, dl, ds, dt

                take, okf_s, a_s, dXs, dls, dss, dts = lax.cond(bad, soc, no_soc, None)
                dX, dl, ds, dt = (jnp.where(take, u, v) for u, v in ((dXs, dX), (dls, dl), (dss, ds), (dts, dt)))
                accepted, f_type, corrected = accepted | take, jnp.where(take, okf_s, f_type), take
                alpha = jnp.where(take, a_s, a_p)
            else:
                alpha = a_p

            # then one halving at a time: the longest acceptable of a_p 2^-j, j < BACKTRACKS
            def ls_cond(c):
                j, acc, *_ = c
                return (~acc) & (~no_step) & (j < settings.BACKTRACKS)

            def ls_body(c):
                j, _, _, _ = c
                step = a_p * 0.5 ** j
                _, _, okf, okj = judge(d, ls, step, dX, ds, dt, step)
                return j + 1, okj, okf & okj, step

            _, acc2, ft2, al2 = lax.while_loop(ls_cond, ls_body, (jnp.asarray(1), accepted, f_type, alpha))
            later = ~accepted
            accepted = accepted | acc2
            f_type = jnp.where(later, ft2, f_type)
            alpha = jnp.where(later, al2, alpha)
            grow = accepted & ~f_type
            slot = s["f_next"] % settings.FILTER
            f_th = jnp.where(grow, f_th.at[slot].set((1 - settings.GAMMA_TH) * th0), f_th)
            f_ph = jnp.where(grow, f_ph.at[slot].set(ph0 - settings.GAMMA_PH * th0), f_ph)
            f_next = s["f_next"] + grow.astype(int)
            if settings.SOC:
                dt2, dzl2, dzu2, a_d2, dT2 = dual_parts(dX, dl, ds)
                dzl, dzu, a_d = (jnp.where(corrected, u, v) for u, v in ((dzl2, dzl), (dzu2, dzu), (a_d2, a_d)))
                if free:
                    dT = tuple(jnp.where(corrected, u, v) for u, v in zip(dT2, dT, strict=True))
            failed = ~accepted | no_step
            alpha = jnp.where(failed, 0.0, alpha)
            Zn = Z + alpha * dX
            sgn = sg + alpha * ds
            tn = ta + alpha * dt
            ad = jnp.where(failed, 0.0, jnp.minimum(a_d, 1.0))
            k_s = 1e10
            zln = jnp.clip(zl + ad * dzl, mua / (k_s * sgn), k_s * mua / sgn)
            zun = jnp.clip(zu + ad * dzu, mua / (k_s * (1 - sgn)), k_s * mua / (1 - sgn))
            lan = jnp.clip(la + ad * dl, mua / (k_s * tn), k_s * mua / tn)
            out = {**s, "Z": Zn, "sig": sgn, "t": tn, "lam": lan, "zl": zln, "zu": zun, "mu": mua,
                   "free_mode": free_mode, "err_hist": err_hist, "delta_last": delta_last, "f_next": f_next,
                   "iters": s["iters"] + 1}
            if free:
                lo_n, hi_n = Zn[-1] - d["lo"], d["hi"] - Zn[-1]
                out["zTl"] = jnp.clip(zTl + ad * dT[0], mua / (k_s * lo_n), k_s * mua / lo_n)
                out["zTu"] = jnp.clip(zTu + ad * dT[1], mua / (k_s * hi_n), k_s * mua / hi_n)
            stuck = failed & ~no_step & (s["resets"] < (settings.FILTER_RESETS if free else 0))
            out["f_th"] = jnp.where(stuck, -jnp.inf, f_th)
            out["f_ph"] = jnp.where(stuck, 0.0, f_ph)
            out["resets"] = s["resets"] + stuck.astype(int)
            failed = failed & ~stuck
            out["status"] = jnp.where(failed, jnp.where(s["last_err"] <= settings.ACCEPTABLE_TOL, 1, 4), s["status"])
            return out

        s = lax.cond(status < 0, advance, lambda s: s, s)
        return {**s, "it": s["it"] + 1}

    def solve_one(d):
        Z = d["Z0"]
        psi, r_, _ = node_values(Z, d)
        ok = jnp.all(r_ > 0) & jnp.all(jnp.isfinite(psi))
        sig = jnp.clip(jnp.sqrt(jnp.maximum(psi, 0.0)), 0.0, 1.0)
        sig = jnp.clip(sig, settings.BOUND_PUSH, 1.0 - settings.BOUND_PUSH)
        c = psi - sig * sig
        t = jnp.maximum(-c, settings.BOUND_PUSH * jnp.maximum(1.0, jnp.abs(c)))
        mu = jnp.asarray(settings.MU_INIT)
        status = jnp.where(ok, jnp.where(jnp.max(psi) > d["start_psi"], 5, -1), 4)
        s = {"Z": Z, "sig": sig, "t": t, "lam": mu / t, "zl": mu / sig, "zu": mu / (1.0 - sig), "mu": mu,
             "f_th": jnp.full(settings.FILTER, -jnp.inf), "f_ph": jnp.zeros(settings.FILTER), "f_next": jnp.asarray(0),
             "delta_last": jnp.asarray(0.0), "resets": jnp.asarray(0),
             "free_mode": jnp.asarray(bool(free and settings.MU_ADAPTIVE)),
             "err_hist": jnp.full(settings.KKT_ITERS, jnp.inf), "acc_count": jnp.asarray(0),
             "last_err": jnp.asarray(jnp.inf), "status": status, "iters": jnp.asarray(0), "it": jnp.asarray(0)}
        if free:
            s["zTl"], s["zTu"] = mu / (Z[-1] - d["lo"]), mu / (d["hi"] - Z[-1])
        else:
            s["zTl"] = s["zTu"] = jnp.asarray(0.0)
        s = lax.while_loop(lambda s: (s["status"] < 0) & (s["it"] <= d["max_iter"]), lambda s: iteration(s, d), s)
        return s["Z"], s["iters"], s["status"]

    return jax.jit(solve_one), jax.jit(jax.vmap(solve_one))


def solve_arrays(ev, tm, kind, Z0, scale, cw, inv_a2, tol: float, max_iter: int, start_psi: float = float("inf")):
    """:func:`shaping.solvers.batch_nlp._solve_arrays`' contract (``ev`` the evaluator, ``tm``
    the times, ``kind`` the arrival's kind where the time is free), compiled: the scaled end
    points (B, nz), the iterations (B,) and the statuses (B,).

    On a CPU each problem runs the unmapped program in turn (its branches and loops taken as
    that problem needs them; mapped, every problem pays for the slowest's line search and both
    sides of every branch); on an accelerator the batch is one mapped call."""
    jax, _ = _jax()
    one, many = _program(ev.maps, ev.maps_shape, ev.dynamics, tm.free, kind)
    B = Z0.shape[0]
    d = {"Z0": Z0, "scale": scale, "cw": cw, "inv_a2": inv_a2,
         "tol": np.full(B, float(tol)), "max_iter": np.full(B, int(max_iter)), "start_psi": np.full(B, start_psi)}
    d.update({"P": tm.params, "lo": tm.lo, "hi": tm.hi} if tm.free else {"T": tm.T, "U0": tm.U0})
    d = {k: np.asarray(v) for k, v in d.items()}
    if B > 1 and jax.default_backend() != "cpu":
        return tuple(np.asarray(v) for v in many(d))
    got = [one({k: v[j] for k, v in d.items()}) for j in range(B)]
    return tuple(np.stack([np.asarray(g[i]) for g in got]) for i in range(3))


__all__ = ["available", "jax_ops", "solve_arrays"]
