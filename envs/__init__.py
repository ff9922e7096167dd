"""Gymnasium / PettingZoo environments over recorded traffic, and the SCM world they run on.

The world (``simcars.envs.world``: ``World``, ``WorldConfig``, ``Action``, ``BodyMode``, ``Outcome``, ``WorldState``,
re-exported here) holds the vehicles' structural causal model. On it, the RL API: ``parallel_env(...)``
(PettingZoo, ``pettingzoo_env``) and the Gymnasium ids ``SimCARS-highD-v0``, ``SimCARS-inD-v0``,
``SimCARS-exiD-v0`` (``gym_env``), registered on import; options in ``env_config`` (``EnvConfig``,
``default_config()``), data in ``env_data``, ``actions`` (``GoalAction`` …), ``observations``, ``rewards``,
``background``, ``render`` (``Renderer``), and the offline RL data of ``offline`` (``write_minari_dataset``: the
recorded vehicles' transitions as a Minari dataset). Gymnasium and PettingZoo are needed only for the environments,
Minari only for the datasets; they load on first use.
"""

from .world import Action, BodyMode, Outcome, World, WorldConfig, WorldState

#: Name → module of the names that load on first use (the environments import Gymnasium / PettingZoo).
_LAZY = {"SimCARSParallelEnv": "pettingzoo_env", "EnvSnapshot": "pettingzoo_env", "parallel_env": "pettingzoo_env",
         "SimCARSEnv": "gym_env", "default_config": "env_config", "EnvConfig": "env_config",
         "GoalAction": "actions", "Renderer": "render", "ROLE_COLOURS": "render", "box_corners": "render",
         "minari_dataset_path": "offline", "write_minari_dataset": "offline"}

__all__ = ["Action", "BodyMode", "Outcome", "World", "WorldConfig", "WorldState", "GYM_IDS", *_LAZY]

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
    """The names of ``_LAZY``, imported from their module on first use."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'simcars.envs' has no attribute {name!r}")
