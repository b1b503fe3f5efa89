"""Shape families (Bezier, Fourier), the shape model, the boundary conditions, first-guess profiles
and the batched evaluation.
"""
