"""Causal discovery over a scene or a window of a recording: the published loop of spec/method.md §8.

    for every affected agent E of the agents, every action i ≥ 1 of E (start t_a, horizon H):
        learn E's reward profile for action i from the recorded state (``profiles``)
        for every other agent C with an action k ≥ 1 in force at t_a (``twins.causing_action``):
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
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from simcars.envs.extraction import TimedAction, extract_actions
from simcars.replay import ConfigError, Recording, SceneError

from .config import AnalysisConfig
from .explain import explain_graph
from .graph import CausalGraph, Link
from .profiles import LearntProfile, action_horizon
from .twins import AffectedAction, PairResult, affected_action, causing_action, run_twin_tests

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
        skipped: agent id → why it was left out (extraction errors of non-scene vehicles).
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
    window's pairs (``engine.window_tasks``)."""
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
    graph = CausalGraph(actions, frame_rate=rate, first_frame=recording.meta.first_frame)
    profiles: dict[tuple[int, int], LearntProfile] = {}
    pairs: list[PairResult] = []
    learning = twin_worlds = 0.0
    stats = {"affected_actions": 0, "pairs": 0, "links": 0, "candidate_world_steps": 0, "horizon_frames": 0,
             "simulated_world_steps": 0, "preroll_frames": 0, "mean_bodies": 0.0}
    affected = []                                     # in agent order
    longest = config.horizon_frames(rate)
    for effect in usable:
        track = recording.track(effect)
        for index in range(1, len(actions[effect])):
            t_a = actions[effect][index].start_frame
            if affected_frames is not None and not affected_frames[0] <= t_a <= affected_frames[1]:
                continue
            horizon = action_horizon(recording, effect, actions[effect], index, longest)
            if horizon < 1 or not track.first_frame < t_a < track.last_frame:
                log.info("agent %s action %s (frame %s) has no horizon: skipped", effect, index, t_a)
                continue
            causes = [c for c in (causing_action(recording, other, actions[other], t_a, config.first_action_causes,
                                                 config.world.continue_logs)
                                  for other in usable if other != effect) if c is not None]
            affected.append(affected_action(recording, effect, actions[effect], index, causes, longest))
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
        for pair in result.pairs:
            pairs.append(pair)
            if pair.linked:
                graph.add(Link(pair.cause_id, pair.cause_index, pair.effect_id, pair.effect_index, pair.impact,
                               pair.factual_best, pair.counterfactual_best, pair.twin))
    explanations = tuple(explain_graph(graph, profiles, road_map=recording.road_map))
    stats["pairs"] = len(pairs)
    stats["links"] = len(graph)
    if stats["affected_actions"]:
        stats["mean_bodies"] /= stats["affected_actions"]
    total = time.perf_counter() - start
    timing = {"extraction": extracted - start, "learning": learning, "twin_worlds": twin_worlds, "total": total}
    return SceneAnalysis(graph, profiles, tuple(pairs), explanations, timing, tuple(usable), config, meta, skipped,
                         stats)
