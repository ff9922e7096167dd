"""Sine and cosine of headings and steering angles: exact (``math``) or the reference's look-up table.

The reference implementation takes every sin/cos of the car model, the rectangles and the headway from a table of
``TABLE_BINS`` = 360000 bins over [0, 2π) (docs/deviations.md, "Trigonometry"):

    θ' = θ shifted up by whole turns while negative,   bin = floor(θ' · TABLE_BINS / 2π) mod TABLE_BINS,
    sin_table(θ) = sin(bin · 2π / TABLE_BINS),         cos_table(θ) = cos(bin · 2π / TABLE_BINS)

(truncation: errors up to 1.75e-5). SimCARS uses exact trigonometry by default; the table exists only so the golden
tests can reproduce the reference to 1e-6. The reference computes highD scenes in the image frame (y down), which
is SimCARS' frame mirrored (θ_ref = −θ), so a mirrored table evaluates ``cos θ = cos_table(−θ)`` and
``sin θ = −sin_table(−θ)`` — the values the reference used for the mirrored angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Bins of the reference's sine/cosine table over one turn.
TABLE_BINS = 360000
_TWO_PI = 2.0 * math.pi
_ANGLES = np.arange(TABLE_BINS, dtype=np.float64) * _TWO_PI / TABLE_BINS
SIN_TABLE = np.sin(_ANGLES)
COS_TABLE = np.cos(_ANGLES)
SIN_TABLE.setflags(write=False)
COS_TABLE.setflags(write=False)


def table_bins(angle: np.ndarray) -> np.ndarray:
    """Bin of the reference table for each angle (rad): shift negatives up by whole turns, truncate."""
    angle = np.asarray(angle, dtype=np.float64)
    turns = np.where(angle < 0.0, np.ceil(-angle / _TWO_PI), 0.0)
    shifted = angle + turns * _TWO_PI
    return np.floor(shifted * TABLE_BINS / _TWO_PI).astype(np.int64) % TABLE_BINS


@dataclass(frozen=True)
class Trig:
    """cos/sin of angle arrays (rad). ``table``: use the reference's look-up table; ``mirrored``: the reference
    worked in the mirrored (y-down) frame, so look up −θ and negate the sine."""

    table: bool = False
    mirrored: bool = False

    def cos_sin(self, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cos θ, sin θ), each shaped like ``angle``."""
        if not self.table:
            return np.cos(angle), np.sin(angle)
        if self.mirrored:
            bins = table_bins(np.negative(angle))
            return COS_TABLE[bins], -SIN_TABLE[bins]
        bins = table_bins(angle)
        return COS_TABLE[bins], SIN_TABLE[bins]


EXACT = Trig()
