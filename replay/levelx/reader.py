"""Reading inD, rounD, exiD and uniD recordings (docs/datasets.md, inD, rounD, exiD and uniD): validated tables
(``read_levelx_tables``) and their Recording (``read_levelx``).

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

import logging
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ..errors import ConfigError, RecordingFormatError
from ..files import RecordingFiles, find_recording
from ..lanelet2 import read_lanelet2
from ..recording import Recording, RecordingMeta, Track
from ..roadmap import RoadMap
from ..tables import MAX_EXACT_INTEGER, Column, MetaValue, first_unparsable, read_header, read_table, run_starts
from .columns import (
    EXID_COLUMNS,
    EXID_LIST_COLUMNS,
    EXID_OPTIONAL,
    LEVELX_DATASETS,
    META_CORE,
    META_OPTIONAL,
    META_REQUIRED,
    TRACKS_COMMON,
    TRACKS_META_COLUMNS,
)
from .validation import meta_rows, validate_tables

__all__ = ["LevelXTables", "ListColumn", "find_lanelet2_map", "read_levelx", "read_levelx_tables",
           "recording_from_tables"]

logger = logging.getLogger(__name__)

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
    recording_meta: dict[str, MetaValue]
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
    trackLifetime that disagree with the rows; negative sizes or frames; physically impossible values (``tables``:
    sizes beyond 30 m, |xCenter|, |yCenter| beyond 1e6 m, speeds beyond 150 m/s); exiD neighbour ids that name no
    track.
    """
    if dataset is not None and dataset not in LEVELX_DATASETS:
        raise ConfigError(f"dataset must be one of {LEVELX_DATASETS}, got {dataset!r}")
    meta_header = read_header(files.recording_meta)
    known = {c.name for c in META_REQUIRED + META_OPTIONAL}
    meta_columns = META_REQUIRED + META_OPTIONAL + [Column(n, "str") for n in dict.fromkeys(meta_header)
                                                      if n not in known]
    meta_table = read_table(files.recording_meta, meta_columns)
    rows = len(meta_table["recordingId"])
    if rows != 1:
        raise RecordingFormatError(files.recording_meta, f"has {rows} data rows; expected exactly one")
    recording_meta = {name: _scalar(meta_table[name][0]) for name in dict.fromkeys(meta_header) if name in meta_table}
    if not float(recording_meta["frameRate"]) > 0:
        raise RecordingFormatError(files.recording_meta, f"value {recording_meta['frameRate']} is not a positive "
                                   "frame rate (Hz)", column="frameRate", row=1)
    for name, limit in (("latLocation", 90), ("lonLocation", 180)):
        if name in recording_meta and not abs(float(recording_meta[name])) <= limit:
            raise RecordingFormatError(files.recording_meta, f"value {recording_meta[name]} is not in "
                                       f"[-{limit}, {limit}] degrees", column=name, row=1)
    tracks_meta = read_table(files.tracks_meta, TRACKS_META_COLUMNS)
    tracks_header = read_header(files.tracks)
    if dataset is None:
        dataset = _infer_dataset(files, meta_header, tracks_header, tracks_meta["class"],
                                 int(recording_meta["locationId"]))
    exid = dataset == "exid"
    tracks: dict = read_table(files.tracks, TRACKS_COMMON + (EXID_COLUMNS + EXID_OPTIONAL if exid else []))
    if exid:
        for name, kind in EXID_LIST_COLUMNS.items():
            tracks[name] = _parse_lists(files.tracks, name, tracks[name], kind)
    validate_tables(files, dataset, recording_meta, tracks_meta, tracks)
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
        attributes={k: v for k, v in meta.items() if k not in META_CORE},
    )
    t = {name: column for name, column in tables.tracks.items() if isinstance(column, np.ndarray)}
    ids = t["trackId"]
    starts = run_starts(ids)
    ends = np.append(starts[1:], len(ids))
    meta_row = meta_rows(tables.tracks_meta["trackId"], ids[starts])
    position = np.column_stack([t["xCenter"], t["yCenter"]])
    velocity = np.column_stack([t["xVelocity"], t["yVelocity"]])
    acceleration = np.column_stack([t["xAcceleration"], t["yAcceleration"]])
    heading = np.radians(t["heading"])
    lanelets = tables.tracks.get("laneletId")
    lanes = lanelets.first(0) if isinstance(lanelets, ListColumn) else np.zeros(len(ids), dtype=np.int64)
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


def _scalar(value) -> MetaValue:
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
    expected = "integers" if kind == "int" else "finite numbers"
    try:  # decimal only: pyarrow's integer cast would take "0x1F" for 31
        values = pc.cast(tokens, pa.float64()).to_numpy()
        wrong = ~np.isfinite(values)
        if kind == "int":
            wrong |= (values != np.round(values)) | (np.abs(values) > MAX_EXACT_INTEGER)
        bad = int(np.flatnonzero(wrong)[0]) if wrong.any() else None
    except pa.ArrowInvalid:
        bad = first_unparsable(tokens)
    if bad is not None:
        row = int(rows[bad])
        raise RecordingFormatError(path, f"value {texts[row]!r} is not a ';'-separated list of {expected}",
                                   column=name, row=row + 1)
    if kind == "int":
        values = values.astype(np.int64)
    counts = np.bincount(rows, minlength=len(texts)) if len(texts) else np.zeros(0, dtype=np.int64)
    return ListColumn(values, np.concatenate([[0], np.cumsum(counts)]).astype(np.int64))
