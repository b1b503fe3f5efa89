"""Stable-Baselines3 agents and the learned warm start over :mod:`envs` (issue 4).

Nothing is provided yet.
"""

__all__: list[str] = []
