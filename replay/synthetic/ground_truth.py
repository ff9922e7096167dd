"""The ground truth of a synthetic recording: who reacted to whom, and the exogenous events.

Kinds (ids are track ids, frames the recording's frame numbers, both inside the tracks' lifetimes):
* ``follow`` (leader, follower, start_frame, end_frame, min_gap_m): the follower's IDM interaction term towards
  that leader exceeded FOLLOW_TERM (its acceleration was lowered by more than that) for at least FOLLOW_MIN_S;
  min_gap_m is the smallest bumper gap (m) in the interval.
* ``cut_in`` (cutter, affected, frame): the cutter changed into the lane in front of the affected vehicle, which
  then followed it (a ``follow`` interval starting within CUT_IN_REACTION_S of the change's end); frame is the
  cutter's lane-change frame.
* ``yield`` (yielder, to, start_frame, end_frame): the yielder braked for the other's right of way (a stop line,
  a conflict zone, a merging vehicle it let in) or waited with a wanted merge for the other to pass, at least
  YIELD_MIN_S.
* ``lane_change`` (vehicle, from_lane, to_lane, frame): the frame the centre entered the new lane.
* ``speed_change`` (vehicle, frame, old_desired_speed, new_desired_speed): a driver's own desired speed (m/s)
  changed (an exogenous event).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..recording import Track
from .traffic_data import TrafficLog

#: A leader constrains a follower when its interaction term exceeds this (m/s²) ...
FOLLOW_TERM = 0.3
#: ... for at least this long (s).
FOLLOW_MIN_S = 1.0
#: Shortest yield interval (s).
YIELD_MIN_S = 0.4
#: A cut-in counts when the affected vehicle starts following the cutter within this time (s) of the change.
CUT_IN_REACTION_S = 2.0


@dataclass(frozen=True)
class Follow:
    kind: ClassVar[str] = "follow"
    leader: int
    follower: int
    start_frame: int
    end_frame: int
    min_gap_m: float


@dataclass(frozen=True)
class CutIn:
    kind: ClassVar[str] = "cut_in"
    cutter: int
    affected: int
    frame: int


@dataclass(frozen=True)
class Yield:
    kind: ClassVar[str] = "yield"
    yielder: int
    to: int
    start_frame: int
    end_frame: int


@dataclass(frozen=True)
class LaneChange:
    kind: ClassVar[str] = "lane_change"
    vehicle: int
    from_lane: int
    to_lane: int
    frame: int


@dataclass(frozen=True)
class SpeedChange:
    kind: ClassVar[str] = "speed_change"
    vehicle: int
    frame: int
    old_desired_speed: float
    new_desired_speed: float


Interaction = Follow | CutIn | Yield | LaneChange | SpeedChange
KINDS: dict[str, type] = {cls.kind: cls for cls in (Follow, CutIn, Yield, LaneChange, SpeedChange)}


def _first_frame(item: Interaction) -> int:
    return item.start_frame if hasattr(item, "start_frame") else item.frame


def _last_frame(item: Interaction) -> int:
    return item.end_frame if hasattr(item, "end_frame") else item.frame


@dataclass(frozen=True)
class GroundTruth:
    """The interactions of one recording, sorted by kind (in KINDS order), first frame and ids."""

    interactions: tuple[Interaction, ...]

    def __post_init__(self) -> None:
        order = list(KINDS)
        ranked = sorted(self.interactions, key=lambda i: (order.index(i.kind), _first_frame(i), tuple(
            v for v in asdict(i).values())))
        object.__setattr__(self, "interactions", tuple(ranked))

    def of_kind(self, kind: str) -> tuple[Interaction, ...]:
        """The interactions of ``kind`` (ConfigError for an unknown kind)."""
        if kind not in KINDS:
            raise ConfigError(f"unknown interaction kind {kind!r}; expected one of {list(KINDS)}")
        return tuple(i for i in self.interactions if i.kind == kind)

    def to_json(self) -> str:
        """JSON text ``{"interactions": [{"kind": ..., ...}, ...]}``; floats rounded to mm / mm/s."""
        items = []
        for item in self.interactions:
            values = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in asdict(item).items()}
            items.append({"kind": item.kind, **values})
        return json.dumps({"interactions": items}, indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str) -> GroundTruth:
        """Parse ``to_json`` output (ConfigError naming the entry when malformed)."""
        try:
            entries = json.loads(text)["interactions"]
            return cls(tuple(KINDS[e["kind"]](**{k: v for k, v in e.items() if k != "kind"}) for e in entries))
        except (KeyError, TypeError, ValueError) as error:
            raise ConfigError(f"ground truth JSON is malformed: {error}") from None


def _runs(serial: np.ndarray, step: np.ndarray, other: np.ndarray, active: np.ndarray) -> list[tuple[int, int]]:
    """Row ranges [begin, end] (inclusive) of maximal stretches with the same serial and ``other``, consecutive
    steps and ``active`` true."""
    if not len(serial):
        return []
    new = np.concatenate([[True], (serial[1:] != serial[:-1]) | (other[1:] != other[:-1])
                          | (step[1:] != step[:-1] + 1) | (active[1:] != active[:-1])])
    begins = np.flatnonzero(new)
    ends = np.concatenate([begins[1:] - 1, [len(serial) - 1]])
    keep = active[begins]
    return list(zip(begins[keep].tolist(), ends[keep].tolist()))


class _Frames:
    """Step ↔ frame conversion and the recorded frame range of every tracked vehicle."""

    def __init__(self, ids: Mapping[int, int], tracks: Mapping[int, Track], first_step: int, first_frame: int):
        self.ids = ids
        self.tracks = tracks
        self.offset = first_frame - first_step

    def span(self, serial: int) -> tuple[int, int] | None:
        track_id = self.ids.get(int(serial))
        if track_id is None:
            return None
        track = self.tracks[track_id]
        return track.first_frame, track.last_frame

    def clip(self, a: int, b: int, begin_step: int, end_step: int) -> tuple[int, int] | None:
        """Frames of steps begin..end inside both vehicles' recorded spans, or None."""
        span_a, span_b = self.span(a), self.span(b)
        if span_a is None or span_b is None:
            return None
        first = max(begin_step + self.offset, span_a[0], span_b[0])
        last = min(end_step + self.offset, span_a[1], span_b[1])
        return (first, last) if last >= first else None


def build_ground_truth(log: TrafficLog, ids: Mapping[int, int], tracks: Mapping[int, Track], first_step: int,
                       first_frame: int, step: float) -> GroundTruth:
    """The ground truth of a recording made from ``log``: ``ids`` maps vehicle serials to track ids, ``tracks``
    holds the recorded tracks by id, simulation step ``first_step`` is frame ``first_frame``; ``step`` in s."""
    frames = _Frames(ids, tracks, first_step, first_frame)
    rows = log.rows
    serial, steps = rows["serial"], rows["step"]
    items: list[Interaction] = []
    follow_min = int(round(FOLLOW_MIN_S / step))
    follow_starts: dict[tuple[int, int], list[int]] = {}
    following = (rows["follow_leader"] >= 0) & (rows["follow_term"] > FOLLOW_TERM)
    for begin, end in _runs(serial, steps, rows["follow_leader"], following):
        follower, leader = int(serial[begin]), int(rows["follow_leader"][begin])
        clipped = frames.clip(follower, leader, int(steps[begin]), int(steps[end]))
        if clipped is None or clipped[1] - clipped[0] + 1 < follow_min:
            continue
        inside = slice(begin + clipped[0] - frames.offset - int(steps[begin]),
                       begin + clipped[1] - frames.offset - int(steps[begin]) + 1)
        items.append(Follow(ids[leader], ids[follower], clipped[0], clipped[1],
                            float(rows["follow_gap"][inside].min())))
        follow_starts.setdefault((leader, follower), []).append(int(steps[begin]))
    yield_min = int(round(YIELD_MIN_S / step))
    for begin, end in _runs(serial, steps, rows["yield_to"], rows["yield_to"] >= 0):
        yielder, other = int(serial[begin]), int(rows["yield_to"][begin])
        clipped = frames.clip(yielder, other, int(steps[begin]), int(steps[end]))
        if clipped is not None and clipped[1] - clipped[0] + 1 >= yield_min:
            items.append(Yield(ids[yielder], ids[other], clipped[0], clipped[1]))
    change_frames = {}
    for vehicle, start, end, _, _ in log.lane_changes.tolist():
        change = _lane_change(frames, vehicle, start, end)
        if change is not None:
            items.append(change)
            change_frames[(vehicle, start)] = change.frame
    reaction = int(round(CUT_IN_REACTION_S / step))
    for cutter, affected, start, end in log.cut_ins.tolist():
        frame = change_frames.get((cutter, start))
        span = frames.span(affected)
        if frame is None or span is None:
            continue
        reacted = any(start <= s <= end + reaction for s in follow_starts.get((cutter, affected), ()))
        if reacted and span[0] <= frame <= span[1]:
            items.append(CutIn(ids[cutter], ids[affected], frame))
    for vehicle, at, old, new in log.speed_changes.tolist():
        span = frames.span(vehicle)
        frame = int(at) + frames.offset
        if span is not None and span[0] <= frame <= span[1]:
            items.append(SpeedChange(ids[int(vehicle)], frame, float(old), float(new)))
    return GroundTruth(tuple(items))


def _lane_change(frames: _Frames, vehicle: int, start: int, end: int) -> LaneChange | None:
    """The lane change of ``vehicle`` during steps start..end, at the frame its recorded lane id changes."""
    track_id = frames.ids.get(vehicle)
    if track_id is None:
        return None
    track = frames.tracks[track_id]
    assert track.lane_ids is not None  # Track.__post_init__ fills it
    lo = max(start + frames.offset, track.first_frame) - track.first_frame
    hi = min(end + frames.offset, track.last_frame) - track.first_frame
    if hi <= lo:
        return None
    lanes = track.lane_ids[lo:hi + 1]
    changed = np.flatnonzero(np.diff(lanes) != 0)
    if not len(changed):
        return None
    j = int(changed[0])
    return LaneChange(track_id, int(lanes[j]), int(lanes[j + 1]), int(track.frames[lo + j + 1]))


def ground_truth_problems(ground_truth: GroundTruth, tracks: Mapping[int, Track]) -> Iterable[str]:
    """Problems with ``ground_truth`` against ``tracks``: unknown track ids or frames outside a track (empty when
    consistent). Used by tests and by readers of a written ground truth."""
    for item in ground_truth.interactions:
        values = asdict(item)
        ids = [v for k, v in values.items() if k in ("leader", "follower", "cutter", "affected", "yielder", "to",
                                                   "vehicle")]
        span = (_first_frame(item), _last_frame(item))
        for track_id in ids:
            track = tracks.get(track_id)
            if track is None:
                yield f"{item.kind}: no track {track_id}"
            elif not (track.first_frame <= span[0] <= span[1] <= track.last_frame):
                yield f"{item.kind}: frames {span} outside track {track_id} ({track.first_frame}..{track.last_frame})"
