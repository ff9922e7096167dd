"""Validated reading of the datasets' CSV files with the pyarrow CSV engine.

``read_table`` returns one numpy array per requested column and raises ``RecordingFormatError`` naming the
file, column and 1-based data row (the header is row 0) for a missing file or column, a value of the wrong type,
a NaN / infinite number, an integer beyond ±2^53 (reported as written), a row with more or fewer fields than the
header, or a file that cannot be read (truncated or corrupted ``.csv.gz``). Header names may be quoted and padded
with spaces (``"id"``, ``frame, id, x``); they are unquoted and trimmed.

Numbers are decimal: pyarrow's integer parser would take ``0x1F`` for 31, so every number column is parsed as
float64 and integers are checked to be whole and within ±2^53, where float64 holds every integer exactly.

``write_csv`` writes a table back in the datasets' style, and ``run_starts`` finds the blocks of a track's rows.
"""

from __future__ import annotations

import csv
import gzip
import os
import re
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from .errors import RecordingFormatError

Kind = Literal["int", "float", "str"]

#: A value of a one-row table (recordingMeta) as Python: int, float or str by its column's kind.
MetaValue = int | float | str

#: Largest magnitude up to which float64 holds every integer exactly.
MAX_EXACT_INTEGER = 2.0**53


@dataclass(frozen=True)
class Column:
    """One expected column: its name, kind (``int``, ``float`` or ``str``) and whether it may be absent."""

    name: str
    kind: Kind
    optional: bool = False


#: What reading a damaged (``.gz``) text file raises.
UNREADABLE = (OSError, EOFError, UnicodeDecodeError, zlib.error)


def open_text(path: Path, encoding: str = "utf-8"):
    """Open a CSV file for reading text; a ``.gz`` file is decompressed on the fly."""
    if Path(path).suffix == ".gz":
        return gzip.open(path, "rt", encoding=encoding, newline="")
    return open(path, encoding=encoding, newline="")


def read_header(path: Path, delimiter: str = ",") -> list[str]:
    """Column names of the CSV file at ``path`` (its first line; ``.csv.gz`` files too), unquoted and trimmed."""
    try:
        with gzip.open(path) if Path(path).suffix == ".gz" else open(path, "rb") as handle:
            line = handle.readline().decode("utf-8-sig")
    except FileNotFoundError:
        raise RecordingFormatError(path, "file not found") from None
    except UnicodeDecodeError as error:
        raise RecordingFormatError(path, f"header is not UTF-8 text: {error}", row=0) from None
    except UNREADABLE as error:
        raise RecordingFormatError(path, f"cannot read file: {error}") from None
    if not line.strip():
        raise RecordingFormatError(path, "file is empty; expected a header row")
    try:
        fields = next(csv.reader([line.rstrip("\r\n")], delimiter=delimiter, skipinitialspace=True))
    except csv.Error as error:
        raise RecordingFormatError(path, f"header row is not CSV: {error}") from None
    return [name.strip() for name in fields]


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
    for column in wanted:
        if header.count(column.name) > 1:
            raise RecordingFormatError(path, f"the header names this column {header.count(column.name)} times; "
                                             "expected it once", column=column.name)
    names = [c.name for c in wanted]
    types = {c.name: pa.string() if c.kind == "str" else pa.float64() for c in wanted}
    try:
        table = _arrow_table(path, header, names, types, delimiter)
    except _Unconvertible:  # some cell is no number or no UTF-8 text: read the columns as bytes to find it
        table = _arrow_table(path, header, names, dict.fromkeys(names, pa.binary()), delimiter)
        table = pa.table({name: _utf8(path, name, table.column(name)) for name in names})
    return {c.name: _convert(path, c, table.column(c.name), delimiter) for c in wanted}


class _Unconvertible(Exception):
    """pyarrow could not convert a cell to its column's forced type (it does not say which row)."""


def _utf8(path: Path, column: str, cells: pa.ChunkedArray) -> pa.Array:
    """Binary ``cells`` as text; RecordingFormatError at the first cell that is not UTF-8."""
    cells = cells.combine_chunks()
    try:
        return pc.cast(cells, pa.string())
    except pa.ArrowInvalid:
        row = first_unparsable(cells, pa.string()) + 1
    raise RecordingFormatError(path, f"value {cells[row - 1].as_py()!r} is not UTF-8 text", column=column, row=row)


def _arrow_table(path: Path, header: list[str], names: list[str], types: dict, delimiter: str) -> pa.Table:
    """Columns ``names`` of the CSV at ``path`` as pyarrow parses them (``types`` forced), the header replaced by
    the cleaned ``header``; RecordingFormatError naming the file (and row) if it cannot be read or parsed,
    _Unconvertible if a cell is not of its forced type."""
    try:
        return pacsv.read_csv(
            path,
            read_options=pacsv.ReadOptions(column_names=header, skip_rows=1),
            parse_options=pacsv.ParseOptions(delimiter=delimiter),
            convert_options=pacsv.ConvertOptions(include_columns=names, column_types=types, null_values=[""],
                                                 strings_can_be_null=False, quoted_strings_can_be_null=False),
        )
    except pa.ArrowInvalid as error:
        if "conversion error" in str(error):
            raise _Unconvertible from None
        ragged = _ragged_row(path, len(header), delimiter) if "columns, got" in str(error) else None
        if ragged is not None:
            raise RecordingFormatError(path, f"row has {ragged[1]} fields; the header has {len(header)} columns",
                                       row=ragged[0]) from None
        raise RecordingFormatError(path, f"not a valid CSV table: {error}") from None
    except (OSError, pa.ArrowException) as error:
        raise RecordingFormatError(path, f"cannot read file: {error}") from None


def _ragged_row(path: Path, columns: int, delimiter: str) -> tuple[int, int] | None:
    """(1-based data row, field count) of the first row of ``path`` whose field count is not ``columns``, or None."""
    try:
        with open_text(path) as handle:
            rows = csv.reader(handle, delimiter=delimiter)
            next(rows, None)
            for number, fields in enumerate(rows, start=1):
                if len(fields) != columns:
                    return number, len(fields)
    except (*UNREADABLE, csv.Error) as error:
        raise RecordingFormatError(path, f"cannot read file: {error}") from None
    return None


def _cell_text(path: Path, column: str, row: int, delimiter: str) -> str:
    """The text of ``column`` at 1-based data ``row`` exactly as the file holds it."""
    header = read_header(path, delimiter)
    texts = _arrow_table(path, header, [column], {column: pa.string()}, delimiter).column(column)
    return texts[row - 1].as_py()


def _first_row(mask: np.ndarray) -> int:
    """1-based data row of the first True in ``mask``."""
    return int(np.flatnonzero(mask)[0]) + 1


_EMPTY = {"int": np.int64, "float": np.float64, "str": object}


def _convert(path: Path, column: Column, values: pa.ChunkedArray, delimiter: str) -> np.ndarray:
    """``values`` (float64, or text where a cell is no number) as the column's numpy array, checked."""
    if len(values) == 0:  # a header without data rows
        return np.zeros(0, dtype=_EMPTY[column.kind])
    if column.kind == "str":
        return np.asarray(values.to_numpy(zero_copy_only=False), dtype=object)
    if values.null_count:
        row = _first_row(values.is_null().to_numpy(zero_copy_only=False))
        raise RecordingFormatError(path, f"empty value; expected {_expected(column)}", column=column.name, row=row)
    if pa.types.is_string(values.type):
        values = _numbers_of_text(path, column, values.combine_chunks())
    array = values.to_numpy()
    bad = ~np.isfinite(array)
    if bad.any():
        row = _first_row(bad)
        raise RecordingFormatError(
            path, f"value {array[row - 1]} is not finite; expected {_expected(column)}", column=column.name, row=row
        )
    if column.kind == "int":
        return _integers(path, column, array, delimiter)
    return array


def _numbers_of_text(path: Path, column: Column, texts: pa.Array) -> pa.Array:
    """float64 of text cells (padding spaces allowed); RecordingFormatError at the first cell that is no number."""
    trimmed = pc.utf8_trim_whitespace(texts)
    try:
        return pc.cast(trimmed, pa.float64())
    except pa.ArrowInvalid:
        row = first_unparsable(trimmed) + 1
    text = texts[row - 1].as_py()
    found = f"value {text!r} is not" if text else "empty value; expected"
    raise RecordingFormatError(path, f"{found} {_expected(column)}", column=column.name, row=row)


def _integers(path: Path, column: Column, array: np.ndarray, delimiter: str) -> np.ndarray:
    """int64 of finite float64 values; RecordingFormatError at the first fractional one or one beyond ±2^53."""
    fractional = array != np.round(array)
    if fractional.any():
        row = _first_row(fractional)
        raise RecordingFormatError(path, f"value {array[row - 1]} is not an integer", column=column.name, row=row)
    beyond = np.abs(array) > MAX_EXACT_INTEGER
    if beyond.any():
        row = _first_row(beyond)
        written = _cell_text(path, column.name, row, delimiter)
        raise RecordingFormatError(path, f"value {written!r} is not an integer within ±2^53", column=column.name,
                                   row=row)
    return array.astype(np.int64)


def first_unparsable(texts: pa.Array, target: pa.DataType = pa.float64()) -> int:
    """Index of the first text pyarrow cannot cast to ``target`` (one of them cannot): bisection on prefixes."""
    low, high = 0, len(texts) - 1
    while low < high:
        middle = (low + high) // 2
        try:
            pc.cast(texts.slice(0, middle + 1), target)
            low = middle + 1
        except pa.ArrowInvalid:
            high = middle
    return low


def _expected(column: Column) -> str:
    return {"int": "an integer", "float": "a finite number"}[column.kind]


#: A decimal number as the datasets write them (Python's float() would also take "1_0", "inf" or "nan").
_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def split_list(path: Path, column: str, texts: np.ndarray, kind: Kind = "float") -> list[list]:
    """Split ``;``-separated list cells (exiD lane columns, highD lane markings); an empty cell is an empty list."""
    cast = float if kind == "float" else int
    result = []
    for index, text in enumerate(texts):
        text = (text or "").strip()
        items = [item.strip() for item in text.split(";") if item.strip()]
        if not all(_DECIMAL.fullmatch(item) for item in items):
            raise RecordingFormatError(
                path, f"value {text!r} is not a ';'-separated list of numbers", column=column, row=index + 1
            )
        items = [cast(float(item)) for item in items]
        if kind == "float" and not all(np.isfinite(items)):
            raise RecordingFormatError(path, f"list {text!r} holds a non-finite number", column=column, row=index + 1)
        result.append(items)
    return result


def run_starts(ids: np.ndarray) -> np.ndarray:
    """(B,) int64 first row of each run of equal consecutive ``ids`` (empty for no rows)."""
    if len(ids) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([[0], np.flatnonzero(ids[1:] != ids[:-1]) + 1])


def write_csv(path: Path, table: pa.Table) -> None:
    """The CSV file of ``table`` at ``path``: an unquoted header line, then the rows unquoted (as the released
    files); floats in their shortest exact form, string columns as they are."""
    with open(path, "wb") as handle:
        handle.write((",".join(table.column_names) + "\n").encode("utf-8"))
        if table.num_rows:
            pacsv.write_csv(table, handle, write_options=pacsv.WriteOptions(include_header=False,
                                                                            quoting_style="none"))
