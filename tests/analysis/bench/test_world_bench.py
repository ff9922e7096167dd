"""The world benchmark runs with tiny sizes and reports every figure (no timing assertions)."""

from __future__ import annotations

from simcars.analysis.bench.world import bench_world, benchmark_recording, format_bench_world


def test_bench_world_reports_every_figure():
    figures = bench_world(single_bodies=4, batch_worlds=3, batch_bodies=2, steps=4, clone_repeats=3,
                          highway_steps=0, recording_worlds=(1, 2))
    assert set(figures) == {
        "single_world_bodies", "single_world_body_steps_per_s", "batch_worlds", "batch_bodies",
        "batch_body_steps_per_s", "clone_bodies", "clone_us", "highway_env_vehicles",
        "highway_env_vehicle_steps_per_s", "ratio_single_vs_highway_env", "ratio_batch_vs_highway_env",
        "recording_controlled_bodies", "recording_controlled_body_steps_per_s", "cpu_count"}
    assert figures["single_world_body_steps_per_s"] > 0 and figures["batch_body_steps_per_s"] > 0
    assert figures["clone_us"] > 0 and figures["highway_env_vehicle_steps_per_s"] is None
    assert set(figures["recording_controlled_body_steps_per_s"]) == {1, 2}
    assert figures["recording_controlled_bodies"][1] > 20            # every vehicle on the road of the recording
    text = format_bench_world(figures)
    assert "body-steps/s" in text and "clone()" in text and "controlled body-steps/s" in text


def test_benchmark_recording_spreads_cars_over_three_lanes():
    recording = benchmark_recording(9, seconds=2.0)
    assert len(recording.tracks) == 9
    assert {int(t.lane_ids[0]) for t in recording.tracks.values()} == {6, 7, 8}
