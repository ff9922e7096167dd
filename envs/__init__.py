"""The SCM world: batched vehicle dynamics and control of recorded traffic, cloning and interventions; and the
Gymnasium / PettingZoo environments over it.

``World.from_recording(recording, frame)`` → ``world.clone(n)`` → ``world.do(body, Action(...), frame)`` →
``world.rollout(frames)`` → ``Outcome``. Modules: ``vehicles`` (constants), ``recorded`` (recorded states),
``dynamics`` (FWD bicycle, drag, integration), ``contacts`` (boxes, contact forces, headway), ``environment``
(per-body sums), ``controller`` (action → torque and steer), ``lanes`` (lane index), ``world``, ``scm`` (the
structural equations as a graph), ``planner`` (the paper's planner), ``extraction`` (actions of a log).

Environments: ``parallel_env(...)`` (PettingZoo, ``pettingzoo_env``) and the Gymnasium ids ``SimCARS-highD-v0``,
``SimCARS-inD-v0``, ``SimCARS-exiD-v0`` (``gym_env``), registered on import; options in ``env_config``
(``default_config()``), data in ``env_data``, ``actions``, ``observations``, ``rewards``, ``background``,
``render``. Gymnasium and PettingZoo are needed only for the environments.
"""

from .state import Action, BodyMode, Outcome, WorldState
from .world import World, WorldConfig

__all__ = ["Action", "BodyMode", "Outcome", "World", "WorldConfig", "WorldState",
           "GYM_IDS", "SimCARSEnv", "SimCARSParallelEnv", "EnvSnapshot", "default_config", "parallel_env"]

#: Gymnasium id → dataset of the built-in environments.
GYM_IDS = {"SimCARS-highD-v0": "highd", "SimCARS-inD-v0": "ind", "SimCARS-exiD-v0": "exid"}


def _register() -> None:
    try:
        import gymnasium
    except ImportError:                                    # the World works without Gymnasium
        return
    for env_id, dataset in GYM_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="simcars.envs.gym_env:SimCARSEnv", kwargs={"dataset": dataset})


_register()


def __getattr__(name: str):
    """The environment classes load lazily (they import Gymnasium / PettingZoo)."""
    if name in ("SimCARSParallelEnv", "EnvSnapshot", "parallel_env"):
        from . import pettingzoo_env

        return getattr(pettingzoo_env, name)
    if name == "SimCARSEnv":
        from .gym_env import SimCARSEnv

        return SimCARSEnv
    if name == "default_config":
        from .env_config import default_config

        return default_config
    raise AttributeError(f"module 'simcars.envs' has no attribute {name!r}")
