"""SimCARS v1 speed-goal events of one track (docs/simcars-v1.md, "Events") — not our v2 action extraction.

Per frame (dt = one frame), with v the speed and a the longitudinal acceleration along the heading:

1. label = +1 if a ≥ a_min, −1 if a ≤ −a_min, else 0 (a_min = 0.2 m/s²);
2. a *phase* is a maximal run of one non-zero label, first non-zero frame i, last j. It starts at s = i − 1 (the
   frame before; the first frame for a run that begins there). It ends at e = j + 1, detected there, when the
   label returns to 0; at e = j, detected at j + 1, when the label flips sign (the next phase then starts at j);
   at e = j = the last frame otherwise;
3. a phase starting after the first frame t0 gives the event (frame s, goal v* = v[detected], t* = e) if
   (e − s)·dt ≥ 1.0 s and |v[e] − v[s]| ≥ 1.0 m/s; other phases are dropped (the previous goal continues);
4. the initial event at t0: if a phase starts after t0, (v at the first such phase's first non-zero frame, that
   phase's start) — hold roughly the current speed until the first manoeuvre; otherwise a phase running at t0
   gives (v[detected], e) if it lasted ≥ 1.0 s (no speed-change test); otherwise, with no phase at all,
   (v at the last frame, the last frame); failing all, (v[t0], t0);
5. a sentinel goal (v[t0], t0 − 1) at frame t0 − 1 comes first: never a candidate, it only makes the t0 event
   removable (removing it = keep the initial speed).

Lane events are not extracted (never candidates in v1, and its controller ignores them; [X]).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcars.replay import SceneError

from .config import V1Config

__all__ = ["GoalSequence", "Phases", "find_phases", "extract_goals"]

#: Slack (frames) when comparing a duration in frames with seconds × frame rate.
_EPS = 1e-9


@dataclass(frozen=True)
class Phases:
    """The phases of one track as (P,) int arrays of row indices (0 = the track's first frame): ``start`` s,
    ``first_active`` i, ``end`` e and ``detected`` (the row whose label ended the phase)."""

    start: np.ndarray
    first_active: np.ndarray
    end: np.ndarray
    detected: np.ndarray

    def __len__(self) -> int:
        return len(self.start)


@dataclass(frozen=True, eq=False)
class GoalSequence:
    """The speed goals of one agent in event order; entry 0 is the sentinel, entries 1.. the events.

    Attributes:
        agent_id: track id.
        frames: (E,) int frame of each event (recording frames).
        speeds: (E,) goal speed v* (m/s).
        target_frames: (E,) int frame t* by which v* should be reached.
    """

    agent_id: int
    frames: np.ndarray
    speeds: np.ndarray
    target_frames: np.ndarray

    def __len__(self) -> int:
        return len(self.frames)

    def as_list(self) -> list[dict]:
        """The events (sentinel excluded) as plain values: frame, speed (m/s), target frame."""
        return [{"frame": int(f), "speed": float(v), "target_frame": int(t)}
                for f, v, t in zip(self.frames[1:], self.speeds[1:], self.target_frames[1:])]


def find_phases(accel: np.ndarray, threshold: float) -> Phases:
    """The phases of per-frame accelerations ``accel`` (T,) (m/s²) at ``threshold`` (m/s²)."""
    label = np.where(accel >= threshold, 1, np.where(accel <= -threshold, -1, 0))
    rows = len(label)
    change = np.flatnonzero(label[1:] != label[:-1]) + 1
    run_starts = np.concatenate([[0], change])
    run_ends = np.concatenate([change, [rows]]) - 1
    active = label[run_starts] != 0
    first, last = run_starts[active], run_ends[active]
    following = np.where(last + 1 < rows, label[np.minimum(last + 1, rows - 1)], 0)
    at_end = last == rows - 1
    returned = ~at_end & (following == 0)
    end = np.where(returned, last + 1, last)
    detected = np.where(at_end, last, last + 1)
    return Phases(np.maximum(first - 1, 0), first, end, detected)


def extract_goals(agent_id: int, first_frame: int, speed: np.ndarray, accel: np.ndarray, frame_rate: float,
                  config: V1Config = V1Config()) -> GoalSequence:
    """The GoalSequence of a track from its per-frame ``speed`` (m/s) and longitudinal ``accel`` (m/s²), (T,)
    each, starting at recording frame ``first_frame`` (module docstring)."""
    speed = np.asarray(speed, dtype=np.float64)
    accel = np.asarray(accel, dtype=np.float64)
    if speed.ndim != 1 or speed.shape != accel.shape or len(speed) == 0:
        raise SceneError(f"track {agent_id}: speed and acceleration must be equal non-empty (T,) arrays, got "
                         f"{speed.shape} and {accel.shape}")
    phases = find_phases(accel, config.phase_accel)
    long_enough = phases.end - phases.start >= config.min_phase_s * frame_rate - _EPS
    changed = np.abs(speed[phases.end] - speed[phases.start]) >= config.min_speed_change
    later = phases.start > 0
    kept = later & long_enough & changed
    last = len(speed) - 1
    if later.any():
        k = int(np.argmax(later))
        initial = (float(speed[phases.first_active[k]]), int(phases.start[k]))
    elif len(phases) and long_enough[-1]:                # the phase running at t0 (the later of two there)
        initial = (float(speed[phases.detected[-1]]), int(phases.end[-1]))
    elif len(phases) == 0:
        initial = (float(speed[last]), last)
    else:
        initial = (float(speed[0]), 0)
    rows = np.concatenate([[-1, 0], phases.start[kept]])
    speeds = np.concatenate([[speed[0], initial[0]], speed[phases.detected[kept]]])
    targets = np.concatenate([[-1, initial[1]], phases.end[kept]])
    return GoalSequence(int(agent_id), rows.astype(np.int64) + first_frame, speeds,
                        targets.astype(np.int64) + first_frame)
