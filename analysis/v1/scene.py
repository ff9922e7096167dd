"""A highD recording in SimCARS v1's conventions (docs/simcars-v1.md, "Agents and scenes"), as dense per-frame arrays.

Per vehicle: centre p (the Recording's box centre, m), velocity vector u (m/s) as recorded, a fixed heading θ from
the driving direction (1 → π, 2 → 0; yaw rate 0), speed v = u·(cos θ, sin θ) and longitudinal acceleration a
(the recorded acceleration projected the same way), length and width (m), and highD's TTC (s; the ``ttc`` column,
∞ where it is ≤ 0). Frames are rows 0..F−1 of the recording's frame range; arrays are (F, N) with N the tracks in
id order, zero (∞ for TTC) where a track is not recorded.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simcars.replay import Column, Recording, SceneError, find_recording, read_table

__all__ = ["V1Scene", "v1_scene", "read_highd_ttc"]


@dataclass(frozen=True, eq=False)
class V1Scene:
    """The recorded state of every vehicle (module docstring).

    Attributes:
        recording: the Recording (its road map steers the simulated vehicles).
        first_frame: recording frame of row 0.  dt: frame step (s).
        ids: (N,) track ids.  first, last: (N,) first / last row of each track.
        present: (F, N) bool.  px, py, ux, uy, speed, accel, ttc: (F, N) float.
        heading: (N,) rad.  length, width: (N,) m.
    """

    recording: Recording
    first_frame: int
    dt: float
    ids: np.ndarray
    first: np.ndarray
    last: np.ndarray
    present: np.ndarray
    px: np.ndarray
    py: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    ttc: np.ndarray
    heading: np.ndarray
    length: np.ndarray
    width: np.ndarray

    @property
    def frames(self) -> int:
        return self.present.shape[0]

    def column(self, track_id: int) -> int:
        """Column of ``track_id``; SceneError if the recording has no such track."""
        k = int(np.searchsorted(self.ids, track_id))
        if k == len(self.ids) or self.ids[k] != track_id:
            raise SceneError(f"recording {self.recording.source or self.recording.meta.recording_id} has no track "
                             f"{track_id}")
        return k


def v1_scene(recording: Recording, ttc: Mapping[int, np.ndarray]) -> V1Scene:
    """The V1Scene of a highD ``recording`` with ``ttc`` (track id → (T,) highD TTC, s; ≤ 0 means none).

    SceneError for a track without a highD driving direction (1 or 2) or without a TTC of its length."""
    tracks = list(recording.tracks.values())
    if not tracks:
        raise SceneError(f"recording {recording.source or recording.meta.recording_id} has no tracks")
    origin, end = recording.frame_range
    shape = (end - origin + 1, len(tracks))
    arrays = {name: np.zeros(shape) for name in ("px", "py", "ux", "uy", "speed", "accel")}
    present = np.zeros(shape, dtype=bool)
    ttc_rows = np.full(shape, np.inf)
    heading = np.empty(len(tracks))
    for n, track in enumerate(tracks):
        if track.driving_direction not in (1, 2):
            raise SceneError(f"SimCARS v1 needs highD tracks: track {track.id} of {recording.source} has driving "
                             f"direction {track.driving_direction} (expected 1 or 2)")
        rows = slice(track.first_frame - origin, track.last_frame - origin + 1)
        sign = 1.0 if track.driving_direction == 2 else -1.0
        heading[n] = 0.0 if sign > 0 else np.pi
        present[rows, n] = True
        arrays["px"][rows, n], arrays["py"][rows, n] = track.position.T
        arrays["ux"][rows, n], arrays["uy"][rows, n] = track.velocity.T
        arrays["speed"][rows, n] = sign * track.velocity[:, 0]
        arrays["accel"][rows, n] = sign * track.acceleration[:, 0]
        values = np.asarray(ttc.get(track.id, ()), dtype=np.float64)
        if values.shape != (len(track),):
            raise SceneError(f"track {track.id}: TTC must have one value per frame ({len(track)}), got shape "
                             f"{values.shape}")
        ttc_rows[rows, n] = np.where(values > 0, values, np.inf)
    first = np.array([t.first_frame - origin for t in tracks])
    last = np.array([t.last_frame - origin for t in tracks])
    return V1Scene(recording, origin, recording.meta.frame_step, np.array([t.id for t in tracks]), first, last,
                   present, ttc=ttc_rows, heading=heading, length=np.array([t.length for t in tracks]),
                   width=np.array([t.width for t in tracks]), **arrays)


def read_highd_ttc(recording: Recording) -> dict[int, np.ndarray]:
    """highD's ``ttc`` column (s) of the tracks file ``recording`` was read from (``read_highd`` sets its
    ``source``), per track id in frame order. SceneError for a recording not read from highD files;
    RecordingFormatError naming the file if it lacks the column."""
    if recording.meta.dataset != "highd" or recording.source is None:
        raise SceneError(f"SimCARS v1 reads highD's ttc column, so it needs a recording read from highD files; "
                         f"got a {recording.meta.dataset} recording from {recording.source or 'memory'}")
    source = Path(recording.source)
    files = find_recording(source.parent, source.name)
    table = read_table(files.tracks, [Column("id", "int"), Column("frame", "int"), Column("ttc", "float")])
    order = np.lexsort((table["frame"], table["id"]))
    ids, ttc = table["id"][order], table["ttc"][order]
    starts = np.flatnonzero(np.concatenate([[True], ids[1:] != ids[:-1]]))
    ends = np.concatenate([starts[1:], [len(ids)]])
    return {int(ids[s]): ttc[s:e] for s, e in zip(starts, ends)}
