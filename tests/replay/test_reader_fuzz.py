"""Random corruptions of the built-in highD files fed to the reader (issue 15): every outcome is either a typed error
naming the corrupted file, or a Recording equal to the one the intact files give (a corruption the format cannot
tell from the original: a gzip header byte nothing reads, two equal lines swapped, a column no reader uses).

Corruptions act on the gzip bytes (truncation, flipped bits, removed or inserted bytes: the gzip checksum catches
any change of the contents) or on the decompressed text, recompressed: lines cut off at the end (as an interrupted
copy leaves them), a removed, repeated or swapped line, a number or lane-marking cell replaced by text that is none,
a byte that is not UTF-8 inserted anywhere.
(Text is cut at line ends: a cut inside the last cell of recordingMeta's single row can leave a shorter but valid
lane-marking list, which no reader could tell from an intact one; cuts inside the gzip stream are caught.)"""

from __future__ import annotations

import gzip
import shutil
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from simcars.replay import Recording, RecordingFormatError, read_highd
from simcars.replay.builtin import builtin_dir
from simcars.replay.highd import RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS

SOURCE = builtin_dir("highd")
PARTS = {"recordingMeta": RECORDING_META_COLUMNS, "tracksMeta": TRACKS_META_COLUMNS, "tracks": TRACKS_COLUMNS}
ORIGINAL = read_highd(SOURCE, 1)
TEXT = {part: gzip.decompress((SOURCE / f"01_{part}.csv.gz").read_bytes()).decode() for part in PARTS}
#: Cells that are neither a number nor a lane-marking list.
NOT_A_NUMBER = ["", "abc", "nan", "-inf", "1e400", "--1", "0x1F", "1_0", "true", "1.2.3", "\u00e4"]
#: Bytes that cannot appear in the UTF-8 of an ASCII text.
NOT_UTF8 = [b"\xff", b"\x80", b"\xc3"]


def _cell_columns(part: str) -> list[str]:
    """The columns of ``part`` whose cells must be numbers (or ';'-lists of numbers: the lane markings)."""
    header = TEXT[part].split("\n", 1)[0].split(",")
    typed = {c.name for c in PARTS[part] if c.kind != "str"} | {"upperLaneMarkings", "lowerLaneMarkings"}
    return [name for name in header if name in typed]


@st.composite
def corruptions(draw) -> tuple[str, bytes]:
    """(part, its corrupted .csv.gz bytes)."""
    part = draw(st.sampled_from(sorted(PARTS)))
    text = TEXT[part]
    lines = text.split("\n")[:-1]
    kind = draw(st.sampled_from(["truncate bytes", "flip bits", "drop bytes", "insert bytes", "cut lines",
                                 "drop line", "repeat line", "swap lines", "bad cell", "not utf-8"]))
    if kind.endswith("bytes") or kind == "flip bits":
        data = bytearray((SOURCE / f"01_{part}.csv.gz").read_bytes())
        at = draw(st.integers(0, len(data) - 1))
        if kind == "truncate bytes":
            return part, bytes(data[:at])
        if kind == "flip bits":
            data[at] ^= draw(st.integers(1, 255))
        elif kind == "drop bytes":
            del data[at:at + draw(st.integers(1, 64))]
        else:
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        return part, bytes(data)
    if kind == "not utf-8":
        data = text.encode()
        at = draw(st.integers(0, len(data)))
        return part, gzip.compress(data[:at] + draw(st.sampled_from(NOT_UTF8)) + data[at:], compresslevel=1, mtime=0)
    row = draw(st.integers(0, len(lines) - 1))
    if kind == "cut lines":
        text = "\n".join(lines[:row]) + draw(st.sampled_from(["", "\n"]))
    elif kind == "drop line":
        text = "\n".join(lines[:row] + lines[row + 1:]) + "\n"
    elif kind == "repeat line":
        text = "\n".join(lines[:row + 1] + lines[row:]) + "\n"
    elif kind == "swap lines" and row + 1 < len(lines):
        text = "\n".join(lines[:row] + [lines[row + 1], lines[row]] + lines[row + 2:]) + "\n"
    elif kind == "bad cell":
        header = lines[0].split(",")
        column = header.index(draw(st.sampled_from(_cell_columns(part))))
        row = max(row, 1)
        cells = lines[row].split(",")
        cells[column] = draw(st.sampled_from(NOT_A_NUMBER))
        text = "\n".join(lines[:row] + [",".join(cells)] + lines[row + 1:]) + "\n"
    return part, gzip.compress(text.encode(), compresslevel=1, mtime=0)


def _same(a: Recording, b: Recording) -> bool:
    """Whether two recordings hold the same meta, map and tracks (every array equal)."""
    if repr(a.meta) != repr(b.meta) or a.track_ids != b.track_ids or a.road_map.lane_ids != b.road_map.lane_ids:
        return False
    for lane_id in a.road_map.lane_ids:
        x, y = a.road_map.lane(lane_id), b.road_map.lane(lane_id)
        if not (np.array_equal(x.left_boundary, y.left_boundary) and np.array_equal(x.right_boundary,
                                                                                     y.right_boundary)):
            return False
    arrays = ("frames", "position", "heading", "velocity", "acceleration", "lane_ids")
    scalars = ("length", "width", "vehicle_class", "driving_direction")
    return all(all(np.array_equal(getattr(s, n), getattr(t, n)) for n in arrays)
               and all(getattr(s, n) == getattr(t, n) for n in scalars)
               for s, t in zip(a.tracks.values(), b.tracks.values()))


@settings(max_examples=24, deadline=None)
@given(corruptions())
def test_a_corrupted_builtin_recording_gives_a_located_error_or_the_same_recording(corruption):
    part, data = corruption
    with tempfile.TemporaryDirectory() as folder:
        for name in PARTS:
            shutil.copyfile(SOURCE / f"01_{name}.csv.gz", Path(folder) / f"01_{name}.csv.gz")
        corrupted = Path(folder) / f"01_{part}.csv.gz"
        corrupted.write_bytes(data)
        try:
            recording = read_highd(folder, 1)
        except RecordingFormatError as error:
            assert corrupted.name in str(error), f"{type(error).__name__} does not name {corrupted.name}: {error}"
        else:
            assert _same(recording, ORIGINAL)
