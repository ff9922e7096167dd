"""The environment benchmark reports its figures (no timing assertions)."""

from __future__ import annotations

from simcars.analysis.bench.env import CONFIGS, bench_env, format_bench_env


def test_bench_env_keys():
    figures = bench_env(seconds=0.0, highway_seconds=0.2)
    assert set(CONFIGS) <= set(figures)
    for name in CONFIGS:
        assert {"steps_per_s", "vehicles_per_step", "vehicle_steps_per_s", "step_seconds",
                "vehicle_seconds_per_s"} <= set(figures[name])
        assert figures[name]["vehicle_steps_per_s"] > 0
    assert set(figures["ratios"]) == set(CONFIGS) and figures["target_ratio"] == 20.0
    if figures["highway_env"] is not None:
        assert figures["ratios"]["replay"] > 0
    assert "vehicle-steps/s" in format_bench_env(figures)
