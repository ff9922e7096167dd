"""Generated stop-and-go traffic for tests: a queue of cars in one highD lane that stops and starts again and again,
recorded with the tracking noise of drone data, optionally with a car that drives on the shoulder for a while.

The leader's speed follows repeated cycles (cruise, brake to a standstill, stand, pull away); each follower repeats
its predecessor's trajectory ``REACTION_S`` later and ``JAM_SPACING_M`` behind (Newell's car-following model), so
the whole queue stops and starts in waves. Positions carry Gaussian noise (σ = ``NOISE_M``) and are rounded to
0.01 m like highD files, so a standing car's position jitters by a centimetre or two: its recorded speed (the
backward difference of positions) is then slightly negative now and then, as in real congested recordings.
"""

from __future__ import annotations

import math

import numpy as np

from simcars.replay import Recording, RecordingMeta, Track
from simcars.replay.highd_map import highd_road_map

FRAME_RATE = 25.0
#: Image-y lane markings (m): lanes 2-4 (upper, towards -x) and 6-8 (lower, towards +x).
UPPER = [7.5, 11.25, 15.0, 18.75]
LOWER = [20.25, 24.75, 28.5, 32.25]
#: y-up centre of the queue's lane (lane 7) and of the right lane (lane 8), and a centre on the shoulder (m).
QUEUE_Y = -(24.75 + 28.5) / 2
RIGHT_Y = -(28.5 + 32.25) / 2
SHOULDER_Y = -34.5
#: Newell's model: a follower repeats its leader's trajectory this much later (s) and this far behind (m).
REACTION_S = 1.2
JAM_SPACING_M = 8.0
#: Standard deviation of the tracking noise on every position coordinate (m).
NOISE_M = 0.008
CAR_LENGTH, CAR_WIDTH = 4.5, 1.9


def leader_speed(times: np.ndarray, cruise: float = 12.0, brake: float = 2.5, start: float = 1.5,
                 stand_s: float = 3.0, cruise_s: float = 4.0) -> np.ndarray:
    """Speed (m/s) of the queue's leader at ``times`` (s): cycles of cruising ``cruise_s`` s at ``cruise`` m/s,
    braking at ``brake`` m/s² to a standstill, standing ``stand_s`` s and pulling away at ``start`` m/s²."""
    braking, pulling = cruise / brake, cruise / start
    cycle = cruise_s + braking + stand_s + pulling
    phase = np.mod(times, cycle)
    return np.select(
        [phase < cruise_s, phase < cruise_s + braking, phase < cruise_s + braking + stand_s],
        [np.full_like(phase, cruise), cruise - brake * (phase - cruise_s), np.zeros_like(phase)],
        start * (phase - cruise_s - braking - stand_s))


def _track(track_id: int, x: np.ndarray, y: np.ndarray, rng: np.random.Generator) -> Track:
    """A +x car track (frames 1..) through the centres (x, y) (m), noisy and rounded like a highD file."""
    count = len(x)
    position = np.round(np.column_stack([x, y]) + rng.normal(0.0, NOISE_M, (count, 2)), 2)
    velocity = np.gradient(np.column_stack([x, y]), 1.0 / FRAME_RATE, axis=0)
    acceleration = np.gradient(velocity, 1.0 / FRAME_RATE, axis=0)
    return Track(track_id, np.arange(1, count + 1), position, np.zeros(count), velocity, acceleration,
                 CAR_LENGTH, CAR_WIDTH, "car", 2)


def stop_and_go(cars: int = 5, seconds: float = 30.0, seed: int = 0, shoulder: bool = False) -> Recording:
    """A highD recording of ``cars`` cars (ids 1.., the leader first) queueing in lane 7 over ``seconds`` s.

    ``shoulder``: one more car (the next id) passes the queue in lane 8 at 15 m/s and, from a third to two thirds of
    the recording, drives on the shoulder (centre beyond the outer marking, on no lane of the map), slowing to
    8 m/s there and speeding up again when it is back in lane 8.
    """
    rng = np.random.default_rng(seed)
    frames = int(round(seconds * FRAME_RATE))
    times = np.arange(frames) / FRAME_RATE
    history = np.arange(-int(math.ceil(cars * REACTION_S * FRAME_RATE)), frames) / FRAME_RATE
    leader_x = 200.0 + np.concatenate([[0.0], np.cumsum(leader_speed(history)[1:]) / FRAME_RATE])
    tracks = []
    for k in range(cars):
        x = np.interp(times - k * REACTION_S, history, leader_x) - k * JAM_SPACING_M
        tracks.append(_track(k + 1, x, np.full(frames, QUEUE_Y), rng))
    if shoulder:
        third = seconds / 3
        speed = np.interp(times, [0, third, third + 4, 2 * third, 2 * third + 4], [15.0, 15.0, 8.0, 8.0, 15.0])
        x = 150.0 + np.concatenate([[0.0], np.cumsum(speed[1:]) / FRAME_RATE])
        y = np.interp(times, [third - 2, third, 2 * third, 2 * third + 2], [RIGHT_Y, SHOULDER_Y, SHOULDER_Y, RIGHT_Y])
        tracks.append(_track(cars + 1, x, y, rng))
    meta = RecordingMeta("highd", 1, frame_rate=FRAME_RATE, first_frame=1)
    return Recording(meta, tracks, highd_road_map(UPPER, LOWER, (-140.0, 800.0)))
