"""Who drove into whom, and the reflexes of a causing car: the fault rule of contacts, ``right_of_way``, gap keeping,
scheduled actions and continued logs (``simcars.envs``)."""

from __future__ import annotations

import numpy as np
import pytest
from test_world import recording, track

from simcars.envs import Action, World, WorldConfig
from simcars.envs.world.contacts import at_fault
from simcars.envs.world.controller import GAP_DECEL, GAP_REACTION, GAP_STANDSTILL, safe_speed
from simcars.envs.world.kernels import gap_speed_limits
from simcars.envs.world.planner import RewardProfile, reward_features
from simcars.envs.world.recorded import recorded_states, tracks_in_window
from simcars.replay import ConfigError


def _fault(n, a_p, a_v, o_p, o_v):
    return bool(at_fault(np.array([n[0]]), np.array([n[1]]), *(np.array([x]) for x in (*a_p, *a_v, *o_p, *o_v)))[0])


@pytest.mark.parametrize("sign", [1.0, -1.0])               # the contact direction's sign does not matter
def test_the_follower_of_a_rear_end_collision_is_at_fault(sign):
    n = (sign, 0.0)
    follower, leader = ((0.0, 0.0), (25.0, 0.0)), ((4.0, 0.0), (15.0, 0.0))
    assert _fault(n, *follower, *leader) and not _fault(n, *leader, *follower)


def test_a_side_swipe_is_the_fault_of_the_car_moving_sideways_and_separating_cars_are_nobodys():
    n = (0.0, 1.0)
    drifting, straight = ((0.0, 0.0), (20.0, 1.0)), ((0.0, 1.8), (20.0, 0.0))
    assert _fault(n, *drifting, *straight) and not _fault(n, *straight, *drifting)
    # a car that passed through another and now drives away from it: neither is at fault
    ahead, behind = ((3.0, 0.0), (25.0, 0.0)), ((0.0, 0.0), (15.0, 0.0))
    assert not _fault((1.0, 0.0), *behind, *ahead) and not _fault((1.0, 0.0), *ahead, *behind)


@pytest.fixture
def braking_in_front():
    """Car 1 (controlled) brakes hard 10 m in front of car 2 (recorded at 27 m/s, it does not react)."""
    return recording(track(1, 110.0, 7, 27.0), track(2, 100.0, 7, 27.0))


@pytest.mark.parametrize("right_of_way", [False, True])
def test_right_of_way_spares_a_car_rear_ended_by_a_recorded_follower(braking_in_front, right_of_way):
    world = World.from_recording(braking_in_front, 10)
    world.do(1, Action(0.0, 10), 10, right_of_way=right_of_way)
    speeds = []
    for _ in range(75):
        world.step()
        speeds.append(world.longitudinal_speeds[0, 0])
    outcome = world.outcome([1])
    assert outcome.max_fault_force[0, 0] < 1000.0 < outcome.max_env_force[0, 0] or right_of_way
    if right_of_way:                       # not pushed: it brakes as asked, and its F_env is its own (drag only)
        assert outcome.max_env_force[0, 0] == outcome.max_fault_force[0, 0] < 1000.0
        assert np.all(np.diff(speeds) <= 1e-9)
    else:                                  # pushed forwards by the follower running into it
        assert np.any(np.diff(speeds) > 1.0)


def test_the_collision_metric_can_count_only_the_collisions_a_car_is_at_fault_for(braking_in_front):
    world = World.from_recording(braking_in_front, 10)
    world.do(1, Action(0.0, 10), 10)
    outcome = world.rollout(75, [1])
    every, at_fault_only = (reward_features(outcome, RewardProfile(at_fault_collisions=flag))[0, 0, 4]
                            for flag in (False, True))
    assert (every, at_fault_only) == (0.0, 1.0)
    recorded = type(outcome)(*(getattr(outcome, f) for f in ("lane_transitions", "final_speed", "dist_headway",
                                                            "max_env_force", "action_done", "present")),
                             body_ids=outcome.body_ids, frame=outcome.frame)
    with pytest.raises(ConfigError, match="max_fault_force"):
        reward_features(recorded, RewardProfile(at_fault_collisions=True))


def test_the_safe_speed_kernel_is_the_controller_equation():
    rng = np.random.default_rng(3)
    count = 200
    px, py = rng.uniform(0, 60, (1, count)), rng.uniform(-2, 2, (1, count))
    heading = rng.normal(0, 0.05, (1, count))
    vx, vy = rng.uniform(0, 35, (1, count)), rng.normal(0, 0.5, (1, count))
    half_length, half_width = np.full(count, 2.25), np.full(count, 0.95)
    present = np.ones((1, count), dtype=bool)
    bodies = np.arange(0, count, 7)
    empty = np.zeros(0)
    limits = gap_speed_limits(np.zeros(len(bodies), dtype=np.int64), bodies, px, py, np.cos(heading),
                              np.sin(heading), vx, vy, present, half_length, half_width, empty, empty, empty, empty,
                              empty, empty, 100.0, GAP_DECEL, GAP_REACTION, GAP_STANDSTILL)
    for limit, i in zip(limits, bodies):
        c, s = np.cos(heading[0, i]), np.sin(heading[0, i])
        dx, dy = px[0] - px[0, i], py[0] - py[0, i]
        along = c * dx + s * dy
        ahead = (along > 0) & (along <= 100) & (dx * dx + dy * dy < along * along + 1.9 ** 2)
        ahead[i] = False
        expected = safe_speed(along - 4.5, vx[0] * c + vy[0] * s)[ahead].min() if ahead.any() else np.inf
        assert limit == pytest.approx(expected, rel=1e-12)
    assert safe_speed(2.5, 0.0) == 0.0 and safe_speed(50.0, 20.0) > 20.0


@pytest.mark.parametrize("keeps_gap", [False, True])
def test_a_causing_car_keeping_its_gap_does_not_run_into_its_braking_leader(keeps_gap):
    """Car 2 holds 27 m/s behind car 1, which brakes to a stop in 6 s (4.5 m/s², the gap keeping's b): blind (the
    reference) it crashes; keeping its gap it slows behind car 1 and stops short of it."""
    rec = recording(track(1, 140.0, 7, 27.0, last=300), track(2, 100.0, 7, 27.0, last=300))
    world = World.from_recording(rec, 10, config=WorldConfig(causing_keeps_gap=keeps_gap))
    world.do(1, Action(0.0, 160), 10)
    world.do(2, Action(27.0, 10), 10, causing=True)
    crashed = False
    for _ in range(250):
        world.step()
        crashed |= np.hypot(world.state.env_fx[0, 1], world.state.env_fy[0, 1]) > 1000.0
    assert crashed != keeps_gap
    if keeps_gap:
        gap = world.positions[0, 0, 0] - world.positions[0, 1, 0] - 4.5
        assert gap > 1.0 and abs(world.longitudinal_speeds[0, 1]) < 1.0


def test_scheduled_actions_switch_the_goals_in_every_world_cloned_later():
    rec = recording(track(1, 100.0, 7, 25.0, last=300))
    world = World.from_recording(rec, 10)
    world.do(1, Action(25.0, 10, 7, 10), 10, then=[(60, Action(15.0, 60, 7, 60)), (120, Action(30.0, 150, 6, 120))])
    world.rollout(40)
    clone = world.clone(2)
    clone.rollout(30)
    assert list(clone.state.speed_goal[:, 0]) == [15.0, 15.0]
    clone.rollout(40)                                   # at frame 120: its step has not begun
    assert list(clone.state.speed_goal[:, 0]) == [15.0, 15.0]
    clone.step()
    assert list(clone.state.speed_goal[:, 0]) == [30.0, 30.0]
    assert list(clone.state.speed_goal_frame[:, 0]) == [150.0] * 2
    assert clone.lanes_containing(1) in ((6,), (6, 7), (7,))
    with pytest.raises(ConfigError, match="ascending"):
        world.do(1, Action(25.0, 50), 50, then=[(40, Action(15.0, 60))])
    with pytest.raises(ConfigError, match="not a lane"):
        world.do(1, Action(25.0, 50), 50, then=[(70, Action(15.0, 60, 99))])


def test_a_continued_log_drives_on_at_its_last_velocity():
    rec = recording(track(1, 100.0, 7, 25.0, last=100), track(2, 50.0, 7, 25.0, last=300))
    states = recorded_states(rec, list(rec.tracks.values()), 90, 140, continue_logs=True)
    x = states.field("px")[:, 0]
    assert states.present[:, 0].all() and not states.accel_valid[11:, 0].any()
    np.testing.assert_allclose(np.diff(x[10:]), 25.0 * 0.04, atol=1e-9)
    assert not recorded_states(rec, list(rec.tracks.values()), 90, 140).present[20:, 0].any()
    # a window starting after the log's end holds the continued vehicle while it is near the road map
    assert [t.id for t in tracks_in_window(rec, 150, 160, continue_logs=True)] == [1, 2]
    assert [t.id for t in tracks_in_window(rec, 150, 160)] == [2]
    later = World.from_recording(rec, 150, last_frame=160, config=WorldConfig(continue_logs=True))
    earlier = World.from_recording(rec, 95, last_frame=160, config=WorldConfig(continue_logs=True))
    earlier.rollout(55)
    np.testing.assert_allclose(later.positions[0, 0], earlier.positions[0, 0], atol=1e-9)
