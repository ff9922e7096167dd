"""The Recording model: immutability, windows, look-ups and errors."""

from __future__ import annotations

import copy
import math
import pickle
from types import MappingProxyType

import numpy as np
import pytest

from simcars.replay import (
    ConfigError,
    Recording,
    RecordingMeta,
    SceneError,
    Track,
    read_highd,
    read_levelx,
    unwrap_heading,
)
from simcars.replay.builtin import builtin_dir
from simcars.replay.highd_map import highd_road_map


def _track(track_id: int, first: int, count: int) -> Track:
    frames = np.arange(first, first + count)
    x = 10.0 + 30.0 * (frames - first) / 25.0
    return Track(track_id, frames, np.column_stack([x, np.full(count, -30.0)]), np.zeros(count),
                 np.tile([30.0, 0.0], (count, 1)), np.zeros((count, 2)), 4.5, 1.9, "car", 2)


def _recording() -> Recording:
    meta = RecordingMeta("highd", 3, location_id=2, first_frame=1)
    road = highd_road_map([8.5, 12.6, 16.6, 20.6], [24.5, 28.4, 32.3, 36.3])
    return Recording(meta, [_track(7, 50, 100), _track(2, 1, 200)], road)


def test_tracks_are_sorted_immutable_and_windowed():
    recording = _recording()
    assert recording.track_ids == (2, 7)
    assert recording.frame_range == (1, 200)
    assert recording.tracks_at(10) == (2,) and recording.tracks_at(60) == (2, 7)
    track = recording.track(7)
    with pytest.raises(ValueError):
        track.position[0, 0] = 1.0
    with pytest.raises(AttributeError):
        track.length = 3.0
    window = recording.window(100, 160)
    assert window.track(7).frames[0] == 100 and window.track(7).frames[-1] == 149
    assert window.track(2).position[0, 0] == recording.track(2).position[99, 0]
    assert recording.window(180, 190).track_ids == (2,)
    assert recording.select([7]).track_ids == (7,)
    assert recording.time_of(26) == pytest.approx(1.0)


def test_errors_name_the_offending_value():
    recording = _recording()
    with pytest.raises(SceneError, match="no track 5"):
        recording.track(5)
    with pytest.raises(SceneError, match="has no frame 10"):
        recording.track(7).index(10)
    with pytest.raises(SceneError, match="empty window"):
        recording.window(10, 5)
    with pytest.raises(ConfigError, match="contiguous"):
        Track(1, [1, 3], np.zeros((2, 2)), np.zeros(2), np.zeros((2, 2)), np.zeros((2, 2)), 4, 2, "car")
    with pytest.raises(ConfigError, match="unknown dataset"):
        RecordingMeta("ngsim", 1)
    with pytest.raises(ConfigError, match="appears twice"):
        Recording(RecordingMeta("highd", 1), [_track(1, 1, 5), _track(1, 1, 5)], recording.road_map)


def test_unwrap_removes_two_pi_jumps():
    raw = np.array([math.pi - 0.01, -math.pi + 0.01, math.pi - 0.02])
    assert np.max(np.abs(np.diff(unwrap_heading(raw)))) < 0.05


@pytest.mark.parametrize("dataset", ["highd", "exid"])
def test_recordings_pickle_and_deep_copy_read_only(dataset):
    original = read_highd(builtin_dir(dataset), 1) if dataset == "highd" else read_levelx(builtin_dir(dataset), 1)
    for twin in (pickle.loads(pickle.dumps(original)), copy.deepcopy(original)):
        assert repr(twin.meta) == repr(original.meta) and isinstance(twin.meta.attributes, MappingProxyType)
        assert isinstance(twin.tracks, MappingProxyType) and twin.track_ids == original.track_ids
        for track_id, track in original.tracks.items():
            np.testing.assert_array_equal(twin.track(track_id).position, track.position)
        assert isinstance(twin.road_map.lanes, MappingProxyType)
        assert list(twin.road_map.lanes) == list(original.road_map.lanes)
        np.testing.assert_array_equal(twin.road_map.bounds(), original.road_map.bounds())
