"""inD, rounD, exiD and uniD recordings (spec/datasets.md §2, §4): validated reading into a Recording, and writing
in the datasets' exact formats (three CSVs, a placeholder background image and optionally the Lanelet2 map).

Coordinates are the datasets' own local frame (UTM minus the recording's UTM origin, x east, y north, m), so
positions need no conversion; headings are degrees (0–360, counter-clockwise from +x) in the files and unwrapped
radians in the Recording. Frames are 0-based (``RecordingMeta.first_frame = 0``). VRUs (pedestrians, bicycles,
motorcycles) have length and width 0 in the files and keep 0 in the Recording; the World substitutes nominal sizes.

Dataset of a recording when ``dataset`` is not given, in this order: ``laneletId`` in tracks.csv → exiD;
``numVRUs`` in recordingMeta or a ``truck_bus`` class → inD; an ``animal`` class → uniD; the nearest of the files'
directory and its two parents whose name contains ``round`` / ``unid`` at a word start (``rounD-dataset-v1.0/data``)
→ that; ``locationId`` 1 or 2 → rounD; otherwise rounD with a logged warning (rounD and uniD files look the same;
pass ``dataset="unid"``).

Map discovery (``read_levelx`` without ``map_path``): ``.osm`` files in ``directory`` itself, and anywhere below
``directory/maps`` and ``directory/../maps``, named ``location{locationId}.osm`` / ``location{locationId}_*.osm``
(inD style) or ``{locationId}_*.osm`` with optional zero padding (``01_*.osm``). Exactly one match is read; none
gives an empty RoadMap and a logged warning; several raise ConfigError listing them (pass ``map_path``).
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from .atomic import atomic_paths
from .errors import ConfigError, RecordingFormatError
from .files import RecordingFiles, find_recording
from .images import placeholder_png
from .lanelet2 import format_lanelet2, parse_lanelet2, read_lanelet2, utm_zone_of, wgs84_of_utm
from .recording import Recording, RecordingMeta, Track
from .roadmap import Lane, RoadMap, resample_polyline
from .tables import Column, read_header, read_table

__all__ = ["LevelXTables", "ListColumn", "read_levelx_tables", "read_levelx", "write_levelx",
           "recording_from_tables", "find_lanelet2_map", "LEVELX_DATASETS"]

logger = logging.getLogger(__name__)

#: The inD-family datasets this module reads and writes.
LEVELX_DATASETS = ("ind", "round", "exid", "unid")
#: Classes without a box (length = width = 0).
VRU_CLASSES = frozenset({"pedestrian", "bicycle", "motorcycle", "animal"})
#: Decimals of every written real number in tracks / tracksMeta (as the released files).
DECIMALS = 5
_SCALE = 10**DECIMALS
_FULL_TURN = 360 * _SCALE
#: exiD sentinels: no vehicle (ids, DHW, THW, TTC) and no lead (leadDV).
NO_VEHICLE = -1
NO_LEAD_DV = -1000.0
#: Written when the recording's attributes do not say (placeholders, not the real sites' values).
_DEFAULT_ORTHO_PX_TO_METER = {"ind": 0.00814, "round": 0.01, "exid": 0.0127, "unid": 0.0081}
_DEFAULT_WEEKDAY = "monday"
_DEFAULT_START_TIME = 8

_INT, _FLOAT, _STR = "int", "float", "str"

#: recordingMeta columns the Recording needs.
_META_REQUIRED = [Column("recordingId", _INT), Column("locationId", _INT), Column("frameRate", _FLOAT),
                  Column("speedLimit", _FLOAT), Column("xUtmOrigin", _FLOAT), Column("yUtmOrigin", _FLOAT)]
#: Other known recordingMeta columns (typed when present); any further column is kept as text.
_META_OPTIONAL = [Column("weekday", _STR, True), Column("startTime", _FLOAT, True), Column("duration", _FLOAT, True),
                  Column("numTracks", _INT, True), Column("numVehicles", _INT, True), Column("numVRUs", _INT, True),
                  Column("numVrus", _INT, True), Column("latLocation", _FLOAT, True),
                  Column("lonLocation", _FLOAT, True), Column("orthoPxToMeter", _FLOAT, True),
                  Column("exportVersion", _STR, True)]
_META_CORE = {c.name for c in _META_REQUIRED}
_META_DERIVED = {"duration", "numTracks", "numVehicles", "numVRUs", "numVrus"}

_TRACKS_META = [Column("recordingId", _INT), Column("trackId", _INT), Column("initialFrame", _INT),
                Column("finalFrame", _INT), Column("numFrames", _INT), Column("width", _FLOAT),
                Column("length", _FLOAT), Column("class", _STR)]

_TRACKS_COMMON = [Column("recordingId", _INT), Column("trackId", _INT), Column("frame", _INT),
                  Column("trackLifetime", _INT)] + [Column(name, _FLOAT) for name in (
                      "xCenter", "yCenter", "heading", "width", "length", "xVelocity", "yVelocity", "xAcceleration",
                      "yAcceleration", "lonVelocity", "latVelocity", "lonAcceleration", "latAcceleration")]
#: exiD list columns (``;``-separated, one entry per lanelet containing the centre) and their element kind.
EXID_LIST_COLUMNS = {"latLaneCenterOffset": _FLOAT, "laneWidth": _FLOAT, "laneletId": _INT,
                     "lonLaneletPos": _FLOAT, "laneletLength": _FLOAT, "leftAlongsideId": _INT,
                     "rightAlongsideId": _INT}
_EXID_ID_COLUMNS = ("leadId", "rearId", "leftLeadId", "leftRearId", "rightLeadId", "rightRearId")
_EXID_COLUMNS = ([Column("traveledDistance", _FLOAT), Column("latLaneCenterOffset", _STR),
                  Column("laneWidth", _STR), Column("laneletId", _STR), Column("laneChange", _INT),
                  Column("lonLaneletPos", _STR), Column("laneletLength", _STR)]
                 + [Column(name, _FLOAT) for name in ("leadDHW", "leadTHW", "leadTTC", "leadDV")]
                 + [Column("leadId", _INT), Column("rearId", _INT), Column("leftLeadId", _INT),
                    Column("leftRearId", _INT), Column("leftAlongsideId", _STR), Column("rightLeadId", _INT),
                    Column("rightRearId", _INT), Column("rightAlongsideId", _STR)])
#: OpenDRIVE references of exiD v2 files: read as text when present, never written (SimCARS has no OpenDRIVE map).
_EXID_OPTIONAL = [Column("odrRoadId", _STR, True), Column("odrSectionNo", _STR, True), Column("odrLaneId", _STR, True)]


@dataclass(frozen=True, eq=False)
class ListColumn:
    """A ``;``-separated list column, stored flat: row r (0-based) holds ``values[offsets[r]:offsets[r + 1]]``.

    Attributes:
        values: (V,) int64 or float64, every row's entries in file order.
        offsets: (R + 1,) int64, ascending, offsets[0] = 0.
    """

    values: np.ndarray
    offsets: np.ndarray

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def __getitem__(self, row: int) -> np.ndarray:
        return self.values[self.offsets[row]:self.offsets[row + 1]]

    @property
    def counts(self) -> np.ndarray:
        """(R,) number of entries per row."""
        return np.diff(self.offsets)

    def first(self, fill) -> np.ndarray:
        """(R,) each row's first entry, ``fill`` for empty rows."""
        result = np.full(len(self), fill, dtype=self.values.dtype)
        present = self.counts > 0
        result[present] = self.values[self.offsets[:-1][present]]
        return result


@dataclass(frozen=True, eq=False)
class LevelXTables:
    """The validated contents of one recording's three CSV files.

    Attributes:
        files: where they were read from.
        dataset: ``ind``, ``round``, ``exid`` or ``unid``.
        recording_meta: column → value (int, float or str) of the single recordingMeta row, in file order; unknown
            columns as text.
        tracks_meta: column → (T,) array (``class`` as str objects), one entry per track in file order.
        tracks: column → (R,) array, one entry per row in file order; exiD list columns as ListColumn, the optional
            OpenDRIVE columns as str objects.
    """

    files: RecordingFiles
    dataset: str
    recording_meta: dict[str, object]
    tracks_meta: dict[str, np.ndarray]
    tracks: dict[str, np.ndarray | ListColumn]


# ---------------------------------------------------------------------------------------------------- reading


def read_levelx_tables(files: RecordingFiles, dataset: str | None = None) -> LevelXTables:
    """Read and validate a recording's three CSVs (see the module docstring for how ``dataset`` is inferred).

    RecordingFormatError naming file, column, 1-based data row, value and expectation for: a missing file or
    column; a non-numeric, fractional (integer columns), NaN or infinite value; a recordingMeta without exactly one
    row; a malformed exiD list cell or list lengths that disagree with laneletId; recordingIds that differ between
    files; duplicate track ids; tracks whose rows are not one block of contiguous ascending frames (duplicate
    frame, gap, descending); tracks missing from one of the two files; initialFrame / finalFrame / numFrames /
    trackLifetime that disagree with the rows; negative sizes or frames; exiD neighbour ids that name no track.
    """
    if dataset is not None and dataset not in LEVELX_DATASETS:
        raise ConfigError(f"dataset must be one of {LEVELX_DATASETS}, got {dataset!r}")
    meta_header = read_header(files.recording_meta)
    known = {c.name for c in _META_REQUIRED + _META_OPTIONAL}
    meta_columns = _META_REQUIRED + _META_OPTIONAL + [Column(n, _STR) for n in dict.fromkeys(meta_header)
                                                      if n not in known]
    meta_table = read_table(files.recording_meta, meta_columns)
    rows = len(meta_table["recordingId"])
    if rows != 1:
        raise RecordingFormatError(files.recording_meta, f"has {rows} data rows; expected exactly one")
    recording_meta = {name: _scalar(meta_table[name][0]) for name in dict.fromkeys(meta_header) if name in meta_table}
    if not recording_meta["frameRate"] > 0:
        raise RecordingFormatError(files.recording_meta, f"value {recording_meta['frameRate']} is not a positive "
                                   "frame rate (Hz)", column="frameRate", row=1)
    for name, limit in (("latLocation", 90), ("lonLocation", 180)):
        if name in recording_meta and not abs(recording_meta[name]) <= limit:
            raise RecordingFormatError(files.recording_meta, f"value {recording_meta[name]} is not in "
                                       f"[-{limit}, {limit}] degrees", column=name, row=1)
    tracks_meta = read_table(files.tracks_meta, _TRACKS_META)
    tracks_header = read_header(files.tracks)
    if dataset is None:
        dataset = _infer_dataset(files, meta_header, tracks_header, tracks_meta["class"], recording_meta["locationId"])
    exid = dataset == "exid"
    tracks: dict = read_table(files.tracks, _TRACKS_COMMON + (_EXID_COLUMNS + _EXID_OPTIONAL if exid else []))
    if exid:
        for name, kind in EXID_LIST_COLUMNS.items():
            tracks[name] = _parse_lists(files.tracks, name, tracks[name], kind)
    _validate(files, dataset, recording_meta, tracks_meta, tracks)
    return LevelXTables(files, dataset, recording_meta, tracks_meta, tracks)


def read_levelx(directory: str | os.PathLike, recording: int | str, dataset: str | None = None,
                map_path: str | os.PathLike | None = None) -> Recording:
    """Read recording ``recording`` (id or file prefix) of an inD-family ``directory`` into a Recording.

    Positions are (xCenter, yCenter) m, heading rad (unwrapped, first frame in [0, 2π)), velocity / acceleration
    the x/y columns (m/s, m/s²), length / width from tracksMeta (m), class as given, lower-cased, driving
    direction 0, lane ids the first exiD ``laneletId`` (0 for none and in the other datasets). The road map is
    ``map_path`` read with the recording's UTM origin and zone (the zone of latLocation/lonLocation when given,
    else 32N), or the map found by the rule in the module docstring.
    """
    files = find_recording(directory, recording)
    tables = read_levelx_tables(files, dataset)
    meta = tables.recording_meta
    origin = (float(meta["xUtmOrigin"]), float(meta["yUtmOrigin"]))
    if map_path is None:
        map_path = find_lanelet2_map(directory, int(meta["locationId"]))
    if map_path is None:
        logger.warning("%s: no Lanelet2 map for location %s found near the data; the recording has no lanes "
                       "(pass map_path=)", files.tracks, meta["locationId"])
        road_map = RoadMap([])
    else:
        road_map = read_lanelet2(map_path, origin, lat_lon_hint=_lat_lon(meta))
    return recording_from_tables(tables, road_map)


def recording_from_tables(tables: LevelXTables, road_map: RoadMap) -> Recording:
    """The Recording of validated tables on ``road_map`` (see ``read_levelx`` for the conversions)."""
    meta = tables.recording_meta
    speed_limit = float(meta["speedLimit"])
    recording_meta = RecordingMeta(
        dataset=tables.dataset,
        recording_id=int(meta["recordingId"]),
        location_id=int(meta["locationId"]),
        frame_rate=float(meta["frameRate"]),
        speed_limit=speed_limit if speed_limit >= 0 else math.nan,
        first_frame=0,
        utm_origin=(float(meta["xUtmOrigin"]), float(meta["yUtmOrigin"])),
        attributes={k: v for k, v in meta.items() if k not in _META_CORE},
    )
    t = tables.tracks
    ids = t["trackId"]
    starts = _block_starts(ids)
    ends = np.append(starts[1:], len(ids))
    meta_row = _meta_rows(tables.tracks_meta["trackId"], ids[starts])
    position = np.column_stack([t["xCenter"], t["yCenter"]])
    velocity = np.column_stack([t["xVelocity"], t["yVelocity"]])
    acceleration = np.column_stack([t["xAcceleration"], t["yAcceleration"]])
    heading = np.radians(t["heading"])
    lanes = t["laneletId"].first(0) if "laneletId" in t else np.zeros(len(ids), dtype=np.int64)
    widths, lengths, classes = (tables.tracks_meta[k] for k in ("width", "length", "class"))
    tracks = []
    for start, end, row in zip(starts, ends, meta_row):
        tracks.append(Track(
            id=int(ids[start]),
            frames=t["frame"][start:end],
            position=position[start:end],
            heading=np.unwrap(heading[start:end]),
            velocity=velocity[start:end],
            acceleration=acceleration[start:end],
            length=float(lengths[row]),
            width=float(widths[row]),
            vehicle_class=str(classes[row]).strip().lower(),
            lane_ids=lanes[start:end],
        ))
    return Recording(recording_meta, tracks, road_map, source=str(tables.files.tracks))


def find_lanelet2_map(directory: str | os.PathLike, location_id: int) -> Path | None:
    """The one Lanelet2 map of ``location_id`` near ``directory`` (rule in the module docstring), or None."""
    base = Path(directory)
    pattern = re.compile(rf"^(location{int(location_id)}(?!\d).*|0*{int(location_id)}_.*)\.osm$", re.IGNORECASE)
    candidates = [p for p in base.glob("*.osm")]
    for maps in (base / "maps", base.parent / "maps"):
        if maps.is_dir():
            candidates += maps.rglob("*.osm")
    found = sorted({p.resolve() for p in candidates if p.is_file() and pattern.match(p.name)})
    if len(found) > 1:
        raise ConfigError(f"several Lanelet2 maps for location {location_id} near {base}: "
                          f"{[str(p) for p in found]}; pass map_path= to choose one")
    return found[0] if found else None


def _lat_lon(meta: dict) -> tuple[float, float] | None:
    lat, lon = meta.get("latLocation"), meta.get("lonLocation")
    return (float(lat), float(lon)) if isinstance(lat, float) and isinstance(lon, float) else None


def _scalar(value) -> object:
    """A numpy scalar as the matching Python int / float / str."""
    return value.item() if isinstance(value, np.generic) else value


def _infer_dataset(files: RecordingFiles, meta_header: list[str], tracks_header: list[str], classes: np.ndarray,
                   location_id: int) -> str:
    if "laneletId" in tracks_header:
        return "exid"
    kinds = {str(c).strip().lower() for c in classes}
    if "numVRUs" in meta_header or "truck_bus" in kinds:
        return "ind"
    if "animal" in kinds:
        return "unid"
    for part in reversed(files.tracks.resolve().parent.parts[-3:]):
        name = part.lower()
        for dataset in ("unid", "round"):
            if re.search(rf"(^|[^a-z]){dataset}", name):
                return dataset
    if location_id in (1, 2):
        return "round"
    logger.warning("%s: rounD and uniD recordings cannot be told apart from their files; reading it as rounD "
                   "(pass dataset='unid' for uniD)", files.tracks)
    return "round"


def _parse_lists(path: Path, name: str, texts: np.ndarray, kind: str) -> ListColumn:
    """Parse ``;``-separated cells (empty cell = empty list; blank entries are skipped) with pyarrow kernels."""
    cells = pa.array(texts, type=pa.string())
    parts = pc.split_pattern(cells, ";")
    rows = pc.list_parent_indices(parts).to_numpy()
    tokens = pc.utf8_trim_whitespace(pc.list_flatten(parts))
    keep = pc.not_equal(tokens, "").to_numpy(zero_copy_only=False)
    tokens = tokens.filter(pa.array(keep))
    rows = rows[keep].astype(np.int64)
    expected = "integers" if kind == _INT else "finite numbers"
    target = pa.int64() if kind == _INT else pa.float64()
    try:
        values = pc.cast(tokens, target).to_numpy()
        infinite = np.flatnonzero(~np.isfinite(values)) if kind == _FLOAT else ()
        bad = int(infinite[0]) if len(infinite) else None
    except pa.ArrowInvalid:
        bad = _first_unparsable(tokens, target)
    if bad is not None:
        row = int(rows[bad])
        raise RecordingFormatError(path, f"value {texts[row]!r} is not a ';'-separated list of {expected}",
                                   column=name, row=row + 1)
    counts = np.bincount(rows, minlength=len(texts)) if len(texts) else np.zeros(0, dtype=np.int64)
    return ListColumn(values, np.concatenate([[0], np.cumsum(counts)]).astype(np.int64))


def _first_unparsable(tokens: pa.Array, target: pa.DataType) -> int:
    """Index of the first token pyarrow cannot cast to ``target`` (some token cannot): bisection on prefixes."""
    low, high = 0, len(tokens) - 1
    while low < high:
        middle = (low + high) // 2
        try:
            pc.cast(tokens.slice(0, middle + 1), target)
            low = middle + 1
        except pa.ArrowInvalid:
            high = middle
    return low


def _fail_first(path: Path, column: str, bad: np.ndarray, describe) -> None:
    """RecordingFormatError at the first True of ``bad`` (0-based rows), with ``describe(row)`` as message."""
    if np.any(bad):
        row = int(np.flatnonzero(bad)[0])
        raise RecordingFormatError(path, describe(row), column=column, row=row + 1)


def _block_starts(ids: np.ndarray) -> np.ndarray:
    """(B,) first row of each run of equal consecutive ids."""
    if len(ids) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([[0], np.flatnonzero(ids[1:] != ids[:-1]) + 1])


def _meta_rows(meta_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Row of each of ``ids`` in tracksMeta (ids known to be present)."""
    order = np.argsort(meta_ids, kind="stable")
    return order[np.searchsorted(meta_ids[order], ids)]


def _validate(files: RecordingFiles, dataset: str, meta: dict, tracks_meta: dict, tracks: dict) -> None:
    recording_id = meta["recordingId"]
    for path, table in ((files.tracks_meta, tracks_meta), (files.tracks, tracks)):
        values = table["recordingId"]
        _fail_first(path, "recordingId", values != recording_id, lambda r: f"value {values[r]} differs from "
                    f"recordingId {recording_id} in {files.recording_meta.name}")
    _validate_tracks_meta(files.tracks_meta, tracks_meta)
    _validate_tracks(files, tracks_meta, tracks)
    if dataset == "exid":
        _validate_exid(files.tracks, tracks_meta["trackId"], tracks)


def _validate_tracks_meta(path: Path, tm: dict) -> None:
    ids = tm["trackId"]
    order = np.argsort(ids, kind="stable")
    repeated = np.zeros(len(ids), dtype=bool)
    repeated[order[1:][ids[order][1:] == ids[order][:-1]]] = True
    _fail_first(path, "trackId", repeated, lambda r: f"track id {ids[r]} appears twice")
    first, last, count = tm["initialFrame"], tm["finalFrame"], tm["numFrames"]
    _fail_first(path, "initialFrame", first < 0, lambda r: f"value {first[r]} is negative; frames start at 0")
    _fail_first(path, "finalFrame", last < first,
                lambda r: f"value {last[r]} is before initialFrame {first[r]} of track {ids[r]}")
    _fail_first(path, "numFrames", count != last - first + 1,
                lambda r: f"value {count[r]} of track {ids[r]}; expected finalFrame - initialFrame + 1 = "
                          f"{last[r] - first[r] + 1}")
    for name in ("width", "length"):
        values = tm[name]
        _fail_first(path, name, values < 0, lambda r: f"value {values[r]} is negative; expected a size >= 0 m")


def _validate_tracks(files: RecordingFiles, tm: dict, t: dict) -> None:
    path = files.tracks
    ids, frames = t["trackId"], t["frame"]
    for name in ("width", "length"):
        values = t[name]
        _fail_first(path, name, values < 0, lambda r: f"value {values[r]} is negative; expected a size >= 0 m")
    _fail_first(path, "frame", frames < 0, lambda r: f"value {frames[r]} is negative; frames start at 0")
    starts = _block_starts(ids)
    block_ids = ids[starts]
    order = np.argsort(block_ids, kind="stable")
    again = np.zeros(len(ids), dtype=bool)
    again[starts[order[1:][block_ids[order][1:] == block_ids[order][:-1]]]] = True
    _fail_first(path, "trackId", again, lambda r: f"rows of track {ids[r]} are not contiguous: the track "
                                                  "appears again here after rows of other tracks")
    step = np.diff(frames)
    inside = np.ones(len(step), dtype=bool)
    inside[starts[1:] - 1] = False
    step_bad = np.zeros(len(ids), dtype=bool)
    step_bad[1:] = inside & (step != 1)

    def describe_step(r: int) -> str:
        previous, current = frames[r - 1], frames[r]
        if current == previous:
            return f"duplicate frame {current} of track {ids[r]}"
        if current > previous:
            return f"gap in track {ids[r]}: frame {previous} is followed by {current}; expected {previous + 1}"
        return f"frames of track {ids[r]} descend: {previous} is followed by {current}"

    _fail_first(path, "frame", step_bad, describe_step)
    meta_ids = tm["trackId"]
    known = np.isin(block_ids, meta_ids)
    unknown_row = np.zeros(len(ids), dtype=bool)
    unknown_row[starts[~known]] = True
    _fail_first(path, "trackId", unknown_row, lambda r: f"track {ids[r]} is not in {files.tracks_meta.name}")
    _fail_first(files.tracks_meta, "trackId", ~np.isin(meta_ids, block_ids),
                lambda r: f"track {meta_ids[r]} has no rows in {path.name}")
    meta_row = _meta_rows(meta_ids, block_ids)
    lengths = np.diff(np.append(starts, len(ids)))
    initial = np.repeat(tm["initialFrame"][meta_row], lengths)
    first_bad = np.zeros(len(ids), dtype=bool)
    first_bad[starts] = frames[starts] != initial[starts]
    _fail_first(path, "frame", first_bad, lambda r: f"track {ids[r]} starts at frame {frames[r]}; "
                f"{files.tracks_meta.name} says initialFrame {initial[r]}")
    count_bad = np.zeros(len(meta_ids), dtype=bool)
    count_bad[meta_row] = lengths != tm["numFrames"][meta_row]
    counts = np.zeros(len(meta_ids), dtype=np.int64)
    counts[meta_row] = lengths
    _fail_first(files.tracks_meta, "numFrames", count_bad,
                lambda r: f"value {tm['numFrames'][r]} of track {meta_ids[r]}, but {path.name} has {counts[r]} rows")
    lifetime = t["trackLifetime"]
    _fail_first(path, "trackLifetime", lifetime != frames - initial,
                lambda r: f"value {lifetime[r]}; expected frame - initialFrame = {frames[r] - initial[r]}")


def _validate_exid(path: Path, track_ids: np.ndarray, t: dict) -> None:
    lanelets = t["laneletId"].counts
    for name, kind in EXID_LIST_COLUMNS.items():
        if kind == _FLOAT:
            counts = t[name].counts
            _fail_first(path, name, counts != lanelets,
                        lambda r: f"list has {counts[r]} entries but laneletId has {lanelets[r]}")
    change = t["laneChange"]
    _fail_first(path, "laneChange", (change != 0) & (change != 1), lambda r: f"value {change[r]}; expected 0 or 1")
    for name in _EXID_ID_COLUMNS:
        values = t[name]
        _fail_first(path, name, (values != NO_VEHICLE) & ~np.isin(values, track_ids),
                    lambda r: f"value {values[r]} is neither -1 nor a track id of this recording")
    for name in ("leftAlongsideId", "rightAlongsideId"):
        column = t[name]
        bad_value = ~np.isin(column.values, track_ids)
        bad = np.zeros(len(column), dtype=bool)
        bad[np.searchsorted(column.offsets, np.flatnonzero(bad_value), side="right") - 1] = True
        _fail_first(path, name, bad, lambda r: f"list {column[r].tolist()} names ids that are no track of this "
                                               "recording")


# ---------------------------------------------------------------------------------------------------- writing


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
    read back from the written .osm when one is written, so that CSV and map agree), see ``_exid_lane_columns``;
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
    lat, lon = _location(meta)
    zone = utm_zone_of(lon)
    outputs: dict[Path, bytes | dict] = {}
    lane_map = recording.road_map
    if map_path is not None:
        target = Path(directory) / "maps" / f"location{meta.location_id}.osm" if map_path == "auto" else Path(map_path)
        text = format_lanelet2(recording.road_map, meta.utm_origin, zone)
        if meta.dataset == "exid":
            lane_map = parse_lanelet2(text, meta.utm_origin, zone, source=target)
        outputs[target] = text.encode("utf-8")
    rows = _Rows.of(recording)
    outputs[files.recording_meta] = _recording_meta_text(recording, rows, lat, lon).encode("utf-8")
    outputs[files.tracks_meta] = _tracks_meta_columns(recording)
    columns = _track_columns(meta.recording_id, rows)
    if meta.dataset == "exid":
        columns.update(_exid_lane_columns(rows, lane_map))
    outputs[files.tracks] = columns
    outputs[Path(directory) / f"{stem}_background.png"] = placeholder_png()
    with atomic_paths(*outputs) as temps:
        for temp, content in zip(temps, outputs.values()):
            if isinstance(content, bytes):
                temp.write_bytes(content)
            else:
                _write_csv(temp, content)
    return files


@dataclass(frozen=True, eq=False)
class _Rows:
    """Every track row of a recording, concatenated in track order and rounded as written.

    Attributes: track (R,) id; frame, lifetime (R,); starts (T,) first row per track; position (R, 2) m;
    heading (R,) deg in [0, 360); velocity (R, 2) m/s; acceleration (R, 2) m/s²; length, width (R,) m; lane_hint
    (R,) the Track.lane_ids (0 = none).
    """

    track: np.ndarray
    frame: np.ndarray
    lifetime: np.ndarray
    starts: np.ndarray
    position: np.ndarray
    heading: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    length: np.ndarray
    width: np.ndarray
    lane_hint: np.ndarray

    @classmethod
    def of(cls, recording: Recording) -> _Rows:
        tracks = list(recording.tracks.values())
        sizes = np.array([len(t) for t in tracks], dtype=np.int64)

        def stack(name: str, shape: tuple[int, ...] = ()) -> np.ndarray:
            parts = [getattr(t, name) for t in tracks]
            return np.concatenate(parts) if parts else np.zeros((0, *shape))

        frames = stack("frames").astype(np.int64)
        turns = np.rint(np.degrees(stack("heading")) % 360.0 * _SCALE).astype(np.int64) % _FULL_TURN
        return cls(
            track=np.repeat([t.id for t in tracks], sizes).astype(np.int64),
            frame=frames,
            lifetime=frames - np.repeat([t.first_frame for t in tracks], sizes).astype(np.int64),
            starts=np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if tracks else sizes,
            position=_round(stack("position", (2,))),
            heading=turns / _SCALE,
            velocity=_round(stack("velocity", (2,))),
            acceleration=_round(stack("acceleration", (2,))),
            length=np.repeat(_round(np.array([t.length for t in tracks])), sizes),
            width=np.repeat(_round(np.array([t.width for t in tracks])), sizes),
            lane_hint=stack("lane_ids").astype(np.int64),
        )


def _round(values: np.ndarray) -> np.ndarray:
    """Values as written with DECIMALS decimals and read back (n / 10^5 is the float nearest the text)."""
    return np.rint(np.asarray(values, dtype=np.float64) * _SCALE) / _SCALE


def _fixed(values: np.ndarray) -> pa.Array:
    """Text of ``values`` with DECIMALS decimals ("-0.00000" never appears), vectorised with pyarrow kernels."""
    scaled = np.rint(np.asarray(values, dtype=np.float64) * _SCALE).astype(np.int64)
    magnitude = np.abs(scaled)
    whole = pc.cast(pa.array(magnitude // _SCALE), pa.string())
    fraction = pc.utf8_lpad(pc.cast(pa.array(magnitude % _SCALE), pa.string()), DECIMALS, "0")
    sign = pc.if_else(pa.array(scaled < 0), "-", "")
    return pc.binary_join_element_wise(sign, whole, ".", fraction, "")


def _integers(values: np.ndarray) -> pa.Array:
    return pc.cast(pa.array(np.asarray(values, dtype=np.int64)), pa.string())


def _joined(offsets: np.ndarray, texts: pa.Array) -> pa.Array:
    """``;``-joined cells of the flat ``texts`` split at ``offsets`` (R + 1)."""
    return pc.binary_join(pa.ListArray.from_arrays(pa.array(offsets, type=pa.int64()).cast(pa.int32()), texts), ";")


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


def _location(meta: RecordingMeta) -> tuple[float, float]:
    """(latLocation, lonLocation) deg: from the attributes, else the UTM origin projected from zone 32N."""
    lat, lon = meta.attributes.get("latLocation"), meta.attributes.get("lonLocation")
    if isinstance(lat, (int, float)) and isinstance(lon, (int, float)) and abs(lat) <= 90 and abs(lon) <= 180:
        return float(lat), float(lon)
    return wgs84_of_utm(*meta.utm_origin, zone=32)


def _recording_meta_text(recording: Recording, rows: _Rows, lat: float, lon: float) -> str:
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
        "xUtmOrigin": meta.utm_origin[0],
        "yUtmOrigin": meta.utm_origin[1],
        "orthoPxToMeter": attributes.get("orthoPxToMeter", _DEFAULT_ORTHO_PX_TO_METER[meta.dataset]),
    }
    skip = set(values) | _META_DERIVED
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
        "recordingId": _integers(np.full(len(tracks), recording.meta.recording_id)),
        "trackId": _integers(ids),
        "initialFrame": _integers(first),
        "finalFrame": _integers(last),
        "numFrames": _integers(last - first + 1),
        "width": _fixed(np.array([t.width for t in tracks])),
        "length": _fixed(np.array([t.length for t in tracks])),
        "class": pa.array([t.vehicle_class.strip().lower() for t in tracks], type=pa.string()),
    }


def _track_columns(recording_id: int, rows: _Rows) -> dict[str, pa.Array]:
    """The common tracks.csv columns. Object-frame components: lon = v·(cos h, sin h), lat = v·(−sin h, cos h)."""
    h = np.radians(rows.heading)
    cos, sin = np.cos(h), np.sin(h)
    (vx, vy), (ax, ay) = rows.velocity.T, rows.acceleration.T
    return {
        "recordingId": _integers(np.full(len(rows.track), recording_id)),
        "trackId": _integers(rows.track),
        "frame": _integers(rows.frame),
        "trackLifetime": _integers(rows.lifetime),
        "xCenter": _fixed(rows.position[:, 0]),
        "yCenter": _fixed(rows.position[:, 1]),
        "heading": _fixed(rows.heading),
        "width": _fixed(rows.width),
        "length": _fixed(rows.length),
        "xVelocity": _fixed(vx),
        "yVelocity": _fixed(vy),
        "xAcceleration": _fixed(ax),
        "yAcceleration": _fixed(ay),
        "lonVelocity": _fixed(vx * cos + vy * sin),
        "latVelocity": _fixed(-vx * sin + vy * cos),
        "lonAcceleration": _fixed(ax * cos + ay * sin),
        "latAcceleration": _fixed(-ax * sin + ay * cos),
    }


def _write_csv(path: Path, columns: dict[str, pa.Array]) -> None:
    """Header line, then the string columns unquoted (as the released files)."""
    with open(path, "wb") as handle:
        handle.write((",".join(columns) + "\n").encode("utf-8"))
        table = pa.table(columns)
        if table.num_rows:
            pacsv.write_csv(table, handle, write_options=pacsv.WriteOptions(include_header=False,
                                                                            quoting_style="none"))


# ---------------------------------------------------------------------------------------------------- exiD lanes


def _exid_lane_columns(rows: _Rows, road_map: RoadMap) -> dict[str, pa.Array]:
    """The exiD columns after the common ones, derived geometrically from ``road_map``.

    * Lanelet lists: the lanelets whose outline contains the centre, in map order, except that the track's own
      lane (Track.lane_ids, when it is a lanelet of the map) comes first even if the centre lies just outside it.
      Per entry: latLaneCenterOffset = signed distance from the centre line (m, left positive), lonLaneletPos =
      arc length of the projection (m), laneWidth = distance between the bounds at that arc fraction (m),
      laneletLength = centre-line length (m).
    * traveledDistance: path length (m) since the track's first frame. laneChange: 1 where the first lanelet
      changes to one that is neither a successor nor a predecessor of the previous one.
    * Surrounding vehicles (simplified): per frame, the other vehicles whose first lanelet is the own first
      lanelet or one of its successors / predecessors (same lane), or the left / right neighbour of it or one of
      the neighbour's successors / predecessors. Their distance d is measured along the own lane's direction at
      the own projection; with reach = half the sum of both lengths, same lane: lead = smallest d > 0, rear =
      largest d < 0; side lanes: alongside |d| < reach, lead = smallest d ≥ reach, rear = largest d ≤ −reach.
      leadDHW = max(d − reach, 0) (m), leadTHW = DHW / own speed (s), leadDV = own speed − lead speed (m/s),
      leadTTC = DHW / DV when DV > 0 (s); −1 where undefined, −1 ids / DHW / THW / TTC and −1000 leadDV without a
      lead, empty alongside lists.
    """
    count = len(rows.track)
    lanes = list(road_map.lanes.values())
    pair_row, pair_lane = _lanelet_pairs(rows, lanes)
    offsets = np.concatenate([[0], np.cumsum(np.bincount(pair_row, minlength=count))]).astype(np.int64)
    s = np.zeros(len(pair_row))
    offset = np.zeros(len(pair_row))
    width = np.zeros(len(pair_row))
    direction = np.zeros((len(pair_row), 2))
    for k in np.unique(pair_lane):
        members = np.flatnonzero(pair_lane == k)
        s[members], offset[members], width[members], direction[members] = _project_many(
            lanes[k], rows.position[pair_row[members]])
    lane_length = np.array([lane.length for lane in lanes])[pair_lane]
    lane_ids = np.array([lane.id for lane in lanes], dtype=np.int64)
    has_lane = offsets[1:] > offsets[:-1]
    first_pair = offsets[:-1][has_lane]
    first_lane = np.full(count, -1, dtype=np.int64)
    first_lane[has_lane] = pair_lane[first_pair]
    own_direction = np.zeros((count, 2))
    own_direction[has_lane] = direction[first_pair]
    columns = {
        "traveledDistance": _fixed(_travelled(rows)),
        "latLaneCenterOffset": _joined(offsets, _fixed(offset)),
        "laneWidth": _joined(offsets, _fixed(width)),
        "laneletId": _joined(offsets, _integers(lane_ids[pair_lane])),
        "laneChange": _integers(_lane_changes(rows, lanes, first_lane)),
        "lonLaneletPos": _joined(offsets, _fixed(s)),
        "laneletLength": _joined(offsets, _fixed(lane_length)),
    }
    columns.update(_surroundings(rows, lanes, first_lane, own_direction))
    return columns


def _lanelet_pairs(rows: _Rows, lanes: list[Lane]) -> tuple[np.ndarray, np.ndarray]:
    """(row, lane index) pairs sorted by row, own lane (lane_hint) first, then map order."""
    position = rows.position
    order = np.argsort(position[:, 0], kind="stable")
    xs = position[order, 0]
    found_rows, found_lanes = [], []
    for k, lane in enumerate(lanes):
        (x0, y0), (x1, y1) = lane.outline.min(axis=0) - 1e-6, lane.outline.max(axis=0) + 1e-6
        candidates = order[np.searchsorted(xs, x0, side="left"):np.searchsorted(xs, x1, side="right")]
        candidates = candidates[(position[candidates, 1] >= y0) & (position[candidates, 1] <= y1)]
        inside = np.concatenate([lane.contains(position[candidates[i:i + 20_000]])
                                 for i in range(0, len(candidates), 20_000)] or [np.zeros(0, dtype=bool)])
        found_rows.append(candidates[inside])
        found_lanes.append(np.full(int(inside.sum()), k, dtype=np.int64))
    hint = _lane_index(lanes, rows.lane_hint)
    hinted = np.flatnonzero(hint >= 0)
    found_rows.append(hinted)
    found_lanes.append(hint[hinted])
    pair_row = np.concatenate(found_rows).astype(np.int64)
    pair_lane = np.concatenate(found_lanes).astype(np.int64)
    key = np.unique(pair_row * max(len(lanes), 1) + pair_lane)
    pair_row, pair_lane = key // max(len(lanes), 1), key % max(len(lanes), 1)
    own = (pair_lane != hint[pair_row]).astype(np.int64)
    order = np.lexsort((pair_lane, own, pair_row))
    return pair_row[order], pair_lane[order]


def _lane_index(lanes: list[Lane], lane_ids: np.ndarray) -> np.ndarray:
    """(R,) index in ``lanes`` of each lane id, −1 for ids that are no lane."""
    ids = np.array([lane.id for lane in lanes], dtype=np.int64)
    if not len(ids):
        return np.full(len(lane_ids), -1, dtype=np.int64)
    order = np.argsort(ids)
    slot = np.minimum(np.searchsorted(ids[order], lane_ids), len(ids) - 1)
    return np.where(ids[order][slot] == lane_ids, order[slot], -1).astype(np.int64)


def _project_many(lane: Lane, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Like Lane.project for (P, 2) points: arc length s (m), left-positive offset (m), the lane width at s (m)
    and the unit direction (P, 2) of the centre line there."""
    centre = lane.centre
    starts, segments = centre[:-1], np.diff(centre, axis=0)
    length2 = np.einsum("ij,ij->i", segments, segments)
    safe = np.where(length2 > 0, length2, 1.0)
    lower = np.zeros(len(segments))
    upper = np.ones(len(segments))
    lower[0], upper[-1] = -np.inf, np.inf
    s, offset = np.zeros(len(points)), np.zeros(len(points))
    direction = np.zeros((len(points), 2))
    step = max(1, 1_000_000 // len(segments))
    for i in range(0, len(points), step):
        p = points[i:i + step]
        relative = p[:, None, :] - starts[None, :, :]
        t = np.einsum("psj,sj->ps", relative, segments) / safe
        t = np.where(length2 > 0, np.clip(t, lower, upper), 0.0)
        feet = starts + t[..., None] * segments
        k = np.argmin(np.hypot(*(p[:, None, :] - feet).transpose(2, 0, 1)), axis=1)
        rows = np.arange(len(p))
        seg_len = np.sqrt(length2[k])
        unit = np.where(seg_len[:, None] > 0, segments[k] / np.where(seg_len > 0, seg_len, 1.0)[:, None],
                        np.array([1.0, 0.0]))
        delta = p - feet[rows, k]
        s[i:i + step] = lane.centre_arc[k] + t[rows, k] * seg_len
        offset[i:i + step] = unit[:, 0] * delta[:, 1] - unit[:, 1] * delta[:, 0]
        direction[i:i + step] = unit
    fractions = np.clip(s / lane.length, 0.0, 1.0) if lane.length > 0 else np.zeros(len(points))
    width = np.hypot(*(resample_polyline(lane.left_boundary, fractions)
                       - resample_polyline(lane.right_boundary, fractions)).T)
    return s, offset, width, direction


def _travelled(rows: _Rows) -> np.ndarray:
    """(R,) path length (m) of each track since its first row."""
    steps = np.zeros(len(rows.track))
    steps[1:] = np.hypot(*np.diff(rows.position, axis=0).T)
    steps[rows.starts] = 0.0
    total = np.cumsum(steps)
    sizes = np.diff(np.append(rows.starts, len(rows.track)))
    return total - np.repeat(total[rows.starts], sizes)


def _lane_changes(rows: _Rows, lanes: list[Lane], first_lane: np.ndarray) -> np.ndarray:
    """(R,) 1 where the first lanelet changes to one that does not continue the previous one."""
    change = np.zeros(len(rows.track), dtype=np.int64)
    if len(rows.track) < 2:
        return change
    index = {lane.id: k for k, lane in enumerate(lanes)}
    width = max(len(lanes), 1)
    continuing = np.array(sorted({a * width + index[b] for a, lane in enumerate(lanes)
                                  for b in (*lane.successors, *lane.predecessors)}), dtype=np.int64)
    previous, current = first_lane[:-1], first_lane[1:]
    moved = (previous >= 0) & (current >= 0) & (previous != current)
    moved &= ~np.isin(previous * width + current, continuing)
    moved[rows.starts[1:] - 1] = False
    change[1:] = moved
    return change


_SAME, _LEFT, _RIGHT = 1, 2, 3


def _relations(lanes: list[Lane]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, code) lane index triples sorted by a: lane b is in lane a's same / left / right lane group
    (the lane or its left / right neighbour, with their successors and predecessors; same before left before
    right when a lane falls in several groups)."""
    index = {lane.id: k for k, lane in enumerate(lanes)}
    codes: dict[tuple[int, int], int] = {}

    def group(lane_id: int | None) -> list[int]:
        if lane_id is None:
            return []
        lane = lanes[index[lane_id]]
        return [index[lane_id], *(index[i] for i in (*lane.successors, *lane.predecessors))]

    for a, lane in enumerate(lanes):
        for code, members in ((_SAME, group(lane.id)), (_LEFT, group(lane.left_id)), (_RIGHT, group(lane.right_id))):
            for b in members:
                codes.setdefault((a, b), code)
    pairs = sorted(codes)
    a = np.array([p[0] for p in pairs], dtype=np.int64)
    b = np.array([p[1] for p in pairs], dtype=np.int64)
    return a, b, np.array([codes[p] for p in pairs], dtype=np.int64)


def _expand(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts (N,): the owner index and the 0-based position within the owner of every expanded item."""
    owner = np.repeat(np.arange(len(counts)), counts)
    return owner, np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)


def _related_pairs(rows: _Rows, lanes: list[Lane], first_lane: np.ndarray, chunk: int = 100_000):
    """Yield (a, b, code) row pairs of different vehicles in the same frame whose first lanelets are related (see
    ``_relations``), in chunks of whole a's, grouped by ascending a."""
    width = len(lanes)
    rel_a, rel_b, rel_code = _relations(lanes)
    rel_start = np.searchsorted(rel_a, np.arange(width))
    rel_count = np.searchsorted(rel_a, np.arange(width), side="right") - rel_start
    on_lane = np.flatnonzero(first_lane >= 0)
    group_key = rows.frame[on_lane] * width + first_lane[on_lane]
    order = np.argsort(group_key, kind="stable")
    keys, group_start, group_count = np.unique(group_key[order], return_index=True, return_counts=True)
    members = on_lane[order]
    for first in range(0, len(on_lane), chunk):
        a_rows = on_lane[first:first + chunk]
        lane_a = first_lane[a_rows]
        owner, position = _expand(rel_count[lane_a])
        relation = rel_start[lane_a][owner] + position
        a_rows = a_rows[owner]
        wanted = rows.frame[a_rows] * width + rel_b[relation]
        slot = np.minimum(np.searchsorted(keys, wanted), len(keys) - 1)
        found = keys[slot] == wanted
        a_rows, relation, slot = a_rows[found], relation[found], slot[found]
        owner, position = _expand(group_count[slot])
        a = a_rows[owner]
        b = members[group_start[slot][owner] + position]
        code = rel_code[relation][owner]
        different = a != b
        yield a[different], b[different], code[different]


def _nearest(a: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Positions of the smallest key of each run of equal ``a`` (first on ties); ``a`` is grouped."""
    if not len(a):
        return np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.concatenate([[True], a[1:] != a[:-1]]))
    segment = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, len(a))))
    hits = np.flatnonzero(key == np.minimum.reduceat(key, starts)[segment])
    return hits[np.unique(segment[hits], return_index=True)[1]]


def _surroundings(rows: _Rows, lanes: list[Lane], first_lane: np.ndarray, direction: np.ndarray) -> dict:
    count = len(rows.track)
    ids = {name: np.full(count, NO_VEHICLE, dtype=np.int64) for name in _EXID_ID_COLUMNS}
    gap = np.full(count, np.nan)
    beside: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {"leftAlongsideId": ([], []),
                                                                   "rightAlongsideId": ([], [])}
    speed = np.hypot(*rows.velocity.T)
    for a, b, code in (_related_pairs(rows, lanes, first_lane) if lanes else ()):
        d = np.einsum("ij,ij->i", rows.position[b] - rows.position[a], direction[a])
        reach = 0.5 * (rows.length[a] + rows.length[b])
        same, left, right = code == _SAME, code == _LEFT, code == _RIGHT
        selections = (("leadId", same & (d > 0), d), ("rearId", same & (d < 0), -d),
                      ("leftLeadId", left & (d >= reach), d), ("leftRearId", left & (d <= -reach), -d),
                      ("rightLeadId", right & (d >= reach), d), ("rightRearId", right & (d <= -reach), -d))
        for name, chosen, distance in selections:
            pairs = np.flatnonzero(chosen)[_nearest(a[chosen], distance[chosen])]
            ids[name][a[pairs]] = rows.track[b[pairs]]
            if name == "leadId":
                gap[a[pairs]] = np.maximum(d[pairs] - reach[pairs], 0.0)
        for name, side in (("leftAlongsideId", left), ("rightAlongsideId", right)):
            overlapping = side & (np.abs(d) < reach)
            beside[name][0].append(a[overlapping])
            beside[name][1].append(b[overlapping])
    lead_rows = np.flatnonzero(ids["leadId"] != NO_VEHICLE)
    lead_index = _row_of(rows, ids["leadId"][lead_rows], rows.frame[lead_rows])
    dhw = np.full(count, float(NO_VEHICLE))
    thw = np.full(count, float(NO_VEHICLE))
    ttc = np.full(count, float(NO_VEHICLE))
    dv = np.full(count, NO_LEAD_DV)
    dhw[lead_rows] = gap[lead_rows]
    dv[lead_rows] = speed[lead_rows] - speed[lead_index]
    moving = lead_rows[speed[lead_rows] > 0]
    thw[moving] = dhw[moving] / speed[moving]
    closing = lead_rows[dv[lead_rows] > 0]
    ttc[closing] = dhw[closing] / dv[closing]
    columns = {"leadDHW": _fixed(dhw), "leadTHW": _fixed(thw), "leadTTC": _fixed(ttc), "leadDV": _fixed(dv)}
    for name in ("leadId", "rearId", "leftLeadId", "leftRearId"):
        columns[name] = _integers(ids[name])
    columns["leftAlongsideId"] = _alongside(rows, *beside["leftAlongsideId"])
    for name in ("rightLeadId", "rightRearId"):
        columns[name] = _integers(ids[name])
    columns["rightAlongsideId"] = _alongside(rows, *beside["rightAlongsideId"])
    return columns


def _row_of(rows: _Rows, track_ids: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Row of each (track id, frame) pair (all present)."""
    order = np.argsort(rows.track, kind="stable")
    track_first = np.searchsorted(rows.track[order], track_ids)
    start = order[track_first]
    return start + (frames - rows.frame[start])


def _alongside(rows: _Rows, a_parts: list[np.ndarray], b_parts: list[np.ndarray]) -> pa.Array:
    a = np.concatenate(a_parts) if a_parts else np.zeros(0, dtype=np.int64)
    b = np.concatenate(b_parts) if b_parts else np.zeros(0, dtype=np.int64)
    others = rows.track[b]
    order = np.lexsort((others, a))
    offsets = np.concatenate([[0], np.cumsum(np.bincount(a, minlength=len(rows.track)))]).astype(np.int64)
    return _joined(offsets, _integers(others[order]))
