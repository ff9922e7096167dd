"""The highD I/O benchmark runs end to end on a short recording (no timing assertions)."""

from __future__ import annotations

import numpy as np

from simcars.analysis.bench.io import bench_io, highd_sized_recording
from simcars.replay.highd_map import lane_band_ids

KEYS = {"rows", "tracks", "write_seconds", "read_seconds", "peak_rss_mb", "peak_rss_total_mb", "baseline_rss_mb",
        "tracks_csv_mb", "pandas_read_seconds", "pandas_peak_rss_mb", "read_vs_pandas"}


def _data_lines(path) -> int:
    return len(path.read_text().splitlines()) - 1


def test_bench_io_reports_what_it_wrote(tmp_path):
    result = bench_io(minutes=0.5, seed=1, workdir=tmp_path)
    assert set(result) == KEYS
    assert result["rows"] == _data_lines(tmp_path / "01_tracks.csv") > 0
    assert result["tracks"] == _data_lines(tmp_path / "01_tracksMeta.csv") > 0
    assert all(result[k] > 0 for k in ("read_seconds", "pandas_read_seconds", "peak_rss_total_mb"))


def test_recording_is_seeded_and_lane_consistent():
    recording = highd_sized_recording(0.2, seed=3)
    again = highd_sized_recording(0.2, seed=3)
    assert recording.track_ids == again.track_ids
    for track in recording.tracks.values():
        np.testing.assert_array_equal(track.position, again.track(track.id).position)
        lanes = lane_band_ids(recording.road_map, -track.position[:, 1])
        assert len(set(lanes.tolist())) == 1 and int(lanes[0]) in recording.road_map
        lane = recording.road_map.lane(int(lanes[0]))
        towards_plus_x = lane.centre[-1, 0] > lane.centre[0, 0]
        assert towards_plus_x == (track.driving_direction == 2) == (track.velocity[:, 0] > 0).all()
