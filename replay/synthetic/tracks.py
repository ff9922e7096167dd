"""From the simulation log to recorded tracks: positions on the lane geometry, finite-difference kinematics,
headings, lane ids, the recorded area, and track ids in order of first appearance.

Positions blend the two corridors of a lane change: p = (1 − w) p_from(u) + w p_to(u_to). Velocities are central
differences of these positions at the frame rate (one-sided at the ends of a logged stretch, which lies a margin
beyond the recorded area so that recorded frames get central differences), accelerations central differences
of the velocities — as highD derives them. The heading is the direction of the blended path tangent times the
speed plus the lateral motion, ẇ (p_to − p_from), so it stays the lane's direction at standstill.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..recording import Track
from .traffic_data import TrafficLog


@dataclass(frozen=True, eq=False)
class TrackDraft:
    """A recorded track before numbering: ``serial`` of the simulated vehicle (−1 for scripted VRUs), frames
    (T,), position (T, 2) m, heading (T,) rad unwrapped, velocity (T, 2) m/s, acceleration (T, 2) m/s², size
    (m), class, highD driving direction and lane ids (T,)."""

    serial: int
    frames: np.ndarray
    position: np.ndarray
    heading: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    length: float
    width: float
    vehicle_class: str
    driving_direction: int
    lane_ids: np.ndarray


def block_gradient(values: np.ndarray, starts: np.ndarray, step: float) -> np.ndarray:
    """d values / dt (R, ...) with rows grouped in consecutive blocks (``starts`` (R,) bool marks each block's
    first row): central differences inside a block, one-sided at its ends, 0 for one-row blocks."""
    ends = np.concatenate([starts[1:], [True]])
    forward = np.concatenate([values[1:] - values[:-1], np.zeros_like(values[:1])])
    backward = np.concatenate([np.zeros_like(values[:1]), values[1:] - values[:-1]])
    expand = (slice(None),) + (None,) * (values.ndim - 1)
    central = 0.5 * (forward + backward)
    result = np.where(starts[expand], forward, np.where(ends[expand], backward, central))
    result = np.where((starts & ends)[expand], 0.0, result)
    return result / step


def block_unwrap(angles: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """np.unwrap applied separately to each block of rows (``starts`` marks the first row of each)."""
    jumps = np.diff(angles, prepend=angles[:1])
    jumps = (jumps + np.pi) % (2.0 * np.pi) - np.pi
    jumps[starts] = 0.0
    corrected = angles[0] + np.cumsum(jumps) if len(angles) else angles
    block = np.cumsum(starts) - 1
    first = np.flatnonzero(starts)
    offset = angles[first] - corrected[first]
    return corrected + offset[block]


def vehicle_drafts(log: TrafficLog, scenario, first_step: int, last_step: int, first_frame: int,
                   step: float) -> list[TrackDraft]:
    """One draft per simulated vehicle seen inside the recorded area during steps first_step..last_step; its
    frames are the first contiguous stretch of steps inside. Frame = first_frame + step − first_step."""
    rows = log.rows
    if not len(rows["serial"]):
        return []
    net = scenario.network
    serial, steps = rows["serial"], rows["step"]
    corridor, target = rows["corridor"], rows["target"]
    blend, rate = rows["blend"], rows["blend_rate"]
    start_points = net.position(corridor, rows["station"])
    end_points = net.position(target, rows["target_station"])
    position = (1.0 - blend)[:, None] * start_points + blend[:, None] * end_points
    tangent = ((1.0 - blend)[:, None] * net.tangent(corridor, rows["station"])
               + blend[:, None] * net.tangent(target, rows["target_station"]))
    direction = tangent * np.maximum(rows["speed"], 1.0)[:, None] + rate[:, None] * (end_points - start_points)
    starts = np.concatenate([[True], (serial[1:] != serial[:-1]) | (steps[1:] != steps[:-1] + 1)])
    heading = block_unwrap(np.arctan2(direction[:, 1], direction[:, 0]), starts)
    velocity = block_gradient(position, starts, step)
    acceleration = block_gradient(velocity, starts, step)
    half = blend >= 0.5
    lanes = scenario.lane_ids(position, np.where(half, target, corridor),
                              np.where(half, rows["target_station"], rows["station"]))
    inside = scenario.recorded(position, corridor, rows["station"]) & (steps >= first_step) & (steps <= last_step)
    continues = np.concatenate([inside[1:] & ~starts[1:], [False]])
    run_start = inside & np.concatenate([[True], ~inside[:-1] | starts[1:]])
    run_begin = np.flatnonzero(run_start)
    run_end = np.flatnonzero(inside & ~continues)
    first = np.concatenate([[True], serial[run_begin][1:] != serial[run_begin][:-1]])
    drafts = []
    direction_of = net.driving_direction
    for begin, end in zip(run_begin[first], run_end[first]):
        sl = slice(begin, end + 1)
        s = int(serial[begin])
        drafts.append(TrackDraft(
            serial=s,
            frames=first_frame + steps[sl] - first_step,
            position=position[sl],
            heading=heading[sl],
            velocity=velocity[sl],
            acceleration=acceleration[sl],
            length=float(log.length[s]),
            width=float(log.width[s]),
            vehicle_class=str(log.vehicle_class[s]),
            driving_direction=int(direction_of[corridor[begin]]),
            lane_ids=lanes[sl],
        ))
    return drafts


def number_tracks(drafts: Sequence[TrackDraft]) -> tuple[list[Track], dict[int, int]]:
    """Tracks with ids 1, 2, ... in order of first frame (ties: simulated vehicles by serial, then scripted
    ones in the given order), and the map from vehicle serial to track id."""
    order = sorted(range(len(drafts)), key=lambda i: (int(drafts[i].frames[0]), drafts[i].serial < 0,
                                                      drafts[i].serial, i))
    tracks, ids = [], {}
    for number, i in enumerate(order, start=1):
        d = drafts[i]
        tracks.append(Track(number, d.frames, d.position, d.heading, d.velocity, d.acceleration, d.length,
                            d.width, d.vehicle_class, d.driving_direction, d.lane_ids))
        if d.serial >= 0:
            ids[d.serial] = number
    return tracks, ids
