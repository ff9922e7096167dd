"""``bench_dense``: what dense, close-following traffic costs the causal analysis per tested pair.

Two generated highD recordings of the same length and seed, analysed whole (every vehicle an agent, every pair that
temporal precedence allows, ``discovery.analyse_window``) one after the other in this process on one core: the
generator's default traffic and ``DENSE`` traffic (heavier demand, most car drivers following closely). Reported per
recording: vehicles, mean vehicles on the road per frame, median time gap (s) of followers to their leader in the
same lane (highD's ``thw`` where it is set), affected actions, tested pairs, CPU seconds, core-seconds per pair
and per candidate world-step; and the ratio of the per-pair costs, dense over default (the speed issue's target:
at most 2). The reference point: another simulator's dense motorway traffic cost ~15× the default per pair.
"""

from __future__ import annotations

import time
from types import MappingProxyType

import numpy as np

from simcars.analysis import AnalysisConfig, analyse_window
from simcars.replay import Recording
from simcars.replay.synthetic import generate

__all__ = ["DENSE", "bench_dense", "format_bench_dense"]

#: Options of the dense traffic (``HighwayOptions``): heavy flow (veh/h per lane) and most car drivers close followers.
DENSE = MappingProxyType({"demand": 2400.0, "close_follower_share": 0.8})


def bench_dense(seconds: float = 20.0, seed: int = 0, config: AnalysisConfig = AnalysisConfig()) -> dict:
    """Analyse ``seconds`` s of default and of ``DENSE`` highD traffic generated with ``seed`` (module docstring).
    Returns {"default": {...}, "dense": {...}, "ratio_per_pair", "seconds", "seed", "dense_options"}."""
    rows: dict[str, dict] = {}
    for label, options in (("default", {}), ("dense", dict(DENSE))):
        recording = generate("highd", seconds, seed, **options).recording
        first, last = recording.frame_range
        tic, cpu = time.perf_counter(), time.process_time()
        analysis = analyse_window(recording, first, last, config=config)
        wall, cpu = time.perf_counter() - tic, time.process_time() - cpu
        stats = analysis.stats
        pairs = max(int(stats["pairs"]), 1)
        rows[label] = {"vehicles": len(recording.tracks), "mean_on_road": _mean_on_road(recording),
                       "median_time_gap_s": _median_time_gap(recording),
                       "affected_actions": int(stats["affected_actions"]), "pairs": int(stats["pairs"]),
                       "links": int(stats["links"]), "wall_s": wall, "cpu_s": cpu, "cpu_s_per_pair": cpu / pairs,
                       "cpu_us_per_candidate_world_step": 1e6 * cpu / max(int(stats["candidate_world_steps"]), 1)}
    ratio = rows["dense"]["cpu_s_per_pair"] / rows["default"]["cpu_s_per_pair"]
    return {**rows, "ratio_per_pair": ratio, "seconds": seconds, "seed": seed, "dense_options": dict(DENSE)}


def _mean_on_road(recording: Recording) -> float:
    """Mean number of tracks recorded per frame."""
    first, last = recording.frame_range
    return sum(len(t.frames) for t in recording.tracks.values()) / max(last - first + 1, 1)


def _median_time_gap(recording: Recording) -> float | None:
    """Median bumper-to-bumper time gap (s) of every vehicle driving faster than 1 m/s behind another in its lane
    (highD ``laneId``) at the same frame, None without any such pair."""
    rows = np.concatenate([_frame_rows(track) for track in recording.tracks.values()])
    rows = rows[np.lexsort((rows[:, 2], rows[:, 1], rows[:, 0]))]              # by frame, lane, position along
    same = (rows[1:, 0] == rows[:-1, 0]) & (rows[1:, 1] == rows[:-1, 1]) & (rows[:-1, 1] > 0)
    follower, leader = rows[:-1][same], rows[1:][same]
    gap = leader[:, 2] - follower[:, 2] - (leader[:, 4] + follower[:, 4]) / 2
    moving = follower[:, 3] > 1.0
    return float(np.median(gap[moving] / follower[moving, 3])) if moving.any() else None


def _frame_rows(track) -> np.ndarray:
    """(T, 5) frame, lane, position along the driving direction (m), speed (m/s) and length (m) of a track."""
    lanes = np.zeros(len(track.frames)) if track.lane_ids is None else track.lane_ids
    along = track.position[:, 0] * (-1.0 if track.driving_direction == 1 else 1.0)
    return np.column_stack([track.frames, lanes, along, np.abs(track.velocity[:, 0]),
                            np.full(len(track.frames), track.length)])


def format_bench_dense(figures: dict) -> str:
    """Human-readable lines of ``bench_dense``'s figures."""
    lines = []
    for label in ("default", "dense"):
        row = figures[label]
        gap = "n/a" if row["median_time_gap_s"] is None else f"{row['median_time_gap_s']:.2f} s"
        lines.append(f"{label}: {row['vehicles']} vehicles ({row['mean_on_road']:.1f} on the road, median time gap "
                     f"{gap}), {row['affected_actions']} affected actions, {row['pairs']} pairs, "
                     f"{row['cpu_s']:.1f} s CPU: {row['cpu_s_per_pair']:.4f} core-s per pair, "
                     f"{row['cpu_us_per_candidate_world_step']:.2f} us per candidate world-step")
    lines.append(f"dense / default per pair: {figures['ratio_per_pair']:.2f}x ({figures['seconds']:g} s of traffic, "
                 f"seed {figures['seed']}; target <= 2)")
    return "\n".join(lines)
