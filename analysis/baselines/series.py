"""The input of the baselines: one variable of a scene's time series, as a (T, V) array and its column names.

A scene series CSV is what ``simcars scenes --series a,v`` writes (``replay.scenes.scene_series_csv``): a header
``time_index,c0.a,c0.v,c1.a,c1.v,i0.a,…`` (head ``c0``, tail ``c1``, independents ``i0``…; per agent one column
per variable suffix), then one row per frame (25 Hz in highD) with the raw signed highD values: ``a`` x
acceleration (m/s²), ``v`` x velocity (m/s), ``p`` distance travelled (m). ``.csv.gz`` files are read too.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from simcars.replay import ConfigError, RecordingFormatError, open_text

#: Variable suffixes a scene series can hold.
VARIABLES = ("a", "v", "p")


def read_series(path: str | os.PathLike, variable: str) -> tuple[np.ndarray, list[str]]:
    """The ``variable`` columns (``c0.X``, ``c1.X``, ``i0.X``… in file order) of the series CSV at ``path``.

    Returns (data, names): data a (T, V) float64 array of T frames, names the V column names. ConfigError for an
    unknown ``variable``; RecordingFormatError naming the file (and column, row) for a missing or unreadable file,
    a missing ``time_index``/``c0.X``/``c1.X`` column, a short row or a non-finite or non-numeric value.
    """
    if variable not in VARIABLES:
        raise ConfigError(f"unknown series variable {variable!r}; expected one of {list(VARIABLES)}")
    path = Path(path)
    try:
        with open_text(path) as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise RecordingFormatError(path, "series file not found") from None
    except (OSError, EOFError, UnicodeDecodeError, csv.Error) as error:
        raise RecordingFormatError(path, f"cannot read series file: {error}") from None
    if not rows:
        raise RecordingFormatError(path, "file is empty; expected a header row")
    header = [name.strip() for name in rows[0]]
    for required in ("time_index", f"c0.{variable}", f"c1.{variable}"):
        if required not in header:
            raise RecordingFormatError(path, f"missing column (header has {header})", column=required)
    picked = [k for k, name in enumerate(header) if name.endswith(f".{variable}")]
    names = [header[k] for k in picked]
    data = np.empty((len(rows) - 1, len(picked)))
    for r, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise RecordingFormatError(path, f"{len(row)} fields, header has {len(header)}", row=r + 1)
        for c, k in enumerate(picked):
            try:
                value = float(row[k])
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise RecordingFormatError(path, f"expected a finite number, got {row[k]!r}", column=header[k],
                                           row=r + 1)
            data[r, c] = value
    return data, names


def check_series(data: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """``data`` as a (T, V) float64 array; ConfigError unless it is 2-D, finite, with one distinct name a column."""
    array = np.asarray(data, dtype=float)
    if array.ndim != 2 or array.shape[1] != len(names):
        raise ConfigError(f"baseline data must be a (T, V) array with V = {len(names)} names, got shape "
                          f"{array.shape}")
    if len(set(names)) != len(names):
        raise ConfigError(f"baseline variable names must be distinct, got {list(names)}")
    if not np.isfinite(array).all():
        raise ConfigError("baseline data must be finite (no NaN or inf)")
    return array


def varying_columns(data: np.ndarray) -> list[int]:
    """Indices of the columns of ``data`` that are not constant (a constant series can neither cause nor be
    caused in a linear model, and makes its regressions singular)."""
    return [k for k in range(data.shape[1]) if np.ptp(data[:, k]) > 0.0]


def varying_part(data: np.ndarray, names: Sequence[str]) -> tuple[np.ndarray, list[int]]:
    """``data`` checked (``check_series``), restricted to its non-constant columns, and their indices."""
    data = check_series(data, names)
    kept = varying_columns(data)
    return data[:, kept], kept
