"""SimCARS v1 speed-goal events (docs/simcars-v1.md, "Events") on hand-made speed profiles."""

from __future__ import annotations

import numpy as np
import pytest
from v1_scenes import RATE, speed_profile

from simcars.analysis.v1 import V1Config
from simcars.analysis.v1.events import extract_goals, find_phases
from simcars.replay import SceneError


def goals(speed0, manoeuvres, seconds=10.0, first_frame=1, config=V1Config()):
    speed, accel = speed_profile(speed0, manoeuvres, seconds)
    return speed, extract_goals(7, first_frame, speed, accel, RATE, config)


def test_phases_start_a_frame_early_and_end_on_return_flip_or_last_frame():
    accel = np.array([0, 0, 0.5, 0.5, 0, 0, -0.3, -0.3, 0.4, 0.4, 0, 0.2, 0.2])
    phases = find_phases(accel, 0.2)
    assert phases.first_active.tolist() == [2, 6, 8, 11]
    assert phases.start.tolist() == [1, 5, 7, 10]        # the flip's new phase starts at the previous end
    assert phases.end.tolist() == [4, 7, 10, 12]         # return to 0: that frame; flip: the frame before; last
    assert phases.detected.tolist() == [4, 8, 10, 12]    # a flip is detected one frame after the phase end
    assert len(find_phases(np.array([0.1, -0.19, 0.0]), 0.2)) == 0
    assert find_phases(np.array([-1.0, -1.0, 0.0]), 0.2).start.tolist() == [0]   # running at the first frame


def test_a_manoeuvre_becomes_an_event_and_the_initial_goal_holds_the_speed_until_it():
    speed, sequence = goals(20.0, [(4.0, -2.0, 2.0)], first_frame=11)   # braking on rows 100..149
    # the phase runs from row 99 (frame 110) to row 150 (frame 161), where the label returns to 0
    assert sequence.frames.tolist() == [10, 11, 110]     # sentinel at t0 − 1, initial event at t0, the braking
    assert sequence.target_frames.tolist() == [10, 110, 161]
    assert sequence.speeds.tolist() == pytest.approx([20.0, 20.0, 16.0])
    assert sequence.speeds[2] == speed[150]


@pytest.mark.parametrize("manoeuvre, kept", [
    ((4.0, -2.0, 1.0), True),       # 25 frames + the frame before: 1.04 s, 2 m/s
    ((4.0, -2.0, 0.92), False),     # 23 + 1 frames: 0.96 s < 1.0 s
    ((4.0, -0.5, 1.6), False),      # 2 s but 0.8 m/s < 1.0 m/s
    ((4.0, 0.5, 2.4), True),        # speeding up counts the same
])
def test_minimum_duration_and_speed_change(manoeuvre, kept):
    speed, sequence = goals(20.0, [manoeuvre])
    first_active = int(round(manoeuvre[0] * RATE))       # row; frame = row + 1, the phase starts a row earlier
    assert len(sequence) == (3 if kept else 2)
    # the initial goal is the speed at the first manoeuvre's first active frame, until its start: kept or not
    assert sequence.speeds[1] == speed[first_active]
    assert sequence.target_frames[1] == first_active


def test_a_sign_flip_splits_the_phase_and_the_goal_speed_is_read_where_the_end_was_detected():
    speed, sequence = goals(20.0, [(2.0, 1.5, 2.0), (4.0, -1.5, 2.0)])
    assert sequence.frames.tolist() == [0, 1, 50, 100]
    assert sequence.target_frames.tolist() == [0, 50, 100, 151]
    # first phase: ends at row 99 (the frame before the flip), detected at row 100
    assert sequence.speeds[2] == speed[100] != speed[99]
    assert sequence.speeds[3] == speed[150]


def test_a_phase_running_at_the_first_frame():
    speed, sequence = goals(20.0, [(0.0, 0.5, 1.2)])            # 0.6 m/s: no speed-change test at t0
    assert sequence.frames.tolist() == [0, 1]
    assert sequence.speeds[1] == speed[30] and sequence.target_frames[1] == 31
    speed, sequence = goals(20.0, [(0.0, 0.5, 0.6)])            # too short: hold the first speed
    assert sequence.speeds[1] == 20.0 and sequence.target_frames[1] == 1
    speed, sequence = goals(20.0, [(0.0, 0.5, 1.2), (5.0, -2.0, 2.0)])
    assert sequence.frames.tolist() == [0, 1, 125]             # a later phase overwrites the t0 phase's event
    assert sequence.speeds[1] == speed[125] and sequence.target_frames[1] == 125


def test_no_phase_at_all_aims_at_the_last_speed_at_the_last_frame():
    speed, sequence = goals(20.0, [(3.0, 0.1, 4.0)])           # below 0.2 m/s²: no phase
    assert sequence.frames.tolist() == [0, 1]
    assert sequence.speeds[1] == speed[-1] > 20.0 and sequence.target_frames[1] == len(speed)


def test_bad_input_names_the_track():
    with pytest.raises(SceneError, match="track 7"):
        extract_goals(7, 1, np.zeros(3), np.zeros(4), RATE)
