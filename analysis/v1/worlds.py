"""Candidate pairs and their four worlds (docs/simcars-v1.md, "Four worlds"), shared between pairs where they coincide.

Candidates are every speed-goal event (sentinel excluded) of the agents of interest; every ordered pair (C, E) of
events of different agents A ≠ B with t_C < t_E (strict) is tested. B's post-effect window is the rows
W = (t_E, T], T = min(T_B + h, last row of the scene). The worlds, each simulating {A, B} and replaying the rest:

    CE    as extracted          simulated from min(end of A, end of B)   (in practice the recording)
    C¬E   E removed             from min(t_E, end of A)
    ¬CE   C removed             from t_C
    ¬C¬E  C and E removed       from t_C

A world is fixed by (A, event removed from A, B, event removed from B), so CE is shared by every pair of (A, B),
C¬E by every C of A before E, ¬CE by every E of B after C; the batch holds each world once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .goals import GoalTable
from .scene import V1Scene
from .simulator import WorldBatch

__all__ = ["WORLDS", "CandidatePairs", "candidate_pairs", "pair_worlds"]

#: The four worlds of a pair, in the column order of ``pair_worlds``' world index.
WORLDS = ("CE", "CnE", "nCE", "nCnE")


@dataclass(frozen=True)
class CandidatePairs:
    """(P,) int arrays: scene columns ``cause``, ``effect`` (agents A, B), goal entries ``cause_entry``,
    ``effect_entry`` (≥ 1) and rows ``cause_row``, ``effect_row`` of the events; ``window_last`` (P,) T."""

    cause: np.ndarray
    cause_entry: np.ndarray
    cause_row: np.ndarray
    effect: np.ndarray
    effect_entry: np.ndarray
    effect_row: np.ndarray
    window_last: np.ndarray

    def __len__(self) -> int:
        return len(self.cause)


def candidate_pairs(scene: V1Scene, goals: GoalTable, agents: Sequence[int], horizon_rows: int) -> CandidatePairs:
    """Every candidate pair among the events of the scene columns ``agents`` (module docstring), in the order of
    ``agents``, then events, causes outer; ``horizon_rows`` = h in rows."""
    columns, entries, rows = [], [], []
    for n in agents:
        sequence = goals.sequences[n]
        count = len(sequence) - 1
        columns.append(np.full(count, n))
        entries.append(np.arange(1, count + 1))
        rows.append(sequence.frames[1:] - scene.first_frame)
    column, entry, row = (np.concatenate(part).astype(np.int64) for part in (columns, entries, rows))
    c, e = np.nonzero((column[:, None] != column[None, :]) & (row[:, None] < row[None, :]))
    last = np.minimum(scene.last[column[e]] + horizon_rows, scene.frames - 1)
    return CandidatePairs(column[c], entry[c], row[c], column[e], entry[e], row[e], last)


def pair_worlds(scene: V1Scene, pairs: CandidatePairs) -> tuple[WorldBatch, np.ndarray]:
    """The batch of distinct worlds of ``pairs`` and, (P, 4), the world of each pair in WORLDS order."""
    none = np.full(len(pairs), -1)
    a, b = pairs.cause, pairs.effect
    removed = [(none, none), (none, pairs.effect_entry), (pairs.cause_entry, none),
               (pairs.cause_entry, pairs.effect_entry)]
    starts = [np.minimum(scene.last[a], scene.last[b]), np.minimum(pairs.effect_row, scene.last[a]),
              pairs.cause_row, pairs.cause_row]
    keys = np.concatenate([np.stack([a, ra, b, rb], axis=1) for ra, rb in removed])
    unique, world = np.unique(keys, axis=0, return_inverse=True)
    world = world.reshape(-1)
    count = len(unique)
    start = np.empty(count, dtype=np.int64)
    start[world] = np.concatenate(starts)
    first = start.copy()
    np.minimum.at(first, world, np.tile(pairs.effect_row + 1, len(WORLDS)))
    last = np.empty(count, dtype=np.int64)
    last[world] = np.tile(pairs.window_last, len(WORLDS))
    batch = WorldBatch(unique[:, [0, 2]], unique[:, [1, 3]], start, first, last)
    return batch, world.reshape(len(WORLDS), len(pairs)).T
