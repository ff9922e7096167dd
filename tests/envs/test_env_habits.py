"""highway-env habits: options in ``config={...}``, ``configure()``, and environments that pickle and deep-copy."""

from __future__ import annotations

import copy
import os
import pickle

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402

import simcars.envs as envs  # noqa: E402
from simcars.envs.observations import EGO_FEATURES, NEIGHBOUR_FEATURES  # noqa: E402
from simcars.replay import ConfigError  # noqa: E402


def _size(neighbours: int) -> int:
    return len(EGO_FEATURES) + neighbours * len(NEIGHBOUR_FEATURES)


def test_config_mapping_is_the_keyword_options():
    env = gym.make("SimCARS-highD-v0", config={"duration": 6.0, "neighbours": 4})
    assert (env.unwrapped.config.duration, env.unwrapped.config.neighbours) == (6.0, 4)
    assert env.observation_space.shape == (_size(4),)
    parallel = envs.parallel_env(config={"duration": 6.0, "agent_mode": "replay"})
    assert (parallel.config.duration, parallel.config.agent_mode) == (6.0, "replay")
    with pytest.raises(ConfigError, match=r"\['duration'\] given both"):
        gym.make("SimCARS-highD-v0", config={"duration": 6.0}, duration=7.0)
    with pytest.raises(ConfigError, match="config must be a mapping"):
        envs.parallel_env(config=[("duration", 6.0)])


def test_configure_rebuilds_for_the_next_reset_and_changes_nothing_when_refused():
    env = gym.make("SimCARS-highD-v0", duration=6.0, neighbours=4)
    env.reset(seed=0)
    env.unwrapped.configure({"neighbours": 6})
    assert env.unwrapped.config.duration == 6.0                   # the rest is kept
    assert env.observation_space.shape == (_size(6),)
    with pytest.raises(ConfigError, match="call reset"):
        env.step(env.action_space.sample())                       # the environment was rebuilt
    observation, _ = env.reset(seed=0)
    assert observation.shape == (_size(6),)
    for bad, message in (({"nope": 1}, "unknown option"), ({"neighbours": -1}, "neighbours"), (5, "mapping")):
        with pytest.raises(ConfigError, match=message):
            env.unwrapped.configure(bad)
    assert env.unwrapped.config.neighbours == 6 and env.unwrapped.episode is not None
    env.step(env.action_space.sample())                           # the episode goes on
    parallel = envs.parallel_env(duration=6.0)
    parallel.configure({"agent_mode": "replay"})
    assert (parallel.config.agent_mode, parallel.config.duration) == ("replay", 6.0)


@pytest.mark.parametrize("copier", [lambda env: pickle.loads(pickle.dumps(env)), copy.deepcopy],
                         ids=["pickle", "deepcopy"])
def test_a_copy_mid_episode_steps_and_renders_as_the_original(copier):
    env = gym.make("SimCARS-highD-v0", duration=6.0, render_mode="rgb_array")
    env.reset(seed=3)
    env.render()                                                  # a renderer with its cached map
    twin = copier(env)
    for action in (env.action_space.sample() for _ in range(3)):
        ours, theirs = env.step(action), twin.step(action)
        np.testing.assert_array_equal(ours[0], theirs[0])
        assert ours[1:4] == theirs[1:4]
    np.testing.assert_array_equal(env.render(), twin.render())
    parallel = envs.parallel_env(duration=6.0)
    parallel.reset(seed=0)
    twin = copier(parallel)
    actions = {agent: parallel.keep_action(agent) for agent in parallel.agents}
    ours, theirs = parallel.step(actions), twin.step(actions)
    assert ours[1] == theirs[1] and sorted(ours[0]) == sorted(theirs[0])
    for agent in ours[0]:
        np.testing.assert_array_equal(ours[0][agent], theirs[0][agent])
