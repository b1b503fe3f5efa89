"""Math backends so each formula is written once and runs on numpy arrays or CasADi symbols.

The Kepler solver, the ephemerides, the cylindrical transformations and the inverse dynamics
take an ``ops`` argument: :data:`NUMPY` evaluates numbers, :data:`CASADI` builds the exact
expression graph the NLP differentiates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Ops:
    """The handful of elementary functions the kernels need."""

    name: str
    sin: Any
    cos: Any
    sqrt: Any
    atan2: Any
    floor: Any
    sign: Any
    symbolic: bool
    fmin: Any = None
    fmax: Any = None
    where: Any = None
    """``where(condition, a, b)``: ``a`` where the condition holds, ``b`` elsewhere."""


NUMPY = Ops("numpy", np.sin, np.cos, np.sqrt, np.arctan2, np.floor, np.sign, False, np.fmin, np.fmax, np.where)
#: Python floats through the ``math`` module: a tenth of numpy's per-call cost on one value
#: (the one-problem environment's boundary conditions); not used by the NLP's own evaluations.
MATH = Ops("math", math.sin, math.cos, math.sqrt, math.atan2, math.floor, lambda v: math.copysign(1.0, v) if v else 0.0,
           False, min, max, lambda c, a, b: a if c else b)
CASADI = Ops("casadi", ca.sin, ca.cos, ca.sqrt, ca.atan2, ca.floor, ca.sign, True, ca.fmin, ca.fmax, ca.if_else)

