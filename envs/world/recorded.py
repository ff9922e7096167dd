"""Recorded states of bodies, derived from the logged positions and headings as the reference does (docs/method.md,
"Recorded bodies").

For each track (frames k = 0..T−1, dt = 1/frame rate s):

    v(k) = (p(k) − p(k−1))/dt          (k ≥ 1; undefined at the first frame)
    a(k) = (v(k+1) − v(k))/dt          (1 ≤ k ≤ T−2)
    ω(k) = (θ(k) − θ(k−1))/dt          (k ≥ 1)
    α(k) = (ω(k+1) − ω(k))/dt          (1 ≤ k ≤ T−2)

The heading θ is the *unwrapped* heading by default. The reference differences the raw heading (highD:
atan2(yVelocity, xVelocity) in (−π, π]; inD family: the file's degrees in [0, 2π)), so a vehicle driving towards −x
whose tiny lateral velocity changes sign gets yaw-rate spikes of ±2π/dt ≈ ±157 rad/s (docs/deviations.md, "Heading
unwrapping"); ``unwrap_heading=False`` reproduces that. The recorded velocity is the backward difference of positions,
not the file's velocity columns (the reference's back-propagation through its buffers). Undefined values are stored as 0
with a validity mask; a simulation can start only where a(k) exists (not at a track's first or last frame).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simcars.replay import Recording, Track

#: Fields of ``RecordedStates.values`` (first axis), in order.
RECORDED_FIELDS = ("px", "py", "heading", "vx", "vy", "yaw_rate", "ax", "ay", "yaw_accel")


def raw_heading(track: Track, dataset: str) -> np.ndarray:
    """The heading (rad, SimCARS frame) before unwrapping, as the reference reads it: for highD
    atan2(v_y, v_x) of the recorded velocity (the mirror image of the reference's atan2(yVelocity, xVelocity) in
    the image frame), otherwise the heading reduced to [0, 2π) like the files' degrees."""
    if dataset == "highd":
        return np.arctan2(track.velocity[:, 1], track.velocity[:, 0])
    return np.mod(track.heading, 2.0 * math.pi)


def derive_track(position: np.ndarray, heading: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """Backward/forward differences of one track: position (T, 2) m, heading (T,) rad, step dt s.

    Returns (T,) arrays ``vx, vy, yaw_rate, ax, ay, yaw_accel`` (0 where undefined) and the masks
    ``velocity_valid`` (v and ω exist) and ``accel_valid`` (a and α exist).
    """
    count = len(heading)
    velocity = np.zeros((count, 2))
    yaw_rate = np.zeros(count)
    accel = np.zeros((count, 2))
    yaw_accel = np.zeros(count)
    velocity[1:] = (position[1:] - position[:-1]) / dt
    yaw_rate[1:] = (heading[1:] - heading[:-1]) / dt
    accel[1:-1] = (velocity[2:] - velocity[1:-1]) / dt
    yaw_accel[1:-1] = (yaw_rate[2:] - yaw_rate[1:-1]) / dt
    velocity_valid = np.arange(count) >= 1
    accel_valid = velocity_valid & (np.arange(count) <= count - 2)
    return {"vx": velocity[:, 0], "vy": velocity[:, 1], "yaw_rate": yaw_rate, "ax": accel[:, 0],
            "ay": accel[:, 1], "yaw_accel": yaw_accel, "velocity_valid": velocity_valid, "accel_valid": accel_valid}


@dataclass(frozen=True, eq=False)
class RecordedStates:
    """The recorded states of N bodies over the frames ``first_frame .. first_frame + T − 1`` (read-only).

    Attributes:
        first_frame: frame of row 0.
        values: (9, T, N) float64, the fields RECORDED_FIELDS: position (m), heading (rad), velocity (m/s),
            yaw rate (rad/s), acceleration (m/s²), yaw acceleration (rad/s²); 0 where undefined.
        present: (T, N) bool, the body is recorded at that frame.
        velocity_valid, accel_valid: (T, N) bool, v/ω resp. a/α exist (present and not the first / last frame).
    """

    first_frame: int
    values: np.ndarray
    present: np.ndarray
    velocity_valid: np.ndarray
    accel_valid: np.ndarray

    @property
    def frames(self) -> int:
        return self.present.shape[0]

    @property
    def last_frame(self) -> int:
        return self.first_frame + self.frames - 1

    def field(self, name: str) -> np.ndarray:
        """(T, N) view of one of RECORDED_FIELDS."""
        return self.values[RECORDED_FIELDS.index(name)]

    def row(self, frame: int) -> int | None:
        """Row of ``frame``, or None outside the window."""
        row = frame - self.first_frame
        return row if 0 <= row < self.frames else None


def recorded_states(recording: Recording, tracks: Sequence[Track], first_frame: int, last_frame: int,
                    unwrap_heading: bool = True, continue_logs: bool = False) -> RecordedStates:
    """RecordedStates of ``tracks`` (in order) over frames first_frame..last_frame; derivations use each track's
    whole life (so v at the window's first frame exists when the track started earlier).

    ``continue_logs``: after its last recorded frame a track drives on at its last recorded velocity and heading
    (yaw rate and accelerations 0) to the window's end, present with a known velocity but no recorded acceleration
    (no simulation can start there): a vehicle that leaves the camera's field of view is still on the road."""
    dt = 1.0 / recording.meta.frame_rate
    count = last_frame - first_frame + 1
    values = np.zeros((len(RECORDED_FIELDS), count, len(tracks)))
    present = np.zeros((count, len(tracks)), dtype=bool)
    velocity_valid = np.zeros_like(present)
    accel_valid = np.zeros_like(present)
    for n, track in enumerate(tracks):
        lo = max(first_frame, track.first_frame)
        hi = min(last_frame, track.last_frame)
        if continue_logs and track.last_frame < first_frame <= last_frame and len(track.frames) > 1:
            _continue_from_before(values[:, :, n], track, recording, first_frame, unwrap_heading, dt)
            present[:, n] = velocity_valid[:, n] = True
            continue
        if hi < lo:
            continue
        heading = track.heading if unwrap_heading else raw_heading(track, recording.meta.dataset)
        derived = derive_track(track.position, heading, dt)
        src = slice(lo - track.first_frame, hi - track.first_frame + 1)
        dst = slice(lo - first_frame, hi - first_frame + 1)
        columns = {"px": track.position[:, 0], "py": track.position[:, 1], "heading": heading, **derived}
        for k, name in enumerate(RECORDED_FIELDS):
            values[k, dst, n] = columns[name][src]
        present[dst, n] = True
        velocity_valid[dst, n] = derived["velocity_valid"][src]
        accel_valid[dst, n] = derived["accel_valid"][src]
        if continue_logs and hi < last_frame and len(track.frames) > 1:
            _continue_track(values[:, hi - first_frame:, n], dt)
            present[hi - first_frame:, n] = velocity_valid[hi - first_frame:, n] = True
    for array in (values, present, velocity_valid, accel_valid):
        array.setflags(write=False)
    return RecordedStates(first_frame, values, present, velocity_valid, accel_valid)


#: How far (m) beyond the road map's bounds a continued vehicle still counts (``tracks_in_window``): the headway's
#: range, so that it is kept as long as a vehicle on the map could see it ahead.
CONTINUED_REACH = 100.0


def tracks_in_window(recording: Recording, first_frame: int, last_frame: int,
                     continue_logs: bool = False) -> list[Track]:
    """The tracks recorded in frames first_frame..last_frame (recording order) — and, with ``continue_logs``, those
    whose log ended before ``first_frame`` but whose continuation (``recorded_states``) is still within
    CONTINUED_REACH m of the road map's bounds at ``first_frame``, so that a window starting later holds the same
    continued vehicles as one that started earlier and kept them."""
    tracks = [t for t in recording.tracks.values() if t.first_frame <= last_frame and t.last_frame >= first_frame]
    if not continue_logs or not len(recording.road_map):
        return tracks
    x_lo, y_lo, x_hi, y_hi = recording.road_map.bounds()
    dt = 1.0 / recording.meta.frame_rate
    ended = []
    for t in recording.tracks.values():
        if t.last_frame < first_frame and len(t.frames) > 1:
            velocity = (t.position[-1] - t.position[-2]) / dt
            x, y = t.position[-1] + velocity * (first_frame - t.last_frame) * dt
            if x_lo - CONTINUED_REACH <= x <= x_hi + CONTINUED_REACH and \
                    y_lo - CONTINUED_REACH <= y <= y_hi + CONTINUED_REACH:
                ended.append(t.id)
    keep = {t.id for t in tracks} | set(ended)
    return [t for t in recording.tracks.values() if t.id in keep]


def _continue_from_before(values: np.ndarray, track: Track, recording: Recording, first_frame: int,
                          unwrap_heading: bool, dt: float) -> None:
    """A track whose log ended before the window: its continuation over the whole window, in place ((9, T))."""
    heading = track.heading if unwrap_heading else raw_heading(track, recording.meta.dataset)
    derived = derive_track(track.position, heading, dt)
    last = {"px": track.position[-1, 0], "py": track.position[-1, 1], "heading": heading[-1], "vx": derived["vx"][-1],
            "vy": derived["vy"][-1]}
    steps = (first_frame - track.last_frame + np.arange(values.shape[1])) * dt
    for k, name in enumerate(RECORDED_FIELDS):
        if name in ("px", "py"):
            values[k] = last[name] + last["v" + name[1]] * steps
        else:
            values[k] = last.get(name, 0.0)


def _continue_track(values: np.ndarray, dt: float) -> None:
    """Extend one track's (9, T') values from its last recorded frame (column 0) at constant velocity, in place."""
    steps = np.arange(1, values.shape[1]) * dt
    for k, name in enumerate(RECORDED_FIELDS):
        if name in ("px", "py"):
            values[k, 1:] = values[k, 0] + values[RECORDED_FIELDS.index("v" + name[1]), 0] * steps
        elif name in ("heading", "vx", "vy"):
            values[k, 1:] = values[k, 0]
        else:
            values[k, 1:] = 0.0
