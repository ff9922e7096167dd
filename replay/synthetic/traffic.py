"""The traffic simulation: vehicles on corridors of a Network, driven by IDM + MOBIL drivers with perception
delays, stepped at the recording's frame rate and vectorised over vehicles.

One step (Δt = 40 ms) for every vehicle at once:
1. arrivals from the scenario's inflows; exogenous desired-speed events (Poisson per driver);
2. leaders and followers: every vehicle is an entry (corridor, station) on its own corridor, on the target
   corridor while it changes lanes, and on corridors that share its current stretch; entries are sorted, so a
   vehicle's leader on a corridor is the next entry there;
3. accelerations: IDM towards each leader, seen with the driver's reaction delay τ (the leader's state τ ago,
   extrapolated at its then speed: ŝ = s(t) − Δodo_leader(τ) + τ v_leader(t−τ)), towards the scenario's
   obstacles (stop lines, lane ends, vehicles to yield to), under the road's speed profile and the scenario's
   speed caps; an emergency term brakes with (Δv)²/(2(s − 1 m)) when the delayed view would be too late;
4. MOBIL lane changes, a quintic lateral move over the driver's lane-change duration;
5. ballistic integration: u += v Δt + ½ a Δt² (stopping exactly at v = 0), v += a Δt.
The state of each step is logged for vehicles inside their corridor's logged stretch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .drivers import (DriverProfile, Drivers, free_road_acceleration, interaction_term, mobil_incentive,
                      next_desired_speed, smooth_step)
from .network import LEFT, RIGHT, Network

#: Hardest braking (m/s²) any driver applies.
MAX_DECEL = 8.0

#: Sort-key spacing between corridors (m); stations stay far below it.
KEY_SPAN = 1.0e5

#: Ordinary drivers consider a lane change every this many steps (staggered by vehicle); urgent ones every step.
MOBIL_PERIOD = 5

#: Smallest bumper gap (m) a lane change may leave to the new leader and to the new follower.
MIN_CHANGE_GAP = 2.0

#: Two lane changes starting in the same step towards the same corridor must be this far apart (m).
CHANGE_SEPARATION = 60.0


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


class Scenario(Protocol):
    """What a scenario provides to the simulation."""

    network: Network
    profile: DriverProfile
    #: (C,) station interval (m) per corridor in which vehicles are logged.
    logged_from: np.ndarray
    logged_to: np.ndarray

    def arrivals(self, simulation: Simulation) -> Arrivals | None:
        """Vehicles entering in this step (or None)."""

    def controls(self, simulation: Simulation, view: View) -> Controls:
        """Speed caps, obstacles and lane-change rules for the vehicles of ``view``."""


_LOG_FIELDS = ("step", "serial", "corridor", "station", "target", "target_station", "blend", "blend_rate",
               "speed", "follow_leader", "follow_term", "follow_gap", "yield_to")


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


class Simulation:
    """Vehicles of one scenario over time. Use ``run(steps, log_from_step)``; the RNG is the only randomness."""

    _SLOT_FIELDS = {
        "active": bool, "serial": np.int64, "corridor": np.int64, "station": float, "speed": float,
        "odometer": float, "spawn_step": np.int64, "length": float, "tag": np.int64, "max_rank": np.int64,
        "desired": float, "base_desired": float, "ceiling": float, "next_event": np.int64,
        "change_target": np.int64, "change_start": np.int64, "change_steps": np.int64, "cooldown_until": np.int64,
        **{name: (np.int64 if name.endswith("steps") else float) for name in Drivers.field_names()
           if name != "desired_speed"},
    }

    def __init__(self, scenario: Scenario, rng: np.random.Generator, step: float = 0.04, capacity: int = 256):
        self.scenario = scenario
        self.network = scenario.network
        self.profile = scenario.profile
        self.rng = rng
        self.dt = step
        self.step_index = 0
        self.history = int(np.ceil(self.profile.reaction_time[1] / step)) + 2
        self._capacity = 0
        self._slots: dict[str, np.ndarray] = {}
        self._odo_history = np.zeros((self.history, 0))
        self._speed_history = np.zeros((self.history, 0))
        self._grow(capacity)
        self._serials = 0
        self._vehicle_class: list[str] = []
        self._vehicle_length: list[float] = []
        self._vehicle_width: list[float] = []
        self._vehicle_tag: list[int] = []
        self._log: dict[str, list[np.ndarray]] = {name: [] for name in _LOG_FIELDS}
        self._speed_changes: list[np.ndarray] = []
        self._lane_changes: list[tuple[int, int, int, int, int]] = []
        self._cut_ins: list[tuple[int, int, int, int]] = []

    # -- slots ----------------------------------------------------------------------------------------------
    def _grow(self, capacity: int) -> None:
        old = self._capacity
        for name, dtype in self._SLOT_FIELDS.items():
            array = np.zeros(capacity, dtype=dtype)
            if old:
                array[:old] = self._slots[name]
            self._slots[name] = array
        self._slots["change_target"][old:] = -1
        for name in ("_odo_history", "_speed_history"):
            array = np.zeros((self.history, capacity))
            array[:, :old] = getattr(self, name)
            setattr(self, name, array)
        self._capacity = capacity

    def __getattr__(self, name: str) -> np.ndarray:
        slots = self.__dict__.get("_slots")
        if slots is not None and name in slots:
            return slots[name]
        raise AttributeError(name)

    @property
    def time(self) -> float:
        """Simulated time (s) of the current step."""
        return self.step_index * self.dt

    def add(self, arrivals: Arrivals) -> None:
        """Put ``arrivals`` on the road now."""
        count = len(arrivals.corridor)
        free = np.flatnonzero(~self.active)
        if len(free) < count:
            self._grow(max(2 * self._capacity, self._capacity + count))
            free = np.flatnonzero(~self.active)
        slots = free[:count]
        s = self._slots
        s["active"][slots] = True
        s["serial"][slots] = np.arange(self._serials, self._serials + count)
        self._serials += count
        s["corridor"][slots] = arrivals.corridor
        s["station"][slots] = arrivals.station
        s["speed"][slots] = arrivals.speed
        s["odometer"][slots] = 0.0
        s["spawn_step"][slots] = self.step_index
        s["length"][slots] = arrivals.length
        s["tag"][slots] = arrivals.tag
        s["max_rank"][slots] = arrivals.max_lane_rank
        s["desired"][slots] = arrivals.drivers.desired_speed
        s["base_desired"][slots] = arrivals.drivers.desired_speed
        s["ceiling"][slots] = arrivals.speed_ceiling
        s["change_target"][slots] = -1
        s["cooldown_until"][slots] = self.step_index
        for name in Drivers.field_names():
            if name != "desired_speed":
                s[name][slots] = getattr(arrivals.drivers, name)
        s["next_event"][slots] = self.step_index + self._event_waits(count)
        self._odo_history[:, slots] = 0.0
        self._speed_history[:, slots] = arrivals.speed
        self._vehicle_class.extend(str(c) for c in arrivals.vehicle_class)
        self._vehicle_length.extend(float(x) for x in arrivals.length)
        self._vehicle_width.extend(float(x) for x in arrivals.width)
        self._vehicle_tag.extend(int(x) for x in arrivals.tag)

    def _event_waits(self, count: int) -> np.ndarray:
        rate = self.profile.speed_change_rate
        if rate <= 0:
            return np.full(count, np.iinfo(np.int64).max // 2)
        return np.ceil(self.rng.exponential(1.0 / rate, count) / self.dt).astype(np.int64)

    def first_on(self, corridors: Sequence[int]) -> tuple[float, float, float] | None:
        """(station m, speed m/s, length m) of the rearmost vehicle on any of ``corridors`` (as own or target
        corridor), or None when they are empty. Used to admit new vehicles at a corridor start."""
        on = self.active & (np.isin(self.corridor, corridors) | np.isin(self.change_target, corridors))
        if not on.any():
            return None
        slots = np.flatnonzero(on)
        k = slots[np.argmin(self.station[slots])]
        return float(self.station[k]), float(self.speed[k]), float(self.length[k])

    # -- one step -------------------------------------------------------------------------------------------
    def run(self, steps: int, log_from_step: int) -> None:
        """Advance ``steps`` steps, logging from step ``log_from_step`` on."""
        for _ in range(steps):
            self.advance(log=self.step_index >= log_from_step)

    def advance(self, log: bool) -> None:
        """One step: arrivals, desired-speed events, accelerations, lane changes, logging, integration."""
        t = self.step_index
        arrivals = self.scenario.arrivals(self)
        if arrivals is not None and len(arrivals.corridor):
            self.add(arrivals)
        self._odo_history[t % self.history] = self.odometer
        self._speed_history[t % self.history] = self.speed
        self._desired_speed_events(t)
        view = self._view()
        if len(view):
            controls = self.scenario.controls(self, view)
            accel, desired, follow, yield_to = self._accelerations(view, controls)
            self._lane_changes_start(view, controls, accel, desired, yield_to)
            if log:
                self._record(view, follow, yield_to)
            self._integrate(view, accel)
        self.step_index += 1

    def _desired_speed_events(self, t: int) -> None:
        due = np.flatnonzero(self.active & (self.next_event <= t))
        if not len(due):
            return
        old = self.desired[due].copy()
        new = next_desired_speed(self.rng, self.profile, old, self.base_desired[due], self.ceiling[due])
        self.desired[due] = new
        self.next_event[due] = t + self._event_waits(len(due))
        self._speed_changes.append(np.column_stack([self.serial[due], np.full(len(due), t), old, new]))

    def _view(self) -> View:
        slots = np.flatnonzero(self.active)
        count = len(slots)
        corridor = self.corridor[slots]
        station = self.station[slots]
        length = self.length[slots]
        target = self.change_target[slots]
        changing = np.flatnonzero(target >= 0)
        target_station = station.copy()
        if len(changing):
            target_station[changing] = self.network.neighbour_station(corridor[changing], station[changing],
                                                                      target[changing])
        vehicles = [np.arange(count), changing]
        corridors = [corridor, target[changing]]
        stations = [station, target_station[changing]]
        net = self.network
        for m in range(net.shared_other.shape[1]):
            other = net.shared_other[corridor, m]
            inside = np.flatnonzero((other >= 0) & (station >= net.shared_from[corridor, m])
                                    & (station < net.shared_to[corridor, m]))
            vehicles.append(inside)
            corridors.append(other[inside])
            stations.append(station[inside] + net.shared_shift[corridor[inside], m])
        entry_vehicle = np.concatenate(vehicles)
        entry_corridor = np.concatenate(corridors)
        entry_station = np.concatenate(stations)
        keys = entry_corridor * KEY_SPAN + entry_station
        order = np.argsort(keys, kind="stable")
        keys, entry_vehicle = keys[order], entry_vehicle[order]
        entry_corridor, entry_station = entry_corridor[order], entry_station[order]
        rank = np.empty(len(order), dtype=np.int64)
        rank[order] = np.arange(len(order))
        total = len(order)

        def neighbour(entry_rank: np.ndarray, step: int, own: np.ndarray) -> np.ndarray:
            other = np.clip(entry_rank + step, 0, total - 1)
            valid = (entry_rank + step >= 0) & (entry_rank + step < total) & (entry_corridor[other] == own)
            return np.where(valid, other, -1)

        ahead = neighbour(rank[:count], 1, corridor)
        behind = neighbour(rank[:count], -1, corridor)
        leader = np.where(ahead >= 0, entry_vehicle[ahead], -1)
        follower = np.where(behind >= 0, entry_vehicle[behind], -1)
        leader_gap = np.where(ahead >= 0, entry_station[ahead] - station - 0.5 * (length + length[leader]), np.inf)
        target_leader = np.full(count, -1)
        target_gap = np.full(count, np.inf)
        if len(changing):
            t_ahead = neighbour(rank[count:count + len(changing)], 1, target[changing])
            has = t_ahead >= 0
            lead = entry_vehicle[t_ahead]
            target_leader[changing] = np.where(has, lead, -1)
            target_gap[changing] = np.where(
                has, entry_station[t_ahead] - target_station[changing] - 0.5 * (length[changing] + length[lead]),
                np.inf)
        return View(slots, corridor, station, self.speed[slots], length, target, target_station, leader,
                    leader_gap, follower, target_leader, target_gap, keys, entry_vehicle, entry_corridor,
                    entry_station)

    def _idm_terms(self, view: View, follower: np.ndarray, leader: np.ndarray, gap: np.ndarray,
                   delayed: bool) -> tuple[np.ndarray, np.ndarray]:
        """(interaction term m/s², emergency deceleration need m/s²) of view vehicles ``follower`` towards
        ``leader`` at true bumper gaps ``gap``, seen with reaction delay when ``delayed``."""
        fs, ls = view.slots[follower], view.slots[leader]
        speed = self.speed[fs]
        leader_speed = self.speed[ls]
        if delayed:
            t = self.step_index
            delay = np.minimum(self.delay_steps[fs], t - self.spawn_step[ls])
            row = (t - delay) % self.history
            seen_speed = self._speed_history[row, ls]
            seen_gap = gap - (self.odometer[ls] - self._odo_history[row, ls]) + delay * self.dt * seen_speed
        else:
            seen_speed, seen_gap = leader_speed, gap
        term = interaction_term(speed, seen_speed, seen_gap, self.time_headway[fs], self.min_gap[fs],
                                self.max_accel[fs], self.comfort_decel[fs])
        closing = np.maximum(speed - leader_speed, 0.0)
        need = closing**2 / (2.0 * np.maximum(gap - 1.0, 0.1))
        return term, need

    def _accelerations(self, view: View, controls: Controls):
        """Accelerations (N,) m/s², effective desired speeds (N,), the binding leader (serial, term, gap) per
        vehicle and the vehicle yielded to (serial or −1)."""
        slots = view.slots
        count = len(view)
        net = self.network
        limit = net.speed_profile(view.corridor, view.station)
        changing = view.target >= 0
        if changing.any():
            limit = np.where(changing, np.minimum(limit, net.speed_profile(np.maximum(view.target, 0),
                                                                           view.target_station)), limit)
        desired = np.maximum(np.minimum(np.minimum(self.desired[slots], limit), controls.speed_cap), 0.5)
        a_max, b = self.max_accel[slots], self.comfort_decel[slots]
        free = free_road_acceleration(view.speed, desired, a_max, b)
        terms = np.zeros((count, 2))
        needs = np.zeros((count, 2))
        gaps = np.full((count, 2), np.inf)
        leaders = np.stack([view.leader, view.target_leader], axis=1)
        for column, gap in ((0, view.leader_gap), (1, view.target_leader_gap)):
            has = np.flatnonzero(leaders[:, column] >= 0)
            if len(has):
                terms[has, column], needs[has, column] = self._idm_terms(view, has, leaders[has, column],
                                                                         gap[has], delayed=True)
                gaps[has, column] = gap[has]
        progress = (self.step_index - self.change_start[slots]) / np.maximum(self.change_steps[slots], 1)
        half_moved = changing & (progress >= 0.5)
        terms[half_moved, 0], needs[half_moved, 0] = 0.0, 0.0
        binding = np.argmax(terms, axis=1)
        rows = np.arange(count)
        follow_term = terms[rows, binding]
        follow_leader = np.where(follow_term > 0, leaders[rows, binding], -1)
        accel = free - follow_term
        need = needs.max(axis=1)
        yield_to = np.full(count, -1)
        obstacles = controls.obstacles
        if len(obstacles.vehicle):
            k = obstacles.vehicle
            fs = slots[k]
            term = interaction_term(view.speed[k], obstacles.speed, obstacles.gap, self.time_headway[fs],
                                    self.min_gap[fs], a_max[k], b[k])
            closing = np.maximum(view.speed[k] - obstacles.speed, 0.0)
            obstacle_need = closing**2 / (2.0 * np.maximum(obstacles.gap - 1.0, 0.1))
            stop_point = np.isfinite(obstacles.braking)
            stopping = stop_point & (obstacle_need >= 0.75 * np.where(stop_point, obstacles.braking, 0.0))
            obstacle_accel = np.where(stop_point, np.where(stopping, -obstacle_need, np.inf), free[k] - term)
            obstacle_need = np.where(stop_point, 0.0, obstacle_need)
            np.maximum.at(need, k, obstacle_need)
            without = accel.copy()
            np.minimum.at(accel, k, obstacle_accel)
            order = np.lexsort((obstacle_accel, k))
            first = np.concatenate([[True], k[order][1:] != k[order][:-1]])
            strongest = order[first]
            who, cause = k[strongest], obstacles.cause[strongest]
            binds = (without[who] - accel[who] > 0.3) & (cause >= 0)
            yield_to[who[binds]] = self.serial[slots[cause[binds]]]
        accel = np.where(need > b, np.minimum(accel, -need), accel)
        accel = np.clip(accel, -MAX_DECEL, a_max)
        leader_serial = np.where(follow_leader >= 0, self.serial[slots[np.maximum(follow_leader, 0)]], -1)
        follow = (leader_serial, follow_term, gaps[rows, binding])
        return accel, desired, follow, yield_to

    def _lane_changes_start(self, view: View, controls: Controls, accel: np.ndarray, desired: np.ndarray,
                            yield_to: np.ndarray) -> None:
        t = self.step_index
        slots = view.slots
        net = self.network
        eligible = ((view.target < 0) & (t >= self.cooldown_until[slots])
                    & (((self.serial[slots] + t) % MOBIL_PERIOD == 0) | controls.urgent))
        candidates = np.flatnonzero(eligible & controls.allow.any(axis=1))
        if not len(candidates):
            return
        best_side = np.full(len(candidates), -1)
        best_score = np.full(len(candidates), -np.inf)
        best_target = np.full(len(candidates), -1)
        best_follower = np.full(len(candidates), -1)
        blocker = np.full(len(candidates), -1)
        k = candidates
        fs = slots[k]
        corridor, station, speed, length = view.corridor[k], view.station[k], view.speed[k], view.length[k]
        own = (self.time_headway[fs], self.min_gap[fs], self.max_accel[fs], self.comfort_decel[fs])
        free_all = free_road_acceleration(view.speed, desired, self.max_accel[slots], self.comfort_decel[slots])

        def accel_behind(follower: np.ndarray, lead_speed: np.ndarray, gap: np.ndarray) -> np.ndarray:
            """IDM acceleration of view vehicles ``follower`` (−1: none → 0) behind a leader."""
            has = follower >= 0
            f = np.maximum(follower, 0)
            s = slots[f]
            term = interaction_term(view.speed[f], lead_speed, gap, self.time_headway[s], self.min_gap[s],
                                    self.max_accel[s], self.comfort_decel[s])
            return np.where(has, free_all[f] - term, 0.0)

        old_follower = view.follower[k]
        own_leader = view.leader[k]
        old_lead_speed = np.where(own_leader >= 0, view.speed[np.maximum(own_leader, 0)], 0.0)
        of_gap_now = np.where(old_follower >= 0,
                              station - view.station[np.maximum(old_follower, 0)]
                              - 0.5 * (length + view.length[np.maximum(old_follower, 0)]), np.inf)
        of_gap_after = np.where(own_leader >= 0, of_gap_now + length + view.leader_gap[k], np.inf)
        of_old = accel_behind(old_follower, speed, of_gap_now)
        of_new = np.where(own_leader >= 0, accel_behind(old_follower, old_lead_speed, of_gap_after),
                          np.where(old_follower >= 0, free_all[np.maximum(old_follower, 0)], 0.0))
        for side in (LEFT, RIGHT):
            target = net.change_target(corridor, station, side)
            allowed = (target >= 0) & controls.allow[k, side]
            allowed &= net.lane_rank[np.maximum(target, 0)] <= self.max_rank[fs]
            if not allowed.any():
                continue
            tgt = np.maximum(target, 0)
            level = net.neighbour_station(corridor, station, tgt)
            new_leader, leader_station, new_follower, follower_station = view.neighbours(tgt, level)
            nl, nf = np.maximum(new_leader, 0), np.maximum(new_follower, 0)
            gap_ahead = np.where(new_leader >= 0, leader_station - level - 0.5 * (length + view.length[nl]), np.inf)
            gap_behind = np.where(new_follower >= 0,
                                  level - follower_station - 0.5 * (length + view.length[nf]), np.inf)
            lead_speed = np.where(new_leader >= 0, view.speed[nl], 0.0)
            self_new = free_all[k] - np.where(new_leader >= 0, interaction_term(speed, lead_speed, gap_ahead, *own),
                                              0.0)
            nf_new = accel_behind(new_follower, speed, gap_behind)
            nf_gap_old = np.where(new_leader >= 0, gap_behind + length + gap_ahead, np.inf)
            nf_old = np.where(new_leader >= 0, accel_behind(new_follower, lead_speed, nf_gap_old),
                              np.where(new_follower >= 0, free_all[nf], 0.0))
            safe_decel = np.maximum(self.safe_decel[fs], controls.safe_decel[k])
            safe = ((gap_ahead > MIN_CHANGE_GAP) & (gap_behind > MIN_CHANGE_GAP)
                    & (nf_new >= -safe_decel) & (self_new >= -safe_decel))
            incentive = mobil_incentive(self_new, accel[k], nf_new, nf_old, of_new, of_old, self.politeness[fs])
            bias = self.profile.keep_right_bias if side == LEFT else -self.profile.keep_right_bias
            score = incentive - (self.change_threshold[fs] + bias + controls.change_bias[k, side])
            wanted = allowed & (score > 0)
            unsafe_blocker = np.where(gap_behind <= MIN_CHANGE_GAP, new_follower,
                                      np.where(nf_new < -safe_decel, new_follower, new_leader))
            blocker = np.where(wanted & ~safe & (blocker < 0), unsafe_blocker, blocker)
            better = wanted & safe & (score > best_score)
            best_side = np.where(better, side, best_side)
            best_score = np.where(better, score, best_score)
            best_target = np.where(better, target, best_target)
            best_follower = np.where(better, new_follower, best_follower)
        blocked = controls.merge_wanted[k] & (best_side < 0) & (blocker >= 0) & (yield_to[k] < 0)
        yield_to[k[blocked]] = self.serial[slots[blocker[blocked]]]
        chosen = np.flatnonzero(best_side >= 0)
        if not len(chosen):
            return
        order = chosen[np.lexsort((station[chosen], best_target[chosen]))]
        last_target, last_station = -1, -np.inf
        for i in order:
            level = station[i]
            if best_target[i] == last_target and level - last_station < CHANGE_SEPARATION:
                continue
            last_target, last_station = best_target[i], level
            slot = fs[i]
            self.change_target[slot] = best_target[i]
            self.change_start[slot] = t
            steps = int(max(10, min(self.lane_change_steps[slot], controls.change_steps[k[i]])))
            self.change_steps[slot] = steps
            if best_follower[i] >= 0:
                self._cut_ins.append((int(self.serial[slot]), int(self.serial[slots[best_follower[i]]]), t,
                                      t + steps))

    def _record(self, view: View, follow: tuple[np.ndarray, ...], yield_to: np.ndarray) -> None:
        changing = view.target >= 0
        corridor_of = np.where(changing, np.maximum(view.target, 0), view.corridor)
        logged_station = np.where(changing, view.target_station, view.station)
        scenario = self.scenario
        inside = ((view.station >= scenario.logged_from[view.corridor])
                  & (view.station <= scenario.logged_to[view.corridor]))
        inside |= changing & (logged_station >= scenario.logged_from[corridor_of]) & (
            logged_station <= scenario.logged_to[corridor_of])
        rows = np.flatnonzero(inside)
        if not len(rows):
            return
        slots = view.slots[rows]
        progress = (self.step_index - self.change_start[slots]) / np.maximum(self.change_steps[slots], 1)
        blend, rate = smooth_step(progress)
        is_changing = changing[rows]
        blend = np.where(is_changing, blend, 0.0)
        rate = np.where(is_changing, rate / (np.maximum(self.change_steps[slots], 1) * self.dt), 0.0)
        target = np.where(is_changing, view.target[rows], view.corridor[rows])
        log = self._log
        log["step"].append(np.full(len(rows), self.step_index, dtype=np.int64))
        log["serial"].append(self.serial[slots])
        log["corridor"].append(view.corridor[rows])
        log["station"].append(view.station[rows])
        log["target"].append(target)
        log["target_station"].append(view.target_station[rows])
        log["blend"].append(blend)
        log["blend_rate"].append(rate)
        log["speed"].append(view.speed[rows])
        log["follow_leader"].append(follow[0][rows])
        log["follow_term"].append(follow[1][rows])
        log["follow_gap"].append(follow[2][rows])
        log["yield_to"].append(yield_to[rows])

    def _integrate(self, view: View, accel: np.ndarray) -> None:
        slots = view.slots
        dt = self.dt
        speed = view.speed
        new_speed = speed + accel * dt
        stops = new_speed < 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            distance = np.where(stops, -speed**2 / (2.0 * np.minimum(accel, -1e-9)), speed * dt + 0.5 * accel * dt**2)
        self.speed[slots] = np.maximum(new_speed, 0.0)
        self.station[slots] += distance
        self.odometer[slots] += distance
        t = self.step_index + 1
        changing = slots[view.target >= 0]
        done = changing[t - self.change_start[changing] >= self.change_steps[changing]]
        if len(done):
            target = self.change_target[done]
            self.station[done] = self.network.neighbour_station(self.corridor[done], self.station[done], target)
            for slot, old, new in zip(done, self.corridor[done], target):
                self._lane_changes.append((int(self.serial[slot]), int(self.change_start[slot]), t, int(old),
                                           int(new)))
            self.corridor[done] = target
            self.change_target[done] = -1
            self.cooldown_until[done] = t + self.cooldown_steps[done]
        leaving = slots[self.station[slots] >= self.network.length[self.corridor[slots]]]
        self.active[leaving] = False
        self.change_target[leaving] = -1

    # -- results --------------------------------------------------------------------------------------------
    def log(self) -> TrafficLog:
        """The recorded rows, sorted by (serial, step), and the events."""
        rows = {name: (np.concatenate(parts) if parts else np.zeros(0)) for name, parts in self._log.items()}
        if len(rows["serial"]):
            order = np.lexsort((rows["step"], rows["serial"]))
            rows = {name: values[order] for name, values in rows.items()}
        speed_changes = np.concatenate(self._speed_changes) if self._speed_changes else np.zeros((0, 4))
        return TrafficLog(
            rows=rows,
            vehicle_class=np.array(self._vehicle_class, dtype=object),
            length=np.array(self._vehicle_length),
            width=np.array(self._vehicle_width),
            tag=np.array(self._vehicle_tag, dtype=np.int64),
            speed_changes=speed_changes,
            lane_changes=np.array(self._lane_changes, dtype=np.int64).reshape(-1, 5),
            cut_ins=np.array(self._cut_ins, dtype=np.int64).reshape(-1, 4),
        )
