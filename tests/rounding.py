"""Marks shared by the test modules."""

import pytest

#: IPOPT's path on these problems depends on the machine's floating-point rounding (MUMPS, BLAS
#: kernels): they passed on session 8's machine and fail on session 9's (AMD EPYC, the same
#: package versions tried: casadi 3.7.2 / 3.8.2, numpy 2.3 / 2.4, scipy 1.16 / 1.17); kept visible
#: as non-strict expected failures (docs/conventions.md, "Machines").
ROUNDING_SENSITIVE = pytest.mark.xfail(strict=False, reason="IPOPT path is rounding-sensitive on this machine "
                                       "(docs/conventions.md, 'Machines')")
