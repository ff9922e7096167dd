"""The fixed-agent mode of the PettingZoo environment (``simcars.envs.fixed_agents``): every possible agent from
reset to the end, inactive ones masked, so SuperSuit's vector environments and parameter sharing run."""

from __future__ import annotations

import numpy as np
import supersuit
from pettingzoo.test import parallel_api_test

import simcars.envs as envs
from simcars.replay import Recording, RecordingMeta, Track
from simcars.replay.highd_map import highd_road_map

LANE_7 = -(24.75 + 28.5) / 2


def car(track_id: int, first: int, frames: int, x0: float = 0.0, speed: float = 20.0) -> Track:
    t = np.arange(frames) * 0.04
    return Track(id=track_id, frames=np.arange(first, first + frames),
                 position=np.column_stack([x0 + speed * t, np.full(frames, LANE_7)]), heading=np.zeros(frames),
                 velocity=np.tile([speed, 0.0], (frames, 1)), acceleration=np.zeros((frames, 2)), length=4.5,
                 width=1.9, vehicle_class="car", driving_direction=2, lane_ids=np.full(frames, 7))


def test_every_agent_from_reset_to_the_end_with_a_gap_between_them():
    """Vehicle 1 drives frames 1..60, vehicle 2 appears at frame 101: in between no agent is live."""
    road = highd_road_map((7.5, 11.25, 15.0, 18.75), (20.25, 24.75, 28.5, 32.25), x_range=(-100.0, 900.0))
    recording = Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1),
                          [car(1, 1, 60), car(2, 101, 100)], road)
    env = envs.parallel_env(recording=recording, agent_mode="replay", fixed_agents=True, duration=7.0)
    observations, infos = env.reset(seed=0)
    assert env.agents == env.possible_agents == ["vehicle_1", "vehicle_2"]
    assert infos["vehicle_1"]["active"] and not infos["vehicle_2"]["active"]
    assert not observations["vehicle_2"].any() and observations["vehicle_1"].any()
    steps, seen_gap = 0, False
    while env.agents:
        observations, rewards, terminations, truncations, infos = env.step(
            {agent: env.keep_action(agent) for agent in env.agents})
        steps += 1
        assert sorted(observations) == sorted(rewards) == ["vehicle_1", "vehicle_2"]
        for agent, info in infos.items():
            if not info["active"]:
                assert rewards[agent] == 0.0 and not observations[agent].any()
        seen_gap |= not any(info["active"] for info in infos.values())
        done = [terminations[a] or truncations[a] for a in env.possible_agents]
        assert all(done) == (not env.agents) and (any(done) == all(done))      # all done together
    assert seen_gap and steps == env.frames.steps
    assert all(truncations.values()) and not any(terminations.values())


def test_the_fixed_mode_passes_the_api_test():
    parallel_api_test(envs.parallel_env(fixed_agents=True, duration=4.0), num_cycles=30)


def test_supersuit_vector_env_and_parameter_sharing_run():
    env = envs.parallel_env(fixed_agents=True, duration=4.0)
    vector = supersuit.concat_vec_envs_v1(supersuit.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0,
                                          base_class="gymnasium")
    observations, _ = vector.reset(seed=0)
    count = len(env.possible_agents)
    assert observations.shape == (count, *env.observation_space(env.possible_agents[0]).shape)
    space = env.action_space(env.possible_agents[0])
    episodes = 0
    for _ in range(3 * env.frames.steps):
        shared = np.array([space.sample() for _ in range(count)])              # one policy for every agent
        observations, rewards, terminations, truncations, infos = vector.step(shared)
        assert observations.shape[0] == rewards.shape[0] == count
        episodes += int(np.all(terminations | truncations))
    assert episodes >= 2                                                       # it resets itself at each end
