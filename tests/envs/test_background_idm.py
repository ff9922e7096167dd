"""The ``idm`` background: IDM car following and MOBIL lane changes on hand-made highD traffic, the compiled
neighbour search against a numpy statement, determinism and the environments' API checks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import simcars.envs as envs
from simcars.envs.idm import IdmParams, Traffic, idm_acceleration, lane_changes, unsafe_changes
from simcars.envs.world import (
    INT,
    REAL,
    SPEED_HORIZON_MIN,
    BodyMode,
    idm_speed_goals,
    lane_neighbours,
    mobil_lane_changes,
    unsafe_lane_changes,
)
from simcars.replay import ConfigError, Recording, RecordingMeta, Track
from simcars.replay.highd_map import highd_road_map

UPPER = (7.5, 11.25, 15.0, 18.75)
LOWER = (20.25, 24.75, 28.5, 32.25)
LANE_7 = -(LOWER[1] + LOWER[2]) / 2                    # the middle lane of the +x carriageway (map y, m)
LANE_8 = -(LOWER[2] + LOWER[3]) / 2                    # its neighbour


def cruising(track_id: int, x0: float, speed: float, y: float = LANE_7, frames: int = 300) -> Track:
    t = np.arange(frames) * 0.04
    position = np.column_stack([x0 + speed * t, np.full(frames, y)])
    lane = 7 if y == LANE_7 else 8
    return Track(id=track_id, frames=np.arange(1, frames + 1), position=position, heading=np.zeros(frames),
                 velocity=np.tile([speed, 0.0], (frames, 1)), acceleration=np.zeros((frames, 2)), length=4.5,
                 width=1.9, vehicle_class="car", driving_direction=2, lane_ids=np.full(frames, lane))


def road(*tracks: Track) -> Recording:
    return Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1), tracks,
                     highd_road_map(UPPER, LOWER, x_range=(-100.0, 1500.0)))


def drive(recording: Recording, agent: int, seconds: float, **options) -> list[dict]:
    """Per decision step: {track id: (x, y, u, lane goal index)} of the World's present bodies."""
    env = envs.parallel_env(recording=recording, agents=[agent], background="idm", duration=seconds, **options)
    env.reset()
    history = []
    while env.agents:
        env.step({a: env.keep_action(a) for a in env.agents})
        r, it = env.world.state.real[:, 0], env.world.state.ints[:, 0]
        u = r[REAL["vx"]] * r[REAL["cos_h"]] + r[REAL["vy"]] * r[REAL["sin_h"]]
        history.append({int(b): (r[REAL["px"], c], r[REAL["py"], c], u[c], it[INT["lane_goal"], c],
                                 r[REAL["max_env_force"], c]) for c, b in enumerate(env.world.body_ids)
                        if it[INT["present"], c]})
    return history


def test_idm_formula_free_road_and_standstill():
    p = IdmParams()
    assert idm_acceleration(0.0, 30.0, np.inf, 0.0, p) == pytest.approx(p.max_accel)
    assert idm_acceleration(30.0, 30.0, np.inf, 0.0, p) == pytest.approx(0.0)
    s_star = p.standstill + 20.0 * p.time_headway + 20.0 * 5.0 / (2 * np.sqrt(p.max_accel * p.comfort_decel))
    expected = p.max_accel * (1 - (20.0 / 30.0) ** 4 - (s_star / 40.0) ** 2)
    assert idm_acceleration(20.0, 30.0, 40.0, 5.0, p) == pytest.approx(expected)
    assert idm_acceleration(20.0, 30.0, 1e9, -30.0, p) == pytest.approx(p.max_accel * (1 - (2 / 3) ** 4))
    with pytest.raises(ConfigError):
        IdmParams(time_headway=-1.0)
    with pytest.raises(ConfigError):
        envs.parallel_env(recording=road(cruising(1, 0.0, 20.0)), background="idm", idm={"nope": 1})


def test_a_follower_behind_a_slow_leader_slows_and_keeps_the_standstill_gap():
    history = drive(road(cruising(1, 60.0, 8.0), cruising(2, 0.0, 25.0), cruising(3, 500.0, 20.0, LANE_8)),
                    agent=3, seconds=11.0, idm={"politeness": 0.0, "threshold": 100.0})
    gaps = [h[1][0] - h[2][0] - 4.5 for h in history if 1 in h and 2 in h]
    speeds = [h[2][2] for h in history if 2 in h]
    assert min(gaps) >= IdmParams().standstill
    assert speeds[-1] == pytest.approx(8.0, abs=1.0)
    assert max(h[2][4] for h in history if 2 in h) < 2000.0          # no contact


def test_on_a_free_road_the_speed_approaches_the_desired_speed():
    history = drive(road(cruising(1, 0.0, 20.0), cruising(3, 900.0, 20.0, LANE_8)), agent=3, seconds=11.0,
                    idm={"desired_speed": 28.0, "max_accel": 2.0})
    speeds = np.array([h[1][2] for h in history if 1 in h])
    assert np.all(np.diff(speeds) > -0.05) and speeds[-1] > 26.0 and speeds.max() < 28.05


def test_mobil_overtakes_a_slow_leader_when_the_next_lane_is_free():
    history = drive(road(cruising(1, 45.0, 12.0, LANE_8), cruising(2, 0.0, 25.0, LANE_8),
                         cruising(3, 700.0, 20.0)), agent=3, seconds=10.0, idm={"politeness": 0.0})
    assert history[4][2][3] != history[4][1][3]         # the change began within 1 s (the leader keeps lane 8)
    assert any(abs(h[2][1] - LANE_7) < 0.5 for h in history if 2 in h)
    assert max(h[2][4] for h in history if 2 in h) < 2000.0


def test_mobil_stays_when_a_fast_vehicle_is_close_behind_in_the_next_lane():
    history = drive(road(cruising(1, 45.0, 12.0, LANE_8), cruising(2, 0.0, 25.0, LANE_8), cruising(4, -12.0, 30.0),
                         cruising(3, 700.0, 20.0)), agent=3, seconds=1.2, idm={"politeness": 0.0})
    assert all(h[2][3] == h[1][3] for h in history if 2 in h)          # no lane change began
    assert all(abs(h[2][1] - LANE_8) < 0.3 for h in history if 2 in h)


def test_the_idm_background_is_deterministic():
    recording = road(cruising(1, 45.0, 12.0), cruising(2, 0.0, 25.0), cruising(3, 700.0, 20.0, LANE_8),
                     cruising(4, -30.0, 30.0, LANE_8))
    first, second = drive(recording, 3, 4.0), drive(recording, 3, 4.0)
    assert first == second


def test_lane_neighbours_equal_a_numpy_search():
    rng = np.random.default_rng(1)
    count = 40
    px, py = rng.uniform(0, 200, count), rng.choice([0.0, 3.5, 7.0], count) + rng.normal(0, 0.5, count)
    heading = rng.normal(0, 0.05, count)
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    present = rng.random(count) < 0.9
    lane = np.round(py / 3.5).astype(np.int64)
    goal = np.where(rng.random(count) < 0.2, np.clip(lane + 1, 0, 2), lane)
    half_length, half_width = rng.uniform(2, 4, count), rng.uniform(0.8, 1.2, count)
    bodies = np.arange(count)
    for overlap in (False, True):
        got = lane_neighbours(bodies, lane, goal, overlap, px, py, cos_h, sin_h, present, lane, goal, half_length,
                              half_width, 80.0)
        dx, dy = px[None] - px[:, None], py[None] - py[:, None]
        along = cos_h[:, None] * dx + sin_h[:, None] * dy
        gap = np.abs(along) - half_length[:, None] - half_length[None]
        member = ((lane[None] == lane[:, None]) | (lane[None] == goal[:, None]) | (goal[None] == lane[:, None])
                  | (goal[None] == goal[:, None]))
        if overlap:
            width = half_width[:, None] + half_width[None]
            member = (member & (gap > 0)) | (dx * dx + dy * dy - along * along < width * width)
        valid = member & present[None] & ~np.eye(count, dtype=bool) & (np.abs(along) <= 80.0) & (along != 0)
        ahead = np.where(valid & (along > 0), along, np.inf)
        behind = np.where(valid & (along < 0), -along, np.inf)
        for key, (column, gaps) in zip((ahead, behind), ((got[0], got[1]), (got[2], got[3]))):
            expected = np.where(np.isfinite(key.min(axis=1)), key.argmin(axis=1), -1)
            np.testing.assert_array_equal(column, expected)
            np.testing.assert_allclose(gaps, np.where(expected >= 0, gap[bodies, np.maximum(expected, 0)], np.inf))


def test_compiled_idm_and_mobil_equal_the_numpy_statement():
    """Over an episode of the built-in recording with the idm background, at every decision the compiled speed goals,
    MOBIL lane changes (to either neighbour lane) and unsafe-change tests of the driven vehicles are those of
    ``envs.idm``'s numpy functions, bit for bit."""
    first = int(envs.parallel_env(background="idm").agent_ids[0])
    env = envs.parallel_env(background="idm", duration=8.0, agents=[first])
    env.reset(seed=0)
    background, compared, changes = env._background, 0, 0
    while env.agents:
        env.step({a: env.keep_action(a) for a in env.agents})
        world, p = env.world, background.params
        it = world.state.ints[:, 0]
        columns = background.vehicle_columns
        chosen = columns[(it[INT["mode"], columns] == int(BodyMode.CONTROLLED)) & (it[INT["present"], columns] == 1)]
        t = Traffic.of(world, columns, background.desired[background.rows], p.min_desired_speed)
        common = (t.px, t.py, t.cos_h, t.sin_h, t.present, t.goal, t.half_length, t.half_width, p.reach,
                  p.compiled())
        expected = np.maximum(t.speed[chosen] + t.accelerations(chosen, p) * SPEED_HORIZON_MIN, 0.0)
        real = world.state.real[:, 0]
        got = idm_speed_goals(chosen, columns, background.desired[background.rows], p.min_desired_speed,
                              real[REAL["px"]], real[REAL["py"]], real[REAL["cos_h"]], real[REAL["sin_h"]],
                              real[REAL["vx"]], real[REAL["vy"]], t.present, world.state.lanes[0], t.goal,
                              t.half_length, t.half_width, p.reach, p.compiled(), SPEED_HORIZON_MIN)
        np.testing.assert_array_equal(got.view(np.uint64), expected.view(np.uint64))
        on_lane = chosen[t.lane[chosen] >= 0]
        targets = np.stack([world.lane_index.left[t.lane[on_lane]], world.lane_index.right[t.lane[on_lane]]])
        lanes = mobil_lane_changes(on_lane, targets, t.speed, t.desired, t.lane, *common, p.politeness, p.threshold,
                                   p.safe_decel)
        np.testing.assert_array_equal(lanes, lane_changes(t, on_lane, tuple(targets), p))
        np.testing.assert_array_equal(unsafe_lane_changes(on_lane, t.speed, t.desired, t.lane, *common, p.safe_decel),
                                      unsafe_changes(t, on_lane, p))
        compared, changes = compared + len(chosen), changes + int((lanes >= 0).sum())
    assert compared > 500 and changes > 0              # dozens of driven vehicles, some of them changing lanes


def test_the_environments_pass_their_api_checks_with_the_idm_background():
    env = envs.parallel_env(background="idm", duration=2.0)
    parallel_api_test(env, num_cycles=5)
    check_env(gym.make("SimCARS-highD-v0", background="idm", duration=2.0).unwrapped, skip_render_check=True)
