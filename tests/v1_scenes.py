"""Hand-made highD scenes for the SimCARS v1 tests: cars on one straight lane (towards +x) whose speed follows
piecewise-constant accelerations, so the v1 extraction finds exactly the manoeuvres written down."""

from __future__ import annotations

import numpy as np

from simcars.analysis.v1 import V1Config, analyse_scene_v1
from simcars.replay import Recording, RecordingMeta, Track
from simcars.replay.highd_map import highd_road_map

RATE = 25.0
ROAD = highd_road_map([0.0, 4.0], [8.0, 12.0], x_range=(-100.0, 2000.0))   # lane 4: centre y = −10 m
LANE_Y = -10.0


def speed_profile(speed0: float, manoeuvres, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(speed m/s, acceleration m/s²) per frame: ``manoeuvres`` are (start s, acceleration m/s², duration s);
    v[k + 1] = v[k] + a[k]·dt."""
    frames = int(round(seconds * RATE)) + 1
    accel = np.zeros(frames)
    for start, value, duration in manoeuvres:
        first = int(round(start * RATE))
        accel[first:first + int(round(duration * RATE))] = value
    speed = speed0 + np.concatenate([[0.0], np.cumsum(accel[:-1]) / RATE])
    return speed, accel


def car(track_id: int, x0: float, speed0: float, manoeuvres=(), seconds: float = 20.0, length: float = 4.5) -> Track:
    """A car in lane 4 starting at frame 1 with centre x0 (m), integrating its speed profile (trapezoidal)."""
    speed, accel = speed_profile(speed0, manoeuvres, seconds)
    x = x0 + np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) / RATE)])
    zeros = np.zeros(len(speed))
    return Track(track_id, np.arange(1, len(speed) + 1), np.column_stack([x, zeros + LANE_Y]), zeros,
                 np.column_stack([speed, zeros]), np.column_stack([accel, zeros]), length, 1.8, "car", 2,
                 np.full(len(speed), 4))


def recording(*tracks: Track) -> Recording:
    return Recording(RecordingMeta("highd", 1, frame_rate=RATE, first_frame=1), tracks, ROAD)


def analyse(*tracks: Track, config: V1Config = V1Config()):
    """SimCARS v1 on every track as an agent of interest, with no highD TTC (no preceding vehicle)."""
    return analyse_scene_v1(recording(*tracks), [t.id for t in tracks], config,
                            ttc={t.id: np.zeros(len(t)) for t in tracks})


def pair_index(analysis, cause: int, cause_entry: int, effect: int, effect_entry: int) -> int:
    """The index of the pair (event ``cause_entry`` of ``cause``, event ``effect_entry`` of ``effect``)."""
    pairs, ids = analysis.pairs, analysis.ids
    match = np.flatnonzero((ids[pairs.cause] == cause) & (pairs.cause_entry == cause_entry)
                           & (ids[pairs.effect] == effect) & (pairs.effect_entry == effect_entry))
    assert len(match) == 1, (cause, cause_entry, effect, effect_entry)
    return int(match[0])


#: Two cars in one lane whose pair (car 1's manoeuvre C, car 2's manoeuvre E) — event entry 2 of each, after the
#: initial goals — has one agency type of docs/method.md, "Action extraction" each (speeds in m/s, times in s):
COLLISION_SCENES = {
    # leader 1 brakes 20 → 10 at 4 s, follower 2 30 m behind at 5 s: without E, 2 rear-ends 1 — only if 1 braked
    "active": lambda: (car(1, 100.0, 20.0, [(4.0, -4.0, 2.5)]), car(2, 70.0, 20.0, [(5.0, -4.0, 2.5)])),
    # follower 1 brakes 20 → 10 at 4 s, leader 2 20 → 10 at 6 s: without C alone, 1 rear-ends 2
    "passive": lambda: (car(1, 75.0, 20.0, [(4.0, -4.0, 2.5)]), car(2, 100.0, 20.0, [(6.0, -5.0, 2.0)])),
    # follower 1 at 20 brakes to 10 at 3 s behind a leader 2 at 10 that speeds up at 7 s: without C, 1 hits 2
    # whatever 2 does
    "facilitation": lambda: (car(1, 40.0, 20.0, [(3.0, -4.0, 2.5)]), car(2, 100.0, 10.0, [(7.0, 1.0, 2.0)])),
    # leader 1 at 10 speeds up a little at 1 s, follower 2 at 20 brakes to 10 at 3 s: without E, 2 hits 1
    # whatever 1 did
    "mutual": lambda: (car(1, 100.0, 10.0, [(1.0, 1.0, 1.2)]), car(2, 40.0, 20.0, [(3.0, -4.0, 2.5)])),
}
