"""Synthetic recordings: determinism, option errors, physical plausibility, no collisions, scenario rules
(highD section and lanes, exiD merges, inD yields), ground truth consistency, and the convoy-scene yield."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from simcars.analysis.cli import main
from simcars.replay import ConfigError
from simcars.replay.synthetic import GroundTruth, generate, ground_truth_problems, write_generated
from simcars.replay.synthetic.onramp import ACCELERATION_ID, MERGE_END, MERGE_START, RAMP_ID


@pytest.fixture(scope="module")
def highd():
    return generate("highd", 60, 0)


@pytest.fixture(scope="module")
def exid():
    return generate("exid", 120, 0)


@pytest.fixture(scope="module")
def ind():
    return generate("ind", 120, 0)


def _all(generated):
    return list(generated.recording.tracks.values())


def test_same_seed_same_arrays_and_other_seed_differs():
    first, second, other = generate("exid", 30, 3), generate("exid", 30, 3), generate("exid", 30, 4)
    assert first.recording.track_ids == second.recording.track_ids
    for a, b in zip(_all(first), _all(second)):
        for name in ("frames", "position", "heading", "velocity", "acceleration", "lane_ids"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
    assert first.ground_truth.to_json() == second.ground_truth.to_json()
    assert any(len(a) != len(b) or not np.array_equal(a.position, b.position)
               for a, b in zip(_all(first), _all(other)))


@pytest.mark.parametrize("call, match", [
    (lambda: generate("round", 10, 0), "unknown dataset"),
    (lambda: generate("highd", 0, 0), "seconds"),
    (lambda: generate("highd", -5, 0), "seconds"),
    (lambda: generate("highd", 10, 0, lanez=3), "unknown option"),
    (lambda: generate("highd", 10, 0, lanes="three"), "lanes"),
    (lambda: generate("highd", 10, 0, lanes=4), "lanes"),
    (lambda: generate("exid", 10, 0, location_id=9), "location_id"),
    (lambda: generate("ind", 10, 0, critical_gap=(6.0, 4.0)), "critical_gap"),
])
def test_bad_arguments_raise_config_error(call, match):
    with pytest.raises(ConfigError, match=match):
        call()


@pytest.mark.parametrize("name", ["highd", "exid", "ind"])
def test_tracks_are_physically_plausible(name, request):
    generated = request.getfixturevalue(name)
    tracks = _all(generated)
    assert [t.id for t in tracks] == list(range(1, len(tracks) + 1))
    meta = generated.recording.meta
    first, last = generated.recording.frame_range
    assert first == meta.first_frame and last == meta.first_frame + round(
        {"highd": 60, "exid": 120, "ind": 120}[name] * 25) - 1
    for track in tracks:
        speed = track.speed()
        assert speed.min() >= 0.0 and speed.max() < 50.0
        assert np.abs(track.acceleration).max() < 9.0
        assert np.all(np.isfinite(track.heading)) and np.all(np.abs(np.diff(track.heading)) < 0.5)
        if len(track) > 2:   # velocities are central differences of the positions
            central = (track.position[2:] - track.position[:-2]) / 0.08
            assert np.allclose(track.velocity[1:-1], central, atol=1e-9)
    vehicles = [t for t in tracks if t.length > 0]
    assert all(3.8 <= t.length <= 18.0 and 1.7 <= t.width <= 2.55 for t in vehicles)


def _same_lane_gaps(generated) -> float:
    """Smallest (centre distance − half lengths) between vehicles sharing a lane id in a frame (m)."""
    rows = [(t.frames, t.lane_ids, t.position, np.full(len(t), t.length / 2.0)) for t in _all(generated)
            if t.length > 0]
    frame = np.concatenate([r[0] for r in rows])
    lane = np.concatenate([r[1] for r in rows])
    position = np.concatenate([r[2] for r in rows])
    half = np.concatenate([r[3] for r in rows])
    order = np.lexsort((position[:, 1], position[:, 0], lane, frame))
    frame, lane, position, half = frame[order], lane[order], position[order], half[order]
    best = np.inf
    for shift in range(1, 4):   # neighbours in sort order along x (lanes are nearly straight locally)
        same = (frame[shift:] == frame[:-shift]) & (lane[shift:] == lane[:-shift])
        distance = np.hypot(*(position[shift:] - position[:-shift]).T) - half[shift:] - half[:-shift]
        if same.any():
            best = min(best, float(distance[same].min()))
    return best


@pytest.mark.parametrize("name", ["highd", "exid"])
def test_no_collisions_in_a_lane(name, request):
    assert _same_lane_gaps(request.getfixturevalue(name)) >= 1.0


def _boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two oriented boxes given as (4, 2) corners."""
    for box in (a, b):
        for k in range(2):
            edge = box[k + 1] - box[k]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _corners(track, row: int) -> np.ndarray:
    h = track.heading[row]
    forward = 0.5 * track.length * np.array([math.cos(h), math.sin(h)])
    left = 0.5 * track.width * np.array([-math.sin(h), math.cos(h)])
    c = track.position[row]
    return np.array([c + forward + left, c + forward - left, c - forward - left, c - forward + left])


def test_junction_boxes_never_overlap(ind):
    vehicles = [t for t in _all(ind) if t.length > 0]
    first, last = ind.recording.frame_range
    for frame in range(first, last + 1, 5):
        here = [(t, t.index(frame)) for t in vehicles if t.first_frame <= frame <= t.last_frame]
        centres = np.array([t.position[i] for t, i in here]).reshape(-1, 2)
        for p in range(len(here)):
            for q in range(p + 1, len(here)):
                if np.hypot(*(centres[p] - centres[q])) < 20.0:
                    assert not _boxes_overlap(_corners(*here[p]), _corners(*here[q])), (frame, here[p][0].id,
                                                                                        here[q][0].id)


def test_highd_tracks_stay_in_the_section_on_map_lanes(highd):
    road_map = highd.recording.road_map
    meta = highd.recording.meta
    assert meta.dataset == "highd" and meta.first_frame == 1 and math.isnan(meta.speed_limit)
    changed = 0
    for track in _all(highd):
        assert track.position[:, 0].min() >= 0.0 and track.position[:, 0].max() <= 420.0
        assert set(np.unique(track.lane_ids)) <= set(road_map.lane_ids)
        for row in range(0, len(track), 25):
            assert int(track.lane_ids[row]) in road_map.lanes_at(track.position[row])
        sign = 1.0 if track.driving_direction == 2 else -1.0
        assert np.all(sign * track.velocity[:, 0] > 0)
        assert track.vehicle_class in ("car", "truck")
        changed += int(np.any(np.diff(track.lane_ids) != 0))
    assert changed < 0.3 * len(highd.recording.tracks)


def test_highd_two_lane_option():
    generated = generate("highd", 20, 1, lanes=2, speed_limit=33.3)
    assert set(generated.recording.road_map.lane_ids) == {2, 3, 5, 6}
    assert generated.recording.meta.speed_limit == pytest.approx(33.3)


def test_exid_ramp_vehicles_merge_before_the_acceleration_lane_ends(exid):
    road_map = exid.recording.road_map
    acceleration = road_map.lane(ACCELERATION_ID)
    usable = MERGE_END - MERGE_START + 10.0   # the first 10 m of the taper are still ≥ 2.8 m wide
    ramp_tracks = [t for t in _all(exid) if np.isin(t.lane_ids, [RAMP_ID, ACCELERATION_ID]).any()]
    assert len(ramp_tracks) >= 5
    for track in ramp_tracks:
        on_acceleration = np.flatnonzero(track.lane_ids == ACCELERATION_ID)
        for row in on_acceleration:
            assert acceleration.project(track.position[row]).s <= usable, track.id
        if track.last_frame < exid.recording.frame_range[1]:   # left the recorded area: on a main lane
            assert track.lane_ids[-1] not in (RAMP_ID, ACCELERATION_ID), track.id
    meta = exid.recording.meta
    assert 3.0e5 <= meta.utm_origin[0] <= 3.6e5 and 5.62e6 <= meta.utm_origin[1] <= 5.66e6
    assert 50.0 < meta.attributes["latLocation"] < 51.5 and 5.5 < meta.attributes["lonLocation"] < 7.5
    assert {t.vehicle_class for t in _all(exid)} <= {"car", "van", "truck"}
    for lane in road_map.lanes.values():
        assert all(s in road_map for s in lane.successors)


def test_ind_yielders_slow_down_for_a_nearby_priority_vehicle(ind):
    yields = ind.ground_truth.of_kind("yield")
    assert len(yields) >= 5
    tracks = ind.recording.tracks
    for item in yields:
        yielder, other = tracks[item.yielder], tracks[item.to]
        rows = slice(yielder.index(item.start_frame), yielder.index(item.end_frame) + 1)
        speed = yielder.speed()[rows]
        assert speed.min() < 3.0 or speed[-1] < speed[0] - 0.1   # waits, or brakes for the other
        frames = range(item.start_frame, item.end_frame + 1)
        distance = min(np.hypot(*(yielder.position[yielder.index(f)] - other.position[other.index(f)]))
                       for f in frames)
        assert distance < 80.0
    classes = {t.vehicle_class for t in _all(ind)}
    assert "car" in classes and classes <= {"car", "truck_bus", "bicycle", "pedestrian"}
    assert all(t.length == 0.0 and t.width == 0.0 for t in _all(ind) if t.vehicle_class in ("bicycle", "pedestrian"))


@pytest.mark.parametrize("name", ["highd", "exid", "ind"])
def test_ground_truth_references_existing_tracks_and_frames(name, request):
    generated = request.getfixturevalue(name)
    truth = generated.ground_truth
    assert list(ground_truth_problems(truth, generated.recording.tracks)) == []
    assert truth.of_kind("follow")
    for item in truth.of_kind("follow"):
        assert item.leader != item.follower and item.end_frame - item.start_frame + 1 >= 25
        assert item.min_gap_m > 0.5
    assert GroundTruth.from_json(truth.to_json()).to_json() == truth.to_json()
    assert json.loads(truth.to_json())["interactions"][0]["kind"] in ("follow", "cut_in", "yield", "lane_change",
                                                                       "speed_change")
    with pytest.raises(ConfigError):
        truth.of_kind("overtake")


def test_highd_lane_changes_and_cut_ins_in_ground_truth(highd):
    truth = highd.ground_truth
    tracks = highd.recording.tracks
    for change in truth.of_kind("lane_change"):
        track = tracks[change.vehicle]
        row = track.index(change.frame)
        assert track.lane_ids[row] == change.to_lane and track.lane_ids[row - 1] == change.from_lane
    assert truth.of_kind("speed_change")


def test_write_generated_writes_dataset_files_and_ground_truth(tmp_path, highd, exid):
    paths = write_generated(highd, tmp_path / "highd", recording_id=3)
    assert (tmp_path / "highd" / "03_groundTruth.json") in paths and all(p.exists() for p in paths)
    paths = write_generated(exid, tmp_path / "exid")
    assert (tmp_path / "exid" / "maps" / "location2.osm").exists()
    assert GroundTruth.from_json((tmp_path / "exid" / "99_groundTruth.json").read_text()).to_json() == \
        exid.ground_truth.to_json()


def test_ten_minutes_of_highd_hold_twenty_convoy_scenes(tmp_path):
    """The acceptance check, end to end: ``simcars generate`` then ``simcars scenes`` on the files."""
    data, out = tmp_path / "data", tmp_path / "scenes"
    assert main(["generate", "--dataset", "highd", "--seconds", "600", "--seed", "0", "--out", str(data)]) == 0
    assert main(["scenes", "--data-dir", str(data), "--out", str(out)]) == 0
    metas = [json.loads(p.read_text()) for p in sorted(out.glob("scene-*.json"))]
    assert len(metas) >= 20
    assert all((out / f"{p.stem}-tracks.csv").is_file() for p in out.glob("scene-*.json"))
    (truth_file,) = data.glob("*_groundTruth.json")
    truth = GroundTruth.from_json(truth_file.read_text())
    truth_pairs = {(f.leader, f.follower) for f in truth.of_kind("follow")}
    followed = sum((m["convoy_head_id"], m["convoy_tail_id"]) in truth_pairs for m in metas)
    assert followed >= 0.9 * len(metas)
