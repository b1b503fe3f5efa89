"""Resource guards: what a problem would take in memory, estimated from its sizes before
anything is built, against a limit.

The limit is ``$SHAPING_MEMORY_LIMIT_GB`` when set, else :data:`MEMORY_FRACTION` of this
machine's physical memory. A problem over it is refused at once with a :class:`ResourceError`
naming the field that sized it and the estimate (a typo such as ``nodes = 20000`` for 200 would
otherwise build for minutes and then exhaust the machine's memory).
"""

from __future__ import annotations

import os

ENV_LIMIT = "SHAPING_MEMORY_LIMIT_GB"
#: the share of the machine's physical memory one problem may take by default
MEMORY_FRACTION = 0.5
GB = 1024.0**3


class ResourceError(ValueError):
    """A problem too large for the memory limit (the message names the field)."""


def physical_memory() -> float | None:
    """This machine's physical memory (bytes), None where the system does not say."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def memory_limit() -> float:
    """The memory a problem may take (bytes): ``$SHAPING_MEMORY_LIMIT_GB``, or
    :data:`MEMORY_FRACTION` of the physical memory (unlimited where neither is known)."""
    text = os.environ.get(ENV_LIMIT, "").strip()
    if text:
        try:
            value = float(text)
        except ValueError:
            raise ResourceError(f"{ENV_LIMIT}: expected a number of GB, got {text!r}") from None
        if not value > 0:
            raise ResourceError(f"{ENV_LIMIT}: must be > 0 GB, got {text!r}")
        return value * GB
    total = physical_memory()
    return float("inf") if total is None else MEMORY_FRACTION * total


def _size(n: float) -> str:
    return f"{n / GB:.1f} GB" if n >= GB else f"{n / 1024.0**2:.0f} MB"


def check_memory(field: str, estimate: float, what: str) -> None:
    """Raise :class:`ResourceError` naming ``field`` when ``estimate`` (bytes) of ``what``
    exceeds :func:`memory_limit`."""
    limit = memory_limit()
    if estimate > limit:
        where = (f"${ENV_LIMIT}" if os.environ.get(ENV_LIMIT, "").strip()
                 else f"{MEMORY_FRACTION:.0%} of this machine's {_size(physical_memory())}; ${ENV_LIMIT} sets it")
        raise ResourceError(f"{field}: {what} would take about {_size(estimate)} of memory to build, over the "
                            f"limit of {_size(limit)} ({where})")
