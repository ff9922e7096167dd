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


def test_the_profile_splits_own_time_into_kernels_numpy_and_python():
    from simcars.analysis.bench.profile import format_profile, profile_analysis

    path = sorted(builtin_scenes_dir().glob("scene-*.json"))[1]
    figures = profile_analysis([path])
    assert figures["scenes"] == 1 and set(figures["parts_s"]) == {"kernels", "numpy", "python"}
    assert {"world_step", "entry_contact_pairs", "near_pairs"} <= set(figures["kernels_s"])   # every module's
    assert {"simcars.envs.world.stepping", "simcars.analysis.twin_sweep"} <= set(figures["python_s"])
    assert all(seconds >= 0 for seconds in figures["kernels_s"].values())
    assert set(figures["phases_s"]) == {"extraction", "learning", "twin_worlds"}
    text = format_profile(figures)
    assert "compiled kernels" in text and "largest Python functions" in text


def test_the_profile_tells_same_named_functions_apart():
    """Profile rows are told apart by file, line and name: two functions of one name in two modules both count."""
    import cProfile
    import pstats

    from simcars.analysis.bench.profile import _own_times

    functions = []
    for module in ("first", "second"):
        namespace: dict = {}
        exec(compile("def work():\n    return sum(range(20000))\n", f"/src/simcars/{module}.py", "exec"), namespace)
        functions.append(namespace["work"])
    profiler = cProfile.Profile()
    profiler.enable()
    for work in functions:
        work()
    profiler.disable()
    parts, top = _own_times(pstats.Stats(profiler))
    assert {"simcars.first", "simcars.second"} <= set(parts["python"])
    assert {"simcars.first.work:1", "simcars.second.work:1"} <= {row[0] for row in top}


def test_the_dense_traffic_bench_reports_both_traffics_and_their_ratio():
    from simcars.analysis.bench.dense import bench_dense, format_bench_dense

    figures = bench_dense(seconds=3.0, seed=1)
    default, dense = figures["default"], figures["dense"]
    assert dense["mean_on_road"] > default["mean_on_road"] and dense["median_time_gap_s"] < default["median_time_gap_s"]
    for row in (default, dense):
        assert row["pairs"] > 0 and row["cpu_s_per_pair"] == row["cpu_s"] / row["pairs"]
    assert figures["ratio_per_pair"] == dense["cpu_s_per_pair"] / default["cpu_s_per_pair"]
    assert "dense / default per pair" in format_bench_dense(figures)
