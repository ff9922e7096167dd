"""What the agents get after a decision interval of the PettingZoo environment (``pettingzoo_env`` module
docstring): the interval's outcome (with the values captured at the last recorded frame of replayed agents whose
log ends inside the interval), the step's facts (``episode_metrics``; the route facts: ``routes``), why agents
leave, their observations and their infos.

``IntervalResults`` is a base class of ``SimCARSParallelEnv``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from simcars.replay import Recording

from .episode_metrics import agent_summary, collision_partners, logged_positions, metre_or_none, record_step
from .world import METRICS, Outcome, World

if TYPE_CHECKING:
    from .env_config import EnvConfig
    from .env_data import EpisodeFrames
    from .observations import KinematicsObservation
    from .routes import AgentRoutes

__all__ = ["IntervalResults"]


class IntervalResults:
    """The interval-result methods of ``SimCARSParallelEnv`` (see the module docstring)."""

    # The attributes of the environment (``SimCARSParallelEnv._setup``) used here.
    config: EnvConfig
    recording: Recording
    frames: EpisodeFrames
    controlled: bool
    world: World
    agent_ids: np.ndarray
    possible_agents: list[str]
    _columns: np.ndarray
    _lives: np.ndarray
    _log_end: np.ndarray
    _observation: KinematicsObservation
    _arrays: dict[str, np.ndarray]
    _routes: AgentRoutes

    def _capture_rows(self, rows: np.ndarray, frame: int, following: int):
        """Replayed agents whose log ends strictly inside (frame, following): frame → rows (None if none)."""
        if self.controlled:
            return None
        ends = self._log_end[rows]
        inside = (ends > frame) & (ends < following)
        if not inside.any():
            return None
        capture: dict[int, list[int]] = {}
        for a, end in zip(rows[inside], ends[inside]):
            capture.setdefault(int(end), []).append(int(a))
        return capture

    def _snapshot_of(self, a: int) -> tuple:
        """Outcome values and observation of agent row ``a`` at the current frame (its last recorded frame)."""
        outcome = self.world.outcome([int(self.agent_ids[a])])
        base = self._arrays["lt_base"][a]
        values = (int(outcome.lane_transitions[0, 0]) - int(base), float(outcome.final_speed[0, 0]),
                  float(outcome.dist_headway[0, 0]), float(outcome.max_env_force[0, 0]))
        observation = self._observation.observe(self.world, self._columns[[a]], self._arrays["lane_goal"][[a]])[0]
        return values, observation

    def _interval_outcome(self, rows: np.ndarray, captured: dict) -> Outcome:
        """(K,) outcome of the live agents ``rows`` over the interval (``rewards``)."""
        raw = self.world.outcome(self.agent_ids[rows].tolist())
        lt = raw.lane_transitions[0] - self._arrays["lt_base"][rows]
        fs, dh, mef = raw.final_speed[0].copy(), raw.dist_headway[0].copy(), raw.max_env_force[0].copy()
        if captured:
            position = {int(a): k for k, a in enumerate(rows)}
            for a, (values, _) in captured.items():
                k = position[a]
                lt[k], fs[k], dh[k], mef[k] = values
        fault = None if raw.max_fault_force is None else raw.max_fault_force[0]
        return Outcome(lane_transitions=lt, final_speed=fs, dist_headway=dh, max_env_force=mef,
                       action_done=raw.action_done[0], present=raw.present[0], body_ids=raw.body_ids,
                       frame=raw.frame, max_fault_force=fault)

    def _facts(self, rows: np.ndarray, outcome: Outcome, frame: int) -> dict[str, np.ndarray]:
        """The per-step facts of agents ``rows`` at decision ``frame`` (``episode_metrics``), recorded into their
        accumulators: (K,) ``crashed``, ``at_fault``, ``off_road``, ``map_exit`` (left the map along a road),
        ``log_divergence_m``, and ``route_progress_m`` and ``on_route`` (``routes``)."""
        columns = self._columns[rows]
        s = self.world.state
        present = s.present[0, columns] == 1
        positions = np.stack([s.px[0, columns], s.py[0, columns]], axis=1)
        lanes = s.lanes[0, columns]
        off_lanes = present & ~lanes.any(axis=1) if lanes.shape[1] else np.zeros(len(rows), dtype=bool)
        map_exit = np.zeros(len(rows), dtype=bool)
        if off_lanes.any():
            map_exit[off_lanes] = self.recording.road_map.past_end(positions[off_lanes])
        force = self.config.crash_force
        crashed = outcome.max_env_force > force
        at_fault = crashed if outcome.max_fault_force is None else outcome.max_fault_force > force
        off_road = off_lanes & ~map_exit
        divergence = np.full(len(rows), np.nan)
        logged = logged_positions(self.world, self._columns[rows[present]], self._lives[rows[present]], frame)
        divergence[present] = record_step(self._arrays, rows[present], positions[present], logged, crashed[present],
                                          at_fault[present], off_road[present])
        return {"crashed": crashed, "at_fault": at_fault, "off_road": off_road, "map_exit": map_exit,
                "log_divergence_m": divergence, **self._routes.facts(rows, positions, present, lanes)}

    def _ends(self, rows: np.ndarray, facts: dict[str, np.ndarray], frame: int) -> dict[int, str]:
        """Why agents ``rows`` leave at decision ``frame`` (row → reason), for those that do."""
        if self.controlled:
            crashed = facts["crashed"]
            ends = dict.fromkeys(rows[crashed].tolist(), "crash")
            ends.update(dict.fromkeys(rows[facts["map_exit"] & ~crashed].tolist(), "map_exit"))
            if self.config.terminate_off_road:
                ends.update(dict.fromkeys(rows[facts["off_road"] & ~crashed].tolist(), "off_road"))
        else:
            ends = dict.fromkeys(rows[self._log_end[rows] <= frame].tolist(), "log_end")
        if frame >= self.frames.end:
            for a in rows.tolist():
                ends.setdefault(a, "episode_end")
        return ends

    def _follow_recorded_lanes(self, rows: np.ndarray) -> None:
        """Replayed agents ``rows``: the goal lane (the lane the observation's lane features are measured from)
        becomes the lane the vehicle is in wherever exactly one lane contains its centre, so it follows the
        recorded lane changes (on a marking the previous goal is kept)."""
        containing = self.world.state.lanes[0, self._columns[rows]]
        single = containing.sum(axis=1) == 1
        self._arrays["lane_goal"][rows[single]] = np.argmax(containing[single], axis=1)

    def _observe(self, rows: np.ndarray, captured: dict | None = None) -> dict[str, np.ndarray]:
        if len(rows) == 0:
            return {}
        values = self._observation.observe(self.world, self._columns[rows], self._arrays["lane_goal"][rows])
        names = self.possible_agents
        result = dict(zip([names[a] for a in rows.tolist()], values))
        for a, (_, observation) in (captured or {}).items():
            result[names[a]] = observation
        return result

    def _infos(self, rows: np.ndarray, names: list[str], frame: int, metrics: np.ndarray, outcome: Outcome,
               captured: dict, ends: dict, facts: dict[str, np.ndarray]) -> dict:
        """infos of the agents ``rows`` (named ``names``) after a step (module docstring, ``episode_metrics``)."""
        frames = [int(self._log_end[a]) if a in captured else frame for a in rows.tolist()] if captured \
            else [frame] * len(rows)
        partners = collision_partners(self.world, self._columns[rows])
        m0, m1, m2, m3, m4 = METRICS
        infos = {}
        for k, (name, track, at, (r0, r1, r2, r3, r4), lt, fs, dh, mef) in enumerate(zip(
                names, self.agent_ids[rows].tolist(), frames, metrics.tolist(), outcome.lane_transitions.tolist(),
                outcome.final_speed.tolist(), outcome.dist_headway.tolist(), outcome.max_env_force.tolist())):
            a = int(rows[k])
            infos[name] = {"track_id": track, "frame": at, "metrics": {m0: r0, m1: r1, m2: r2, m3: r3, m4: r4},
                           "outcome": {"lane_transitions": lt, "final_speed": fs, "headway": dh,
                                       "max_env_force": mef},
                           "crashed": bool(facts["crashed"][k]), "at_fault": bool(facts["at_fault"][k]),
                           "collided_with": partners[k], "off_road": bool(facts["off_road"][k]),
                           "progress_m": float(self._arrays["progress_m"][a]),
                           "log_divergence_m": metre_or_none(facts["log_divergence_m"][k]), **self._routes.info(a),
                           "route_progress_m": float(facts["route_progress_m"][k]),
                           "on_route": bool(facts["on_route"][k])}
        for a, end in ends.items():
            infos[self.possible_agents[a]]["end"] = end
            infos[self.possible_agents[a]]["summary"] = agent_summary(self._arrays, a)
        return infos
