"""Convoy-scene extraction: the published rules on hand-made tables, and the files it writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from reference_data import REFERENCE as REFERENCE_ROOT

from simcars.replay import RecordingFiles, SceneError
from simcars.replay.highd import HighDTables
from simcars.replay.scenes import ConvoyScene, extract_convoy_scenes, load_scene, read_scene_meta, scene_series_csv

FRAME_RATE = 25.0


def _tables(specs: list[dict]) -> HighDTables:
    """Minimal highD tables from per-track specs: id, frames (first, last), lane, speeds (v0, v1), minDHW,
    followers (array-like of followingId per frame or an int), numLaneChanges."""
    meta = {k: [] for k in ("id", "initialFrame", "finalFrame", "numFrames", "minXVelocity", "maxXVelocity",
                            "minDHW", "numLaneChanges")}
    rows = {k: [] for k in ("frame", "id", "laneId", "followingId", "xVelocity", "xAcceleration", "x", "y")}
    for spec in specs:
        first, last = spec["frames"]
        count = last - first + 1
        v0, v1 = spec.get("speeds", (30.0, 30.0))
        speed = np.linspace(v0, v1, count)
        meta["id"].append(spec["id"])
        meta["initialFrame"].append(first)
        meta["finalFrame"].append(last)
        meta["numFrames"].append(count)
        meta["minXVelocity"].append(speed.min())
        meta["maxXVelocity"].append(speed.max())
        meta["minDHW"].append(spec.get("minDHW", -1.0))
        meta["numLaneChanges"].append(spec.get("lane_changes", 0))
        followers = np.broadcast_to(np.asarray(spec.get("followers", 0)), (count,))
        rows["frame"].extend(range(first, last + 1))
        rows["id"].extend([spec["id"]] * count)
        rows["laneId"].extend([spec.get("lane", 6)] * count)
        rows["followingId"].extend(followers.tolist())
        rows["xVelocity"].extend(speed.tolist())
        rows["xAcceleration"].extend(np.gradient(speed, 1 / FRAME_RATE).tolist())
        rows["x"].extend(np.cumsum(speed / FRAME_RATE).tolist())
        rows["y"].extend([20.0] * count)
    files = RecordingFiles.from_stem(Path("/nonexistent"), "01")
    return HighDTables(files, {"id": 1, "frameRate": FRAME_RATE},
                       {k: np.asarray(v) for k, v in meta.items()}, {k: np.asarray(v) for k, v in rows.items()})


SLOWING = (30.0, 22.0)  # a 27 % speed change: a convoy track


def test_published_rules_pick_leader_follower_and_first_fit_independents():
    tables = _tables([
        {"id": 1, "frames": (1, 400), "lane": 6, "speeds": SLOWING, "followers": 2},
        {"id": 2, "frames": (20, 420), "lane": 6, "speeds": SLOWING, "minDHW": 8.0},
        {"id": 3, "frames": (1, 350), "lane": 7},                  # independent in lane 7
        {"id": 4, "frames": (1, 400), "lane": 7},                  # lane 7 already used
        {"id": 5, "frames": (100, 500), "lane": 2},                # shrinks the window to exactly 10 s
        {"id": 6, "frames": (200, 500), "lane": 8},                # would leave 6 s: rejected
        {"id": 7, "frames": (1, 400), "lane": 3, "lane_changes": 1},  # not valid: changes lane
    ])
    assert extract_convoy_scenes(tables) == [ConvoyScene(1, 1, 2, (3, 5), 100, 350, 6)]


@pytest.mark.parametrize("change", [
    {"id": 1, "minDHW": 15.0},                      # the leader had a vehicle within 20 m ahead
    {"id": 1, "followers": [2] * 200 + [9] * 200},  # two different followers
    {"id": 1, "followers": 0},                      # never a follower
    {"id": 2, "minDHW": 12.0},                      # the follower never came within 10 m
    {"id": 2, "minDHW": -1.0},                      # the follower never had a leader
    {"id": 2, "speeds": (30.0, 27.0)},              # the follower is not a convoy track (10 % change)
    {"id": 2, "frames": (160, 420)},                # common window 9.6 s
    {"id": 3, "lane": 6},                           # no independent in another lane
])
def test_each_published_rejection_rule(change):
    specs = {1: {"id": 1, "frames": (1, 400), "lane": 6, "speeds": SLOWING, "followers": 2},
             2: {"id": 2, "frames": (20, 420), "lane": 6, "speeds": SLOWING, "minDHW": 8.0},
             3: {"id": 3, "frames": (1, 400), "lane": 7}}
    specs[change["id"]] = {**specs[change["id"]], **change}
    assert extract_convoy_scenes(_tables(list(specs.values()))) == []


def test_follower_gaps_are_tolerated():
    tables = _tables([
        {"id": 1, "frames": (1, 400), "lane": 6, "speeds": SLOWING, "followers": [0] * 50 + [2] * 300 + [0] * 50},
        {"id": 2, "frames": (20, 420), "lane": 6, "speeds": SLOWING, "minDHW": 8.0},
        {"id": 3, "frames": (1, 430), "lane": 7},
    ])
    assert [(s.head_id, s.tail_id, s.independent_ids) for s in extract_convoy_scenes(tables)] == [(1, 2, (3,))]


def test_used_marks_only_block_independents():
    # Track 4 is an independent of the first scene and then leads the second one.
    tables = _tables([
        {"id": 1, "frames": (1, 400), "lane": 6, "speeds": SLOWING, "followers": 2},
        {"id": 2, "frames": (20, 420), "lane": 6, "speeds": SLOWING, "minDHW": 8.0},
        {"id": 3, "frames": (1, 430), "lane": 8},
        {"id": 4, "frames": (1, 430), "lane": 7, "speeds": SLOWING, "followers": 5},
        {"id": 5, "frames": (10, 430), "lane": 7, "speeds": SLOWING, "minDHW": 6.0},
        {"id": 6, "frames": (1, 430), "lane": 8},
    ])
    scenes = extract_convoy_scenes(tables)
    assert [(s.head_id, s.tail_id, s.independent_ids) for s in scenes] == [(1, 2, (3, 4)), (4, 5, (6,))]


def test_stem_and_meta_are_the_published_names():
    scene = ConvoyScene(25, 1004, 1001, (961, 962), 10, 400, 6)
    assert scene.stem == "scene-25-1001_follows_1004-2_independent"
    assert json.dumps(scene.meta()) == ('{"scene_id": 25, "convoy_head_id": 1004, "convoy_tail_id": 1001, '
                                        '"independent_ids": [961, 962]}')


def test_series_csv_has_one_row_per_window_frame():
    tables = _tables([
        {"id": 1, "frames": (1, 400), "lane": 6, "speeds": SLOWING, "followers": 2},
        {"id": 2, "frames": (20, 420), "lane": 6, "speeds": SLOWING, "minDHW": 8.0},
        {"id": 3, "frames": (1, 400), "lane": 7},
    ])
    (scene,) = extract_convoy_scenes(tables)
    lines = scene_series_csv(scene, tables, ["a", "v", "p"]).splitlines()
    assert lines[0] == "time_index,c0.a,c0.v,c0.p,c1.a,c1.v,c1.p,i0.a,i0.v,i0.p"
    assert len(lines) == 1 + scene.last_frame - scene.first_frame + 1
    first = [float(x) for x in lines[1].split(",")]
    assert first[2] == pytest.approx(tables.tracks["xVelocity"][scene.first_frame - 1])
    assert first[3] == 0.0 and float(lines[-1].split(",")[3]) > 0.0
    with pytest.raises(SceneError, match="unknown series"):
        scene_series_csv(scene, tables, ["q"])


@pytest.mark.parametrize("text, message", [
    ("{not json", "not valid JSON"),
    ("[1, 2]", "expected a JSON object"),
    ('{"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2}', "missing key 'independent_ids'"),
    ('{"scene_id": 1, "convoy_head_id": "a", "convoy_tail_id": 2, "independent_ids": []}', "convoy_head_id"),
    ('{"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2, "independent_ids": 3}', "must be a list"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply to read; expected a flat scene meta object"),
    ('{"scene_id": ' + "1" * 5000 + "}", "not valid JSON: Exceeds the limit"),
    (b'{"scene_id": "\xff"}', "not valid JSON"),
])
def test_malformed_meta_json_is_a_scene_error_naming_the_file(tmp_path, text, message):
    path = tmp_path / "scene.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(SceneError, match=message) as error:
        read_scene_meta(path)
    assert str(path) in str(error.value)


REFERENCE = REFERENCE_ROOT / "synthetic_scene"


def test_load_scene_reads_the_reference_trimmed_scene():
    meta, recording = load_scene(REFERENCE / "meta.json", REFERENCE)
    assert meta.agent_ids == (1, 2, 3, 4)
    assert set(recording.tracks) == {1, 2, 3, 4}


def test_load_scene_names_ids_the_recording_lacks(tmp_path):
    path = tmp_path / "meta.json"
    path.write_text(json.dumps({"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2, "independent_ids": [3, 99]}))
    # Same stem as the reference scene only if the independents count matches: name the files accordingly.
    stem = "scene-1-2_follows_1-2_independent"
    for part in ("recordingMeta", "tracksMeta", "tracks"):
        (tmp_path / f"{stem}-{part}.csv").write_bytes((REFERENCE / f"{stem}-{part}.csv").read_bytes())
    with pytest.raises(SceneError, match=r"\[99\]"):
        load_scene(path)


def test_extraction_names_the_columns_a_minimal_file_lacks():
    from simcars.replay import find_recording, read_highd_tables

    tables = read_highd_tables(find_recording(REFERENCE, "scene-1-2_follows_1-2_independent"))
    with pytest.raises(SceneError, match=r"tracksMeta.csv: convoy extraction needs columns \['minXVelocity'"):
        extract_convoy_scenes(tables)
