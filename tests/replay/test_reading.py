"""The one reader entry: format detection and dispatch to the dataset's reader."""

from __future__ import annotations

import numpy as np
import pytest

from simcars.replay import (
    ConfigError,
    RecordingFormatError,
    check_map_path,
    detect_dataset,
    find_recording,
    read_highd,
    read_levelx,
    read_recording,
)
from simcars.replay.builtin import builtin_dir, builtin_scenes_dir


def _same(a, b) -> None:
    assert repr(a.meta) == repr(b.meta) and a.source == b.source and a.tracks.keys() == b.tracks.keys()
    for i, track in a.tracks.items():
        np.testing.assert_array_equal(track.position, b.tracks[i].position)
        np.testing.assert_array_equal(track.lane_ids, b.tracks[i].lane_ids)
    assert a.road_map.lanes.keys() == b.road_map.lanes.keys()


@pytest.mark.parametrize("dataset", ["highd", "ind", "exid"])
def test_auto_reads_what_the_dataset_reader_reads(dataset):
    directory = builtin_dir(dataset)
    expected = read_highd(directory, 1) if dataset == "highd" else read_levelx(directory, 1)
    _same(read_recording(directory, 1), expected)
    _same(read_recording(directory, 1, dataset), expected)
    assert read_recording(directory, 1).meta.dataset == dataset


def test_a_scene_stem_is_read_as_highd():
    meta = sorted(builtin_scenes_dir().glob("*.json"))[0]
    recording = read_recording(builtin_scenes_dir(), meta.stem)
    assert recording.meta.dataset == "highd"


def test_detection_looks_at_the_tracks_meta_header():
    assert detect_dataset(find_recording(builtin_dir("highd"), 1)) == "highd"
    assert detect_dataset(find_recording(builtin_dir("exid"), 1)) is None
    assert detect_dataset(find_recording(builtin_dir("exid"), 1), "round") == "round"


def test_unknown_dataset_is_a_config_error():
    with pytest.raises(ConfigError, match="'highD'"):
        read_recording(builtin_dir("highd"), 1, "highD")


def test_a_map_for_highd_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="^map_path is for"):
        read_recording(builtin_dir("highd"), 1, map_path=tmp_path / "x.osm")
    with pytest.raises(ConfigError, match="^--map is for"):
        check_map_path("highd", tmp_path / "x.osm", option="--map")
    check_map_path(None, tmp_path / "x.osm")


def test_missing_files_name_the_directory(tmp_path):
    with pytest.raises(RecordingFormatError, match=str(tmp_path)):
        read_recording(tmp_path, 3)
