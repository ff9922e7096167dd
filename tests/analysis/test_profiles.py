"""Reward-profile learning (docs/method.md, "Reward-profile learning", ``simcars.analysis.profiles``): the reference's
design matrices, targets and
weights; the deterministic solve on degenerate columns; contributions; the distances; the observed outcome."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from reference_data import REFERENCE, STEM, read_design

from simcars.analysis.observed import ObservedOutcome, RecordedTimeline
from simcars.analysis.profiles import (
    COLUMNS,
    action_distance,
    design_matrix,
    effective_action,
    fit_profile,
    learn_profile,
    outcome_distance,
    solve_profile,
)
from simcars.envs import Action, World, WorldConfig
from simcars.envs.world.extraction import ExtractionParams, extract_all
from simcars.envs.world.planner import RewardProfile, candidate_grid, first_best, lane_options, simulate_candidates
from simcars.replay import ConfigError, SceneError, read_highd

#: Car 1 action 2: t0 = 12880 ms (frame 323), H = 3360 ms (84 frames); the reference's weights (Eigen QR) and its
#: observed outcome (reward_learning_car1_action2_summary.txt).
T0, H = 323, 84
REFERENCE_WEIGHTS = np.array([0.085369743759879921, 0.0014161421487689726, -0.26246312467636196,
                              -0.071630532411473047, 0.32912564792111754, 0.12972741723163231])
REFERENCE_OBSERVED = ObservedOutcome(0, 25.999999999999091, 100.0, 268.2610684000399, True)
#: The degenerate cases: (design file, observed outcome, normal-equation weights of the summary, Eigen's choice)
DEGENERATE = {
    "reward_learning_design_car4_action1.csv": (
        ObservedOutcome(0, 27.000000000000135, 100.0, 289.29337110000677),
        [0.18804553571011318, 0.96770446832661672, -0.58717914491211187, -0.81236441076662169,
         -5.5533284454119204e-13, -5.5533284454119194e-13], (15.0, 5.0, 1)),
    "reward_learning_design_car3_action1.csv": (
        ObservedOutcome(0, 23.999998066289557, 100.0, 311.11934560000253),
        [0.72712221682875766, 0.34620796135037013, -0.71378043656803636, -1.0645504219485817,
         0.67411655931153036, 0.0], (15.0, 5.0, 6)),
}
FEATURES = ("r_lt", "r_dh", "r_ms", "r_as", "r_ef")


@pytest.fixture(scope="module")
def recording():
    return read_highd(REFERENCE / "synthetic_scene", STEM)


def design_outcome(design) -> SimpleNamespace:
    return SimpleNamespace(lane_transitions=design["lane_transitions"], final_speed=design["final_speed"],
                           dist_headway=design["dist_headway"], max_env_force=design["max_env_force_mag"],
                           action_done=design["action_done"])


# ---------------------------------------------------------------------------------------------- golden

def test_targets_and_weights_of_the_reference_design():
    """From the reference's own rows: targets exp(−d_o) to 1e-15 and the Eigen weights to 1e-12 (no column is
    dropped: the case is well conditioned)."""
    design = read_design("reward_learning_design_car1_action2.csv")
    X, y = design_matrix(np.column_stack([design[k] for k in FEATURES]), design_outcome(design), REFERENCE_OBSERVED)
    np.testing.assert_allclose(y, design["target"], rtol=0, atol=1e-14)
    solution = solve_profile(X, y)
    assert solution.dropped == {} and solution.rows == 513
    np.testing.assert_allclose(solution.weights, REFERENCE_WEIGHTS, rtol=0, atol=1e-12)
    assert int(first_best(X @ solution.weights)) == 186


def test_simulated_design_matches_the_reference_without_collisions(recording):
    """Our own rollout (reference config, all 3 lane times: the reference's 513 rows in its order) and our observed
    outcome give the reference's targets on every non-colliding row; the colliding rows differ (contact geometry
    defects of docs/deviations.md, "Contacts"), so the weights differ by up to 0.04 but the chosen action is the
    reference's."""
    design = read_design("reward_learning_design_car1_action2.csv")
    timeline = RecordedTimeline(recording, 1, 500, config=WorldConfig.reference())
    observed = timeline.observed(1, T0, H)
    assert observed.lane_transitions == 0 and observed.dist_headway == 100.0
    assert observed.final_speed == pytest.approx(REFERENCE_OBSERVED.final_speed, abs=1e-12)
    assert observed.max_env_force == pytest.approx(REFERENCE_OBSERVED.max_env_force, abs=1e-9)
    world = World.from_recording(recording, T0, config=WorldConfig.reference())
    grid = candidate_grid(T0, lane_options(recording.road_map, [7]), lane_times=True)
    metrics = RewardProfile(signed_lane_change=True, raw_time_headway=True)          # the reference's metrics
    plan = simulate_candidates(world, 1, T0, H, grid, profile=metrics)
    outcome = SimpleNamespace(**{k: getattr(plan.outcome, k)[0] for k in ("lane_transitions", "final_speed",
                                                                           "dist_headway", "max_env_force",
                                                                           "action_done")})
    X, y = design_matrix(plan.features[0], outcome, observed)
    calm = design["max_env_force_mag"] <= 1000.0
    np.testing.assert_allclose(y[calm], design["target"][calm], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(X[calm, :5], np.column_stack([design[k] for k in FEATURES])[calm], atol=1e-9)
    actions = extract_all(recording, params=ExtractionParams(refine_starts=False))[1]
    learnt = fit_profile(plan, observed, actions[2], body_id=1, action_index=2, horizon=H, metrics=metrics)
    assert learnt.profile.signed_lane_change
    assert np.max(np.abs(np.r_[learnt.profile.weights, learnt.profile.bias] - REFERENCE_WEIGHTS)) < 0.05
    best = learnt.best_action
    assert (best.speed, best.speed_frame, best.lane) == (15.0, T0 + 125, 6)   # 15 m/s @ 17880 ms, reference lane 5


def test_learn_profile_end_to_end(recording):
    actions = extract_all(recording, params=ExtractionParams(refine_starts=False))[1]
    learnt = learn_profile(recording, 1, actions, 2, config=WorldConfig.reference(), keep_design=True)
    assert learnt.candidates == 171 and learnt.horizon == H and learnt.start_frame == T0
    assert (learnt.best_action.speed, learnt.best_action.lane) == (15.0, 6)
    X, y = learnt.design
    assert X.shape == (171, 6) and np.all(X[:, 5] == 1.0)
    # contributions are w_k·r_k at the best candidate; with the bias they sum to its reward
    row = X[learnt.best_index]
    weights = np.r_[learnt.profile.weights, learnt.profile.bias]
    assert [learnt.contributions[c] for c in COLUMNS] == pytest.approx(list(weights * row), abs=1e-15)
    assert sum(learnt.contributions.values()) == pytest.approx(float(row @ weights))
    assert learnt.dominant_metric == "collision"
    # the observed action (26 m/s @ 16240 ms) is not what the profile picks: the reference's behaviour
    # (docs/deviations.md, "Deterministic least squares")
    assert not learnt.reproduces and learnt.action_distance > learnt.nearest_action_distance
    assert math.isfinite(learnt.outcome_distance) and learnt.residual > 0


@pytest.mark.parametrize("name", sorted(DEGENERATE))
def test_degenerate_cases_are_solved_deterministically(name):
    """r1 ≡ r4 ≡ 1 (car 4) or r4 ≡ 1 (car 3) duplicate the bias: Eigen keeps collinear pairs with ±1e11..1e12
    weights chosen by rounding noise; we drop the constant columns and get the normal-equation solution (their
    constant part moved into the bias). Our choice on the reference rows: car 4 lane 2 (Eigen: lane 1; min-norm
    lstsq: lane 2, docs/deviations.md, "Deterministic least squares"), car 3 lane 7 (Eigen: lane 6) — the same speed
    goal and time as Eigen's."""
    observed, normal, eigen_choice = DEGENERATE[name]
    design = read_design(name)
    X, y = design_matrix(np.column_stack([design[k] for k in FEATURES]), design_outcome(design), observed)
    np.testing.assert_allclose(y, design["target"], atol=1e-14)
    solution = solve_profile(X, y)
    constant = [c for c in COLUMNS[:5] if np.all(X[:, COLUMNS.index(c)] == X[0, COLUMNS.index(c)])]
    assert sorted(solution.dropped) == sorted(constant) and set(solution.dropped.values()) == {"constant"}
    expected = np.array(normal)
    for c in constant:                     # a constant column's weight folds into the bias
        expected[5] += expected[COLUMNS.index(c)] * X[0, COLUMNS.index(c)]
        expected[COLUMNS.index(c)] = 0.0
    np.testing.assert_allclose(solution.weights, expected, atol=1e-9)
    assert np.all(np.abs(solution.weights) < 10)
    best = int(first_best(X @ solution.weights))
    speed, offset, lane = eigen_choice
    assert (design["speed_val"][best], design["speed_time_off_s"][best]) == (speed, offset)
    assert design["lane_val"][best] == lane + 1
    assert solve_profile(X, y).weights.tolist() == solution.weights.tolist()     # deterministic


def test_solve_drops_duplicates_and_bad_rows():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=50), rng.normal(size=50)
    X = np.column_stack([a, a, np.full(50, 0.5), b, a, np.ones(50)])
    y = 2 * a - b + 0.3
    X[3, 3] = np.nan
    solution = solve_profile(X, y)
    assert solution.dropped == {"headway": "duplicate of lane_change", "fast": "constant",
                                "collision": "duplicate of lane_change"}
    assert solution.rows == 49
    np.testing.assert_allclose(solution.weights, [2, 0, 0, -1, 0, 0.3], atol=1e-12)
    assert solution.residual < 1e-10
    empty = solve_profile(np.full((3, 6), np.nan), np.zeros(3))
    assert empty.rows == 0 and np.all(empty.weights == 0)
    with pytest.raises(ConfigError):
        solve_profile(np.ones((3, 5)), np.ones(3))


# ---------------------------------------------------------------------------------------------- distances

def test_outcome_distance_and_its_guards():
    a = ObservedOutcome(0, 20.0, 40.0, 300.0)
    b = SimpleNamespace(lane_transitions=1, final_speed=22.0, dist_headway=50.0, max_env_force=310.0,
                        action_done=False)
    expected = 0.1 * math.sqrt(100 + (2 / 21) ** 2 + 0.1 * (40 / 20 - 50 / 22) ** 2 + 0.01 * 100 + 100)
    assert float(outcome_distance(a, b)) == pytest.approx(expected)
    stopped = ObservedOutcome(0, 0.0, 100.0, 0.0)
    assert float(outcome_distance(stopped, stopped)) == 0.0                     # reference: 0/0 → NaN
    opposite = SimpleNamespace(lane_transitions=0, final_speed=-3.0, dist_headway=100.0, max_env_force=0.0,
                               action_done=True)
    assert float(outcome_distance(ObservedOutcome(0, 3.0, 100.0, 0.0), opposite)) == math.inf
    assert math.isfinite(float(outcome_distance(ObservedOutcome(0, 1e-9, 100.0, 0.0), stopped)))


def test_action_distance():
    a = Action(20.0, 100, 6, 100)
    assert float(action_distance(a, a)) == 0.0
    assert float(action_distance(a, Action(20.0, 100, 7, 100))) == pytest.approx(0.1 * math.sqrt(10))
    assert float(action_distance(a, Action(20.0, 162.5, 6, 100))) == pytest.approx(0.25)
    # docs/deviations.md, "Heading unwrapping"0
    assert math.isnan(float(action_distance(Action(0.0, 1, 6, 1), Action(0.0, 1, 6, 1))))
    extreme = action_distance(Action(0.0, 100, 6, 100), Action(45.0, 225, 7, 100))
    assert float(extreme) == pytest.approx(0.1 * math.sqrt(4 + 25 + 10))                       # the max, 0.6245


def test_effective_action_puts_past_goal_times_on_the_grid():
    action = Action(26.0, 406, 7, 3)
    canonical = effective_action(action, 323)
    assert (canonical.speed_frame, canonical.lane_frame) == (406, 323)
    assert effective_action(Action(26.0, 340, 7, 500), 323).speed_frame == 323       # ≤ t + 1 s is t
    assert effective_action(Action(26.0, 340, 7, 500), 323).lane_frame == 500        # > t + 5 s is kept


# ---------------------------------------------------------------------------------------------- observations

def test_last_action_headway_is_read_at_the_data_end(recording):
    """The reference reads the last action's headway one step after the data end and always gets 100
    (docs/deviations.md, "Observed headway of the last action"): car 2's last action (17200 ms to the end) has a car
    23.2 m ahead; we report that."""
    timeline = RecordedTimeline(recording, 1, 500)
    actions = extract_all(recording)[2]
    last = actions[-1]
    observed = timeline.observed(2, last.start_frame, 500 - last.start_frame)
    assert observed.dist_headway == pytest.approx(23.2, abs=1e-9)
    # the observed lane transitions exclude t_a, the max force includes it (docs/method.md, "Observed outcome")
    assert observed.lane_transitions == 0 and observed.max_env_force > 0


def test_bad_timeline_requests(recording):
    timeline = RecordedTimeline(recording, 100, 200, observed_ids=[1, 2])
    with pytest.raises(SceneError, match="outside the timeline"):
        timeline.observed(1, 150, 100)
    with pytest.raises(SceneError, match="not in the recorded timeline"):
        timeline.observed(3, 120, 10)
    with pytest.raises(SceneError, match="empty timeline"):
        RecordedTimeline(recording, 900, 800)
    with pytest.raises(ConfigError, match="actions 0..3"):
        learn_profile(recording, 1, extract_all(recording)[1], 7)
