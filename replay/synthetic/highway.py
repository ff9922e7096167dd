"""The highD-like scenario: a straight motorway with two carriageways (3+3 or 2+2 lanes), recorded over the
section x ∈ [0, 420] m, simulated over a longer road so that traffic enters the section settled.

Geometry follows highD (docs/datasets.md, "Coordinate frame" and "Lanes" of highD): lane markings are image-y values (m,
y down); the upper carriageway (drivingDirection 1) drives towards −x, the lower one (2) towards +x; lane ids are
highD's bands. Besides the drivers' own desired-speed changes, each carriageway sees *slowdowns*: for a few seconds the
vehicles on a stretch just past the recorded section lower their desired speed, and the wave this starts
runs upstream through the section (as the shock waves of dense highD recordings do).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..highd_map import highd_road_map, lane_band_ids
from ..recording import RecordingMeta
from .drivers import DriverProfile
from .inflow import Inflow
from .network import LEFT, RIGHT, Corridor, LaneChangeLink, Network
from .scenario import SYNTHETIC_RECORDING_ID, Entry, TrafficScenario
from .traffic import Simulation
from .traffic_data import Controls, View

#: The recorded section (m of x), as in highD.
SECTION = (0.0, 420.0)

#: Road simulated past the section (m); slowdowns happen on it, from SLOWDOWN_START (m past the section) on.
DOWNSTREAM = 300.0
SLOWDOWN_START = 30.0

#: Deceleration (m/s²) with which drivers anticipate a slowdown they see ahead.
SLOWDOWN_ANTICIPATION = 0.7


def default_markings(lanes: int, lane_width: float = 3.9, median: float = 4.95,
                     top: float = 8.51) -> tuple[list[float], list[float]]:
    """(upper, lower) image-y lane markings (m) of a carriageway pair with ``lanes`` lanes each."""
    upper = [round(top + k * lane_width, 2) for k in range(lanes + 1)]
    start = upper[-1] + median
    lower = [round(start + k * lane_width, 2) for k in range(lanes + 1)]
    return upper, lower


@dataclass(frozen=True)
class HighwayOptions:
    """Options of ``generate("highd", ...)``.

    Attributes:
        lanes: lanes per carriageway (2 or 3).
        demand: vehicles per hour per lane entering the simulated road.
        truck_share: share of trucks among entering vehicles (mostly in the right lane).
        speed_limit: m/s, NaN for none (highD's −1); cars' desired speeds are drawn around it when set.
        car_speed: mean desired speed (m/s) of cars in the right lane; each lane further left adds 3.5 m/s.
        car_speed_spread: standard deviation (m/s) of cars' desired speeds.
        close_follower_share: share of car drivers following closely (bumper time gaps ≈ 0.4–0.6 s).
        speed_changes_per_minute: desired-speed changes per driver per minute.
        slowdowns_per_hour: slowdowns per carriageway per hour (0 for none).
        slowdown_speed: range of the slowed speed, as a fraction of the carriageway's median speed.
        slowdown_duration: range of a slowdown's duration (s).
        approach: length (m) of road simulated before the recorded section.
        warmup: simulated time (s) before the first frame.
        recording_id: default SYNTHETIC_RECORDING_ID, an id no real recording has; location_id: as in highD's
            recordingMeta.
    """

    lanes: int = 3
    demand: float = 1500.0
    truck_share: float = 0.12
    speed_limit: float = math.nan
    car_speed: float = 26.0
    car_speed_spread: float = 3.5
    close_follower_share: float = 0.4
    speed_changes_per_minute: float = 1.0
    slowdowns_per_hour: float = 75.0
    slowdown_speed: tuple[float, float] = (0.45, 0.7)
    slowdown_duration: tuple[float, float] = (10.0, 30.0)
    approach: float = 600.0
    warmup: float = 90.0
    recording_id: int = SYNTHETIC_RECORDING_ID
    location_id: int = 1

    def __post_init__(self) -> None:
        if self.lanes not in (2, 3):
            raise ConfigError(f"highd option 'lanes' must be 2 or 3, got {self.lanes}")
        for name in ("demand", "car_speed", "approach", "warmup"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"highd option {name!r} must be positive, got {getattr(self, name)}")
        for name in ("truck_share", "close_follower_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"highd option {name!r} must be in [0, 1], got {getattr(self, name)}")
        if self.speed_changes_per_minute < 0 or self.slowdowns_per_hour < 0 or self.car_speed_spread < 0:
            raise ConfigError("highd options 'speed_changes_per_minute', 'slowdowns_per_hour' and "
                              "'car_speed_spread' must not be negative")
        if not (math.isnan(self.speed_limit) or self.speed_limit > 0):
            raise ConfigError(f"highd option 'speed_limit' must be positive or NaN, got {self.speed_limit}")
        if not 1 <= self.location_id <= 6:
            raise ConfigError(f"highd option 'location_id' must be 1..6, got {self.location_id}")


class HighwayScenario(TrafficScenario):
    """The highD-like motorway. Corridor k is one lane; its station runs in driving direction."""

    def __init__(self, options: HighwayOptions, rng: np.random.Generator):
        super().__init__(rng)
        self.options = options
        self.upper, self.lower = default_markings(options.lanes)
        x0, x1 = SECTION
        self.road_map = highd_road_map(self.upper, self.lower, speed_limit=options.speed_limit)
        # IDM T of 0.3–0.5 s for close followers: with s0 their bumper time gaps (s0 + vT)/v are ≈ 0.4–0.6 s.
        # A high MOBIL threshold keeps lane changes to ~13 % of the tracks, as in dense highD recordings.
        self.profile = DriverProfile(close_follower_share=options.close_follower_share,
                                     close_time_headway=(0.3, 0.5), min_gap=(1.0, 2.0),
                                     change_threshold=(0.4, 1.5),
                                     speed_change_rate=options.speed_changes_per_minute / 60.0)
        start_lower, end_lower = x0 - options.approach, x1 + DOWNSTREAM
        start_upper, end_upper = x1 + options.approach, x0 - DOWNSTREAM
        corridors, lanes, links = [], [], []
        for lane in self.road_map.lanes.values():
            assert lane.centre is not None  # Lane.__post_init__ derives it
            y = float(lane.centre[0, 1])
            upper_side = lane.centre[-1, 0] < lane.centre[0, 0]
            if upper_side:
                points = np.array([[start_upper, y], [end_upper, y]])
                rank, direction = lane.id - 2, 1
            else:
                points = np.array([[start_lower, y], [end_lower, y]])
                rank, direction = len(self.upper) + len(self.lower) - lane.id, 2
            corridors.append(Corridor(points, ((lane.id, 0.0),), lane_rank=rank, driving_direction=direction))
            lanes.append(lane)
        index = {lane.id: k for k, lane in enumerate(lanes)}
        for k, lane in enumerate(lanes):
            for side, other, allowed in ((LEFT, lane.left_id, lane.change_left), (RIGHT, lane.right_id,
                                                                                   lane.change_right)):
                if other is not None and allowed:
                    links.append(LaneChangeLink(k, index[other], side, -np.inf, np.inf))
        self.network = Network(corridors, links)
        self.lane_of_corridor = np.array([lane.id for lane in lanes])
        directions = self.network.driving_direction
        start = np.where(directions == 2, start_lower, start_upper)
        # stations of x: lower u = x − start, upper u = start − x
        margin = 8.0
        self.logged_from = np.where(directions == 2, x0 - margin - start, start - x1 - margin)
        self.logged_to = np.where(directions == 2, x1 + margin - start, start - x0 + margin)
        self.warmup = options.warmup
        self.entries = []
        for k in range(len(corridors)):
            rank = int(self.network.lane_rank[k])
            share = options.truck_share * (2.2 if rank == 0 else 0.8 if rank == 1 else 0.0)
            self.entries.append(Entry(Inflow(rng, options.demand), (k,), (1.0,), (k,), {"truck": share}))
        # slowdowns: per carriageway a stretch past the section; active ones as (direction, until step, cap)
        self._slow_from = np.where(directions == 2, x1 + SLOWDOWN_START - start, start - x0 + SLOWDOWN_START)
        self._slowdowns: list[tuple[int, int, float]] = []
        self._next_slowdown = {d: self._slowdown_interval() for d in (1, 2)}

    def _slowdown_interval(self) -> float:
        """Time (s) to the next slowdown of a carriageway: the mean interval, jittered uniformly by ±50 %."""
        rate = self.options.slowdowns_per_hour
        return 3600.0 / rate * self.rng.uniform(0.5, 1.5) if rate > 0 else np.inf

    def desired_speed(self, vehicle_class: str, corridor: int) -> float:
        rng = self.rng
        if vehicle_class == "truck":
            return float(rng.uniform(22.0, 25.0))
        rank = int(self.network.lane_rank[corridor])
        options = self.options
        mean = options.car_speed + 3.5 * rank
        if math.isfinite(options.speed_limit):
            mean = min(mean, options.speed_limit * 0.95)
        return float(np.clip(rng.normal(mean, options.car_speed_spread), 18.0, 44.0))

    def controls(self, simulation: Simulation, view: View) -> Controls:
        """Speed caps of the active slowdowns; trucks stay in the two right lanes (via max_lane_rank)."""
        controls = Controls.default(len(view))
        time, t = simulation.time, simulation.step_index
        for direction in (1, 2):
            if time >= self._next_slowdown[direction]:
                self._next_slowdown[direction] = time + self._slowdown_interval()
                fraction = self.rng.uniform(0.3, 0.55)
                duration = self.rng.uniform(6.0, 14.0)
                on = (self.network.driving_direction[view.corridor] == direction)
                reference = float(np.median(view.speed[on])) if on.any() else 25.0
                self._slowdowns.append((direction, t + int(duration / simulation.dt), max(7.0, fraction * reference)))
        self._slowdowns = [s for s in self._slowdowns if s[1] > t]
        for direction, _, cap in self._slowdowns:
            ahead = np.maximum(self._slow_from[view.corridor] - view.station - 0.5 * view.length, 0.0)
            seen = np.sqrt(cap**2 + 2.0 * SLOWDOWN_ANTICIPATION * ahead)
            on = self.network.driving_direction[view.corridor] == direction
            controls.speed_cap = np.where(on, np.minimum(controls.speed_cap, seen), controls.speed_cap)
        return controls

    def recorded(self, position: np.ndarray, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        return (position[:, 0] >= SECTION[0]) & (position[:, 0] <= SECTION[1])

    def lane_ids(self, position: np.ndarray, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        """highD laneId: the marking band containing the centre's image y (= −map y)."""
        return lane_band_ids(self.road_map, -position[:, 1])

    def meta(self, recording_id: int, duration: float) -> RecordingMeta:
        options = self.options
        return RecordingMeta(
            dataset="highd", recording_id=recording_id, location_id=options.location_id, frame_rate=25.0,
            speed_limit=options.speed_limit, first_frame=1, utm_origin=None,
            attributes={
                "month": "09.2017", "weekDay": "Tue", "startTime": "08:38",
                "upperLaneMarkings": ";".join(f"{m:.2f}" for m in self.upper),
                "lowerLaneMarkings": ";".join(f"{m:.2f}" for m in self.lower),
            })
