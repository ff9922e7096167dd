"""Causal discovery over a scene or a window of a recording: the published loop, with action 0 of every agent a
cause and an effect too (``AnalysisConfig.first_action_causes`` / ``first_action_effects``; the reference starts
both at 1).

    for every affected agent E of the agents, every action i ≥ 0 of E (start t_a, horizon H):
        learn E's reward profile for action i from the recorded state (``profiles``)
        for every other agent C with an action k ≥ 0 in force at t_a (``twin_pairs.causing_action``):
            twin-world test of (C, k) → (E, i); a link if d_a(best, best') > λ_a
        (every candidate of every affected action in all its twin worlds is simulated in ONE World, stepped once
        per frame through the scene: ``twins.TwinSweep``)

Agents are the scene's agents (convoy head, tail, independents — ``restrict_to_scene_agents``, as the paper's runs;
otherwise every vehicle of the trimmed recording). Actions are extracted for the agents only (the reference extracts
every vehicle of the trimmed file; only the agents' actions are ever used). Other vehicles replay their logs and take
part in contacts and headways. Times reported: extraction, learning (the recorded timeline of observed outcomes, the
profile fits and world 0's share of the sweep), twin worlds (the other worlds' share and the scoring), total (wall
time from just before extraction to the end of discovery, file loading excluded — the published
``time_elapsed_in_microseconds``). The sweep's time is shared in proportion to the candidate world-steps simulated
(an estimate: all worlds advance together).

One vehicle never sinks the analysis: before any twin world runs, every affected action is checked to start on a
lane of the map (the planner's candidates are the lanes around the car) and every causing action to give the World
valid controller inputs (``World.do``'s rules); an action that fails is left out of the tests it cannot take part in,
with the reason in ``skipped`` (the JSON's ``skipped_agents``), and the rest goes on.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

from simcars.envs.world import LaneIndex, TimedAction, extract_actions
from simcars.replay import ConfigError, Recording, SceneError

from .config import AnalysisConfig
from .explain import explain_graph
from .graph import CausalGraph, Link
from .profiles import LearntProfile, action_horizon
from .twin_pairs import AffectedAction, CausingAction, affected_action, causing_action
from .twins import PairResult, run_twin_tests

__all__ = ["AnalysisConfig", "SceneAnalysis", "analyse_scene", "analyse_window"]

log = logging.getLogger(__name__)


def _version() -> str:
    try:
        from importlib.metadata import version
        return version("simcars")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        return "unknown"


@dataclass(frozen=True, eq=False)
class SceneAnalysis:
    """The result of ``analyse_scene`` / ``analyse_window``.

    Attributes:
        graph: the CausalGraph (actions of the agents, links).
        profiles: (agent id, action index) → LearntProfile of every affected action.
        pairs: every twin-world test run (linked or not), in run order.
        explanations: one sentence per link (graph link order).
        timing: seconds: ``extraction``, ``learning``, ``twin_worlds``, ``total``.
        agent_ids: the agents analysed.  config: the AnalysisConfig.  meta: the scene meta (or None).
        skipped: agent id → why it was left out (extraction errors of non-scene vehicles), or which of its actions
            were left out of which tests and why (an affected action off every lane, a causing action the World
            cannot simulate; module docstring).
        stats: counts of the work done: ``affected_actions``, ``pairs``, ``links``, ``candidate_world_steps`` (Σ over
            affected actions of worlds × candidates × horizon frames), ``simulated_world_steps`` (those simulated:
            fewer, as pairs that never come near their cause are not; ``twins.TwinSweep``), ``horizon_frames`` (Σ H),
            ``preroll_frames``
            (Σ t_a − earliest t_c), ``mean_bodies`` (bodies per World, simulated and replayed).
    """

    graph: CausalGraph
    profiles: dict[tuple[int, int], LearntProfile]
    pairs: tuple[PairResult, ...]
    explanations: tuple[str, ...]
    timing: dict[str, float]
    agent_ids: tuple[int, ...]
    config: AnalysisConfig
    meta: object = None
    skipped: dict[int, str] = field(default_factory=dict)
    stats: dict[str, float] = field(default_factory=dict)

    @property
    def links(self) -> dict[int, list[int]]:
        """{cause id: sorted effect ids}."""
        return self.graph.agent_links()

    def extras(self, include_time: bool = True) -> dict:
        """The extra JSON fields (``graph.to_json``'s ``extras``)."""
        rate, first = self.graph.frame_rate, self.graph.first_frame
        out = {
            "profiles": [p.as_dict(rate, first) for _, p in sorted(self.profiles.items())],
            "pairs": [p.as_dict(rate, first) for p in self.pairs],
            "explanations": list(self.explanations),
            "threshold": self.config.threshold,
            "twin": self.config.twin,
            "config": self.config.as_dict(),
            "agent_ids": list(self.agent_ids),
            "skipped_agents": {str(k): v for k, v in self.skipped.items()},
            "stats": dict(self.stats),
            "simcars_version": _version(),
        }
        if include_time:
            out["time_breakdown_s"] = dict(self.timing)
        return out

    def at_threshold(self, threshold: float, road_map=None) -> SceneAnalysis:
        """This analysis as if run at λ_a = ``threshold``: the same twin-world tests (their best actions, and so
        impacts, do not depend on λ_a), linked by ``PairResult.links_at``, with the graph, explanations (lanes named
        from ``road_map``), config and link count to match; byte-identical to a run at that threshold (tested)."""
        if threshold == self.config.threshold:
            return self
        discard = self.config.discard_crashed
        pairs = tuple(replace(p, threshold=float(threshold), linked=p.links_at(threshold, discard)) for p in self.pairs)
        graph = _linked_graph(self.graph.actions, self.graph.frame_rate, self.graph.first_frame, pairs)
        return replace(self, graph=graph, pairs=pairs,
                       explanations=tuple(explain_graph(graph, self.profiles, road_map=road_map)),
                       config=self.config.replace(threshold=float(threshold)),
                       stats={**self.stats, "links": len(graph)})

    def to_json(self, include_time: bool = True) -> str:
        """The output JSON (``CausalGraph.to_json``): published schema + extras. ``include_time=False`` writes
        ``time_elapsed_in_microseconds`` = 0 and no breakdown, so identical inputs give byte-identical files."""
        elapsed = int(round(self.timing["total"] * 1e6)) if include_time else 0
        return self.graph.to_json(self.meta, time_elapsed_us=elapsed, **self.extras(include_time))


def _meta_agents(meta) -> tuple[int, ...] | None:
    if meta is None:
        return None
    if hasattr(meta, "agent_ids"):
        return tuple(meta.agent_ids)
    if isinstance(meta, Mapping) and "convoy_head_id" in meta:
        return (meta["convoy_head_id"], meta["convoy_tail_id"], *meta.get("independent_ids", ()))
    return None


def _check_ids(recording: Recording, agent_ids: Iterable[int]) -> tuple[int, ...]:
    ids = []
    for i in agent_ids:
        if isinstance(i, bool) or not isinstance(i, int) and not hasattr(i, "__index__"):
            raise SceneError(f"agent ids must be integer track ids, got {i!r}")
        ids.append(int(i))
    missing = [i for i in ids if i not in recording.tracks]
    if missing:
        span = f"{recording.track_ids[0]}..{recording.track_ids[-1]}" if recording.tracks else "none"
        raise SceneError(f"recording {recording.source or recording.meta.recording_id} has no track(s) {missing} "
                         f"named as agents; its track ids span {span}")
    if len(set(ids)) != len(ids):
        raise SceneError(f"agent ids must be distinct, got {ids}")
    return tuple(ids)


def analyse_scene(recording: Recording, agent_ids: Sequence[int], config: AnalysisConfig = AnalysisConfig(), *,
                  meta=None) -> SceneAnalysis:
    """Causal discovery on a scene (module docstring): ``agent_ids`` are the scene's agents (convoy head, tail,
    independents; SceneError for an id the recording lacks); ``meta`` the scene meta (``SceneMeta`` or a mapping
    with the published keys) copied into the JSON."""
    if not isinstance(config, AnalysisConfig):
        raise ConfigError(f"config must be an AnalysisConfig, got {type(config).__name__}")
    scene_agents = _check_ids(recording, agent_ids)
    if not scene_agents:
        raise SceneError("a scene needs at least one agent")
    agents = scene_agents if config.restrict_to_scene_agents else tuple(recording.track_ids)
    return _discover(recording, agents, set(scene_agents), config, meta)


def analyse_window(recording: Recording, first_frame: int, last_frame: int, agent_ids: Sequence[int] | None = None,
                   config: AnalysisConfig = AnalysisConfig(),
                   affected_frames: tuple[int, int] | None = None) -> SceneAnalysis:
    """Causal discovery on frames ``first_frame..last_frame`` of a (full) recording: tracks cut to the window;
    agents = ``agent_ids`` (each must be recorded in the window) or every track recorded in it (those whose actions
    cannot be extracted — e.g. shorter than the sampling needs — are skipped and listed in ``skipped``). SceneError
    for an empty window or absent ids.

    ``affected_frames`` (first, last): test only the affected actions starting in these frames (every agent can
    still cause them) — a part of the window's work; the parts of a split window together test exactly the
    window's pairs (``runner.split_window``)."""
    if not isinstance(config, AnalysisConfig):
        raise ConfigError(f"config must be an AnalysisConfig, got {type(config).__name__}")
    for name, value in (("first_frame", first_frame), ("last_frame", last_frame)):
        if isinstance(value, bool) or not hasattr(value, "__index__"):
            raise SceneError(f"{name} must be an integer frame, got {value!r}")
    first_frame, last_frame = int(first_frame), int(last_frame)
    if last_frame < first_frame:
        raise SceneError(f"empty window: last frame {last_frame} is before first frame {first_frame}")
    window = recording.window(first_frame, last_frame)
    if not window.tracks:
        raise SceneError(f"empty window: no track of recording {recording.source or recording.meta.recording_id} "
                         f"is recorded in frames {first_frame}..{last_frame}")
    if agent_ids is None:
        agents = tuple(window.track_ids)
        required: set[int] = set()
    else:
        _check_ids(recording, agent_ids)
        absent = [int(i) for i in agent_ids if int(i) not in window.tracks]
        if absent:
            raise SceneError(f"agents {absent} are not recorded in frames {first_frame}..{last_frame}")
        agents = _check_ids(window, agent_ids)
        required = set(agents)
    if affected_frames is not None:
        lo, hi = (int(f) for f in affected_frames)
        if hi < lo:
            raise SceneError(f"affected frames {lo}..{hi} are empty")
        affected_frames = (lo, hi)
    return _discover(window, agents, required, config, None, affected_frames)


#: Most simulated bodies (affected and causing agents) of one TwinSweep: a scene's agents share one; a long
#: recording's affected actions are taken in groups of nearby start frames.
SHARED_BODIES = 16


def _share_groups(affected: list[AffectedAction]) -> list[list[AffectedAction]]:
    """The affected actions in order of t_a, cut into groups whose agents (affected and causing) number at most
    SHARED_BODIES (a single action may exceed it alone)."""
    groups: list[list[AffectedAction]] = []
    bodies: set[int] = set()
    for item in sorted(affected, key=lambda a: (a.start_frame, a.agent_id, a.index)):
        mine = {item.agent_id, *(c.agent_id for c in item.causes)}
        if not groups or len(bodies | mine) > SHARED_BODIES:
            groups.append([])
            bodies = set()
        groups[-1].append(item)
        bodies |= mine
    return groups


def _goal_problem(action: TimedAction, lanes: LaneIndex) -> str | None:
    """Why the World cannot take ``action`` as a controller input (``World.do``'s rules: a finite speed goal >= 0
    m/s, finite goal frames, a lane of the map), or None."""
    if not (math.isfinite(action.speed) and action.speed >= 0):
        return f"speed goal {action.speed!r} m/s is not a finite speed >= 0"
    if not (math.isfinite(action.speed_frame) and math.isfinite(action.lane_frame)):
        return f"goal frames {action.speed_frame!r}, {action.lane_frame!r} are not finite"
    if lanes.index_of(action.lane) < 0:
        return f"lane goal {action.lane} is not a lane of the map"
    return None


def _cause_problem(cause: CausingAction, twin: str, lanes: LaneIndex) -> str | None:
    """Why the twin worlds cannot simulate ``cause`` from its start t_c — its previous action in the counterfactual
    world, and in the symmetric factual world its own and later actions — or None."""
    inputs = [cause.previous, *((cause.action, *cause.later) if twin == "symmetric" else ())]
    for action in inputs:
        problem = _goal_problem(action, lanes)
        if problem is not None:
            return f"action {cause.index} (frame {cause.start_frame}) cannot be simulated as a cause: {problem}"
    return None


def _off_lanes(recording: Recording, agent: int, frame: int, lanes: LaneIndex) -> str | None:
    """Why ``agent`` cannot be planned at ``frame`` — its recorded centre lies on no lane, so the planner has no
    lane to offer (``planner.candidate_grid``) — or None."""
    track = recording.track(agent)
    x, y = track.position[frame - track.first_frame]
    if lanes.contains(x, y).any():
        return None
    return f"no lane options at frame {frame}: the body is on no lane of the map at ({x:.2f}, {y:.2f}) m"


def _note(skipped: dict[int, str], agent: int, reason: str) -> None:
    """Add ``reason`` to the skip notes of ``agent`` (once)."""
    notes = skipped[agent].split("; ") if agent in skipped else []
    if reason not in notes:
        skipped[agent] = "; ".join([*notes, reason])
        log.info("agent %s: %s", agent, reason)


def _discover(recording: Recording, agents: tuple[int, ...], required: set[int], config: AnalysisConfig,
              meta, affected_frames: tuple[int, int] | None = None) -> SceneAnalysis:
    start = time.perf_counter()
    actions: dict[int, tuple[TimedAction, ...]] = {}
    skipped: dict[int, str] = {}
    for agent in agents:
        try:
            actions[agent] = extract_actions(recording, agent, config.extraction,
                                             unwrap_heading=config.world.unwrap_heading)
        except SceneError as error:
            if agent in required:
                raise
            skipped[agent] = str(error)
            log.info("agent %s skipped: %s", agent, error)
    extracted = time.perf_counter()
    usable = [a for a in agents if a in actions]
    rate = recording.meta.frame_rate
    profiles: dict[tuple[int, int], LearntProfile] = {}
    pairs: list[PairResult] = []
    learning = twin_worlds = 0.0
    stats = {"affected_actions": 0, "pairs": 0, "links": 0, "candidate_world_steps": 0, "horizon_frames": 0,
             "simulated_world_steps": 0, "preroll_frames": 0, "mean_bodies": 0.0}
    affected = _affected_actions(recording, usable, actions, config, skipped, affected_frames)
    learning += time.perf_counter() - extracted
    results = {}
    for group in _share_groups(affected):
        found, spent = run_twin_tests(recording, group, config)
        results.update(found)
        learning += spent["learning"]
        twin_worlds += spent["twin_worlds"]
    for a in affected:
        result = results[a.key]
        profiles[a.key] = result.profile
        stats["affected_actions"] += 1
        stats["candidate_world_steps"] += result.worlds * result.candidates * a.horizon
        stats["simulated_world_steps"] += result.simulated_world_steps
        stats["horizon_frames"] += a.horizon
        stats["preroll_frames"] += a.start_frame - min([a.start_frame, *(c.start_frame for c in a.causes)])
        stats["mean_bodies"] += len(result.bodies)
        pairs.extend(result.pairs)
    graph = _linked_graph(actions, rate, recording.meta.first_frame, pairs)
    explanations = tuple(explain_graph(graph, profiles, road_map=recording.road_map))
    stats["pairs"] = len(pairs)
    stats["links"] = len(graph)
    if stats["affected_actions"]:
        stats["mean_bodies"] /= stats["affected_actions"]
    total = time.perf_counter() - start
    timing = {"extraction": extracted - start, "learning": learning, "twin_worlds": twin_worlds, "total": total}
    return SceneAnalysis(graph, profiles, tuple(pairs), explanations, timing, tuple(usable), config, meta, skipped,
                         stats)


def _affected_actions(recording: Recording, usable: list[int], actions: dict[int, tuple[TimedAction, ...]],
                      config: AnalysisConfig, skipped: dict[int, str],
                      affected_frames: tuple[int, int] | None) -> list[AffectedAction]:
    """Every affected action to explain (in agent order) with its causing actions; what cannot take part is noted
    in ``skipped``."""
    rate = recording.meta.frame_rate
    affected = []
    longest = config.horizon_frames(rate)
    lanes = LaneIndex(recording.road_map, config.world.follow_successors, config.world.reference_lane_projection)
    for effect in usable:
        track = recording.track(effect)
        for index in range(0 if config.first_action_effects else 1, len(actions[effect])):
            t_a = actions[effect][index].start_frame
            if affected_frames is not None and not affected_frames[0] <= t_a <= affected_frames[1]:
                continue
            horizon = action_horizon(recording, effect, actions[effect], index, longest)
            if horizon < 1 or not track.first_frame < t_a < track.last_frame:
                log.info("agent %s action %s (frame %s) has no horizon: skipped", effect, index, t_a)
                continue
            off = _off_lanes(recording, effect, t_a, lanes)
            if off is not None:
                _note(skipped, effect, f"action {index} (frame {t_a}) cannot be planned: {off}")
                continue
            causes = []
            for other in usable:
                cause = None if other == effect else causing_action(
                    recording, other, actions[other], t_a, config.first_action_causes, config.world.continue_logs)
                problem = None if cause is None else _cause_problem(cause, config.twin, lanes)
                if problem is not None:
                    _note(skipped, other, problem)
                elif cause is not None:
                    causes.append(cause)
            affected.append(affected_action(recording, effect, actions[effect], index, causes, longest))
    return affected


def _linked_graph(actions: dict[int, tuple[TimedAction, ...]], frame_rate: float, first_frame: int,
                  pairs) -> CausalGraph:
    """The causal graph of the linked ``pairs`` (PairResults) over the agents' ``actions``."""
    graph = CausalGraph(actions, frame_rate=frame_rate, first_frame=first_frame)
    for pair in pairs:
        if pair.linked:
            graph.add(Link(pair.cause_id, pair.cause_index, pair.effect_id, pair.effect_index, pair.impact,
                           pair.factual_best, pair.counterfactual_best, pair.twin))
    return graph
