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

import numpy as np

from ..core.nodes import lgl_nodes
from .bezier import Bezier
from .fourier import Fourier
from .shape import COORDS, ShapeFamily, ShapeModel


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


@dataclass(frozen=True)
class ShapeSpec:
    """Which shape a problem takes, as one value: the family (``method``), its order per shaped
    coordinate (``orders``: r, theta, z; two for a planar model), the Lobatto ``nodes`` and the
    coordinates whose final value is free (``free_ends``: ``("theta",)`` for an orbit raising).

    The configuration, the sweeps, the environments and the memory checks pass it whole;
    :meth:`build` gives its :class:`ShapeModel`. Invalid values raise ``ValueError`` naming
    the field (the orders: when the family is built).
    """

    method: str
    orders: tuple[int, ...]
    nodes: int
    free_ends: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        family_spec(self.method)
        object.__setattr__(self, "orders", tuple(self.orders))
        object.__setattr__(self, "free_ends", tuple(self.free_ends))
        if not isinstance(self.nodes, (int, np.integer)) or isinstance(self.nodes, bool) or self.nodes < 3:
            raise ValueError(f"nodes: need an integer >= 3, got {self.nodes!r}")
        object.__setattr__(self, "nodes", int(self.nodes))
        coords = COORDS[:len(self.orders)]
        unknown = [q for q in self.free_ends if q not in coords]
        if unknown:
            raise ValueError(f"free_ends: no coordinate {unknown[0]!r}; choose from {', '.join(coords)}")

    @property
    def n_coef(self) -> int:
        """Coefficients of the shape, fixed ones included (what its NLP's size grows with)."""
        family = family_spec(self.method).family
        return int(sum(family.n_coef_of(o) for o in self.orders))

    def build(self) -> ShapeModel:
        """The :class:`ShapeModel`: one family per coordinate and their matrices at the nodes."""
        coords = COORDS[:len(self.orders)]
        fams = tuple(make_family(self.method, o, free_end=q in self.free_ends)
                     for o, q in zip(self.orders, coords, strict=True))
        return ShapeModel(fams, lgl_nodes(self.nodes)[0])

    @classmethod
    def of(cls, shape: ShapeModel) -> ShapeSpec:
        """The spec of a built shape model."""
        return cls(shape.method, shape.orders, int(shape.nodes.size), shape.free_ends)
