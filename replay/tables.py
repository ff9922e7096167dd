"""Validated reading of the datasets' CSV files with the pyarrow CSV engine.

``read_table`` returns one numpy array per requested column and raises ``RecordingFormatError`` naming the
file, column and 1-based data row (the header is row 0) for a missing file or column, a value of the wrong type,
or a NaN / infinite number.
"""

from __future__ import annotations

import gzip
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from .errors import RecordingFormatError

Kind = Literal["int", "float", "str"]


@dataclass(frozen=True)
class Column:
    """One expected column: its name, kind (``int``, ``float`` or ``str``) and whether it may be absent."""

    name: str
    kind: Kind
    optional: bool = False


def open_text(path: Path, encoding: str = "utf-8"):
    """Open a CSV file for reading text; a ``.gz`` file is decompressed on the fly."""
    if Path(path).suffix == ".gz":
        return gzip.open(path, "rt", encoding=encoding, newline="")
    return open(path, encoding=encoding, newline="")


def read_header(path: Path, delimiter: str = ",") -> list[str]:
    """Column names of the CSV file at ``path`` (its first line; ``.csv.gz`` files too)."""
    try:
        with open_text(path, encoding="utf-8-sig") as handle:
            line = handle.readline()
    except FileNotFoundError:
        raise RecordingFormatError(path, "file not found") from None
    except (OSError, EOFError, UnicodeDecodeError) as error:
        raise RecordingFormatError(path, f"cannot read file: {error}") from None
    names = [name.strip() for name in line.rstrip("\r\n").split(delimiter)]
    if not line.strip():
        raise RecordingFormatError(path, "file is empty; expected a header row")
    return names


def read_table(path: str | os.PathLike, columns: list[Column], delimiter: str = ",") -> dict[str, np.ndarray]:
    """Read ``columns`` of the CSV at ``path``; int → int64, float → float64 (finite), str → object array.

    A ``.csv.gz`` file is decompressed on the fly (pyarrow detects the compression from the suffix).

    Optional columns that the file lacks are left out of the result. Extra columns in the file are ignored.
    """
    path = Path(path)
    header = read_header(path, delimiter)
    present = set(header)
    for column in columns:
        if not column.optional and column.name not in present:
            raise RecordingFormatError(path, f"missing column; the file has {header}", column=column.name)
    wanted = [c for c in columns if c.name in present]
    text_columns = {c.name: pa.string() for c in wanted if c.kind == "str"}
    try:
        table = pacsv.read_csv(
            path,
            parse_options=pacsv.ParseOptions(delimiter=delimiter),
            convert_options=pacsv.ConvertOptions(
                include_columns=[c.name for c in wanted],
                column_types=text_columns,
                null_values=[""],
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
            ),
        )
    except pa.ArrowInvalid as error:
        raise RecordingFormatError(path, f"not a valid CSV table: {error}") from None
    return {c.name: _convert(path, c, table.column(c.name)) for c in wanted}


def _first_row(mask: np.ndarray) -> int:
    """1-based data row of the first True in ``mask``."""
    return int(np.flatnonzero(mask)[0]) + 1


_EMPTY = {"int": np.int64, "float": np.float64, "str": object}


def _convert(path: Path, column: Column, values: pa.ChunkedArray) -> np.ndarray:
    if len(values) == 0:  # a header without data rows: pyarrow infers the null type
        return np.zeros(0, dtype=_EMPTY[column.kind])
    if column.kind == "str":
        return np.asarray(values.to_numpy(zero_copy_only=False), dtype=object)
    if values.null_count:
        row = _first_row(values.is_null().to_numpy(zero_copy_only=False))
        raise RecordingFormatError(path, f"empty value; expected {_expected(column)}", column=column.name, row=row)
    if pa.types.is_string(values.type) or pa.types.is_large_string(values.type):
        texts = values.to_numpy(zero_copy_only=False)
        for index, text in enumerate(texts):
            try:
                float(text)
            except ValueError:
                raise RecordingFormatError(
                    path, f"value {text!r} is not {_expected(column)}", column=column.name, row=index + 1
                ) from None
        values = pc.cast(values, pa.float64())
    if pa.types.is_boolean(values.type):
        values = pc.cast(values, pa.int64())
    if not (pa.types.is_integer(values.type) or pa.types.is_floating(values.type)):
        raise RecordingFormatError(path, f"values of type {values.type}; expected {_expected(column)}", column=column.name)
    array = values.to_numpy()
    if array.dtype.kind == "f":
        bad = ~np.isfinite(array)
        if bad.any():
            row = _first_row(bad)
            raise RecordingFormatError(
                path, f"value {array[row - 1]} is not finite; expected {_expected(column)}", column=column.name, row=row
            )
    if column.kind == "int":
        if array.dtype.kind == "f":
            fractional = array != np.round(array)
            if fractional.any():
                row = _first_row(fractional)
                raise RecordingFormatError(
                    path, f"value {array[row - 1]} is not an integer", column=column.name, row=row
                )
        return array.astype(np.int64, copy=False)
    return array.astype(np.float64, copy=False)


def _expected(column: Column) -> str:
    return {"int": "an integer", "float": "a finite number"}[column.kind]


def split_list(path: Path, column: str, texts: np.ndarray, kind: Kind = "float") -> list[list]:
    """Split ``;``-separated list cells (exiD lane columns, highD lane markings); an empty cell is an empty list."""
    cast = float if kind == "float" else int
    result = []
    for index, text in enumerate(texts):
        text = (text or "").strip()
        try:
            items = [cast(float(item)) if kind == "int" else cast(item) for item in text.split(";") if item.strip()]
        except ValueError:
            raise RecordingFormatError(
                path, f"value {text!r} is not a ';'-separated list of numbers", column=column, row=index + 1
            ) from None
        if kind == "float" and not all(np.isfinite(items)):
            raise RecordingFormatError(path, f"list {text!r} holds a non-finite number", column=column, row=index + 1)
        result.append(items)
    return result
