"""The causal graph of a scene: actions as vertices, causal links between actions as edges, and its JSON.

Vertices are the extracted actions (agent id, action index, TimedAction). An edge is a link found by a twin-world
test (``twins``): the causing action (C, k), the affected action (A, i), the impact d_a, A's best action in the
factual world and in the counterfactual world, and the twin form. ``agent_links()`` is the agent-level view the
published evaluation scores ({cause id: sorted effect ids}, every link counted once).

JSON (``to_json``): the published schema of the SimCARS v2 outputs, in its key order —

    scene_id, convoy_head_id, convoy_tail_id, independent_ids   (from the scene meta, when given)
    causal_links: {"<cause id>": [effect ids]}                   (causes in ascending id order, effects ascending)
    time_elapsed_in_microseconds                                  (int)

— followed by SimCARS' extra fields in sorted key order, each with sorted keys inside: ``actions`` (the vertices,
per agent), ``links`` (the edges with details), and whatever the caller adds (``profiles``, ``explanations``,
``threshold``, ``twin``, ``simcars_version``, ...). Floats are written as Python's repr (shortest round-trip), NaN
and ±inf as null, no whitespace (as the published files). The same inputs give byte-identical text; ``from_json``
reads it back (and reads the published files, which only have agent-level links) and ``to_json`` of the result
reproduces the text.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from simcars.envs.world import Action, TimedAction
from simcars.replay import SceneError

__all__ = ["PUBLISHED_KEYS", "Vertex", "Link", "CausalGraph", "canonical"]

#: Keys of the published output schema, in order.
PUBLISHED_KEYS = ("scene_id", "convoy_head_id", "convoy_tail_id", "independent_ids", "causal_links",
                  "time_elapsed_in_microseconds")
_META_KEYS = PUBLISHED_KEYS[:4]


@dataclass(frozen=True)
class Vertex:
    """An action: agent ``agent_id``'s action ``index`` (TimedAction ``action``)."""

    agent_id: int
    index: int
    action: TimedAction


@dataclass(frozen=True, eq=False)
class Link:
    """A causal link (C, k) → (A, i) with its evidence. ``cause_index``/``effect_index`` (and the actions) are None
    for a link read from a published JSON, which only has agent-level links."""

    cause_id: int
    cause_index: int | None
    effect_id: int
    effect_index: int | None
    impact: float = math.nan
    factual_best: Action | None = None
    counterfactual_best: Action | None = None
    twin: str | None = None

    @property
    def key(self) -> tuple:
        return (self.cause_id, -1 if self.cause_index is None else self.cause_index, self.effect_id,
                -1 if self.effect_index is None else self.effect_index)


def canonical(value):
    """JSON-ready copy of ``value``: numpy scalars/arrays to Python, dict keys to str and sorted, tuples to lists,
    non-finite floats to None."""
    if isinstance(value, Mapping):
        return {str(k): canonical(value[k]) for k in sorted(value, key=str)}
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return [canonical(v) for v in value.tolist()]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def _frame_value(value) -> int | float:
    value = float(value)
    return int(value) if value.is_integer() else value


def _action_json(action: Action | None) -> dict | None:
    if action is None:
        return None
    lane_frame = action.speed_frame if action.lane_frame is None else action.lane_frame
    return {"speed": float(action.speed), "speed_frame": _frame_value(action.speed_frame),
            "lane": None if action.lane is None else int(action.lane), "lane_frame": _frame_value(lane_frame)}


def _action_from(data: Mapping | None) -> Action | None:
    if data is None:
        return None
    return Action(float(data["speed"]), data["speed_frame"], None if data["lane"] is None else int(data["lane"]),
                  data["lane_frame"])


class CausalGraph:
    """Actions (vertices) and causal links (edges) of one scene; see the module docstring.

    Args:
        actions: agent id → its TimedActions (the vertices).
        links: the links (edges).
        frame_rate, first_frame: to express frames as seconds since the recording start in the JSON.
    """

    def __init__(self, actions: Mapping[int, Sequence[TimedAction]] | None = None, links: Iterable[Link] = (),
                 frame_rate: float = 25.0, first_frame: int = 0):
        self.actions = {int(k): tuple(v) for k, v in sorted((actions or {}).items())}
        self.frame_rate = float(frame_rate)
        self.first_frame = int(first_frame)
        self._links: dict[tuple, Link] = {}
        for link in links:
            self.add(link)

    # -------------------------------------------------------------------------------------------- structure

    def add(self, link: Link) -> None:
        """Add an edge (the first link of an action pair is kept)."""
        self._links.setdefault(link.key, link)

    @property
    def vertices(self) -> tuple[Vertex, ...]:
        return tuple(Vertex(agent, k, a) for agent, acts in self.actions.items() for k, a in enumerate(acts))

    @property
    def links(self) -> tuple[Link, ...]:
        """The edges, sorted by (cause, cause action, effect, effect action)."""
        return tuple(self._links[k] for k in sorted(self._links))

    def __len__(self) -> int:
        return len(self._links)

    def agent_links(self) -> dict[int, list[int]]:
        """{cause id: sorted effect ids}: the agent-level links (each agent pair once), causes ascending."""
        pairs: dict[int, set[int]] = {}
        for link in self._links.values():
            pairs.setdefault(link.cause_id, set()).add(link.effect_id)
        return {cause: sorted(effects) for cause, effects in sorted(pairs.items())}

    def __repr__(self) -> str:
        return f"CausalGraph({len(self.vertices)} actions, {len(self)} links: {self.agent_links()})"

    # -------------------------------------------------------------------------------------------- JSON

    def to_dict(self, meta=None, *, time_elapsed_us: int = 0, **extras) -> dict:
        """The JSON object (module docstring). ``meta`` is a scene meta (``replay.scenes.SceneMeta``, or a mapping
        with the published keys) or None (window analyses: no scene keys); ``extras`` are extra fields."""
        out: dict = {}
        if meta is not None:
            if hasattr(meta, "head_id"):
                meta = {"scene_id": meta.scene_id, "convoy_head_id": meta.head_id, "convoy_tail_id": meta.tail_id,
                        "independent_ids": list(meta.independent_ids)}
            missing = [k for k in _META_KEYS if k not in meta]
            if missing:
                raise SceneError(f"scene meta lacks the published keys {missing}")
            for key in _META_KEYS:
                out[key] = canonical(meta[key])
        out["causal_links"] = {str(c): e for c, e in self.agent_links().items()}
        if isinstance(time_elapsed_us, bool) or not isinstance(time_elapsed_us, (int, np.integer)):
            raise SceneError(f"time_elapsed_us must be an integer number of microseconds, got {time_elapsed_us!r}")
        out["time_elapsed_in_microseconds"] = int(time_elapsed_us)
        fields = {
            "actions": {str(agent): [_timed_json(a, self.frame_rate, self.first_frame) for a in acts]
                        for agent, acts in self.actions.items()},
            "links": [self._link_json(link) for link in self.links],
            "frame_rate": self.frame_rate,
            "first_frame": self.first_frame,
        }
        clash = sorted(set(extras) & (set(fields) | set(PUBLISHED_KEYS)))
        if clash:
            raise SceneError(f"extra fields {clash} would overwrite the graph's own fields")
        fields.update(extras)
        for key in sorted(fields):
            out[key] = canonical(fields[key])
        return out

    def to_json(self, meta=None, *, time_elapsed_us: int = 0, **extras) -> str:
        """``to_dict`` as compact JSON text (no trailing newline); byte-identical for identical inputs."""
        return json.dumps(self.to_dict(meta, time_elapsed_us=time_elapsed_us, **extras), separators=(",", ":"),
                          ensure_ascii=False, allow_nan=False)

    def _link_json(self, link: Link) -> dict:
        seconds = None
        if link.cause_index is not None and link.cause_id in self.actions:
            seconds = (self.actions[link.cause_id][link.cause_index].start_frame - self.first_frame) / self.frame_rate
        return {"cause_id": link.cause_id, "cause_action": link.cause_index, "effect_id": link.effect_id,
                "effect_action": link.effect_index, "impact": link.impact, "twin": link.twin,
                "cause_start_s": seconds,
                "factual_best": _action_json(link.factual_best),
                "counterfactual_best": _action_json(link.counterfactual_best)}

    @classmethod
    def from_json(cls, text: str | Mapping) -> tuple[CausalGraph, dict]:
        """(graph, the whole JSON object) from ``to_json`` text or a published output (agent-level links only).
        SceneError for malformed input."""
        try:
            data = json.loads(text) if isinstance(text, (str, bytes)) else dict(text)
        except json.JSONDecodeError as error:
            raise SceneError(f"causal graph JSON is not valid JSON: {error}") from None
        if not isinstance(data, dict) or not isinstance(data.get("causal_links"), dict):
            raise SceneError("causal graph JSON must be an object with a 'causal_links' object")
        try:
            actions = {int(agent): tuple(TimedAction(int(a["start_frame"]), float(a["speed"]), a["speed_frame"],
                                                     int(a["lane"]), a["lane_frame"]) for a in acts)
                       for agent, acts in data.get("actions", {}).items()}
            graph = cls(actions, frame_rate=float(data.get("frame_rate", 25.0)),
                        first_frame=int(data.get("first_frame", 0)))
            if "links" in data:
                for item in data["links"]:
                    impact = item.get("impact")
                    graph.add(Link(int(item["cause_id"]), item["cause_action"], int(item["effect_id"]),
                                   item["effect_action"], math.nan if impact is None else float(impact),
                                   _action_from(item.get("factual_best")),
                                   _action_from(item.get("counterfactual_best")), item.get("twin")))
            else:
                for cause, effects in data["causal_links"].items():
                    for effect in effects:
                        graph.add(Link(int(cause), None, int(effect), None))
        except (KeyError, TypeError, ValueError) as error:
            raise SceneError(f"causal graph JSON has a malformed entry: {error!r}") from None
        return graph, data

    def extras_of(self, data: Mapping) -> dict:
        """The caller's extra fields of a JSON object read by ``from_json`` (to write it back unchanged)."""
        own = set(PUBLISHED_KEYS) | {"actions", "links", "frame_rate", "first_frame"}
        return {k: v for k, v in data.items() if k not in own}


def _timed_json(action: TimedAction, frame_rate: float, first_frame: int) -> dict:
    return {"start_frame": int(action.start_frame), "start_s": (action.start_frame - first_frame) / frame_rate,
            "speed": float(action.speed), "speed_frame": _frame_value(action.speed_frame),
            "lane": int(action.lane), "lane_frame": _frame_value(action.lane_frame)}
