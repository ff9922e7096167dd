"""The twin worlds of several affected actions in one World (``twins`` module docstring, "Batching"):
``TwinSweep``, which steps world 0's candidates, the interventions' worlds and the pairs forked from them when A
comes within contact reach of C or C's gap keeping would slow for A.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from simcars.envs.world import (
    GAP_DECEL,
    GAP_RANGE,
    GAP_REACTION,
    GAP_STANDSTILL,
    Candidates,
    Outcome,
    Plan,
    World,
    boxes_overlap,
    planning_candidates,
    reward_features,
    tracks_in_window,
)
from simcars.replay import ConfigError, Recording

from .config import AnalysisConfig
from .forking import gap_pairs, near_pairs
from .twin_pairs import AffectedAction, CausingAction, recorded_followers

__all__ = ["FORK_SLACK", "GAP_FORK_SLACK", "TwinSweep"]


#: Slack (m) of the fork test, so that rounding never keeps a world shared that contact could separate.
FORK_SLACK = 1e-6
#: Slack (m/s) of the gap-keeping fork test, likewise for a safe speed that could change C's speed goal.
GAP_FORK_SLACK = 1e-9


class _Job:
    """One affected action inside a TwinSweep: its candidates and rows of the sweep's World (world 0's candidates
    ``base`` (K,), the carriers of its causes ``carriers`` (W − 1,), the forked pairs ``forks`` with their (w, k)
    ``fork_keys``), the pairs not yet forked ``pending`` (W − 1, K) and the squared contact reach of A and each
    cause (W − 1, 1); the state columns of A and of each carrier's cause."""

    def __init__(self, affected: AffectedAction, candidates: Candidates, cause_ids: list[int], base: np.ndarray,
                 carriers: np.ndarray, reach2: np.ndarray, agent_column: int, cause_columns: np.ndarray):
        self.affected, self.candidates, self.cause_ids = affected, candidates, cause_ids
        self.base, self.carriers, self.reach2 = base, carriers, reach2
        self.agent_column, self.cause_columns = agent_column, cause_columns
        self.forks = np.zeros(0, dtype=np.int64)
        self.fork_keys = np.zeros((2, 0), dtype=np.int64)
        self.pending = np.ones((len(cause_ids), len(candidates)), dtype=bool)
        self.world_steps = 0

    @property
    def rows(self) -> np.ndarray:
        return np.concatenate([self.base, self.carriers, self.forks])


class TwinSweep:
    """Every candidate of several affected actions in all their twin worlds, in ONE World stepped once per frame
    (``twins`` module docstring, "Batching").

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
    outcomes equal those of ``simulate_candidates`` on the twin worlds (``tests/analysis/test_twins.py``); a cause
    that never comes near A's candidates costs one world instead of K.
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
                   offset + count + np.arange(len(carriers)), reach2, a, c)
        forking = self._forking(job) | self._gap_forking(job)
        if forking.any():
            self._add_forks([(job, self._fork(job, forking, self.world, job.base, job.carriers))])
        return job

    def _forking(self, job: _Job) -> np.ndarray:
        """(W − 1, K) pairs of ``job`` not yet forked whose A is within reach of C (simulated or recorded) now."""
        s = self.world.state
        if not job.pending.any():
            return job.pending.copy()
        return near_pairs(s.px, s.py, s.present, job.base, job.carriers, job.agent_column, job.cause_columns,
                          job.reach2[:, 0], job.pending)

    def _gap_forking(self, job: _Job) -> np.ndarray:
        """(W − 1, K) pairs of ``job`` not yet forked whose C keeps a gap and would now slow for A's candidate: C's
        safe speed behind A (candidate k of world 0) is below the speed goal C follows in its carrier, where A is
        absent (``controller`` "Gap keeping": the goal is the minimum over the bodies ahead, so a larger safe speed
        changes nothing). A small slack makes the test conservative."""
        s = self.world.state
        c = job.cause_columns
        keeping = s.keeps_gap[job.carriers, c] == 1
        if not keeping.any() or not job.pending.any():
            return np.zeros_like(job.pending)
        goal = np.minimum(s.speed_goal[job.carriers, c], self.world.gap_speed_limits(job.carriers, c))
        g = self.world.geometry
        return gap_pairs(s.px, s.py, s.vx, s.vy, s.cos_h, s.sin_h, s.present, g.half_length, g.half_width, job.base,
                         job.carriers, job.agent_column, c, goal, keeping, job.pending,
                         GAP_RANGE, GAP_DECEL, GAP_REACTION, GAP_STANDSTILL, GAP_FORK_SLACK)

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
                assert before is not None, "live is not empty"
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
        outcome = Outcome(**shaped, body_ids=np.array([agent]), frame=self.world.frame)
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
            a_px, a_py, a_cos, a_sin, a_hl, a_hw = (np.full(len(others), v) for v in (
                s.px[row, c], s.py[row, c], s.cos_h[row, c], s.sin_h[row, c], half_length[c], half_width[c]))
            hit = boxes_overlap(a_px, a_py, a_cos, a_sin, a_hl, a_hw, s.px[row, others], s.py[row, others],
                                s.cos_h[row, others], s.sin_h[row, others], half_length[others], half_width[others])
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
