"""Bodies and their states: JPL's approximate elements and two-body orbits, DE421, epochs and time
scales.
"""
