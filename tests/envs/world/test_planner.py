"""The planner (docs/method.md, "The planner") against the reference's design matrix, and its batching and selection
rules."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from reference_data import REFERENCE

from simcars.envs.world import World, WorldConfig
from simcars.envs.world.planner import (
    Candidates,
    RewardProfile,
    candidate_grid,
    first_best,
    lane_options,
    reward_features,
    rewards,
    simulate_candidates,
)
from simcars.envs.world.state import Outcome
from simcars.replay import ConfigError, read_highd

SCENE = "scene-1-2_follows_1-2_independent"
#: Car 1, action 2 of the reference scene: t0 = 12880 ms (highD frame 323), horizon 3360 ms (84 frames).
T0_FRAME, HORIZON = 12880 // 40 + 1, 3360 // 40
#: The reference's learnt weights for that action (reward_learning_car1_action2_summary.txt).
REFERENCE_PROFILE = RewardProfile([0.085369743759879921, 0.0014161421487689726, -0.26246312467636196,
                                   -0.071630532411473047, 0.32912564792111754], 0.12972741723163231,
                              signed_lane_change=True, raw_time_headway=True)


@pytest.fixture(scope="module")
def recording():
    return read_highd(REFERENCE / "synthetic_scene", SCENE)


@pytest.fixture(scope="module")
def design():
    with open(REFERENCE / "cpp_outputs" / "reward_learning_design_car1_action2.csv") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def reference_plan(recording):
    world = World.from_recording(recording, T0_FRAME, config=WorldConfig.reference())
    options = lane_options(recording.road_map, [7])
    return simulate_candidates(world, 1, T0_FRAME, HORIZON, candidate_grid(T0_FRAME, options, lane_times=True))


def test_candidates_follow_the_reference_order(reference_plan, design):
    candidates = reference_plan.candidates
    assert lane_options(read_highd(REFERENCE / "synthetic_scene", SCENE).road_map, [7]) == (8, 7, 6)
    assert len(candidates) == len(design) == 513
    np.testing.assert_array_equal(candidates.speed, [float(r["speed_val"]) for r in design])
    np.testing.assert_allclose((candidates.speed_frame - T0_FRAME) / 25.0,
                               [float(r["speed_time_off_s"]) for r in design])
    np.testing.assert_array_equal(candidates.lane - 1, [int(r["lane_val"]) for r in design])  # reference ids = ours − 1
    np.testing.assert_allclose((candidates.lane_frame - T0_FRAME) / 25.0, [float(r["lane_time_off_s"]) for r in design])


def test_design_matrix_matches_the_reference_without_collisions(reference_plan, design):
    """Every candidate rollout without a collision (297 of 513) reproduces the reference's outcome and metrics to
    1e-9. Colliding candidates differ: the reference's contact geometry has defects that cannot be replicated
    (docs/deviations.md, "Contacts": an out-of-bounds fourth edge, mixed corner indices), and a crash is chaotic."""
    reference_force = np.array([float(r["max_env_force_mag"]) for r in design])
    calm = reference_force <= 1000.0
    assert calm.sum() == 297
    outcome = reference_plan.outcome
    for ours, column in ((outcome.final_speed, "final_speed"), (outcome.dist_headway, "dist_headway"),
                         (outcome.max_env_force, "max_env_force_mag"), (outcome.lane_transitions, "lane_transitions"),
                         (outcome.action_done, "action_done")):
        theirs = np.array([float(r[column]) for r in design])
        np.testing.assert_allclose(np.asarray(ours[0], dtype=float)[calm], theirs[calm], rtol=1e-9, atol=1e-9,
                                   err_msg=column)
    metrics = np.array([[float(r[k]) for k in ("r_lt", "r_dh", "r_ms", "r_as", "r_ef")] for r in design])
    reference_metrics = reward_features(reference_plan.outcome, REFERENCE_PROFILE)
    np.testing.assert_allclose(reference_metrics[0][calm], metrics[calm], rtol=1e-9, atol=1e-12)
    changes_lane = outcome.lane_transitions[0][calm] != 0
    assert changes_lane.any()               # the reference's signed r0 differs from ours for these candidates
    lane_changes = np.abs(outcome.lane_transitions[0][calm][changes_lane])
    np.testing.assert_allclose(reference_plan.features[0][calm][changes_lane, 0], 1 / (1 + np.exp(lane_changes)))
    # Collisions are recognised as such (r4 = 0) wherever the reference saw one.
    assert np.all(reference_plan.features[0][~calm, 4] == 0.0)


def test_the_reference_weights_choose_the_reference_action(reference_plan):
    values = rewards(reward_features(reference_plan.outcome, REFERENCE_PROFILE)[0], REFERENCE_PROFILE)
    best = int(first_best(values))
    assert best == 186 and values[best] == pytest.approx(0.3456300852716061, abs=1e-12)
    action = reference_plan.candidates.action(best)
    assert (action.speed, action.lane, (action.speed_frame - 1) * 40) == (15.0, 6, 17880.0)


def test_dropping_lane_time_duplicates_keeps_the_choice(recording):
    world = World.from_recording(recording, T0_FRAME, config=WorldConfig.reference())
    plan = simulate_candidates(world, 1, T0_FRAME, HORIZON, profile=REFERENCE_PROFILE)
    assert len(plan.candidates) == 171
    action = plan.best_action()
    assert (action.speed, action.lane, action.speed_frame) == (15.0, 6, T0_FRAME + 125)
    assert world.frame == T0_FRAME  # planning never moves the input world


def test_batched_worlds_plan_independently_and_identically(recording):
    world = World.from_recording(recording, T0_FRAME)
    single = simulate_candidates(world, 1, T0_FRAME, 20, profile=REFERENCE_PROFILE)
    double = simulate_candidates(world.clone(2), 1, T0_FRAME, 20, profile=REFERENCE_PROFILE)
    assert double.rewards.shape == (2, len(single.candidates))
    np.testing.assert_array_equal(double.rewards[0], single.rewards[0])
    np.testing.assert_array_equal(double.rewards[1], single.rewards[0])
    assert double.best.tolist() == [single.best[0]] * 2


def test_reward_metrics_on_a_constructed_outcome():
    outcome = Outcome(lane_transitions=np.array([0, 1, -1, 0]), final_speed=np.array([31.3, 20.0, 0.0, 10.0]),
                      dist_headway=np.array([100.0, 20.0, 5.0, 100.0]),
                      max_env_force=np.array([300.0, 1000.0, 1000.1, 0.0]),
                      action_done=np.ones(4, dtype=bool), present=np.ones(4, dtype=bool), body_ids=np.array([1]),
                      frame=0)
    r = reward_features(outcome)
    np.testing.assert_allclose(r[:, 0], [0.5, 1 / (1 + np.e), 1 / (1 + np.e), 0.5])       # any change costs
    signed = reward_features(outcome, RewardProfile(signed_lane_change=True))
    np.testing.assert_allclose(signed[:, 0], [0.5, 1 / (1 + np.e), 1 / (1 + np.exp(-1)), 0.5])   # right pays
    np.testing.assert_array_equal(signed[:, 1:], r[:, 1:])
    np.testing.assert_allclose(r[:, 1], [1.0, 0.5, 1.0, 1.0])            # fs = 0 → +inf → capped at 1
    np.testing.assert_allclose(r[:, 2], np.exp(0.05 * (np.array([31.3, 20.0, 0.0, 10.0]) - 31.3)))
    np.testing.assert_allclose(r[:, 3], np.exp(-0.05 * np.array([31.3, 20.0, 0.0, 10.0])))
    np.testing.assert_array_equal(r[:, 4], [1.0, 1.0, 0.0, 1.0])
    rolling = Outcome(lane_transitions=np.zeros(2, dtype=np.int64), final_speed=np.array([-0.5, 0.05]),
                      dist_headway=np.array([5.0, 0.1]), max_env_force=np.zeros(2), action_done=np.ones(2, dtype=bool),
                      present=np.ones(2, dtype=bool), body_ids=np.array([1]), frame=0)
    np.testing.assert_allclose(reward_features(rolling)[:, 1], [1.0, 0.5])     # at least 0.1 m/s: 5 m → 25 s
    raw = reward_features(rolling, RewardProfile(raw_time_headway=True))[:, 1]
    np.testing.assert_allclose(raw, [-5.0, 1.0])                              # the reference: negative headway


def test_first_strict_argmax_breaks_ties_by_order_and_skips_nan():
    assert first_best(np.array([0.1, 0.3, 0.3, 0.2])) == 1
    assert first_best(np.array([np.nan, 0.2, 0.2])) == 1
    assert first_best(np.array([[1.0, 2.0], [3.0, 3.0]])).tolist() == [1, 0]


def test_bad_planner_input(recording):
    world = World.from_recording(recording, T0_FRAME)
    with pytest.raises(ConfigError, match="not at the planning frame"):
        simulate_candidates(world, 1, T0_FRAME + 1, 10)
    with pytest.raises(ConfigError, match="at least one frame"):
        simulate_candidates(world, 1, T0_FRAME, 0)
    with pytest.raises(ConfigError, match="no lane options"):
        candidate_grid(T0_FRAME, [])
    with pytest.raises(ConfigError, match="5 finite weights"):
        RewardProfile([1.0, 2.0])
    assert isinstance(candidate_grid(1, [2]), Candidates) and len(candidate_grid(1, [2])) == 57
