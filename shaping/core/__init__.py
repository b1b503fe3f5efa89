"""Kernels every layer uses: constants, the numpy / CasADi / float backend, Kepler's equation,
frames, nodes, resource guards, JSON output and the time budget.
"""
