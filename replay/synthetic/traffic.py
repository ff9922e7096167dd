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
from typing import Protocol

import numpy as np

from .drivers import (
    DriverProfile,
    Drivers,
    free_road_acceleration,
    interaction_term,
    next_desired_speed,
    smooth_step,
)
from .lane_changes import LaneChanges
from .network import Network
from .traffic_data import KEY_SPAN, Arrivals, Controls, TrafficLog, View

#: Hardest braking (m/s²) any driver applies.
MAX_DECEL = 8.0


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


class Simulation(LaneChanges):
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
        terms, needs = np.zeros((count, 2)), np.zeros((count, 2))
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
            assert obstacles.braking is not None  # Obstacles.__post_init__ fills it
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
