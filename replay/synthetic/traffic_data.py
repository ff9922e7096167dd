"""The data the traffic simulation exchanges with its scenarios and its callers: ``Arrivals`` (vehicles a scenario
adds), ``Obstacles`` and ``Controls`` (a scenario's per-step instructions), ``View`` (the active vehicles of one step
and their neighbours) and ``TrafficLog`` (what a simulation recorded).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .drivers import Drivers

__all__ = ["KEY_SPAN", "Arrivals", "Controls", "Obstacles", "TrafficLog", "View"]

#: Sort-key spacing between corridors (m); stations stay far below it.
KEY_SPAN = 1.0e5


@dataclass(frozen=True)
class Arrivals:
    """Vehicles a scenario adds in one step, each field (M,).

    ``speed_ceiling`` (m/s) caps rises of the desired speed; ``max_lane_rank`` the lanes a vehicle may use
    (0 = rightmost only); ``tag`` is the scenario's own label (route, origin).
    """

    corridor: np.ndarray
    station: np.ndarray
    speed: np.ndarray
    vehicle_class: np.ndarray
    length: np.ndarray
    width: np.ndarray
    drivers: Drivers
    speed_ceiling: np.ndarray
    max_lane_rank: np.ndarray
    tag: np.ndarray


@dataclass(frozen=True)
class Obstacles:
    """Virtual leaders the scenario imposes, K of them: ``vehicle`` (K,) view index, ``gap`` (K,) m from the
    vehicle's front bumper, ``speed`` (K,) m/s, ``cause`` (K,) view index of the vehicle yielded to or −1.

    ``braking`` (K,) m/s² makes an obstacle a stop point (speed 0) approached by constant deceleration instead
    of IDM: the driver keeps going until stopping in time needs ¾ of ``braking``, then brakes with
    v²/(2(s − 1 m)). NaN: an ordinary IDM leader.
    """

    vehicle: np.ndarray
    gap: np.ndarray
    speed: np.ndarray
    cause: np.ndarray
    braking: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.braking is None:
            object.__setattr__(self, "braking", np.full(len(self.vehicle), np.nan))

    @staticmethod
    def none() -> Obstacles:
        empty = np.zeros(0)
        return Obstacles(empty.astype(np.int64), empty, empty, empty.astype(np.int64))

    @staticmethod
    def join(parts: Sequence[Obstacles]) -> Obstacles:
        if not parts:
            return Obstacles.none()
        return Obstacles(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("vehicle", "gap", "speed",
                                                                                     "cause", "braking")))


@dataclass
class Controls:
    """The scenario's per-step instructions for the N vehicles of the view.

    Attributes:
        speed_cap: (N,) m/s upper bound on the desired speed.
        obstacles: virtual leaders.
        allow: (N, 2) whether a change to the LEFT / RIGHT is permitted.
        change_bias: (N, 2) m/s² added to the MOBIL threshold per side (negative: keener).
        urgent: (N,) consider lane changes every step.
        change_steps: (N,) longest lane-change duration (steps) allowed now.
        merge_wanted: (N,) record the vehicle that blocks a wanted lane change as one it yields to.
        safe_decel: (N,) m/s², raises the driver's MOBIL b_safe (a merger running out of lane accepts more).
    """

    speed_cap: np.ndarray
    obstacles: Obstacles
    allow: np.ndarray
    change_bias: np.ndarray
    urgent: np.ndarray
    change_steps: np.ndarray
    merge_wanted: np.ndarray
    safe_decel: np.ndarray

    @staticmethod
    def default(count: int) -> Controls:
        return Controls(
            speed_cap=np.full(count, np.inf),
            obstacles=Obstacles.none(),
            allow=np.ones((count, 2), dtype=bool),
            change_bias=np.zeros((count, 2)),
            urgent=np.zeros(count, dtype=bool),
            change_steps=np.full(count, np.iinfo(np.int64).max),
            merge_wanted=np.zeros(count, dtype=bool),
            safe_decel=np.zeros(count),
        )


@dataclass(frozen=True, eq=False)
class View:
    """The active vehicles of one step (N of them, in slot order) and their same-corridor neighbours.

    ``leader`` / ``follower`` are view indices (−1 none) on the vehicle's own corridor, ``target_leader`` on the
    corridor it changes to; gaps are bumper to bumper (m, inf without a neighbour).
    """

    slots: np.ndarray
    corridor: np.ndarray
    station: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    target: np.ndarray
    target_station: np.ndarray
    leader: np.ndarray
    leader_gap: np.ndarray
    follower: np.ndarray
    target_leader: np.ndarray
    target_leader_gap: np.ndarray
    keys: np.ndarray = field(repr=False)
    entry_vehicle: np.ndarray = field(repr=False)
    entry_corridor: np.ndarray = field(repr=False)
    entry_station: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return len(self.slots)

    def neighbours(self, corridor: np.ndarray, station: np.ndarray) -> tuple[np.ndarray, ...]:
        """Vehicles around points (corridor, station) (Q,): (leader, leader station, follower, follower station);
        view indices −1 and stations ±inf where there is none."""
        position = np.searchsorted(self.keys, corridor * KEY_SPAN + station, side="right")
        count = len(self.keys)
        ahead = np.minimum(position, count - 1)
        behind = np.maximum(position - 1, 0)
        has_ahead = (position < count) & (self.entry_corridor[ahead] == corridor)
        has_behind = (position > 0) & (self.entry_corridor[behind] == corridor)
        return (np.where(has_ahead, self.entry_vehicle[ahead], -1),
                np.where(has_ahead, self.entry_station[ahead], np.inf),
                np.where(has_behind, self.entry_vehicle[behind], -1),
                np.where(has_behind, self.entry_station[behind], -np.inf))


@dataclass(frozen=True, eq=False)
class TrafficLog:
    """Everything the simulation recorded, as columns of R rows (one per logged vehicle and step), sorted by
    (serial, step), plus per-vehicle facts indexed by serial and the event lists.

    Row columns: step; serial (vehicle number in order of arrival); corridor, station (m); target corridor
    (−1 unless changing lanes) and the level station on it (m); blend w ∈ [0, 1] of the lateral move and its
    rate (1/s); speed (m/s); follow_leader (serial of the leader whose IDM interaction term is the largest, −1
    none), follow_term (that term, m/s²), follow_gap (its true bumper gap, m); yield_to (serial of a vehicle
    yielded to this step, −1 none).
    Events: speed_changes (serial, step, old m/s, new m/s); lane_changes (serial, start step, end step, from
    corridor, to corridor); cut_ins (cutter serial, new follower serial, start step, end step).
    """

    rows: dict[str, np.ndarray]
    vehicle_class: np.ndarray
    length: np.ndarray
    width: np.ndarray
    tag: np.ndarray
    speed_changes: np.ndarray
    lane_changes: np.ndarray
    cut_ins: np.ndarray
