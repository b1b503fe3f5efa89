"""Physical constants and the canonical unit system used inside the solvers.

Canonical units: 1 DU = 1 astronomical unit, the Sun's gravitational parameter is 1,
so 1 TU = sqrt(AU**3 / mu_sun) (about 58.13 days, a year is 2*pi TU).
"""

from __future__ import annotations

import math

AU = 1.495978707e11
"""Astronomical unit in m (IAU 2012)."""

MU_SUN = 1.32712440018e20
"""Sun's gravitational parameter in m^3/s^2 (DE405 value used by JPL's approximate elements)."""

DAY = 86400.0
"""Seconds in a day."""

JD_J2000 = 2451545.0
"""Julian date of the J2000 epoch (2000-01-01 12:00 TT)."""

MJD_OFFSET = 2400000.5
"""JD = MJD + MJD_OFFSET."""

G0 = 9.80665
"""Standard gravity in m/s^2."""

DU = AU
TU = math.sqrt(AU**3 / MU_SUN)
"""Canonical time unit in s."""

VU = DU / TU
"""Canonical velocity unit in m/s."""

ACC_U = DU / TU**2
"""Canonical acceleration unit in m/s^2."""

#: Smallest heliocentric radius (AU) a shape node or a GPM state point may take: a solver guard
#: that keeps IPOPT's trial points off the singular r = 0 axis of the cylindrical equations.
R_MIN = 0.1
