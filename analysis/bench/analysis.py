"""``bench_analysis``: wall time of the causal analysis (``discovery.analyse_scene``) per convoy scene, on one core.

Default scenes: the built-in convoy scenes (``simcars.replay.builtin.builtin_scenes_dir()``: meta JSONs
``scene-*.json`` with the trimmed ``<stem>-*.csv.gz`` beside them, 7 scene agents and ~70 bodies each). Loading
is not timed (as the published ``time_elapsed_in_microseconds``). Per scene: the breakdown of
``SceneAnalysis.timing`` (extraction, learning, twin worlds, total) and the work counts of ``SceneAnalysis.stats``;
over scenes: median and mean of the totals. The target is a median ≤ 0.2 s per built-in scene; the reference needs
~146 s per real highD scene (published figure, not run here: there is no baseline to run side by side).

Where the time goes: a scene is 7–12 affected actions and 0.3–0.8 M candidate world-steps (worlds × candidates ×
horizon frames), of which ``twins.TwinSweep`` simulates ~40 % (the twin worlds' candidates fork from world 0's only
near their cause), in ~700 steps of one World; world 0's candidates (learning) are most of what remains.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterable
from pathlib import Path

from simcars.analysis import AnalysisConfig, SceneAnalysis, analyse_scene
from simcars.replay import load_scene

__all__ = ["bench_analysis", "format_bench_analysis"]


def bench_analysis(scene_paths: Iterable[str | Path] | None = None, config: AnalysisConfig = AnalysisConfig(),
                   repeats: int = 1) -> dict:
    """Analyse every scene (meta JSON paths; default the built-in scenes) ``repeats`` times and report the wall time.

    Returns {"scenes": [{"scene", "agents", "bodies", "seconds" (wall, best of the repeats), "cpu_seconds" (CPU time
    of this process for that run: robust when other work shares the core), "breakdown" (wall seconds), "stats",
    "links"}...], "median_s", "mean_s", "median_cpu_s", "target_median_s": 0.2, "config"}."""
    if scene_paths is None:
        from simcars.replay import builtin_scenes_dir
        scene_paths = sorted(builtin_scenes_dir().glob("scene-*.json"))
    rows: list[dict] = []
    for path in scene_paths:
        meta, recording = load_scene(path)
        best: tuple[float, float, SceneAnalysis] | None = None
        for _ in range(max(1, int(repeats))):
            tic, cpu = time.perf_counter(), time.process_time()
            analysis = analyse_scene(recording, meta.agent_ids, config, meta=meta)
            elapsed, cpu = time.perf_counter() - tic, time.process_time() - cpu
            if best is None or elapsed < best[0]:
                best = (elapsed, cpu, analysis)
        assert best is not None, "at least one repeat"
        elapsed, cpu, analysis = best
        rows.append({"scene": Path(path).name, "agents": len(meta.agent_ids), "bodies": len(recording.tracks),
                     "seconds": elapsed, "cpu_seconds": cpu, "breakdown": dict(analysis.timing),
                     "stats": dict(analysis.stats),
                     "links": {str(k): v for k, v in analysis.links.items()}})
    totals = [row["seconds"] for row in rows]
    cpu_times = [row["cpu_seconds"] for row in rows]
    return {"scenes": rows, "median_s": statistics.median(totals) if totals else None,
            "mean_s": statistics.fmean(totals) if totals else None,
            "median_cpu_s": statistics.median(cpu_times) if cpu_times else None, "target_median_s": 0.2,
            "config": config.as_dict()}


def format_bench_analysis(figures: dict) -> str:
    """Human-readable lines of ``bench_analysis``'s figures."""
    lines = []
    for row in figures["scenes"]:
        b, s = row["breakdown"], row["stats"]
        lines.append(f"{row['scene']}: {row['seconds']:.2f} s wall, {row['cpu_seconds']:.2f} s CPU (extraction "
                     f"{b['extraction']:.3f}, learning {b['learning']:.2f}, twin worlds {b['twin_worlds']:.2f}); "
                     f"{row['agents']} agents, "
                     f"{row['bodies']} bodies, {s['affected_actions']} affected actions, {s['pairs']} pairs, "
                     f"{s['candidate_world_steps'] / 1e6:.2f} M candidate world-steps "
                     f"({s['simulated_world_steps'] / 1e6:.2f} M simulated)")
    if figures["median_s"] is not None:
        lines.append(f"median {figures['median_s']:.2f} s per scene (CPU {figures['median_cpu_s']:.2f} s), mean "
                     f"{figures['mean_s']:.2f} s (target: median <= {figures['target_median_s']:g} s)")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_bench_analysis(bench_analysis()))
