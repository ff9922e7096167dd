"""Writing highD recordings (docs/datasets.md, highD): ``write_highd`` writes a highD ``Recording`` back in the exact
file layout, recomputing every derived column from the written values.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pyarrow as pa

from ..atomic import atomic_paths
from ..errors import ConfigError
from ..files import RecordingFiles
from ..highd_map import highd_markings, lane_band_ids
from ..images import placeholder_png
from ..recording import Recording
from ..roadmap import RoadMap
from ..tables import run_starts, write_csv
from .columns import RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS
from .neighbours import neighbour_rows

__all__ = ["write_highd"]

#: Decimals of every float the writer outputs (positions, sizes, velocities, accelerations, distances, headways).
DECIMALS = 2
#: recordingMeta strings the writer uses when a Recording's attributes lack them.
DEFAULT_ATTRIBUTES = {"month": "9.2017", "weekDay": "Tue", "startTime": "08:00"}


def write_highd(recording: Recording, directory: str | os.PathLike, stem: str | None = None) -> RecordingFiles:
    """Write a highD Recording as ``{stem}_recordingMeta.csv``, ``_tracksMeta.csv``, ``_tracks.csv``.

    ``stem`` defaults to the two-digit recording id; a stem that is not all digits (a scene stem) is joined
    with ``-`` as the convoy extraction names trimmed scenes, a numeric one with ``_``. The three CSVs are
    replaced together or not at all (atomic). A placeholder ``{stem}_highway.png`` (1×1 grey) is written only
    if no image of that name exists, so a real background image is never overwritten.

    Written as given (rounded to DECIMALS = 2 decimals): frames, box size, centre (as the top-left corner),
    velocity and acceleration (y components negated into the image frame). Recomputed from the rounded values
    (docs/datasets.md, highD): ``laneId`` (the map band of the centre; ``Track.lane_ids`` is ignored), same-lane and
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
            write_csv(temp, table)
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
    neighbours = neighbour_rows(rows["frame"], rows["drivingDirection"], lane, rear, front)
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



def _tracks_meta_table(rows: dict[str, np.ndarray]) -> pa.Table:
    """One tracksMeta row per track: lifetime, size, class, direction and statistics over its rows.

    traveledDistance is the summed centre step length (m); min/max/meanXVelocity are |xVelocity| (m/s);
    minDHW / minTHW / minTTC the smallest positive value over the track's frames, -1 if there is none.
    """
    starts = run_starts(rows["id"])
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
