"""The speed goals of every vehicle of a V1Scene as tables the simulator indexes per step.

The goal in force at row t is the latest goal event at or before t (docs/simcars-v1.md, "Agents and scenes"); an agent
whose track has ended keeps its last goal, and rows before its first event hold the sentinel (entry 0). *Removing* event
r of an agent leaves the previous goal, value and past target time, in force until the agent's next event: where
entry r would be in force, entry r − 1 is (r ≥ 1: the sentinel is never removed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import V1Config
from .events import GoalSequence, extract_goals
from .scene import V1Scene

__all__ = ["GoalTable", "goal_table"]


@dataclass(frozen=True, eq=False)
class GoalTable:
    """Attributes: ``sequences`` (N,) GoalSequence per scene column; ``in_force`` (F, N) entry in force at each
    row; ``speeds`` (N, E) goal speeds (m/s) and ``target_rows`` (N, E) goal rows, padded with the last entry."""

    sequences: tuple[GoalSequence, ...]
    in_force: np.ndarray
    speeds: np.ndarray
    target_rows: np.ndarray

    def goal(self, row: int, bodies: np.ndarray, removed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(goal speed m/s, goal row) in force at ``row`` for scene columns ``bodies`` with event ``removed``
        (−1: none) taken out; arrays of the shape of ``bodies``."""
        entry = self.in_force[row, bodies]
        entry = entry - (entry == removed)
        return self.speeds[bodies, entry], self.target_rows[bodies, entry]


def goal_table(scene: V1Scene, config: V1Config = V1Config()) -> GoalTable:
    """The goals of every track of ``scene`` (v1 extraction, ``events``)."""
    rate = 1.0 / scene.dt
    sequences = []
    for n, track_id in enumerate(scene.ids):
        rows = slice(scene.first[n], scene.last[n] + 1)
        sequences.append(extract_goals(int(track_id), int(scene.first[n]) + scene.first_frame,
                                       scene.speed[rows, n], scene.accel[rows, n], rate, config))
    size = max(len(s) for s in sequences)
    in_force = np.empty((scene.frames, len(sequences)), dtype=np.int64)
    speeds = np.empty((len(sequences), size))
    targets = np.empty((len(sequences), size), dtype=np.int64)
    all_rows = np.arange(scene.frames)
    for n, sequence in enumerate(sequences):
        event_rows = sequence.frames - scene.first_frame
        in_force[:, n] = np.maximum(np.searchsorted(event_rows, all_rows, side="right") - 1, 0)
        pad = size - len(sequence)
        speeds[n] = np.concatenate([sequence.speeds, np.repeat(sequence.speeds[-1:], pad)])
        targets[n] = np.concatenate([sequence.target_frames, np.repeat(sequence.target_frames[-1:], pad)])
    return GoalTable(tuple(sequences), in_force, speeds, targets - scene.first_frame)
