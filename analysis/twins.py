"""The twin-world test (spec/method.md §8.3–8.4): did agent C's action cause agent A's action?

For an affected action a_A of agent A (start t_a, horizon H frames, learnt reward profile W) and a causing agent C
whose action k ≥ 1 is in force at t_a (start_k < t_a and (k is C's last action or start_{k+1} ≥ t_a); C's record
must also cover t_a), the *counterfactual* world is the one where C did not take action k: from t_c = start_k C is
simulated (controller + dynamics) holding its previous action k − 1 for the rest of the horizon — the intervention
``do(C, action_{k−1}, t_c)`` on C's controller input, with the causing car's torque clamp
(``WorldConfig.causing_min_torque``; the reference's −163 N·m defect of §12.2 is opt-in). A is planned at t_a with W
fixed in the factual and the counterfactual world (every candidate simulated, the first strict argmax kept), and

    link C → A  iff  d_a(best_factual, best_counterfactual) > λ_a      (strict; NaN never links)

Two twin forms (DESIGN.md "Fidelity"):
- ``asymmetric`` (the reference): in the factual world C replays its record; only the counterfactual simulates C.
  C's simulation error therefore also separates the two worlds (§12.12).
- ``symmetric``: C is simulated from t_c in both worlds — with its actual action k in the factual world, with k − 1
  in the counterfactual — so only the intervention differs.

Batching: everything about one affected action is ONE batched rollout. The World is built at the earliest t_c of the
causing agents (or t_a), cloned into world 0 = the recorded world (learning, and the asymmetric factual world), one
counterfactual world per C, and for the symmetric form one factual world per C; the do()s are scheduled on their
worlds, all worlds roll forward to t_a together, then ``simulate_candidates`` clones every world per candidate and
plans A in all of them at once (B·K worlds). The profile W is learnt from world 0's candidates (``profiles``) and
scores every world. (In world 0 nothing is intervened, so its state at t_a equals a World built at t_a.)

Bodies: a World of all bodies is wasteful — per step the World tests every body pair — so the World holds A, every
causing agent and only the other bodies that come near a simulated body, found and *verified* as it rolls out:
1. start from ``interacting_bodies`` with an optimistic deviation speed (``RESTRICTION_SPEED`` = 0 m/s): the bodies
   whose recorded positions come within contact reach (sum of half diagonals, + margin) of a simulated body's record
   — continued at its last recorded velocity where the simulation outlives the log — and, for A at the horizon's
   end, within the 100 m headway range (``interacting_bodies`` can widen this by a deviation speed × the time since
   the simulation start; 0 measured fastest: re-runs are cheaper than bodies);
2. while rolling out, a guard checks after every step whether a simulated body (in any world) came within contact
   reach of a left-out body's recorded box, or A within headway range of one at the horizon's end; those bodies are
   added and the affected action re-run (``AffectedResult.reruns``); after ``RESTRICTION_ROUNDS`` attempts every body
   is used.
A left-out body therefore never came within the range where it could touch a simulated body or be A's headway
target, so the results are those of a World of all bodies (``tests/test_twins.py`` checks equality). No
driving-direction rule: a crashed candidate can be thrown across the median into the other carriageway (seen on
the built-in scenes).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from simcars.envs import Action, BodyMode, Outcome, World, WorldConfig
from simcars.envs.contacts import HEADWAY_CAP
from simcars.envs.extraction import TimedAction
from simcars.envs.planner import (Plan, RewardProfile, candidate_grid, first_best, lane_options, reward_features,
                                  rewards, simulate_candidates)
from simcars.replay import ConfigError, Recording, SceneError

from .profiles import (LearntProfile, RecordedTimeline, action_dict, action_distance, action_horizon, fit_profile,
                       outcome_row)

__all__ = ["TWIN_FORMS", "CausingAction", "PairResult", "AffectedResult", "action_in_force", "causing_action",
           "interacting_bodies", "twin_tests"]

#: The two twin-world forms.
TWIN_FORMS = ("asymmetric", "symmetric")
#: Bound (m/s) on how fast a simulated body can move away from its own record (candidate speeds are ≤ 45 m/s).
MAX_DEVIATION_SPEED = 50.0
#: Extra margin (m) of the body restriction.
RESTRICTION_MARGIN = 1.0
#: Deviation speed (m/s) of the first, optimistic body restriction of ``twin_tests`` (verified, then widened): 0 —
#: the bodies near the simulated bodies' records — measured fastest on the built-in scenes (vs 5, 10, 25, 50 m/s).
RESTRICTION_SPEED = 0.0
#: Restricted attempts before falling back to every body.
RESTRICTION_ROUNDS = 4


def action_in_force(actions: Sequence[TimedAction], frame: int) -> int | None:
    """Index k ≥ 1 of the action in force at ``frame`` (start_k < frame and (k last or start_{k+1} ≥ frame)), or
    None (action 0 is never a cause, §12.11)."""
    for k in range(1, len(actions)):
        if actions[k].start_frame < frame and (k == len(actions) - 1 or actions[k + 1].start_frame >= frame):
            return k
    return None


@dataclass(frozen=True)
class CausingAction:
    """Agent ``agent_id``'s action ``index`` (≥ 1, ``action``) in force at the affected action's start, and the
    previous action it keeps in the counterfactual world; the intervention starts at ``start_frame`` = t_c."""

    agent_id: int
    index: int
    action: TimedAction
    previous: TimedAction

    @property
    def start_frame(self) -> int:
        return int(self.action.start_frame)


def causing_action(recording: Recording, agent_id: int, actions: Sequence[TimedAction],
                   frame: int) -> CausingAction | None:
    """The CausingAction of ``agent_id`` at affected frame ``frame``, or None when it has no action k ≥ 1 in force,
    its record does not cover ``frame`` (it has left), or its action starts where it cannot be simulated."""
    k = action_in_force(actions, frame)
    if k is None:
        return None
    track = recording.track(agent_id)
    start = int(actions[k].start_frame)
    if track.last_frame < frame or not track.first_frame < start < track.last_frame:
        return None
    return CausingAction(int(agent_id), k, actions[k], actions[k - 1])


@dataclass(frozen=True, eq=False)
class PairResult:
    """One twin-world test: cause (agent, action index) → effect (agent, action index) in twin form ``twin``.

    Attributes:
        impact: d_a(factual best, counterfactual best) (NaN when both best speeds are 0).  linked: impact > λ_a.
        factual_best, counterfactual_best: A's best candidate (Action) in each world; *_index: their indices.
        factual_outcome, counterfactual_outcome: their simulated outcomes (plain dicts).
    """

    cause_id: int
    cause_index: int
    effect_id: int
    effect_index: int
    twin: str
    threshold: float
    impact: float
    linked: bool
    factual_best: Action
    counterfactual_best: Action
    factual_index: int
    counterfactual_index: int
    factual_outcome: dict
    counterfactual_outcome: dict

    def as_dict(self, frame_rate: float = 25.0, first_frame: int = 0) -> dict:
        return {"cause_id": self.cause_id, "cause_action": self.cause_index, "effect_id": self.effect_id,
                "effect_action": self.effect_index, "twin": self.twin, "impact": self.impact, "linked": self.linked,
                "factual_best": action_dict(self.factual_best, frame_rate, first_frame),
                "counterfactual_best": action_dict(self.counterfactual_best, frame_rate, first_frame),
                "factual_outcome": dict(self.factual_outcome),
                "counterfactual_outcome": dict(self.counterfactual_outcome)}


@dataclass(frozen=True, eq=False)
class AffectedResult:
    """Everything about one affected action: its learnt profile, the tested pairs, the World's bodies, the number of
    worlds before candidates (1 recorded + counterfactuals + symmetric factuals) and of candidates, and the wall time
    (s) of the batched rollout (World construction and re-runs included) and of the rest (fit, scoring); ``reruns``:
    how often the restricted World failed its check and the action was re-run with more bodies."""

    profile: LearntProfile
    pairs: tuple[PairResult, ...]
    bodies: tuple[int, ...]
    worlds: int
    candidates: int
    rollout_s: float
    other_s: float
    reruns: int = 0

    @property
    def fallback(self) -> bool:
        """Whether the first restricted World failed its check (the action was re-run with more bodies)."""
        return self.reruns > 0


def interacting_bodies(recording: Recording, simulated: Mapping[int, int], first_frame: int, end_frame: int,
                       planned: int | None = None, candidates: Sequence[int] | None = None,
                       max_speed: float | None = None) -> tuple[int, ...]:
    """The bodies a World over frames ``first_frame..end_frame`` needs when the bodies ``simulated`` (id → simulation
    start frame) are simulated and the rest replay their logs (module docstring): the simulated ones, plus every
    other track (of ``candidates``, default all) alive in the window that a simulated body can reach — contact for
    every simulated body at every frame, headway (100 m) for the ``planned`` one at ``end_frame`` — allowing each simulated body to deviate from its
    record at ``max_speed`` m/s (default ``MAX_DEVIATION_SPEED``). Sorted ids. A heuristic: ``twin_tests``
    verifies it while rolling out."""
    speed = MAX_DEVIATION_SPEED if max_speed is None else float(max_speed)
    keep = set(int(i) for i in simulated)
    pool = recording.track_ids if candidates is None else candidates
    sims = []
    for sid, start in simulated.items():
        track = recording.track(sid)
        lo = max(int(start), first_frame, track.first_frame)
        position = _extended_positions(track, lo, end_frame, recording.meta.frame_rate)
        half_diagonal = 0.5 * math.hypot(track.length, track.width)
        sims.append((lo, position, half_diagonal, HEADWAY_CAP if sid == planned else 0.0))
    rate = recording.meta.frame_rate
    for other in pool:
        other = int(other)
        if other in keep:
            continue
        track = recording.track(other)
        if track.last_frame < first_frame or track.first_frame > end_frame:
            continue
        reach_other = 0.5 * math.hypot(track.length, track.width)
        for lo, position, half_diagonal, headway in sims:
            a, b = max(lo, track.first_frame), min(end_frame, track.last_frame)
            if b < a:
                continue
            ours = position[a - lo:b - lo + 1]
            theirs = track.position[a - track.first_frame:b - track.first_frame + 1]
            distance = np.hypot(*(ours - theirs).T)
            allowed = speed * (np.arange(a, b + 1) - lo) / rate + half_diagonal + reach_other + RESTRICTION_MARGIN
            if b == end_frame:                     # the headway counts at the horizon's end only
                allowed[-1] += headway
            if np.any(distance <= allowed):
                keep.add(other)
                break
    return tuple(sorted(keep))


def _extended_positions(track, first: int, last: int, frame_rate: float) -> np.ndarray:
    """(last − first + 1, 2) recorded positions of ``track`` over frames first..last, continued at its last recorded
    velocity beyond its record (a simulated body outlives its log)."""
    frames = np.arange(first, last + 1)
    inside = np.minimum(frames, track.last_frame) - track.first_frame
    position = track.position[inside].copy()
    beyond = frames > track.last_frame
    if beyond.any():
        position[beyond] += np.outer((frames[beyond] - track.last_frame) / frame_rate, track.velocity[-1])
    return position


class _RestrictionGuard:
    """Checks, step by step, that no simulated body of a restricted World comes within contact reach of a body left
    out of it, nor the planned body within headway range of one at the horizon's end (module docstring)."""

    def __init__(self, recording: Recording, world: World, excluded: Sequence[int], first: int, end: int,
                 planned: int):
        self.first, self.end = first, end
        self.planned = world.column(planned)
        self.excluded = [int(i) for i in excluded]
        self.violators: set[int] = set()
        count = end - first + 1
        self.positions = np.full((count, len(excluded), 2), np.nan)
        reach = np.zeros(len(excluded))
        for e, body in enumerate(excluded):
            track = recording.track(body)
            lo, hi = max(first, track.first_frame), min(end, track.last_frame)
            if hi >= lo:
                self.positions[lo - first:hi - first + 1, e] = track.position[lo - track.first_frame:
                                                                              hi - track.first_frame + 1]
            reach[e] = 0.5 * math.hypot(track.length, track.width)
        own = 0.5 * np.hypot(world.params.length, world.params.width)
        self.contact = (own[:, None] + reach[None, :] + RESTRICTION_MARGIN) ** 2            # (N, E)
        self.headway = (own[:, None] + reach[None, :] + HEADWAY_CAP + RESTRICTION_MARGIN) ** 2

    def check(self, world: World) -> None:
        """Record the left-out bodies the current frame of ``world`` brings into reach (``violators``)."""
        if self.positions.shape[1] == 0:
            return
        row = world.frame - self.first
        if not 0 <= row < len(self.positions):
            return
        simulated = world.modes == BodyMode.CONTROLLED                                      # (B, N)
        columns = np.flatnonzero(simulated.any(axis=0))
        if len(columns) == 0:
            return
        others = self.positions[row]                                                        # (E, 2)
        state = world.state
        dx = state.px[:, columns, None] - others[:, 0]
        dy = state.py[:, columns, None] - others[:, 1]
        distance2 = dx * dx + dy * dy                                                       # (B, S, E); NaN absent
        limit = self.contact[columns]                                                        # (S, E)
        if world.frame == self.end:
            limit = np.where((columns == self.planned)[:, None], self.headway[columns], limit)
        hit = ((distance2 <= limit) & simulated[:, columns, None]).any(axis=(0, 1))
        if hit.any():
            self.violators.update(self.excluded[k] for k in np.flatnonzero(hit))


def _step(world: World, frames: int, guard: _RestrictionGuard | None) -> None:
    """Advance ``frames`` steps, checking the guard after each. A rollout that broke its restriction is finished
    anyway, to collect every left-out body that came near (fewer re-runs than stopping at the first)."""
    for _ in range(frames):
        world.step()
        if guard is not None:
            guard.check(world)


def _plan_candidates(world: World, body_id: int, frame: int, horizon: int, guard: _RestrictionGuard | None) -> Plan:
    """``planner.simulate_candidates`` (no profile) with the guard checked at every step."""
    if guard is None:
        return simulate_candidates(world, body_id, frame, horizon)
    containing = world.lanes_containing(body_id)
    options = lane_options(world.recording.road_map, containing, world.config.follow_successors)
    candidates = candidate_grid(frame, options, world.recording.meta.frame_rate)
    worlds = world.batch_size
    trial = world.clone(len(candidates))
    trial.do(body_id, candidates.tiled(worlds), frame)
    _step(trial, horizon, guard)
    outcome = trial.outcome([body_id])
    shaped = Outcome(*(np.asarray(getattr(outcome, name)).reshape(worlds, len(candidates))
                       for name in ("lane_transitions", "final_speed", "dist_headway", "max_env_force",
                                    "action_done", "present")),
                     body_ids=outcome.body_ids, frame=outcome.frame)
    return Plan(candidates, shaped, reward_features(shaped, RewardProfile()), None, None)


def _batched_plan(recording: Recording, bodies: Sequence[int], first: int, start: int, horizon: int,
                  affected_id: int, causes: Sequence[CausingAction], twin: str, config: WorldConfig,
                  excluded: Sequence[int] | None) -> tuple[Plan, set[int]]:
    """The one batched rollout of an affected action (module docstring) and the left-out bodies (of ``excluded``)
    that a simulated body came near (the plan is only valid when there are none)."""
    world = World.from_recording(recording, first, bodies, last_frame=start + horizon, config=config)
    count = len(causes)
    batch = world.clone(1 + count * (2 if twin == "symmetric" else 1))
    for n, cause in enumerate(causes):
        batch.do(cause.agent_id, cause.previous.action, cause.start_frame, worlds=[1 + n], causing=True)
        if twin == "symmetric":
            batch.do(cause.agent_id, cause.action.action, cause.start_frame, worlds=[1 + count + n], causing=True)
    guard = None if excluded is None else _RestrictionGuard(recording, batch, excluded, first, start + horizon,
                                                            affected_id)
    _step(batch, start - first, guard)
    plan = _plan_candidates(batch, affected_id, start, horizon, guard)
    return plan, (set() if guard is None else guard.violators)


def twin_tests(recording: Recording, affected_id: int, actions: Sequence[TimedAction], index: int,
               causes: Sequence[CausingAction] = (), *, threshold: float = 0.0, twin: str = "asymmetric",
               config: WorldConfig | None = None, timeline: RecordedTimeline | None = None,
               restrict_bodies: bool = True, profile: RewardProfile | None = None,
               body_pool: Sequence[int] | None = None) -> AffectedResult:
    """Learn the profile of affected action ``index`` of ``affected_id`` (extracted ``actions``) and run the twin test
    of every cause in ``causes``, all in one batched rollout (module docstring).

    Args:
        threshold: λ_a ≥ 0.  twin: one of TWIN_FORMS.  config: WorldConfig.
        timeline: RecordedTimeline for the observed outcome (built over the action when not given).
        restrict_bodies: only the bodies ``interacting_bodies`` keeps (else every track alive in the window).
        profile: use this profile instead of learning one (the learnt-profile report is still computed).
        body_pool: bodies the World may contain (default: every track of the recording).
    """
    if twin not in TWIN_FORMS:
        raise ConfigError(f"twin must be one of {TWIN_FORMS}, got {twin!r}")
    if not (isinstance(threshold, (int, float)) and threshold >= 0):
        raise ConfigError(f"the link threshold λ_a must be a number >= 0, got {threshold!r}")
    config = WorldConfig() if config is None else config
    tic = time.perf_counter()
    start = int(actions[index].start_frame)
    horizon = action_horizon(recording, affected_id, actions, index)
    track = recording.track(affected_id)
    if horizon < 1 or not track.first_frame < start < track.last_frame:
        raise SceneError(f"action {index} of body {affected_id} (frame {start}, horizon {horizon}) cannot be planned: "
                         f"it must start inside the body's life {track.first_frame}..{track.last_frame}, before its "
                         f"end")
    for cause in causes:
        if cause.agent_id == affected_id or not cause.start_frame < start:
            raise ConfigError(f"cause {cause.agent_id} action {cause.index} (frame {cause.start_frame}) cannot cause "
                              f"body {affected_id}'s action at frame {start}")
    end = start + horizon
    first = min([start, *(c.start_frame for c in causes)])
    if timeline is None:
        timeline = RecordedTimeline(recording, start, end, body_pool, config, observed_ids=[affected_id])
    observed = timeline.observed(affected_id, start, horizon)
    simulated = {affected_id: start, **{c.agent_id: c.start_frame for c in causes}}
    pool = recording.track_ids if body_pool is None else tuple(int(i) for i in body_pool)
    alive = tuple(sorted({int(i) for i in pool if recording.track(i).last_frame >= first
                          and recording.track(i).first_frame <= end} | set(simulated)))
    plan = None
    reruns = 0
    if restrict_bodies:
        bodies = set(interacting_bodies(recording, simulated, first, end, planned=affected_id, candidates=alive,
                                        max_speed=RESTRICTION_SPEED))
        for _ in range(RESTRICTION_ROUNDS):
            excluded = [i for i in alive if i not in bodies]
            plan, violators = _batched_plan(recording, sorted(bodies), first, start, horizon, affected_id, causes,
                                            twin, config, excluded)
            if not violators:
                break
            plan = None
            reruns += 1
            bodies |= violators
        bodies = tuple(sorted(bodies))
    if plan is None:
        bodies = alive
        plan, _ = _batched_plan(recording, bodies, first, start, horizon, affected_id, causes, twin, config, None)
    worlds = plan.features.shape[0]
    count = len(causes)
    rolled = time.perf_counter()
    rate = recording.meta.frame_rate
    learnt = fit_profile(plan, observed, actions[index], body_id=affected_id, action_index=index, horizon=horizon,
                         frame_rate=rate)
    weights = learnt.profile if profile is None else profile
    best = first_best(rewards(plan.features, weights))
    candidates = plan.candidates
    pairs = []
    for n, cause in enumerate(causes):
        factual_world = 0 if twin == "asymmetric" else 1 + count + n
        counter_world = 1 + n
        f, c = int(best[factual_world]), int(best[counter_world])
        factual, counter = candidates.action(f), candidates.action(c)
        impact = float(action_distance(factual, counter, rate))
        pairs.append(PairResult(
            cause_id=cause.agent_id, cause_index=cause.index, effect_id=int(affected_id), effect_index=int(index),
            twin=twin, threshold=float(threshold), impact=impact, linked=bool(impact > threshold),
            factual_best=factual, counterfactual_best=counter, factual_index=f, counterfactual_index=c,
            factual_outcome=outcome_row(plan.outcome, factual_world, f),
            counterfactual_outcome=outcome_row(plan.outcome, counter_world, c)))
    done = time.perf_counter()
    return AffectedResult(learnt, tuple(pairs), tuple(bodies), worlds, len(candidates), rolled - tic,
                          done - rolled, reruns)
