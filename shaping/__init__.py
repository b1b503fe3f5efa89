"""lowthrust-shaping: shape-based design of 3D low-thrust rendezvous trajectories.

Conventions
-----------
* Public inputs and outputs are SI (m, m/s, m/s^2, s) unless a name says otherwise
  (``*_km_s``, ``*_days``); epochs are Julian dates (JD), with ISO 8601 strings (UTC) and
  MJD2000 accepted at the boundary (:mod:`shaping.ephem.epochs`).
* States are heliocentric, ecliptic and equinox J2000.
* Inside the solvers everything is canonical in the problem's unit system
  (``transfer.units``, a :class:`shaping.models.Units`; heliocentric: 1 AU, mu_sun = 1,
  1 TU = sqrt(AU^3/mu_sun)). Decision vectors ``x = [X_r, X_theta, X_z, T]`` are canonical.
* The model of motion is ``transfer.dynamics`` (:mod:`shaping.models`; default the 3D
  heliocentric two-body model).
* Cylindrical coordinates (r, theta, z) with theta unwrapped; ``n_rev`` counts whole
  revolutions, theta_f - theta_i in [2 pi n_rev, 2 pi (n_rev + 1)) (:mod:`shaping.shapes.boundary`).

This package never imports gymnasium, stable_baselines3 or torch.
"""

from .config import ConfigError, Scenario, builtin_scenarios, load_scenario, parse_scenario
from .ephem.ephemeris import Body, FixedState, JPLPlanet, KeplerianBody, builtin_bodies, get_body
from .models import HELIOCENTRIC, MODELS, TWO_BODY, TWO_BODY_PLANAR, Dynamics, Units, get_model
from .shapes.boundary import BoundaryModel, Transfer
from .shapes.families import ShapeSpec
from .shapes.shape import ShapeModel
from .solvers.nlp import ShapingProblem, SolverOptions, build_shape
from .solvers.result import ShapingResult
from .solvers.status import Result, Status
from .solvers.verify import verify

__all__ = [
    "Body",
    "Dynamics",
    "HELIOCENTRIC",
    "MODELS",
    "TWO_BODY",
    "TWO_BODY_PLANAR",
    "Units",
    "get_model",
    "BoundaryModel",
    "ConfigError",
    "FixedState",
    "JPLPlanet",
    "KeplerianBody",
    "Scenario",
    "ShapeModel",
    "ShapeSpec",
    "ShapingProblem",
    "ShapingResult",
    "Result",
    "Status",
    "SolverOptions",
    "Transfer",
    "build_shape",
    "builtin_bodies",
    "builtin_scenarios",
    "get_body",
    "load_scenario",
    "parse_scenario",
    "verify",
]

__version__ = "0.1.0"
