"""Building tasks (convoy scenes, windows of a recording and their parts), loading and running one."""

from __future__ import annotations

import glob
import math
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from simcars.replay import (
    Column,
    ConfigError,
    Recording,
    RecordingFormatError,
    SceneError,
    SceneMeta,
    check_map_path,
    detect_dataset,
    find_recording,
    read_header,
    read_recording,
    read_scene_meta,
    read_table,
)

from ..config import AnalysisConfig
from .protocol import AnalyseFunction, AnalysisRequest, SceneTask, TaskFailure, TaskOutput, document_text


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
        files = _trimmed_files(meta, directory)
        kind = detect_dataset(files, dataset)
        check_map_path(kind, map_path, option="--map")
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


def _trimmed_files(meta: SceneMeta, directory: Path):
    """The trimmed recording of ``meta`` in ``directory``. Its stem counts the independents, so a meta whose
    ``independent_ids`` were edited misses its files: SceneError saying which ids the trimmed recording of the same
    convoy lacks (or that the counts differ); RecordingFormatError when there is none."""
    try:
        return find_recording(directory, meta.stem)
    except RecordingFormatError:
        convoy = f"scene-{meta.scene_id}-{meta.tail_id}_follows_{meta.head_id}-"
        siblings = sorted(directory.glob(f"{glob.escape(convoy)}*_independent-tracksMeta.csv*"))
        if not siblings:
            raise
        tracks_meta = siblings[0]
        stem = tracks_meta.name.split("-tracksMeta.csv")[0]
        id_column = "trackId" if "trackId" in read_header(tracks_meta) else "id"
        ids = set(read_table(tracks_meta, [Column(id_column, "int")])[id_column].tolist())
        missing = [i for i in meta.agent_ids if i not in ids]
        lacks = f"names tracks {missing} that the trimmed recording {tracks_meta} lacks" if missing else \
            f"names {len(meta.independent_ids)} independents where the trimmed recording {tracks_meta} has " \
            f"{stem.rsplit('-', 1)[-1].split('_')[0]}"
        raise SceneError(f"{meta.path}: {lacks} (the trimmed files are named {meta.stem}-* after the count of "
                         f"independent_ids, so none are found)") from None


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
    kind = detect_dataset(files, dataset)
    check_map_path(kind, map_path, option="--map")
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
        agents = tuple(int(i) for i in agent_ids)
        twice = sorted({i for i in agents if agents.count(i) > 1})
        if twice:
            raise SceneError(f"agents {twice} are named more than once")
        absent = [i for i in agents if i not in window.tracks]
        if absent:
            raise SceneError(f"{files.tracks}: agents {absent} are not recorded in frames {first}..{last}")
        _check_extractable(window, agents, files.tracks)
    number = full.meta.recording_id
    name = f"recording-{number}-frames-{first}-{last}"
    if agents:
        name += "-agents-" + "_".join(str(i) for i in agents)
    task = SceneTask(name=name, source=f"{recording_dir}:{recording} frames {first}..{last}", dataset=kind,
                     map_path=task.map_path, recording_dir=str(recording_dir), recording=str(recording),
                     first_frame=first, last_frame=last, agent_ids=agents)
    return task, full


def _check_extractable(window: Recording, agents: Sequence[int], source: Path) -> None:
    """SceneError naming ``source`` for an agent whose actions cannot be extracted in ``window`` (e.g. a track
    recorded too briefly there): the analysis would fail on it only after loading and learning."""
    from simcars.envs.world import extract_actions

    for agent in agents:
        try:
            extract_actions(window, agent)
        except SceneError as error:
            first, last = window.frame_range
            raise SceneError(f"{source}: agent {agent} cannot be analysed in frames {first}..{last}: "
                             f"{error}") from None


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
    first, last = task.frames
    parts = []
    for lo in range(first, last + 1, step):
        hi = min(lo + step - 1, last)
        parts.append(replace(task, name=f"{task.name}-affected-{lo}-{hi}", affected_frames=(lo, hi),
                             source=f"{task.source}, affected actions from frames {lo}..{hi}"))
    return parts


def _read_recording(task: SceneTask) -> Recording:
    if task.meta_path is not None:                      # a scene
        directory = task.trimmed_dir or str(Path(task.meta_path).parent)
        stem = read_scene_meta(task.meta_path).stem
    elif task.recording_dir is None or task.recording is None:
        raise ConfigError(f"task {task.name or task.source} names neither a scene meta nor a recording")
    else:
        directory, stem = task.recording_dir, task.recording
    check_map_path(task.dataset, task.map_path, option="--map")
    return read_recording(directory, stem, task.dataset or "auto", task.map_path)


def load_task(task: SceneTask) -> tuple[Recording, SceneMeta | None]:
    """The task's recording (and scene meta); SceneError if it lacks a track the task names."""
    recording = _read_recording(task)
    if task.meta_path is None:                          # a window
        return recording, None
    meta = read_scene_meta(task.meta_path)
    missing = [i for i in meta.agent_ids if i not in recording.tracks]
    if missing:
        raise SceneError(f"{meta.path}: names tracks {missing} that the trimmed recording "
                         f"{recording.source or meta.stem} does not have")
    return recording, meta


def run_task(task: SceneTask, needed: dict[str, tuple[float, ...]], analyse: AnalyseFunction,
             recording: Recording | None = None, include_time: bool = True,
             config: AnalysisConfig | None = None) -> list[TaskOutput]:
    """Load ``task`` (unless ``recording`` is given) and analyse it once per twin form in ``needed`` (twin →
    thresholds to answer) with the options ``config`` (default ``AnalysisConfig()``). Runs in a worker process for
    ``jobs > 1``; raises on failure."""
    config = AnalysisConfig() if config is None else config
    meta = None
    if recording is None:
        recording, meta = load_task(task)
    elif task.meta_path is not None:                    # a scene
        meta = read_scene_meta(task.meta_path)
    agents: tuple[int, ...] | None
    if meta is not None:
        request_meta = {"scene_id": meta.scene_id, "convoy_head_id": meta.head_id, "convoy_tail_id": meta.tail_id,
                        "independent_ids": list(meta.independent_ids)}
        agents, window = meta.agent_ids, None
    else:
        request_meta, agents, window = None, task.agent_ids, task.frames
    outputs = []
    for twin, thresholds in needed.items():
        request = AnalysisRequest(recording, agents, request_meta, window, twin, thresholds, include_time,
                                  task.affected_frames, config)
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


def _run_task_or_failure(task: SceneTask, needed: dict[str, tuple[float, ...]], analyse: AnalyseFunction,
                         recording: Recording | None, include_time: bool,
                         config: AnalysisConfig) -> list[TaskOutput] | TaskFailure:
    """``run_task``, with its exception turned into a TaskFailure: the per-task function of every engine."""
    try:
        return run_task(task, needed, analyse, recording, include_time, config)
    except Exception as error:  # noqa: BLE001 - a failed scene must not stop the others
        return TaskFailure.of(error)
