"""Scores of baseline graphs against the convoy ground truth: the per-scene baseline evaluator of
docs/datasets.md, "Baselines", and the agent-id links that ``analysis.evaluation`` pools (docs/datasets.md,
"Evaluation").

Per scene, over the n variables of the scene series (one per agent for one variable suffix), the truth is the single
edge head → tail (the variables named ``c0.…`` and ``c1.…``); self-loops are dropped.

* **adjacent**: unordered pairs; TP = 1 if {head, tail} is predicted (either direction), FP = the other pairs,
  FN = 1 − TP;
* **oriented**: ordered pairs; TP = 1 if head → tail is predicted, FP = the other edges (tail → head included),
  FN = 1 − TP;
* both: precision = TP/(TP+FP) and recall = TP/(TP+FN), both 0 when TP = 0; F1 = 2PR/(P+R) (0 if both 0);
  fallout = FP / (n(n−1)/2 − 1) (0 for n = 2), so the oriented fallout can exceed 1.

Over scenes, ``aggregate`` gives the mean and population standard deviation (macro). For the pooled counts of
``analysis.evaluation`` (clean: unordered pairs; directed: ordered pairs; TN from n(n−1)/2 resp. n(n−1)),
``scene_links`` turns the edges into that module's ``SceneLinks`` and ``pooled_counts`` sums them;
``scene_result`` gives the per-scene JSON object it reads from files.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from simcars.analysis.evaluation import Counts, SceneLinks, clean_counts, directed_counts
from simcars.replay import ConfigError

Edge = tuple[str, str]


@dataclass(frozen=True)
class Scores:
    """One variant's counts and metrics for one scene."""

    tp: int
    fp: int
    fn: int
    precision: float
    recall: float
    f1: float
    fallout: float


@dataclass(frozen=True)
class SceneScores:
    """Adjacent (undirected) and oriented (directed) scores of one scene's graph."""

    adjacent: Scores
    oriented: Scores


def _scores(tp: int, fp: int, n: int) -> Scores:
    precision = tp / (tp + fp) if tp else 0.0
    recall = float(tp)  # TP + FN = 1: one true edge
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    negatives = n * (n - 1) // 2 - 1
    return Scores(tp, fp, 1 - tp, precision, recall, f1, fp / negatives if negatives else 0.0)


def _head_tail(names: Sequence[str]) -> tuple[str, str]:
    heads = [name for name in names if name.startswith("c0.")]
    tails = [name for name in names if name.startswith("c1.")]
    if len(heads) != 1 or len(tails) != 1:
        raise ConfigError(f"expected exactly one 'c0.' (head) and one 'c1.' (tail) variable, got {list(names)}")
    return heads[0], tails[0]


def score_scene(edges: Iterable[Edge], names: Sequence[str]) -> SceneScores:
    """Adjacent and oriented scores of ``edges`` (cause, effect) between the variables ``names`` of one scene.

    ConfigError unless ``names`` has exactly one head (``c0.``) and one tail (``c1.``) variable and every edge names
    variables of ``names``.
    """
    head, tail = _head_tail(names)
    ordered = {(cause, effect) for cause, effect in edges if cause != effect}
    unknown = {v for pair in ordered for v in pair} - set(names)
    if unknown:
        raise ConfigError(f"edges name variables {sorted(unknown)} that are not among {list(names)}")
    unordered = {frozenset(pair) for pair in ordered}
    n = len(names)
    adjacent_tp = int(frozenset((head, tail)) in unordered)
    oriented_tp = int((head, tail) in ordered)
    return SceneScores(_scores(adjacent_tp, len(unordered) - adjacent_tp, n),
                       _scores(oriented_tp, len(ordered) - oriented_tp, n))


def aggregate(scenes: Sequence[SceneScores]) -> dict[str, dict[str, dict[str, float]]]:
    """Mean and population std over scenes: ``{"adjacent"|"oriented": {metric: {"mean", "std"}}}`` for the
    metrics precision, recall, f1 and fallout. ConfigError for no scenes."""
    if not scenes:
        raise ConfigError("no scene scores to aggregate")
    result = {}
    for variant in ("adjacent", "oriented"):
        rows = [asdict(getattr(scene, variant)) for scene in scenes]
        result[variant] = {metric: {"mean": statistics.fmean(r[metric] for r in rows),
                                    "std": statistics.pstdev(r[metric] for r in rows)}
                           for metric in ("precision", "recall", "f1", "fallout")}
    return result


def _agent_ids(names: Sequence[str], meta: Mapping) -> dict[str, int]:
    """Variable name → track id: ``c0`` the head, ``c1`` the tail, ``iK`` the K-th independent of ``meta``."""
    independents = list(meta["independent_ids"])
    ids = {}
    for name in names:
        agent = name.split(".", 1)[0]
        if agent == "c0":
            ids[name] = int(meta["convoy_head_id"])
        elif agent == "c1":
            ids[name] = int(meta["convoy_tail_id"])
        elif agent[:1] == "i" and agent[1:].isdigit() and int(agent[1:]) < len(independents):
            ids[name] = int(independents[int(agent[1:])])
        else:
            raise ConfigError(f"variable {name!r} names no agent of the scene (expected c0.X, c1.X or iK.X with "
                              f"K < {len(independents)})")
    return ids


def agent_links(edges: Iterable[Edge], names: Sequence[str], meta: Mapping) -> dict[str, list[int]]:
    """The ``causal_links`` object ``{"<cause id>": [effect ids]}`` of ``edges`` between variables ``names``.

    ``meta`` is the scene's meta JSON (``convoy_head_id``, ``convoy_tail_id``, ``independent_ids`` in the order
    of ``i0``, ``i1``…). Edges between two variables of one agent are dropped, duplicates kept once, in edge order.
    ConfigError for a variable that names no agent of the scene.
    """
    ids = _agent_ids(names, meta)
    links: dict[str, list[int]] = {}
    for cause, effect in edges:
        if cause not in ids or effect not in ids:
            raise ConfigError(f"edge ({cause!r}, {effect!r}) names a variable that is not among {list(names)}")
        source, target = ids[cause], ids[effect]
        if source == target:
            continue
        effects = links.setdefault(str(source), [])
        if target not in effects:
            effects.append(target)
    return links


def scene_result(edges: Iterable[Edge], names: Sequence[str], meta: Mapping, seconds: float) -> dict:
    """The per-scene result object ``analysis.evaluation.read_scene_links`` reads: ``meta``'s fields, the
    ``causal_links`` of ``edges`` and ``time_elapsed_in_microseconds`` (from ``seconds``, s)."""
    return {**meta, "causal_links": agent_links(edges, names, meta),
            "time_elapsed_in_microseconds": round(seconds * 1.0e6)}


def scene_links(edges: Iterable[Edge], names: Sequence[str], meta: Mapping, seconds: float = 0.0) -> SceneLinks:
    """``edges`` as the in-memory ``SceneLinks`` of ``analysis.evaluation`` (``seconds`` the run time, s)."""
    links = agent_links(edges, names, meta)
    return SceneLinks(Path(), int(meta["scene_id"]), int(meta["convoy_head_id"]), int(meta["convoy_tail_id"]),
                      tuple(int(i) for i in meta["independent_ids"]),
                      tuple((int(cause), effect) for cause, effects in links.items() for effect in effects), seconds)


def pooled_counts(scenes: Iterable[SceneLinks]) -> tuple[Counts, Counts]:
    """Clean (unordered) and directed counts summed over ``scenes``, by ``analysis.evaluation``'s counting."""
    scenes = list(scenes)
    return sum(map(clean_counts, scenes), Counts()), sum(map(directed_counts, scenes), Counts())
