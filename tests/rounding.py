"""Marks shared by the test modules."""

import pytest

#: IPOPT's path on these problems depends on the machine's floating-point rounding (MUMPS, BLAS
#: kernels): they pass on some x86-64 machines and fail on others (an AMD EPYC, with the same
#: package versions: casadi 3.7.2 / 3.8.2, numpy 2.3 / 2.4, scipy 1.16 / 1.17); kept visible as
#: non-strict expected failures (docs/conventions.md, "Rounding-sensitive solves").
ROUNDING_SENSITIVE = pytest.mark.xfail(strict=False, reason="IPOPT path is rounding-sensitive on this machine "
                                       "(docs/conventions.md, 'Rounding-sensitive solves')")
