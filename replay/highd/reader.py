"""Reading highD recordings (docs/datasets.md, highD): ``read_highd_tables`` validates the three CSV files column by
column; ``read_highd`` converts them to the dataset-independent ``Recording`` (y-up, right-handed, box centres).

Frames. highD's image frame has x along the road and y pointing *down*; (x, y) is the top-left corner of the
axis-aligned box, ``width`` its x extent (the vehicle length) and ``height`` its y extent (the vehicle width).
SimCARS' frame is y-up, so a box centre is ``(x + width/2, -(y + height/2))`` and every y component of a
velocity or acceleration changes sign.

Optional columns (see ``columns``) that a file lacks are absent from ``HighDTables``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..checks import MAX_SIZE_M, check_bounds, expect
from ..errors import MapFormatError, RecordingFormatError
from ..files import RecordingFiles, find_recording
from ..highd_map import HIGHD_X_RANGE, highd_road_map, lane_band_ids
from ..recording import Recording, RecordingMeta, Track
from ..tables import Column, MetaValue, read_table, run_starts, split_list
from .columns import ALONGSIDE_ALIAS, RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS

__all__ = ["HighDTables", "read_highd", "read_highd_tables"]

#: Below this speed (m/s) the velocity direction is noise: the heading is taken from ``drivingDirection``.
LOW_SPEED = 0.5
#: Margin (m) added around the track centres when sizing the map's x extent on reading.
MAP_MARGIN = 20.0

_TRACKS_READ_COLUMNS = [*TRACKS_COLUMNS, Column(ALONGSIDE_ALIAS[0], "int", True)]


@dataclass(frozen=True, eq=False)
class HighDTables:
    """The validated columns of one highD recording, exactly as the files hold them (image frame, file order).

    Attributes:
        files: the three CSV files read.
        recording_meta: column → value of the single recordingMeta row (Python int / float / str).
        tracks_meta: column → (K,) read-only array, one entry per track in file order.
        tracks: column → (N,) read-only array, one entry per track and frame in file order (grouped by id,
            frames contiguous and ascending). A misspelt ``rightAlsongsideId`` column is stored as
            ``rightAlongsideId``.
    """

    files: RecordingFiles
    recording_meta: dict[str, MetaValue]
    tracks_meta: dict[str, np.ndarray]
    tracks: dict[str, np.ndarray]



def read_highd_tables(files: RecordingFiles) -> HighDTables:
    """Read and validate the three CSV files of a highD recording; RecordingFormatError on the first problem.

    Checks, beyond the per-column dtype / NaN / inf checks of ``read_table``: exactly one recordingMeta row with
    a positive frame rate and two parseable, ascending lane-marking lists (upper above lower); unique track ids
    >= 1, positive box sizes, a non-empty class and ``drivingDirection`` in {1, 2} in tracksMeta; positive box
    sizes in every tracks row too; physically possible values (``tables``: box sizes up to 30 m, |x|, |y| up to
    1e6 m, every speed column up to 150 m/s) and ``laneId`` 0 (none) or a band of the recording's markings; tracks
    rows grouped by id with contiguous ascending frames; the same ids in both track files; and
    ``initialFrame`` / ``finalFrame`` / ``numFrames`` equal to what the tracks rows show.
    """
    recording_meta = _read_recording_meta(files.recording_meta)
    tracks_meta = _read_tracks_meta(files.tracks_meta)
    tracks = _read_tracks(files.tracks)
    upper, lower = _markings(files.recording_meta, recording_meta)
    if "laneId" in tracks:
        bands = len(upper) + len(lower) + 1
        lane = tracks["laneId"]
        expect(files.tracks, "laneId", ~((lane >= 0) & (lane <= bands)), lane,
               f"0 (none) or a lane band 1..{bands} of the markings in {files.recording_meta.name}")
    _check_same_tracks(files, tracks_meta, tracks)
    return HighDTables(files, recording_meta, _read_only(tracks_meta), _read_only(tracks))


def _read_only(columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    for array in columns.values():
        array.setflags(write=False)
    return columns


def _read_recording_meta(path: Path) -> dict[str, MetaValue]:
    table = read_table(path, list(RECORDING_META_COLUMNS))
    rows = len(table["id"])
    if rows != 1:
        raise RecordingFormatError(path, f"has {rows} data rows; expected exactly one")
    meta = {name: values[0].item() if isinstance(values[0], np.generic) else values[0]
            for name, values in table.items()}
    if not meta["frameRate"] > 0:
        raise RecordingFormatError(path, f"frame rate {meta['frameRate']} is not a positive number of Hz",
                                   column="frameRate", row=1)
    _markings(path, meta)
    return meta


def _markings(path: Path, meta: dict[str, MetaValue]) -> tuple[list[float], list[float]]:
    """(upper, lower) lane markings (image y, m) of a recordingMeta row; MapFormatError if unusable."""
    upper, lower = (split_list(path, name, np.array([meta[name]], dtype=object))[0]
                    for name in ("upperLaneMarkings", "lowerLaneMarkings"))
    for name, values in (("upperLaneMarkings", upper), ("lowerLaneMarkings", lower)):
        if len(values) < 2 or np.any(np.diff(values) <= 0):
            raise MapFormatError(path, f"markings {meta[name]!r} are not at least two ascending image-y values (m)",
                                 column=name, row=1)
    if lower[0] < upper[-1]:
        raise MapFormatError(path, f"first lower marking {lower[0]} lies above the last upper marking {upper[-1]}; "
                                   "expected the lower carriageway below the upper (larger image y)",
                             column="lowerLaneMarkings", row=1)
    return upper, lower



def _read_tracks_meta(path: Path) -> dict[str, np.ndarray]:
    meta = read_table(path, list(TRACKS_META_COLUMNS))
    ids = meta["id"]
    if len(ids) == 0:
        raise RecordingFormatError(path, "has no data rows; expected one row per track")
    expect(path, "id", ids < 1, ids, "a track id >= 1 (0 means 'none' in neighbour columns)")
    order = np.argsort(ids, kind="stable")
    repeated = np.zeros(len(ids), dtype=bool)
    repeated[order[1:]] = ids[order[1:]] == ids[order[:-1]]
    expect(path, "id", repeated, ids, "each track id once")
    _check_physical(path, meta)
    expect(path, "class", np.array([not str(c).strip() for c in meta["class"]], dtype=bool), meta["class"],
           "a class name such as 'Car' or 'Truck'")
    direction = meta["drivingDirection"]
    expect(path, "drivingDirection", ~np.isin(direction, (1, 2)), direction,
           "1 (upper lanes, towards -x) or 2 (lower lanes, towards +x)")
    return meta


def _read_tracks(path: Path) -> dict[str, np.ndarray]:
    tracks = read_table(path, _TRACKS_READ_COLUMNS)
    misspelt, correct = ALONGSIDE_ALIAS
    if misspelt in tracks:
        alias = tracks.pop(misspelt)
        tracks.setdefault(correct, alias)
    if len(tracks["id"]) == 0:
        raise RecordingFormatError(path, "has no data rows; expected one row per track and frame")
    _check_physical(path, tracks)
    _check_grouping(path, tracks["id"], tracks["frame"])
    return tracks


#: Columns of the physical checks: box sizes (m), positions (m) and speeds (m/s) of tracksMeta and tracks.
_SIZE_COLUMNS = ("width", "height")
_POSITION_COLUMNS = ("x", "y")
_SPEED_COLUMNS = ("xVelocity", "yVelocity", "precedingXVelocity", "minXVelocity", "maxXVelocity", "meanXVelocity")


def _check_physical(path: Path, table: dict[str, np.ndarray]) -> None:
    """RecordingFormatError at the first physically impossible value of ``table``'s size, position and speed
    columns: box sizes in (0, MAX_SIZE_M], |position| <= MAX_COORDINATE_M, |speed| <= MAX_SPEED_MS."""
    for name in _SIZE_COLUMNS:
        if name in table:
            values = table[name]
            expect(path, name, ~((values > 0) & (values <= MAX_SIZE_M)), values,
                   f"a positive box size (m) of at most {MAX_SIZE_M:g} m")
    check_bounds(path, table, _POSITION_COLUMNS, _SPEED_COLUMNS)


def _check_grouping(path: Path, ids: np.ndarray, frames: np.ndarray) -> None:
    """RecordingFormatError at the first row that repeats or skips a frame, or re-opens an earlier track."""
    same = ids[1:] == ids[:-1]
    step = frames[1:] - frames[:-1]
    bad_step = np.flatnonzero(same & (step != 1)) + 1
    starts = run_starts(ids)
    order = np.argsort(ids[starts], kind="stable")
    reopened = starts[order[1:][ids[starts][order[1:]] == ids[starts][order[:-1]]]]
    candidates = np.concatenate([bad_step, reopened])
    if len(candidates) == 0:
        return
    index = int(candidates.min())
    track, frame = int(ids[index]), int(frames[index])
    if index in set(reopened.tolist()):
        earlier = starts[order[np.searchsorted(ids[starts][order], track)]]
        raise RecordingFormatError(
            path, f"rows of track {track} are not grouped: the track already has rows from row {earlier + 1}; "
                  "expected all rows of a track together", column="id", row=index + 1)
    previous = int(frames[index - 1])
    if frame == previous:
        problem = f"duplicate frame {frame} of track {track}"
    elif frame > previous:
        problem = f"gap in track {track}: frame {frame} follows frame {previous}"
    else:
        problem = f"track {track}: frame {frame} follows frame {previous} (descending)"
    raise RecordingFormatError(path, f"{problem}; expected frame {previous + 1} (contiguous, ascending)",
                               column="frame", row=index + 1)


def _check_same_tracks(files: RecordingFiles, meta: dict[str, np.ndarray], tracks: dict[str, np.ndarray]) -> None:
    """The two files list the same tracks, with the lifetimes tracksMeta states."""
    ids, frames = tracks["id"], tracks["frame"]
    starts = run_starts(ids)
    group_ids = ids[starts]
    unknown = ~np.isin(group_ids, meta["id"])
    if unknown.any():
        row = int(starts[np.flatnonzero(unknown)[0]]) + 1
        raise RecordingFormatError(files.tracks, f"track {int(ids[row - 1])} is not in {files.tracks_meta.name}",
                                   column="id", row=row)
    expect(files.tracks_meta, "id", ~np.isin(meta["id"], group_ids), meta["id"],
           f"a track with rows in {files.tracks.name}")
    ends = np.concatenate([starts[1:], [len(ids)]])
    order = np.argsort(group_ids)
    group = order[np.searchsorted(group_ids, meta["id"], sorter=order)]
    observed = {"initialFrame": frames[starts][group], "finalFrame": frames[ends - 1][group],
                "numFrames": (ends - starts)[group]}
    for name, expected in observed.items():
        bad = meta[name] != expected
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise RecordingFormatError(
                files.tracks_meta, f"value {int(meta[name][k])} for track {int(meta['id'][k])}; its rows in "
                                   f"{files.tracks.name} give {int(expected[k])}", column=name, row=k + 1)


def read_highd(directory: str | os.PathLike, recording: int | str) -> Recording:
    """The highD recording ``recording`` of ``directory`` as a Recording (see ``find_recording`` for names).

    Conversion to SimCARS' y-up frame (all per frame):
        position = (x + width/2, -(y + height/2))                 (m, box centre)
        velocity = (xVelocity, -yVelocity)                        (m/s)
        acceleration = (xAcceleration, -yAcceleration)            (m/s²)
        heading = atan2(-yVelocity, xVelocity)                    (rad)
    Where the speed is below LOW_SPEED (0.5 m/s) the velocity direction is noise, so the heading is that of the
    driving direction instead (0 for direction 2, π for direction 1). Each track's heading is then unwrapped
    and shifted by a multiple of 2π so its first value lies in [-π/2, 3π/2): a vehicle driving towards -x has a
    heading near π, never near -π, whatever the sign of its tiny yVelocity.

    Track ``length`` is tracksMeta ``width`` and ``width`` is ``height`` (m); the class is lower-cased;
    ``lane_ids`` is ``laneId``, except where a file lacks the column or holds 0 (trimmed hand-made scenes): there
    the lane is the highD band containing the box centre. speedLimit -1 (any negative) becomes NaN. The map
    spans x from min(-140, min centre x - 20) to max(560, max centre x + 20) m.
    """
    return _to_recording(read_highd_tables(find_recording(directory, recording)))


def _to_recording(tables: HighDTables) -> Recording:
    rows, meta, info = tables.tracks, tables.tracks_meta, tables.recording_meta
    centre = np.column_stack([rows["x"] + rows["width"] / 2, -(rows["y"] + rows["height"] / 2)])
    speed_limit = float(info.get("speedLimit", -1.0))
    speed_limit = math.nan if speed_limit < 0 else speed_limit
    upper, lower = _markings(tables.files.recording_meta, info)
    x_range = (min(HIGHD_X_RANGE[0], centre[:, 0].min() - MAP_MARGIN),
               max(HIGHD_X_RANGE[1], centre[:, 0].max() + MAP_MARGIN))
    road_map = highd_road_map(upper, lower, x_range, speed_limit)

    starts = run_starts(rows["id"])
    ends = np.concatenate([starts[1:], [len(rows["id"])]])
    meta_row = {int(i): k for k, i in enumerate(meta["id"])}
    meta_index = np.array([meta_row[int(i)] for i in rows["id"][starts]], dtype=np.int64)
    direction = np.repeat(meta["drivingDirection"][meta_index], ends - starts)
    heading = _raw_heading(rows["xVelocity"], rows["yVelocity"], direction)
    velocity = np.column_stack([rows["xVelocity"], -rows["yVelocity"]])
    acceleration = np.column_stack([rows["xAcceleration"], -rows["yAcceleration"]])
    lanes = rows["laneId"] if "laneId" in rows else np.zeros(len(heading), dtype=np.int64)
    lanes = np.where(lanes == 0, lane_band_ids(road_map, -centre[:, 1]), lanes)

    tracks = []
    for k, start, end in zip(meta_index, starts, ends):
        part = slice(start, end)
        tracks.append(Track(
            id=int(meta["id"][k]), frames=rows["frame"][part], position=centre[part],
            heading=_unwrapped_heading(heading[part]), velocity=velocity[part], acceleration=acceleration[part],
            length=float(meta["width"][k]), width=float(meta["height"][k]),
            vehicle_class=str(meta["class"][k]).strip().lower(),
            driving_direction=int(meta["drivingDirection"][k]), lane_ids=lanes[part],
        ))
    recording_meta = RecordingMeta(
        dataset="highd", recording_id=int(info["id"]), location_id=int(info.get("locationId", 0)),
        frame_rate=float(info["frameRate"]), speed_limit=speed_limit, first_frame=1,
        attributes={k: v for k, v in info.items() if k not in ("id", "frameRate", "locationId", "speedLimit")},
    )
    stem = tables.files.tracks.name.removesuffix(".gz")[: -len("tracks.csv") - 1]
    return Recording(recording_meta, tracks, road_map, source=str(tables.files.tracks.parent / stem))


def _raw_heading(x_velocity: np.ndarray, y_velocity: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(N,) y-up heading (rad) from image-frame velocities (m/s); the driving direction's below LOW_SPEED."""
    heading = np.arctan2(-y_velocity, x_velocity) + 0.0  # + 0.0: no -0.0 heading
    slow = np.hypot(x_velocity, y_velocity) < LOW_SPEED
    return np.where(slow, np.where(direction == 2, 0.0, math.pi), heading)


def _unwrapped_heading(heading: np.ndarray) -> np.ndarray:
    """Unwrapped heading (rad) shifted by a multiple of 2π so that its first value is in [-π/2, 3π/2)."""
    unwrapped = np.unwrap(heading)
    turns = math.floor((unwrapped[0] + math.pi / 2) / (2 * math.pi))
    return unwrapped - 2 * math.pi * turns
