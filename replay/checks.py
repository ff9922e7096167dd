"""Row checks of the dataset readers, in one style: the first offending row of a column becomes a
RecordingFormatError naming the file, the column, the 1-based data row, the value found and what was expected.

The physical bounds are shared by every dataset (docs/datasets.md, Common conventions).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Protocol

import numpy as np

from .errors import RecordingFormatError

__all__ = ["MAX_COORDINATE_M", "MAX_SIZE_M", "MAX_SPEED_MS", "RowMessage", "check_bounds", "expect", "fail_first"]

#: Physically possible values: positions within 1e6 m of the origin, speeds up to 150 m/s, box sizes up to 30 m.
MAX_COORDINATE_M = 1e6
MAX_SPEED_MS = 150.0
MAX_SIZE_M = 30.0


class RowMessage(Protocol):
    """The message of a 0-based data row. A protocol, not ``Callable[[int], str]``, so that lambdas that bind a
    loop variable as a default argument (``lambda r, values=values: ...``) type-check too."""

    def __call__(self, row: int, /) -> str: ...


def fail_first(path: Path, column: str, bad: np.ndarray, describe: RowMessage) -> None:
    """RecordingFormatError at the first True of ``bad`` (one bool per data row), if any, with the message
    ``describe(row)`` of that 0-based row."""
    if np.any(bad):
        row = int(np.flatnonzero(bad)[0])
        raise RecordingFormatError(path, describe(row), column=column, row=row + 1)


def expect(path: Path, column: str, bad: np.ndarray, values: np.ndarray, expected: str) -> None:
    """``fail_first`` with the message ``value <found>; expected <expected>`` (the found value as a Python
    scalar's repr, no ``np.int64(...)``)."""
    fail_first(path, column, bad, lambda row: f"value {values[row:row + 1].tolist()[0]!r}; expected {expected}")


def check_bounds(path: Path, table: dict[str, np.ndarray], positions: Iterable[str], speeds: Iterable[str]) -> None:
    """RecordingFormatError at the first value of ``table``'s present ``positions`` columns beyond
    MAX_COORDINATE_M (m) in magnitude, or of its ``speeds`` columns beyond MAX_SPEED_MS (m/s)."""
    for names, limit, unit in ((positions, MAX_COORDINATE_M, "m"), (speeds, MAX_SPEED_MS, "m/s")):
        for name in names:
            if name in table:
                values = table[name]
                expect(path, name, ~(np.abs(values) <= limit), values, f"|value| <= {limit:g} {unit}")
