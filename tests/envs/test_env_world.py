"""Tests of the World additions the environments use: ``do_many``, ``remove``, ``subset`` and direct controls in
``step(torque=, steer=)``."""

from __future__ import annotations

import numpy as np
import pytest

from simcars.envs import Action, BodyMode, World
from simcars.envs.world.controller import MAX_STEER, MAX_TORQUE
from simcars.replay import ConfigError, Recording, RecordingMeta, SceneError, Track
from simcars.replay.highd_map import highd_road_map

UPPER = (7.5, 11.25, 15.0, 18.75)
LOWER = (20.25, 24.75, 28.5, 32.25)


def road_recording(count: int = 4, frames: int = 150) -> Recording:
    """``count`` cars cruising at 25–28 m/s in the lower (+x) lanes of a highD road, 30 m apart."""
    road = highd_road_map(UPPER, LOWER, x_range=(-100.0, 800.0))
    centres = [-(LOWER[k] + LOWER[k + 1]) / 2 for k in range(3)]
    tracks = []
    for n in range(count):
        speed = 25.0 + n
        t = np.arange(frames) * 0.04
        position = np.column_stack([30.0 * n + speed * t, np.full(frames, centres[n % 3])])
        tracks.append(Track(id=n + 1, frames=np.arange(1, frames + 1), position=position, heading=np.zeros(frames),
                            velocity=np.tile([speed, 0.0], (frames, 1)), acceleration=np.zeros((frames, 2)),
                            length=4.5, width=1.9, vehicle_class="car", driving_direction=2,
                            lane_ids=np.full(frames, 6 + n % 3)))
    return Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1), tracks, road)


def lane_id(world: World, body: int) -> int:
    return world.lanes_containing(body)[0]


def test_do_many_equals_do_body_by_body():
    recording = road_recording()
    one, many = World.from_recording(recording, 2), World.from_recording(recording, 2)
    goals = {1: (20.0, 30.0), 2: (30.0, 40.0), 3: (27.0, 12.5)}
    for body, (speed, offset) in goals.items():
        one.do(body, Action(speed, 2 + offset, lane_id(one, body), 2 + offset), 2)
    ids = list(goals)
    many.do_many(ids, Action(np.array([goals[i][0] for i in ids]), np.array([2 + goals[i][1] for i in ids]),
                             np.array([lane_id(many, i) for i in ids]), np.array([2 + goals[i][1] for i in ids])), 2)
    np.testing.assert_array_equal(one.state.ints, many.state.ints)
    np.testing.assert_array_equal(one.state.real, many.state.real)
    for _ in range(40):
        one.step()
        many.step()
    np.testing.assert_array_equal(one.state.real, many.state.real)
    # a new action for running bodies, again equal to do()
    one.do(1, Action(10.0, 60, None), one.frame)
    many.do_many([1], Action(np.array([10.0]), np.array([60.0]), None), many.frame)
    one.step()
    many.step()
    np.testing.assert_array_equal(one.state.real, many.state.real)


def test_do_many_errors_name_the_body():
    world = World.from_recording(road_recording(), 2)
    with pytest.raises(SceneError, match="body 2 cannot be simulated from frame 150"):
        world.do_many([1, 2], Action(np.array([20.0, 20.0]), np.array([10.0, 10.0])), np.array([3, 150]))
    with pytest.raises(ConfigError, match="speed goal of body 2"):
        world.do_many([1, 2], Action(np.array([20.0, -1.0]), np.array([10.0, 10.0])), 3)
    with pytest.raises(ConfigError, match="lane goal 99 of body 1"):
        world.do_many([1], Action(np.array([20.0]), np.array([10.0]), np.array([99])), 3)
    assert (world.modes == BodyMode.RECORDED).all()                # nothing changed by the failed calls


def test_remove_takes_a_body_out_for_good():
    world = World.from_recording(road_recording(), 2)
    world.do(1, Action(25.0, 30), 2)
    world.step()
    world.remove(2)
    world.remove(1)
    for _ in range(5):
        world.step()
    assert world.modes[0, 0] == BodyMode.ABSENT and world.modes[0, 1] == BodyMode.ABSENT
    assert not world.state.lanes[0, :2].any()
    assert world.outcome([2]).present[0, 0] == False  # noqa: E712
    with pytest.raises(SceneError, match="removed"):
        world.do(2, Action(20.0, 30), world.frame)
    assert world.modes[0, 2] == BodyMode.RECORDED                  # the others go on


def test_subset_keeps_state_and_drops_the_others():
    world = World.from_recording(road_recording(), 2)
    world.do(2, Action(30.0, 40, lane_id(world, 2)), 2)
    for _ in range(3):
        world.step()
    sub = world.subset([2, 1])
    assert list(sub.body_ids) == [2, 1] and sub.frame == world.frame
    np.testing.assert_array_equal(sub.state.real[:, :, 0], world.state.real[:, :, 1])
    np.testing.assert_array_equal(sub.params.mass, world.params.mass[[1, 0]])
    sub.step()
    world.step()
    np.testing.assert_allclose(sub.positions[0, 0], world.positions[0, 1])    # far from bodies 3, 4: same motion
    assert world.frame == sub.frame
    with pytest.raises(ConfigError):
        world.subset([1, 1])


def test_direct_controls_replace_the_controller():
    recording = road_recording(count=2)
    world = World.from_recording(recording, 2).clone(3)
    world.do(1, Action(25.0, 30), 2)
    torque = np.array([[np.nan, np.nan], [2 * MAX_TORQUE, np.nan], [-1000.0, np.nan]])
    steer = np.array([[np.nan, np.nan], [0.05, np.nan], [-2.0, np.nan]])
    for _ in range(20):
        world.step(torque, steer)
    speed = world.longitudinal_speeds[:, 0]
    assert speed[1] > speed[0] > speed[2]                          # full throttle, controller, braking
    assert world.state.torque[1, 0] == MAX_TORQUE                  # clamped
    assert world.state.steer[2, 0] == -MAX_STEER
    assert world.headings[1, 0] > 0 > world.headings[2, 0]
    plain = World.from_recording(recording, 2)
    plain.do(1, Action(25.0, 30), 2)
    for _ in range(20):
        plain.step(np.full(2, np.nan), None)
    np.testing.assert_array_equal(plain.state.real[:, 0], world.state.real[:, 0])
