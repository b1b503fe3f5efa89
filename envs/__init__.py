"""Gymnasium environments over :mod:`shaping`, registered on ``import envs``.

Ids (one class, :class:`envs.rendezvous.ShapingRendezvousEnv`, with a ``method`` kwarg; two
ids so that each has its own fixed action dimension and spec):

* ``shaping/BezierRendezvous-v0``: Bezier 12/12/8 on 90 nodes (Earth-Mars-sized), 24 actions + 2.
* ``shaping/FourierRendezvous-v0``: Fourier 6/6/4 on 90 nodes, 23 actions + 2.
* ``shaping/AsteroidTour-v0`` (:class:`envs.tour.AsteroidTourEnv`): a multi-asteroid tour, one
  shaped leg per step, with action masks for sb3-contrib's MaskablePPO.

``gymnasium.make("envs:shaping/BezierRendezvous-v0")`` imports this package itself.
``gymnasium.make_vec(ID, num_envs=N, vectorization_mode="vector_entry_point")`` returns the
natively batched :class:`envs.vector.BatchedRendezvousEnv` (numpy, same problems and reward).
"""

import gymnasium

from .engine import reward
from .rendezvous import ShapedTask, ShapingRendezvousEnv
from .tasks import TaskDistribution
from .tour import AsteroidTourEnv
from .vector import BatchedRendezvousEnv

__all__ = ["AsteroidTourEnv", "BatchedRendezvousEnv", "ShapedTask", "ShapingRendezvousEnv", "TaskDistribution",
           "ENV_IDS",
           "TOUR_ID", "reward"]

ENV_IDS = ("shaping/BezierRendezvous-v0", "shaping/FourierRendezvous-v0",
           "shaping/BezierRendezvous-v1", "shaping/FourierRendezvous-v1",
           "shaping/BezierRendezvous-v2", "shaping/FourierRendezvous-v2")

for _id in ENV_IDS:
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="envs.rendezvous:ShapingRendezvousEnv",
                           vector_entry_point="envs.vector:BatchedRendezvousEnv",
                           kwargs={"method": "bezier" if "Bezier" in _id else "fourier", "version": int(_id[-1])})

#: The sequential benchmark: a multi-asteroid tour, one shaped leg per step (:mod:`envs.tour`).
TOUR_ID = "shaping/AsteroidTour-v0"
if TOUR_ID not in gymnasium.registry:
    gymnasium.register(id=TOUR_ID, entry_point="envs.tour:AsteroidTourEnv")
