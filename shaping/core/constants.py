"""Physical constants. The canonical unit systems live with the models of motion
(:class:`shaping.models.Units`; the heliocentric one, 1 AU and the Sun's mu = 1, is
:data:`shaping.models.HELIOCENTRIC`) and each problem carries its own (``transfer.units``).
"""

from __future__ import annotations

AU = 1.495978707e11
"""Astronomical unit in m (IAU 2012)."""

MU_SUN = 1.32712440018e20
"""Sun's gravitational parameter in m^3/s^2 (DE405 value used by JPL's approximate elements)."""

MU_EARTH = 3.986004418e14
"""Earth's gravitational parameter in m^3/s^2 (WGS 84)."""

MU_MOON = 4.902800066e12
"""The Moon's gravitational parameter in m^3/s^2 (DE421)."""

R_MOON = 1737.4e3
"""The Moon's mean radius in m."""

EARTH_MOON_DISTANCE = 384400e3
"""The Earth-Moon distance of the circular restricted problem in m (Taheri 2014, section 5.9:
1 DU = 384,400 km)."""

R_EARTH = 6378.14e3
"""Earth's equatorial radius in m (the unit of Taheri 2014's geocentric cases: 1 TU = 806.8 s)."""

DAY = 86400.0
"""Seconds in a day."""

JD_J2000 = 2451545.0
"""Julian date of the J2000 epoch (2000-01-01 12:00 TT)."""

MJD_OFFSET = 2400000.5
"""JD = MJD + MJD_OFFSET."""

G0 = 9.80665
"""Standard gravity in m/s^2."""

#: Smallest heliocentric radius (AU) a shape node or a GPM state point may take: a solver guard
#: that keeps IPOPT's trial points off the singular r = 0 axis of the cylindrical equations.
R_MIN = 0.1
