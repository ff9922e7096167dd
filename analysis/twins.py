"""The twin-world test: did agent C's action cause agent A's action?

For an affected action a_A of agent A (start t_a, horizon H frames, learnt reward profile W) and a causing agent C
whose action k is in force at t_a (start_k < t_a and (k is C's last action or start_{k+1} ≥ t_a)), the
*counterfactual* world is the one where C did not take action k: from t_c = start_k C is simulated (controller +
dynamics) holding its previous action k − 1 — the intervention ``do(C, action_{k−1}, t_c)`` on C's controller input,
as the reference does. A is planned at t_a with W fixed in the factual and the counterfactual world (every
candidate simulated, the first strict argmax kept), and

    link C → A  iff  d_a(best_factual, best_counterfactual) > λ_a  and C did not crash (below)
                                                                   (strict; NaN never links)

The cause always starts before the effect (start_k < t_a), so a link runs forward in time, and in the SCM C's
intervention is upstream of A's planning. What keeps links running from the cause to the effect (README, "Which
way the links run") — each an ``AnalysisConfig`` switch, all off in ``AnalysisConfig.reference()``:

- Reflexes. C holds its earlier *decision*, not a blindness to the car ahead: its controller keeps a safe gap to
  every body ahead of it (``WorldConfig.causing_keeps_gap``, ``controller`` "Gap keeping"). In the reference, a
  follower that braked for its leader keeps its faster previous action in its counterfactual, runs into the leader's
  braking candidates, and the leader's best plan changes to escape — a link from the follower to the leader that no
  driver model would draw.
- Right of way. A's candidates feel only the contacts A is at fault for (``World.do``'s ``right_of_way``,
  ``contacts`` "Fault"): the recorded drivers around A replay their logs and cannot react to A's alternative
  actions, so one that would run into A from behind does not push it.
- Followers. A cause that follows A in its lane at t_a (``recorded_followers``) is left out of A's factual
  candidate worlds: its blind replay would run into A's alternatives there, while its counterfactual self keeps
  its gap — it can only affect A by contact, as A's metrics look ahead. In its own counterfactual world it is
  simulated as usual.
- Horizon. The outcome of a candidate is read at most ``outcome_horizon_s`` = 5 s after t_a, the candidate grid's
  longest goal time; beyond it one held goal no longer describes a driver (the reference simulates to the next
  action, up to 18 s on the convoy scenes, over which almost every candidate crashes).
- Continued logs and onsets (``WorldConfig.continue_logs``, ``ExtractionParams.refine_starts``): a leader that
  leaves the camera's view drives on, so its follower's outcome still sees it, and it can still be a cause;
  manoeuvre starts are found to the frame, so a follower reacting 0.3 s after its leader does not seem to act first.

First actions. The reference never tests C's action 0: it has no previous action. But action 0 is what C does
from the moment it is first seen, often the very manoeuvre A answers. Its counterfactual keeps what the record
starts with (``held_action``: the recorded speed and lane at the action's start, held from there).
``first_action=False`` restores the reference's pairs. (A's own action 0 is never explained: no cause can start
before A is seen.)

Crashed counterfactuals. A pair links only if C's *first* collision (|F_env| > F_lim = 1000 N, the collision
metric's limit) in its counterfactual world — where A follows its record — is with A or comes after t_a + H
(``TwinSweep`` notes the boxes C's box overlaps at that frame; a body outside the World's state counts as someone
else): from a pile-up on, A's changed best action says nothing about C's decision. With gap keeping such crashes
are rare. ``discard_crashed=False`` keeps such pairs, as the reference does.

Two twin forms:
- ``asymmetric`` (the reference): in the factual world C replays its record; only the counterfactual simulates C,
  so C's simulation error also separates the two worlds.
- ``symmetric`` (the default): C is simulated from t_c in both worlds — with its actual actions (k and the later
  ones, switched at their start frames) in the factual world, holding k − 1 in the counterfactual — so only the
  intervention differs, at the price of C's simulation error in the factual world too.

Batching (``TwinSweep``): all affected actions of a scene share ONE World, stepped once per frame from the earliest
t_c: world 0 the recorded world (learning, and the asymmetric factual world), one world per distinct intervention
(counterfactual, and for the symmetric form factual) from its t_c to the last t_a that needs it (a counterfactual
one to the last t_a + H, for its crashes) — an intervention's world does not depend on the affected action — and,
from each affected action's t_a to t_a + H, its candidates: world 0 cloned per candidate, with the twin worlds'
candidates *forked* from them only when A can affect C or C can affect A (until then they are the same simulation;
``TwinSweep``). The profile W is learnt from world 0's candidates (``profiles``) and scores every world.

Bodies: the World's state holds only the affected and the causing agents; every other track alive in the window
is a *replayed* body (``simcars.envs.replayed``): kept once for all worlds, it replays its log, pushes the
simulated bodies and counts for their headway and their gap keeping, exactly as a recorded body of the state would
(``tests/test_twins.py`` checks the equality with a World holding every body; up to the order of summation when
three or more bodies touch one), while the cost per world stays that of the few simulated bodies.
"""

from __future__ import annotations

import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from simcars.envs import Action, BodyMode, Outcome, World
from simcars.envs.contacts import boxes_overlap
from simcars.envs.controller import GAP_RANGE, safe_speed
from simcars.envs.extraction import TimedAction, recorded_speed
from simcars.envs.recorded import tracks_in_window
from simcars.envs.planner import (Candidates, Plan, RewardProfile, first_best, planning_candidates,
                                  reward_features, rewards)
from simcars.replay import ConfigError, Recording, SceneError

from .config import TWIN_FORMS, AnalysisConfig
from .profiles import (LearntProfile, RecordedTimeline, action_dict, action_distance, action_horizon, fit_profile,
                       outcome_row)

__all__ = ["TWIN_FORMS", "AffectedAction", "AffectedResult", "CausingAction", "PairResult", "TwinSweep",
           "action_in_force", "affected_action", "causing_action", "held_action", "kept_action", "run_twin_tests",
           "twin_tests"]

def action_in_force(actions: Sequence[TimedAction], frame: int, first_action: bool = True) -> int | None:
    """Index k of the action in force at ``frame`` (start_k < frame and (k last or start_{k+1} ≥ frame)), or None;
    with ``first_action`` False action 0 is never a cause (the reference, §12.11)."""
    for k in range(0 if first_action else 1, len(actions)):
        if actions[k].start_frame < frame and (k == len(actions) - 1 or actions[k + 1].start_frame >= frame):
            return k
    return None


def held_action(recording: Recording, agent_id: int, action: TimedAction) -> TimedAction:
    """What an agent did before its first extracted ``action``, as far as the record shows: keep the recorded
    longitudinal speed (m/s, at least 0) and the lane of the action's start, from that start on."""
    track = recording.track(agent_id)
    start = int(action.start_frame)
    speed = recorded_speed(track, recording.meta.dataset, recording.meta.frame_rate)[start - track.first_frame]
    return TimedAction(start, max(float(speed), 0.0), start, action.lane, start)


def kept_action(recording: Recording, agent_id: int, actions: Sequence[TimedAction], index: int) -> TimedAction:
    """The action an agent keeps in the counterfactual of its action ``index``: action ``index`` − 1, or for
    action 0 its ``held_action``."""
    return actions[index - 1] if index else held_action(recording, agent_id, actions[0])


@dataclass(frozen=True)
class CausingAction:
    """Agent ``agent_id``'s action ``index`` (``action``) in force at the affected action's start, and the
    previous action it keeps in the counterfactual world; the intervention starts at ``start_frame`` = t_c."""

    agent_id: int
    index: int
    action: TimedAction
    previous: TimedAction
    later: tuple[TimedAction, ...] = ()

    @property
    def start_frame(self) -> int:
        return int(self.action.start_frame)


def causing_action(recording: Recording, agent_id: int, actions: Sequence[TimedAction], frame: int,
                   first_action: bool = True, after_log: bool = False) -> CausingAction | None:
    """The CausingAction of ``agent_id`` at affected frame ``frame``, or None when it has no action in force (none
    but action 0 when ``first_action`` is False), its record does not cover ``frame`` (it has left the field of
    view; with ``after_log`` — the World continues logs, ``WorldConfig.continue_logs`` — it is still a cause), or
    its action starts where it cannot be simulated. The previous action is ``kept_action``."""
    k = action_in_force(actions, frame, first_action)
    if k is None:
        return None
    track = recording.track(agent_id)
    start = int(actions[k].start_frame)
    if (track.last_frame < frame and not after_log) or not track.first_frame < start < track.last_frame:
        return None
    return CausingAction(int(agent_id), k, actions[k], kept_action(recording, agent_id, actions, k),
                         tuple(actions[k + 1:]))


@dataclass(frozen=True, eq=False)
class PairResult:
    """One twin-world test: cause (agent, action index) → effect (agent, action index) in twin form ``twin``.

    Attributes:
        impact: d_a(factual best, counterfactual best) (NaN when both best speeds are 0).
        cause_crashed: C's first collision (|F_env| > F_lim) in its counterfactual world, where A follows its
            record, came by A's t_a + H and was with someone other than A (module docstring, "Crashed
            counterfactuals").
        linked: ``links_at(threshold, discard_crashed)`` with the analysis's choice of ``discard_crashed``.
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
    cause_crashed: bool = False

    def links_at(self, threshold: float, discard_crashed: bool = True) -> bool:
        """Whether the pair links at λ_a = ``threshold`` (``decide``)."""
        return self.decide(self.impact, self.cause_crashed, threshold, discard_crashed)

    @staticmethod
    def decide(impact: float, cause_crashed: bool, threshold: float, discard_crashed: bool) -> bool:
        """The link rule: impact > λ_a (strict; NaN never links), and C did not crash in its counterfactual world
        unless crashed counterfactuals are kept (``discard_crashed`` False)."""
        return bool(impact > threshold) and not (cause_crashed and discard_crashed)

    def as_dict(self, frame_rate: float = 25.0, first_frame: int = 0) -> dict:
        return {"cause_id": self.cause_id, "cause_action": self.cause_index, "effect_id": self.effect_id,
                "effect_action": self.effect_index, "twin": self.twin, "impact": self.impact,
                "cause_crashed": self.cause_crashed, "linked": self.linked,
                "factual_best": action_dict(self.factual_best, frame_rate, first_frame),
                "counterfactual_best": action_dict(self.counterfactual_best, frame_rate, first_frame),
                "factual_outcome": dict(self.factual_outcome),
                "counterfactual_outcome": dict(self.counterfactual_outcome)}


@dataclass(frozen=True, eq=False)
class AffectedResult:
    """Everything about one affected action: its learnt profile, the tested pairs, the World's bodies (simulated and
    replayed), the number of worlds before candidates (1 recorded + counterfactuals + symmetric factuals) and of
    candidates, and how many candidate world-steps were simulated (``simulated_world_steps``; without forking it
    would be worlds × candidates × horizon)."""

    profile: LearntProfile
    pairs: tuple[PairResult, ...]
    bodies: tuple[int, ...]
    worlds: int
    candidates: int
    simulated_world_steps: int


@dataclass(frozen=True)
class AffectedAction:
    """An affected action to test: agent ``agent_id``'s action ``index`` (``action``, from t_a), its horizon H
    (frames) and the causing actions in force at t_a."""

    agent_id: int
    index: int
    action: TimedAction
    horizon: int
    causes: tuple[CausingAction, ...]

    @property
    def start_frame(self) -> int:
        return int(self.action.start_frame)

    @property
    def end_frame(self) -> int:
        return self.start_frame + self.horizon

    @property
    def key(self) -> tuple[int, int]:
        return self.agent_id, self.index


#: Slack (m) of the fork test, so that rounding never keeps a world shared that contact could separate.
FORK_SLACK = 1e-6
#: Slack (m/s) of the gap-keeping fork test, likewise for a safe speed that could change C's speed goal.
GAP_FORK_SLACK = 1e-9


class _Job:
    """One affected action inside a TwinSweep: its candidates and rows of the sweep's World (world 0's candidates
    ``base`` (K,), the carriers of its causes ``carriers`` (W − 1,), the forked pairs ``forks`` with their (w, k)
    ``fork_keys``), the pairs not yet forked ``pending`` (W − 1, K) and the squared contact reach of A and each
    cause (W − 1, 1)."""

    def __init__(self, affected: AffectedAction, candidates: Candidates, cause_ids: list[int], base: np.ndarray,
                 carriers: np.ndarray, reach2: np.ndarray):
        self.affected, self.candidates, self.cause_ids = affected, candidates, cause_ids
        self.base, self.carriers, self.reach2 = base, carriers, reach2
        self.forks = np.zeros(0, dtype=np.int64)
        self.fork_keys = np.zeros((2, 0), dtype=np.int64)
        self.pending = np.ones((len(cause_ids), len(candidates)), dtype=bool)
        self.world_steps = 0

    @property
    def rows(self) -> np.ndarray:
        return np.concatenate([self.base, self.carriers, self.forks])


class TwinSweep:
    """Every candidate of several affected actions in all their twin worlds, in ONE World stepped once per frame
    (module docstring, "Batching").

    The World starts at the earliest t_c (or t_a) with world 0 the recorded world; each distinct intervention of the
    causes gets its world at its t_c — world 0 cloned, since until t_c nothing differs — and keeps it until the last
    affected action that needs it has started (an intervention's world does not depend on the affected action:
    everyone else replays the log), a counterfactual one until that action has ended: C's first crash there
    (``_record_crashes``) decides ``PairResult.cause_crashed``. At an affected action's t_a its worlds join: world 0
    cloned per candidate (the causes following A left out, ``recorded_followers``), and per cause a *carrier* — the
    intervention's world with A removed. Candidate k of a twin world w follows candidate k of world 0 exactly as long
    as neither can affect the other: A stays out of contact reach (sum of the half diagonals) of C — C's simulated
    box in the carrier and C's recorded box in world 0 — and, where C keeps a gap, C's safe speed behind A's
    candidate stays above the speed goal C follows in the carrier (C's goal is the minimum over the bodies ahead).
    A pair (w, k) that comes within contact reach at frame f + 1 *forks*: it is rebuilt from frame f (world 0's
    candidate k with C's state from the carrier) and simulated on its own; one whose C would slow for A forks at the
    frame itself, before C's controls are computed. At t_a + H the outcomes are read (a pair that never forked
    takes world 0's candidate k with C from the carrier, for A's headway to C) and the action's worlds leave. The
    outcomes equal those of ``simulate_candidates`` on the twin worlds (``tests/test_twins.py``); a cause that never
    comes near A's candidates costs one world instead of K.
    """

    def __init__(self, recording: Recording, affected: Sequence[AffectedAction], config: AnalysisConfig,
                 body_pool: Sequence[int] | None = None):
        if not affected:
            raise ConfigError("a TwinSweep needs at least one affected action")
        self.config, self.affected, self.twin = config, list(affected), config.twin
        self.metrics = config.metrics
        causes = [c for a in affected for c in a.causes]
        first = min([*(a.start_frame for a in affected), *(c.start_frame for c in causes)])
        last = max(a.end_frame for a in affected)
        simulated = sorted({a.agent_id for a in affected} | {c.agent_id for c in causes})
        window = {t.id for t in tracks_in_window(recording, first, last, config.world.continue_logs)}
        pool = window if body_pool is None else window & {int(i) for i in body_pool}
        self.bodies = tuple(sorted(pool | set(simulated)))
        self.world = World.from_recording(recording, first, simulated, last_frame=last, config=config.world,
                                          replayed=[i for i in self.bodies if i not in simulated])
        interventions: dict[tuple[int, int, str], tuple[CausingAction, int]] = {}          # key → (cause, last t_a)
        for a in affected:
            for cause in a.causes:
                for key in self._keys(cause):
                    last_use = a.end_frame if key[2] == "counterfactual" else a.start_frame    # crashes: to t_a + H
                    known = interventions.get(key, (cause, last_use))[1]
                    interventions[key] = (cause, max(known, last_use))
        self._starting: dict[int, list[tuple[tuple[int, int, str], CausingAction]]] = {}     # t_c → interventions
        self._expiring: dict[int, list[tuple[int, int, str]]] = {}                          # last use → interventions
        for key, (cause, last_use) in interventions.items():
            self._starting.setdefault(cause.start_frame, []).append((key, cause))
            self._expiring.setdefault(last_use, []).append(key)
        self._row: dict[tuple[int, int, str], int] = {}          # intervention → its row in the World, while alive
        self._crashes: dict[tuple[int, int, str], frozenset] = {}           # key → partners in C's first crash

    def _keys(self, cause: CausingAction) -> list[tuple[int, int, str]]:
        variants = ("counterfactual", "factual") if self.twin == "symmetric" else ("counterfactual",)
        return [(cause.agent_id, cause.index, v) for v in variants]

    def run(self) -> dict[tuple[int, int], tuple[Plan, int, np.ndarray]]:
        """(agent, index) → (Plan of the affected action's candidates in its twin worlds, as ``simulate_candidates``
        would give for worlds [recorded, counterfactuals..., symmetric factuals...]; candidate world-steps
        simulated; per cause whether C crashed in its counterfactual world, ``PairResult.cause_crashed``)."""
        waiting = sorted(self.affected, key=lambda a: (a.start_frame, a.agent_id, a.index))
        live: list[_Job] = []
        plans = {}
        while waiting or live:
            frame = self.world.frame
            for job in [j for j in live if j.affected.end_frame == frame]:
                plans[job.affected.key] = (self._finish(job), job.world_steps, self._crashed(job))
                live.remove(job)
                self._drop(job.rows, live)
            self._intervene(frame)
            while waiting and waiting[0].start_frame == frame:
                live.append(self._start(waiting.pop(0)))
            if frame in self._expiring:
                self._drop(np.array([self._row.pop(key) for key in self._expiring[frame]]), live)
            if waiting or live:
                self._advance(live)
        return plans

    def _intervene(self, frame: int) -> None:
        """Add the worlds of the interventions starting at ``frame``: until t_c an intervention's world is world 0
        (the recorded world), so it is world 0 cloned and intervened on at t_c."""
        starting = self._starting.get(frame)
        if not starting:
            return
        worlds = self.world.select([0]).clone(len(starting))
        for row, ((_, _, variant), cause) in enumerate(starting):
            action = cause.previous if variant == "counterfactual" else cause.action
            later = [(a.start_frame, a.action) for a in cause.later] if variant == "factual" else ()
            worlds.do(cause.agent_id, action.action, frame, worlds=[row], causing=True, then=later)
        for row, (key, _) in enumerate(starting):
            self._row[key] = self.world.batch_size + row
        self.world = self.world.join(worlds)

    def _start(self, affected: AffectedAction) -> _Job:
        frame, agent = affected.start_frame, affected.agent_id
        candidates = planning_candidates(self.world, agent, frame)           # world 0 is the recorded world
        count = len(candidates)
        carriers = [self._row[(c.agent_id, c.index, "counterfactual")] for c in affected.causes]
        if self.twin == "symmetric":
            carriers += [self._row[(c.agent_id, c.index, "factual")] for c in affected.causes]
        cause_ids = [c.agent_id for c in affected.causes] * (2 if self.twin == "symmetric" else 1)
        joining = self.world.select([0]).clone(count).join(self.world.select(carriers))
        joining.do(agent, candidates.tiled(1), frame, worlds=np.arange(count),
                   right_of_way=self.config.affected_right_of_way)
        joining.remove(agent, worlds=np.arange(count, count + len(carriers)))
        if self.config.followers_yield:
            for follower in recorded_followers(self.world, agent, {c.agent_id for c in affected.causes}):
                joining.remove(follower, worlds=np.arange(count))
        offset = self.world.batch_size
        self.world = self.world.join(joining)
        a = self.world.column(agent)
        c = np.array([self.world.column(i) for i in cause_ids], dtype=np.int64)
        half_diagonal = self.world.geometry.half_diagonal
        reach2 = ((half_diagonal[a] + half_diagonal[c] + FORK_SLACK) ** 2)[:, None]
        job = _Job(affected, candidates, cause_ids, offset + np.arange(count),
                   offset + count + np.arange(len(carriers)), reach2)
        forking = self._forking(job) | self._gap_forking(job)
        if forking.any():
            self._add_forks([(job, self._fork(job, forking, self.world, job.base, job.carriers))])
        return job

    def _forking(self, job: _Job) -> np.ndarray:
        """(W − 1, K) pairs of ``job`` not yet forked whose A is within reach of C (simulated or recorded) now."""
        s = self.world.state
        a = self.world.column(job.affected.agent_id)
        c = np.array([self.world.column(i) for i in job.cause_ids], dtype=np.int64)
        ax, ay = s.px[job.base, a], s.py[job.base, a]                                         # (K,)
        cx, cy = s.px[job.carriers, c][:, None], s.py[job.carriers, c][:, None]              # (W − 1, 1)
        near_simulated = ((ax - cx) ** 2 + (ay - cy) ** 2 <= job.reach2) & (s.present[job.carriers, c] == 1)[:, None]
        rx, ry = s.px[job.base][:, c].T, s.py[job.base][:, c].T                                # (W − 1, K)
        near_recorded = ((ax - rx) ** 2 + (ay - ry) ** 2 <= job.reach2) & (s.present[job.base][:, c].T == 1)
        return job.pending & (near_simulated | near_recorded)

    def _gap_forking(self, job: _Job) -> np.ndarray:
        """(W − 1, K) pairs of ``job`` not yet forked whose C keeps a gap and would now slow for A's candidate: C's
        safe speed behind A (candidate k of world 0) is below the speed goal C follows in its carrier, where A is
        absent (``controller`` "Gap keeping": the goal is the minimum over the bodies ahead, so a larger safe speed
        changes nothing). A small slack makes the test conservative."""
        s = self.world.state
        keeping = s.keeps_gap[job.carriers, [self.world.column(i) for i in job.cause_ids]] == 1
        if not keeping.any():
            return np.zeros_like(job.pending)
        a = self.world.column(job.affected.agent_id)
        c = np.array([self.world.column(i) for i in job.cause_ids], dtype=np.int64)
        limit = self.world.gap_speed_limits(job.carriers, c)
        goal = np.minimum(s.speed_goal[job.carriers, c], limit)[:, None]                       # (W − 1, 1)
        cx, cy = s.px[job.carriers, c][:, None], s.py[job.carriers, c][:, None]
        cos_c, sin_c = s.cos_h[job.carriers, c][:, None], s.sin_h[job.carriers, c][:, None]
        dx, dy = s.px[job.base, a] - cx, s.py[job.base, a] - cy                                # (W − 1, K)
        along = cos_c * dx + sin_c * dy
        g = self.world.geometry
        width = g.half_width[a] + g.half_width[c][:, None]
        ahead = (along > 0.0) & (along <= GAP_RANGE) & (dx * dx + dy * dy < along * along + width * width)
        ahead &= (s.present[job.base, a] == 1) & (s.present[job.carriers, c] == 1)[:, None]
        leader_speed = s.vx[job.base, a] * cos_c + s.vy[job.base, a] * sin_c
        safe = safe_speed(along - g.half_length[a] - g.half_length[c][:, None], leader_speed)
        return job.pending & keeping[:, None] & ahead & (safe < goal + GAP_FORK_SLACK)

    def _fork(self, job: _Job, pairs: np.ndarray, source: World, base: np.ndarray, carriers: np.ndarray) -> World:
        """The worlds of ``pairs``: world 0's candidate k with C's state from carrier w (rows of ``source``)."""
        w, k = np.nonzero(pairs)
        job.pending[w, k] = False
        job.fork_keys = np.concatenate([job.fork_keys, np.stack([w, k])], axis=1)
        return source.graft(base[k], source, carriers[w], [job.cause_ids[i] for i in w])

    def _add_forks(self, forks: list[tuple[_Job, World]]) -> None:
        """Append forked worlds (at the current frame) to the World, job by job."""
        for job, world in forks:
            job.forks = np.concatenate([job.forks, self.world.batch_size + np.arange(world.batch_size)])
            self.world = self.world.join(world)

    def _advance(self, live: list[_Job]) -> None:
        """One step of everything; pairs that came within reach fork from the state before the step."""
        rows = [np.concatenate([j.base, j.carriers]) for j in live]
        before = self.world.select(np.concatenate(rows)) if live else None
        self.world.step()
        self._record_crashes()
        forks, offset = [], 0
        for job, mine in zip(live, rows):
            job.world_steps += len(job.rows)
            forking = self._forking(job)
            if forking.any():
                count = len(job.base)
                positions = offset + np.arange(len(mine))
                forks.append((job, self._fork(job, forking, before, positions[:count], positions[count:])))
            offset += len(mine)
        if forks:
            stepped = forks[0][1]
            for _, world in forks[1:]:
                stepped = stepped.join(world)
            stepped.step()
            sizes = np.cumsum([0, *(world.batch_size for _, world in forks)])
            self._add_forks([(job, stepped.select(np.arange(lo, hi)))
                             for (job, _), lo, hi in zip(forks, sizes[:-1], sizes[1:])])
        gap_forks = []
        for job in live:                          # C's controls of the coming step would see A: fork from now
            forking = self._gap_forking(job)
            if forking.any():
                gap_forks.append((job, self._fork(job, forking, self.world, job.base, job.carriers)))
        self._add_forks(gap_forks)

    def _finish(self, job: _Job) -> Plan:
        """The job's Plan (outcomes of every (world, candidate) at t_a + H)."""
        agent, count = job.affected.agent_id, len(job.candidates)
        fields = ("lane_transitions", "final_speed", "dist_headway", "max_env_force", "action_done", "present",
                  "max_fault_force")

        def values(world: World) -> dict[str, np.ndarray]:
            outcome = world.outcome([agent])
            return {name: np.asarray(getattr(outcome, name))[:, 0] for name in fields}

        base = values(self.world.select(job.base))
        shaped = {name: np.empty((1 + len(job.carriers), count), dtype=base[name].dtype) for name in fields}
        w, k = np.nonzero(job.pending)
        shared = values(self.world.graft(job.base[k], self.world, job.carriers[w],
                                         [job.cause_ids[i] for i in w])) if len(w) else None
        forked = values(self.world.select(job.forks)) if len(job.forks) else None
        for name in fields:
            shaped[name][0] = base[name]
            if forked is not None:
                shaped[name][job.fork_keys[0] + 1, job.fork_keys[1]] = forked[name]
            if shared is not None:
                shaped[name][w + 1, k] = shared[name]
        outcome = Outcome(*(shaped[name] for name in fields[:-1]), body_ids=np.array([agent]), frame=self.world.frame,
                          max_fault_force=shaped["max_fault_force"])
        return Plan(job.candidates, outcome, reward_features(outcome, self.metrics), None, None)

    def _record_crashes(self) -> None:
        """For every counterfactual intervention whose C collides (|F_env| > F_lim) for the first time now, note the
        state bodies its box overlaps (None for a body outside the state: a replayed one)."""
        keys = [key for key in self._row if key[2] == "counterfactual" and key not in self._crashes]
        if not keys:
            return
        s = self.world.state
        rows = np.array([self._row[key] for key in keys])
        columns = np.array([self.world.column(key[0]) for key in keys])
        force = np.hypot(s.env_fx[rows, columns], s.env_fy[rows, columns])
        half_length, half_width = self.world.geometry.half_length, self.world.geometry.half_width
        for n in np.flatnonzero(force > self.metrics.force_limit):
            row, c = rows[n], columns[n]
            others = np.flatnonzero(s.present[row] == 1)
            others = others[others != c]
            hit = boxes_overlap(*(np.full(len(others), v) for v in (s.px[row, c], s.py[row, c], s.cos_h[row, c],
                                                                      s.sin_h[row, c], half_length[c],
                                                                      half_width[c])),
                                s.px[row, others], s.py[row, others], s.cos_h[row, others], s.sin_h[row, others],
                                half_length[others], half_width[others])
            self._crashes[keys[n]] = frozenset(int(i) for i in self.world.body_ids[others[hit]]) or frozenset({None})

    def _crashed(self, job: _Job) -> np.ndarray:
        """(causes,) bool: C's first crash in its counterfactual world (where A follows its record), by t_a + H, was
        with someone but A."""
        agent = job.affected.agent_id
        return np.array([bool(self._crashes.get((c.agent_id, c.index, "counterfactual"), frozenset()) - {agent})
                         for c in job.affected.causes], dtype=bool)

    def _drop(self, rows: np.ndarray, live: list[_Job]) -> None:
        """Remove worlds ``rows`` (a finished job's, or interventions no action needs any more) and renumber the
        rows of the live jobs and interventions."""
        keep = np.setdiff1d(np.arange(self.world.batch_size), rows)
        self.world = self.world.select(keep)
        renumber = np.full(len(keep) + len(rows), -1, dtype=np.int64)
        renumber[keep] = np.arange(len(keep))
        for other in live:
            other.base, other.carriers, other.forks = (renumber[r] for r in (other.base, other.carriers,
                                                                              other.forks))
        self._row = {key: int(renumber[row]) for key, row in self._row.items()}


def recorded_followers(world: World, agent: int, among: Collection[int], row: int = 0) -> list[int]:
    """The bodies ``among`` (ids) that are RECORDED in ``world``'s state and follow ``agent`` in its lane in world
    ``row`` now: centre behind A's along A's heading, within 100 m, lateral offset below the half-width sum (module
    docstring, "Followers")."""
    s, g = world.state, world.geometry
    a = world.column(agent)
    dx, dy = s.px[row] - s.px[row, a], s.py[row] - s.py[row, a]
    along = s.cos_h[row, a] * dx + s.sin_h[row, a] * dy
    across = -s.sin_h[row, a] * dx + s.cos_h[row, a] * dy
    behind = (along < 0) & (along >= -GAP_RANGE) & (np.abs(across) < g.half_width + g.half_width[a])
    behind &= (s.present[row] == 1) & (world.modes[row] == BodyMode.RECORDED)
    behind[a] = False
    return [int(i) for i in world.body_ids[behind] if int(i) in among]


def affected_action(recording: Recording, agent_id: int, actions: Sequence[TimedAction], index: int,
                    causes: Sequence[CausingAction] = (), max_horizon: int | None = None) -> AffectedAction:
    """The AffectedAction of action ``index`` of ``agent_id``'s extracted ``actions`` with ``causes`` and a horizon
    of at most ``max_horizon`` frames (``profiles.action_horizon``), checked: SceneError when it cannot be planned,
    ConfigError for a cause that cannot precede it."""
    start = int(actions[index].start_frame)
    horizon = action_horizon(recording, agent_id, actions, index, max_horizon)
    track = recording.track(agent_id)
    if horizon < 1 or not track.first_frame < start < track.last_frame:
        raise SceneError(f"action {index} of body {agent_id} (frame {start}, horizon {horizon}) cannot be planned: "
                         f"it must start inside the body's life {track.first_frame}..{track.last_frame}, before its "
                         f"end")
    for cause in causes:
        if cause.agent_id == agent_id or not cause.start_frame < start:
            raise ConfigError(f"cause {cause.agent_id} action {cause.index} (frame {cause.start_frame}) cannot cause "
                              f"body {agent_id}'s action at frame {start}")
    return AffectedAction(int(agent_id), int(index), actions[index], horizon, tuple(causes))


def _check_config(config) -> None:
    if not isinstance(config, AnalysisConfig):
        raise ConfigError(f"config must be an AnalysisConfig, got {type(config).__name__}")


def run_twin_tests(recording: Recording, affected: Sequence[AffectedAction], config: AnalysisConfig = AnalysisConfig(),
                   *, timeline: RecordedTimeline | None = None, profile: RewardProfile | None = None,
                   body_pool: Sequence[int] | None = None) -> tuple[dict[tuple[int, int], AffectedResult], dict]:
    """Learn the profile of every affected action and run the twin test of each of its causes, all in one
    TwinSweep, as ``config`` (an AnalysisConfig) says. Returns ((agent, index) → AffectedResult, timing
    {"learning", "twin_worlds"} in seconds: the sweep's wall time split by candidate world-steps — world 0's
    candidates count as learning — plus the observed outcomes, the fits and the scoring).

    Args:
        timeline: RecordedTimeline for the observed outcomes (built over the actions when not given).
        profile: use this profile instead of learning one (the learnt-profile report is still computed).
        body_pool: bodies the World may contain (default: every track of the recording).
    """
    _check_config(config)
    twin, threshold, metrics = config.twin, config.threshold, config.metrics
    tic = time.perf_counter()
    if timeline is None:
        timeline = RecordedTimeline(recording, min(a.start_frame for a in affected),
                                    max(a.end_frame for a in affected), body_pool, config.world,
                                    observed_ids=sorted({a.agent_id for a in affected}))
    observed = time.perf_counter()
    sweep = TwinSweep(recording, affected, config, body_pool)
    plans = sweep.run()
    swept = time.perf_counter() - observed
    total_steps = sum(steps for _, steps, _ in plans.values())
    learning_steps = sum(len(plans[a.key][0].candidates) * a.horizon for a in affected)
    learning_share = swept * learning_steps / max(total_steps, 1)
    timing = {"learning": observed - tic + learning_share, "twin_worlds": swept - learning_share}
    rate = recording.meta.frame_rate
    results = {}
    for a in affected:
        plan, steps, crashed = plans[a.key]
        tic = time.perf_counter()
        learnt = fit_profile(plan, timeline.observed(a.agent_id, a.start_frame, a.horizon), a.action,
                             body_id=a.agent_id, action_index=a.index, horizon=a.horizon, frame_rate=rate,
                             metrics=metrics)
        fitted = time.perf_counter()
        best = first_best(rewards(plan.features, learnt.profile if profile is None else profile))
        pairs = []
        count = len(a.causes)
        for n, cause in enumerate(a.causes):
            factual_world = 0 if twin == "asymmetric" else 1 + count + n
            counter_world = 1 + n
            f, c = int(best[factual_world]), int(best[counter_world])
            factual, counter = plan.candidates.action(f), plan.candidates.action(c)
            impact = float(action_distance(factual, counter, rate))
            linked = PairResult.decide(impact, bool(crashed[n]), threshold, config.discard_crashed)
            pairs.append(PairResult(
                cause_id=cause.agent_id, cause_index=cause.index, effect_id=a.agent_id, effect_index=a.index,
                twin=twin, threshold=float(threshold), impact=impact, linked=linked,
                factual_best=factual, counterfactual_best=counter, factual_index=f, counterfactual_index=c,
                factual_outcome=outcome_row(plan.outcome, factual_world, f),
                counterfactual_outcome=outcome_row(plan.outcome, counter_world, c),
                cause_crashed=bool(crashed[n])))
        timing["learning"] += fitted - tic
        timing["twin_worlds"] += time.perf_counter() - fitted
        results[a.key] = AffectedResult(learnt, tuple(pairs), sweep.bodies, plan.features.shape[0],
                                        len(plan.candidates), steps)
    return results, timing


def twin_tests(recording: Recording, affected_id: int, actions: Sequence[TimedAction], index: int,
               causes: Sequence[CausingAction] = (), config: AnalysisConfig = AnalysisConfig(), *,
               timeline: RecordedTimeline | None = None, profile: RewardProfile | None = None,
               body_pool: Sequence[int] | None = None) -> AffectedResult:
    """``run_twin_tests`` of one affected action: action ``index`` of ``affected_id``'s extracted ``actions`` with
    ``causes`` and the horizon cap of ``config`` (arguments as ``run_twin_tests``)."""
    _check_config(config)
    affected = affected_action(recording, affected_id, actions, index, causes,
                               config.horizon_frames(recording.meta.frame_rate))
    results, _ = run_twin_tests(recording, [affected], config, timeline=timeline, profile=profile,
                                body_pool=body_pool)
    return results[affected.key]
