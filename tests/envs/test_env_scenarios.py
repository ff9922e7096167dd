"""Scenario sampling of the Gymnasium environment (``simcars.envs.scenarios``): recordings drawn from a list or a
whole folder, scenes, the ego and the start frame drawn with the reset seed, reset options that fix them."""

from __future__ import annotations

import gymnasium as gym
import pytest

import simcars.envs as envs
from simcars.envs.env_data import scene_window
from simcars.replay import ConfigError, builtin_scenes_dir, load_scene


def episode(env, **reset) -> tuple[int, int, int]:
    """(recording id, ego id, start frame) of the episode a reset starts."""
    env.reset(**reset)
    unwrapped = env.unwrapped
    return unwrapped.recording.meta.recording_id, unwrapped.ego_id, unwrapped.episode.frames.first


def test_the_seed_draws_recording_ego_and_start_reproducibly(two_recordings):
    env = gym.make("SimCARS-highD-v0", data_dir=str(two_recordings), recording="all", duration=4.0)
    drawn = [episode(env, seed=seed) for seed in range(12)]
    assert drawn == [episode(env, seed=seed) for seed in range(12)]
    assert {rec for rec, _, _ in drawn} == {3, 4}
    assert len({ego for _, ego, _ in drawn}) > 6 and len({start for _, _, start in drawn}) > 6
    for rec, ego, start in drawn:
        track = env.unwrapped.scenarios.scenario([3, 4].index(rec)).recording.track(ego)
        assert track.first_frame <= start < track.last_frame            # inside the ego's log, a frame left
    listed = gym.make("SimCARS-highD-v0", data_dir=str(two_recordings), recording=[4], duration=4.0)
    assert {episode(listed, seed=seed)[0] for seed in range(4)} == {4}


def test_reset_options_fix_the_draw_and_bad_ones_are_named(two_recordings):
    env = gym.make("SimCARS-highD-v0", data_dir=str(two_recordings), recording=[3, 4], duration=4.0)
    rec, ego, start = episode(env, seed=5)
    assert episode(env, seed=99, options={"recording": rec, "ego": ego, "start_frame": start}) == (rec, ego, start)
    track = env.unwrapped.recording.track(ego)
    assert episode(env, options={"recording": rec, "ego": ego})[:2] == (rec, ego)
    assert episode(env, options={"recording": rec, "ego_id": ego, "start_frame": track.first_frame})[2] == \
        track.first_frame
    with pytest.raises(ConfigError, match="'recording' = 7 is not one of"):
        env.reset(options={"recording": 7})
    with pytest.raises(ConfigError, match="'start_frame'"):
        env.reset(options={"recording": rec, "ego": ego, "start_frame": track.last_frame + 10})
    with pytest.raises(ConfigError, match="ego_id 99999"):
        env.reset(options={"ego": 99999})
    with pytest.raises(ConfigError, match="unknown reset option"):
        env.reset(options={"scene": 1})
    with pytest.raises(ConfigError, match=r"no recording \[9\]"):
        gym.make("SimCARS-highD-v0", data_dir=str(two_recordings), recording=[3, 9])


def test_without_random_start_an_episode_starts_at_the_ego_first_frame(two_recordings):
    env = gym.make("SimCARS-highD-v0", data_dir=str(two_recordings), recording=3, random_start=False, duration=4.0)
    for seed in range(5):
        _, ego, start = episode(env, seed=seed)
        assert start == env.unwrapped.recording.track(ego).first_frame


def test_scenes_draw_a_scene_and_an_ego_among_its_agents():
    env = gym.make("SimCARS-highD-v0", scenes=str(builtin_scenes_dir()), duration=4.0)
    scenes, egos = set(), set()
    for seed in range(10):
        env.reset(seed=seed)
        scenario = env.unwrapped.scenario
        meta, recording = load_scene(builtin_scenes_dir() / scenario.label.removeprefix("scene "))
        assert env.unwrapped.ego_id in meta.agent_ids
        assert env.unwrapped.episode.frames.first == scene_window(recording, meta.agent_ids)[0]
        scenes.add(scenario.label)
        egos.add(env.unwrapped.ego_id)
    assert len(scenes) > 3 and len(egos) > 3
    with pytest.raises(ConfigError, match="'scenes'"):
        gym.make("SimCARS-highD-v0", scenes=str(builtin_scenes_dir()), recording=1)
    with pytest.raises(ConfigError, match="does not apply to scenes"):
        env.reset(options={"recording": 1})


def test_the_parallel_env_draws_episodes_only_with_slots():
    with pytest.raises(ConfigError, match="give option max_agents"):
        envs.parallel_env(recording=[1])
    with pytest.raises(ConfigError, match="give option max_agents"):
        envs.parallel_env(scenes=str(builtin_scenes_dir()))
