"""Gymnasium environments over :mod:`shaping` (registered on import).

Planned in issue 4; nothing is registered yet.
"""

__all__: list[str] = []
