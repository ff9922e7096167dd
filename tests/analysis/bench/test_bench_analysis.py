"""The analysis benchmark reports its figures on a built-in scene (no timing assertions)."""

from __future__ import annotations

from simcars.analysis.bench.analysis import bench_analysis, format_bench_analysis
from simcars.analysis.discovery import analyse_scene
from simcars.replay.builtin import builtin_scenes_dir
from simcars.replay.scenes import load_scene


def test_bench_analysis_reports_the_analysis_it_timed():
    path = sorted(builtin_scenes_dir().glob("scene-*.json"))[1]
    figures = bench_analysis([path])
    row, = figures["scenes"]
    meta, recording = load_scene(path)
    assert row["links"] == {str(k): v for k, v in analyse_scene(recording, meta.agent_ids, meta=meta).links.items()}
    assert set(row["breakdown"]) == {"extraction", "learning", "twin_worlds", "total"}
    assert 0 < row["stats"]["simulated_world_steps"] < row["stats"]["candidate_world_steps"]
    assert figures["median_s"] == row["seconds"] > 0
    text = format_bench_analysis(figures)
    assert path.name in text and "median" in text
