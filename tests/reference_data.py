"""The reference implementation's golden outputs (``tests/data/reference``: the numbers of one reference run, see its
README), for tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).resolve().parent / "data" / "reference"
#: The synthetic reference scene's stem.
STEM = "scene-1-2_follows_1-2_independent"


def read_design(name: str) -> dict[str, np.ndarray]:
    """A design-matrix CSV of ``cpp_outputs`` as column name → (rows,) floats."""
    lines = (REFERENCE / "cpp_outputs" / name).read_text().splitlines()
    header = lines[0].split(",")
    table = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return {column: table[:, k] for k, column in enumerate(header)}
