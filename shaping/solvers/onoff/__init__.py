"""On/off thrust for the tangential-thrust models (Taheri 2014, chapter 3), as a structure found
from the continuous FFS and switch times solved with the structure fixed.

The dissertation writes eq. (3.1), ``T_a / T_a,max + sigma = 1``, at the discretisation points
with one slack sigma per thrust interval forced to {0, 1, 2} (full forward, coast, full
reverse), and enumerates the slacks with a generic mixed-integer solver (run times 3-4 orders of
magnitude above the continuous FFS). Written at the points, the structure does not constrain the
thrust between them (a smooth Fourier series cannot jump from T_a,max to 0; in our trial the
thrust swung to 30-44 times the limit between the points, docs/conventions.md). So the shape is
used for what it is good at, the structure, and the on/off trajectory is flown exactly:

1. **Relaxation and rounding.** The relaxation (:func:`relaxed`): thrust ``u_k T_a,max``
   along the velocity on equal intervals, ``|u_k| <= 1``, the L1 delta-V minimised subject to the
   arrival state, started from the continuous CFF's T_a / T_a,max; its optimum is bang-off-bang
   but for a few fractional intervals, which :func:`round_controls` splits into thrust and coast
   (they hold the freedom the arrival needs). The comparison variant
   (``OnOffOptions(structure="cff")``, :func:`structure`) rounds the continuous CFF's T_a directly.
2. **Switch times.** With the interval values fixed, the unknowns are the interval durations:
   a small NLP over them (their sum the time of flight; single shooting), with the model's
   forward equations (:meth:`Dynamics.rhs`, thrust of magnitude T_a,max along or against the
   velocity, the tangential model's :meth:`along_velocity`) integrated by CasADi's fixed-step
   Runge-Kutta integrator, the arrival state as equalities and the delta-V
   ``T_a,max * (total thrusting time)`` as the objective (:func:`_switch_times`). Every
   interval's thrust is exactly one of +T_a,max, 0, -T_a,max by construction; an interval may
   shrink to zero and is then dropped.
3. **Verification.** :func:`shaping.solvers.verify.verify` integrates the on/off thrust with DOP853
   (restarted at every switch) and reports the arrival miss; above ``VERIFY_TOL_DU`` the result
   is unsuccessful (status 7), as for the least-squares shapes.
"""

from .options import OnOffOptions, OnOffResult
from .relaxation import Relaxed, relaxed, round_controls, structure
from .switches import pulse_width, solve_onoff

__all__ = ["OnOffOptions", "OnOffResult", "structure", "Relaxed", "relaxed", "round_controls", "pulse_width",
           "solve_onoff"]
