"""inD / rounD / exiD / uniD reading and writing: round trips, exiD lane columns, inference, discovery, bad files."""

from __future__ import annotations

import hashlib
import logging
import math
import struct
import tempfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from simcars.replay.errors import ConfigError, RecordingFormatError
from simcars.replay.files import RecordingFiles
from simcars.replay.levelx import ListColumn, find_lanelet2_map, read_levelx, read_levelx_tables, write_levelx
from simcars.replay.levelx import reader as levelx_reader
from simcars.replay.levelx import writer as levelx_writer
from simcars.replay.levelx.columns import EXID_COLUMNS, TRACKS_COMMON
from simcars.replay.recording import Recording, RecordingMeta, Track
from simcars.replay.roadmap import Lane, RoadMap

ORIGIN = (295_000.0, 5_629_000.0)
TOLERANCE = 0.5e-5 + 1e-9  # half the last written decimal
CLASSES = {"ind": ["car", "truck_bus", "bicycle", "pedestrian"],
           "round": ["car", "van", "truck", "trailer", "bus", "motorcycle", "bicycle", "pedestrian"],
           "exid": ["car", "van", "truck"],
           "unid": ["car", "truck", "bus", "van", "motorcycle", "bicycle", "pedestrian", "animal"]}
VRUS = {"pedestrian", "bicycle", "motorcycle", "animal"}


def line(y: float, x0: float, x1: float) -> np.ndarray:
    x = np.linspace(x0, x1, 3)
    return np.column_stack([x, np.full_like(x, y)])


def small_map() -> RoadMap:
    """Two lanes towards +x in two successive 100 m lanelets: 1 (right) / 2 (left), then 3 / 4."""
    return RoadMap([
        Lane(1, line(0.0, 0, 100), line(-3.5, 0, 100), left_id=2, change_left=True, successors=(3,),
             speed_limit=100 / 3.6, kind="highway"),
        Lane(2, line(3.5, 0, 100), line(0.0, 0, 100), right_id=1, change_right=True, successors=(4,),
             speed_limit=100 / 3.6, kind="highway"),
        Lane(3, line(0.0, 100, 200), line(-3.5, 100, 200), left_id=4, change_left=True, predecessors=(1,),
             speed_limit=100 / 3.6, kind="highway"),
        Lane(4, line(3.5, 100, 200), line(0.0, 100, 200), right_id=3, change_right=True, predecessors=(2,),
             speed_limit=100 / 3.6, kind="highway"),
    ])


MAP = small_map()


def moving_track(track_id: int, x: float, y: float, speed: float, frames: int = 10, first: int = 0,
                 lane: int = 0, length: float = 4.5, cls: str = "car") -> Track:
    t = np.arange(frames)
    position = np.column_stack([x + speed * 0.04 * t, np.full(frames, y)])
    return Track(track_id, first + t, position, np.zeros(frames), np.column_stack([np.full(frames, speed),
                 np.zeros(frames)]), np.zeros((frames, 2)), length, 0.0 if cls in VRUS else 1.8, cls,
                 lane_ids=np.full(frames, lane))


def recording(dataset: str, tracks, road_map: RoadMap = MAP, location: int = 3, recording_id: int = 7,
              attributes=None) -> Recording:
    meta = RecordingMeta(dataset, recording_id, location, 25.0, 100 / 3.6, 0, ORIGIN, attributes or {})
    return Recording(meta, tracks, road_map)


def digest(directory: Path) -> dict[str, str]:
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.rglob("*")) if p.is_file()}


# ------------------------------------------------------------------------------------------------ round trip


@st.composite
def recordings(draw) -> Recording:
    dataset = draw(st.sampled_from(["ind", "exid", "round", "unid"]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    tracks = []
    for track_id in draw(st.lists(st.integers(1, 500), min_size=1, max_size=5, unique=True)):
        frames = draw(st.integers(1, 30))
        first = draw(st.integers(0, 20))
        cls = draw(st.sampled_from(CLASSES[dataset]))
        start = np.array([rng.uniform(-20, 220), rng.uniform(-6, 6)])
        position = start + np.cumsum(rng.normal(0, 0.8, (frames, 2)), axis=0)
        heading = rng.uniform(0, 2 * math.pi) + np.cumsum(rng.normal(0, 0.3, frames))
        size = (0.0, 0.0) if cls in VRUS else (rng.uniform(2, 16), rng.uniform(1, 2.6))
        lanes = np.zeros(frames, dtype=np.int64)
        if dataset == "exid":
            lanes = rng.choice(MAP.lane_ids, size=frames)[np.minimum(np.arange(frames) // 7, frames - 1)]
        tracks.append(Track(track_id, first + np.arange(frames), position, heading,
                            rng.uniform(-35, 35, (frames, 2)), rng.uniform(-6, 6, (frames, 2)), size[0], size[1],
                            cls, lane_ids=lanes))
    limit = draw(st.sampled_from([math.nan, 50 / 3.6, 27.5]))
    meta = RecordingMeta(dataset, draw(st.integers(0, 99)), draw(st.integers(0, 6)), 25.0, limit, 0, ORIGIN)
    return Recording(meta, tracks, MAP)


def assert_same_recording(actual: Recording, expected: Recording) -> None:
    for field in ("dataset", "recording_id", "location_id", "frame_rate", "first_frame", "utm_origin"):
        assert getattr(actual.meta, field) == getattr(expected.meta, field)
    assert (math.isnan(actual.meta.speed_limit) and math.isnan(expected.meta.speed_limit)) or \
        actual.meta.speed_limit == expected.meta.speed_limit
    assert actual.track_ids == expected.track_ids
    for track_id, e in expected.tracks.items():
        a = actual.track(track_id)
        assert np.array_equal(a.frames, e.frames)
        for name in ("position", "velocity", "acceleration"):
            assert np.abs(getattr(a, name) - getattr(e, name)).max() <= TOLERANCE * (1 + 1e-6), name
        turned = np.angle(np.exp(1j * (a.heading - e.heading)))
        assert np.abs(turned).max() <= math.radians(TOLERANCE) + 1e-12
        assert 0 <= a.heading[0] < 2 * math.pi
        assert np.allclose(np.diff(a.heading), np.diff(e.heading), atol=1e-6)
        assert abs(a.length - e.length) <= TOLERANCE and abs(a.width - e.width) <= TOLERANCE
        assert a.vehicle_class == e.vehicle_class and a.driving_direction == 0
        assert np.array_equal(a.lane_ids, e.lane_ids)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(recordings())
def test_write_then_read_reproduces_the_recording_and_rewrites_byte_identically(original):
    with tempfile.TemporaryDirectory() as first, tempfile.TemporaryDirectory() as second:
        files = write_levelx(original, first, map_path="auto")
        back = read_levelx(first, original.meta.recording_id, dataset=original.meta.dataset)
        assert_same_recording(back, original)
        assert back.road_map.lane_ids == MAP.lane_ids
        assert back.source == str(files.tracks)
        write_levelx(back, second, map_path="auto")
        assert digest(Path(first)) == digest(Path(second))


def test_vru_sizes_stay_zero_and_headings_unwrap_across_north(tmp_path):
    turning = Track(5, np.arange(6), np.zeros((6, 2)), np.linspace(-0.2, 0.3, 6), np.zeros((6, 2)),
                    np.zeros((6, 2)), 0.0, 0.0, "pedestrian")
    write_levelx(recording("ind", [turning]), tmp_path)
    rows = (tmp_path / "07_tracks.csv").read_text().splitlines()
    assert rows[1].split(",")[6] == "348.54084" and rows[-1].split(",")[6] == "17.18873"
    back = read_levelx(tmp_path, 7).track(5)
    assert back.length == 0.0 and back.width == 0.0
    assert np.allclose(back.heading, np.linspace(-0.2, 0.3, 6) + 2 * math.pi, atol=1e-6)


def test_written_files_have_the_released_column_orders(tmp_path):
    write_levelx(recording("exid", [moving_track(1, 10, -1.75, 20)]), tmp_path)
    header = (tmp_path / "07_tracks.csv").read_text().splitlines()[0].split(",")
    assert header == [c.name for c in TRACKS_COMMON + EXID_COLUMNS]
    assert header[17:20] == ["traveledDistance", "latLaneCenterOffset", "laneWidth"]
    meta_header = (tmp_path / "07_recordingMeta.csv").read_text().splitlines()[0]
    assert meta_header == ("recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,"
                           "numVehicles,numVrus,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter")
    assert (tmp_path / "07_tracksMeta.csv").read_text().splitlines()[0] == \
        "recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class"
    write_levelx(recording("ind", [moving_track(1, 10, -1.75, 20)]), tmp_path, stem="x")
    assert "numVRUs" in (tmp_path / "x_recordingMeta.csv").read_text()


def test_placeholder_background_is_a_valid_png(tmp_path):
    write_levelx(recording("round", [moving_track(1, 0, 0, 1)]), tmp_path)
    data = (tmp_path / "07_background.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    offset, chunks = 8, {}
    while offset < len(data):
        (size,) = struct.unpack(">I", data[offset:offset + 4])
        kind, body = data[offset + 4:offset + 8], data[offset + 8:offset + 8 + size]
        assert struct.unpack(">I", data[offset + 8 + size:offset + 12 + size])[0] == zlib.crc32(kind + body)
        chunks[kind] = body
        offset += 12 + size
    assert struct.unpack(">II", chunks[b"IHDR"][:8]) == (1, 1)
    assert zlib.decompress(chunks[b"IDAT"]) == b"\x00\x80"


def test_recording_meta_counts_and_attributes(tmp_path):
    rec = recording("ind", [moving_track(1, 0, 0, 1, frames=5, first=3), moving_track(2, 0, 0, 1, cls="bicycle")],
                    attributes={"weekday": "tuesday", "startTime": 17, "orthoPxToMeter": 0.0081, "note": "a,b"})
    write_levelx(rec, tmp_path)
    meta = read_levelx_tables(RecordingFiles.from_stem(tmp_path, "07")).recording_meta
    assert meta["numTracks"] == 2 and meta["numVehicles"] == 1 and meta["numVRUs"] == 1
    assert meta["duration"] == pytest.approx(10 / 25) and meta["weekday"] == "tuesday"
    assert meta["startTime"] == 17 and meta["orthoPxToMeter"] == 0.0081 and meta["note"] == "a,b"
    assert meta["speedLimit"] == pytest.approx(100 / 3.6)


# ------------------------------------------------------------------------------------------------ exiD columns


def test_exid_lane_and_neighbour_columns(tmp_path):
    tracks = [
        moving_track(1, 50.0, -1.75, 20.0, lane=1),      # ego, right lane
        moving_track(2, 70.0, -1.75, 15.0, lane=1),      # its lead, 20 m ahead
        moving_track(3, 20.0, -1.75, 25.0, lane=1),      # its rear
        moving_track(4, 52.0, 1.75, 20.0, lane=2),       # alongside on the left
        moving_track(5, 120.0, 1.75, 30.0, lane=4),      # left lead, in the successor of the left lane
        moving_track(6, 300.0, 1.75, 30.0, lane=0),      # off the map
    ]
    write_levelx(recording("exid", tracks), tmp_path)
    t = read_levelx_tables(RecordingFiles.from_stem(tmp_path, "07")).tracks
    ego = np.flatnonzero(t["trackId"] == 1)[0]
    assert t["laneletId"][ego].tolist() == [1]
    assert t["lonLaneletPos"][ego].tolist() == [50.0] and t["laneletLength"][ego].tolist() == [100.0]
    assert t["laneWidth"][ego].tolist() == [3.5] and t["latLaneCenterOffset"][ego].tolist() == [0.0]
    assert (t["leadId"][ego], t["rearId"][ego]) == (2, 3)
    assert t["leadDHW"][ego] == pytest.approx(20 - 4.5)
    assert t["leadTHW"][ego] == pytest.approx(15.5 / 20) and t["leadDV"][ego] == pytest.approx(5.0)
    assert t["leadTTC"][ego] == pytest.approx(15.5 / 5)
    assert t["leftAlongsideId"][ego].tolist() == [4]
    assert (t["leftLeadId"][ego], t["leftRearId"][ego], t["rightLeadId"][ego]) == (5, -1, -1)
    assert t["rightAlongsideId"][ego].tolist() == []
    lead = np.flatnonzero(t["trackId"] == 2)[0]
    assert (t["leadId"][lead], t["leadDHW"][lead], t["leadDV"][lead], t["leadTTC"][lead]) == (-1, -1, -1000, -1)
    off = np.flatnonzero(t["trackId"] == 6)[0]
    assert t["laneletId"][off].tolist() == [] and t["leftLeadId"][off] == -1
    assert t["rightAlongsideId"][np.flatnonzero(t["trackId"] == 4)[0]].tolist() == [1]
    assert t["traveledDistance"][ego + 9] == pytest.approx(9 * 0.8)


def test_exid_lane_change_flag_and_boundary_points(tmp_path):
    frames = 8
    x = np.linspace(90.0, 104.0, frames)
    y = np.array([-1.75, -1.75, -1.75, -0.5, 0.0, 0.5, 1.75, 1.75])
    lanes = np.array([1, 1, 1, 1, 1, 2, 2, 4])  # 1 → 2 is a change, 2 → 4 a continuation
    track = Track(1, np.arange(frames), np.column_stack([x, y]), np.zeros(frames), np.zeros((frames, 2)),
                  np.zeros((frames, 2)), 4.5, 1.8, "car", lane_ids=lanes)
    write_levelx(recording("exid", [track]), tmp_path)
    t = read_levelx_tables(RecordingFiles.from_stem(tmp_path, "07")).tracks
    assert t["laneChange"].tolist() == [0, 0, 0, 0, 0, 1, 0, 0]
    assert t["laneletId"][4].tolist() == [1, 2]  # on the marking: both lanelets, the track's own first
    assert t["latLaneCenterOffset"][4].tolist() == [1.75, -1.75]
    assert t["laneletId"].first(0).tolist() == lanes.tolist()


def test_list_column_access():
    column = levelx_reader._parse_lists(Path("x.csv"), "laneletId",
                                        np.array(["1;2", "", " 3 ", "4;;"], dtype=object), "int")
    assert isinstance(column, ListColumn) and len(column) == 4
    assert column.counts.tolist() == [2, 0, 1, 1] and column[0].tolist() == [1, 2]
    assert column.first(0).tolist() == [1, 0, 3, 4]


# ------------------------------------------------------------------------------------------------ inference, maps


def write_in(directory: Path, rec: Recording, **kwargs) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    write_levelx(rec, directory, **kwargs)
    return directory


@pytest.mark.parametrize("dataset, classes, folder, location, expected", [
    ("exid", ["car"], "data", 3, "exid"),
    ("ind", ["car"], "data", 3, "ind"),
    ("round", ["truck_bus"], "data", 3, "ind"),
    ("round", ["car", "animal"], "data", 0, "unid"),
    ("unid", ["car"], "uniD-dataset-v1.1/data", 0, "unid"),
    ("unid", ["car"], "rounD_v1/data", 0, "round"),
    ("unid", ["car"], "background/data", 2, "round"),
])
def test_dataset_inference(dataset, classes, folder, location, expected, tmp_path_factory, caplog):
    tracks = [moving_track(k + 1, 0, 0, 1, cls=c) for k, c in enumerate(classes)]
    directory = write_in(tmp_path_factory.mktemp("plain") / folder, recording(dataset, tracks, location=location))
    with caplog.at_level(logging.WARNING, logger="simcars.replay.levelx"):
        assert read_levelx_tables(RecordingFiles.from_stem(directory, "07")).dataset == expected
    assert "cannot be told apart" not in caplog.text


def test_ambiguous_round_or_unid_is_read_as_round_with_a_warning(tmp_path_factory, caplog):
    directory = write_in(tmp_path_factory.mktemp("plain") / "ground" / "data",
                         recording("unid", [moving_track(1, 0, 0, 1)], location=0))
    with caplog.at_level(logging.WARNING, logger="simcars.replay.levelx"):
        assert read_levelx(directory, 7).meta.dataset == "round"
    assert "cannot be told apart" in caplog.text
    assert read_levelx(directory, 7, dataset="unid").meta.dataset == "unid"
    with pytest.raises(ConfigError, match="dataset"):
        read_levelx(directory, 7, dataset="highd")


def test_map_discovery(tmp_path, caplog):
    rec = recording("ind", [moving_track(1, 10, -1.75, 5)])
    data = write_in(tmp_path / "inD" / "data", rec)
    with caplog.at_level(logging.WARNING, logger="simcars.replay.levelx"):
        assert len(read_levelx(data, 7).road_map) == 0
    assert "no Lanelet2 map for location 3" in caplog.text
    maps = tmp_path / "inD" / "maps" / "lanelets" / "03_heckstrasse"
    maps.mkdir(parents=True)
    from simcars.replay.lanelet2 import write_lanelet2
    write_lanelet2(MAP, maps / "location3.osm", ORIGIN)
    write_lanelet2(MAP, maps / "location30.osm", ORIGIN)
    write_lanelet2(MAP, data / "13_other.osm", ORIGIN)
    assert find_lanelet2_map(data, 3) == (maps / "location3.osm").resolve()
    assert read_levelx(data, 7).road_map.lane_ids == MAP.lane_ids
    write_lanelet2(MAP, data / "03_again.osm", ORIGIN)
    with pytest.raises(ConfigError, match="several Lanelet2 maps") as raised:
        read_levelx(data, 7)
    assert "03_again.osm" in str(raised.value) and "location3.osm" in str(raised.value)
    assert len(read_levelx(data, 7, map_path=maps / "location30.osm").road_map) == 4


def test_explicit_map_path_and_auto_map(tmp_path):
    rec = recording("exid", [moving_track(1, 10, -1.75, 5, lane=1)])
    write_levelx(rec, tmp_path, map_path=tmp_path / "elsewhere" / "site.osm")
    assert (tmp_path / "elsewhere" / "site.osm").is_file() and not (tmp_path / "maps").exists()
    assert len(read_levelx(tmp_path, 7).road_map) == 0
    assert read_levelx(tmp_path, 7, map_path=tmp_path / "elsewhere" / "site.osm").road_map.lane_ids == MAP.lane_ids


# ------------------------------------------------------------------------------------------------ bad files


def valid_files(tmp_path: Path, dataset: str = "exid") -> RecordingFiles:
    tracks = [moving_track(1, 10, -1.75, 20, frames=5, lane=1), moving_track(2, 40, -1.75, 20, frames=4, lane=1),
              moving_track(3, 30, 1.75, 20, frames=3, lane=2)]
    write_levelx(recording(dataset, tracks), tmp_path)
    return RecordingFiles.from_stem(tmp_path, "07")


def edit(path: Path, change) -> None:
    """Apply ``change(rows)`` to the CSV's rows (lists of cells, header first) and write it back."""
    rows = [line.split(",") for line in path.read_text().splitlines()]
    changed = change(rows)
    rows = rows if changed is None else changed
    path.write_text("\n".join(",".join(r) for r in rows) + "\n")


def set_cell(path: Path, row: int, column: str, value: str) -> None:
    def change(rows):
        rows[row][rows[0].index(column)] = value
    edit(path, change)


def drop_column(path: Path, column: str) -> None:
    def change(rows):
        k = rows[0].index(column)
        return [r[:k] + r[k + 1:] for r in rows]
    edit(path, change)


def copy_row(source: int, target: int):
    def change(rows):
        rows.insert(target, list(rows[source]))
    return change


TRACKS, META, RECORDING = "tracks", "tracks_meta", "recording_meta"


@pytest.mark.parametrize("damaged, damage, reported, column, row, words", [
    (TRACKS, lambda p: drop_column(p, "yVelocity"), TRACKS, "yVelocity", None, "missing column"),
    (TRACKS, lambda p: set_cell(p, 3, "xCenter", "nan"), TRACKS, "xCenter", 3, "not finite"),
    (TRACKS, lambda p: set_cell(p, 2, "heading", "abc"), TRACKS, "heading", 2, "'abc'"),
    (TRACKS, lambda p: set_cell(p, 2, "frame", "1.5"), TRACKS, "frame", 2, "not an integer"),
    (TRACKS, lambda p: edit(p, copy_row(2, 3)), TRACKS, "frame", 3, "duplicate frame 1 of track 1"),
    (TRACKS, lambda p: edit(p, lambda rows: rows.remove(rows[3])), TRACKS, "frame", 3, "gap in track 1"),
    (TRACKS, lambda p: edit(p, lambda rows: rows.append(rows.pop(1))), TRACKS, "trackId", 12, "not contiguous"),
    (TRACKS, lambda p: set_cell(p, 4, "trackLifetime", "7"), TRACKS, "trackLifetime", 4, "expected frame"),
    (TRACKS, lambda p: set_cell(p, 1, "recordingId", "8"), TRACKS, "recordingId", 1, "differs"),
    (TRACKS, lambda p: set_cell(p, 2, "width", "-1"), TRACKS, "width", 2, "negative"),
    (TRACKS, lambda p: set_cell(p, 2, "length", "31"), TRACKS, "length", 2, "a size of at most 30 m"),
    (TRACKS, lambda p: set_cell(p, 3, "xCenter", "2e6"), TRACKS, "xCenter", 3, "|value| <= 1e+06 m"),
    (TRACKS, lambda p: set_cell(p, 3, "yCenter", "-1000001"), TRACKS, "yCenter", 3, "|value| <= 1e+06 m"),
    (TRACKS, lambda p: set_cell(p, 2, "xVelocity", "-151"), TRACKS, "xVelocity", 2, "|value| <= 150 m/s"),
    (TRACKS, lambda p: set_cell(p, 2, "lonVelocity", "400"), TRACKS, "lonVelocity", 2, "|value| <= 150 m/s"),
    (META, lambda p: set_cell(p, 1, "width", "40"), META, "width", 1, "a size of at most 30 m"),
    (TRACKS, lambda p: set_cell(p, 2, "laneletId", "1;x"), TRACKS, "laneletId", 2, "'1;x'"),
    (TRACKS, lambda p: set_cell(p, 2, "laneletId", "0x1F"), TRACKS, "laneletId", 2, "'0x1F'"),
    (TRACKS, lambda p: set_cell(p, 2, "trackId", "0x1"), TRACKS, "trackId", 2, "'0x1' is not an integer"),
    (TRACKS, lambda p: set_cell(p, 2, "laneWidth", "3.5;3.5"), TRACKS, "laneWidth", 2, "laneletId has 1"),
    (TRACKS, lambda p: set_cell(p, 2, "leadId", "99"), TRACKS, "leadId", 2, "neither -1 nor a track id"),
    (TRACKS, lambda p: set_cell(p, 2, "leftAlongsideId", "3;98"), TRACKS, "leftAlongsideId", 2, "no track"),
    (TRACKS, lambda p: set_cell(p, 2, "laneChange", "2"), TRACKS, "laneChange", 2, "expected 0 or 1"),
    (META, lambda p: set_cell(p, 1, "trackId", "99"), TRACKS, "trackId", 1, "track 1 is not in 07_tracksMeta"),
    (META, lambda p: edit(p, lambda rows: rows.append(["7", "77", "0", "0", "1", "1", "1", "car"])), META,
     "trackId", 4, "track 77 has no rows"),
    (META, lambda p: set_cell(p, 2, "trackId", "1"), META, "trackId", 2, "appears twice"),
    (META, lambda p: set_cell(p, 1, "numFrames", "6"), META, "numFrames", 1, "expected finalFrame"),
    (META, lambda p: (set_cell(p, 1, "initialFrame", "1"), set_cell(p, 1, "numFrames", "4")), TRACKS, "frame", 1,
     "initialFrame 1"),
    (META, lambda p: (set_cell(p, 1, "finalFrame", "5"), set_cell(p, 1, "numFrames", "6")), META, "numFrames", 1,
     "has 5 rows"),
    (RECORDING, lambda p: edit(p, copy_row(1, 2)), RECORDING, None, None, "exactly one"),
    (RECORDING, lambda p: set_cell(p, 1, "xUtmOrigin", ""), RECORDING, "xUtmOrigin", 1, "empty value"),
    (RECORDING, lambda p: set_cell(p, 1, "frameRate", "0"), RECORDING, "frameRate", 1, "positive"),
])
def test_bad_files_name_file_column_and_row(damaged, damage, reported, column, row, words, tmp_path):
    files = valid_files(tmp_path)
    damage(getattr(files, damaged))
    with pytest.raises(RecordingFormatError) as raised:
        read_levelx(tmp_path, 7)
    error = raised.value
    assert (error.path, error.column, error.row) == (str(getattr(files, reported)), column, row)
    assert words in str(error) and Path(error.path).name in str(error)


def test_missing_file(tmp_path):
    files = valid_files(tmp_path, "ind")
    files.tracks_meta.unlink()
    with pytest.raises(RecordingFormatError, match="incomplete"):
        read_levelx(tmp_path, 7)
    with pytest.raises(RecordingFormatError, match="file not found"):
        read_levelx_tables(files)


def test_optional_opendrive_columns_are_kept_as_text(tmp_path):
    files = valid_files(tmp_path)
    edit(files.tracks, lambda rows: [r + (["odrRoadId"] if k == 0 else ["1-2"]) for k, r in enumerate(rows)])
    tables = read_levelx_tables(files)
    assert tables.tracks["odrRoadId"][0] == "1-2" and tables.dataset == "exid"


def test_readers_do_not_modify_inputs(tmp_path):
    write_levelx(recording("exid", [moving_track(1, 10, -1.75, 20, lane=1)]), tmp_path, map_path="auto")
    before = digest(tmp_path)
    read_levelx(tmp_path, 7)
    read_levelx_tables(RecordingFiles.from_stem(tmp_path, "07"))
    assert digest(tmp_path) == before


def test_failed_write_replaces_nothing_and_leaves_no_temporaries(tmp_path, monkeypatch):
    write_levelx(recording("exid", [moving_track(1, 10, -1.75, 20, lane=1)]), tmp_path, map_path="auto")
    before = digest(tmp_path)
    calls = []
    real = levelx_writer.write_csv

    def failing(path, table):
        calls.append(path)
        if len(calls) == 2:
            raise OSError("disk full")
        real(path, table)

    monkeypatch.setattr(levelx_writer, "write_csv", failing)
    with pytest.raises(OSError, match="disk full"):
        write_levelx(recording("exid", [moving_track(1, 50, 1.75, 30, lane=2)]), tmp_path, map_path="auto")
    assert digest(tmp_path) == before
    fresh = tmp_path / "fresh"
    calls.clear()
    with pytest.raises(OSError):
        write_levelx(recording("ind", [moving_track(1, 50, 1.75, 30)]), fresh, map_path="auto")
    assert [p for p in fresh.rglob("*") if p.is_file()] == []


def test_write_rejects_other_datasets_and_missing_origin(tmp_path):
    rec = recording("ind", [moving_track(1, 0, 0, 1)])
    with pytest.raises(ConfigError, match="write_levelx writes"):
        write_levelx(Recording(RecordingMeta("highd", 1, first_frame=1), [], MAP), tmp_path)
    with pytest.raises(ConfigError, match="UTM origin"):
        write_levelx(Recording(RecordingMeta("ind", 1), rec.tracks, MAP), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_malformed_list_cell_far_down_is_located(tmp_path):
    files = valid_files(tmp_path)
    set_cell(files.tracks, 11, "rightAlongsideId", "1;2.5")
    with pytest.raises(RecordingFormatError) as raised:
        read_levelx(tmp_path, 7)
    assert (raised.value.column, raised.value.row) == ("rightAlongsideId", 11)


def test_write_rejects_negative_frames(tmp_path):
    with pytest.raises(ConfigError, match="negative frames"):
        write_levelx(recording("ind", [moving_track(1, 0, 0, 1, first=-2)]), tmp_path)
