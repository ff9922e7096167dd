"""``bench_analysis``: wall time of the causal analysis (``discovery.analyse_scene``) per convoy scene, on one core.

Default scenes: the built-in convoy scenes (``simcars.replay.builtin.builtin_scenes_dir()``: meta JSONs
``scene-*.json`` with the trimmed ``<stem>-*.csv.gz`` beside them, ~5–7 scene agents and ~60 bodies each). Loading
is not timed (as the published ``time_elapsed_in_microseconds``). Per scene: the breakdown of
``SceneAnalysis.timing`` (extraction, learning, twin worlds, total) and the work counts of ``SceneAnalysis.stats``;
over scenes: median and mean of the totals. Issue 5's target is a median ≤ 1 s per built-in scene (the reference
needs ~146 s per real highD scene).

Where the time goes (measured on one quiet core, 9 built-in scenes): median 21.5 s per scene (mean 30.6 s; 8.6–65.6
s), learning ~45 % and twin worlds ~55 %, extraction ~2 ms; a scene is 7–12 affected actions, 11–31 tested pairs,
0.3–0.8 M candidate world-steps (worlds × candidates × horizon frames) plus ~1,000–1,800 pre-roll frames. Two
thirds of the CPU is ``World.step``'s environment: contacts and headways for every ordered body pair of every world
(N² per world, N ≈ 20–60 bodies after the verified restriction of ``twins``, B·K ≈ 100–700 worlds) although only 1–3
bodies per world are simulated — and 60 % of that is the oriented-box test of near pairs, mostly *recorded* cars
side by side in adjacent lanes (centres closer than the sum of half diagonals), re-tested in each of the B worlds.
Prototyped World changes (pair terms only for rows of simulated bodies; dynamics only for simulated columns) give
identical results and a median of 8.5 s; what remains is per-world work on recorded bodies (loading their log, lane
containment, cos/sin, drag: ~world-steps × N), which a World that keeps recorded bodies once (not per world) would
remove — see the report of issue 5.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterable
from pathlib import Path

from simcars.replay.scenes import load_scene

from .discovery import AnalysisConfig, analyse_scene

__all__ = ["bench_analysis", "format_bench_analysis"]


def bench_analysis(scene_paths: Iterable[str | Path] | None = None, config: AnalysisConfig = AnalysisConfig(),
                   repeats: int = 1) -> dict:
    """Analyse every scene (meta JSON paths; default the built-in scenes) ``repeats`` times and report the wall time.

    Returns {"scenes": [{"scene", "agents", "bodies", "seconds" (wall, best of the repeats), "cpu_seconds" (CPU time
    of this process for that run: robust when other work shares the core), "breakdown" (wall seconds), "stats",
    "links"}...], "median_s", "mean_s", "median_cpu_s", "target_median_s": 1.0, "config"}."""
    if scene_paths is None:
        from simcars.replay.builtin import builtin_scenes_dir
        scene_paths = sorted(builtin_scenes_dir().glob("scene-*.json"))
    rows = []
    for path in scene_paths:
        meta, recording = load_scene(path)
        best = None
        for _ in range(max(1, int(repeats))):
            tic, cpu = time.perf_counter(), time.process_time()
            analysis = analyse_scene(recording, meta.agent_ids, config, meta=meta)
            elapsed, cpu = time.perf_counter() - tic, time.process_time() - cpu
            if best is None or elapsed < best[0]:
                best = (elapsed, cpu, analysis)
        elapsed, cpu, analysis = best
        rows.append({"scene": Path(path).name, "agents": len(meta.agent_ids), "bodies": len(recording.tracks),
                     "seconds": elapsed, "cpu_seconds": cpu, "breakdown": dict(analysis.timing),
                     "stats": dict(analysis.stats),
                     "links": {str(k): v for k, v in analysis.links.items()}})
    totals = [row["seconds"] for row in rows]
    cpu = [row["cpu_seconds"] for row in rows]
    return {"scenes": rows, "median_s": statistics.median(totals) if totals else None,
            "mean_s": statistics.fmean(totals) if totals else None,
            "median_cpu_s": statistics.median(cpu) if cpu else None, "target_median_s": 1.0,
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
                     f"{s['candidate_world_steps'] / 1e6:.2f} M candidate world-steps")
    if figures["median_s"] is not None:
        lines.append(f"median {figures['median_s']:.2f} s per scene (CPU {figures['median_cpu_s']:.2f} s), mean "
                     f"{figures['mean_s']:.2f} s (target: median <= {figures['target_median_s']:g} s)")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_bench_analysis(bench_analysis()))
