"""The re-solve on real ephemerides both NLPs share: a body with a local model about an epoch
(:meth:`shaping.ephem.de421.DE421Body.recentred`) is replaced by that model at the solved
epoch and the problem solved again from its result, until no body moves its model."""

from __future__ import annotations

from dataclasses import replace

#: Most re-solves on the bodies' local models (DE421 needs one or two).
RECENTRE_MAX = 4


def recentred_transfer(transfer, epochs: dict[str, float]):
    """``transfer`` with each end of ``epochs`` (``"departure"`` / ``"arrival"`` -> its solved
    epoch, JD) whose body offers a local model about that epoch replaced by it; None when no
    body does (every model is within its tolerance, or the bodies have none)."""
    ends = {}
    for key, jd in epochs.items():
        body = getattr(transfer, key).recentred(jd)
        if body is not None:
            ends[key] = body
    return replace(transfer, **ends) if ends else None


def recentre_loop(res, recentred, resolve, what: str):
    """Solve ``res`` again while ``recentred(res)`` gives a transfer on local models (None: done),
    by ``resolve(res, transfer)``; at most :data:`RECENTRE_MAX` times. A re-solve that fails keeps
    ``res``, its message saying so (``what``: which states were meant and what stays)."""
    for _ in range(RECENTRE_MAX):
        transfer = recentred(res)
        if transfer is None:
            return res
        new = resolve(res, transfer)
        if not new.success:
            res["message"] += f"; the re-solve on DE421's {what[0]} failed ({new.message}): {what[1]}"
            return res
        res = new
    return res
