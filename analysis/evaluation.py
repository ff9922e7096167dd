"""Precision, recall, fallout and F1 of discovered causal links against the convoy ground truth.

Input: per-scene JSON files in the published schema (docs/datasets.md, "Evaluation")::

    {"scene_id": 1, "convoy_head_id": 43, "convoy_tail_id": 51, "independent_ids": [1, 8],
     "causal_links": {"43": [51], "8": [1, 51]}, "time_elapsed_in_microseconds": 32075550, ...}

plus optional extra fields, of which ``threshold`` (λ_a) and ``twin`` group the files of a threshold sweep.
``field`` picks another link field (SimCARS v1 files have ``reward_causal_links``, ``agency_causal_links`` and
``hybrid_causal_links``, and ``independent_id`` instead of ``independent_ids``).

The ground truth of a convoy scene is the single link between head and tail. Per scene, with n agents:

* **clean** (default): the unique unordered non-self pairs of the reported links; TP = 1 if {head, tail} is one
  of them (either direction), FP = the other pairs, FN = 1 − TP, TN = n(n−1)/2 − TP − FP − FN. An id the scene
  does not list still counts as an FP end and is added to the n agents, so TN stays ≥ 0.
* **directed** (reported beside clean): ordered non-self pairs; only head → tail is true (tail → head is an FP),
  TN = n(n−1) − TP − FP − FN. A scene whose truth link is found only reversed (tail → head without head → tail)
  counts in ``reversed_only``: an explanation that names the right pair in the wrong direction.
* **legacy**: the published ``evaluate_performance.py`` exactly. It keeps one dict of true and one of false
  links per cause; a link whose reverse was already stored increments that entry, otherwise
  ``links[cause] = {effect: 1}`` *replaces* the cause's entry, so several effects of one cause count once
  (this under-counts FPs: 39 instead of 41 at λ = 0 in the published data). TP and FP are the stored pairs,
  FN = 1 if TP = 0, TN = n(n−1)/2 − TP − FP − FN with n = 2 + len(independent_ids).

Pooled over the scenes: precision = TP/(TP+FP) (0 with no positives), recall = TP/(TP+FN),
fallout = FP/(FP+TN) (0 when FP + TN = 0), F1 = 2TP/(2TP+FP+FN); execution time = mean and sample standard
deviation of ``time_elapsed_in_microseconds`` / 1e6 (s). The per-scene (macro) metrics of the SimCARS v1
evaluator are reported too.
"""

from __future__ import annotations

import dataclasses
import glob
import json
import math
import os
import re
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path

from simcars.replay import ConfigError, SceneError, read_json_object

#: File names an analysis output folder holds that are not scene results.
NOT_SCENE_FILES = frozenset({"failures.json", "simcars-run.json"})

#: Folder names that carry a threshold when the files have no ``threshold`` field: ``0.3``, ``lambda_0.3``.
_THRESHOLD_FOLDER = re.compile(r"^(?:lambda|λ)?[_=-]?([0-9]+(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?)$")


@dataclasses.dataclass(frozen=True)
class SceneLinks:
    """The links one analysis reported for one convoy scene.

    ``links`` holds (cause id, effect id) pairs in file order (JSON key order, then list order); ``seconds``
    is the analysis time (s); ``threshold`` (λ_a) and ``twin`` are None when the file does not say.
    """

    path: Path
    scene_id: int
    head_id: int
    tail_id: int
    independent_ids: tuple[int, ...]
    links: tuple[tuple[int, int], ...]
    seconds: float
    threshold: float | None = None
    twin: str | None = None

    @property
    def agent_ids(self) -> tuple[int, ...]:
        return (self.head_id, self.tail_id, *self.independent_ids)


def read_scene_links(path: str | os.PathLike, field: str = "causal_links") -> SceneLinks:
    """Read one per-scene result file; SceneError naming the file and key for anything malformed."""
    path = Path(path)
    data = read_json_object(path, "result")

    def require(key: str) -> object:
        if key not in data:
            raise SceneError(f"{path}: missing key '{key}'")
        return data[key]

    scene_id = _identifier(path, "scene_id", require("scene_id"))
    head = _identifier(path, "convoy_head_id", require("convoy_head_id"))
    tail = _identifier(path, "convoy_tail_id", require("convoy_tail_id"))
    independents = _independents(path, data, require)
    links = _causal_links(path, data, field)

    micros = require("time_elapsed_in_microseconds")
    if isinstance(micros, bool) or not isinstance(micros, (int, float)) or not math.isfinite(micros):
        raise SceneError(f"{path}: key 'time_elapsed_in_microseconds' must be a number, got {micros!r}")

    threshold = data.get("threshold")
    if threshold is not None:
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not math.isfinite(threshold):
            raise SceneError(f"{path}: key 'threshold' must be a number (λ_a), got {threshold!r}")
        threshold = float(threshold)
    twin = data.get("twin")
    if twin is not None and not isinstance(twin, str):
        raise SceneError(f"{path}: key 'twin' must be a string, got {twin!r}")
    return SceneLinks(path, scene_id, head, tail, independents, tuple(links), micros / 1.0e6, threshold, twin)


def _identifier(path: Path, key: str, value: object) -> int:
    """An integer track id (or its text) under ``key`` of the result file ``path``; SceneError otherwise."""
    if isinstance(value, bool):
        raise SceneError(f"{path}: key '{key}' must hold integer ids, got {value!r}")
    if isinstance(value, int):
        return value
    if isinstance(value, str) and re.fullmatch(r"\s*-?[0-9]+\s*", value):
        return int(value)
    raise SceneError(f"{path}: key '{key}' must hold integer ids, got {value!r}")


def _independents(path: Path, data: dict, require) -> tuple[int, ...]:
    """The independent ids of a result file (``independent_ids``, or SimCARS v1's ``independent_id``)."""
    if "independent_ids" not in data and "independent_id" in data:  # SimCARS v1 files
        raw = data["independent_id"]
        independents_key = "independent_id"
        raw = raw if isinstance(raw, list) else [raw]
    else:
        independents_key = "independent_ids"
        raw = require("independent_ids")
        if not isinstance(raw, list):
            raise SceneError(f"{path}: key 'independent_ids' must be a list of track ids, got {raw!r}")
    return tuple(_identifier(path, independents_key, i) for i in raw)


def _causal_links(path: Path, data: dict, field: str) -> list[tuple[int, int]]:
    """The (cause, effect) links under key ``field`` ({"<cause id>": [effect ids]}) of a result file."""
    if field not in data:
        fields = [key for key in data if key.endswith("causal_links")]
        hint = f"; it has {fields}: pick one with --field" if fields else ""
        raise SceneError(f"{path}: missing key '{field}'{hint}")
    links_object = data[field]
    if not isinstance(links_object, dict):
        raise SceneError(f"{path}: key '{field}' must be an object {{\"<cause id>\": [effect ids]}}, "
                         f"got {type(links_object).__name__}")
    links: list[tuple[int, int]] = []
    for cause_text, effects in links_object.items():
        cause = _identifier(path, f"{field}", cause_text)
        if not isinstance(effects, list):
            raise SceneError(f"{path}: key '{field}' entry '{cause_text}' must be a list of effect ids, "
                             f"got {effects!r}")
        links.extend((cause, _identifier(path, f"{field}", effect)) for effect in effects)
    return links


@dataclasses.dataclass(frozen=True)
class Counts:
    """Confusion counts of links (pooled or of one scene) and the metrics they give."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0

    def __add__(self, other: Counts) -> Counts:
        return Counts(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn)

    @property
    def precision(self) -> float:
        """TP / (TP + FP); 0 when nothing was reported (the published convention)."""
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else 0.0

    @property
    def recall(self) -> float:
        """TP / (TP + FN); 0 when there is nothing to find."""
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else 0.0

    @property
    def fallout(self) -> float:
        """FP / (FP + TN) (false-positive rate); 0 when FP + TN = 0."""
        return self.fp / (self.fp + self.tn) if self.fp + self.tn else 0.0

    @property
    def f1(self) -> float:
        """2TP / (2TP + FP + FN); 0 when all three are 0."""
        denominator = 2 * self.tp + self.fp + self.fn
        return 2 * self.tp / denominator if denominator else 0.0

    def to_json(self) -> dict:
        """Counts and metrics; the metric keys are those of the published ``*_evaluation.json``."""
        return {"tp": self.tp, "fp": self.fp, "fn": self.fn, "tn": self.tn, "precision": self.precision,
                "recall": self.recall, "fallout": self.fallout, "f1_score": self.f1}


def legacy_counts(scene: SceneLinks) -> Counts:
    """The counts of the published ``evaluate_performance.py``, quirks included (see the module docstring)."""
    truth = {scene.head_id, scene.tail_id}
    stored: dict[bool, dict[int, dict[int, int]]] = {True: {}, False: {}}
    for cause, effect in scene.links:
        links = stored[cause in truth and effect in truth]
        reverse = links.get(effect)
        if reverse is not None and cause in reverse:
            reverse[cause] += 1
        else:
            links[cause] = {effect: 1}  # replaces the cause's earlier entry: the published quirk
    tp = sum(len(effects) for effects in stored[True].values())
    fp = sum(len(effects) for effects in stored[False].values())
    fn = 1 if tp == 0 else 0
    n = 2 + len(scene.independent_ids)
    return Counts(tp, fp, fn, n * (n - 1) // 2 - tp - fp - fn)


def _universe(scene: SceneLinks) -> int:
    """Number of agents: the scene's, plus any id the links name that the scene does not list."""
    ids = set(scene.agent_ids)
    ids.update(i for pair in scene.links for i in pair)
    return len(ids)


def clean_counts(scene: SceneLinks) -> Counts:
    """Undirected counts over unique unordered non-self pairs (the intended published counting)."""
    pairs = {frozenset(pair) for pair in scene.links if pair[0] != pair[1]}
    tp = 1 if frozenset((scene.head_id, scene.tail_id)) in pairs else 0
    fp = len(pairs) - tp
    fn = 1 - tp
    n = _universe(scene)
    return Counts(tp, fp, fn, n * (n - 1) // 2 - tp - fp - fn)


def directed_counts(scene: SceneLinks) -> Counts:
    """Directed counts over unique ordered non-self pairs: only head → tail is true."""
    pairs = {pair for pair in scene.links if pair[0] != pair[1]}
    tp = 1 if (scene.head_id, scene.tail_id) in pairs else 0
    fp = len(pairs) - tp
    fn = 1 - tp
    n = _universe(scene)
    return Counts(tp, fp, fn, n * (n - 1) - tp - fp - fn)


def found_only_reversed(scene: SceneLinks) -> bool:
    """Whether the scene's links hold tail → head but not head → tail."""
    pairs = set(scene.links)
    return (scene.tail_id, scene.head_id) in pairs and (scene.head_id, scene.tail_id) not in pairs


def v1_scene_scores(scene: SceneLinks) -> tuple[float, float, float]:
    """(precision, recall, F1) of one scene by the SimCARS v1 evaluator (per scene, directed).

    Effects of the head: tail → TP, the others FP; head without tail among its effects → FN; every effect of
    another cause → FP; no links from the head → FN. Precision is 0 when nothing was reported.
    """
    by_cause: dict[int, list[int]] = {}
    for cause, effect in scene.links:
        by_cause.setdefault(cause, []).append(effect)
    tp = fp = fn = 0
    for cause, effects in by_cause.items():
        if cause == scene.head_id and scene.tail_id in effects:
            tp += 1
            fp += len(effects) - 1
        elif cause == scene.head_id:
            fp += len(effects)
            fn += 1
        else:
            fp += len(effects)
    if scene.head_id not in by_cause:
        fn += 1
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * tp / (2 * tp + fp + fn) if 2 * tp + fp + fn else 0.0
    return precision, recall, f1


def _mean_stdev(values: Sequence[float]) -> dict:
    """Mean and sample standard deviation (None for fewer than two values)."""
    return {"mean": statistics.fmean(values) if values else None,
            "stdev": statistics.stdev(values) if len(values) > 1 else None}


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Pooled evaluation of one group of scene results (one threshold of one twin form, or one folder)."""

    label: str
    threshold: float | None
    twin: str | None
    scenes: int
    counting: str
    counts: Counts
    directed: Counts | None
    seconds: tuple[float, ...]
    v1_scores: tuple[tuple[float, float, float], ...]
    reversed_only: int = 0

    @property
    def time_mean(self) -> float | None:
        return _mean_stdev(self.seconds)["mean"]

    @property
    def time_stdev(self) -> float | None:
        return _mean_stdev(self.seconds)["stdev"]

    def to_json(self) -> dict:
        """Counts, metrics (published key names), times (s), the directed variant and the v1 macro metrics."""
        result = {"label": self.label, "threshold": self.threshold, "twin": self.twin, "scenes": self.scenes,
                  "counting": self.counting, **self.counts.to_json(),
                  "execution_time": _mean_stdev(self.seconds)}
        if self.directed is not None:
            result["directed"] = self.directed.to_json()
            result["reversed_only"] = self.reversed_only
        result["v1_per_scene"] = {name: _mean_stdev([s[k] for s in self.v1_scores])
                                  for k, name in enumerate(("precision", "recall", "f1_score"))}
        return result


def evaluate(scenes: Sequence[SceneLinks], legacy: bool = False, label: str = "") -> Evaluation:
    """Pool the counts of ``scenes`` (clean counting with the directed variant, or the published ``legacy``)."""
    if not scenes:
        raise ConfigError("no scene results to evaluate")
    count = legacy_counts if legacy else clean_counts
    counts = sum((count(s) for s in scenes), Counts())
    directed = None if legacy else sum((directed_counts(s) for s in scenes), Counts())
    thresholds = {s.threshold for s in scenes}
    twins = {s.twin for s in scenes}
    return Evaluation(label, thresholds.pop() if len(thresholds) == 1 else None,
                      twins.pop() if len(twins) == 1 else None, len(scenes), "legacy" if legacy else "clean",
                      counts, directed, tuple(s.seconds for s in scenes), tuple(v1_scene_scores(s) for s in scenes),
                      sum(found_only_reversed(s) for s in scenes))


def result_paths(patterns: Iterable[str | os.PathLike], exclude: Iterable[str | os.PathLike] = ()) -> list[Path]:
    """Files matched by ``patterns``: a folder means its ``*.json``, anything else is a glob (``**`` allowed).

    ``failures.json`` and the ``exclude`` paths are left out; each path appears once, in sorted order per
    pattern. ConfigError naming a pattern that matches no result file.
    """
    excluded = {Path(p).resolve() for p in exclude}
    found: dict[Path, Path] = {}
    for pattern in patterns:
        text = os.fspath(pattern)
        if os.path.isdir(text):
            matches = sorted(Path(text).glob("*.json"))
        else:
            matches = sorted(Path(p) for p in glob.glob(text, recursive=True))
        matches = [p for p in matches
                   if p.is_file() and p.name not in NOT_SCENE_FILES and p.resolve() not in excluded]
        if not matches:
            raise ConfigError(f"no scene result files match {text!r} (expected per-scene .json files or a "
                              f"folder of them)")
        for path in matches:
            found.setdefault(path.resolve(), path)
    return list(found.values())


def folder_threshold(path: Path) -> float | None:
    """λ_a from the name of a result file's folder (``0.3``, ``lambda_0.3``), or None."""
    match = _THRESHOLD_FOLDER.match(path.parent.name)
    return float(match.group(1)) if match else None


def group_results(scenes: Iterable[SceneLinks]) -> list[tuple[str, list[SceneLinks]]]:
    """Split results into threshold-sweep groups: by ``twin`` and ``threshold`` (the file's field, else its
    folder's name), or by folder when neither says. Groups sorted by twin, then threshold, then label.

    SceneError if one group holds the same scene twice.
    """
    groups: dict[tuple, list[SceneLinks]] = {}
    for scene in scenes:
        threshold = scene.threshold if scene.threshold is not None else folder_threshold(scene.path)
        if threshold is not None and scene.threshold is None:
            scene = SceneLinks(scene.path, scene.scene_id, scene.head_id, scene.tail_id, scene.independent_ids,
                               scene.links, scene.seconds, threshold, scene.twin)
        folder = "" if threshold is not None else str(scene.path.parent)
        groups.setdefault((scene.twin or "", threshold is None, threshold or 0.0, folder), []).append(scene)
    result = []
    for key in sorted(groups):
        twin, _, threshold, folder = key
        members = groups[key]
        seen: dict[tuple[int, int, int], Path] = {}
        for scene in members:
            identity = (scene.scene_id, scene.head_id, scene.tail_id)
            if identity in seen:
                raise SceneError(f"{scene.path}: scene {scene.scene_id} (head {scene.head_id}, tail "
                                 f"{scene.tail_id}) is already counted from {seen[identity]} in the same group; "
                                 f"give each threshold its own folder or a 'threshold' field")
            seen[identity] = scene.path
        label = folder or f"λ={_number(members[0].threshold)}"
        if twin:
            label = f"{twin} {label}"
        result.append((label, members))
    return result


@dataclasses.dataclass(frozen=True)
class Report:
    """Evaluations of every group, ROC points and the best threshold by F1 per twin form."""

    field: str
    counting: str
    evaluations: tuple[Evaluation, ...]
    roc: dict[str, list[dict]] = dataclasses.field(default_factory=dict)
    best: dict[str, dict] = dataclasses.field(default_factory=dict)
    not_results: tuple[Path, ...] = ()

    def to_json(self) -> dict:
        return {"field": self.field, "counting": self.counting,
                "groups": [e.to_json() for e in self.evaluations], "roc": self.roc, "best": self.best}


def evaluate_paths(patterns: Sequence[str | os.PathLike], legacy: bool = False, field: str = "causal_links",
                   exclude: Iterable[str | os.PathLike] = ()) -> Report:
    """Read, group and evaluate result files; ROC points (fallout, recall) and best λ by F1 per twin form.

    JSON files that are no per-scene result (``is_scene_result``), e.g. an earlier ``--out`` report, are left out
    and listed in ``not_results``; ConfigError when no result is left."""
    paths = result_paths(patterns, exclude)
    results = [p for p in paths if is_scene_result(p)]
    if not results:
        raise ConfigError(f"no scene result files among the {len(paths)} JSON files {[str(p) for p in paths]} "
                          f"(a result has a 'scene_id')")
    scenes = [read_scene_links(p, field) for p in results]
    evaluations = tuple(evaluate(members, legacy, label) for label, members in group_results(scenes))
    roc: dict[str, list[dict]] = {}
    best: dict[str, dict] = {}
    for evaluation in evaluations:
        twin = evaluation.twin or ""
        if evaluation.threshold is not None:
            roc.setdefault(twin, []).append({"threshold": evaluation.threshold, "fallout": evaluation.counts.fallout,
                                             "recall": evaluation.counts.recall})
        current = best.get(twin)
        if current is None or evaluation.counts.f1 > current["f1_score"]:
            best[twin] = {"label": evaluation.label, "threshold": evaluation.threshold,
                          "f1_score": evaluation.counts.f1}
    return Report(field, "legacy" if legacy else "clean", evaluations, roc, best,
                  tuple(p for p in paths if p not in results))


def is_scene_result(path: Path) -> bool:
    """False for a file holding valid JSON that is not an object with a ``scene_id`` (not a per-scene result);
    True otherwise, so that ``read_scene_links`` reports what is wrong with a malformed one."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return True
    return isinstance(data, dict) and "scene_id" in data


def _number(value: float | None) -> str:
    if value is None:
        return "-"
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _seconds(evaluation: Evaluation) -> str:
    mean, stdev = evaluation.time_mean, evaluation.time_stdev
    if mean is None:
        return "-"
    return f"{mean:.3g}" if stdev is None else f"{mean:.3g} ± {stdev:.3g}"


def format_report(report: Report) -> str:
    """The report as a text table (one row per group), then ROC points and the best threshold by F1."""
    counting = ("legacy (the published evaluate_performance.py counting)" if report.counting == "legacy"
                else "clean (unique unordered pairs; directed: head → tail only)")
    lines = [f"counting: {counting}; links: {report.field}"]
    header = ["group", "scenes", "TP", "FP", "FN", "TN", "precision", "recall", "fallout", "F1", "time (s)"]
    if report.counting == "clean":
        header += ["dir. P", "dir. R", "dir. F1", "rev. only"]
    rows = [header]
    for e in report.evaluations:
        c = e.counts
        row = [e.label, str(e.scenes), str(c.tp), str(c.fp), str(c.fn), str(c.tn), f"{c.precision:.3f}",
               f"{c.recall:.3f}", f"{c.fallout:.4f}", f"{c.f1:.3f}", _seconds(e)]
        if e.directed is not None:
            d = e.directed
            row += [f"{d.precision:.3f}", f"{d.recall:.3f}", f"{d.f1:.3f}", str(e.reversed_only)]
        rows.append(row)
    widths = [max(len(r[k]) for r in rows) for k in range(len(header))]
    for row in rows:
        lines.append("  ".join(v.ljust(w) if k == 0 else v.rjust(w) for k, (v, w) in enumerate(zip(row, widths))))
    groups_per_twin: dict[str, int] = {}
    for e in report.evaluations:
        groups_per_twin[e.twin or ""] = groups_per_twin.get(e.twin or "", 0) + 1
    for twin, points in report.roc.items():
        if len(points) > 1:
            text = ", ".join(f"λ={_number(p['threshold'])}: ({p['fallout']:.4f}, {p['recall']:.3f})" for p in points)
            lines.append(f"ROC (fallout, recall){' ' + twin if twin else ''}: {text}")
    for twin, best in report.best.items():
        if groups_per_twin.get(twin, 0) > 1:
            lines.append(f"best by F1{' (' + twin + ')' if twin else ''}: {best['label']} (F1 {best['f1_score']:.3f})")
    return "\n".join(lines)


def summary_line(evaluation: Evaluation) -> str:
    """One line: scenes, counting, precision, recall, F1, fallout; for the clean counting also the directed
    precision, recall and F1 (head → tail) and the scenes whose truth link was found only reversed."""
    c = evaluation.counts
    line = (f"evaluation{' ' + evaluation.label if evaluation.label else ''}: {evaluation.scenes} scenes, "
            f"{evaluation.counting} counting against head ↔ tail: precision {c.precision:.3f}, recall "
            f"{c.recall:.3f}, F1 {c.f1:.3f}, fallout {c.fallout:.4f} (TP {c.tp}, FP {c.fp}, FN {c.fn}, TN {c.tn})")
    d = evaluation.directed
    if d is not None:
        line += (f"; directed head → tail: precision {d.precision:.3f}, recall {d.recall:.3f}, F1 {d.f1:.3f}; "
                 f"found only reversed in {evaluation.reversed_only} of {evaluation.scenes} scenes")
    return line
