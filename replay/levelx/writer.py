"""Writing inD, rounD, exiD and uniD recordings in the datasets' exact formats (docs/datasets.md, inD, rounD, exiD
and uniD): three CSVs, a placeholder background image and optionally the Lanelet2 map."""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..atomic import atomic_paths
from ..errors import ConfigError
from ..files import RecordingFiles
from ..images import placeholder_png
from ..lanelet2 import format_lanelet2, parse_lanelet2, utm_zone_of, wgs84_of_utm
from ..recording import Recording
from ..tables import write_csv
from .columns import LEVELX_DATASETS, META_DERIVED, VRU_CLASSES
from .exid_lanes import exid_lane_columns
from .rows import WrittenRows, fixed_text, integer_text

__all__ = ["write_levelx"]

#: Written when the recording's attributes do not say (placeholders, not the real sites' values).
_DEFAULT_ORTHO_PX_TO_METER = {"ind": 0.00814, "round": 0.01, "exid": 0.0127, "unid": 0.0081}
_DEFAULT_WEEKDAY = "monday"
_DEFAULT_START_TIME = 8


def write_levelx(recording: Recording, directory: str | os.PathLike, stem: str | None = None,
                 map_path: str | os.PathLike | None = None) -> RecordingFiles:
    """Write ``recording`` (dataset ind / round / exid / unid) as ``{stem}_recordingMeta.csv``,
    ``{stem}_tracksMeta.csv``, ``{stem}_tracks.csv`` and a placeholder ``{stem}_background.png`` in ``directory``.

    ``stem`` defaults to the two-digit recording id. ``map_path`` = a path writes the road map there as Lanelet2,
    ``"auto"`` writes it to ``directory/maps/location{locationId}.osm`` (found again by ``read_levelx``), None
    writes none. All files are replaced together (temporary files renamed at the end) or, on error, not at all.

    Format: the released files' column orders; class lower-case; integers plain, every other real number of
    tracks / tracksMeta
    rounded to 5 decimals (heading in degrees, [0, 360)); lon/lat velocity and acceleration from the heading
    (lateral positive to the left). recordingMeta: speedLimit −1 when the recording has none; duration, numTracks,
    numVehicles and numVRUs (``numVrus`` outside inD) computed from the tracks; weekday, startTime, latLocation,
    lonLocation, orthoPxToMeter (and exportVersion, other attributes) from ``meta.attributes``, placeholders
    otherwise (lat/lon: the UTM origin in zone 32N). exiD lane columns are derived from the road map (the map as
    read back from the written .osm when one is written, so that CSV and map agree), see ``exid_lane_columns``;
    the OpenDRIVE columns are not written. Rounding is applied before the derived columns are computed, so
    ``write_levelx(read_levelx(...))`` reproduces the files byte for byte.
    """
    meta = recording.meta
    if meta.dataset not in LEVELX_DATASETS:
        raise ConfigError(f"write_levelx writes {LEVELX_DATASETS} recordings; this one is {meta.dataset!r}")
    if meta.utm_origin is None:
        raise ConfigError(f"recording {meta.recording_id} has no UTM origin; inD-family files need "
                          "xUtmOrigin / yUtmOrigin (set RecordingMeta.utm_origin)")
    early = [t.id for t in recording.tracks.values() if t.first_frame < 0]
    if early:
        raise ConfigError(f"tracks {early} start at negative frames; inD-family frames start at 0")
    stem = stem if stem is not None else f"{meta.recording_id:02d}"
    files = RecordingFiles.from_stem(directory, stem)
    lat, lon = _location(meta.attributes, meta.utm_origin)
    zone = utm_zone_of(lon)
    outputs: dict[Path, bytes | dict] = {}
    lane_map = recording.road_map
    if map_path is not None:
        target = Path(directory) / "maps" / f"location{meta.location_id}.osm" if map_path == "auto" else Path(map_path)
        text = format_lanelet2(recording.road_map, meta.utm_origin, zone)
        if meta.dataset == "exid":
            lane_map = parse_lanelet2(text, meta.utm_origin, zone, source=target)
        outputs[target] = text.encode("utf-8")
    rows = WrittenRows.of(recording)
    outputs[files.recording_meta] = _recording_meta_text(recording, rows, meta.utm_origin, lat, lon).encode("utf-8")
    outputs[files.tracks_meta] = _tracks_meta_columns(recording)
    columns = _track_columns(meta.recording_id, rows)
    if meta.dataset == "exid":
        columns.update(exid_lane_columns(rows, lane_map))
    outputs[files.tracks] = columns
    outputs[Path(directory) / f"{stem}_background.png"] = placeholder_png()
    with atomic_paths(*outputs) as temps:
        for temp, content in zip(temps, outputs.values()):
            if isinstance(content, bytes):
                temp.write_bytes(content)
            else:
                write_csv(temp, pa.table(content))
    return files


def _number(value) -> str:
    """Text of a recordingMeta value: integers without decimals, other reals as Python's round-trip repr."""
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return str(int(value)) if float(value).is_integer() else repr(float(value))
    if isinstance(value, (list, tuple, np.ndarray)):
        return ";".join(_number(v) for v in value)
    return str(value)


def _location(attributes: Mapping[str, object], utm_origin: tuple[float, float]) -> tuple[float, float]:
    """(latLocation, lonLocation) deg: from the attributes, else ``utm_origin`` (m) projected from zone 32N."""
    lat, lon = attributes.get("latLocation"), attributes.get("lonLocation")
    if isinstance(lat, (int, float)) and isinstance(lon, (int, float)) and abs(lat) <= 90 and abs(lon) <= 180:
        return float(lat), float(lon)
    return wgs84_of_utm(*utm_origin, zone=32)


def _recording_meta_text(recording: Recording, rows: WrittenRows, utm_origin: tuple[float, float], lat: float,
                         lon: float) -> str:
    meta = recording.meta
    attributes = dict(meta.attributes)
    classes = [t.vehicle_class.strip().lower() for t in recording.tracks.values()]
    vrus = sum(c in VRU_CLASSES for c in classes)
    last = int(rows.frame.max()) if len(rows.frame) else -1
    vru_name = "numVRUs" if meta.dataset == "ind" else "numVrus"
    values = {
        "recordingId": meta.recording_id,
        "locationId": meta.location_id,
        "frameRate": meta.frame_rate,
        "speedLimit": meta.speed_limit if math.isfinite(meta.speed_limit) else -1,
        "weekday": attributes.get("weekday", _DEFAULT_WEEKDAY),
        "startTime": attributes.get("startTime", _DEFAULT_START_TIME),
        "duration": round((last + 1) / meta.frame_rate, 2),
        "numTracks": len(classes),
        "numVehicles": len(classes) - vrus,
        vru_name: vrus,
        "latLocation": lat,
        "lonLocation": lon,
        "xUtmOrigin": utm_origin[0],
        "yUtmOrigin": utm_origin[1],
        "orthoPxToMeter": attributes.get("orthoPxToMeter", _DEFAULT_ORTHO_PX_TO_METER[meta.dataset]),
    }
    skip = set(values) | META_DERIVED
    values.update({k: v for k, v in attributes.items() if k not in skip})
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(values)
    writer.writerow([_number(v) for v in values.values()])
    return buffer.getvalue()


def _tracks_meta_columns(recording: Recording) -> dict[str, pa.Array]:
    tracks = list(recording.tracks.values())
    for track in tracks:
        if re.search(r'[,"\r\n]', track.vehicle_class):
            raise ConfigError(f"track {track.id}: class {track.vehicle_class!r} cannot be written to a CSV cell "
                              "(no commas, quotes or line breaks)")
    ids = np.array([t.id for t in tracks], dtype=np.int64)
    first = np.array([t.first_frame for t in tracks], dtype=np.int64)
    last = np.array([t.last_frame for t in tracks], dtype=np.int64)
    return {
        "recordingId": integer_text(np.full(len(tracks), recording.meta.recording_id)),
        "trackId": integer_text(ids),
        "initialFrame": integer_text(first),
        "finalFrame": integer_text(last),
        "numFrames": integer_text(last - first + 1),
        "width": fixed_text(np.array([t.width for t in tracks])),
        "length": fixed_text(np.array([t.length for t in tracks])),
        "class": pa.array([t.vehicle_class.strip().lower() for t in tracks], type=pa.string()),
    }


def _track_columns(recording_id: int, rows: WrittenRows) -> dict[str, pa.Array]:
    """The common tracks.csv columns. Object-frame components: lon = v·(cos h, sin h), lat = v·(−sin h, cos h)."""
    h = np.radians(rows.heading)
    cos, sin = np.cos(h), np.sin(h)
    (vx, vy), (ax, ay) = rows.velocity.T, rows.acceleration.T
    return {
        "recordingId": integer_text(np.full(len(rows.track), recording_id)),
        "trackId": integer_text(rows.track),
        "frame": integer_text(rows.frame),
        "trackLifetime": integer_text(rows.lifetime),
        "xCenter": fixed_text(rows.position[:, 0]),
        "yCenter": fixed_text(rows.position[:, 1]),
        "heading": fixed_text(rows.heading),
        "width": fixed_text(rows.width),
        "length": fixed_text(rows.length),
        "xVelocity": fixed_text(vx),
        "yVelocity": fixed_text(vy),
        "xAcceleration": fixed_text(ax),
        "yAcceleration": fixed_text(ay),
        "lonVelocity": fixed_text(vx * cos + vy * sin),
        "latVelocity": fixed_text(-vx * sin + vy * cos),
        "lonAcceleration": fixed_text(ax * cos + ay * sin),
        "latAcceleration": fixed_text(-ax * sin + ay * cos),
    }
