"""Drawn episodes of the PettingZoo environment (``simcars.envs.parallel_episodes``, option ``max_agents``): slots
that stay while the seed draws recording, start and scene; reset options that fix the draw; SuperSuit over them."""

from __future__ import annotations

import numpy as np
import pytest
import supersuit
from pettingzoo.test import parallel_api_test

import simcars.envs as envs
from simcars.envs.env_data import scene_window
from simcars.replay import ConfigError, Recording, RecordingMeta, Track, builtin_scenes_dir, load_scene
from simcars.replay.highd_map import highd_road_map

SLOTS = ["agent_0", "agent_1", "agent_2", "agent_3"]


def episode(env, **reset) -> tuple[int, int, tuple[int, ...]]:
    """(recording id, first frame, agents' track ids in slot order) of the episode a reset starts."""
    _, infos = env.reset(**reset)
    slots = [f"agent_{k}" for k in range(env.config.max_agents)]
    assert env.possible_agents == slots
    for agent in env.agents:
        assert infos[agent]["track_id"] == env.agent_ids[slots.index(agent)]
    return env.recording.meta.recording_id, env.frames.first, tuple(int(i) for i in env.agent_ids)


def test_the_seed_draws_recording_and_start_while_the_slots_stay(two_recordings):
    env = envs.parallel_env(data_dir=str(two_recordings), recording="all", max_agents=4, duration=4.0)
    drawn = [episode(env, seed=seed) for seed in range(12)]
    assert drawn == [episode(env, seed=seed) for seed in range(12)]
    assert {rec for rec, _, _ in drawn} == {3, 4} and len({first for _, first, _ in drawn}) > 6
    for rec, first, ids in drawn:
        recording = env._episodes._scenarios.scenario([3, 4].index(rec)).recording
        assert recording.frame_range[0] <= first <= recording.frame_range[1] - env.frames.step
        assert 1 <= len(ids) <= 4
        entering = [recording.track(i).first_frame for i in ids]
        assert entering == sorted(entering)                    # slots filled in order of appearance
    assert env.state().shape == (4 * 10,) == env.state_space.shape


def test_the_first_vehicles_to_enter_fill_the_slots_and_the_rest_drive_as_background(two_recordings):
    env = envs.parallel_env(data_dir=str(two_recordings), recording=3, max_agents=2, random_start=False, duration=4.0)
    rec, first, ids = episode(env, seed=0)
    everyone = envs.parallel_env(data_dir=str(two_recordings), recording=3, duration=4.0)
    everyone.reset(seed=0)
    assert len(everyone.agent_ids) > 2 and first == everyone.frames.first
    order = sorted(everyone.agent_ids, key=lambda i: (everyone.recording.track(int(i)).first_frame, int(i)))
    assert ids == tuple(int(i) for i in order[:2])
    assert episode(env, seed=1) == (rec, first, ids)           # without random_start: one episode


def test_reset_options_fix_the_draw_and_bad_ones_are_named(two_recordings):
    env = envs.parallel_env(data_dir=str(two_recordings), recording=[3, 4], max_agents=4, duration=4.0)
    rec, first, ids = episode(env, seed=5)
    assert episode(env, seed=99, options={"recording": rec, "start_frame": first}) == (rec, first, ids)
    assert episode(env, options={"recording": 4})[0] == 4
    with pytest.raises(ConfigError, match="'recording' = 7 is not one of"):
        env.reset(options={"recording": 7})
    with pytest.raises(ConfigError, match="'start_frame' = 100000"):
        env.reset(options={"recording": 3, "start_frame": 100000})
    with pytest.raises(ConfigError, match="reset options 'recording' and 'start_frame' need option max_agents"):
        envs.parallel_env(duration=4.0).reset(options={"start_frame": 10})
    with pytest.raises(ConfigError, match="'window'"):
        envs.parallel_env(data_dir=str(two_recordings), recording="all", max_agents=4, window=(1, 100))
    with pytest.raises(ConfigError, match="max_agents"):
        envs.parallel_env(max_agents=0)


def test_scenes_fill_the_slots_with_the_scene_agents():
    env = envs.parallel_env(scenes=str(builtin_scenes_dir()), max_agents=4, duration=4.0)
    seen = set()
    for seed in range(8):
        env.reset(seed=seed)
        scene = env._episodes._scenarios
        label = next(s.label for s in scene._loaded.values() if s.recording is env.recording)
        meta, recording = load_scene(builtin_scenes_dir() / label.removeprefix("scene "))
        assert set(int(i) for i in env.agent_ids) <= set(meta.agent_ids)
        assert env.frames.first == scene_window(recording, meta.agent_ids)[0]
        seen.add(label)
    assert len(seen) > 3


def test_a_snapshot_belongs_to_its_episode(two_recordings):
    env = envs.parallel_env(data_dir=str(two_recordings), recording="all", max_agents=4, duration=4.0)
    env.reset(seed=0)
    snapshot = env.clone()
    env.restore(snapshot)
    env.reset(seed=1)
    with pytest.raises(ConfigError, match="in this episode"):
        env.restore(snapshot)


def test_drawn_episodes_pass_the_api_test_and_run_under_supersuit(two_recordings):
    parallel_api_test(envs.parallel_env(data_dir=str(two_recordings), recording="all", max_agents=4, duration=2.0),
                      num_cycles=30)
    env = envs.parallel_env(data_dir=str(two_recordings), recording="all", max_agents=4, fixed_agents=True,
                            duration=2.0)
    vector = supersuit.concat_vec_envs_v1(supersuit.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0,
                                          base_class="gymnasium")
    observations, _ = vector.reset(seed=0)
    assert observations.shape == (4, *env.observation_space("agent_0").shape)
    space = env.action_space("agent_0")
    episodes = set()
    for _ in range(4 * env.frames.steps):
        observations, rewards, terminations, truncations, infos = vector.step(np.array([space.sample() for _ in SLOTS]))
        assert observations.shape[0] == rewards.shape[0] == 4
        episodes.add(tuple(info.get("track_id") for info in infos))
    assert len(episodes) >= 3                                 # each end resets into a newly drawn episode


def test_windows_without_a_vehicle_are_drawn_again_and_a_fixed_one_is_refused():
    """One car in frames 1..60, another in 150..249: one-second windows starting in between hold no vehicle."""
    road = highd_road_map((7.5, 11.25, 15.0, 18.75), (20.25, 24.75, 28.5, 32.25), x_range=(-100.0, 900.0))
    tracks = []
    for track_id, first, frames in ((1, 1, 60), (2, 150, 100)):
        t = np.arange(frames) * 0.04
        tracks.append(Track(id=track_id, frames=np.arange(first, first + frames),
                            position=np.column_stack([20.0 * t, np.full(frames, -26.6)]), heading=np.zeros(frames),
                            velocity=np.tile([20.0, 0.0], (frames, 1)), acceleration=np.zeros((frames, 2)),
                            length=4.5, width=1.9, vehicle_class="car", driving_direction=2,
                            lane_ids=np.full(frames, 7)))
    recording = Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1), tracks, road)
    env = envs.parallel_env(recording=recording, agent_mode="replay", max_agents=1, duration=1.0)
    for seed in range(20):
        _, first, ids = episode(env, seed=seed)
        assert ids and not 65 <= first <= 115                  # never a window between the two cars
    with pytest.raises(ConfigError, match="no vehicle can be an agent in the drawn episode"):
        env.reset(options={"start_frame": 90})
