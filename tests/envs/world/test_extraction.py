"""Action extraction (docs/method.md, "Action extraction", ``simcars.envs.world.extraction``) against the reference's
action lists and on hand-made
speed profiles.

The probes print every car's extracted actions as ``car C action K start T speed V @ T lane L @ T`` (times in ms,
reference lane ids = ours − 1, highD frame f ↦ (f − 1)·40 ms). Speeds agree to ~1.5e-7: the reference takes cos/sin
of the heading from its 360000-bin table (docs/deviations.md, "Trigonometry"), which moves u = v·d of the slightly
weaving cars 3 and 4 in the
8th digit; with the table the values agree to the printed 10 digits.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from reference_data import REFERENCE
from stop_and_go import stop_and_go

from simcars.envs.world.extraction import ExtractionParams, TimedAction, extract_actions, extract_all, recorded_speed
from simcars.replay import ConfigError, Recording, RecordingMeta, SceneError, Track, read_highd
from simcars.replay.highd_map import highd_road_map
from simcars.replay.roadmap import Lane, RoadMap

STEM = "scene-1-2_follows_1-2_independent"
PROBES = ("probe_car1_t12880.txt", "probe_car3_lanechange.txt", "probe_car4_wrapspike.txt")
_ACTION = re.compile(r"car (\d+) action (\d+) start (\S+) speed (\S+) @ (\S+) lane (\d+) @ (\S+)")


@pytest.fixture(scope="module")
def recording():
    return read_highd(REFERENCE / "synthetic_scene", STEM)


#: The reference's extraction: manoeuvre starts on the sample grid.
REFERENCE_PARAMS = ExtractionParams(refine_starts=False)


def reference_actions(name: str) -> dict[int, list[tuple[float, ...]]]:
    actions: dict[int, list[tuple[float, ...]]] = {}
    for match in _ACTION.finditer((REFERENCE / "cpp_outputs" / name).read_text()):
        car, index, *values = match.groups()
        actions.setdefault(int(car), []).append(tuple(float(v) for v in values))
        assert len(actions[int(car)]) == int(index) + 1
    return actions


def ms(frame: float) -> float:
    return (frame - 1) * 40.0


@pytest.mark.parametrize("probe", PROBES)
def test_action_lists_match_the_reference_probes(recording, probe):
    expected = reference_actions(probe)
    assert sorted(expected) == [1, 2, 3, 4]
    ours = extract_all(recording, params=REFERENCE_PARAMS)
    for car, rows in expected.items():
        assert len(ours[car]) == len(rows), car
        for action, (start, speed, speed_time, lane, lane_time) in zip(ours[car], rows):
            assert ms(action.start_frame) == start
            assert action.speed == pytest.approx(speed, abs=1e-6)
            assert ms(action.speed_frame) == speed_time
            assert action.lane - 1 == lane                        # reference lane ids are ours − 1
            assert ms(action.lane_frame) == lane_time


def test_the_reference_example_of_car_1(recording):
    """Car 1 brakes 30→20 m/s over 4–8 s and accelerates 20→26 over 13–16 s: the reference's sample-grid starts
    (3760, 12880 ms) lie up to a sample (480 ms) before the manoeuvres; the refined starts are their onsets (4000,
    13000 ms) and the end of the acceleration (16000 ms)."""
    actions = extract_actions(recording, 1, REFERENCE_PARAMS)
    assert [(ms(a.start_frame), round(a.speed, 9), ms(a.speed_frame)) for a in actions] == [
        (80, 30.0, 3760), (3760, 20.0, 8080), (12880, 26.0, 16240), (16240, 26.0, 19960)]
    action = actions[1].action
    assert (action.speed_frame, action.lane, action.lane_frame) == (203, 7, 3)
    refined = extract_actions(recording, 1)
    assert [(ms(a.start_frame), ms(a.speed_frame)) for a in refined] == [
        (80, 3760), (4000, 8080), (13000, 16240), (16000, 19960)]
    assert [a.speed for a in refined] == [a.speed for a in actions]


@pytest.mark.parametrize("onset_s", [5.0, 5.12, 5.3, 5.44])
def test_refined_starts_find_the_onset_of_a_manoeuvre_between_samples(onset_s):
    """Wherever the braking begins between two samples, the refined start is its frame (±1 on the 0.01 m position
    grid of highD files), where the sample-grid start lies up to a sample before it."""
    speed = ramp(20.0, [(0, 30.0), (onset_s, 30.0), (onset_s + 4.0, 22.0), (20.0, 22.0)])
    track = straight_track(speed)
    track = Track(track.id, track.frames, np.round(track.position, 2), track.heading, track.velocity,
                  track.acceleration, track.length, track.width, track.vehicle_class, track.driving_direction)
    rec = recording_of(track)
    onset = 1 + int(round(onset_s * 25))
    grid = extract_actions(rec, 1, REFERENCE_PARAMS)[1].start_frame
    refined = extract_actions(rec, 1)[1].start_frame
    assert abs(refined - onset) <= 1 and onset - 13 <= grid <= onset


def test_raw_heading_gives_the_same_speeds(recording):
    raw = extract_all(recording, unwrap_heading=False)
    unwrapped = extract_all(recording)
    for car in raw:
        np.testing.assert_allclose([a.speed for a in raw[car]], [a.speed for a in unwrapped[car]], atol=1e-12)


# ---------------------------------------------------------------------------------------------- hand-made tracks

def road() -> RoadMap:
    return highd_road_map([7.5, 11.25, 15.0, 18.75], [20.25, 24.75, 28.5, 32.25])


def straight_track(speed: np.ndarray, y: float | np.ndarray = -26.5, track_id: int = 1, first: int = 1) -> Track:
    """A +x track with the given per-frame speeds (m/s) at 25 Hz; positions integrate the speeds."""
    count = len(speed)
    x = np.concatenate([[0.0], np.cumsum(speed[1:] * 0.04)])
    y = np.broadcast_to(np.asarray(y, dtype=float), (count,))
    velocity = np.column_stack([speed, np.gradient(y, 0.04)])
    return Track(track_id, np.arange(first, first + count), np.column_stack([x, y]), np.zeros(count), velocity,
                 np.zeros((count, 2)), 4.5, 1.9, "car", 2)


def recording_of(*tracks: Track, road_map: RoadMap | None = None) -> Recording:
    return Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1), tracks, road_map or road())


def ramp(seconds: float, pieces: list[tuple[float, float]]) -> np.ndarray:
    """Speed per frame: linear pieces (time s, speed m/s) joined, held after the last."""
    t = np.arange(int(round(seconds * 25))) * 0.04
    times, speeds = zip(*pieces)
    return np.interp(t, times, speeds)


def test_constant_speed_gives_one_action():
    rec = recording_of(straight_track(np.full(500, 25.0)))
    actions = extract_actions(rec, 1)
    assert len(actions) == 1
    assert actions[0] == TimedAction(3, 25.0, 500, 7, 3)


def test_a_single_deceleration():
    speed = ramp(20.0, [(0, 30.0), (5.0, 30.0), (9.0, 22.0), (20.0, 22.0)])
    actions = extract_actions(recording_of(straight_track(speed)), 1)
    assert len(actions) == 3
    assert actions[0].start_frame == 3 and actions[0].speed == pytest.approx(30.0)
    assert actions[1].speed == pytest.approx(22.0) and actions[1].speed < actions[0].speed
    # the manoeuvre starts at the sample before the speed drops and its goal time is a sample after it ends
    assert abs(ms(actions[1].start_frame) - 5000) <= 480
    assert 9000 <= ms(actions[1].speed_frame) <= 9000 + 480
    assert actions[2].speed_frame == 500


def test_short_or_small_manoeuvres_are_not_actions():
    short = ramp(20.0, [(0, 30.0), (5.0, 30.0), (6.0, 27.0), (20.0, 27.0)])      # 1 s < D = 2.48 s
    actions = extract_actions(recording_of(straight_track(short)), 1)
    # the 1 s manoeuvre is no goal of its own; the cruising rule then records the speed change as a drift goal
    # timed at the first sample at least D after the manoeuvre began (docs/method.md, "Speed goals")
    assert len(actions) == 3
    assert actions[1].speed_frame - actions[1].start_frame >= 62 and actions[1].speed == pytest.approx(27.0)
    small = ramp(20.0, [(0, 30.0), (5.0, 30.0), (9.0, 29.5), (20.0, 29.5)])     # 0.5 m/s < Δv_min
    actions = extract_actions(recording_of(straight_track(small)), 1)
    # no goal for the manoeuvre itself; only the open segment at the end restarts where it began (and the initial
    # "keep speed" action is prepended before it)
    assert len(actions) == 2 and actions[1].speed_frame == 500
    assert abs(ms(actions[1].start_frame) - 5000) <= 480


def test_a_lane_change_is_a_lane_goal():
    count = 500
    y = np.where(np.arange(count) < 250, -26.5, -22.5)                              # lane 7 → lane 6 (left)
    y = np.convolve(y, np.ones(25) / 25, mode="same")
    y[:20], y[-20:] = -26.5, -22.5
    actions = extract_actions(recording_of(straight_track(np.full(count, 25.0), y)), 1)
    lanes = [a.lane for a in actions]
    assert lanes[0] == 7 and lanes[-1] == 6
    change = next(a for a in actions if a.lane == 6)
    # goal confirmed L_min after entering the new lane, starting D + L_min before the confirming sample
    assert change.lane_frame - change.start_frame == 62


def test_continuation_through_predecessors():
    """On a lanelet-like map, entering a successor lane is a continuation and becomes a lane goal."""
    first = Lane(1, [(0.0, 2.0), (100.0, 2.0)], [(0.0, -2.0), (100.0, -2.0)], successors=(2,))
    second = Lane(2, [(100.0, 2.0), (300.0, 2.0)], [(100.0, -2.0), (300.0, -2.0)], predecessors=(1,))
    rec = recording_of(straight_track(np.full(400, 20.0), 0.0), road_map=RoadMap([first, second]))
    actions = extract_actions(rec, 1)
    assert [a.lane for a in actions] == [1, 2]
    assert actions[1].lane_frame - actions[1].start_frame == 62            # D; confirmed L_min after the goal time


def test_recorded_speed_is_the_backward_difference_along_the_heading():
    track = straight_track(np.full(10, 20.0))
    u = recorded_speed(track, "highd", 25.0)
    assert math.isnan(u[0]) and np.allclose(u[1:], 20.0)


def test_bad_inputs():
    rec = recording_of(straight_track(np.full(500, 25.0)))
    with pytest.raises(SceneError, match="no track 9"):
        extract_actions(rec, 9)
    off_road = recording_of(straight_track(np.full(500, 25.0), y=50.0))
    with pytest.raises(SceneError, match="on no lane"):
        extract_actions(off_road, 1)
    tiny = recording_of(straight_track(np.full(3, 25.0)))
    with pytest.raises(SceneError, match="too short"):
        extract_actions(tiny, 1)
    with pytest.raises(ConfigError, match="whole number of frames"):
        extract_actions(rec, 1, ExtractionParams(interval_s=0.5))
    for bad in ({"interval_s": 0.0}, {"min_accel": -1.0}, {"min_duration_s": math.nan}, {"min_speed_change": "1"}):
        with pytest.raises(ConfigError):
            ExtractionParams(**bad)
    assert extract_all(recording_of(straight_track(np.full(3, 25.0)), straight_track(np.full(100, 25.0),
                                                                                     track_id=2)),
                       skip_errors=True).keys() == {2}


# ---------------------------------------------------------------------------------------------- stop-and-go

@pytest.mark.parametrize("seed", range(4))
def test_stop_and_go_tracks_never_give_a_negative_speed_goal(seed):
    """A standing car's noisy positions give slightly negative recorded speeds; its speed goals are clamped at
    0 m/s (a negative goal is no controller input: the World rejects it)."""
    rec = stop_and_go(cars=6, seed=seed)
    speeds = np.array([a.speed for track_id in rec.track_ids for a in extract_actions(rec, track_id)])
    assert np.all(np.isfinite(speeds)) and speeds.min() == 0.0
    raw = np.concatenate([recorded_speed(rec.track(i), "highd", 25.0) for i in rec.track_ids])
    assert np.nanmin(raw) < 0                                    # the data do hold negative recorded speeds
