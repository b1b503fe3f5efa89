"""Models of motion behind the shape NLP, the verification and the optimal-control refinement.

A model (:class:`Dynamics`) says which coordinates are shaped, how a shaped trajectory maps to
the control it needs (the inverse dynamics), which equations integrate it forward (for the
verification and the GPM), and in which unit system its canonical quantities live
(:class:`Units`, carried by each problem as pykep's TOPS problems carry L, TIME and V). The NLP
and the result ask ``transfer.dynamics`` for all of it, so a new model plugs in here without an
edit to the NLP.

* :data:`TWO_BODY` (``"two-body"``): heliocentric two-body motion in cylindrical coordinates
  (r, theta, z), the thrust free in direction: eq. (1) of Fan et al. (2020), eqs. (4.1)-(4.3) of
  Taheri (2014). The default.
* :data:`TWO_BODY_PLANAR` (``"two-body-planar"``): the same motion in the ecliptic plane, z
  removed (not z = 0): shaped coordinates (r, theta), control (a_r, a_theta).
* :data:`TANGENTIAL_PLANAR` (``"tangential-planar"``): planar, the thrust along or against the
  velocity (Taheri 2014, chapter 2): one equality per node, eq. (2.10) (``residuals``).
* :data:`CR3BP_EARTH` / :data:`CR3BP_MOON` (``"cr3bp-planar-earth"`` / ``"-moon"``): the planar
  Earth-Moon circular restricted three-body problem in the rotating frame, polar coordinates
  about the Earth or the Moon, tangential thrust (Taheri 2014, chapter 5; :mod:`.cr3bp`).
"""

from .base import GEOCENTRIC, HELIOCENTRIC, Dynamics, Units
from .cr3bp import CR3BP_EARTH, CR3BP_EARTH_FREE, CR3BP_MOON, EARTH_MOON, CR3BPPlanar
from .tangential import TANGENTIAL_PLANAR, TangentialPlanar
from .twobody import TWO_BODY, TWO_BODY_PLANAR, TwoBody, TwoBodyPlanar

#: Models by name.
MODELS: dict[str, Dynamics] = {m.name: m for m in (TWO_BODY, TWO_BODY_PLANAR, TANGENTIAL_PLANAR, CR3BP_EARTH,
                                                    CR3BP_MOON, CR3BP_EARTH_FREE)}


def get_model(name: str) -> Dynamics:
    """The model registered as ``name`` (a ``ValueError`` naming the choices otherwise)."""
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise ValueError(f"dynamics: unknown model {name!r}; choose from {', '.join(MODELS)}") from None


__all__ = ["CR3BPPlanar", "CR3BP_EARTH", "CR3BP_EARTH_FREE", "CR3BP_MOON", "Dynamics", "EARTH_MOON", "GEOCENTRIC",
           "HELIOCENTRIC",
           "MODELS", "TANGENTIAL_PLANAR", "TWO_BODY", "TWO_BODY_PLANAR",
           "TangentialPlanar", "TwoBody", "TwoBodyPlanar", "Units", "get_model"]
