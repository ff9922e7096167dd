"""Validated CSV reading, file location and atomic writes."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from simcars.replay import RecordingFormatError, find_recording, recording_ids
from simcars.replay.atomic import atomic_paths
from simcars.replay.tables import Column, read_table, split_list

COLUMNS = [Column("id", "int"), Column("x", "float"), Column("name", "str"), Column("extra", "float", optional=True)]


def _write(tmp_path, text: str):
    path = tmp_path / "t.csv"
    path.write_text(text)
    return path


def test_reads_typed_columns(tmp_path):
    path = _write(tmp_path, "id,x,name,unused\n1,2.5,Car,q\n2,3,Truck,r\n")
    table = read_table(path, COLUMNS)
    assert table["id"].dtype == np.int64 and table["id"].tolist() == [1, 2]
    assert table["x"].tolist() == [2.5, 3.0] and table["name"].tolist() == ["Car", "Truck"]
    assert "extra" not in table


@pytest.mark.parametrize("text, column, row, message", [
    ("id,x\n1,2\n", "name", None, "missing column"),
    ("id,x,name\n1,2,a\n2,abc,b\n", "x", 2, "'abc' is not a finite number"),
    ("id,x,name\n1,2,a\n2,nan,b\n", "x", 2, "not finite"),
    ("id,x,name\n1,inf,a\n", "x", 1, "not finite"),
    ("id,x,name\n1,2,a\n2.5,3,b\n", "id", 2, "not an integer"),
    ("id,x,name\n1,,a\n", "x", 1, "empty value"),
])
def test_bad_values_name_file_column_and_row(tmp_path, text, column, row, message):
    path = _write(tmp_path, text)
    with pytest.raises(RecordingFormatError, match=message) as error:
        read_table(path, COLUMNS)
    assert error.value.path == str(path) and error.value.column == column and error.value.row == row
    assert str(path) in str(error.value)


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(RecordingFormatError, match="file not found"):
        read_table(tmp_path / "absent.csv", COLUMNS)
    with pytest.raises(RecordingFormatError, match="empty"):
        read_table(_write(tmp_path, ""), COLUMNS)


def test_split_list_cells(tmp_path):
    cells = np.array(["1;2.5", "", "3"], dtype=object)
    assert split_list(tmp_path, "c", cells) == [[1.0, 2.5], [], [3.0]]
    with pytest.raises(RecordingFormatError, match="row 2"):
        split_list(tmp_path, "c", np.array(["1", "a;b"], dtype=object))


def test_find_recording_accepts_both_prefixes_and_scene_stems(tmp_path):
    for stem in ("05", "7", "scene-1-2_follows_1-1_independent"):
        sep = "-" if stem.startswith("scene") else "_"
        for part in ("recordingMeta", "tracksMeta", "tracks"):
            (tmp_path / f"{stem}{sep}{part}.csv").write_text("x\n")
    assert find_recording(tmp_path, 5).tracks.name == "05_tracks.csv"
    assert find_recording(tmp_path, 7).tracks.name == "7_tracks.csv"
    assert find_recording(tmp_path, "scene-1-2_follows_1-1_independent").tracks_meta.name.endswith("-tracksMeta.csv")
    assert recording_ids(tmp_path) == [5, 7]
    with pytest.raises(RecordingFormatError, match="no recording 9"):
        find_recording(tmp_path, 9)
    (tmp_path / "05_tracks.csv").unlink()
    with pytest.raises(RecordingFormatError, match="incomplete"):
        find_recording(tmp_path, 5)


def test_atomic_paths_replace_all_or_nothing(tmp_path):
    first, second = tmp_path / "a.csv", tmp_path / "b.csv"
    first.write_text("old a")
    with pytest.raises(RuntimeError):
        with atomic_paths(first, second) as (ta, tb):
            ta.write_text("new a")
            raise RuntimeError("disk full")
    assert first.read_text() == "old a" and not second.exists()
    assert sorted(os.listdir(tmp_path)) == ["a.csv"]
    with atomic_paths(first, second) as (ta, tb):
        ta.write_text("new a")
        tb.write_text("new b")
    assert first.read_text() == "new a" and second.read_text() == "new b"


def test_format_errors_survive_pickling():
    """Worker processes (process pools, Ray) send errors back pickled."""
    import pickle

    from simcars.replay.errors import MapFormatError, RecordingFormatError

    for error in (RecordingFormatError("a.csv", "bad", column="x", row=3), MapFormatError("m.osm", "bad")):
        copy = pickle.loads(pickle.dumps(error))
        assert type(copy) is type(error) and str(copy) == str(error)
        assert (copy.path, copy.column, copy.row) == (error.path, error.column, error.row)


# ------------------------------------------------------------------------------------------ hostile files (issue 15)

@pytest.mark.parametrize("header", ["id, x, name", '"id","x","name"', ' "id" ,x , name', "\ufeffid,x,name"])
def test_headers_with_spaces_quotes_or_a_byte_order_mark_are_read(tmp_path, header):
    path = _write(tmp_path, f"{header}\n1,2.5,Car\n2,3,Truck\n")
    table = read_table(path, COLUMNS)
    assert table["id"].tolist() == [1, 2] and table["x"].tolist() == [2.5, 3.0]
    assert table["name"].tolist() == ["Car", "Truck"]


@pytest.mark.parametrize("text, row, fields", [
    ("id,x,name\n1,2,a\n2,3,b\n3,4\n4,5,c\n", 3, 2),
    ("id,x,name\n1,2,a\n2,3,b,extra\n", 2, 4),
])
def test_a_short_or_long_row_names_file_and_row(tmp_path, text, row, fields):
    path = _write(tmp_path, text)
    with pytest.raises(RecordingFormatError, match=f"has {fields} fields; the header has 3 columns") as error:
        read_table(path, COLUMNS)
    assert error.value.path == str(path) and error.value.row == row


@pytest.mark.parametrize("written", ["1e20", "100000000000000000000", "-9.3e18"])
def test_an_integer_beyond_int64_is_reported_as_written(tmp_path, written):
    path = _write(tmp_path, f"id,x,name\n1,2,a\n{written},3,b\n")
    with pytest.raises(RecordingFormatError, match=f"value '{written}' is not an integer within") as error:
        read_table(path, COLUMNS)
    assert (error.value.column, error.value.row) == ("id", 2)
    assert "-9223372036854775808" not in str(error.value)


@pytest.mark.parametrize("text, written", [("id,x,name\n1,2,a\n2,1_0,b\n", "1_0"), ("id,x,name\n1, ,a\n", " ")])
def test_text_python_reads_as_a_number_but_arrow_does_not_is_located(tmp_path, text, written):
    path = _write(tmp_path, text)
    with pytest.raises(RecordingFormatError, match=f"value '{written}' is not a finite number") as error:
        read_table(path, COLUMNS)
    assert error.value.column == "x"


def _gzip_of(tmp_path, rows: int = 20000):
    import gzip

    text = "id,x,name\n" + "".join(f"{k},{k * 0.5},car\n" for k in range(rows))
    path = tmp_path / "t.csv.gz"
    path.write_bytes(gzip.compress(text.encode(), mtime=0))
    return path


@pytest.mark.parametrize("damage", ["truncate", "flip", "checksum"])
def test_a_truncated_or_corrupted_gzip_file_is_a_located_error(tmp_path, damage):
    path = _gzip_of(tmp_path)
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        data[len(data) // 2] ^= 0xFF
    else:
        data[-6] ^= 0xFF                                         # the CRC-32 of the gzip trailer
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingFormatError, match="cannot read") as error:
        read_table(path, COLUMNS)
    assert error.value.path == str(path)


@pytest.mark.parametrize("text, column, written", [
    ("id,x,name\n1,2,a\n0x1F,3,b\n", "id", "0x1F"),            # pyarrow's integer parser reads this as 31
    ("id,x,name\n1,2,a\n2,0X10,b\n", "x", "0X10"),             # an all-integer float column is parsed as int too
    ("id,x,name\n1,2,a\n2,3,b\n3,+0x2,c\n", "x", "+0x2"),
])
def test_only_decimal_numbers_are_read(tmp_path, text, column, written):
    path = _write(tmp_path, text)
    with pytest.raises(RecordingFormatError, match=f"value '{re.escape(written)}' is not an? ") as error:
        read_table(path, COLUMNS)
    assert (error.value.column, error.value.row) == (column, text.count("\n") - 1)


@pytest.mark.parametrize("cell", ["8.5;1_2", "8.5;inf", "8.5;0x1F", "nan"])
def test_list_cells_hold_only_decimal_numbers(tmp_path, cell):
    with pytest.raises(RecordingFormatError, match="list"):
        split_list(tmp_path, "c", np.array([cell], dtype=object))


def test_an_empty_cell_before_a_text_cell_is_reported_as_empty(tmp_path):
    path = _write(tmp_path, "id,x,name\n1,,a\n2,abc,b\n")
    with pytest.raises(RecordingFormatError, match="empty value; expected a finite number") as error:
        read_table(path, COLUMNS)
    assert (error.value.column, error.value.row) == ("x", 1)


@pytest.mark.parametrize("data, column, row", [
    (b"id,x,na\xffme\n1,2,a\n", None, 0),
    (b"id,x,name\n1,2,a\n2,3,\xffb\n", "name", 2),
    (b"id,x,name\n1,2,a\n2,3\x80,b\n", "x", 2),
])
def test_bytes_that_are_not_utf8_are_located(tmp_path, data, column, row):
    path = tmp_path / "t.csv"
    path.write_bytes(data + b"".join(b"%d,1,c\n" % k for k in range(3, 20000)))  # past the first read block
    with pytest.raises(RecordingFormatError, match="not UTF-8 text") as error:
        read_table(path, COLUMNS)
    assert (error.value.path, error.value.column, error.value.row) == (str(path), column, row)


def test_a_column_named_twice_is_rejected(tmp_path):
    path = _write(tmp_path, "id,x,name,x\n1,2,a,3\n")
    with pytest.raises(RecordingFormatError, match="the header names this column 2 times; expected it once") as error:
        read_table(path, COLUMNS)
    assert error.value.column == "x"


def test_a_semicolon_file_reports_a_big_integer_as_written(tmp_path):
    path = _write(tmp_path, "id;x;name\n1e20;2;a\n")
    with pytest.raises(RecordingFormatError, match="value '1e20' is not an integer within"):
        read_table(path, COLUMNS, delimiter=";")
