"""Two-vehicle convoy scenes: the published extraction of the SimCARS v2 paper (docs/datasets.md, "Convoy scenes").

A scene is a convoy head (leader) L, its tail (follower) F and one "independent" vehicle per other lane, all
present for a common window of at least 10 s. The rules are those of the published script
(``extract_two_agent_convoy_scenes.py``), re-implemented here:

* valid track: no lane change and ``numFrames / frameRate >= 10``; convoy track: valid and
  ``|maxXVelocity - minXVelocity| / |maxXVelocity| >= 0.2``;
* for each convoy track L (tracksMeta order): ``0 <= minDHW(L) < 20`` rejects; the first frame with
  ``followingId > 0`` fixes F and the convoy lane (``laneId`` there), a later different positive
  ``followingId`` rejects; F must be a convoy track with ``0 <= minDHW(F) < 10``; the common window
  ``[max initialFrame, min finalFrame]`` must satisfy ``(end - start) / frameRate >= 10``;
* independents, first fit over valid tracks in tracksMeta order, skipping tracks used by earlier scenes: a
  track is taken if the window shrunk to its lifetime still spans 10 s and its first-frame lane is not yet used;
* a scene needs at least one independent; its tracks are then marked used (which only blocks later
  independents, so one scene's follower can lead the next).

Outputs use the published names, stem ``scene-{i}-{F}_follows_{L}-{k}_independent``: the meta JSON
``<stem>.json`` and the trimmed recording ``<stem>-recordingMeta.csv`` (a copy), ``<stem>-tracksMeta.csv`` (rows
of tracks alive strictly inside the window) and ``<stem>-tracks.csv`` (all rows of those tracks), copied
line by line so every value keeps its original text.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_paths, write_text_atomic
from .errors import SceneError
from .files import RecordingFiles, find_recording, recording_ids
from .highd import HighDTables, read_highd, read_highd_tables
from .recording import Recording
from .tables import open_text

MIN_WINDOW_S = 10.0
MAX_FOLLOWER_DHW_M = 10.0
MIN_LEADER_CLEARANCE_M = 20.0
MIN_SPEED_CHANGE_RATIO = 0.2

#: Time-series variables of the baseline CSV (``<stem>.csv``): suffix → highD column.
SERIES_COLUMNS = {"a": "xAcceleration", "v": "xVelocity"}


@dataclass(frozen=True)
class ConvoyScene:
    """One convoy scene of recording ``recording_id``: head → tail plus independents over a frame window."""

    recording_id: int
    head_id: int
    tail_id: int
    independent_ids: tuple[int, ...]
    first_frame: int
    last_frame: int
    lane_id: int

    @property
    def stem(self) -> str:
        """The published file-name stem."""
        return (f"scene-{self.recording_id}-{self.tail_id}_follows_{self.head_id}-"
                f"{len(self.independent_ids)}_independent")

    @property
    def agent_ids(self) -> tuple[int, ...]:
        """Head, tail, then the independents."""
        return (self.head_id, self.tail_id, *self.independent_ids)

    def meta(self) -> dict:
        """The published meta JSON object (keys in the published order)."""
        return {"scene_id": self.recording_id, "convoy_head_id": self.head_id, "convoy_tail_id": self.tail_id,
                "independent_ids": list(self.independent_ids)}


#: Columns the extraction reads (optional in a highD file, required here).
NEEDED_COLUMNS = {
    "tracks_meta": ("id", "initialFrame", "finalFrame", "numFrames", "minXVelocity", "maxXVelocity", "minDHW",
                    "numLaneChanges"),
    "tracks": ("id", "frame", "laneId", "followingId"),
}


def _check_columns(tables: HighDTables) -> None:
    """SceneError naming the file and the columns if ``tables`` lack a column the convoy extraction needs."""
    for part, names in NEEDED_COLUMNS.items():
        columns = getattr(tables, part)
        missing = [name for name in names if name not in columns]
        if missing:
            path = getattr(tables.files, part)
            raise SceneError(f"{path}: convoy extraction needs columns {missing}, which the file lacks")


def extract_convoy_scenes(tables: HighDTables, recording_id: int | None = None) -> list[ConvoyScene]:
    """The convoy scenes of one highD recording, in the order the published extraction finds them.

    SceneError naming the file and column if the recording lacks a column the extraction needs.
    """
    _check_columns(tables)
    scene_id = int(tables.recording_meta["id"]) if recording_id is None else int(recording_id)
    frame_rate = float(tables.recording_meta["frameRate"])
    meta = tables.tracks_meta
    ids = meta["id"]
    long_enough = meta["numFrames"] / frame_rate >= MIN_WINDOW_S
    valid = (meta["numLaneChanges"] == 0) & long_enough
    max_speed = np.abs(meta["maxXVelocity"])
    with np.errstate(divide="ignore", invalid="ignore"):
        change = np.abs(meta["maxXVelocity"] - meta["minXVelocity"]) / max_speed
    convoy = valid & (max_speed > 0) & (change >= MIN_SPEED_CHANGE_RATIO)
    row_of = {int(i): k for k, i in enumerate(ids)}
    tracks = _TrackRows(tables.tracks)
    used: set[int] = set()
    scenes = []
    for k in np.flatnonzero(convoy):
        head = int(ids[k])
        if 0.0 <= meta["minDHW"][k] < MIN_LEADER_CLEARANCE_M:
            continue
        follower = tracks.single_follower(head)
        if follower is None:
            continue
        tail, lane = follower
        f = row_of.get(tail)
        if f is None or not convoy[f] or not 0.0 <= meta["minDHW"][f] < MAX_FOLLOWER_DHW_M:
            continue
        start = max(meta["initialFrame"][k], meta["initialFrame"][f])
        end = min(meta["finalFrame"][k], meta["finalFrame"][f])
        if (end - start) / frame_rate < MIN_WINDOW_S:
            continue
        lanes = [lane]
        independents = []
        for j in np.flatnonzero(valid):
            other = int(ids[j])
            if other in used:
                continue
            new_start = max(start, meta["initialFrame"][j])
            new_end = min(end, meta["finalFrame"][j])
            if (new_end - new_start) / frame_rate < MIN_WINDOW_S:
                continue
            other_lane = tracks.first_lane(other)
            if other_lane in lanes:
                continue
            start, end = new_start, new_end
            lanes.append(other_lane)
            independents.append(other)
        if not independents:
            continue
        used.update(independents)
        used.update((head, tail))
        scenes.append(ConvoyScene(scene_id, head, tail, tuple(independents), int(start), int(end), lane))
    return scenes


class _TrackRows:
    """Per-track row ranges of a validated highD tracks table (rows grouped by id, frames ascending)."""

    def __init__(self, tracks: dict[str, np.ndarray]):
        self._tracks = tracks
        ids = tracks["id"]
        starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
        ends = np.r_[starts[1:], len(ids)]
        self._range = {int(ids[s]): (int(s), int(e)) for s, e in zip(starts, ends)}

    def rows(self, track_id: int) -> slice:
        return slice(*self._range[track_id])

    def first_lane(self, track_id: int) -> int:
        return int(self._tracks["laneId"][self._range[track_id][0]])

    def single_follower(self, track_id: int) -> tuple[int, int] | None:
        """(follower id, lane at its first appearance) if the track has exactly one positive followingId."""
        rows = self.rows(track_id)
        following = self._tracks["followingId"][rows]
        present = np.flatnonzero(following > 0)
        if len(present) == 0:
            return None
        first = present[0]
        follower = int(following[first])
        if np.any(following[present] != follower):
            return None
        return follower, int(self._tracks["laneId"][rows][first])


def write_scene(scene: ConvoyScene, tables: HighDTables, out_dir: str | os.PathLike,
                trimmed_dir: str | os.PathLike | None = None, series: Iterable[str] = ()) -> list[Path]:
    """Write the scene's meta JSON and trimmed recording (and optionally the baseline time series).

    ``trimmed_dir`` defaults to ``out_dir``. ``series`` picks the baseline CSV's variables from ``a`` (x
    acceleration, m/s²), ``v`` (x velocity, m/s) and ``p`` (distance travelled, m); empty writes no series.
    """
    out = Path(out_dir)
    trimmed = RecordingFiles.from_stem(Path(trimmed_dir or out), scene.stem, "-")
    meta_path = out / f"{scene.stem}.json"
    with atomic_paths(*trimmed.paths()) as (recording_meta, tracks_meta, track_rows):
        _copy_rows(tables.files.recording_meta, recording_meta, None)
        meta = tables.tracks_meta
        alive = (meta["initialFrame"] < scene.last_frame) & (meta["finalFrame"] > scene.first_frame)
        _copy_rows(tables.files.tracks_meta, tracks_meta, alive)
        kept = set(meta["id"][alive].tolist())
        _copy_rows(tables.files.tracks, track_rows, np.isin(tables.tracks["id"], list(kept)))
    written = [meta_path, *trimmed.paths()]
    write_text_atomic(meta_path, json.dumps(scene.meta()))
    series = list(series)
    if series:
        series_path = out / f"{scene.stem}.csv"
        write_text_atomic(series_path, scene_series_csv(scene, tables, series))
        written.append(series_path)
    return written


def _copy_rows(source: Path, target: Path, keep: np.ndarray | None) -> None:
    """Copy the header and the data lines of ``source`` (plain or ``.gz``) where ``keep`` (one bool per data row)
    is True, or all of them when ``keep`` is None. The target is plain CSV."""
    with open_text(source) as handle:
        header = handle.readline()
        lines = handle.readlines()
    if keep is None:
        keep = np.ones(len(lines), dtype=bool)
    if len(lines) != len(keep):
        raise SceneError(f"{source}: {len(lines)} data lines but {len(keep)} parsed rows; is a row split over lines?")
    with open(target, "w", encoding="utf-8", newline="") as handle:
        handle.write(header)
        handle.writelines(line for line, k in zip(lines, keep) if k)


def scene_series_csv(scene: ConvoyScene, tables: HighDTables, variables: list[str]) -> str:
    """The baseline CSV: ``time_index`` then per agent (``c0`` head, ``c1`` tail, ``i0``...) and variable.

    Values are the raw signed highD columns inside the window; ``p`` is each agent's own cumulative path length
    from the window start (the published script shares one accumulator among independents; we do not).
    """
    unknown = [v for v in variables if v not in (*SERIES_COLUMNS, "p")]
    if unknown:
        raise SceneError(f"unknown series variables {unknown}; expected a subset of ['a', 'v', 'p']")
    rows = _TrackRows(tables.tracks)
    names = ["c0", "c1"] + [f"i{k}" for k in range(len(scene.independent_ids))]
    columns: dict[str, np.ndarray] = {}
    for name, track_id in zip(names, scene.agent_ids):
        part = rows.rows(track_id)
        frames = tables.tracks["frame"][part]
        inside = (frames >= scene.first_frame) & (frames <= scene.last_frame)
        for variable in variables:
            if variable == "p":
                xy = np.column_stack([tables.tracks["x"][part][inside], tables.tracks["y"][part][inside]])
                steps = np.hypot(*np.diff(xy, axis=0).T)
                columns[f"{name}.p"] = np.concatenate([[0.0], np.cumsum(steps)])
            else:
                columns[f"{name}.{variable}"] = tables.tracks[SERIES_COLUMNS[variable]][part][inside]
    count = scene.last_frame - scene.first_frame + 1
    header = ",".join(["time_index", *columns])
    lines = [header] + [",".join([str(t), *(repr(float(c[t])) for c in columns.values())]) for t in range(count)]
    return "\n".join(lines) + "\n"


def extract_directory(data_dir: str | os.PathLike, out_dir: str | os.PathLike,
                      trimmed_dir: str | os.PathLike | None = None, series: Iterable[str] = ()) -> list[ConvoyScene]:
    """Extract and write the scenes of every highD recording in ``data_dir`` (``NN_`` or ``N_`` prefixes)."""
    scenes = []
    series = list(series)
    ids = recording_ids(data_dir)
    if not ids:
        raise SceneError(f"{data_dir}: no highD recordings (files like 01_recordingMeta.csv or 1_recordingMeta.csv)")
    for recording_id in ids:
        tables = read_highd_tables(find_recording(data_dir, recording_id))
        for scene in extract_convoy_scenes(tables, recording_id):
            write_scene(scene, tables, out_dir, trimmed_dir, series)
            scenes.append(scene)
    return scenes


@dataclass(frozen=True)
class SceneMeta:
    """A scene meta JSON: the scene's recording id, convoy head and tail and independents."""

    path: Path
    scene_id: int
    head_id: int
    tail_id: int
    independent_ids: tuple[int, ...]

    @property
    def stem(self) -> str:
        return f"scene-{self.scene_id}-{self.tail_id}_follows_{self.head_id}-{len(self.independent_ids)}_independent"

    @property
    def agent_ids(self) -> tuple[int, ...]:
        return (self.head_id, self.tail_id, *self.independent_ids)


def read_json_object(path: str | os.PathLike, what: str) -> dict:
    """The JSON object in ``path`` (a ``what`` file, e.g. "scene meta"); SceneError naming the file when it is
    missing, unreadable, not JSON (an integer beyond Python's 4300-digit limit included), nested too deeply for
    the parser, or not an object."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneError(f"{path}: {what} file not found") from None
    except ValueError as error:  # JSONDecodeError, UnicodeDecodeError, too many digits
        raise SceneError(f"{path}: not valid JSON: {error}") from None
    except RecursionError:
        raise SceneError(f"{path}: JSON nested too deeply to read; expected a flat {what} object") from None
    except OSError as error:
        raise SceneError(f"{path}: cannot read: {error}") from None
    if not isinstance(data, dict):
        raise SceneError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def read_scene_meta(path: str | os.PathLike) -> SceneMeta:
    """Read and validate a scene meta JSON; SceneError naming the file and key for anything malformed, or a track
    named twice."""
    path = Path(path)
    data = read_json_object(path, "scene meta")

    def integer(key: str, value: object) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{path}: key '{key}' must be an integer track/scene id, got {value!r}")
        return value

    for key in ("scene_id", "convoy_head_id", "convoy_tail_id", "independent_ids"):
        if key not in data:
            raise SceneError(f"{path}: missing key '{key}'")
    independents = data["independent_ids"]
    if not isinstance(independents, list):
        raise SceneError(f"{path}: key 'independent_ids' must be a list of track ids, got {independents!r}")
    meta = SceneMeta(path, integer("scene_id", data["scene_id"]), integer("convoy_head_id", data["convoy_head_id"]),
                     integer("convoy_tail_id", data["convoy_tail_id"]),
                     tuple(integer("independent_ids", i) for i in independents))
    twice = sorted({i for i in meta.agent_ids if meta.agent_ids.count(i) > 1})
    if twice:
        raise SceneError(f"{path}: names tracks {twice} more than once (head, tail and independent_ids must be "
                         f"distinct)")
    return meta


def load_scene(meta_path: str | os.PathLike,
               trimmed_dir: str | os.PathLike | None = None) -> tuple[SceneMeta, Recording]:
    """A scene's meta and its trimmed recording (``<stem>-*.csv`` in ``trimmed_dir``, default beside the JSON).

    SceneError if the recording lacks a track the meta names.
    """
    meta = read_scene_meta(meta_path)
    recording = read_highd(trimmed_dir or meta.path.parent, meta.stem)
    missing = [i for i in meta.agent_ids if i not in recording.tracks]
    if missing:
        raise SceneError(f"{meta.path}: names tracks {missing} that the trimmed recording "
                         f"{recording.source or meta.stem} does not have")
    return meta, recording
