"""The SCM world: batched vehicle dynamics and control of recorded traffic, cloning and interventions.

``World.from_recording(recording, frame)`` → ``world.clone(n)`` → ``world.do(body, Action(...), frame)`` →
``world.rollout(frames)`` → ``Outcome``. Modules: ``vehicles`` (constants), ``recorded`` (recorded states),
``dynamics`` (FWD bicycle, drag, integration), ``contacts`` (boxes, contact forces, headway), ``environment``
(per-body sums), ``controller`` (action → torque and steer), ``lanes`` (lane index), ``world``, ``scm`` (the
structural equations as a graph).
"""

from .state import Action, BodyMode, Outcome, WorldState
from .world import World, WorldConfig

__all__ = ["Action", "BodyMode", "Outcome", "World", "WorldConfig", "WorldState"]
