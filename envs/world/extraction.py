"""Action extraction from recorded trajectories (docs/method.md, "Action extraction", the reference's
``FWDCarActionExtractor``).

An *action* is what a driver's controller was asked to do: a speed goal (value, time) and a lane goal
(lane, time), in force from a start frame until the next action starts. Extraction turns a recorded track into
the list of its actions:

Speed goals. Sample the recorded longitudinal speed u = v·d (v: backward difference of the recorded
positions, d = (cos θ, sin θ) of the recorded heading — the recorded derivation, ``recorded.derive_track``)
every R = ``interval_s`` from t_s − 2 frames on (samples where u does not exist, i.e. before the track and at its
first frame, are skipped), and estimate a = Δu/R between consecutive samples. A manoeuvre begins at the previous
sample when |a| ≥ a_min while cruising; it ends at the first sample where the acceleration drops back (sign-aware),
and becomes a speed goal (start, u at that sample, goal time = the previous sample) if it lasted at least D =
``min_duration_s`` and changed the speed by at least Δv_min. While cruising, a slow drift that reaches Δv_min after D
also becomes a goal. After the loop the open segment ends at the track's last frame with the last sampled speed, and
if the first goal starts after t_s + 2 frames, an initial "keep the current speed" goal is prepended. A goal speed is
never below 0 m/s: near a standstill the recorded speed (a backward difference of positions that jitter by a
centimetre or two) is slightly negative now and then, and a stopped car's goal is 0 (a negative goal is no
controller input: ``World.do`` rejects it).

Onset refinement (``refine_starts``, a deviation from the reference): the sampling places a manoeuvre's start on
a sample of the vehicle's own grid (R = 0.48 s), up to R away from the frame where its speed actually started to
change — so a follower reacting half a second after its leader can be given the earlier start, and a cause would
seem to follow its effect. Each manoeuvre start after the first action is moved, within R of its sample, to the
breakpoint of the continuous two-piece linear fit of u over the 4R frames around it (the frame where the speed's
trend changes, found to the recording's resolution); starts stay in order and before their goal frames.

Lane goals. Sample the lanes containing the box centre every R from t_s; compare with the previous lanes:
*same*, *continuation* (the previous lane is a predecessor of the new one — entering a successor lanelet),
*left move* (the new lane's right neighbour is the previous lane), *right move* (the mirror). A change is
confirmed after the car has dwelt L_min = ``lane_min_duration_s`` in the new lane and if the new goal would start
more than D + L_min after the previous goal's time; its goal starts D + L_min before the confirming sample and is
timed L_min before it. The first goal is the initial lane at t_s + 2 frames.

Merge. Walk both goal lists with two cursors; every step emits an action (speed goal i, lane goal j) starting
at the later of the two starts; action 0 always starts at t_s + 2 frames.

Times are integer frame indices of the recording (the reference's ``t`` in ms is ``(frame − first_frame)·40``;
t_s + 80 ms is two frames after the first). The sampling interval and the lane dwell must be whole numbers of frames
(0.48 s at 25 Hz; the reference's other executables use 0.5 s, which samples between frames with step-held values —
not supported: ``ConfigError``). Lanes come from the recording's road map (``LaneIndex``: a point on a marking lies
in both lanes); where two lanes contain the centre the reference takes the first in its hash-map order, here the
first in map order (only matters on a marking).

Layout note (why action extraction is not in ``analysis``): extraction lives
in ``envs`` because the environments' ``track`` background mode replays the extracted actions of the log, and
``envs`` must not import ``analysis`` (dependency direction replay ← envs ← analysis). ``simcars.analysis`` uses
it from here.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from simcars.replay import ConfigError, Recording, RoadMap, SceneError, Track

from .lanes import LaneIndex
from .recorded import derive_track, raw_heading
from .state import Action

__all__ = ["ExtractionParams", "TimedAction", "extract_actions", "extract_all", "recorded_speed"]

#: Slack (frames) when comparing durations computed from seconds × frame rate.
_EPS = 1e-9
#: The first action starts this many frames after the track's first frame (the reference's t_s + 80 ms).
START_OFFSET_FRAMES = 2


@dataclass(frozen=True)
class ExtractionParams:
    """Parameters of the action extraction (defaults: the paper executable's).

    Attributes:
        interval_s: sampling interval R (s); must be a whole number of frames of the recording.
        min_duration_s: minimum duration D of a speed manoeuvre (s).
        min_accel: minimum |acceleration| a_min that counts as a manoeuvre (m/s²).
        min_speed_change: minimum speed change Δv_min of a speed goal (m/s).
        lane_min_duration_s: dwell L_min in a new lane before a lane change counts (s); a whole number of frames.
        refine_starts: refine each manoeuvre start to the frame where the speed's trend changes (module docstring,
            "Onset refinement"); False gives the reference's sample-grid starts.
    """

    interval_s: float = 0.48
    min_duration_s: float = 2.48
    min_accel: float = 0.1
    min_speed_change: float = 1.0
    lane_min_duration_s: float = 0.48
    refine_starts: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.refine_starts, bool):
            raise ConfigError(f"ExtractionParams.refine_starts must be True or False, got {self.refine_starts!r}")
        for name in ("interval_s", "min_duration_s", "min_accel", "min_speed_change", "lane_min_duration_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(value):
                raise ConfigError(f"ExtractionParams.{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.interval_s <= 0:
            raise ConfigError(f"ExtractionParams.interval_s must be > 0 s, got {self.interval_s}")
        for name in ("min_duration_s", "min_accel", "min_speed_change", "lane_min_duration_s"):
            if getattr(self, name) < 0:
                raise ConfigError(f"ExtractionParams.{name} must be >= 0, got {getattr(self, name)}")

    def frames(self, frame_rate: float) -> tuple[int, float, int]:
        """(R, D, L_min) in frames at ``frame_rate`` Hz; ConfigError if R or L_min is not a whole number of frames."""
        out = []
        for name in ("interval_s", "lane_min_duration_s"):
            value = getattr(self, name) * frame_rate
            whole = round(value)
            if abs(value - whole) > 1e-6 or (name == "interval_s" and whole < 1):
                raise ConfigError(
                    f"ExtractionParams.{name} = {getattr(self, name)} s is not a whole number of frames at "
                    f"{frame_rate:g} Hz (frame step {1000.0 / frame_rate:g} ms); use e.g. "
                    f"{max(whole, 1) / frame_rate:g} s")
            out.append(int(whole))
        return out[0], self.min_duration_s * frame_rate, out[1]


@dataclass(frozen=True)
class TimedAction:
    """One extracted action: in force from ``start_frame`` (until the next action starts).

    Attributes:
        start_frame: frame the action starts (integer frame of the recording).
        speed: speed goal v_g (m/s).  speed_frame: frame of the speed-goal time t_vg.
        lane: lane goal (lane id of the recording's map).  lane_frame: frame of the lane-goal time t_Lg.
    """

    start_frame: int
    speed: float
    speed_frame: int | float
    lane: int
    lane_frame: int | float

    @property
    def action(self) -> Action:
        """The controller input (``envs.Action``)."""
        return Action(speed=self.speed, speed_frame=self.speed_frame, lane=self.lane, lane_frame=self.lane_frame)

    def as_dict(self, frame_rate: float = 25.0, first_frame: int = 0) -> dict[str, float | int]:
        """Plain values: frames and the matching times in seconds since ``first_frame``."""
        def seconds(frame):
            return (frame - first_frame) / frame_rate
        return {"start_frame": int(self.start_frame), "start_s": seconds(self.start_frame), "speed": float(self.speed),
                "speed_frame": _number(self.speed_frame), "speed_time_s": seconds(self.speed_frame),
                "lane": int(self.lane), "lane_frame": _number(self.lane_frame),
                "lane_time_s": seconds(self.lane_frame)}


def _number(value):
    value = float(value)
    return int(value) if value.is_integer() else value


# ------------------------------------------------------------------------------------------------ recorded data

def recorded_speed(track: Track, dataset: str, frame_rate: float, unwrap_heading: bool = True) -> np.ndarray:
    """(T,) recorded longitudinal speed u = v·d (m/s) of a track, NaN at its first frame (v undefined there).

    v is the backward difference of the recorded positions and d the unit vector of the recorded heading (unwrapped,
    or raw like the reference; cos/sin do not care), exactly the recorded derivation (docs/method.md, "Recorded
    bodies")."""
    heading = track.heading if unwrap_heading else raw_heading(track, dataset)
    derived = derive_track(track.position, heading, 1.0 / frame_rate)
    u = derived["vx"] * np.cos(heading) + derived["vy"] * np.sin(heading)
    return np.where(derived["velocity_valid"], u, np.nan)


_LANE_INDICES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _lane_index(road_map: RoadMap) -> LaneIndex:
    index = _LANE_INDICES.get(road_map)
    if index is None:
        index = LaneIndex(road_map, follow_successors=False)
        _LANE_INDICES[road_map] = index
    return index


# -------------------------------------------------------------------------------------- speed goals

def _speed_goals(u: np.ndarray, first: int, last: int, params: ExtractionParams, frame_rate: float,
                 track_id: int) -> list[tuple[int, float, int]]:
    """Speed goals (start frame, goal speed >= 0 m/s, goal frame) from the (T,) speeds ``u`` (m/s) of frames
    first..last."""
    step, duration, _ = params.frames(frame_rate)
    interval = step / frame_rate
    a_min, dv_min = params.min_accel, params.min_speed_change

    goals: list[tuple[int, float, int]] = []
    start = first + START_OFFSET_FRAMES
    u_start = u_prev = a_prev = math.nan
    t = first - START_OFFSET_FRAMES
    while t <= last:
        value = _speed_at(u, first, last, t)
        if math.isnan(value):
            t += step
            continue
        if math.isnan(u_start):
            u_start = value
        if math.isnan(u_prev):
            u_prev = value
            t += step
            continue
        a = (value - u_prev) / interval
        if math.isnan(a_prev):
            u_prev, a_prev = value, a
            t += step
            continue
        before = t - step
        long_enough = (before - start) >= duration - _EPS and abs(value - u_start) >= dv_min
        if a_prev >= a_min:                       # was accelerating
            if a < a_min:
                if long_enough:
                    goals.append((start, value, before))
                    start, u_start = before, u_prev
                if a <= -a_min:
                    start, u_start = before, u_prev
        elif a_prev <= -a_min:                    # was braking
            if a > -a_min:
                if long_enough:
                    goals.append((start, value, before))
                    start, u_start = before, u_prev
                if a >= a_min:
                    start, u_start = before, u_prev
        else:                                     # was cruising
            if abs(a) >= a_min:
                start, u_start = before, u_prev
            elif (t - start) >= duration - _EPS and abs(value - u_start) >= dv_min:
                goals.append((start, value, t))
                start, u_start = before, u_prev
        u_prev, a_prev = value, a
        t += step
    if math.isnan(u_prev):
        raise SceneError(f"track {track_id} (frames {first}..{last}) is too short to extract actions: it has no "
                         f"recorded speed sample at the {params.interval_s:g} s sampling interval")
    goals.append((start, u_prev, last))
    _hold_initial_speed(goals, u, first, last, track_id)
    goals = [(start, max(value, 0.0), goal_frame) for start, value, goal_frame in goals]
    return _refined_starts(goals, u, first, last, step) if params.refine_starts else goals


def _speed_at(u: np.ndarray, first: int, last: int, frame: int) -> float:
    """The speed ``u`` (of frames first..last) at ``frame``; NaN outside."""
    return float(u[frame - first]) if first <= frame <= last else math.nan


def _hold_initial_speed(goals: list[tuple[int, float, int]], u: np.ndarray, first: int, last: int,
                        track_id: int) -> None:
    """Insert an initial goal holding the speed of the first goal's start when that start comes after the track's
    first action frame (in place)."""
    initial = first + START_OFFSET_FRAMES
    if goals[0][0] > initial:
        held = _speed_at(u, first, last, goals[0][0])
        if math.isnan(held):
            raise SceneError(f"track {track_id}: no recorded speed at frame {goals[0][0]} for its initial action")
        goals.insert(0, (initial, held, goals[0][0]))


def _refined_starts(goals: list[tuple[int, float, int]], u: np.ndarray, first: int, last: int,
                    step: int) -> list[tuple[int, float, int]]:
    """The goals with every start after the first moved to its onset (module docstring, "Onset refinement")."""
    refined = list(goals)
    for i in range(1, len(refined)):
        start, value, goal_frame = refined[i]
        low = max(refined[i - 1][0] + 1, start - step, first + START_OFFSET_FRAMES)
        high = min(start + step, goal_frame - 1, last - 1, refined[i + 1][0] - 1 if i + 1 < len(refined) else last)
        frames = np.arange(max(first + 1, start - 2 * step), min(last, start + 2 * step) + 1)
        speeds = u[frames - first]
        known = np.isfinite(speeds)
        frames, speeds = frames[known], speeds[known]
        if high > low and len(frames) >= 4:
            refined[i] = (_trend_break(frames, speeds, low, high), value, goal_frame)
    return refined


def _trend_break(frames: np.ndarray, speeds: np.ndarray, low: int, high: int) -> int:
    """The frame b in low..high whose continuous two-piece linear fit u ≈ c + α·min(f − b, 0) + β·max(f − b, 0)
    of ``speeds`` at ``frames`` has the least squared error (the first such b)."""
    best, best_error = low, math.inf
    for b in range(low, high + 1):
        design = np.column_stack([np.ones(len(frames)), np.minimum(frames - b, 0), np.maximum(frames - b, 0)])
        coefficients, *_ = np.linalg.lstsq(design, speeds, rcond=None)
        error = float(np.sum((design @ coefficients - speeds) ** 2))
        if error < best_error - 1e-12:
            best, best_error = b, error
    return int(best)


# --------------------------------------------------------------------------------------- lane goals

def _lane_goals(containing: np.ndarray, lane_ids: np.ndarray, road_map: RoadMap, first: int, last: int,
                params: ExtractionParams, frame_rate: float, track_id: int) -> list[tuple[int, int, int]]:
    """Lane goals (start frame, lane id, goal frame) from the (T, L) containment of frames first..last."""
    step, duration, dwell = params.frames(frame_rate)
    initial = first + START_OFFSET_FRAMES
    never = math.inf
    prev: list[int] | None = None
    change_time: float = initial
    goals: list[tuple[int, int, int]] = []
    for t in range(first, last + 1, step):
        lanes = [int(i) for i in lane_ids[containing[t - first]]]
        if not lanes:
            continue
        if prev is None:
            prev = lanes
        else:
            same, continued, left, right = [], [], [], []
            for c in lanes:
                lane = road_map.lane(c)
                for p in prev:
                    if c == p:
                        same.append(c)
                    elif p in lane.predecessors:
                        continued.append(c)
                    elif lane.right_id == p:
                        left.append(c)
                    elif lane.left_id == p:
                        right.append(c)
            if same:
                prev = list(dict.fromkeys(same))
            else:
                moved = continued or left or right
                if moved:
                    prev = list(dict.fromkeys(moved))
                    change_time = t
                else:
                    prev = lanes
        if change_time != never:
            if not goals:
                goals.append((initial, prev[0], initial))
                change_time = never
            elif t - change_time >= dwell and t - (duration + dwell) > goals[-1][2] + _EPS:
                if prev[0] != goals[-1][1]:
                    goals.append((int(round(t - (dwell + duration))), prev[0], t - dwell))
                change_time = never
    if not goals:
        raise SceneError(f"track {track_id} (frames {first}..{last}) is on no lane of the road map at any sampled "
                         f"frame; lanes are {sorted(road_map.lane_ids)}")
    return goals


# -------------------------------------------------------------------------------------------- merge

def _merge(speed_goals, lane_goals) -> tuple[TimedAction, ...]:
    actions = []
    i = j = 0
    while i < len(speed_goals) and j < len(lane_goals):
        s_start, speed, s_goal = speed_goals[i]
        l_start, lane, l_goal = lane_goals[j]
        actions.append(TimedAction(int(max(s_start, l_start)), float(speed), s_goal, int(lane), l_goal))
        if i == len(speed_goals) - 1:
            j += 1
        elif j == len(lane_goals) - 1:
            i += 1
        elif speed_goals[i + 1][0] == lane_goals[j + 1][0]:
            i += 1
            j += 1
        elif speed_goals[i + 1][0] < lane_goals[j + 1][0]:
            i += 1
        else:
            j += 1
    return tuple(actions)


# ------------------------------------------------------------------------------------------------ public

def extract_actions(recording: Recording, track_id: int, params: ExtractionParams = ExtractionParams(), *,
                    unwrap_heading: bool = True) -> tuple[TimedAction, ...]:
    """The actions of track ``track_id`` (module docstring), in start order; action 0 starts 2 frames after the
    track's first frame.

    ``unwrap_heading`` picks the heading whose cos/sin give d in u = v·d (the raw reference heading differs only by
    whole turns, so the speeds agree to rounding). SceneError for an unknown track, a track too short to sample or
    one that is on no lane of the map; ConfigError for parameters that are not whole frames.
    """
    if not isinstance(params, ExtractionParams):
        raise ConfigError(f"params must be ExtractionParams, got {type(params).__name__}")
    track = recording.track(track_id)
    rate = recording.meta.frame_rate
    first, last = track.first_frame, track.last_frame
    u = recorded_speed(track, recording.meta.dataset, rate, unwrap_heading)
    speed_goals = _speed_goals(u, first, last, params, rate, track.id)
    index = _lane_index(recording.road_map)
    if len(index) == 0:
        raise SceneError(f"track {track.id}: the recording's road map has no lanes")
    containing = index.contains(track.position[:, 0], track.position[:, 1]).T          # (T, L)
    lane_goals = _lane_goals(containing, index.ids, recording.road_map, first, last, params, rate, track.id)
    return _merge(speed_goals, lane_goals)


def extract_all(recording: Recording, track_ids: Iterable[int] | None = None,
                params: ExtractionParams = ExtractionParams(), *, unwrap_heading: bool = True,
                skip_errors: bool = False) -> dict[int, tuple[TimedAction, ...]]:
    """``extract_actions`` for several tracks (default: every track of the recording), by id in the given order.

    With ``skip_errors`` a track whose extraction fails with SceneError (too short, on no lane) is left out, as the
    reference's lanelet executable skips such agents; otherwise the error propagates."""
    ids = recording.track_ids if track_ids is None else [int(i) for i in track_ids]
    result = {}
    for track_id in ids:
        try:
            result[track_id] = extract_actions(recording, track_id, params, unwrap_heading=unwrap_heading)
        except SceneError:
            if not skip_errors or track_id not in recording.tracks:
                raise
    return result
