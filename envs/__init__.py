"""Gymnasium environments over :mod:`shaping`, registered on ``import envs``.

Ids (one class, :class:`envs.rendezvous.ShapingRendezvousEnv`, with a ``method`` kwarg; two
ids so that each has its own fixed action dimension and spec):

* ``shaping/BezierRendezvous-v0``: Bezier 12/12/8 on 90 nodes (Earth-Mars-sized), 24 actions + 2.
* ``shaping/FourierRendezvous-v0``: Fourier 6/6/4 on 90 nodes, 23 actions + 2.

``gymnasium.make("envs:shaping/BezierRendezvous-v0")`` imports this package itself.
"""

import gymnasium

from .rendezvous import ShapedTask, ShapingRendezvousEnv, reward
from .tasks import TaskDistribution

__all__ = ["ShapedTask", "ShapingRendezvousEnv", "TaskDistribution", "ENV_IDS", "reward"]

ENV_IDS = ("shaping/BezierRendezvous-v0", "shaping/FourierRendezvous-v0")

for _id, _method in zip(ENV_IDS, ("bezier", "fourier"), strict=True):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="envs.rendezvous:ShapingRendezvousEnv",
                           kwargs={"method": _method})
