"""Reading and writing highD recordings (spec/datasets.md §3).

Reading: ``read_highd_tables`` validates the three CSV files column by column; ``read_highd`` converts them to
the dataset-independent ``Recording`` (y-up, right-handed, box centres). Writing: ``write_highd`` writes a highD
``Recording`` back in the exact file layout, recomputing every derived column from the written values.

Frames. highD's image frame has x along the road and y pointing *down*; (x, y) is the top-left corner of the
axis-aligned box, ``width`` its x extent (the vehicle length) and ``height`` its y extent (the vehicle width).
SimCARS' frame is y-up, so a box centre is ``(x + width/2, -(y + height/2))`` and every y component of a
velocity or acceleration changes sign.

Columns. Only the columns SimCARS needs to build a Recording are required; every other column of §3.2–3.4 is
optional (trimmed scenes and hand-made files often omit them) and, when present, validated like the required
ones. Optional columns a file lacks are absent from ``HighDTables``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from .atomic import atomic_paths
from .errors import ConfigError, MapFormatError, RecordingFormatError
from .files import RecordingFiles, find_recording
from .images import placeholder_png
from .highd_map import HIGHD_X_RANGE, highd_markings, highd_road_map, lane_band_ids
from .recording import Recording, RecordingMeta, Track
from .roadmap import RoadMap
from .tables import Column, read_table, split_list

__all__ = ["HighDTables", "read_highd_tables", "read_highd", "write_highd"]

#: Below this speed (m/s) the velocity direction is noise: the heading is taken from ``drivingDirection``.
LOW_SPEED = 0.5
#: Margin (m) added around the track centres when sizing the map's x extent on reading.
MAP_MARGIN = 20.0
#: Decimals of every float the writer outputs (positions, sizes, velocities, accelerations, distances, headways).
DECIMALS = 2
#: recordingMeta strings the writer uses when a Recording's attributes lack them.
DEFAULT_ATTRIBUTES = {"month": "9.2017", "weekDay": "Tue", "startTime": "08:00"}
#: The misspelling of ``rightAlongsideId`` in the official format description, accepted as an alias.
ALONGSIDE_ALIAS = ("rightAlsongsideId", "rightAlongsideId")

RECORDING_META_COLUMNS = (
    Column("id", "int"), Column("frameRate", "float"), Column("locationId", "int", True),
    Column("speedLimit", "float", True), Column("month", "str", True), Column("weekDay", "str", True),
    Column("startTime", "str", True), Column("duration", "float", True),
    Column("totalDrivenDistance", "float", True), Column("totalDrivenTime", "float", True),
    Column("numVehicles", "int", True), Column("numCars", "int", True), Column("numTrucks", "int", True),
    Column("upperLaneMarkings", "str"), Column("lowerLaneMarkings", "str"),
)
TRACKS_META_COLUMNS = (
    Column("id", "int"), Column("width", "float"), Column("height", "float"), Column("initialFrame", "int"),
    Column("finalFrame", "int"), Column("numFrames", "int"), Column("class", "str"),
    Column("drivingDirection", "int"), Column("traveledDistance", "float", True),
    Column("minXVelocity", "float", True), Column("maxXVelocity", "float", True),
    Column("meanXVelocity", "float", True), Column("minDHW", "float", True), Column("minTHW", "float", True),
    Column("minTTC", "float", True), Column("numLaneChanges", "int", True),
)
_NEIGHBOUR_COLUMNS = ("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
                      "rightPrecedingId", "rightAlongsideId", "rightFollowingId")
TRACKS_COLUMNS = (
    Column("frame", "int"), Column("id", "int"),
    *(Column(name, "float") for name in ("x", "y", "width", "height", "xVelocity", "yVelocity",
                                         "xAcceleration", "yAcceleration")),
    *(Column(name, "float", True) for name in ("frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
                                               "precedingXVelocity")),
    *(Column(name, "int", True) for name in _NEIGHBOUR_COLUMNS),
    Column("laneId", "int", True),
)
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
    recording_meta: dict[str, object]
    tracks_meta: dict[str, np.ndarray]
    tracks: dict[str, np.ndarray]


# --------------------------------------------------------------------------------------------------- reading


def read_highd_tables(files: RecordingFiles) -> HighDTables:
    """Read and validate the three CSV files of a highD recording; RecordingFormatError on the first problem.

    Checks, beyond the per-column dtype / NaN / inf checks of ``read_table``: exactly one recordingMeta row with
    a positive frame rate and two parseable, ascending lane-marking lists (upper above lower); unique track ids
    >= 1, positive box sizes, a non-empty class and ``drivingDirection`` in {1, 2} in tracksMeta; tracks rows
    grouped by id with contiguous ascending frames; the same ids in both track files; and
    ``initialFrame`` / ``finalFrame`` / ``numFrames`` equal to what the tracks rows show.
    """
    recording_meta = _read_recording_meta(files.recording_meta)
    tracks_meta = _read_tracks_meta(files.tracks_meta)
    tracks = _read_tracks(files.tracks)
    _check_same_tracks(files, tracks_meta, tracks)
    return HighDTables(files, recording_meta, _read_only(tracks_meta), _read_only(tracks))


def _read_only(columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    for array in columns.values():
        array.setflags(write=False)
    return columns


def _read_recording_meta(path: Path) -> dict[str, object]:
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


def _markings(path: Path, meta: dict[str, object]) -> tuple[list[float], list[float]]:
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


def _fail_at(path: Path, column: str, bad: np.ndarray, values: np.ndarray, expected: str) -> None:
    """RecordingFormatError at the first True of ``bad`` (one bool per data row), if any."""
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        found = values[index : index + 1].tolist()[0]  # a Python scalar: no "np.int64(...)" in the message
        raise RecordingFormatError(path, f"value {found!r}; expected {expected}", column=column, row=index + 1)


def _read_tracks_meta(path: Path) -> dict[str, np.ndarray]:
    meta = read_table(path, list(TRACKS_META_COLUMNS))
    ids = meta["id"]
    if len(ids) == 0:
        raise RecordingFormatError(path, "has no data rows; expected one row per track")
    _fail_at(path, "id", ids < 1, ids, "a track id >= 1 (0 means 'none' in neighbour columns)")
    order = np.argsort(ids, kind="stable")
    repeated = np.zeros(len(ids), dtype=bool)
    repeated[order[1:]] = ids[order[1:]] == ids[order[:-1]]
    _fail_at(path, "id", repeated, ids, "each track id once")
    for name in ("width", "height"):
        _fail_at(path, name, ~(meta[name] > 0), meta[name], "a positive box size (m)")
    _fail_at(path, "class", np.array([not str(c).strip() for c in meta["class"]], dtype=bool), meta["class"],
             "a class name such as 'Car' or 'Truck'")
    direction = meta["drivingDirection"]
    _fail_at(path, "drivingDirection", ~np.isin(direction, (1, 2)), direction,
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
    _check_grouping(path, tracks["id"], tracks["frame"])
    return tracks


def _group_starts(ids: np.ndarray) -> np.ndarray:
    """(G,) first row index of each run of equal ids."""
    return np.flatnonzero(np.concatenate([[True], ids[1:] != ids[:-1]]))


def _check_grouping(path: Path, ids: np.ndarray, frames: np.ndarray) -> None:
    """RecordingFormatError at the first row that repeats or skips a frame, or re-opens an earlier track."""
    same = ids[1:] == ids[:-1]
    step = frames[1:] - frames[:-1]
    bad_step = np.flatnonzero(same & (step != 1)) + 1
    starts = _group_starts(ids)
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
    starts = _group_starts(ids)
    group_ids = ids[starts]
    unknown = ~np.isin(group_ids, meta["id"])
    if unknown.any():
        row = int(starts[np.flatnonzero(unknown)[0]]) + 1
        raise RecordingFormatError(files.tracks, f"track {int(ids[row - 1])} is not in {files.tracks_meta.name}",
                                   column="id", row=row)
    _fail_at(files.tracks_meta, "id", ~np.isin(meta["id"], group_ids), meta["id"],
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

    starts = _group_starts(rows["id"])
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


# --------------------------------------------------------------------------------------------------- writing


def write_highd(recording: Recording, directory: str | os.PathLike, stem: str | None = None) -> RecordingFiles:
    """Write a highD Recording as ``{stem}_recordingMeta.csv``, ``_tracksMeta.csv``, ``_tracks.csv``.

    ``stem`` defaults to the two-digit recording id; a stem that is not all digits (a scene stem) is joined
    with ``-`` as the convoy extraction names trimmed scenes, a numeric one with ``_``. The three CSVs are
    replaced together or not at all (atomic). A placeholder ``{stem}_highway.png`` (1×1 grey) is written only
    if no image of that name exists, so a real background image is never overwritten.

    Written as given (rounded to DECIMALS = 2 decimals): frames, box size, centre (as the top-left corner),
    velocity and acceleration (y components negated into the image frame). Recomputed from the rounded values
    (spec §3.8): ``laneId`` (the map band of the centre; ``Track.lane_ids`` is ignored), same-lane and
    side-lane neighbours per frame, dhw / thw / ttc, precedingXVelocity, sight distances to the map's x ends,
    every tracksMeta statistic and the recordingMeta totals.

    ConfigError (nothing written) if the recording is not highD, its map is not a highD map, or a track has an
    id < 1, a driving direction other than 1 / 2, a non-positive size, or an x velocity against its direction.
    """
    upper, lower = _map_markings(recording)
    _check_tracks(recording)
    stem = f"{recording.meta.recording_id:02d}" if stem is None else stem
    separator = "_" if stem.isdigit() else "-"
    files = RecordingFiles.from_stem(directory, stem, separator)
    rows = _track_rows(recording)
    rows.update(_derived_columns(rows, recording.road_map))
    tracks_meta = _tracks_meta_table(rows)
    tables = (_recording_meta_table(recording, rows, tracks_meta, upper, lower), tracks_meta,
              _columns_table(rows, [c.name for c in TRACKS_COLUMNS]))
    image = files.tracks.with_name(f"{stem}{separator}highway.png")
    targets = [*files.paths(), *([] if image.exists() else [image])]
    with atomic_paths(*targets) as temps:
        for table, temp in zip(tables, temps):
            _write_csv(table, temp)
        if len(temps) > len(tables):
            temps[-1].write_bytes(placeholder_png())
    return files


def _map_markings(recording: Recording) -> tuple[list[float], list[float]]:
    """(upper, lower) image-y markings (m) of the recording's map; ConfigError unless it is a highD recording."""
    if recording.meta.dataset != "highd":
        raise ConfigError(f"write_highd needs a highD recording, got dataset {recording.meta.dataset!r}")
    road_map = recording.road_map
    upper, lower = highd_markings(road_map)
    expected = set(range(2, len(upper) + 1)) | set(range(len(upper) + 2, len(upper) + len(lower) + 1))
    straight = all(np.ptp(lane.left_boundary[:, 1]) == 0 and np.ptp(lane.right_boundary[:, 1]) == 0
                   for lane in road_map.lanes.values())
    if set(road_map.lane_ids) != expected or not straight:
        raise ConfigError(f"road map is not a highD map: lanes {sorted(road_map.lane_ids)} should be straight "
                          f"bands along x with ids {sorted(expected)} for markings {upper} / {lower}")
    return upper, lower


def _check_tracks(recording: Recording) -> None:
    if not recording.tracks:
        raise ConfigError(f"recording {recording.meta.recording_id} has no tracks to write")
    for track in recording.tracks.values():
        problem = None
        if track.id < 1:
            problem = "id must be >= 1 (0 means 'none' in highD's neighbour columns)"
        elif track.driving_direction not in (1, 2):
            problem = f"driving_direction {track.driving_direction}; highD needs 1 (towards -x) or 2 (towards +x)"
        elif not (round(track.length, DECIMALS) > 0 and round(track.width, DECIMALS) > 0):
            problem = f"size {track.length} x {track.width} m; highD boxes need a length and width >= 0.01 m"
        elif not track.vehicle_class or any(c in track.vehicle_class for c in ',"\r\n'):
            problem = f"class {track.vehicle_class!r} must be a non-empty name without commas, quotes or newlines"
        else:
            sign = 1.0 if track.driving_direction == 2 else -1.0
            against = np.flatnonzero(np.round(sign * track.velocity[:, 0], DECIMALS) < 0)
            if len(against):
                frame = int(track.frames[against[0]])
                problem = (f"x velocity {track.velocity[against[0], 0]} m/s at frame {frame} points against "
                           f"driving direction {track.driving_direction}")
        if problem:
            raise ConfigError(f"recording {recording.meta.recording_id}, track {track.id}: {problem}")


def _rounded(values: np.ndarray) -> np.ndarray:
    """Values rounded to DECIMALS, with -0.0 turned into 0.0 (so no "-0" is written)."""
    return np.round(values, DECIMALS) + 0.0


def _track_rows(recording: Recording) -> dict[str, np.ndarray]:
    """Per-row columns as written (image frame, rounded), plus per-row ``drivingDirection`` and ``class``."""
    tracks = list(recording.tracks.values())
    counts = np.array([len(t) for t in tracks])
    length = np.repeat(_rounded(np.array([t.length for t in tracks])), counts)
    width = np.repeat(_rounded(np.array([t.width for t in tracks])), counts)
    position = np.concatenate([t.position for t in tracks])
    velocity = np.concatenate([t.velocity for t in tracks])
    acceleration = np.concatenate([t.acceleration for t in tracks])
    return {
        "frame": np.concatenate([t.frames for t in tracks]),
        "id": np.repeat([t.id for t in tracks], counts),
        "x": _rounded(position[:, 0] - length / 2),
        "y": _rounded(-position[:, 1] - width / 2),
        "width": length,
        "height": width,
        "xVelocity": _rounded(velocity[:, 0]),
        "yVelocity": _rounded(-velocity[:, 1]),
        "xAcceleration": _rounded(acceleration[:, 0]),
        "yAcceleration": _rounded(-acceleration[:, 1]),
        "drivingDirection": np.repeat([t.driving_direction for t in tracks], counts),
        "class": np.repeat(np.array([t.vehicle_class.capitalize() for t in tracks], dtype=object), counts),
    }


def _derived_columns(rows: dict[str, np.ndarray], road_map: RoadMap) -> dict[str, np.ndarray]:
    """laneId, neighbour ids, headways and sight distances of every row, from the written box columns.

    Along the driving direction a box spans [rear, front] in s = x (direction 2) or s = -x (direction 1).
    dhw = rear(preceding) - front(ego) (m); thw = dhw / |xVelocity| (s); ttc = dhw / (|xVelocity| -
    |precedingXVelocity|) (s) when that closing speed is positive; each 0 without a preceding vehicle.
    """
    x, box_length = rows["x"], rows["width"]
    forward = rows["drivingDirection"] == 2
    lane = lane_band_ids(road_map, rows["y"] + rows["height"] / 2)
    rear = np.where(forward, x, -(x + box_length))
    front = np.where(forward, x + box_length, -x)
    neighbours = _neighbours(rows["frame"], rows["drivingDirection"], lane, rear, front)
    derived = {"laneId": lane}
    derived.update({name: np.where(index >= 0, rows["id"][index], 0) for name, index in neighbours.items()})

    preceding = neighbours["precedingId"]
    has = preceding >= 0
    ahead = np.where(has, preceding, 0)
    speed = np.abs(rows["xVelocity"])
    ahead_velocity = np.where(has, rows["xVelocity"][ahead], 0.0)
    dhw = np.where(has, _rounded(rear[ahead] - front), 0.0)
    closing = speed - np.abs(ahead_velocity)
    with np.errstate(divide="ignore", invalid="ignore"):
        thw = np.where(has & (speed > 0), dhw / speed, 0.0)
        ttc = np.where(has & (closing > 0), dhw / closing, 0.0)
    x_min, _, x_max, _ = road_map.bounds()
    centre = x + box_length / 2
    to_max, to_min = np.maximum(x_max - centre, 0.0), np.maximum(centre - x_min, 0.0)
    derived.update({
        "dhw": dhw, "thw": _rounded(thw), "ttc": _rounded(ttc), "precedingXVelocity": ahead_velocity,
        "frontSightDistance": _rounded(np.where(forward, to_max, to_min)),
        "backSightDistance": _rounded(np.where(forward, to_min, to_max)),
    })
    return derived


def _neighbours(frame: np.ndarray, direction: np.ndarray, lane: np.ndarray, rear: np.ndarray,
                front: np.ndarray) -> dict[str, np.ndarray]:
    """Row index (or -1) of each row's eight highD neighbours at its frame, in its carriageway.

    Args: (N,) arrays: frame, drivingDirection, laneId band, and the box's rear / front position (m) along
    the driving direction. The driver's left lane is laneId - 1 in direction 2 and laneId + 1 in direction 1.
    In a lane, "preceding" is the box with the nearest rear at or ahead of the ego front, "following" the box
    with the nearest front at or behind the ego rear, and "alongside" (side lanes only) the box overlapping the
    ego's [rear, front] that reaches furthest forward.

    Vectorised: each (frame, direction, lane) group is a run of a sorted integer code ``group * scale + rank``
    (rank = position of the rear or front among all rear and front values, so comparisons are exact), and every
    query is one searchsorted over all rows.
    """
    bands = int(lane.max()) + 2
    carriageway = ((frame - frame.min()) * 2 + (direction - 1)) * bands

    def group_of(lanes: np.ndarray) -> np.ndarray:
        return carriageway + lanes

    values = np.unique(np.concatenate([rear, front]))
    scale = len(values) + 1
    rear_rank, front_rank = np.searchsorted(values, rear), np.searchsorted(values, front)
    lanes = _LaneIndex(group_of(lane), rear_rank, front_rank, scale)
    left = np.where(direction == 2, lane - 1, lane + 1)
    right = np.where(direction == 2, lane + 1, lane - 1)
    result = {"precedingId": lanes.preceding(group_of(lane), front_rank),
              "followingId": lanes.following(group_of(lane), rear_rank)}
    for side, side_lane in (("left", left), ("right", right)):
        group = group_of(side_lane)
        result[f"{side}PrecedingId"] = lanes.preceding(group, front_rank)
        result[f"{side}AlongsideId"] = lanes.alongside(group, rear_rank, front_rank)
        result[f"{side}FollowingId"] = lanes.following(group, rear_rank)
    return result


class _LaneIndex:
    """Sorted codes of all boxes for nearest-box queries per (frame, direction, lane) group.

    ``group``: (N,) int group of each box; ``rear``, ``front``: (N,) exact integer ranks of the box ends along the
    driving direction, < ``scale``.
    """

    def __init__(self, group: np.ndarray, rear: np.ndarray, front: np.ndarray, scale: int):
        self.group, self.scale = group, scale
        rear_code, front_code = group * scale + rear, group * scale + front
        self.by_rear = np.argsort(rear_code, kind="stable")
        self.rear_sorted = rear_code[self.by_rear]
        self.by_front = np.argsort(front_code, kind="stable")
        self.front_sorted = front_code[self.by_front]
        fronts = front_code[self.by_rear]
        self.max_front = np.maximum.accumulate(fronts)  # per group: groups' codes ascend
        self.max_front_at = np.maximum.accumulate(np.where(fronts == self.max_front, np.arange(len(fronts)), 0))

    def _valid(self, positions: np.ndarray, order: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whether each sorted position exists and holds a box of ``group``, and the positions clipped in range."""
        inside = (positions >= 0) & (positions < len(order))
        safe = np.clip(positions, 0, len(order) - 1)
        return inside & (self.group[order[safe]] == group), safe

    def preceding(self, group: np.ndarray, ego_front: np.ndarray) -> np.ndarray:
        """Row of the box in ``group`` with the smallest rear >= ``ego_front``, or -1."""
        position = np.searchsorted(self.rear_sorted, group * self.scale + ego_front, side="left")
        valid, safe = self._valid(position, self.by_rear, group)
        return np.where(valid, self.by_rear[safe], -1)

    def following(self, group: np.ndarray, ego_rear: np.ndarray) -> np.ndarray:
        """Row of the box in ``group`` with the largest front <= ``ego_rear``, or -1."""
        position = np.searchsorted(self.front_sorted, group * self.scale + ego_rear, side="right") - 1
        valid, safe = self._valid(position, self.by_front, group)
        return np.where(valid, self.by_front[safe], -1)

    def alongside(self, group: np.ndarray, ego_rear: np.ndarray, ego_front: np.ndarray) -> np.ndarray:
        """Row of the box in ``group`` overlapping (rear < ego_front, front > ego_rear) with the largest front."""
        position = np.searchsorted(self.rear_sorted, group * self.scale + ego_front, side="left") - 1
        valid, safe = self._valid(position, self.by_rear, group)
        overlaps = valid & (self.max_front[safe] > group * self.scale + ego_rear)
        return np.where(overlaps, self.by_rear[self.max_front_at[safe]], -1)


def _tracks_meta_table(rows: dict[str, np.ndarray]) -> pa.Table:
    """One tracksMeta row per track: lifetime, size, class, direction and statistics over its rows.

    traveledDistance is the summed centre step length (m); min/max/meanXVelocity are |xVelocity| (m/s);
    minDHW / minTHW / minTTC the smallest positive value over the track's frames, -1 if there is none.
    """
    starts = _group_starts(rows["id"])
    ends = np.concatenate([starts[1:], [len(rows["id"])]])
    centre_x = rows["x"] + rows["width"] / 2
    centre_y = rows["y"] + rows["height"] / 2
    steps = np.hypot(np.diff(centre_x, prepend=centre_x[0]), np.diff(centre_y, prepend=centre_y[0]))
    steps[starts] = 0.0
    lane_change = np.diff(rows["laneId"], prepend=rows["laneId"][0]) != 0
    lane_change[starts] = False
    speed = np.abs(rows["xVelocity"])

    def smallest_positive(name: str) -> np.ndarray:
        values = np.where(rows[name] > 0, rows[name], np.inf)
        least = np.minimum.reduceat(values, starts)
        return np.where(np.isfinite(least), least, -1.0)

    meta = {
        "id": rows["id"][starts], "width": rows["width"][starts], "height": rows["height"][starts],
        "initialFrame": rows["frame"][starts], "finalFrame": rows["frame"][ends - 1], "numFrames": ends - starts,
        "class": rows["class"][starts], "drivingDirection": rows["drivingDirection"][starts],
        "traveledDistance": _rounded(np.add.reduceat(steps, starts)),
        "minXVelocity": np.minimum.reduceat(speed, starts), "maxXVelocity": np.maximum.reduceat(speed, starts),
        "meanXVelocity": _rounded(np.add.reduceat(speed, starts) / (ends - starts)),
        "minDHW": smallest_positive("dhw"), "minTHW": smallest_positive("thw"), "minTTC": smallest_positive("ttc"),
        "numLaneChanges": np.add.reduceat(lane_change.astype(np.int64), starts),
    }
    return _columns_table(meta, [c.name for c in TRACKS_META_COLUMNS])


def _recording_meta_table(recording: Recording, rows: dict[str, np.ndarray], tracks_meta: pa.Table,
                          upper: list[float], lower: list[float]) -> pa.Table:
    """The single recordingMeta row; duration (s) spans the frame range, totals sum over all tracks."""
    meta = recording.meta
    first, last = recording.frame_range
    classes = [t.vehicle_class.lower() for t in recording.tracks.values()]
    attributes = {name: str(meta.attributes.get(name, default)) for name, default in DEFAULT_ATTRIBUTES.items()}
    for name, text in attributes.items():
        if any(c in text for c in ',"\r\n'):
            raise ConfigError(f"recording {meta.recording_id}: attribute {name} {text!r} must not contain commas, "
                              "quotes or newlines")
    values = {
        "id": meta.recording_id, "frameRate": meta.frame_rate, "locationId": meta.location_id,
        "speedLimit": -1.0 if math.isnan(meta.speed_limit) else round(meta.speed_limit, DECIMALS),
        **attributes,
        "duration": round((last - first + 1) / meta.frame_rate, DECIMALS),
        "totalDrivenDistance": round(float(tracks_meta.column("traveledDistance").to_numpy().sum()), DECIMALS),
        "totalDrivenTime": round(len(rows["frame"]) / meta.frame_rate, DECIMALS),
        "numVehicles": len(classes), "numCars": classes.count("car"), "numTrucks": classes.count("truck"),
        "upperLaneMarkings": _marking_text(upper), "lowerLaneMarkings": _marking_text(lower),
    }
    return _columns_table({k: [v] for k, v in values.items()}, [c.name for c in RECORDING_META_COLUMNS])


def _marking_text(markings: list[float]) -> str:
    return ";".join(repr(round(v, DECIMALS) + 0.0) for v in markings)


def _columns_table(columns: dict, names: list[str]) -> pa.Table:
    return pa.table({name: columns[name] for name in names})


def _write_csv(table: pa.Table, path: Path) -> None:
    """CSV with an unquoted header and values (highD's style); floats in their shortest exact form."""
    with open(path, "wb") as handle:
        handle.write((",".join(table.column_names) + "\n").encode())
        pacsv.write_csv(table, handle, pacsv.WriteOptions(include_header=False, quoting_style="none"))
