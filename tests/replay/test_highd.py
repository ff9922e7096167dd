"""highD reading and writing: the reference scene, round trips, derived columns, bad input, atomic writes."""

from __future__ import annotations

import math
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference_data import REFERENCE as REFERENCE_ROOT

from simcars.replay import ConfigError, MapFormatError, RecordingFormatError, find_recording
from simcars.replay.highd import NEIGHBOUR_COLUMNS, read_highd, read_highd_tables, write_highd
from simcars.replay.highd import writer as highd_writer
from simcars.replay.highd_map import highd_markings, highd_road_map, lane_band_ids
from simcars.replay.recording import Recording, RecordingMeta, Track
from simcars.replay.roadmap import Lane, RoadMap

REFERENCE = REFERENCE_ROOT / "synthetic_scene"
SCENE = "scene-1-2_follows_1-2_independent"
UPPER = [7.5, 11.25, 15.0, 18.75]
LOWER = [20.25, 24.75, 28.5, 32.25]
#: Image-y centre (m) of each drivable lane of the UPPER / LOWER map.
LANE_Y = {2: 9.375, 3: 13.125, 4: 16.875, 6: 22.5, 7: 26.625, 8: 30.375}


def _track(track_id: int, direction: int, lane: int, x0: float, speed: float, frames: int = 10, first: int = 1,
           length: float = 4.5, width: float = 2.0, vehicle_class: str = "car") -> Track:
    """A constant-speed track in ``lane`` (y-up centre), starting at centre x ``x0`` (m), speed in m/s."""
    sign = 1.0 if direction == 2 else -1.0
    t = np.arange(frames) / 25.0
    position = np.column_stack([x0 + sign * speed * t, np.full(frames, -LANE_Y[lane])])
    velocity = np.column_stack([np.full(frames, sign * speed), np.zeros(frames)])
    return Track(track_id, np.arange(first, first + frames), position,
                 np.full(frames, 0.0 if direction == 2 else math.pi), velocity, np.zeros((frames, 2)),
                 length, width, vehicle_class, direction)


def _recording(tracks, recording_id: int = 1, dataset: str = "highd", road_map: RoadMap | None = None) -> Recording:
    meta = RecordingMeta(dataset, recording_id, location_id=2, frame_rate=25.0, speed_limit=math.nan, first_frame=1)
    return Recording(meta, tracks, road_map or highd_road_map(UPPER, LOWER))


def _small_recording() -> Recording:
    return _recording([_track(1, 2, 7, 100.0, 30.0), _track(2, 2, 7, 80.0, 32.0), _track(3, 1, 3, 300.0, 25.0)])


# ----------------------------------------------------------------------------------------- reference scene


@pytest.fixture(scope="module")
def reference_dir() -> Path:
    assert (REFERENCE / f"{SCENE}-tracks.csv").is_file(), f"reference scene missing at {REFERENCE}"
    return REFERENCE


def test_reference_scene_tracks_centres_and_headings(reference_dir):
    recording = read_highd(reference_dir, SCENE)
    assert recording.track_ids == (1, 2, 3, 4)
    car1 = recording.track(1)
    np.testing.assert_allclose(car1.position[0], [117.75 + 4.5 / 2, -(25.68 + 1.9 / 2)])
    assert (car1.length, car1.width, car1.vehicle_class, car1.driving_direction) == (4.5, 1.9, "car", 2)
    assert car1.frames[0] == 1 and len(car1) == 500
    for track_id in (1, 2, 3):
        assert np.abs(recording.track(track_id).heading).max() < 0.01
    car4 = recording.track(4)
    assert car4.driving_direction == 1
    assert np.abs(car4.heading - math.pi).max() < 0.01
    assert np.abs(np.diff(car4.heading)).max() < 0.1
    np.testing.assert_allclose(car4.velocity[0], [-25.0, -0.01])


def test_reference_scene_lanes_and_map(reference_dir):
    recording = read_highd(reference_dir, SCENE)
    # The file's laneId column is 0 (unknown), so lanes come from the bands of the box centres.
    assert {i: set(recording.track(i).lane_ids.tolist()) for i in recording.track_ids} == {
        1: {7}, 2: {7}, 3: {8}, 4: {3}}
    road_map = recording.road_map
    assert road_map.lane_ids == (2, 3, 4, 6, 7, 8)
    assert highd_markings(road_map) == (UPPER, LOWER)
    lane3 = road_map.lane(3)
    assert lane3.centre[-1, 0] < lane3.centre[0, 0]  # upper carriageway runs towards -x
    x_min, _, x_max, _ = road_map.bounds()
    assert x_min == -140.0 and x_max >= max(t.position[:, 0].max() for t in recording.tracks.values()) + 20
    meta = recording.meta
    assert (meta.dataset, meta.recording_id, meta.frame_rate, meta.first_frame) == ("highd", 1, 25.0, 1)
    assert math.isnan(meta.speed_limit)
    assert meta.attributes["upperLaneMarkings"] == "7.5;11.25;15.0;18.75"
    assert recording.source.endswith(SCENE)


def test_reference_tables_hold_present_columns_only(reference_dir):
    tables = read_highd_tables(find_recording(reference_dir, SCENE))
    assert tables.recording_meta == {"id": 1, "frameRate": 25.0, "upperLaneMarkings": "7.5;11.25;15.0;18.75",
                                     "lowerLaneMarkings": "20.25;24.75;28.5;32.25"}
    assert tables.tracks_meta["class"].tolist() == ["Car"] * 4
    assert "dhw" not in tables.tracks and tables.tracks["laneId"].tolist() == [0] * 2000
    assert not tables.tracks["x"].flags.writeable


# ------------------------------------------------------------------------------------------------ round trip


@st.composite
def highd_recordings(draw) -> Recording:
    """Small random highD recordings: 2-3 lanes per direction, 1-8 tracks with random size, speed, lane."""
    lane_width = draw(st.integers(350, 400)) / 100
    top = draw(st.integers(500, 1000)) / 100
    median = draw(st.integers(150, 600)) / 100
    upper = [round(top + k * lane_width, 2) for k in range(draw(st.integers(3, 4)))]
    lower = [round(upper[-1] + median + k * lane_width, 2) for k in range(draw(st.integers(3, 4)))]
    speed_limit = draw(st.sampled_from([math.nan, 27.78, 33.33]))
    road_map = highd_road_map(upper, lower, speed_limit=speed_limit)
    tracks = [draw(_tracks(track_id, upper, lower)) for track_id in range(1, draw(st.integers(1, 8)) + 1)]
    attributes = draw(st.sampled_from([{}, {"month": "10.2017", "weekDay": "Wed", "startTime": "13:45"}]))
    meta = RecordingMeta("highd", draw(st.integers(1, 60)), draw(st.integers(1, 6)), 25.0, speed_limit, 1,
                         attributes=attributes)
    return Recording(meta, tracks, road_map)


@st.composite
def _tracks(draw, track_id: int, upper: list[float], lower: list[float]) -> Track:
    direction = draw(st.sampled_from([1, 2]))
    markings = upper if direction == 1 else lower
    band = draw(st.integers(0, len(markings) - 2))
    frames = draw(st.integers(1, 30))
    first = draw(st.integers(1, 20))
    t = np.arange(frames) / 25.0
    slow = draw(st.booleans())
    # Speeds stay clear of the 0.5 m/s heading threshold so rounding cannot move a row across it.
    vx = draw(st.floats(0.0, 0.25)) if slow else draw(st.floats(1.0, 40.0))
    vy_amplitude = draw(st.floats(0.0, 0.25 if slow else 0.5))
    sign = 1.0 if direction == 2 else -1.0
    vy_up = vy_amplitude * np.cos(np.pi * np.arange(frames))      # alternating sign: exercises unwrapping
    velocity = np.column_stack([np.full(frames, sign * vx), vy_up])
    image_y = draw(st.floats(markings[band] + 0.02, markings[band + 1] - 0.02))
    drift = draw(st.floats(-1.5, 1.5))
    centre_y = np.clip(image_y + drift * t, markings[0], markings[-1])
    x0 = draw(st.floats(0.0, 200.0))  # a short stretch, so that vehicles often are neighbours
    position = np.column_stack([x0 + sign * vx * t, -centre_y])
    acceleration = np.column_stack([np.full(frames, draw(st.floats(-3.0, 3.0))),
                                    np.full(frames, draw(st.floats(-1.0, 1.0)))])
    return Track(track_id, np.arange(first, first + frames), position,
                 _expected_heading(velocity, direction), velocity, acceleration,
                 length=draw(st.integers(350, 1800)) / 100, width=draw(st.integers(160, 260)) / 100,
                 vehicle_class=draw(st.sampled_from(["car", "truck", "bus"])), driving_direction=direction)


def _expected_heading(velocity: np.ndarray, direction: int) -> np.ndarray:
    """The documented rule: atan2 of the y-up velocity, the direction's heading below 0.5 m/s, unwrapped, first
    value shifted into [-π/2, 3π/2)."""
    heading = np.arctan2(velocity[:, 1], velocity[:, 0])
    heading = np.where(np.hypot(*velocity.T) < 0.5, 0.0 if direction == 2 else math.pi, heading)
    heading = np.unwrap(heading)
    return heading - 2 * math.pi * math.floor((heading[0] + math.pi / 2) / (2 * math.pi))


def _brute_neighbours(rows: dict[str, np.ndarray], direction: np.ndarray) -> dict[str, np.ndarray]:
    """The neighbour columns by their definitions, row by row (the reference for the vectorised writer)."""
    forward = direction == 2
    rear = np.where(forward, rows["x"], -(rows["x"] + rows["width"]))
    front = np.where(forward, rows["x"] + rows["width"], -rows["x"])
    result = {name: np.zeros(len(rear), dtype=np.int64) for name in NEIGHBOUR_COLUMNS}
    for i in range(len(rear)):
        same = (rows["frame"] == rows["frame"][i]) & (direction == direction[i]) & (np.arange(len(rear)) != i)
        lane = rows["laneId"][i]
        left, right = (lane - 1, lane + 1) if forward[i] else (lane + 1, lane - 1)
        for names, target in ((("precedingId", None, "followingId"), lane),
                              (("leftPrecedingId", "leftAlongsideId", "leftFollowingId"), left),
                              (("rightPrecedingId", "rightAlongsideId", "rightFollowingId"), right)):
            candidates = np.flatnonzero(same & (rows["laneId"] == target))
            ahead = [j for j in candidates if rear[j] >= front[i]]
            beside = [j for j in candidates if rear[j] < front[i] and front[j] > rear[i]]
            behind = [j for j in candidates if front[j] <= rear[i]]
            preceding, alongside, following = names
            if ahead:
                result[preceding][i] = rows["id"][min(ahead, key=lambda j: (rear[j], j))]
            if alongside and beside:
                result[alongside][i] = rows["id"][max(beside, key=lambda j: (front[j], rear[j], j))]
            if behind:
                result[following][i] = rows["id"][max(behind, key=lambda j: (front[j], j))]
    return result


def _check_derived_columns(tables, road_map: RoadMap) -> None:
    rows, meta = tables.tracks, tables.tracks_meta
    direction = np.repeat(meta["drivingDirection"], meta["numFrames"])
    np.testing.assert_array_equal(rows["laneId"], lane_band_ids(road_map, rows["y"] + rows["height"] / 2))
    sign = np.where(direction == 2, 1.0, -1.0)
    assert np.all(sign * rows["xVelocity"] >= 0)
    brute = _brute_neighbours(rows, direction)
    for name, expected in brute.items():
        np.testing.assert_array_equal(rows[name], expected, err_msg=name)
    row_of = {(int(f), int(i)): k for k, (f, i) in enumerate(zip(rows["frame"], rows["id"]))}
    for k in range(len(rows["id"])):
        preceding = int(rows["precedingId"][k])
        if preceding == 0:
            assert rows["dhw"][k] == rows["thw"][k] == rows["ttc"][k] == rows["precedingXVelocity"][k] == 0
            continue
        j = row_of[(int(rows["frame"][k]), preceding)]
        assert rows["laneId"][j] == rows["laneId"][k]
        if direction[k] == 2:
            gap = rows["x"][j] - (rows["x"][k] + rows["width"][k])
        else:
            gap = rows["x"][k] - (rows["x"][j] + rows["width"][j])
        assert rows["dhw"][k] >= 0 and abs(rows["dhw"][k] - gap) < 1e-6
        assert rows["precedingXVelocity"][k] == rows["xVelocity"][j]
        speed = abs(rows["xVelocity"][k])
        if speed > 0:
            assert abs(rows["thw"][k] - rows["dhw"][k] / speed) <= 0.005 + 1e-9
    for k, track_id in enumerate(meta["id"]):
        part = rows["id"] == track_id
        dhw = rows["dhw"][part]
        assert meta["minDHW"][k] == (dhw[dhw > 0].min() if (dhw > 0).any() else -1)
        assert meta["numLaneChanges"][k] == np.count_nonzero(np.diff(rows["laneId"][part]))
        speed = np.abs(rows["xVelocity"][part])
        assert (meta["minXVelocity"][k], meta["maxXVelocity"][k]) == (speed.min(), speed.max())
        assert abs(meta["meanXVelocity"][k] - speed.mean()) <= 0.005 + 1e-9
    info = tables.recording_meta
    assert info["numVehicles"] == len(meta["id"])
    assert info["numCars"] + info["numTrucks"] <= info["numVehicles"]
    assert abs(info["totalDrivenDistance"] - meta["traveledDistance"].sum()) < 0.01


def _compare(original: Recording, read: Recording) -> None:
    assert read.track_ids == original.track_ids
    assert read.meta.recording_id == original.meta.recording_id
    assert read.meta.location_id == original.meta.location_id
    assert (math.isnan(read.meta.speed_limit) and math.isnan(original.meta.speed_limit)
            or read.meta.speed_limit == original.meta.speed_limit)
    assert highd_markings(read.road_map) == highd_markings(original.road_map)
    for track_id in original.track_ids:
        a, b = original.track(track_id), read.track(track_id)
        np.testing.assert_array_equal(a.frames, b.frames)
        assert np.abs(a.position - b.position).max() <= 0.005 + 1e-9
        assert np.abs(a.velocity - b.velocity).max() <= 0.005 + 1e-9
        assert np.abs(a.acceleration - b.acceleration).max() <= 0.005 + 1e-9
        speed = a.speed()
        tolerance = np.where(speed < 0.5, 1e-12, 0.0075 / np.maximum(speed, 1e-12))
        assert np.all(np.abs(a.heading - b.heading) <= tolerance)
        assert (a.length, a.width, a.vehicle_class, a.driving_direction) == (
            b.length, b.width, b.vehicle_class, b.driving_direction)
        np.testing.assert_array_equal(b.lane_ids, lane_band_ids(read.road_map, -b.position[:, 1]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(recording=highd_recordings())
def test_write_read_round_trip(tmp_path_factory, recording):
    first = tmp_path_factory.mktemp("first")
    files = write_highd(recording, first)
    read = read_highd(first, recording.meta.recording_id)
    _compare(recording, read)
    _check_derived_columns(read_highd_tables(files), read.road_map)
    second = tmp_path_factory.mktemp("second")
    again = write_highd(read, second)
    for a, b in zip(files.paths(), again.paths()):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_neighbours_follow_driver_relative_sides(tmp_path):
    """Lower carriageway (towards +x): left is laneId - 1; upper (towards -x): left is laneId + 1."""
    ego = _track(1, 2, 7, 100.0, 30.0)
    recording = _recording([
        ego,
        _track(2, 2, 7, 130.0, 28.0),              # same lane, ahead
        _track(3, 2, 6, 101.0, 30.0),              # left lane, overlapping
        _track(4, 2, 8, 150.0, 30.0),              # right lane, ahead
        _track(5, 2, 8, 60.0, 30.0),               # right lane, behind
        _track(6, 1, 3, 300.0, 25.0),              # upper ego
        _track(7, 1, 4, 280.0, 25.0),              # its left lane (towards the median), ahead in -x
    ])
    files = write_highd(recording, tmp_path)
    rows = read_highd_tables(files).tracks
    first = {int(i): k for k, i in reversed(list(enumerate(rows["id"])))}

    def at(track_id: int, name: str) -> int:
        return int(rows[name][first[track_id]])

    assert [at(1, n) for n in ("precedingId", "leftAlongsideId", "rightPrecedingId", "rightFollowingId")] == [
        2, 3, 4, 5]
    assert at(2, "followingId") == 1 and at(3, "rightAlongsideId") == 1
    assert at(6, "leftPrecedingId") == 7 and at(7, "rightFollowingId") == 6
    k = first[1]
    assert rows["dhw"][k] == pytest.approx((130.0 - 2.25) - (100.0 + 2.25))
    assert rows["ttc"][k] == pytest.approx(round(25.5 / 2.0, 2))
    assert rows["thw"][k] == pytest.approx(round(25.5 / 30.0, 2))


def test_touching_boxes_are_ahead_or_behind_not_alongside(tmp_path):
    """A box whose rear is exactly at the ego front is preceding (gap 0); one whose front is exactly at the ego
    rear is following; neither overlaps, so neither is alongside."""
    recording = _recording([
        _track(1, 2, 7, 100.0, 30.0, frames=1),   # ego box 97.75 .. 102.25
        _track(2, 2, 6, 104.5, 30.0, frames=1),   # left lane, rear at 102.25
        _track(3, 2, 8, 95.5, 30.0, frames=1),    # right lane, front at 97.75
        _track(4, 2, 7, 104.5, 30.0, frames=1),   # same lane, bumper to bumper
        _track(5, 2, 8, 106.75, 30.0, frames=1),  # right lane, further ahead (rear 104.5)
    ])
    rows = read_highd_tables(write_highd(recording, tmp_path)).tracks
    ego = {name: int(values[0]) for name, values in rows.items() if name.endswith("Id")}
    assert ego == {"precedingId": 4, "followingId": 0, "leftPrecedingId": 2, "leftAlongsideId": 0,
                   "leftFollowingId": 0, "rightPrecedingId": 5, "rightAlongsideId": 0, "rightFollowingId": 3,
                   "laneId": 7}
    assert (rows["dhw"][0], rows["thw"][0], rows["ttc"][0]) == (0.0, 0.0, 0.0)
    assert rows["followingId"][3] == 1


# -------------------------------------------------------------------------------------------------- names


@pytest.mark.parametrize("stem, query", [("5", 5), ("05", 5), ("05", "05"), ("7", "7")])
def test_n_and_nn_prefixes(tmp_path, stem, query):
    recording = _recording(_small_recording().tracks.values(), recording_id=int(stem))
    files = write_highd(recording, tmp_path, stem=stem)
    assert files.tracks.name == f"{stem}_tracks.csv"
    assert read_highd(tmp_path, query).track_ids == (1, 2, 3)


def test_default_stem_and_placeholder_image(tmp_path):
    files = write_highd(_recording(_small_recording().tracks.values(), recording_id=3), tmp_path)
    assert [p.name for p in files.paths()] == ["03_recordingMeta.csv", "03_tracksMeta.csv", "03_tracks.csv"]
    png = (tmp_path / "03_highway.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
    assert struct.unpack(">II", png[16:24]) == (1, 1)
    idat = png.index(b"IDAT")
    assert zlib.decompress(png[idat + 4: idat + 4 + struct.unpack(">I", png[idat - 4: idat])[0]]) == b"\x00\x80"
    (tmp_path / "03_highway.png").write_bytes(b"real image")
    write_highd(_recording(_small_recording().tracks.values(), recording_id=3), tmp_path)
    assert (tmp_path / "03_highway.png").read_bytes() == b"real image"


def test_scene_stem_uses_dash(tmp_path):
    files = write_highd(_small_recording(), tmp_path, stem="scene-1-2_follows_1-1_independent")
    assert files.tracks.name == "scene-1-2_follows_1-1_independent-tracks.csv"
    assert read_highd(tmp_path, "scene-1-2_follows_1-1_independent").track_ids == (1, 2, 3)


def test_column_order_matches_real_files(tmp_path):
    files = write_highd(_small_recording(), tmp_path)
    headers = [p.read_text().splitlines()[0] for p in files.paths()]
    assert headers == [
        "id,frameRate,locationId,speedLimit,month,weekDay,startTime,duration,totalDrivenDistance,totalDrivenTime,"
        "numVehicles,numCars,numTrucks,upperLaneMarkings,lowerLaneMarkings",
        "id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection,traveledDistance,minXVelocity,"
        "maxXVelocity,meanXVelocity,minDHW,minTHW,minTTC,numLaneChanges",
        "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,frontSightDistance,"
        "backSightDistance,dhw,thw,ttc,precedingXVelocity,precedingId,followingId,leftPrecedingId,leftAlongsideId,"
        "leftFollowingId,rightPrecedingId,rightAlongsideId,rightFollowingId,laneId",
    ]
    values = files.recording_meta.read_text().splitlines()[1].split(",")
    assert values[:8] == ["1", "25", "2", "-1", "9.2017", "Tue", "08:00", "0.4"]
    assert values[-2:] == ["7.5;11.25;15.0;18.75", "20.25;24.75;28.5;32.25"]
    assert files.tracks_meta.read_text().splitlines()[1].split(",")[:8] == [
        "1", "4.5", "2", "1", "10", "10", "Car", "2"]


# --------------------------------------------------------------------------------------------- bad input


@pytest.fixture()
def written(tmp_path):
    """A complete recording (all columns) in tmp_path, as 01_*.csv."""
    return write_highd(_small_recording(), tmp_path)


def _edit(path: Path, edit) -> None:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(edit(lines)) + "\n")


def _set_cell(path: Path, row: int, column: str, value: str) -> None:
    def edit(lines):
        index = lines[0].split(",").index(column)
        cells = lines[row].split(",")
        cells[index] = value
        lines[row] = ",".join(cells)
        return lines
    _edit(path, edit)


def _drop_column(path: Path, column: str) -> None:
    def edit(lines):
        index = lines[0].split(",").index(column)
        return [",".join(c for k, c in enumerate(line.split(",")) if k != index) for line in lines]
    _edit(path, edit)


def _raises(files, *, path: Path, column: str | None = None, row: int | None = None, text: str = "",
            error=RecordingFormatError) -> RecordingFormatError:
    with pytest.raises(error) as caught:
        read_highd_tables(files)
    assert caught.value.path == str(path)
    assert (caught.value.column, caught.value.row) == (column, row)
    message = str(caught.value)
    assert path.name in message and text in message
    return caught.value


def test_missing_file(written):
    written.tracks_meta.unlink()
    _raises(written, path=written.tracks_meta, text="file not found")
    with pytest.raises(RecordingFormatError, match="incomplete"):
        read_highd(written.tracks.parent, 1)


def test_unknown_recording(tmp_path, written):
    with pytest.raises(RecordingFormatError, match="no recording 9"):
        read_highd(tmp_path, 9)


def test_missing_column(written):
    _drop_column(written.tracks, "xVelocity")
    _raises(written, path=written.tracks, column="xVelocity", text="missing column")


def test_non_numeric_value(written):
    _set_cell(written.tracks, 3, "x", "abc")
    _raises(written, path=written.tracks, column="x", row=3, text="'abc'")


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_nan_and_inf(written, value):
    _set_cell(written.tracks, 4, "yVelocity", value)
    _raises(written, path=written.tracks, column="yVelocity", row=4)


def test_duplicate_frame(written):
    _edit(written.tracks, lambda lines: lines[:4] + [lines[3]] + lines[4:])
    _raises(written, path=written.tracks, column="frame", row=4, text="duplicate frame 3 of track 1")


def test_gap_in_frames(written):
    _edit(written.tracks, lambda lines: lines[:4] + lines[5:])
    _raises(written, path=written.tracks, column="frame", row=4, text="gap in track 1: frame 5 follows frame 3")


def test_descending_frames(written):
    _edit(written.tracks, lambda lines: lines[:4] + [lines[2]] + lines[4:])
    _raises(written, path=written.tracks, column="frame", row=4, text="track 1: frame 2 follows frame 3 (descending)")


def test_rows_not_grouped(written):
    _edit(written.tracks, lambda lines: lines[:1] + lines[2:] + [lines[1]])
    _raises(written, path=written.tracks, column="id", row=30, text="rows of track 1 are not grouped")


def test_track_missing_from_tracks_meta(written):
    _edit(written.tracks_meta, lambda lines: lines[:2] + lines[3:])
    _raises(written, path=written.tracks, column="id", row=11, text="track 2 is not in 01_tracksMeta.csv")


def test_tracks_meta_track_without_rows(written):
    _edit(written.tracks, lambda lines: [line for line in lines if line.split(",")[1] != "3"])
    _raises(written, path=written.tracks_meta, column="id", row=3, text="a track with rows in 01_tracks.csv")


def test_inconsistent_num_frames(written):
    _set_cell(written.tracks_meta, 2, "numFrames", "11")
    _raises(written, path=written.tracks_meta, column="numFrames", row=2, text="value 11 for track 2")


def test_inconsistent_initial_frame(written):
    _set_cell(written.tracks_meta, 1, "initialFrame", "2")
    _raises(written, path=written.tracks_meta, column="initialFrame", row=1, text="give 1")


@pytest.mark.parametrize("value, text", [
    ("7.5;abc;15.0", "not a ';'-separated list of numbers"),
    ("7.5", "not at least two ascending"),
    ("15.0;11.25;7.5", "not at least two ascending"),
    ("7.5;11_25;15.0", "not a ';'-separated list of numbers"),   # Python's float() reads 11_25 as 1125
])
def test_malformed_lane_markings(written, value, text):
    _set_cell(written.recording_meta, 1, "upperLaneMarkings", value)
    _raises(written, path=written.recording_meta, column="upperLaneMarkings", row=1, text=text)


def test_lower_markings_above_upper(written):
    _set_cell(written.recording_meta, 1, "lowerLaneMarkings", "1.0;2.0")
    error = _raises(written, path=written.recording_meta, column="lowerLaneMarkings", row=1, text="lies above")
    assert isinstance(error, MapFormatError)


def test_recording_meta_with_two_rows(written):
    _edit(written.recording_meta, lambda lines: lines + [lines[1]])
    _raises(written, path=written.recording_meta, text="has 2 data rows; expected exactly one")


@pytest.mark.parametrize("column, value, text", [
    ("drivingDirection", "3", "1 (upper lanes"),
    ("width", "0", "positive box size"),
    ("class", "", "class name"),
    ("id", "0", "track id >= 1"),
])
def test_bad_tracks_meta_values(written, column, value, text):
    _set_cell(written.tracks_meta, 2, column, value)
    _raises(written, path=written.tracks_meta, column=column, row=2, text=text)


@pytest.mark.parametrize("part, column, value, text", [
    ("tracks", "width", "-4.5", "a positive box size (m) of at most 30 m"),
    ("tracks", "height", "0", "a positive box size (m) of at most 30 m"),
    ("tracks", "height", "31", "a positive box size (m) of at most 30 m"),
    ("tracks_meta", "width", "45", "a positive box size (m) of at most 30 m"),
    ("tracks", "x", "1000000.5", "|value| <= 1e+06 m"),
    ("tracks", "y", "-2e6", "|value| <= 1e+06 m"),
    ("tracks", "xVelocity", "151", "|value| <= 150 m/s"),
    ("tracks", "yVelocity", "-200", "|value| <= 150 m/s"),
    ("tracks_meta", "maxXVelocity", "300", "|value| <= 150 m/s"),
    ("tracks", "laneId", "10", "0 (none) or a lane band 1..9 of the markings in 01_recordingMeta.csv"),
    ("tracks", "laneId", "-1", "0 (none) or a lane band 1..9 of the markings in 01_recordingMeta.csv"),
])
def test_physically_impossible_values_are_rejected(written, part, column, value, text):
    """Per-row sizes are checked as tracksMeta's are (a negated width would move every centre by metres), and no
    position, speed, size or lane the recording cannot have is accepted."""
    path, row = getattr(written, part), 2 if part == "tracks_meta" else 5
    _set_cell(path, row, column, value)
    _raises(written, path=path, column=column, row=row, text=text)


@pytest.mark.parametrize("separator, quote", [(", ", ""), (",", '"'), (" , ", '"')])
def test_headers_padded_with_spaces_or_quoted_are_accepted(written, separator, quote):
    expected = read_highd_tables(written)
    for path in (written.recording_meta, written.tracks_meta, written.tracks):
        header, rest = path.read_text().split("\n", 1)
        path.write_text(separator.join(f"{quote}{name}{quote}" for name in header.split(",")) + "\n" + rest)
    tables = read_highd_tables(written)
    for part in ("tracks_meta", "tracks"):
        got, want = getattr(tables, part), getattr(expected, part)
        assert got.keys() == want.keys() and all(np.array_equal(got[k], want[k]) for k in want)
    assert tables.recording_meta == expected.recording_meta


@pytest.mark.parametrize("edit, fields", [(lambda cells: cells[:-3], 22), (lambda cells: cells + ["1"], 26)])
def test_a_short_or_long_tracks_row_names_file_and_row(written, edit, fields):
    _edit(written.tracks, lambda lines: lines[:4] + [",".join(edit(lines[4].split(",")))] + lines[5:])
    columns = len(written.tracks.read_text().split("\n", 1)[0].split(","))
    assert columns == 25
    _raises(written, path=written.tracks, row=4, text=f"row has {fields} fields; the header has 25 columns")


def test_an_id_beyond_the_integer_range_is_reported_as_written(written):
    _set_cell(written.tracks_meta, 2, "id", "1e20")
    _raises(written, path=written.tracks_meta, column="id", row=2, text="value '1e20' is not an integer within")


@pytest.mark.parametrize("damage", [lambda data: data[: len(data) // 2], lambda data: data[:-4] + b"\0\0\0\0"])
def test_a_truncated_or_corrupted_csv_gz_names_the_file(tmp_path, damage):
    import gzip

    files = write_highd(_small_recording(), tmp_path)
    for path in (files.recording_meta, files.tracks_meta, files.tracks):
        path.with_suffix(".csv.gz").write_bytes(gzip.compress(path.read_bytes()))
        path.unlink()
    damaged = files.tracks.with_suffix(".csv.gz")
    damaged.write_bytes(damage(damaged.read_bytes()))
    with pytest.raises(RecordingFormatError, match="cannot read file") as caught:
        read_highd(tmp_path, 1)
    assert caught.value.path == str(damaged)


def test_bom_and_misspelt_alongside_header_accepted(written):
    expected = read_highd_tables(written).tracks["rightAlongsideId"]
    text = written.tracks.read_text().replace("rightAlongsideId", "rightAlsongsideId")
    written.tracks.write_bytes(b"\xef\xbb\xbf" + text.encode())
    meta = written.recording_meta.read_bytes()
    written.recording_meta.write_bytes(b"\xef\xbb\xbf" + meta)
    tables = read_highd_tables(written)
    np.testing.assert_array_equal(tables.tracks["rightAlongsideId"], expected)
    assert "rightAlsongsideId" not in tables.tracks and tables.recording_meta["id"] == 1


def test_other_class_names_lower_cased(written):
    _set_cell(written.tracks_meta, 1, "class", "Bus")
    assert read_highd(written.tracks.parent, 1).track(1).vehicle_class == "bus"


def test_readers_never_modify_inputs(reference_dir, written):
    for directory, recording in ((reference_dir, SCENE), (written.tracks.parent, 1)):
        files = find_recording(directory, recording)
        before = [(p.read_bytes(), p.stat().st_mtime_ns) for p in files.paths()]
        read_highd(directory, recording)
        assert [(p.read_bytes(), p.stat().st_mtime_ns) for p in files.paths()] == before


# ---------------------------------------------------------------------------------------------- writing


def test_writer_is_atomic(tmp_path, monkeypatch):
    files = write_highd(_small_recording(), tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    real_write = highd_writer.write_csv

    def failing(path, table):
        if "_tracks.csv." in path.name:
            raise OSError("disk full")
        real_write(path, table)

    monkeypatch.setattr(highd_writer, "write_csv", failing)
    changed = _recording([_track(1, 2, 6, 10.0, 20.0)])
    with pytest.raises(OSError, match="disk full"):
        write_highd(changed, tmp_path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert files.tracks.is_file()


def test_writer_refuses_non_highd(tmp_path):
    with pytest.raises(ConfigError, match="needs a highD recording"):
        write_highd(_recording(_small_recording().tracks.values(), dataset="ind"), tmp_path)
    diagonal = Lane(1, [(0.0, 0.0), (10.0, 10.0)], [(0.0, -3.0), (10.0, 7.0)])
    with pytest.raises(ConfigError, match="not a highD map"):
        write_highd(_recording(_small_recording().tracks.values(), road_map=RoadMap([diagonal])), tmp_path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("track, text", [
    (_track(0, 2, 7, 100.0, 30.0), "id must be >= 1"),
    (_track(1, 2, 7, 100.0, -30.0), "points against driving direction 2"),
    (_track(1, 0, 7, 100.0, 30.0), "driving_direction 0"),
    (_track(1, 2, 7, 100.0, 30.0, length=0.004), "length and width >= 0.01 m"),
])
def test_writer_refuses_bad_tracks(tmp_path, track, text):
    with pytest.raises(ConfigError, match=text):
        write_highd(_recording([track]), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_reference_scene_rewrites_consistently(reference_dir, tmp_path):
    """The reference scene written with every derived column reads back to the same tracks."""
    for name in (f"{SCENE}-{part}.csv" for part in ("recordingMeta", "tracksMeta", "tracks")):
        shutil.copy(reference_dir / name, tmp_path / name)
    original = read_highd(tmp_path, SCENE)
    files = write_highd(original, tmp_path / "out")
    _compare(original, read_highd(tmp_path / "out", 1))
    rows = read_highd_tables(files).tracks
    follower = rows["id"] == 2
    assert set(rows["precedingId"][follower].tolist()) == {1}
    assert (rows["dhw"][follower] > 0).all()
