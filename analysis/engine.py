"""The scene runner behind ``simcars analyse``: many scenes, several thresholds, a process pool or a Ray cluster,
resumable.

A *task* is one convoy scene (meta JSON + trimmed recording) or one window of a full recording. For each task and
twin form the runner loads the recording, runs the analysis **once** and thresholds it at every requested λ_a:
the planned best actions of the twin worlds do not depend on λ_a, only the final link test d_a > λ_a does.

Output layout under ``out_dir``: ``<stem>.json`` for one twin form and one threshold (with figures, the PNGs of its
links in ``<stem>-figures/`` beside it); ``<twin>/`` and/or ``<λ>/`` folders (``0``, ``0.3``) when several are asked
for; ``failures.json`` lists the tasks that failed in the latest run (removed when a run has none). Every file is
written atomically (temporary file + rename) by the parent process, so an interrupted run leaves only complete
files and a rerun skips them (``force`` recomputes).
A failing task is reported and the others continue. The same inputs give byte-identical files whatever the
number of jobs and whatever the engine (only the measured ``time_elapsed_in_microseconds`` of a real analysis
varies between runs).

An *engine* only schedules: it takes the pending tasks and yields each one's outputs (or its error) as it
completes; ``run`` does everything else (skipping, writing, failures, progress). ``local``: in this process for one
job, else a process pool of ``jobs`` workers; ``ray``: Ray tasks on the cluster at ``address`` (default: a Ray
instance this process starts, or the one it is already connected to), at most ``jobs`` at a time. Ray is an
optional dependency, imported only by the ``ray`` engine.

The analysis itself is a parameter (``analyse``, default ``analyse_with_core``), so the runner can be exercised
without the causal-analysis core.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import logging
import math
import multiprocessing
import os
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from simcars.replay.atomic import write_bytes_atomic, write_text_atomic
from simcars.replay.errors import ConfigError, SceneError, SimCARSError
from simcars.replay.files import find_recording
from simcars.replay.recording import Recording
from simcars.replay.scenes import SceneMeta, read_scene_meta
from simcars.replay.tables import Column, read_header, read_table

logger = logging.getLogger(__name__)

TWIN_FORMS = ("asymmetric", "symmetric")
FAILURES_FILE = "failures.json"
ENGINES = ("local", "ray")
LEVELX_DATASETS = ("ind", "round", "exid", "unid")


# --------------------------------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class SceneTask:
    """One unit of work, picklable: a convoy scene or a window of a recording.

    Scene: ``meta_path`` (and ``trimmed_dir``, default the meta's folder). Window: ``recording_dir`` and
    ``recording`` (id or prefix), frames ``first_frame..last_frame`` (inclusive) and optionally ``agent_ids``;
    ``affected_frames`` limits the affected actions to those starting in these frames (one part of a split window).
    ``dataset`` is ``highd`` or an inD-family name (``None``: the reader infers it); ``map_path`` a lanelet2 map.
    """

    name: str
    source: str
    dataset: str | None = "highd"
    map_path: str | None = None
    meta_path: str | None = None
    trimmed_dir: str | None = None
    recording_dir: str | None = None
    recording: str | None = None
    first_frame: int | None = None
    last_frame: int | None = None
    agent_ids: tuple[int, ...] | None = None
    affected_frames: tuple[int, int] | None = None

    @property
    def is_scene(self) -> bool:
        return self.meta_path is not None


@dataclass(frozen=True)
class AnalysisRequest:
    """What the analysis function receives: the loaded recording and what to analyse of it.

    ``meta`` is the scene's published meta object (``scene_id``, ``convoy_head_id``, ``convoy_tail_id``,
    ``independent_ids``) for a scene, None for a window; ``window`` is (first, last) frame for a window.
    ``thresholds`` (λ_a ≥ 0, ascending) are all to be answered from one run of the twin worlds.
    ``include_time`` False: write ``time_elapsed_in_microseconds`` = 0 and no time breakdown (reproducible files).
    """

    recording: Recording
    agent_ids: tuple[int, ...] | None
    meta: dict | None
    window: tuple[int, int] | None
    twin: str
    thresholds: tuple[float, ...]
    include_time: bool = True
    affected_frames: tuple[int, int] | None = None


@dataclass(frozen=True)
class ThresholdResult:
    """The output of one threshold: the JSON object, one explanation sentence per link, and optionally the exact
    text to write (the core's own serialisation); without ``text`` the runner serialises ``document``, adding
    ``threshold``, ``twin`` and ``explanations`` where it lacks them. ``figures``: file name → PNG bytes, written
    into ``figures_folder`` of the JSON."""

    document: dict
    explanations: tuple[str, ...] = ()
    text: str | None = None
    figures: dict[str, bytes] = field(default_factory=dict)


#: ``analyse(request) -> one ThresholdResult per request.thresholds``, in that order. Must be picklable
#: (a module-level function) for ``jobs > 1`` and importable by the Ray workers for the ``ray`` engine.
AnalyseFunction = Callable[[AnalysisRequest], Sequence[ThresholdResult]]


def analyse_with_core(request: AnalysisRequest, figures: bool = False) -> list[ThresholdResult]:
    """The real analysis (``simcars.analysis.discovery``): the twin worlds run once, at the smallest threshold, and
    every threshold's links are read off the tested pairs' impacts (``analysis_at_threshold``). ``figures``: also
    draw each threshold's link figures (``figures.figure_pngs``)."""
    from simcars.analysis import discovery

    config = discovery.AnalysisConfig(threshold=min(request.thresholds), twin=request.twin)
    if request.window is None:
        analysis = discovery.analyse_scene(request.recording, request.agent_ids, config, meta=request.meta)
    else:
        first, last = request.window
        analysis = discovery.analyse_window(request.recording, first, last, request.agent_ids, config=config,
                                            affected_frames=request.affected_frames)
    results = []
    for threshold in request.thresholds:
        at = analysis_at_threshold(analysis, threshold, request.recording.road_map)
        text = at.to_json(include_time=request.include_time)
        pngs = {}
        if figures:
            from simcars.analysis.figures import figure_pngs

            pngs = figure_pngs(request.recording, at)
        results.append(ThresholdResult(json.loads(text), tuple(at.explanations), text, pngs))
    return results


def analysis_at_threshold(analysis, threshold: float, road_map=None):
    """A ``discovery.SceneAnalysis`` as if run at λ_a = ``threshold``: the same twin-world tests (their best
    actions, and so impacts, do not depend on λ_a), linked by ``twins.PairResult.links_at``, with the graph,
    explanations, config and link count to match. Uses the core's own ``at_threshold`` when it has one.
    ``tests/test_analyse_cli.py`` checks the result is byte-identical to a run at that threshold."""
    from dataclasses import replace

    from simcars.analysis.explain import explain_graph
    from simcars.analysis.graph import CausalGraph, Link

    if threshold == analysis.config.threshold:
        return analysis
    if callable(getattr(analysis, "at_threshold", None)):
        return analysis.at_threshold(threshold)
    discard = analysis.config.discard_crashed
    pairs = tuple(replace(p, threshold=float(threshold), linked=p.links_at(threshold, discard))
                  for p in analysis.pairs)
    graph = CausalGraph(analysis.graph.actions, frame_rate=analysis.graph.frame_rate,
                        first_frame=analysis.graph.first_frame)
    for p in pairs:
        if p.linked:
            graph.add(Link(p.cause_id, p.cause_index, p.effect_id, p.effect_index, p.impact, p.factual_best,
                           p.counterfactual_best, p.twin))
    explanations = tuple(explain_graph(graph, analysis.profiles, road_map=road_map))
    changes = {}
    stats = getattr(analysis, "stats", None)
    if isinstance(stats, dict) and "links" in stats:
        changes["stats"] = {**stats, "links": len(graph)}
    return replace(analysis, graph=graph, pairs=pairs, explanations=explanations,
                   config=analysis.config.replace(threshold=float(threshold)), **changes)


# --------------------------------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class RunSettings:
    """Options of one run. ``thresholds`` ascending and unique, ``twins`` a subset of TWIN_FORMS; ``jobs`` worker
    processes (1: in this process) or, for the ``ray`` engine, the most tasks at a time (None: no cap, as many as
    the cluster's CPUs; the local engine takes None as 1); ``progress`` shows a tqdm bar on stderr (only if stderr
    is a terminal); ``include_time`` False writes zero times (see AnalysisRequest); ``engine`` one of ENGINES;
    ``address`` the Ray cluster (``ray.init(address=...)``; None: start a local instance with ``jobs`` CPUs)."""

    out_dir: Path
    thresholds: tuple[float, ...] = (0.0,)
    twins: tuple[str, ...] = ("symmetric",)
    jobs: int | None = 1
    force: bool = False
    progress: bool = True
    include_time: bool = True
    engine: str = "local"
    address: str | None = None

    def __post_init__(self) -> None:
        thresholds = tuple(float(t) for t in self.thresholds)
        if not thresholds:
            raise ConfigError("give at least one threshold")
        bad = [t for t in thresholds if not math.isfinite(t) or t < 0]
        if bad:
            raise ConfigError(f"--threshold must be a finite number >= 0 (λ_a), got {_threshold_text(bad[0])}")
        object.__setattr__(self, "thresholds", tuple(sorted(set(thresholds))))
        twins = tuple(dict.fromkeys(self.twins))
        unknown = [t for t in twins if t not in TWIN_FORMS]
        if unknown or not twins:
            raise ConfigError(f"--twin must be one of {list(TWIN_FORMS)} or 'both', got {unknown or twins}")
        object.__setattr__(self, "twins", twins)
        if self.engine not in ENGINES:
            raise ConfigError(f"--engine must be one of {list(ENGINES)}, got {self.engine!r}")
        if self.address is not None and self.engine != "ray":
            raise ConfigError("--address only applies to --engine ray")
        if self.jobs is None and self.engine == "local":
            object.__setattr__(self, "jobs", 1)
        if self.jobs is not None and self.jobs < 1:
            raise ConfigError(f"--jobs must be at least 1, got {self.jobs}")
        object.__setattr__(self, "out_dir", Path(self.out_dir))

    def output_path(self, name: str, twin: str, threshold: float) -> Path:
        """Where the result of ``name`` for ``twin`` and ``threshold`` goes (layout in the module docstring)."""
        folder = self.out_dir
        if len(self.twins) > 1:
            folder = folder / twin
        if len(self.thresholds) > 1:
            folder = folder / _threshold_text(threshold)
        return folder / f"{name}.json"

    def output_folders(self) -> list[tuple[str, float, Path]]:
        """(twin, threshold, folder) of every output folder."""
        return [(twin, t, self.output_path("x", twin, t).parent) for twin in self.twins for t in self.thresholds]


def figures_folder(output: Path) -> Path:
    """The folder of the figures of output JSON ``output``: ``<stem>-figures`` beside it."""
    return output.with_name(f"{output.stem}-figures")


def _threshold_text(value: float) -> str:
    """``0``, ``0.3``, ``1e-05``: the folder name of a threshold (parsed back by the evaluator)."""
    return str(int(value)) if math.isfinite(value) and float(value).is_integer() else repr(float(value))


# --------------------------------------------------------------------------------------------------- building tasks


def scene_tasks(meta_paths: Sequence[str | os.PathLike], trimmed_dir: str | os.PathLike | None = None,
                dataset: str = "auto", map_path: str | os.PathLike | None = None) -> list[SceneTask]:
    """Tasks of scene meta JSONs, validated up front (cheaply: meta, files present, named ids in tracksMeta).

    SceneError / RecordingFormatError naming the file for malformed meta, missing trimmed files or an id the
    trimmed recording lacks; ConfigError for two scenes with the same stem.
    """
    tasks = []
    stems: dict[str, Path] = {}
    for meta_path in meta_paths:
        meta = read_scene_meta(meta_path)
        directory = Path(trimmed_dir) if trimmed_dir is not None else meta.path.parent
        files = find_recording(directory, meta.stem)
        kind = _dataset_of(files.tracks_meta, dataset)
        _check_map(kind, map_path)
        id_column = "id" if kind == "highd" else "trackId"
        ids = set(read_table(files.tracks_meta, [Column(id_column, "int")])[id_column].tolist())
        missing = [i for i in meta.agent_ids if i not in ids]
        if missing:
            raise SceneError(f"{meta.path}: names tracks {missing} that the trimmed recording "
                             f"{files.tracks_meta} does not have")
        if meta.stem in stems:
            raise ConfigError(f"{meta.path} and {stems[meta.stem]} are the same scene ({meta.stem}); "
                              f"their outputs would collide")
        stems[meta.stem] = meta.path
        tasks.append(SceneTask(name=meta.stem, source=str(meta.path), dataset=kind,
                               map_path=None if map_path is None else str(map_path), meta_path=str(meta.path),
                               trimmed_dir=str(directory)))
    return tasks


def window_task(recording_dir: str | os.PathLike, recording: str, first_frame: int | None, last_frame: int | None,
                agent_ids: Sequence[int] | None = None, dataset: str = "auto",
                map_path: str | os.PathLike | None = None) -> tuple[SceneTask, Recording]:
    """The task of a window of a full recording, validated by loading it; returns the task and the recording.

    ``first_frame`` / ``last_frame`` default to the recording's span. SceneError for an empty window
    (first > last), a window outside the recording, or agents absent from the window.
    """
    if first_frame is not None and last_frame is not None and first_frame > last_frame:
        raise SceneError(f"empty window: --start {first_frame} is after --end {last_frame}")
    files = find_recording(recording_dir, recording)
    kind = _dataset_of(files.tracks_meta, dataset)
    _check_map(kind, map_path)
    task = SceneTask(name="", source=f"{recording_dir}:{recording}", dataset=kind,
                     map_path=None if map_path is None else str(map_path), recording_dir=str(recording_dir),
                     recording=str(recording))
    full = _read_recording(task)
    first, last = full.frame_range
    first = first if first_frame is None else int(first_frame)
    last = last if last_frame is None else int(last_frame)
    window = full.window(first, last)
    if not window.tracks:
        span = full.frame_range
        raise SceneError(f"{files.tracks}: no track in frames {first}..{last}; the recording spans frames "
                         f"{span[0]}..{span[1]}")
    agents = None
    if agent_ids:
        agents = tuple(dict.fromkeys(int(i) for i in agent_ids))
        absent = [i for i in agents if i not in window.tracks]
        if absent:
            raise SceneError(f"{files.tracks}: agents {absent} are not recorded in frames {first}..{last}")
    number = full.meta.recording_id
    name = f"recording-{number}-frames-{first}-{last}"
    if agents:
        name += "-agents-" + "_".join(str(i) for i in agents)
    task = SceneTask(name=name, source=f"{recording_dir}:{recording} frames {first}..{last}", dataset=kind,
                     map_path=task.map_path, recording_dir=str(recording_dir), recording=str(recording),
                     first_frame=first, last_frame=last, agent_ids=agents)
    return task, full


def split_window(task: SceneTask, seconds: float, frame_rate: float) -> list[SceneTask]:
    """The parts of a window task, one per ``seconds`` of affected-action start frames (the last may be shorter):
    each tests the affected actions starting in its frames against every agent of the window, so the parts
    together test exactly the window's pairs, and can run in parallel (``--jobs``, Ray). Output names get
    ``-affected-{first}-{last}``."""
    if task.is_scene:
        raise ConfigError("only a recording window can be split")
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ConfigError(f"--split must be a positive number of seconds, got {seconds!r}")
    step = max(1, round(seconds * frame_rate))
    parts = []
    for lo in range(task.first_frame, task.last_frame + 1, step):
        hi = min(lo + step - 1, task.last_frame)
        parts.append(replace(task, name=f"{task.name}-affected-{lo}-{hi}", affected_frames=(lo, hi),
                             source=f"{task.source}, affected actions from frames {lo}..{hi}"))
    return parts


def _dataset_of(tracks_meta: Path, dataset: str | None) -> str | None:
    """``highd`` or an inD-family name; ``auto`` looks at the tracksMeta header (highD: ``id``, else ``trackId``),
    giving None (the inD-family reader infers which) for the latter."""
    if dataset not in (None, "auto"):
        return dataset
    header = read_header(tracks_meta)
    return "highd" if "trackId" not in header else None


def _check_map(dataset: str | None, map_path: str | os.PathLike | None) -> None:
    if dataset == "highd" and map_path is not None:
        raise ConfigError("--map is for inD/rounD/exiD/uniD lanelet2 maps; a highD recording's lanes come from "
                          "its recordingMeta lane markings")


def _read_recording(task: SceneTask) -> Recording:
    from simcars.replay.highd import read_highd
    from simcars.replay.levelx import read_levelx

    if task.is_scene:
        directory = task.trimmed_dir or str(Path(task.meta_path).parent)
        stem = read_scene_meta(task.meta_path).stem
    else:
        directory, stem = task.recording_dir, task.recording
    if task.dataset == "highd":
        _check_map(task.dataset, task.map_path)
        return read_highd(directory, stem)
    return read_levelx(directory, stem, task.dataset, task.map_path)


def load_task(task: SceneTask) -> tuple[Recording, SceneMeta | None]:
    """The task's recording (and scene meta); SceneError if it lacks a track the task names."""
    recording = _read_recording(task)
    if not task.is_scene:
        return recording, None
    meta = read_scene_meta(task.meta_path)
    missing = [i for i in meta.agent_ids if i not in recording.tracks]
    if missing:
        raise SceneError(f"{meta.path}: names tracks {missing} that the trimmed recording "
                         f"{recording.source or meta.stem} does not have")
    return recording, meta


# --------------------------------------------------------------------------------------------------- running


@dataclass(frozen=True)
class TaskOutput:
    """One file to write: twin form, threshold, the JSON text and the explanations; and its figures (PNG bytes)."""

    twin: str
    threshold: float
    text: str
    explanations: tuple[str, ...]
    figures: dict[str, bytes] = field(default_factory=dict)


@dataclass
class TaskOutcome:
    """What became of one task: its outputs (empty if skipped), or its error."""

    task: SceneTask
    outputs: list[TaskOutput] = field(default_factory=list)
    skipped: bool = False
    error_type: str | None = None
    message: str | None = None
    trace: str | None = None

    @property
    def failed(self) -> bool:
        return self.error_type is not None


@dataclass
class RunReport:
    """Outcomes of a run in task order, and the paths written."""

    settings: RunSettings
    outcomes: list[TaskOutcome]
    written: list[Path]

    @property
    def failed(self) -> list[TaskOutcome]:
        return [o for o in self.outcomes if o.failed]

    @property
    def skipped(self) -> list[TaskOutcome]:
        return [o for o in self.outcomes if o.skipped]

    @property
    def analysed(self) -> list[TaskOutcome]:
        return [o for o in self.outcomes if not o.skipped and not o.failed]


def run_task(task: SceneTask, needed: dict[str, tuple[float, ...]], analyse: AnalyseFunction,
             recording: Recording | None = None, include_time: bool = True) -> list[TaskOutput]:
    """Load ``task`` (unless ``recording`` is given) and analyse it once per twin form in ``needed`` (twin →
    thresholds to answer). Runs in a worker process for ``jobs > 1``; raises on failure."""
    meta = None
    if recording is None:
        recording, meta = load_task(task)
    elif task.is_scene:
        meta = read_scene_meta(task.meta_path)
    if task.is_scene:
        request_meta = {"scene_id": meta.scene_id, "convoy_head_id": meta.head_id, "convoy_tail_id": meta.tail_id,
                        "independent_ids": list(meta.independent_ids)}
        agents, window = meta.agent_ids, None
    else:
        request_meta, agents, window = None, task.agent_ids, (task.first_frame, task.last_frame)
    outputs = []
    for twin, thresholds in needed.items():
        request = AnalysisRequest(recording, agents, request_meta, window, twin, thresholds, include_time,
                                  task.affected_frames)
        results = list(analyse(request))
        if len(results) != len(thresholds):
            raise RuntimeError(f"the analysis returned {len(results)} results for {len(thresholds)} thresholds")
        for threshold, result in zip(thresholds, results):
            text = result.text
            if text is None:
                document = dict(result.document)
                document.setdefault("threshold", threshold)
                document.setdefault("twin", twin)
                document.setdefault("explanations", list(result.explanations))
                text = document_text(document)
            outputs.append(TaskOutput(twin, threshold, text, tuple(result.explanations), dict(result.figures)))
    return outputs


def document_text(document: dict) -> str:
    """Compact JSON text of an output object like the published files (no whitespace, key order kept, numpy
    scalars as numbers)."""
    return json.dumps(document, separators=(",", ":"), ensure_ascii=False, allow_nan=False, default=_plain)


def _plain(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (set, frozenset, tuple)):
        return list(value)
    raise TypeError(f"cannot write a {type(value).__name__} to JSON")


def run(tasks: Sequence[SceneTask], settings: RunSettings, analyse: AnalyseFunction = analyse_with_core,
        preloaded: dict[str, Recording] | None = None, on_outcome: Callable[[TaskOutcome], None] | None = None,
        ) -> RunReport:
    """Run ``tasks``: skip finished ones (unless ``settings.force``), analyse the rest on ``settings.engine``
    (``settings.jobs`` at a time), write each output atomically as it arrives, record failures in
    ``failures.json``.

    ``preloaded`` maps a task name to its already-loaded recording (used in-process only). ``on_outcome`` is
    called in the parent for every finished or failed task (not for skipped ones), in completion order.
    """
    preloaded = preloaded or {}
    outcomes = {task.name: TaskOutcome(task) for task in tasks}
    pending: list[tuple[SceneTask, dict[str, tuple[float, ...]]]] = []
    for task in tasks:
        needed = {}
        for twin in settings.twins:
            missing = tuple(t for t in settings.thresholds
                            if settings.force or not settings.output_path(task.name, twin, t).exists())
            if missing:
                needed[twin] = missing
        if needed:
            pending.append((task, needed))
        else:
            outcomes[task.name].skipped = True
    if len(pending) < len(tasks):
        logger.info("%d of %d scenes already analysed in %s: skipped (force recomputes)",
                    len(tasks) - len(pending), len(tasks), settings.out_dir)
    written: list[Path] = []

    def finish(outcome: TaskOutcome) -> None:
        for output in outcome.outputs:
            path = settings.output_path(outcome.task.name, output.twin, output.threshold)
            write_text_atomic(path, output.text)
            written.append(path)
            for name, png in output.figures.items():
                figure = figures_folder(path) / name
                write_bytes_atomic(figure, png)
                written.append(figure)
        if on_outcome is not None:
            on_outcome(outcome)

    schedule = _on_ray if settings.engine == "ray" else _locally
    bar = _progress_bar(len(pending), settings.progress)
    try:
        with contextlib.closing(schedule(pending, settings, analyse, preloaded)) as results:
            for task, result in results:
                outcome = outcomes[task.name]
                if isinstance(result, TaskFailure):
                    _record_failure(outcome, result)
                else:
                    outcome.outputs = result
                finish(outcome)
                bar.update(1)
    finally:
        bar.close()
    report = RunReport(settings, [outcomes[task.name] for task in tasks], written)
    _write_failures(report)
    return report


# --------------------------------------------------------------------------------------------------- engines
#
# ``engine(pending, settings, analyse, preloaded)`` yields ``(task, outputs or TaskFailure)`` for every pending
# (task, needed) pair as it completes, each computed by ``_run_task_or_failure`` (in this process, a pool worker or
# a Ray worker); a failed task must not stop the others.

Pending = Sequence[tuple[SceneTask, dict[str, tuple[float, ...]]]]
Results = Iterator[tuple[SceneTask, "list[TaskOutput] | TaskFailure"]]


@dataclass(frozen=True)
class TaskFailure:
    """Why a task failed, as plain text: made where it failed, so it always pickles back (an exception need not:
    one whose ``__init__`` does not take its ``args`` fails to unpickle and would break a process pool)."""

    error_type: str
    message: str
    trace: str | None = None

    @classmethod
    def of(cls, error: BaseException) -> TaskFailure:
        """Type name and message; the traceback too unless it is a SimCARSError (bad input, said by the message)."""
        trace = None if isinstance(error, SimCARSError) else "".join(traceback.format_exception(error))
        return cls(type(error).__name__, str(error) or repr(error), trace)


def _run_task_or_failure(task: SceneTask, needed: dict[str, tuple[float, ...]], analyse: AnalyseFunction,
                         recording: Recording | None, include_time: bool) -> list[TaskOutput] | TaskFailure:
    """``run_task``, with its exception turned into a TaskFailure: the per-task function of every engine."""
    try:
        return run_task(task, needed, analyse, recording, include_time)
    except Exception as error:  # noqa: BLE001 - a failed scene must not stop the others
        return TaskFailure.of(error)


def _locally(pending: Pending, settings: RunSettings, analyse: AnalyseFunction,
             preloaded: dict[str, Recording]) -> Results:
    """The ``local`` engine: in this process for one job (or one task), else a process pool of ``jobs``."""
    if settings.jobs == 1 or len(pending) <= 1:
        for task, needed in pending:
            yield task, _run_task_or_failure(task, needed, analyse, preloaded.get(task.name), settings.include_time)
        return
    context = multiprocessing.get_context("forkserver" if "forkserver" in
                                          multiprocessing.get_all_start_methods() else "spawn")
    pool = concurrent.futures.ProcessPoolExecutor(settings.jobs, mp_context=context)
    try:
        futures = {pool.submit(_run_task_or_failure, task, needed, analyse, None, settings.include_time): task
                   for task, needed in pending}
        for future in concurrent.futures.as_completed(futures):
            try:
                result = future.result()
            except Exception as error:  # noqa: BLE001 - a worker that died
                result = TaskFailure.of(error)
            yield futures[future], result
    except BaseException:  # e.g. Ctrl-C: drop the queued scenes; finished ones are already written
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def require_ray():
    """The ``ray`` module, imported here only; ConfigError telling how to install it when it is missing."""
    try:
        import ray
    except ImportError as error:
        raise ConfigError(f"--engine ray needs the optional ray package ({error}): pip install 'simcars[ray]' "
                          f"(or pip install ray)") from None
    return ray


def _on_ray(pending: Pending, settings: RunSettings, analyse: AnalyseFunction,
            preloaded: dict[str, Recording]) -> Results:
    """The ``ray`` engine: one Ray task (1 CPU) per pending task, at most ``settings.jobs`` in flight (None: all
    queued, Ray runs as many as the cluster's CPUs). Connects to ``settings.address`` or starts a local instance
    (``jobs`` CPUs), unless this process is already connected to one; disconnects (and stops a started instance)
    afterwards. The workers must be able to import simcars (and ``analyse``)."""
    if not pending:
        return
    ray = require_ray()
    started = False
    if not ray.is_initialized():
        options = {"address": settings.address, "logging_level": logging.WARNING,
                   "log_to_driver": logger.isEnabledFor(logging.INFO)}
        if settings.address is None and not os.environ.get("RAY_ADDRESS"):  # ray.init starts a local instance
            options.update(include_dashboard=False, **({} if settings.jobs is None else {"num_cpus": settings.jobs}))
        try:
            ray.init(**options)
        except Exception as error:  # noqa: BLE001 - e.g. no cluster at the address
            address = settings.address or os.environ.get("RAY_ADDRESS")
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            raise ConfigError(f"--engine ray: cannot start or reach {where}: {type(error).__name__}: "
                              f"{error}") from None
        started = True
    remote = ray.remote(num_cpus=1)(_run_task_or_failure)
    queue = list(pending)[::-1]
    cap = settings.jobs or len(queue)
    in_flight: dict = {}
    try:
        while queue or in_flight:
            while queue and len(in_flight) < cap:
                task, needed = queue.pop()
                in_flight[remote.remote(task, needed, analyse, None, settings.include_time)] = task
            [done], _ = ray.wait(list(in_flight), num_returns=1)
            task = in_flight.pop(done)
            try:
                result = ray.get(done)
            except Exception as error:  # noqa: BLE001 - e.g. the worker or its node died
                result = TaskFailure.of(error)
            yield task, result
    except BaseException:  # e.g. Ctrl-C: cancel the running and queued tasks; finished ones are written
        for ref in in_flight:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def _record_failure(outcome: TaskOutcome, failure: TaskFailure) -> None:
    outcome.outputs = []
    outcome.error_type, outcome.message, outcome.trace = failure.error_type, failure.message, failure.trace
    logger.debug("%s failed: %s", outcome.task.source, failure.trace or failure.message)


def _write_failures(report: RunReport) -> None:
    path = report.settings.out_dir / FAILURES_FILE
    failed = report.failed
    if failed:
        entries = [{"scene": o.task.name, "input": o.task.source, "error": o.error_type, "message": o.message,
                    **({"traceback": o.trace} if o.trace else {})} for o in failed]
        write_text_atomic(path, json.dumps(entries, indent=2, ensure_ascii=False) + "\n")
    elif path.exists():
        path.unlink()


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, wanted: bool):
    """A tqdm bar on stderr when ``wanted``, stderr is a terminal and there is work; else a silent stand-in."""
    if not wanted or total == 0 or not sys.stderr.isatty():
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="scene", file=sys.stderr, dynamic_ncols=True)


def report_line(outcome: TaskOutcome) -> str:
    """The stderr line of a failed task."""
    return f"simcars: scene {outcome.task.name} ({outcome.task.source}) failed: {outcome.error_type}: {outcome.message}"
