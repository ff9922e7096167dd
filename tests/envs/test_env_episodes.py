"""Episode semantics of the environments: why agents leave (crash, off_road, map_exit), the per-step facts of
``infos`` and the summaries (``simcars.envs.episode_metrics``), on hand-made traffic."""

from __future__ import annotations

import numpy as np
import pytest

import simcars.envs as envs
from simcars.replay import Recording, RecordingMeta, Track
from simcars.replay.highd_map import highd_road_map

UPPER = (7.5, 11.25, 15.0, 18.75)
LOWER = (20.25, 24.75, 28.5, 32.25)
LANE_7 = -(LOWER[1] + LOWER[2]) / 2                    # the middle lane of the +x carriageway (map y, m)
X_END = 300.0                                           # the road ends here (m)


def cruising(track_id: int, x0: float, speed: float, frames: int = 200) -> Track:
    t = np.arange(frames) * 0.04
    position = np.column_stack([x0 + speed * t, np.full(frames, LANE_7)])
    return Track(id=track_id, frames=np.arange(1, frames + 1), position=position, heading=np.zeros(frames),
                 velocity=np.tile([speed, 0.0], (frames, 1)), acceleration=np.zeros((frames, 2)), length=4.5,
                 width=1.9, vehicle_class="car", driving_direction=2, lane_ids=np.full(frames, 7))


def road(*tracks: Track) -> Recording:
    return Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1), tracks,
                     highd_road_map(UPPER, LOWER, x_range=(-100.0, X_END)))


def run(env, action) -> tuple[dict, dict, dict]:
    """Step until every agent has left: the last infos, terminations and truncations of each agent."""
    env.reset()
    infos, terminations, truncations = {}, {}, {}
    while env.agents:
        _, _, term, trunc, info = env.step({agent: action(env, agent) for agent in env.agents})
        infos.update(info)
        terminations.update(term)
        truncations.update(trunc)
    return infos, terminations, truncations


def fastest(env, agent):
    return env._actions.encode(len(env.config.speed_goals) - 1, 1)


def test_a_rear_end_crash_names_the_partner_and_the_fault():
    env = envs.parallel_env(recording=road(cruising(1, 60.0, 10.0), cruising(2, 0.0, 30.0)), agents=[2],
                            background="replay", duration=7.0)
    infos, terminations, truncations = run(env, fastest)
    info = infos["vehicle_2"]
    assert info["end"] == "crash" and terminations["vehicle_2"] and not truncations["vehicle_2"]
    assert info["crashed"] and info["at_fault"] and info["collided_with"] == [1]
    assert info["summary"]["crashed"] and info["summary"]["at_fault"] and not info["summary"]["off_road"]
    assert 55.0 < info["progress_m"] < 120.0           # it drove up to the leader
    summary = env.episode_summary()
    assert summary["agents"] == 1 and summary["collision_rate"] == 1.0 and summary["off_road_rate"] == 0.0


def test_leaving_the_map_along_the_road_is_a_truncation_not_a_road_departure():
    env = envs.parallel_env(recording=road(cruising(3, 220.0, 30.0)), agents=[3], duration=7.0)
    infos, terminations, truncations = run(env, lambda e, a: e.keep_action(a))
    info = infos["vehicle_3"]
    assert info["end"] == "map_exit" and truncations["vehicle_3"] and not terminations["vehicle_3"]
    assert not info["off_road"] and not info["crashed"] and info["collided_with"] == []
    assert info["progress_m"] > X_END - 220.0 - 5.0
    assert info["summary"]["ade_m"] is not None and info["summary"]["ade_m"] < 5.0   # it kept near its log


def test_steering_off_the_side_of_the_road_terminates_off_road():
    env = envs.parallel_env(recording=road(cruising(4, 0.0, 20.0)), agents=[4], duration=7.0,
                            action_type="continuous")
    infos, terminations, _ = run(env, lambda e, a: np.array([0.0, -1.0], dtype=np.float32))
    info = infos["vehicle_4"]
    assert info["end"] == "off_road" and terminations["vehicle_4"] and info["off_road"]
    assert info["summary"]["off_road"] and env.episode_summary()["off_road_rate"] == 1.0


def test_replayed_agents_follow_their_log_and_leave_with_it():
    recording = road(cruising(5, 0.0, 20.0, frames=100), cruising(6, 100.0, 20.0))       # 6 outlives 5's log
    env = envs.parallel_env(recording=recording, agents=[5], agent_mode="replay", duration=7.0)
    infos, _, truncations = run(env, lambda e, a: e.keep_action(a))
    info = infos["vehicle_5"]
    assert info["end"] == "log_end" and truncations["vehicle_5"]
    assert info["summary"]["ade_m"] == pytest.approx(0.0, abs=1e-9)
    assert info["summary"]["progress_m"] == pytest.approx(20.0 * 99 * 0.04, rel=0.05)


def test_a_replayed_vehicle_measures_its_lane_features_from_the_lane_it_is_in():
    """Vehicle 7 changes from the middle lane to the right one (−3.75 m) over frames 60..110."""
    frames = 200
    lateral = LANE_7 - 3.75 * np.clip((np.arange(frames) - 60) / 50.0, 0.0, 1.0)
    changing = cruising(7, 0.0, 20.0, frames)
    changing = Track(id=7, frames=changing.frames, position=np.column_stack([changing.position[:, 0], lateral]),
                     heading=np.zeros(frames), velocity=changing.velocity, acceleration=changing.acceleration,
                     length=4.5, width=1.9, vehicle_class="car", driving_direction=2, lane_ids=np.full(frames, 7))
    env = envs.parallel_env(recording=road(changing), agents=[7], agent_mode="replay", duration=7.0)
    env.reset()
    offset = env.observation_names.index("ego.lane_offset")
    offsets = []
    while env.agents:
        observations, *_ = env.step({agent: env.keep_action(agent) for agent in env.agents})
        offsets.extend(float(o[offset]) for o in observations.values())
    assert abs(offsets[0]) < 0.05 and abs(offsets[-1]) < 0.05        # centred in its lane before and after
    assert min(offsets) < -0.2                                         # drifting right before it crosses


def test_the_gym_ego_reports_the_same_facts():
    env = envs.SimCARSEnv(recording=road(cruising(1, 60.0, 10.0), cruising(2, 0.0, 30.0)), ego_id=2,
                          background="replay", duration=7.0)
    env.reset(seed=0, options={"start_frame": 1})
    fast = env.episode._actions.encode(len(env.config.speed_goals) - 1, 1)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(fast)
    assert terminated and info["end"] == "crash" and info["collided_with"] == [1]
    assert env.episode_summary()["collision_rate"] == 1.0
