"""The settings of the batch's interior-point method (:mod:`shaping.solvers.batch_nlp` and its
compiled twin :mod:`shaping.solvers.batch_jax`): one set, so both take the same steps."""

#: Barrier and step settings (IPOPT's defaults where IPOPT has one).
MU_INIT = 0.1
KAPPA_MU, THETA_MU, KAPPA_EPS = 0.2, 1.5, 10.0
TAU_MIN = 0.99
BOUND_PUSH = 1e-2
ARMIJO = 1e-4
GAMMA_TH, GAMMA_PH, S_PHI, S_THETA = 1e-5, 1e-8, 2.3, 1.1
FILTER = 64
#: The barrier parameter of a time-free problem (IPOPT's mu_strategy = adaptive, with the LOQO
#: oracle and the kkt-error globalization): chosen each iteration from the complementarity
#: products, mu = 0.1 min(0.05 (1 - xi) / xi, 2)^3 x their average (xi: the smallest over the
#: average), while the optimality error falls by KKT_RED over KKT_ITERS iterations; else
#: monotone from MONOTONE_FACTOR x the average complementarity until that barrier problem is
#: solved, then free again.
MU_ADAPTIVE = True
KKT_RED, KKT_ITERS, MONOTONE_FACTOR = 0.9999, 4, 0.8
#: Filter resets of a time-free problem whose line search finds no acceptable step, before it
#: ends (IPOPT's filter reset heuristic). With the time fixed the batch ends such a point and the
#: sweeps hand it to IPOPT (``shaping.sweep.grid.finish``), which is what the window's benchmark
#: measures; with T free the resets take 17 more of 480 oracle starts to a feasible optimum.
FILTER_RESETS = 5
#: IPOPT's acceptable level: this error for this many iterations in a row ends a solve.
ACCEPTABLE_TOL, ACCEPTABLE_ITER = 1e-6, 15
#: Trial steps of a line search: the full step, then halvings.
BACKTRACKS = 30
#: IPOPT's second-order correction of a rejected full step (one correction).
SOC = True
#: IPOPT's s_max: the scaling of the dual error by the multipliers' average starts above it.
S_MAX = 100.0
