"""The SimCARS v1 kinematic simulator (docs/simcars-v1.md, "Simulator"): its laws, lane keeping, and batched worlds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from v1_scenes import LANE_Y, ROAD, car, recording

from simcars.analysis.v1 import V1Config
from simcars.analysis.v1.goals import goal_table
from simcars.analysis.v1.kinematics import (
    KinematicState,
    kinematic_step,
    lookahead_distance,
    speed_command,
    time_to_collision,
)
from simcars.analysis.v1.scene import v1_scene
from simcars.analysis.v1.simulator import NEVER, WorldBatch, simulate
from simcars.analysis.v1.steering import LaneKeeping


def test_speed_command_divides_by_the_time_left_at_least_one_step_and_clips():
    dt = 0.04
    assert speed_command(12.0, 3.0, 1.0, 10.0, dt, 3.5, 6.56) == pytest.approx(1.0)
    assert speed_command(10.2, 0.0, 1.0, 10.0, dt, 3.5, 6.56) == pytest.approx(3.5)      # past: 0.2/0.04 = 5 → 3.5
    assert speed_command(10.1, 0.0, 1.0, 10.0, dt, 3.5, 6.56) == pytest.approx(2.5)      # gain 25 s⁻¹ near it
    assert speed_command(0.0, 0.0, 1.0, 10.0, dt, 3.5, 6.56) == pytest.approx(-6.56)


def test_lookahead_distance():
    # N = 10, dt = 0.04: τ = 0.4 s, ā = (1 + 2)/20 + 9·2/10 = 1.95 m/s²
    assert lookahead_distance(20.0, 1.0, 2.0, 10, 0.04) == pytest.approx(20.0 * 0.4 + 0.5 * 1.95 * 0.16)


def _state(**values) -> KinematicState:
    fields = dict(px=0.0, py=0.0, ux=10.0, uy=0.0, theta=0.0, omega=0.0, speed=10.0, a_prev=0.0, ax=0.0, ay=0.0)
    fields.update(values)
    return KinematicState(*(np.array([fields[k]]) for k in fields))


def test_kinematic_step_is_trapezoidal():
    state = _state()
    for _ in range(25):                                    # 1 s at a_cmd = 2 m/s², straight
        state = kinematic_step(state, np.array([2.0]), np.array([0.0]), 0.0, 0.0, 0.04)
    # the first step averages a_prev = 0 and a_cmd: 1 s at 2 m/s² minus half a step
    assert state.speed[0] == pytest.approx(10.0 + 2.0 * (1.0 - 0.02))
    assert state.py[0] == 0.0 and state.theta[0] == 0.0
    turning = kinematic_step(_state(), np.array([0.0]), np.array([0.01]), 0.0, 0.0, 0.04)
    assert turning.omega[0] == pytest.approx(0.1) and turning.theta[0] == pytest.approx(0.002)
    pushed = kinematic_step(_state(), np.array([0.0]), np.array([0.0]), -50.0, 0.0, 0.04)
    assert pushed.ux[0] == pytest.approx(10.0 - 0.5 * 50.0 * 0.04)        # half of a_ext now, half next step


def test_time_to_collision():
    # 10 m ahead, closing at 5 m/s, straight on: 2 s
    assert time_to_collision(10.0, 0.0, 5.0, 0.0, 1.8) == pytest.approx(2.0)
    # offset 1.5 m across: tan φ = 0.15 ≤ 1.8/|Δp| → |Δp|²/(Δp·Δu)
    assert time_to_collision(10.0, 1.5, 5.0, 0.0, 1.8) == pytest.approx((100 + 2.25) / 50.0)
    assert time_to_collision(10.0, 3.5, 5.0, 0.0, 1.8) == math.inf            # the next lane: passes by
    assert time_to_collision(10.0, 0.0, -5.0, 0.0, 1.8) == math.inf           # opening
    assert time_to_collision(10.0, 0.0, 0.0, 0.0, 1.8) == math.inf            # same speed


def test_lane_keeping_steers_back_to_the_lane_and_keeps_its_curvature_off_the_road():
    lanes = LaneKeeping(ROAD)
    px, py = np.array([100.0, 100.0, 100.0, 100.0]), np.array([LANE_Y + 1.0, LANE_Y - 1.0, LANE_Y, 50.0])
    kappa = lanes.curvature(px, py, np.zeros(4), np.full(4, 8.0), np.full(4, 0.3))
    assert kappa[0] < 0 < kappa[1]                         # left of the centre: turn right, and the mirror
    assert abs(kappa[2]) < 1e-12 and kappa[3] == 0.3
    heading = lanes.curvature(px[2:3], py[2:3], np.array([0.1]), np.array([8.0]), np.array([0.0]))
    assert heading[0] < 0                                  # turned left of the lane: steer right


def _scene(*tracks):
    scene = v1_scene(recording(*tracks), {t.id: np.zeros(len(t)) for t in tracks})
    return scene, goal_table(scene)


def test_a_car_simulated_with_its_own_goals_follows_its_recording():
    scene, goals = _scene(car(1, 100.0, 20.0, [(4.0, -4.0, 2.5)]), car(2, 300.0, 20.0))
    # A = car 2 (ahead, cruising), B = car 1 (braking from 20 to 10 m/s at 4 s), simulated from row 50 to 400
    batch = WorldBatch(np.array([[1, 0]]), np.array([[-1, -1]]), np.array([50]), np.array([50]), np.array([400]))
    records = simulate(scene, goals, batch)
    assert records.loss.tolist() == [[NEVER, NEVER]]
    assert records.simulated_steps == 2 * 350
    assert np.abs(records.speed[0, 50:401] - scene.speed[50:401, 0]).max() < 0.2
    assert records.speed[0, 400] == pytest.approx(10.08, abs=0.01)
    assert np.isinf(records.ttc[0]).all()                  # nobody closing in ahead of B
    assert np.isinf(records.speed[0, :50]).all() and np.isinf(records.speed[0, 401:]).all()   # not observed


def test_collisions_count_for_both_and_a_hit_replayed_car_switches_to_simulation():
    # cars 1 and 2 brake together (no contact in the recording); car 3 drives far behind. World: A = car 3,
    # B = car 2 with its braking (entry 2) removed: its initial goal, 20 m/s, stays in force and it hits car 1
    tracks = car(1, 60.0, 20.0, [(2.0, -6.0, 3.0)]), car(2, 40.0, 20.0, [(2.0, -6.0, 3.0)]), car(3, -500.0, 20.0)
    scene, goals = _scene(*tracks)
    batch = WorldBatch(np.array([[2, 1]]), np.array([[-1, 2]]), np.array([40]), np.array([40]), np.array([300]))
    hit = simulate(scene, goals, batch)
    frozen = simulate(scene, goals, batch, V1Config(collision_response=False))
    assert hit.loss[0, 0] == NEVER and hit.loss[0, 1] < 300 and frozen.loss[0, 1] == hit.loss[0, 1]
    # with the response car 1 becomes a third simulated body from the contact on; frozen, it keeps replaying
    contact = int(hit.loss[0, 1])
    assert hit.simulated_steps == frozen.simulated_steps + (300 - contact)
    # and the inelastic exchange slows car 2 down, while frozen it drives on through car 1
    assert hit.speed[0, contact + 5] < frozen.speed[0, contact + 5] - 1.0
