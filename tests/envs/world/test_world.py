"""Tests of the World: construction, recorded playback, interventions, cloning, batching, outcomes, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simcars.envs import Action, BodyMode, World, WorldConfig
from simcars.envs.world.state import REAL_FIELDS
from simcars.replay import ConfigError, Recording, RecordingMeta, SceneError, Track
from simcars.replay.highd_map import highd_road_map

UPPER = (7.5, 11.25, 15.0, 18.75)
LOWER = (20.25, 24.75, 28.5, 32.25)
#: y-up centre lines of our lanes 6, 7, 8 (the lower carriageway, driving towards +x)
CENTRE = {6: -22.5, 7: -26.625, 8: -30.375}


def track(track_id, x0, lane, speed, first=1, last=200, y_of_frame=None, length=4.5, width=1.9):
    frames = np.arange(first, last + 1)
    t = (frames - first) * 0.04
    y = np.full(len(frames), CENTRE[lane]) if y_of_frame is None else np.array([y_of_frame(f) for f in frames])
    position = np.column_stack([x0 + speed * t, y])
    velocity = np.column_stack([np.full(len(frames), speed), np.gradient(y, 0.04) if len(y) > 1 else [0.0]])
    heading = np.arctan2(velocity[:, 1], velocity[:, 0])
    return Track(track_id, frames, position, heading, velocity, np.zeros((len(frames), 2)), length, width, "car",
                 2, np.full(len(frames), lane))


def recording(*tracks) -> Recording:
    road = highd_road_map(UPPER, LOWER, x_range=(-200.0, 2000.0))
    return Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1), tracks, road)


@pytest.fixture
def traffic():
    return recording(track(1, 100.0, 7, 25.0), track(2, 60.0, 7, 27.0), track(3, 80.0, 8, 30.0),
                     track(4, 0.0, 6, 20.0, first=50, last=150))


def snapshot(world):
    s = world.state
    return s.frame, s.real.copy(), s.ints.copy(), s.lanes.copy()


def assert_same_state(a, b):
    assert a[0] == b[0]
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------------------------------------ construction


def test_world_from_recording_has_every_body_recorded_or_absent(traffic):
    world = World.from_recording(traffic, 10)
    assert world.batch_size == 1 and world.num_bodies == 4 and list(world.body_ids) == [1, 2, 3, 4]
    assert list(world.modes[0]) == [BodyMode.RECORDED] * 3 + [BodyMode.ABSENT]
    np.testing.assert_array_equal(world.positions[0, 0], traffic.track(1).position[9])
    assert world.state.headway[0, 1] == pytest.approx(100.0 + 9 * 0.04 * 25 - 60.0 - 9 * 0.04 * 27)
    world.rollout(45)
    assert world.modes[0, 3] == BodyMode.RECORDED and world.frame == 55
    only = World.from_recording(traffic, 10, body_ids=[3, 1])
    assert list(only.body_ids) == [3, 1]


def test_recorded_bodies_follow_their_log_exactly(traffic):
    world = World.from_recording(traffic, 2)
    world.rollout(100)
    for n, track_id in enumerate(world.body_ids):
        log = traffic.track(int(track_id))
        row = world.frame - log.first_frame
        np.testing.assert_array_equal(world.positions[0, n], log.position[row])
        assert world.headings[0, n] == log.heading[row]


def test_construction_errors_name_the_bad_value(traffic):
    with pytest.raises(SceneError, match="frame 900"):
        World.from_recording(traffic, 900)
    with pytest.raises(SceneError, match="track 42"):
        World.from_recording(traffic, 10, body_ids=[1, 42])
    with pytest.raises(ConfigError, match="distinct"):
        World.from_recording(traffic, 10, body_ids=[1, 1])
    with pytest.raises(SceneError, match="last_frame 5"):
        World.from_recording(traffic, 10, last_frame=5)
    with pytest.raises(ConfigError, match="integer"):
        World.from_recording(traffic, 10.5)


def test_config_lists_every_option_and_rejects_bad_ones():
    assert WorldConfig().unwrap_heading and WorldConfig().follow_successors and WorldConfig().exact_contact
    reference = WorldConfig.reference()
    assert not reference.unwrap_heading and reference.causing_min_torque == -163.0 and reference.trig_table
    assert reference.replace(trig_table=False).trig_table is False
    with pytest.raises(ConfigError, match="unknown WorldConfig option"):
        WorldConfig().replace(speed=3)
    with pytest.raises(ConfigError, match="contact_model"):
        WorldConfig(contact_model="bounce")
    with pytest.raises(ConfigError, match="min_torque"):
        WorldConfig(min_torque=math.nan)


# ------------------------------------------------------------------------------------------------ interventions


def test_first_simulated_step_reproduces_the_record_then_the_controller_acts(traffic):
    world = World.from_recording(traffic, 20)
    world.do(1, Action(speed=15.0, speed_frame=20 + 125, lane=7, lane_frame=20), 20)
    assert world.modes[0, 0] == BodyMode.CONTROLLED
    world.step()
    log = traffic.track(1)
    np.testing.assert_allclose(world.positions[0, 0], log.position[20], rtol=0, atol=1e-9)
    assert np.isnan(world.state.torque[0, 0])
    world.step()
    assert world.state.torque[0, 0] < 0 and world.longitudinal_speeds[0, 0] < 25.0 - 0.03
    assert world.positions[0, 0, 0] < log.position[21, 0]


def test_a_scheduled_intervention_follows_the_log_until_its_frame(traffic):
    world = World.from_recording(traffic, 20)
    world.do(1, Action(5.0, 60), 30)
    assert world.modes[0, 0] == BodyMode.RECORDED
    world.rollout(10)
    np.testing.assert_array_equal(world.positions[0, 0], traffic.track(1).position[29])
    assert world.modes[0, 0] == BodyMode.CONTROLLED
    world.rollout(5)
    assert world.longitudinal_speeds[0, 0] < 24.0


def test_a_running_simulation_takes_a_new_action_at_the_current_frame(traffic):
    world = World.from_recording(traffic, 20)
    world.do(1, Action(15.0, 100), 20)
    world.rollout(10)
    before = world.positions.copy()
    world.do(1, Action(35.0, 100), 30)
    assert world.state.sim_start[0, 0] == 20                     # still the same simulation
    np.testing.assert_array_equal(world.positions, before)
    world.rollout(10)
    assert world.state.torque[0, 0] > 0
    with pytest.raises(SceneError, match="already simulated"):
        world.do(1, Action(15.0, 100), 45)


def test_controlled_bodies_outlive_the_data(traffic):
    world = World.from_recording(traffic, 190)
    world.do(3, Action(30.0, 190), 190)
    outcome = world.rollout(20)
    assert list(world.body_ids) == [1, 2, 3] and list(outcome.present[0]) == [False, False, True]
    assert outcome.final_speed[0, 2] == pytest.approx(30.0, abs=0.1) and np.isnan(outcome.final_speed[0, 0])


def test_causing_body_gets_the_configured_lower_torque_clamp(traffic):
    for config, floor in ((WorldConfig.reference(), -163.0), (WorldConfig(), -3260.0)):
        world = World.from_recording(traffic, 20, config=config)
        world.do(2, Action(0.0, 20), 20, causing=True)
        world.do(1, Action(0.0, 20), 20)
        world.rollout(3)
        assert world.state.torque[0, 1] == floor and world.state.torque[0, 0] == -3260.0


@pytest.mark.parametrize("start, action, frame, error, text", [
    (1, Action(20.0, 50), 1, SceneError, "frames 2..199"),     # first frame: no recorded acceleration
    (10, Action(20.0, 50), 200, SceneError, "frames 2..199"),  # last frame
    (10, Action(20.0, 50), 5, SceneError, "frame 5: the world is already at frame 10"),
    (10, Action(math.nan, 50), 10, ConfigError, "nan"),
    (10, Action(-1.0, 50), 10, ConfigError, "-1.0"),
    (10, Action(math.inf, 50), 10, ConfigError, "inf"),
    (10, Action(20.0, 50, lane=5), 10, ConfigError, "lane goal 5"),
    (10, Action(20.0, math.nan), 10, ConfigError, "speed goal frame"),
    (10, Action(np.array([20.0, 21.0]), 50), 10, ConfigError, "array of 1 values"),
    (10, Action("fast", 50), 10, ConfigError, "speed goal"),
])
def test_bad_interventions_raise_typed_errors_naming_the_value(traffic, start, action, frame, error, text):
    world = World.from_recording(traffic, start)
    with pytest.raises(error, match=text):
        world.do(1, action, frame)


def test_bad_body_or_world_selection(traffic):
    world = World.from_recording(traffic, 10).clone(3)
    with pytest.raises(SceneError, match="body 99"):
        world.do(99, Action(20.0, 50), 10)
    with pytest.raises(SceneError, match="body 4 cannot be simulated from frame 10"):
        world.do(4, Action(20.0, 50), 10)                        # not yet recorded at frame 10
    with pytest.raises(ConfigError, match="worlds"):
        world.do(1, Action(20.0, 50), 10, worlds=[5])
    with pytest.raises(ConfigError, match="twice"):
        world.do(1, Action(20.0, 50), 10, worlds=[0, 0])
    with pytest.raises(ConfigError, match="clone count"):
        world.clone(0)


# ------------------------------------------------------------------------------------------------ batching


def test_clones_are_independent(traffic):
    original = World.from_recording(traffic, 20)
    original.do(2, Action(10.0, 80), 20)
    before = snapshot(original)
    clones = original.clone(4)
    assert clones.batch_size == 4 and clones.recording is original.recording
    assert clones.recorded is original.recorded and clones.params is original.params
    clones.do(1, Action(np.array([0.0, 10.0, 20.0, 30.0]), 80), 20)
    clones.rollout(30)
    assert_same_state(snapshot(original), before)
    frozen = snapshot(clones)
    original.rollout(30)
    assert_same_state(snapshot(clones), frozen)
    assert not np.array_equal(clones.positions[0], clones.positions[3])
    sub = clones.select([3, 1])
    np.testing.assert_array_equal(sub.positions, clones.positions[[3, 1]])


def test_batched_rollout_equals_one_by_one(traffic):
    speeds = np.array([0.0, 12.5, 25.0, 37.5, 45.0])
    lanes = np.array([6, 7, 8, 7, 6])
    goal = 20 + np.array([0.0, 62.5, 125.0, 62.5, 0.0])
    batch = World.from_recording(traffic, 20).clone(len(speeds))
    batch.do(2, Action(speeds, goal, lanes, 20), 20)
    batched = batch.rollout(60)
    for k in range(len(speeds)):
        single = World.from_recording(traffic, 20)
        single.do(2, Action(float(speeds[k]), float(goal[k]), int(lanes[k]), 20), 20)
        alone = single.rollout(60)
        np.testing.assert_array_equal(single.state.real[:, 0], batch.state.real[:, k])
        for field in ("lane_transitions", "final_speed", "dist_headway", "max_env_force", "action_done"):
            np.testing.assert_array_equal(getattr(alone, field)[0], getattr(batched, field)[k])


def test_per_world_intervention_on_selected_worlds(traffic):
    world = World.from_recording(traffic, 20).clone(4)
    world.do(1, Action(np.array([5.0, 40.0]), 80), 20, worlds=[1, 3])
    world.rollout(20)
    assert list(world.modes[:, 0]) == [BodyMode.RECORDED, BodyMode.CONTROLLED] * 2
    np.testing.assert_array_equal(world.positions[0], world.positions[2])
    assert world.longitudinal_speeds[1, 0] < 25.0 < world.longitudinal_speeds[3, 0]


def test_replayed_bodies_give_the_simulation_of_a_world_holding_them():
    # a crash (controlled follower into a recorded leader), a lane change past a recorded car, a scheduled start,
    # a replayed body entering late and one far away
    traffic = recording(track(1, 100.0, 7, 10.0), track(2, 80.0, 7, 25.0), track(3, 85.0, 8, 24.0),
                        track(4, 20.0, 6, 30.0, first=10), track(5, 300.0, 6, 20.0), track(6, 40.0, 8, 26.0, first=30))
    worlds = []
    for state_ids, replayed in (((1, 2, 3, 4, 5, 6), None), ((2, 4), (1, 3, 5, 6))):
        world = World.from_recording(traffic, 12, state_ids, replayed=replayed).clone(3)
        world.do(2, Action(np.array([25.0, 10.0, 30.0]), 40, np.array([7, 8, 7]), 12), 12)
        world.do(4, Action(30.0, 40, 7, 12), 20, worlds=[1, 2])
        worlds.append(world)
    full, light = worlds
    for _ in range(60):
        for world in worlds:
            world.step()
        columns = [1, 3]                                                # bodies 2 and 4 of the full World
        controlled = full.modes[:, columns] == BodyMode.CONTROLLED
        np.testing.assert_array_equal(light.modes == BodyMode.CONTROLLED, controlled)
        for name in ("px", "py", "vx", "vy", "heading", "env_fx", "env_fy", "env_torque", "max_env_force"):
            a, b = getattr(full.state, name)[:, columns], getattr(light.state, name)
            np.testing.assert_array_equal(a[controlled], b[controlled], err_msg=name)
    assert full.state.max_env_force[0, 1] > 1e4                       # the crash happened
    for field in ("lane_transitions", "final_speed", "dist_headway", "max_env_force", "action_done", "present"):
        a, b = getattr(full.outcome([2, 4]), field), getattr(light.outcome([2, 4]), field)
        np.testing.assert_array_equal(a[controlled], b[controlled], err_msg=field)
    # the headway of a recorded body of the state counts the replayed ones too
    np.testing.assert_array_equal(full.outcome([4]).dist_headway[0], light.outcome([4]).dist_headway[0])
    assert np.isnan(light.state.headway).all() and (light.state.env_fx[~controlled] == 0.0).all()
    with pytest.raises(ConfigError, match="replayed bodies must be distinct"):
        World.from_recording(traffic, 12, (2, 4), replayed=(1, 4))


def test_rollouts_are_deterministic(traffic):
    def run():
        world = World.from_recording(traffic, 20).clone(3)
        world.do(2, Action(np.array([0.0, 30.0, 45.0]), 80, np.array([6, 7, 8]), 20), 20)
        world.do(3, Action(20.0, 60, 7, 20), 20)
        world.rollout(80)
        return snapshot(world)

    assert_same_state(run(), run())


# ------------------------------------------------------------------------------------------------ outcomes


def test_lane_transitions_count_from_the_start_frame_inclusive():
    crossing = track(5, 0.0, 7, 25.0, y_of_frame=lambda f: CENTRE[7] if f < 30 else CENTRE[6])
    traffic = recording(crossing)
    world = World.from_recording(traffic, 30)                 # the change to the left lane happened into frame 30
    assert world.outcome().lane_transitions[0, 0] == 1
    world.rollout(5)
    assert world.outcome().lane_transitions[0, 0] == 1
    later = World.from_recording(traffic, 29)
    later.do(5, Action(25.0, 29), 30)
    later.rollout(1)
    assert later.outcome().lane_transitions[0, 0] == 1
    after = World.from_recording(traffic, 31)
    assert after.outcome().lane_transitions[0, 0] == 0


def test_max_env_force_excludes_the_start_frame_and_action_done(traffic):
    world = World.from_recording(traffic, 20)
    world.do(3, Action(30.0, 20, 8, 20), 20)
    assert world.outcome().max_env_force[0, 2] == 0.0
    world.step()
    drag = 0.5 * 1.2578 * 30.0**2 * 0.631
    assert world.outcome().max_env_force[0, 2] == pytest.approx(drag)
    outcome = world.rollout(30, body_ids=[3, 1])
    assert list(outcome.body_ids) == [3, 1]
    assert outcome.action_done[0, 0] and not outcome.action_done[0, 1]     # body 1 has no action
    assert outcome.dist_headway[0, 0] == 100.0


def test_rear_end_collision_pushes_the_controlled_follower_back():
    leader = track(1, 100.0, 7, 10.0)
    follower = track(2, 90.0, 7, 25.0, width=2.0)
    traffic = recording(leader, follower)
    for model in ("penetration", "corner"):
        world = World.from_recording(traffic, 2, config=WorldConfig(contact_model=model))
        world.do(2, Action(25.0, 2), 2)
        forces = []
        for _ in range(40):
            world.step()
            forces.append(world.state.env_fx[0, 1])
        assert min(forces) < -1e4 if model == "penetration" else min(forces) > -1e3
    # the recorded leader is unaffected (it follows its log and does not react, as in the reference); the
    # follower loses most of its closing speed in the first contact step
    world = World.from_recording(traffic, 2)
    world.do(2, Action(25.0, 2), 2)
    speeds = []
    while world.state.max_env_force[0, 1] < 1e4:
        speeds.append(world.longitudinal_speeds[0, 1])
        world.step()
    world.step()
    assert speeds[-1] - world.longitudinal_speeds[0, 1] > 3.0
    world.rollout(20)
    np.testing.assert_array_equal(world.positions[0, 0], leader.position[world.frame - 1])


def test_contact_force_is_the_inelastic_exchange_with_the_other_body():
    leader = track(1, 106.6, 7, 10.0)           # 0.3 m overlap with the follower at frame 5, same boxes and lane
    follower = track(2, 100.0, 7, 25.0)
    world = World.from_recording(recording(leader, follower), 5)
    s = world.state
    velocities = world.velocities[0]
    mass = world.params.mass
    drag = -0.5 * 1.2578 * 0.631 * np.abs(velocities[:, 0]) * velocities[:, 0]
    common = (mass[0] * velocities[0, 0] + mass[1] * velocities[1, 0]) / mass.sum()
    expected = mass * (common - velocities[:, 0]) / 0.04
    np.testing.assert_allclose(s.env_fx[0] - drag, expected, rtol=1e-12)
    np.testing.assert_allclose(s.env_fy[0], 0.0, atol=1e-9)
    assert (s.env_fx[0] - drag).sum() == pytest.approx(0.0, abs=1e-6)     # momentum is exchanged, not created


def test_state_fields_are_documented_views():
    assert len(set(REAL_FIELDS)) == len(REAL_FIELDS)
    world = World.from_recording(recording(track(1, 0.0, 7, 20.0)), 5)
    world.state.px[0, 0] = 12.5
    assert world.positions[0, 0, 0] == 12.5
    assert "1 worlds x 1 bodies" in repr(world)


def test_lanes_containing_reads_the_lane_state(traffic):
    world = World.from_recording(traffic, 10).clone(2)
    assert world.lanes_containing(1) == (7,) and world.lanes_containing(3, world=1) == (8,)
    assert world.state.lanes.shape == (2, 4, len(world.lane_index.ids))
    assert world.lanes_containing(4) == ()                   # absent bodies are in no lane
