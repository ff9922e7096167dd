"""The inD-like scenario: a four-arm junction of two-lane roads (one lane per direction), a priority road
(arms 0 and 2) crossed by a yielding one (arms 1 and 3), with pedestrians and cyclists on the sidewalks.

Arm a points along φ_a = ARM_HEADING + a·90°; its incoming lane (right-hand traffic) lies w/2 to the left of
the arm's outward direction, its outgoing lane w/2 to the right. Each route a → b (straight, left, right) is
one corridor: the approach lanelet (100 + a) up to the stop line, a curved connector (300 + 10 a + b, a cubic
Bézier) and the exit lanelet (200 + b). Routes of one arm share their approach (until the connectors part),
routes into one exit share it. Connectors whose centre lines come within CONFLICT_DISTANCE form a conflict
zone. Right of way, by rank (0 priority straight/right, 1 priority left, 2 minor right, 3 minor straight/left):
* at the stop line a driver goes only if no conflicting vehicle is in the junction and uncleared (for the
  priority road: in the zone), and every vehicle of a lower rank number would reach the zone later than the
  driver's critical gap (4–6 s) and its own time to clear the zone plus 1.5 s; else it brakes for the stop
  line (unless it can no longer stop comfortably);
* in the junction a driver stops before a zone that a vehicle which entered the junction earlier has not
  cleared, or that any vehicle occupies.
Turning speeds follow the connectors' curvature (lateral 2 m/s²); minor approaches slow to YIELD_SPEED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pyproj import Transformer

from ..errors import ConfigError
from ..recording import RecordingMeta
from ..roadmap import Lane, RoadMap
from .drivers import DriverProfile
from .inflow import Inflow
from .network import Corridor, Network, SharedRegion, curve_speed_limit, polyline_stations
from .scenario import SYNTHETIC_RECORDING_ID, Entry, TrafficScenario
from .tracks import TrackDraft
from .traffic import Simulation
from .traffic_data import Controls, Obstacles, View

LANE_WIDTH = 3.5
STOP_RADIUS = 12.0
APPROACH_RADIUS = 160.0
EXIT_RADIUS = 120.0
RECORDED_RADIUS = 60.0
ARM_HEADING = 0.3
CENTRE = np.array([62.0, -41.0])
CONFLICT_DISTANCE = 3.0
DIVERGE_DISTANCE = 2.0
YIELD_SPEED = 6.0
PRIORITY_ARMS = (0, 2)
SIDEWALK_OFFSET = LANE_WIDTH + 2.0
#: Radius (m) of the sidewalk's rounded corner.
CORNER_RADIUS = 6.0

#: Plausible UTM (zone 32N) origins of the inD locations (Aachen), by location id.
UTM_ORIGINS = {1: (293_487.0, 5_629_711.0), 2: (294_907.0, 5_628_236.0), 3: (293_981.0, 5_627_447.0),
               4: (297_331.0, 5_630_468.0)}


def arm_vectors(arm: int) -> tuple[np.ndarray, np.ndarray]:
    """(outward unit vector, its left normal) of arm ``arm``."""
    angle = ARM_HEADING + arm * math.pi / 2.0
    return np.array([math.cos(angle), math.sin(angle)]), np.array([-math.sin(angle), math.cos(angle)])


def _line(start: np.ndarray, end: np.ndarray, step: float = 5.0) -> np.ndarray:
    count = max(2, int(np.ceil(np.hypot(*(end - start)) / step)) + 1)
    return start + np.linspace(0.0, 1.0, count)[:, None] * (end - start)


def _bezier(p0: np.ndarray, d0: np.ndarray, p3: np.ndarray, d3: np.ndarray, count: int = 40) -> np.ndarray:
    handle = 0.4 * np.hypot(*(p3 - p0))
    p1, p2 = p0 + handle * d0, p3 - handle * d3
    t = np.linspace(0.0, 1.0, count)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3


def _offset(points: np.ndarray, offset: float) -> np.ndarray:
    """``points`` (K, 2) shifted ``offset`` m to their left."""
    d = np.gradient(points, axis=0)
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    return points + offset * np.column_stack([-d[:, 1], d[:, 0]])


def _distance_to(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """(K,) distance (m) of each of ``points`` (K, 2) to the polyline (M, 2)."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.einsum("kmi,mi->km", points[:, None, :] - a[None], ab) / np.maximum(np.einsum("mi,mi->m", ab, ab), 1e-12)
    foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.hypot(*(points[:, None, :] - foot).transpose(2, 0, 1)).min(axis=1)


@dataclass(frozen=True)
class JunctionOptions:
    """Options of ``generate("ind", ...)``.

    Attributes:
        priority_demand, minor_demand: vehicles per hour entering on each priority / yielding arm.
        truck_share: share of trucks and buses (``truck_bus``).
        turn_share: share of vehicles turning left and (each) turning right.
        speed_limit: m/s.
        critical_gap: range (s) of the drivers' critical gaps at the stop line.
        vrus_per_hour: pedestrians and cyclists per hour on the sidewalks (a third of them cyclists).
        warmup: simulated time (s) before the first frame.
        recording_id: default SYNTHETIC_RECORDING_ID, an id no real recording has; location_id: as in inD's
            recordingMeta (location 1–4).
    """

    priority_demand: float = 500.0
    minor_demand: float = 200.0
    truck_share: float = 0.05
    turn_share: float = 0.25
    speed_limit: float = 13.89
    critical_gap: tuple[float, float] = (4.0, 6.0)
    vrus_per_hour: float = 90.0
    warmup: float = 40.0
    recording_id: int = SYNTHETIC_RECORDING_ID
    location_id: int = 1

    def __post_init__(self) -> None:
        if self.location_id not in UTM_ORIGINS:
            raise ConfigError(f"ind option 'location_id' must be one of {sorted(UTM_ORIGINS)}, got {self.location_id}")
        if not 0.0 <= self.turn_share <= 0.5:
            raise ConfigError(f"ind option 'turn_share' must be in [0, 0.5], got {self.turn_share}")
        for name in ("priority_demand", "minor_demand", "speed_limit", "warmup"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ind option {name!r} must be positive, got {getattr(self, name)}")
        if self.vrus_per_hour < 0 or self.critical_gap[0] <= 0:
            raise ConfigError("ind options 'vrus_per_hour' and 'critical_gap' must not be negative")


class JunctionScenario(TrafficScenario):
    """Corridor per route (origin arm, exit arm); ``route_arms[c]`` = (a, b)."""

    def __init__(self, options: JunctionOptions, rng: np.random.Generator):
        super().__init__(rng)
        self.options = options
        self.profile = DriverProfile(close_follower_share=0.1, normal_time_headway=(1.0, 1.8),
                                     speed_change_rate=0.0, politeness=(0.2, 0.8))
        self.speed_ceiling = (14.0, 16.0)
        approach, exits, connectors = {}, {}, {}
        for a in range(4):
            e, n = arm_vectors(a)
            approach[a] = _line(CENTRE + APPROACH_RADIUS * e + 0.5 * LANE_WIDTH * n,
                                CENTRE + STOP_RADIUS * e + 0.5 * LANE_WIDTH * n)
            exits[a] = _line(CENTRE + STOP_RADIUS * e - 0.5 * LANE_WIDTH * n,
                             CENTRE + EXIT_RADIUS * e - 0.5 * LANE_WIDTH * n)
        for a in range(4):
            for b in range(4):
                if a != b:
                    ea, eb = arm_vectors(a)[0], arm_vectors(b)[0]
                    connectors[a, b] = _bezier(approach[a][-1], -ea, exits[b][0], eb)
        self.route_arms = [(a, b) for a in range(4) for b in range(4) if a != b]
        corridors, stop_station, exit_station, rank = [], [], [], []
        for a, b in self.route_arms:
            points = np.concatenate([approach[a], connectors[a, b][1:], exits[b][1:]])
            stations = polyline_stations(points)
            stop = stations[len(approach[a]) - 1]
            exit_ = stations[len(approach[a]) + len(connectors[a, b]) - 2]
            limit = np.minimum(curve_speed_limit(points, 2.0, options.speed_limit), options.speed_limit)
            if a not in PRIORITY_ARMS:
                limit = np.where(np.abs(stations - stop) < 3.0, np.minimum(limit, YIELD_SPEED), limit)
            turn = (b - a) % 4
            rank.append((0 if turn in (1, 2) else 1) if a in PRIORITY_ARMS else (2 if turn == 1 else 3))
            corridors.append(Corridor(points, ((100 + a, 0.0), (300 + 10 * a + b, stop), (200 + b, exit_)),
                                      speed_limit=limit))
            stop_station.append(stop)
            exit_station.append(exit_)
        self.stop_station = np.array(stop_station)
        self.exit_station = np.array(exit_station)
        self.rank = np.array(rank)
        self.connectors = connectors
        self.network = Network(corridors, shared=self._shared(corridors), anticipation_decel=1.5)
        self._zones(corridors)
        self.road_map = self._road_map(approach, exits, connectors)
        margin = 8.0
        logged_from, logged_to = [], []
        for corridor in corridors:
            inside = np.hypot(*(corridor.points - CENTRE).T) <= RECORDED_RADIUS + margin
            logged_from.append(corridor.station[inside].min())
            logged_to.append(corridor.station[inside].max())
        self.logged_from, self.logged_to = np.array(logged_from), np.array(logged_to)
        self.warmup = options.warmup
        self.entries = []
        share_of_turn = {1: options.turn_share, 2: 1.0 - 2.0 * options.turn_share, 3: options.turn_share}
        for a in range(4):
            routes = [k for k, (o, _) in enumerate(self.route_arms) if o == a]
            weights = [share_of_turn[(self.route_arms[k][1] - a) % 4] for k in routes]
            flow = options.priority_demand if a in PRIORITY_ARMS else options.minor_demand
            self.entries.append(Entry(Inflow(rng, flow, min_headway=1.5), tuple(routes), tuple(weights),
                                      tuple(routes), {"truck_bus": options.truck_share}, tag=a))
        self._critical_gap: dict[int, float] = {}
        self._entered: dict[int, int] = {}

    # -- geometry -------------------------------------------------------------------------------------------
    def _shared(self, corridors: list[Corridor]) -> list[SharedRegion]:
        regions = []
        for q, (a, b) in enumerate(self.route_arms):
            for r, (c, d) in enumerate(self.route_arms):
                if q == r:
                    continue
                if a == c:
                    connector = self.connectors[a, b]
                    apart = _distance_to(connector, self.connectors[c, d]) > DIVERGE_DISTANCE
                    length = polyline_stations(connector)[int(np.argmax(apart))] if apart.any() else 0.0
                    regions.append(SharedRegion(q, r, 0.0, self.stop_station[q] + length, 0.0))
                elif b == d:
                    regions.append(SharedRegion(q, r, self.exit_station[q], corridors[q].length + 1.0,
                                                self.exit_station[r] - self.exit_station[q]))
        return regions

    def _zones(self, corridors: list[Corridor]) -> None:
        """zone_from/zone_to[r, q]: stations on r of its stretch within CONFLICT_DISTANCE of q's connector."""
        count = len(corridors)
        self.zone_from = np.full((count, count), np.nan)
        self.zone_to = np.full((count, count), np.nan)
        for r, (a, b) in enumerate(self.route_arms):
            mine = self.connectors[a, b]
            stations = self.stop_station[r] + polyline_stations(mine)
            fine = np.linspace(stations[0], stations[-1], int((stations[-1] - stations[0]) / 0.25) + 2)
            points = np.column_stack([np.interp(fine, stations, mine[:, 0]), np.interp(fine, stations, mine[:, 1])])
            for q, (c, d) in enumerate(self.route_arms):
                if c == a:
                    continue
                close = _distance_to(points, self.connectors[c, d]) < CONFLICT_DISTANCE
                if close.any():
                    self.zone_from[r, q] = fine[close].min()
                    self.zone_to[r, q] = fine[close].max()

    def _road_map(self, approach, exits, connectors) -> RoadMap:
        limit = self.options.speed_limit
        lanes = []
        half = 0.5 * LANE_WIDTH
        for a in range(4):
            successors = tuple(300 + 10 * a + b for b in range(4) if b != a)
            predecessors = tuple(300 + 10 * b + a for b in range(4) if b != a)
            lanes.append(Lane(100 + a, _offset(approach[a], half), _offset(approach[a], -half),
                              successors=successors, speed_limit=limit))
            lanes.append(Lane(200 + a, _offset(exits[a], half), _offset(exits[a], -half),
                              predecessors=predecessors, speed_limit=limit))
        for (a, b), points in sorted(connectors.items()):
            lanes.append(Lane(300 + 10 * a + b, _offset(points, half), _offset(points, -half), successors=(200 + b,),
                              predecessors=(100 + a,), speed_limit=limit))
        return RoadMap(lanes)

    # -- behaviour ------------------------------------------------------------------------------------------
    def desired_speed(self, vehicle_class: str, corridor: int) -> float:
        limit = self.options.speed_limit
        if vehicle_class == "truck_bus":
            return float(self.rng.uniform(0.65, 0.8) * limit)
        return float(np.clip(self.rng.normal(0.88 * limit, 1.2), 8.0, 1.05 * limit))

    def controls(self, simulation: Simulation, view: View) -> Controls:
        """Stop-line gap acceptance and conflict-zone precedence (module docstring)."""
        controls = Controls.default(len(view))
        serials = simulation.serial[view.slots]
        t = simulation.step_index
        front = view.station + 0.5 * view.length
        rear = view.station - 0.5 * view.length
        r = view.corridor
        stop = self.stop_station[r]
        committed = front >= stop
        for k in np.flatnonzero(committed):
            self._entered.setdefault(int(serials[k]), t)
        for s in serials[~committed]:
            if int(s) not in self._critical_gap:
                self._critical_gap[int(s)] = float(self.rng.uniform(*self.options.critical_gap))
        entered = np.array([self._entered.get(int(s), np.iinfo(np.int64).max) for s in serials])
        z_from, z_to = self.zone_from[r][:, r], self.zone_to[r][:, r]   # [i, j]: zone on i's route vs j's
        other_from, other_to = self.zone_from[r][:, r].T, self.zone_to[r][:, r].T   # [i, j]: on j's route vs i's
        has = np.isfinite(z_from)
        cleared = rear[None, :] > other_to
        inside = (front[None, :] >= other_from) & ~cleared
        arrival = (other_from - front[None, :]) / np.maximum(view.speed[None, :], 1.0)
        lower_rank = self.rank[r][None, :] < self.rank[r][:, None]
        obstacles = []
        # at the stop line
        waiting = np.flatnonzero(~committed & (stop - front < 60.0))
        if len(waiting):
            gaps = np.array([self._critical_gap[int(serials[i])] for i in waiting])
            w = waiting
            minor = (self.rank[r[w]] > 0)[:, None]
            # the gap must also cover the waiting driver's own time to clear the zone from where it is
            accel = simulation.max_accel[view.slots[w]][:, None]
            clear = np.where(has[w], z_to[w] - front[w][:, None] + view.length[w][:, None], 0.0)
            speed = view.speed[w][:, None]
            clearing = (np.sqrt(speed**2 + 2.0 * accel * np.maximum(clear, 0.0)) - speed) / accel
            needed = np.maximum(gaps[:, None], clearing + 1.5)
            blocks = has[w] & ~cleared[w] & ((committed[None, :] & (minor | inside[w]))
                                             | (lower_rank[w] & (arrival[w] < needed)
                                                & (other_from[w] - front[None, :] < 150.0)))
            distance = stop[w] - front[w]
            can_stop = distance > view.speed[w] ** 2 / (2.0 * 2.0) + 1.0
            stopped = np.flatnonzero(blocks.any(axis=1) & can_stop)
            if len(stopped):
                urgency = np.where(blocks[stopped], np.where(committed[None, :], -1.0, arrival[w[stopped]]), np.inf)
                cause = np.argmin(urgency, axis=1)
                obstacles.append(Obstacles(w[stopped], distance[stopped], np.zeros(len(stopped)), cause))
        # inside the junction
        precedence = (entered[None, :] < entered[:, None]) | ((entered[None, :] == entered[:, None])
                                                            & (serials[None, :] < serials[:, None]))
        before = front[:, None] < z_from
        blocks = has & before & committed[:, None] & ~cleared & ((committed[None, :] & precedence) | inside)
        np.fill_diagonal(blocks, False)
        i, j = np.nonzero(blocks)
        if len(i):
            obstacles.append(Obstacles(i, z_from[i, j] - front[i], np.zeros(len(i)), j))
        controls.obstacles = Obstacles.join(obstacles)
        controls.allow[:] = False
        return controls

    # -- recording ------------------------------------------------------------------------------------------
    def recorded(self, position: np.ndarray, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        return np.hypot(*(position - CENTRE).T) <= RECORDED_RADIUS

    def scripted_drafts(self, first_step: int, frames: int, first_frame: int, step: float) -> list[TrackDraft]:
        """Pedestrians and cyclists walking / riding round a corner on the sidewalks, through the recorded area."""
        rate = self.options.vrus_per_hour / 3600.0
        if rate <= 0:
            return []
        rng = self.rng
        duration = frames * step
        drafts, time = [], -60.0
        while True:
            time += rng.exponential(1.0 / rate)
            if time >= duration:
                break
            cyclist = rng.random() < 1.0 / 3.0
            arm = int(rng.integers(4))
            e, n = arm_vectors(arm)
            bend = CENTRE + (SIDEWALK_OFFSET + CORNER_RADIUS) * (e + n)
            angles = np.linspace(-math.pi / 2.0, -math.pi, 12) + math.atan2(e[1], e[0])
            arc = bend + CORNER_RADIUS * np.column_stack([np.cos(angles), np.sin(angles)])
            path = np.concatenate([[CENTRE + RECORDED_RADIUS * 1.05 * e + SIDEWALK_OFFSET * n], arc,
                                   [CENTRE + SIDEWALK_OFFSET * e + RECORDED_RADIUS * 1.05 * n]])
            if rng.random() < 0.5:
                path = path[::-1]
            speed = rng.uniform(3.5, 4.8) if cyclist else rng.uniform(1.1, 1.6)
            arc = polyline_stations(path)
            first = max(0, int(np.ceil(time / step)))
            last = min(frames - 1, int(np.floor((time + arc[-1] / speed) / step)))
            if last < first:
                continue
            k = np.arange(first - 1, last + 2)
            s = np.clip((k * step - time) * speed, 0.0, arc[-1])
            points = np.column_stack([np.interp(s, arc, path[:, 0]), np.interp(s, arc, path[:, 1])])
            velocity = np.gradient(points, step, axis=0)
            accel = np.gradient(velocity, step, axis=0)
            inside = np.hypot(*(points[1:-1] - CENTRE).T) <= RECORDED_RADIUS
            if not inside.any():
                continue
            rows = np.flatnonzero(inside) + 1
            rows = rows[: int(np.argmax(np.diff(np.concatenate([rows, [rows[-1] + 2]])) > 1)) + 1]
            heading = np.unwrap(np.arctan2(velocity[rows, 1], velocity[rows, 0]))
            drafts.append(TrackDraft(-1, first_frame + k[rows], points[rows], heading, velocity[rows], accel[rows],
                                     0.0, 0.0, "bicycle" if cyclist else "pedestrian", 0,
                                     np.zeros(len(rows), dtype=np.int64)))
        return drafts

    def meta(self, recording_id: int, duration: float) -> RecordingMeta:
        origin = UTM_ORIGINS[self.options.location_id]
        lon, lat = Transformer.from_crs("EPSG:32632", "EPSG:4326", always_xy=True).transform(
            origin[0] + CENTRE[0], origin[1] + CENTRE[1])
        return RecordingMeta(
            dataset="ind", recording_id=recording_id, location_id=self.options.location_id, frame_rate=25.0,
            speed_limit=self.options.speed_limit, first_frame=0, utm_origin=origin,
            attributes={"weekday": "tuesday", "startTime": 10, "latLocation": round(lat, 6),
                        "lonLocation": round(lon, 6), "orthoPxToMeter": 0.0081})
