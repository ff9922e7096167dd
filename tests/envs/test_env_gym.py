"""Tests of the Gymnasium environments ``SimCARS-{highD,inD,exiD}-v0``."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import simcars.envs as envs  # noqa: E402
from simcars.replay import ConfigError  # noqa: E402

IDS = ("SimCARS-highD-v0", "SimCARS-inD-v0", "SimCARS-exiD-v0")


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    env = gym.make(env_id, duration=4.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_check_env_continuous_and_multidiscrete_with_render():
    for options in ({"action_type": "continuous"}, {"goal_space": "multidiscrete"}):
        env = gym.make("SimCARS-highD-v0", duration=2.0, render_mode="rgb_array", **options)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped)
        env.close()


def test_ids_are_registered_on_import():
    assert set(IDS) <= set(gym.registry)
    assert envs.GYM_IDS["SimCARS-inD-v0"] == "ind"


def test_ego_by_seed_and_by_id():
    env = gym.make("SimCARS-highD-v0", duration=2.0)
    egos = set()
    for seed in range(6):
        env.reset(seed=seed)
        egos.add(env.unwrapped.ego_id)
    assert len(egos) > 1
    env.reset(seed=4)
    first = env.unwrapped.ego_id
    env.reset(seed=4)
    assert env.unwrapped.ego_id == first
    observation, info = env.reset(options={"ego_id": 17})
    assert env.unwrapped.ego_id == 17 and info["track_id"] == 17
    fixed = gym.make("SimCARS-highD-v0", ego_id=21, duration=2.0)
    fixed.reset(seed=0)
    assert fixed.unwrapped.ego_id == 21


def test_episode_runs_to_truncation_with_the_keep_action():
    env = gym.make("SimCARS-highD-v0", ego_id=17, duration=2.0)
    observation, _ = env.reset(seed=0)
    steps, done = 0, False
    while not done:
        observation, reward, terminated, truncated, info = env.step(env.unwrapped.keep_action())
        steps += 1
        done = terminated or truncated
        assert env.observation_space.contains(observation)
        assert type(terminated) is bool and type(truncated) is bool and type(reward) is float
    assert truncated and not terminated and steps == 10 and info["end"] == "episode_end"
    assert "metrics" in info and not any("time" in key for key in info)


def test_gym_clone_restore():
    env = gym.make("SimCARS-highD-v0", duration=4.0).unwrapped
    env.reset(seed=2)
    env.step(env.keep_action())
    saved = env.clone()
    first = [env.step(5)[:2] for _ in range(4)]
    env.restore(saved)
    second = [env.step(5)[:2] for _ in range(4)]
    for (o1, r1), (o2, r2) in zip(first, second):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_bad_config_names_the_key():
    with pytest.raises(ConfigError, match=r"unknown option\(s\) \['speed'\]"):
        gym.make("SimCARS-highD-v0", speed=3)
    with pytest.raises(ConfigError, match="'neighbours' must be >= 0, got -1"):
        gym.make("SimCARS-highD-v0", neighbours=-1)
    with pytest.raises(ConfigError, match="agents.*PettingZoo"):
        gym.make("SimCARS-highD-v0", agents="all")
    with pytest.raises(ConfigError, match="ego_id 99999"):
        gym.make("SimCARS-highD-v0", ego_id=99999)
    env = gym.make("SimCARS-highD-v0")
    with pytest.raises(ConfigError, match="reset option"):
        env.reset(options={"colour": 1})


def test_sb3_ppo_smoke():
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = gym.make("SimCARS-highD-v0", duration=6.0)
    model = PPO("MlpPolicy", env, n_steps=250, batch_size=50, n_epochs=1, seed=0, verbose=0, device="cpu")
    model.learn(total_timesteps=1000)
    assert model.num_timesteps >= 1000
