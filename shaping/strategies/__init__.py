"""Strategies that compose problems: screened starts, the multistart, the revolution search, the
refinement pipeline.
"""
