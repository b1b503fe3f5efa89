"""The registry of shape families: the one place a family is declared.

Each entry names the family's class, the smallest order it accepts (its four boundary
conditions need that many coefficients), the default orders per coordinate (r, theta, z) of
the environments, and which coordinates the papers' cubic initial guess is fitted to (Taheri
2014, section 4.3, starts the Fourier z coefficients at zero). The configuration, the shape
NLP, the batched kernel and the environments read it; adding a family is one entry here and
its class.
"""

from __future__ import annotations

from dataclasses import dataclass

from .bezier import Bezier
from .fourier import Fourier
from .shape import ShapeFamily


@dataclass(frozen=True)
class FamilySpec:
    """What the package needs to know about one shape family."""

    name: str
    family: type[ShapeFamily]
    min_order: int
    default_orders: tuple[int, int, int]
    guess_fitted: tuple[bool, bool, bool] = (True, True, True)

    def fitted(self, coordinate: str) -> bool:
        """Whether the papers' cubic guess is fitted to ``coordinate`` (r, theta, z; others: yes)."""
        return dict(zip(("r", "theta", "z"), self.guess_fitted, strict=True)).get(coordinate, True)


FAMILIES: dict[str, FamilySpec] = {
    "bezier": FamilySpec("bezier", Bezier, 3, (12, 12, 8)),
    "fourier": FamilySpec("fourier", Fourier, 2, (6, 6, 4), guess_fitted=(True, True, False)),
}

#: Method names, in registry order.
METHODS: tuple[str, ...] = tuple(FAMILIES)


def family_spec(method: str) -> FamilySpec:
    """The registry entry of ``method`` (a ``ValueError`` naming the choices otherwise)."""
    if method not in FAMILIES:
        raise ValueError(f"method: unknown shape method {method!r}; choose from {', '.join(FAMILIES)}")
    return FAMILIES[method]


def make_family(method: str, order: int, free_end: bool = False) -> ShapeFamily:
    """A shape family by method name (``free_end``: its final value free)."""
    return family_spec(method).family(order, free_end=free_end)
