"""The consistency checks of an inD-family recording's parsed tables (docs/datasets.md, inD, rounD, exiD and uniD):
recording ids, track ids, contiguous frames, lifetimes that agree between the files, physical values and exiD's
lane and neighbour columns."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..checks import MAX_SIZE_M, check_bounds, fail_first
from ..files import RecordingFiles
from ..tables import run_starts
from .columns import EXID_ID_COLUMNS, EXID_LIST_COLUMNS, NO_VEHICLE

__all__ = ["meta_rows", "validate_tables"]


def meta_rows(meta_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Row of each of ``ids`` in tracksMeta (ids known to be present)."""
    order = np.argsort(meta_ids, kind="stable")
    return order[np.searchsorted(meta_ids[order], ids)]


def validate_tables(files: RecordingFiles, dataset: str, meta: dict, tracks_meta: dict, tracks: dict) -> None:
    """RecordingFormatError at the first row of the parsed tables that breaks a rule of ``read_levelx_tables``."""
    recording_id = meta["recordingId"]
    for path, table in ((files.tracks_meta, tracks_meta), (files.tracks, tracks)):
        values = table["recordingId"]
        fail_first(path, "recordingId", values != recording_id,
                   lambda r, values=values: f"value {values[r]} differs from recordingId {recording_id} in "
                                            f"{files.recording_meta.name}")
    _validate_tracks_meta(files.tracks_meta, tracks_meta)
    _validate_tracks(files, tracks_meta, tracks)
    if dataset == "exid":
        _validate_exid(files.tracks, tracks_meta["trackId"], tracks)


def _validate_tracks_meta(path: Path, tm: dict) -> None:
    ids = tm["trackId"]
    order = np.argsort(ids, kind="stable")
    repeated = np.zeros(len(ids), dtype=bool)
    repeated[order[1:][ids[order][1:] == ids[order][:-1]]] = True
    fail_first(path, "trackId", repeated, lambda r: f"track id {ids[r]} appears twice")
    first, last, count = tm["initialFrame"], tm["finalFrame"], tm["numFrames"]
    fail_first(path, "initialFrame", first < 0, lambda r: f"value {first[r]} is negative; frames start at 0")
    fail_first(path, "finalFrame", last < first,
               lambda r: f"value {last[r]} is before initialFrame {first[r]} of track {ids[r]}")
    fail_first(path, "numFrames", count != last - first + 1,
               lambda r: f"value {count[r]} of track {ids[r]}; expected finalFrame - initialFrame + 1 = "
                         f"{last[r] - first[r] + 1}")
    _validate_physical(path, tm)


#: Columns of the physical checks (``checks``): positions (m) and speeds (m/s) of tracks.csv.
_POSITION_COLUMNS = ("xCenter", "yCenter")
_SPEED_COLUMNS = ("xVelocity", "yVelocity", "lonVelocity", "latVelocity")


def _validate_physical(path: Path, table: dict) -> None:
    """RecordingFormatError at the first physically impossible value of ``table``: sizes in [0, MAX_SIZE_M] m (VRUs
    have 0), |position| <= MAX_COORDINATE_M, |speed| <= MAX_SPEED_MS."""
    for name in ("width", "length"):
        values = table[name]
        fail_first(path, name, values < 0,
                   lambda r, values=values: f"value {values[r]} is negative; expected a size >= 0 m")
        fail_first(path, name, ~(values <= MAX_SIZE_M),
                   lambda r, values=values: f"value {values[r]}; expected a size of at most {MAX_SIZE_M:g} m")
    check_bounds(path, table, _POSITION_COLUMNS, _SPEED_COLUMNS)


def _validate_tracks(files: RecordingFiles, tm: dict, t: dict) -> None:
    path = files.tracks
    ids, frames = t["trackId"], t["frame"]
    _validate_physical(path, t)
    fail_first(path, "frame", frames < 0, lambda r: f"value {frames[r]} is negative; frames start at 0")
    starts = run_starts(ids)
    block_ids = ids[starts]
    order = np.argsort(block_ids, kind="stable")
    again = np.zeros(len(ids), dtype=bool)
    again[starts[order[1:][block_ids[order][1:] == block_ids[order][:-1]]]] = True
    fail_first(path, "trackId", again, lambda r: f"rows of track {ids[r]} are not contiguous: the track "
                                                 "appears again here after rows of other tracks")
    step = np.diff(frames)
    inside = np.ones(len(step), dtype=bool)
    inside[starts[1:] - 1] = False
    step_bad = np.zeros(len(ids), dtype=bool)
    step_bad[1:] = inside & (step != 1)

    def describe_step(r: int) -> str:
        previous, current = frames[r - 1], frames[r]
        if current == previous:
            return f"duplicate frame {current} of track {ids[r]}"
        if current > previous:
            return f"gap in track {ids[r]}: frame {previous} is followed by {current}; expected {previous + 1}"
        return f"frames of track {ids[r]} descend: {previous} is followed by {current}"

    fail_first(path, "frame", step_bad, describe_step)
    meta_ids = tm["trackId"]
    known = np.isin(block_ids, meta_ids)
    unknown_row = np.zeros(len(ids), dtype=bool)
    unknown_row[starts[~known]] = True
    fail_first(path, "trackId", unknown_row, lambda r: f"track {ids[r]} is not in {files.tracks_meta.name}")
    fail_first(files.tracks_meta, "trackId", ~np.isin(meta_ids, block_ids),
               lambda r: f"track {meta_ids[r]} has no rows in {path.name}")
    meta_row = meta_rows(meta_ids, block_ids)
    lengths = np.diff(np.append(starts, len(ids)))
    initial = np.repeat(tm["initialFrame"][meta_row], lengths)
    first_bad = np.zeros(len(ids), dtype=bool)
    first_bad[starts] = frames[starts] != initial[starts]
    fail_first(path, "frame", first_bad, lambda r: f"track {ids[r]} starts at frame {frames[r]}; "
               f"{files.tracks_meta.name} says initialFrame {initial[r]}")
    count_bad = np.zeros(len(meta_ids), dtype=bool)
    count_bad[meta_row] = lengths != tm["numFrames"][meta_row]
    counts = np.zeros(len(meta_ids), dtype=np.int64)
    counts[meta_row] = lengths
    fail_first(files.tracks_meta, "numFrames", count_bad,
               lambda r: f"value {tm['numFrames'][r]} of track {meta_ids[r]}, but {path.name} has {counts[r]} rows")
    lifetime = t["trackLifetime"]
    fail_first(path, "trackLifetime", lifetime != frames - initial,
               lambda r: f"value {lifetime[r]}; expected frame - initialFrame = {frames[r] - initial[r]}")


def _validate_exid(path: Path, track_ids: np.ndarray, t: dict) -> None:
    lanelets = t["laneletId"].counts
    for name, kind in EXID_LIST_COLUMNS.items():
        if kind == "float":
            counts = t[name].counts
            fail_first(path, name, counts != lanelets,
                       lambda r, counts=counts: f"list has {counts[r]} entries but laneletId has {lanelets[r]}")
    change = t["laneChange"]
    fail_first(path, "laneChange", (change != 0) & (change != 1), lambda r: f"value {change[r]}; expected 0 or 1")
    for name in EXID_ID_COLUMNS:
        values = t[name]
        fail_first(path, name, (values != NO_VEHICLE) & ~np.isin(values, track_ids),
                   lambda r, values=values: f"value {values[r]} is neither -1 nor a track id of this recording")
    for name in ("leftAlongsideId", "rightAlongsideId"):
        column = t[name]
        bad_value = ~np.isin(column.values, track_ids)
        bad = np.zeros(len(column), dtype=bool)
        bad[np.searchsorted(column.offsets, np.flatnonzero(bad_value), side="right") - 1] = True
        fail_first(path, name, bad,
                   lambda r, column=column: f"list {column[r].tolist()} names ids that are no track of this recording")
