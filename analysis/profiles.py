"""Reward-profile learning (docs/method.md, "Reward-profile learning"), the observed outcome of an action and the two
distances of the method: the outcome distance d_o and the action distance d_a.

For an affected action of agent A (start frame t_a, horizon H frames: until A's next action starts, or for A's last
action until A's data end) every candidate of the planner's grid is simulated from the recorded state at t_a, all
in ONE batched rollout (``envs.planner.simulate_candidates`` without a profile). The observed outcome comes from
the data, read off a World in which every body stays RECORDED (``observed.RecordedTimeline``):

    fs  = u(t_a + H)                            recorded longitudinal speed (m/s)
    dh  = DH(t_a + H)                           recorded distance headway (m, ≤ 100)
    lt  = Σ_{t ∈ (t_a, t_a + H]} LT(t)          signed lane transitions (t_a excluded)
    mef = max_{t ∈ [t_a, t_a + H]} |F_env(t)|   drag + collisions of the recorded boxes (N; t_a included)
    action_done = true

(The reference reads the last action's headway one step after the data end and so always gets 100, docs/deviations.md,
"Observed headway of the last action"; we read the real value at the last frame.)

Targets and design (docs/method.md, "Least-squares fit"): y_i = exp(−d_o(o_obs, o_i)), X_i = [r0, r1, r2, r3, r4, 1] of
candidate i's simulated outcome. Outcome distance (docs/method.md, "Outcome distance", the paper's α's):

    d_o = 0.1·sqrt( 100 (lt1 − lt2)² + ((fs1 − fs2)/(½(fs1 + fs2)))² + 0.1 (dh1/fs1 − dh2/fs2)²
                    + 0.01 (mef1 − mef2)² + 100 (ad1 − ad2)² )

Guards of the reference's unguarded divisions (docs/deviations.md, "Division guards"): the time headway dh/fs uses
max(fs, 0.1 m/s) (a stopped or reversing car has the time headway of a car creeping at 0.1 m/s, instead of ±inf/NaN);
the relative speed term is 0 when both speeds are equal and +inf (target 0) when they differ but sum to 0. Rows whose
features or target are still not finite are left out of the fit.

Solve (docs/deviations.md, "Deterministic least squares": a deterministic solve instead of the reference's rank noise):
columns r0..r4 that are constant over the rows are dropped (they duplicate the bias column), as are columns exactly
equal to an earlier kept column (the first is kept); the dropped weights are 0; the rest is the minimum-norm
least-squares solution (``numpy.linalg.lstsq``, SVD). On well-conditioned problems this equals the reference's Eigen
column-pivoting QR to ~1e-12 (car 1 action 2 of the reference scene: ours and Eigen's agree to 1e-15 on its rows).
In the degenerate cases the reference keeps collinear columns with weights of ±1e11..1e12 chosen by floating-point
noise (``reward_learning_degenerate_cases_summary.txt``), and its rewards come out quantised to ~1e-4:
- car 4 action 1: r1 ≡ r4 ≡ 1 (no car ahead, no collision among the 513 candidates) — Eigen: w_dh = 8.6e11,
  w_ef = −8.6e11, bias 0, and it picks 15 m/s @ t0 + 5 s in reference lane 1;
- car 3 action 1: r4 ≡ 1 — Eigen: w_ef = 2.5e12, bias −2.5e12, and 15 m/s @ t0 + 5 s in reference lane 6.
Our solve drops the constant columns and returns the normal-equation solution with their constant part in the bias
(O(1) weights, e.g. car 4: w = (0.188, 0, −0.587, −0.812, 0), bias 0.968); on the reference's rows it picks the same
speed goal and time in reference lane 2 for car 4 (as min-norm lstsq) and lane 7 for car 3
(``tests/analysis/test_profiles.py``).

Action distance (docs/method.md, "Action distance", the paper's α_a = 0.1, α_vl = 10), goal times in seconds:

    d_a = 0.1·sqrt( ((v1 − v2)/(½(v1 + v2)))² + (t_v1 − t_v2)² + (10 if L1 ≠ L2 else 0) + (t_L1 − t_L2)² )

Both speeds 0 gives 0/0 = NaN, as in the reference: such a pair never links, even at λ_a = 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from types import SimpleNamespace

import numpy as np

from simcars.envs.world import (
    METRICS,
    MIN_HEADWAY_SPEED,
    Action,
    Candidates,
    Plan,
    RewardProfile,
    TimedAction,
    World,
    WorldConfig,
    first_best,
    rewards,
    simulate_candidates,
)
from simcars.replay import ConfigError, Recording, SceneError

from .observed import ObservedOutcome, RecordedTimeline

__all__ = [
    "COLUMNS", "LearntProfile", "action_distance", "design_matrix",
    "effective_action", "fit_profile", "learn_profile", "outcome_distance", "solve_profile", "action_horizon",
]

#: Fields of an outcome, in the order of the outcome distance.
OUTCOME_FIELDS = ("lane_transitions", "final_speed", "dist_headway", "max_env_force", "action_done")
#: Names of the design-matrix columns: the five metrics and the bias.
COLUMNS = (*METRICS, "bias")
#: Weights of the outcome distance terms (lane transitions, relative speed, time headway, max force, done).
OUTCOME_WEIGHTS = (100.0, 1.0, 0.1, 0.01, 100.0)
OUTCOME_SCALE = 0.1
#: Action distance: overall scale α_a and the lane penalty α_vl.
ACTION_SCALE = 0.1
LANE_PENALTY = 10.0
#: Speed (s) and steering (s) horizon floors of the controller (docs/method.md, "Speed controller", "Steering
#: controller"): earlier goal times are equivalent.
SPEED_HORIZON_FLOOR_S = 1.0
STEER_HORIZON_FLOOR_S = 5.0


def action_horizon(recording: Recording, body_id: int, actions: Sequence[TimedAction], index: int,
                   max_frames: int | None = None) -> int:
    """H (frames) of action ``index``: until the next action starts; the last action until the body's last frame;
    at most ``max_frames`` when given."""
    if not 0 <= index < len(actions):
        raise ConfigError(f"body {body_id} has actions 0..{len(actions) - 1}, not {index}")
    start = actions[index].start_frame
    end = actions[index + 1].start_frame if index + 1 < len(actions) else recording.track(body_id).last_frame
    horizon = int(end - start)
    return horizon if max_frames is None else min(horizon, int(max_frames))


# ---------------------------------------------------------------------------------------------- distances

def outcome_distance(a, b) -> np.ndarray:
    """d_o between outcomes ``a`` and ``b`` (anything with ``lane_transitions, final_speed, dist_headway,
    max_env_force, action_done``; fields broadcast), with the guards of the module docstring."""
    lt1, fs1, dh1, mef1, ad1 = _outcome_fields(a)
    lt2, fs2, dh2, mef2, ad2 = _outcome_fields(b)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        mean = 0.5 * (fs1 + fs2)
        relative = np.where(fs1 == fs2, 0.0, np.where(mean == 0.0, np.inf, (fs1 - fs2) / mean))
        headway = dh1 / np.maximum(fs1, MIN_HEADWAY_SPEED) - dh2 / np.maximum(fs2, MIN_HEADWAY_SPEED)
        w = OUTCOME_WEIGHTS
        total = (w[0] * (lt1 - lt2) ** 2 + w[1] * relative ** 2 + w[2] * headway ** 2 + w[3] * (mef1 - mef2) ** 2
                 + w[4] * (ad1 - ad2) ** 2)
        return OUTCOME_SCALE * np.sqrt(total)


def _outcome_fields(outcome):
    return (np.asarray(outcome.lane_transitions, dtype=np.float64), np.asarray(outcome.final_speed, dtype=np.float64),
            np.asarray(outcome.dist_headway, dtype=np.float64), np.asarray(outcome.max_env_force, dtype=np.float64),
            np.asarray(outcome.action_done, dtype=np.float64))


def action_distance(a: Action, b: Action, frame_rate: float = 25.0) -> np.ndarray:
    """d_a between actions ``a`` and ``b`` (fields broadcast; goal frames converted to seconds with
    ``frame_rate``). Both speeds 0 → NaN (the reference's 0/0)."""
    v1, v2 = np.asarray(a.speed, dtype=np.float64), np.asarray(b.speed, dtype=np.float64)
    tv = (np.asarray(a.speed_frame, dtype=np.float64) - np.asarray(b.speed_frame, dtype=np.float64)) / frame_rate
    a_lane_frame = a.speed_frame if a.lane_frame is None else a.lane_frame
    b_lane_frame = b.speed_frame if b.lane_frame is None else b.lane_frame
    tl = (np.asarray(a_lane_frame, dtype=np.float64) - np.asarray(b_lane_frame, dtype=np.float64)) / frame_rate
    lane = np.where(np.asarray(a.lane) != np.asarray(b.lane), LANE_PENALTY, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = (v1 - v2) / (0.5 * (v1 + v2))
        return ACTION_SCALE * np.sqrt(relative ** 2 + tv ** 2 + lane + tl ** 2)


def effective_action(action: Action | TimedAction, frame: int, frame_rate: float = 25.0) -> Action:
    """The same controller input in the planner's canonical form at planning ``frame``: goal times before the
    controller's horizon floors change nothing (speed: ≤ frame + 1 s; lane: ≤ frame + 5 s), so they
    become ``frame`` — as the candidates' first goal-time option. Used to compare an observed action (whose lane-goal
    time is usually far in the past) with candidates."""
    if isinstance(action, TimedAction):
        action = action.action
    lane_frame = action.speed_frame if action.lane_frame is None else action.lane_frame
    speed_frame = frame if action.speed_frame <= frame + SPEED_HORIZON_FLOOR_S * frame_rate + 1e-9 \
        else action.speed_frame
    lane_frame = frame if lane_frame <= frame + STEER_HORIZON_FLOOR_S * frame_rate + 1e-9 else lane_frame
    return Action(float(action.speed), speed_frame, action.lane, lane_frame)


# ---------------------------------------------------------------------------------------------- design and solve

def design_matrix(features: np.ndarray, outcome, observed) -> tuple[np.ndarray, np.ndarray]:
    """(X, y) of the fit: X (K, 6) = [r0..r4, 1] from ``features`` (K, 5); y (K,) = exp(−d_o(observed, outcome_i))
    for the candidates' simulated ``outcome`` (fields (K,))."""
    features = np.asarray(features, dtype=np.float64)
    if features.ndim != 2 or features.shape[1] != 5:
        raise ConfigError(f"features must be (K, 5), got {features.shape}")
    X = np.column_stack([features, np.ones(len(features))])
    y = np.exp(-outcome_distance(observed, outcome))
    return X, np.broadcast_to(y, (len(features),)).astype(np.float64)


@dataclass(frozen=True)
class Solution:
    """A deterministic least-squares solve: ``weights`` (6,) over COLUMNS, the ``dropped`` columns with the reason
    (``constant`` / ``duplicate of <column>``), the fit ``residual`` ‖Xw − y‖₂ over the ``rows`` used, its RMS."""

    weights: np.ndarray
    dropped: dict[str, str]
    residual: float
    rms: float
    rows: int


def solve_profile(X: np.ndarray, y: np.ndarray) -> Solution:
    """Solve X w ≈ y deterministically (module docstring): drop non-finite rows, constant columns and duplicates of
    earlier columns (the bias, column 5, is always kept), then the minimum-norm least-squares solution."""
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != len(COLUMNS) or y.shape != (X.shape[0],):
        raise ConfigError(f"design must be (K, {len(COLUMNS)}) with K targets, got {X.shape} and {y.shape}")
    rows = np.isfinite(X).all(axis=1) & np.isfinite(y)
    Xr, yr = X[rows], y[rows]
    dropped: dict[str, str] = {}
    keep: list[int] = []
    bias = len(COLUMNS) - 1
    for c in range(bias):
        column = Xr[:, c]
        if len(column) == 0 or np.all(column == column[0]):
            dropped[COLUMNS[c]] = "constant"
            continue
        twin = next((k for k in keep if np.array_equal(Xr[:, k], column)), None)
        if twin is not None:
            dropped[COLUMNS[c]] = f"duplicate of {COLUMNS[twin]}"
            continue
        keep.append(c)
    keep.append(bias)
    weights = np.zeros(len(COLUMNS))
    if len(yr):
        solution, *_ = np.linalg.lstsq(Xr[:, keep], yr, rcond=None)
        weights[keep] = solution
    fitted = Xr @ weights - yr
    residual = float(np.sqrt(np.sum(fitted ** 2)))
    rms = float(residual / math.sqrt(len(yr))) if len(yr) else math.nan
    return Solution(weights, dropped, residual, rms, int(rows.sum()))


# ---------------------------------------------------------------------------------------------- the learnt profile

@dataclass(frozen=True, eq=False)
class LearntProfile:
    """A reward profile learnt for one affected action, and how well it explains the observation.

    Attributes:
        body_id, action_index, start_frame, horizon: the affected action (frames).
        profile: the learnt RewardProfile (weights of COLUMNS[:5], bias).
        observed: the ObservedOutcome.  observed_action: the extracted action (TimedAction).
        best_index: index of the best candidate (first strict argmax) in the factual (recorded) world.
        best_action: that candidate (Action).  best_outcome: its simulated outcome (dict of floats).
        contributions: metric (and ``bias``) → w_k·r_k at the best candidate.
        dropped: dropped columns → reason.  residual, rms: fit residual ‖Xw − y‖₂ and its RMS over the fitted rows.
        action_distance: d_a(best, observed action in canonical form, ``effective_action``).
        nearest_action_distance: min over candidates of that distance.
        outcome_distance: d_o(observed outcome, best's simulated outcome).
        candidates: number of candidates.
    """

    body_id: int
    action_index: int
    start_frame: int
    horizon: int
    profile: RewardProfile
    observed: ObservedOutcome
    observed_action: TimedAction
    best_index: int
    best_action: Action
    best_outcome: dict
    contributions: dict[str, float]
    dropped: dict[str, str]
    residual: float
    rms: float
    action_distance: float
    nearest_action_distance: float
    outcome_distance: float
    candidates: int
    design: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def reproduces(self) -> bool:
        """Whether the learnt profile picks the candidate nearest (in d_a) to the observed action."""
        return bool(np.isfinite(self.action_distance)
                    and self.action_distance <= self.nearest_action_distance + 1e-12)

    @property
    def dominant_metric(self) -> str | None:
        """The metric with the largest positive contribution at the best candidate (None if none is positive)."""
        metrics = {k: v for k, v in self.contributions.items() if k != "bias" and v > 0 and math.isfinite(v)}
        return max(metrics, key=metrics.__getitem__) if metrics else None

    def as_dict(self, frame_rate: float = 25.0, first_frame: int = 0) -> dict:
        """Plain JSON-able values (times in seconds since ``first_frame``)."""
        return {
            "agent_id": int(self.body_id), "action_index": int(self.action_index),
            "start_s": (self.start_frame - first_frame) / frame_rate, "horizon_s": self.horizon / frame_rate,
            "weights": self.profile.as_dict(), "contributions": dict(self.contributions),
            "dominant_metric": self.dominant_metric, "dropped_columns": dict(self.dropped),
            "residual": self.residual, "rms": self.rms, "observed_outcome": self.observed.as_dict(),
            "observed_action": self.observed_action.as_dict(frame_rate, first_frame),
            "best_action": action_dict(self.best_action, frame_rate, first_frame),
            "best_outcome": dict(self.best_outcome), "action_distance": self.action_distance,
            "nearest_action_distance": self.nearest_action_distance, "outcome_distance": self.outcome_distance,
            "reproduces_observed": self.reproduces, "candidates": int(self.candidates),
        }


def action_dict(action: Action, frame_rate: float = 25.0, first_frame: int = 0) -> dict:
    """An Action as plain values: speed (m/s), lane id, goal frames and goal times in seconds since ``first_frame``."""
    lane_frame = action.speed_frame if action.lane_frame is None else action.lane_frame
    return {"speed": float(action.speed), "speed_frame": float(action.speed_frame),
            "speed_time_s": (float(action.speed_frame) - first_frame) / frame_rate,
            "lane": None if action.lane is None else int(action.lane), "lane_frame": float(lane_frame),
            "lane_time_s": (float(lane_frame) - first_frame) / frame_rate}


def outcome_row(outcome, world: int, index: int) -> dict:
    """Outcome of candidate ``index`` in ``world`` of a (B, K) Outcome as plain values."""
    return {"lane_transitions": int(outcome.lane_transitions[world, index]),
            "final_speed": float(outcome.final_speed[world, index]),
            "dist_headway": float(outcome.dist_headway[world, index]),
            "max_env_force": float(outcome.max_env_force[world, index]),
            "action_done": bool(outcome.action_done[world, index])}


def _row(outcome, world: int) -> SimpleNamespace:
    return SimpleNamespace(**{name: np.asarray(getattr(outcome, name))[world] for name in OUTCOME_FIELDS})


def fit_profile(plan: Plan, observed: ObservedOutcome, observed_action: TimedAction, *, body_id: int,
                action_index: int, horizon: int, world: int = 0, frame_rate: float = 25.0,
                keep_design: bool = False, metrics: RewardProfile | None = None) -> LearntProfile:
    """Learn the reward profile from the candidates of world ``world`` of ``plan`` (a plan simulated from the
    recorded state, its features computed with ``metrics``: the metrics' constants, default ``RewardProfile()``)
    and the observed outcome (module docstring). The learnt profile carries those constants."""
    candidates: Candidates = plan.candidates
    outcome = _row(plan.outcome, world)
    features = plan.features[world]
    X, y = design_matrix(features, outcome, observed)
    solution = solve_profile(X, y)
    w = solution.weights
    profile = replace(metrics or RewardProfile(), weights=w[:5], bias=float(w[5]))
    best = int(first_best(rewards(features, profile)))
    best_action = candidates.action(best)
    start = int(observed_action.start_frame)
    target = effective_action(observed_action, start, frame_rate)
    all_distances = action_distance(Action(candidates.speed, candidates.speed_frame, candidates.lane,
                                           candidates.lane_frame), target, frame_rate)
    finite = all_distances[np.isfinite(all_distances)]
    best_outcome = outcome_row(plan.outcome, world, best)
    contributions = {name: float(w[k] * X[best, k]) for k, name in enumerate(COLUMNS)}
    return LearntProfile(
        body_id=int(body_id), action_index=int(action_index), start_frame=start, horizon=int(horizon),
        profile=profile, observed=observed, observed_action=observed_action, best_index=best,
        best_action=best_action, best_outcome=best_outcome, contributions=contributions,
        dropped=solution.dropped, residual=solution.residual, rms=solution.rms,
        action_distance=float(all_distances[best]),
        nearest_action_distance=float(finite.min()) if len(finite) else math.nan,
        outcome_distance=float(outcome_distance(observed, SimpleNamespace(**best_outcome))),
        candidates=len(candidates), design=(X, y) if keep_design else None)


def learn_profile(recording: Recording, body_id: int, actions: Sequence[TimedAction], index: int, *,
                  config: WorldConfig | None = None, timeline: RecordedTimeline | None = None,
                  body_ids: Sequence[int] | None = None, keep_design: bool = False,
                  metrics: RewardProfile | None = None, max_horizon: int | None = None,
                  right_of_way: bool = False) -> LearntProfile:
    """Learn the reward profile of action ``index`` (≥ 0) of ``body_id``'s extracted ``actions``: one batched rollout
    of every candidate from the recorded state at the action's start, horizon until the next action (or the data
    end, at most ``max_horizon`` frames); observed outcome from ``timeline`` (built over the action when not given).
    ``body_ids`` limits the World's bodies (default: every track of the recording alive in the horizon); ``metrics``
    as ``fit_profile``; ``right_of_way`` as ``planner.simulate_candidates``."""
    horizon = action_horizon(recording, body_id, actions, index, max_horizon)
    start = int(actions[index].start_frame)
    if horizon < 1:
        raise SceneError(f"action {index} of body {body_id} starts at frame {start} with no frame left after it")
    if timeline is None:
        timeline = RecordedTimeline(recording, start, start + horizon, body_ids, config, observed_ids=[body_id])
    observed = timeline.observed(body_id, start, horizon)
    world = World.from_recording(recording, start, body_ids, last_frame=start + horizon, config=config)
    plan = simulate_candidates(world, body_id, start, horizon, profile=metrics, right_of_way=right_of_way)
    return fit_profile(plan, observed, actions[index], body_id=body_id, action_index=index, horizon=horizon,
                       frame_rate=recording.meta.frame_rate, keep_design=keep_design, metrics=metrics)
