"""The paper's greedy planner (docs/method.md, "The planner"): candidate actions, one batched outcome simulation, reward
metrics r0..r4 weighted by a reward profile, and the first strict argmax.

Candidates: speed goals 0, 2.5, …, 45 m/s × speed-goal times {t0, t0 + 2.5 s, t0 + 5 s} × lane goals (the
lanes containing the body, their right and left neighbours, and — docs/deviations.md, "Lane successors" — their
successors) × lane-goal times (the same three), ordered speed → lane → speed time → lane time, which decides ties.
Because the steering look-ahead never drops below 5 s, the lane-goal time cannot change a rollout (docs/deviations.md,
"Duplicate candidates"), so by default only the first lane time (t0) is kept: the order of the remaining candidates, and
so the tie-break, is unchanged.

One planning call is one rollout: the world is cloned once per candidate (and per world already in the batch, e.g.
factual and counterfactual), the planned body is put under control with its candidate, and all worlds advance
together for the horizon. Reward metrics of an outcome with lane transitions lt, final longitudinal
speed fs (m/s), distance headway dh (m) and max environment force mef (N):

    r0 = e^(−|lt|) / (e^(−|lt|) + 1)          lane keeping (0.5 without a lane change, less with any)
    r1 = min(dh / (n · max(fs, 0.1)), 1)      headway, n = 2 s ("two-second rule"; the analysis uses 1 s,
                                              ``AnalysisConfig.headway_time_s``)
    r2 = e^(0.05 (fs − v_lim))                fast, v_lim = 31.3 m/s
    r3 = e^(−0.05 fs)                         slow
    r4 = 1 if mef ≤ F_lim else 0              collision-free, F_lim = 1000 N (mef: max |F_env| or, with
                                              ``at_fault_collisions``, max |F_fault|: only collisions it drove into)
    R  = w · (r0, r1, r2, r3, r4) + bias

r1 of the reference divides by fs itself (``RewardProfile.raw_time_headway``): a candidate that stops and rolls
back a little ends with fs < 0 and r1 ≈ −40, an outlier that the least-squares fit of a profile bends its headway
weight to (most learnt headway weights came out ≈ 0); the floor is the outcome distance's.

r0 of the reference (docs/deviations.md, "Lane-change metric") uses the *signed* lt: a right change raises it (0.73), a
left change lowers it (0.27), no change is 0.5, so no weight can make keeping the lane the best choice — a positive
weight rewards moving right, a negative one moving left, and a driver who kept its lane gets a profile that changes
lanes whenever the other metrics nearly tie (42 % of the learnt profiles on the synthetic convoy benchmark picked
another lane than the driver's; 28 % with the fix). We count lane changes in either direction
(``RewardProfile.signed_lane_change`` False); True restores the reference's metric.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from simcars.replay import ConfigError

from .state import Action, Outcome

#: Candidate speed goals (m/s): 0, 2.5, …, 45.
SPEED_GOALS = np.arange(0.0, 45.0 + 1e-9, 2.5)
#: Candidate goal-time offsets from the planning frame (s).
GOAL_OFFSETS = (0.0, 2.5, 5.0)
#: Names of the five reward metrics, in weight order.
METRICS = ("lane_change", "headway", "fast", "slow", "collision")
#: Speed floor (m/s) of a time headway dh/fs: a car standing still or rolling back keeps its gap as long as one
#: creeping at 0.1 m/s (the reference divides by fs itself: +inf at 0, negative when rolling back).
MIN_HEADWAY_SPEED = 0.1


@dataclass(frozen=True)
class RewardProfile:
    """Weights of the reward metrics r0..r4 and the bias (dimensionless), with the metrics' constants.

    Attributes:
        weights: (5,) weights of (lane change, headway, fast, slow, collision).
        bias: constant term.
        speed_limit: v_lim of r2 (m/s).  force_limit: F_lim of r4 (N).  headway_time: n of r1 (s).
        signed_lane_change: r0 from the signed lane transitions, as the reference (module docstring).
        at_fault_collisions: r4 counts only the collisions the body is at fault for (``Outcome.max_fault_force``;
            module docstring) instead of every collision (the reference).
        raw_time_headway: r1 from dh/fs as the reference, without the speed floor (module docstring).
    """

    weights: np.ndarray = field(default_factory=lambda: np.zeros(5))
    bias: float = 0.0
    speed_limit: float = 31.3
    force_limit: float = 1000.0
    headway_time: float = 2.0
    signed_lane_change: bool = False
    at_fault_collisions: bool = False
    raw_time_headway: bool = False

    def __post_init__(self) -> None:
        weights = np.array(self.weights, dtype=np.float64).reshape(-1)
        if weights.shape != (5,) or not np.all(np.isfinite(weights)) or not np.isfinite(self.bias):
            raise ConfigError(f"a reward profile needs 5 finite weights and a finite bias, got {self.weights!r}, "
                              f"bias {self.bias!r}")
        weights.setflags(write=False)
        object.__setattr__(self, "weights", weights)

    def as_dict(self) -> dict[str, float]:
        """Metric name → weight, plus ``bias``."""
        return {**{name: float(w) for name, w in zip(METRICS, self.weights)}, "bias": float(self.bias)}


def reward_features(outcome: Outcome, profile: RewardProfile = RewardProfile()) -> np.ndarray:
    """The metrics (r0..r4) of every entry of ``outcome``: shape ``outcome.final_speed.shape + (5,)``."""
    lt = np.asarray(outcome.lane_transitions, dtype=np.float64)
    fs = np.asarray(outcome.final_speed, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r0 = 1.0 / (1.0 + np.exp(lt if profile.signed_lane_change else np.abs(lt)))
        speed = fs if profile.raw_time_headway else np.maximum(fs, MIN_HEADWAY_SPEED)
        r1 = np.minimum(np.asarray(outcome.dist_headway) / (profile.headway_time * speed), 1.0)
        r2 = np.exp(0.05 * (fs - profile.speed_limit))
        r3 = np.exp(-0.05 * fs)
    if profile.at_fault_collisions and outcome.max_fault_force is None:
        raise ConfigError("the at-fault collision metric needs outcomes with max_fault_force (World outcomes)")
    force = outcome.max_fault_force if profile.at_fault_collisions else outcome.max_env_force
    r4 = (np.asarray(force) <= profile.force_limit).astype(np.float64)
    return np.stack([r0, r1, r2, r3, r4], axis=-1)


def rewards(features: np.ndarray, profile: RewardProfile) -> np.ndarray:
    """R = w · r + bias for features shaped (..., 5)."""
    return features @ profile.weights + profile.bias


def first_best(values: np.ndarray) -> np.ndarray:
    """Index of the first strictly greatest value along the last axis; NaN never wins (as the reference's ``>``)."""
    cleaned = np.where(np.isnan(values), -np.inf, values)
    return np.argmax(cleaned, axis=-1)


@dataclass(frozen=True, eq=False)
class Candidates:
    """Candidate actions of one planning call, each (K,): speed goal (m/s) and its frame, lane goal id and its
    frame (goal frames may be fractional: 2.5 s after a frame is 62.5 frames of 40 ms later)."""

    speed: np.ndarray
    speed_frame: np.ndarray
    lane: np.ndarray
    lane_frame: np.ndarray

    def __len__(self) -> int:
        return len(self.speed)

    def action(self, index: int | np.ndarray) -> Action:
        """The candidate(s) at ``index`` as an Action (arrays when ``index`` is an array)."""
        return Action(self.speed[index], self.speed_frame[index], self.lane[index], self.lane_frame[index])

    def tiled(self, worlds: int) -> Action:
        """The candidates repeated for ``worlds`` worlds (world-major), as one batched Action."""
        return Action(*(np.tile(a, worlds) for a in (self.speed, self.speed_frame, self.lane, self.lane_frame)))


def candidate_grid(frame: int, lane_options: Sequence[int], frame_rate: float = 25.0,
                   lane_times: bool = False) -> Candidates:
    """The candidate grid at ``frame``, in the reference order (speed → lane → speed time → lane time).

    ``lane_times=True`` keeps the three lane-goal times (3× duplicates that cannot change a rollout) for
    bit-level comparison with the reference's design matrices.
    """
    if not lane_options:
        raise ConfigError(f"no lane options at frame {frame}: the body is on no lane of the map")
    offsets = np.asarray(GOAL_OFFSETS) * frame_rate
    lane_offsets = offsets if lane_times else offsets[:1]
    speed, lane, speed_time, lane_time = np.meshgrid(SPEED_GOALS, np.asarray(lane_options, dtype=np.int64),
                                                     offsets, lane_offsets, indexing="ij")
    return Candidates(speed.ravel(), frame + speed_time.ravel(), lane.ravel(), frame + lane_time.ravel())


def lane_options(road_map, containing: Sequence[int], successors: bool = True) -> tuple[int, ...]:
    """Lane goals offered to a body whose centre lies in lanes ``containing`` (map order): per containing lane
    its right neighbour, itself, its left neighbour (the reference's observed order), then — the successors fix —
    the successors of the containing lanes; duplicates dropped, first occurrence kept."""
    options: list[int] = []
    for lane_id in containing:
        lane = road_map.lane(lane_id)
        options += [i for i in (lane.right_id, lane_id, lane.left_id) if i is not None]
    if successors:
        for lane_id in containing:
            options += list(road_map.lane(lane_id).successors)
    return tuple(dict.fromkeys(options))


@dataclass(frozen=True, eq=False)
class Plan:
    """The result of one (batched) planning call for B worlds and K candidates.

    Attributes:
        candidates: the K candidate actions.
        outcome: the simulated outcomes of the planned body, each field (B, K).
        features: (B, K, 5) reward metrics.  rewards: (B, K) or None without a profile.
        best: (B,) index of the best candidate per world (None without a profile).
    """

    candidates: Candidates
    outcome: Outcome
    features: np.ndarray
    rewards: np.ndarray | None
    best: np.ndarray | None

    def best_action(self, world: int = 0) -> Action:
        """The best candidate of world ``world``."""
        if self.best is None:
            raise ConfigError("this plan was simulated without a reward profile: there is no best action")
        return self.candidates.action(int(self.best[world]))


def planning_candidates(world, body_id: int, frame: int) -> Candidates:
    """The candidate grid of ``body_id`` at ``frame`` over its lane options in world 0 of ``world``."""
    containing = world.lanes_containing(body_id)
    options = lane_options(world.recording.road_map, containing, world.config.follow_successors)
    return candidate_grid(frame, options, world.recording.meta.frame_rate)


def simulate_candidates(world, body_id: int, frame: int, horizon: int, candidates: Candidates | None = None,
                        profile: RewardProfile | None = None, right_of_way: bool = False) -> Plan:
    """Simulate every candidate of body ``body_id`` from ``frame`` for ``horizon`` frames in every world of
    ``world`` (B worlds, already at ``frame``), in one batched rollout of B·K worlds; score them when a profile
    is given (the first strict argmax per world). The input world is not changed.

    ``candidates`` default to the grid over the body's lane options at ``frame`` (in world 0); ``right_of_way``:
    the candidates feel only the contacts the body is at fault for (``World.do``).
    """
    if world.frame != frame:
        raise ConfigError(f"the world is at frame {world.frame}, not at the planning frame {frame}")
    if horizon < 1:
        raise ConfigError(f"the planning horizon must be at least one frame, got {horizon}")
    if candidates is None:
        candidates = planning_candidates(world, body_id, frame)
    worlds = world.batch_size
    trial = world.clone(len(candidates))
    trial.do(body_id, candidates.tiled(worlds), frame, right_of_way=right_of_way)
    outcome = trial.rollout(horizon, [body_id])
    lt, fs, dh, mef, done, present = (np.asarray(getattr(outcome, name)).reshape(worlds, len(candidates))
                                      for name in ("lane_transitions", "final_speed", "dist_headway",
                                                   "max_env_force", "action_done", "present"))
    shaped = Outcome(lt, fs, dh, mef, done, present, body_ids=outcome.body_ids, frame=outcome.frame,
                     max_fault_force=np.asarray(outcome.max_fault_force).reshape(worlds, len(candidates)))
    features = reward_features(shaped, profile or RewardProfile())
    if profile is None:
        return Plan(candidates, shaped, features, None, None)
    values = rewards(features, profile)
    return Plan(candidates, shaped, features, values, first_best(values))
