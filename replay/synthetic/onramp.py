"""The exiD-like scenario: one carriageway of a gently curved motorway (2 or 3 lanes) with an on-ramp that
joins a 200 m acceleration lane beside the right main lane.

Geometry runs along a reference line, the carriageway's left edge, parameterised by chainage c (m); lane k
(0 = leftmost) is centred at −(k + ½) w to its right. The ramp swings in from the right and becomes the
acceleration lane at c = MERGE_START; the acceleration lane is usable up to MERGE_END and tapers to nothing at
TAPER_END. Ramp drivers merge by MOBIL with an urgency that grows along the acceleration lane (a keener
threshold, a harder acceptable braking of the new follower, a shorter lateral move) and stop at MERGE_END if
no gap comes; polite drivers in the right main lane slow down to let an urgent merger in, and keen ones move
left around the merge area. Lanelet ids: main lane k, piece j (before / beside / after the acceleration lane)
is 1000 + 10 k + j; the ramp 2000, the acceleration lane 2001.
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
from .network import LEFT, RIGHT, Corridor, LaneChangeLink, Network, curve_speed_limit
from .scenario import SYNTHETIC_RECORDING_ID, Entry, TrafficScenario
from .traffic import Simulation
from .traffic_data import Controls, Obstacles, View

ROAD_END = 1000.0
RAMP_START, MERGE_START, MERGE_END, TAPER_END = 150.0, 450.0, 650.0, 690.0
#: The recorded stretch of chainage (m).
RECORDED = (300.0, 720.0)
#: How far right of the acceleration lane the ramp starts (m).
RAMP_SWING = 35.0
RAMP_SPEED = 22.0
LANE_WIDTH = 3.75
CURVE_RADIUS = 2500.0
HEADING = 0.35
START = np.array([-450.0, -160.0])
RAMP_ID, ACCELERATION_ID = 2000, 2001
#: Shortest lateral move of an urgent merge (s): its quintic profile peaks at 5.77 w / D² ≈ 3.5 m/s² sideways.
SHORTEST_MERGE = 2.5

#: Plausible UTM (zone 32N) origins of the exiD locations (Cologne / Aachen area), by location id.
UTM_ORIGINS = {0: (351_845.0, 5_643_230.0), 1: (343_410.0, 5_653_905.0), 2: (337_630.0, 5_641_880.0),
               3: (312_460.0, 5_636_720.0), 4: (296_570.0, 5_629_310.0), 5: (325_990.0, 5_647_460.0),
               6: (347_120.0, 5_659_340.0)}


def reference_point(chainage: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 2) of the reference line (the carriageway's left edge) and left normals (N, 2) at chainage."""
    angle = HEADING + np.asarray(chainage, dtype=np.float64) / CURVE_RADIUS
    x = START[0] + CURVE_RADIUS * (np.sin(angle) - math.sin(HEADING))
    y = START[1] - CURVE_RADIUS * (np.cos(angle) - math.cos(HEADING))
    return np.column_stack([x, y]), np.column_stack([-np.sin(angle), np.cos(angle)])


def offset_line(chainage: np.ndarray, offset: np.ndarray | float) -> np.ndarray:
    """Points (N, 2) at signed lateral ``offset`` (m, + left) from the reference line at ``chainage``."""
    point, normal = reference_point(chainage)
    return point + np.broadcast_to(offset, np.shape(chainage))[:, None] * normal


@dataclass(frozen=True)
class OnRampOptions:
    """Options of ``generate("exid", ...)``.

    Attributes:
        lanes: main lanes (2 or 3).
        demand: vehicles per hour per main lane; ramp_demand: vehicles per hour on the ramp.
        truck_share, van_share: shares among entering vehicles.
        speed_limit: m/s (the main road's).
        close_follower_share: share of drivers with a short desired time headway.
        speed_changes_per_minute: desired-speed changes per driver per minute.
        warmup: simulated time (s) before the first frame.
        recording_id: default SYNTHETIC_RECORDING_ID, an id no real recording has; location_id: as in exiD's
            recordingMeta (location 0–6).
    """

    lanes: int = 3
    demand: float = 900.0
    ramp_demand: float = 350.0
    truck_share: float = 0.12
    van_share: float = 0.08
    speed_limit: float = 33.33
    close_follower_share: float = 0.25
    speed_changes_per_minute: float = 0.5
    warmup: float = 60.0
    recording_id: int = SYNTHETIC_RECORDING_ID
    location_id: int = 2

    def __post_init__(self) -> None:
        if self.lanes not in (2, 3):
            raise ConfigError(f"exid option 'lanes' must be 2 or 3, got {self.lanes}")
        if self.location_id not in UTM_ORIGINS:
            raise ConfigError(f"exid option 'location_id' must be one of {sorted(UTM_ORIGINS)}, got {self.location_id}")
        for name in ("demand", "ramp_demand", "speed_limit", "warmup"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"exid option {name!r} must be positive, got {getattr(self, name)}")


class OnRampScenario(TrafficScenario):
    """Main-lane corridors 0..n−1 (0 leftmost) and the ramp corridor n (ramp + acceleration lane)."""

    def __init__(self, options: OnRampOptions, rng: np.random.Generator):
        super().__init__(rng)
        self.options = options
        n = options.lanes
        self.profile = DriverProfile(close_follower_share=options.close_follower_share,
                                     speed_change_rate=options.speed_changes_per_minute / 60.0)
        self.road_map = self._road_map(n)
        chain = np.arange(0.0, ROAD_END + 1e-9, 5.0)
        corridors = []
        for k in range(n):
            points = offset_line(chain, -(k + 0.5) * LANE_WIDTH)
            station = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
            pieces = ((1000 + 10 * k, 0.0), (1001 + 10 * k, float(np.interp(MERGE_START, chain, station))),
                      (1002 + 10 * k, float(np.interp(TAPER_END, chain, station))))
            corridors.append(Corridor(points, pieces, chainage=chain, lane_rank=n - 1 - k))
        ramp_chain = np.arange(RAMP_START, TAPER_END + 1e-9, 5.0)
        ramp_points = offset_line(ramp_chain, self._ramp_offset(ramp_chain, n))
        ramp_station = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ramp_points, axis=0).T))])
        ramp_limit = np.where(ramp_chain < MERGE_START,
                              np.minimum(curve_speed_limit(ramp_points, 2.0, 40.0), RAMP_SPEED), 1e3)
        corridors.append(Corridor(ramp_points, ((RAMP_ID, 0.0), (ACCELERATION_ID, float(
            np.interp(MERGE_START, ramp_chain, ramp_station)))), chainage=ramp_chain, speed_limit=ramp_limit,
            lane_rank=-1))
        links = []
        for k in range(n):
            if k > 0:
                links.append(LaneChangeLink(k, k - 1, LEFT, -np.inf, np.inf))
            if k < n - 1:
                links.append(LaneChangeLink(k, k + 1, RIGHT, -np.inf, np.inf))
        links.append(LaneChangeLink(n, n - 1, LEFT, MERGE_START + 10.0, MERGE_END))
        self.network = Network(corridors, links)
        self.ramp = n
        self.right_lane = n - 1
        net = self.network
        margin = 8.0
        index = np.arange(len(corridors))
        self.logged_from = net.station_at(index, np.full(len(corridors), RECORDED[0] - margin))
        self.logged_to = net.station_at(index, np.full(len(corridors), RECORDED[1] + margin))
        self.merge_end_station = float(net.station_at(np.array([n]), np.array([MERGE_END]))[0])
        self.warmup = options.warmup
        shares = {"truck": options.truck_share, "van": options.van_share}
        self.entries = [Entry(Inflow(rng, options.demand), (k,), (1.0,), (k,), shares if k == n - 1 or k == n - 2
                              else {"van": options.van_share}) for k in range(n)]
        self.entries.append(Entry(Inflow(rng, options.ramp_demand, min_headway=1.5), (n,), (1.0,), (n,),
                                  {"truck": options.truck_share * 0.6, "van": options.van_share}, tag=1))

    @staticmethod
    def _ramp_offset(chainage: np.ndarray, lanes: int) -> np.ndarray:
        """Lateral offset (m) of the ramp / acceleration-lane centre: swinging in, then beside the right lane,
        then drifting left over the taper as the lane narrows."""
        beside = -(lanes + 0.5) * LANE_WIDTH
        swing = np.clip((MERGE_START - chainage) / (MERGE_START - RAMP_START), 0.0, 1.0)
        taper = np.clip((chainage - MERGE_END) / (TAPER_END - MERGE_END), 0.0, 1.0)
        return beside - RAMP_SWING * swing**2 + 0.5 * LANE_WIDTH * taper

    def _road_map(self, n: int) -> RoadMap:
        limit = self.options.speed_limit
        pieces = ((0.0, MERGE_START), (MERGE_START, TAPER_END), (TAPER_END, ROAD_END))
        lanes = []
        for k in range(n):
            for j, (c0, c1) in enumerate(pieces):
                chain = np.linspace(c0, c1, max(2, int((c1 - c0) / 10.0) + 1))
                right_id = ACCELERATION_ID if (k == n - 1 and j == 1) else (1000 + 10 * (k + 1) + j if k < n - 1
                                                                            else None)
                lanes.append(Lane(
                    id=1000 + 10 * k + j,
                    left_boundary=offset_line(chain, -k * LANE_WIDTH),
                    right_boundary=offset_line(chain, -(k + 1) * LANE_WIDTH),
                    left_id=1000 + 10 * (k - 1) + j if k > 0 else None,
                    right_id=right_id,
                    change_left=k > 0,
                    change_right=right_id is not None,
                    successors=(1000 + 10 * k + j + 1,) if j < 2 else (),
                    predecessors=(1000 + 10 * k + j - 1,) if j > 0 else (),
                    speed_limit=limit, kind="highway"))
        ramp_chain = np.linspace(RAMP_START, MERGE_START, 31)
        centre = self._ramp_offset(ramp_chain, n)
        lanes.append(Lane(RAMP_ID, offset_line(ramp_chain, centre + 0.5 * LANE_WIDTH),
                          offset_line(ramp_chain, centre - 0.5 * LANE_WIDTH), successors=(ACCELERATION_ID,),
                          speed_limit=limit, kind="highway"))
        acc_chain = np.linspace(MERGE_START, TAPER_END, 25)
        left = np.full(len(acc_chain), -n * LANE_WIDTH)
        right = left - LANE_WIDTH * np.clip((TAPER_END - acc_chain) / (TAPER_END - MERGE_END), 0.0, 1.0)
        right[-1] = left[-1] - 0.05
        lanes.append(Lane(ACCELERATION_ID, offset_line(acc_chain, left), offset_line(acc_chain, right),
                          left_id=1000 + 10 * (n - 1) + 1, change_left=True, predecessors=(RAMP_ID,),
                          speed_limit=limit, kind="highway"))
        return RoadMap(lanes)

    def desired_speed(self, vehicle_class: str, corridor: int) -> float:
        rng = self.rng
        if vehicle_class == "truck":
            return float(rng.uniform(22.0, 25.0))
        limit = self.options.speed_limit
        rank = int(self.network.lane_rank[corridor]) if corridor != self.ramp else 0
        mean = limit * (0.85 + 0.07 * rank) * (0.95 if vehicle_class == "van" else 1.0)
        return float(np.clip(rng.normal(mean, 2.5), 18.0, limit * 1.25))

    def controls(self, simulation: Simulation, view: View) -> Controls:
        """Forced merges from the acceleration lane, its end as a standing obstacle, polite yielding and
        courtesy lane changes of the right main lane."""
        controls = Controls.default(len(view))
        net = self.network
        chain = net.chainage(view.corridor, view.station)
        on_ramp = (view.corridor == self.ramp) & (view.target < 0)
        merging = np.flatnonzero(on_ramp & (chain >= MERGE_START))
        urgency = np.clip((chain - MERGE_START) / (MERGE_END - MERGE_START), 0.0, 1.0)
        remaining = np.maximum(MERGE_END - chain, 0.0)
        controls.urgent[merging] = True
        controls.merge_wanted[merging] = True
        controls.change_bias[merging, LEFT] = 0.3 - 3.0 * urgency[merging]
        steps = remaining[merging] / np.maximum(view.speed[merging], 1.0) * 1.6 / simulation.dt
        controls.change_steps[merging] = np.maximum(steps, SHORTEST_MERGE / simulation.dt).astype(np.int64)
        controls.safe_decel[merging] = 3.0 + 3.0 * urgency[merging]
        obstacles = [Obstacles(merging, self.merge_end_station - view.station[merging] - 0.5 * view.length[merging],
                               np.zeros(len(merging)), np.full(len(merging), -1), np.full(len(merging), 5.0))]
        right = (view.corridor == self.right_lane) & (view.target < 0)
        near_merge = right & (chain > MERGE_START - 150.0) & (chain < MERGE_END)
        controls.change_bias[near_merge, LEFT] -= 0.3
        controls.allow[view.corridor == self.right_lane, RIGHT] = False
        mergers = merging[urgency[merging] >= 0.1]
        polite = np.flatnonzero(right & (chain < MERGE_END) & (simulation.politeness[view.slots] >= 0.2))
        if len(mergers) and len(polite):
            rear_of_merger = chain[mergers][None, :] - 0.5 * view.length[mergers][None, :]
            front_of_yielder = chain[polite][:, None] + 0.5 * view.length[polite][:, None]
            gap = rear_of_merger - front_of_yielder
            gap = np.where((gap > 0.0) & (gap < 60.0), gap, np.inf)
            nearest = np.argmin(gap, axis=1)
            has = np.isfinite(gap[np.arange(len(polite)), nearest])
            who, whom = polite[has], mergers[nearest[has]]
            obstacles.append(Obstacles(who, gap[has, nearest[has]], view.speed[whom], whom))
        controls.obstacles = Obstacles.join(obstacles)
        return controls

    def recorded(self, position: np.ndarray, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        chain = self.network.chainage(corridor, station)
        return (chain >= RECORDED[0]) & (chain <= RECORDED[1])

    def meta(self, recording_id: int, duration: float) -> RecordingMeta:
        origin = UTM_ORIGINS[self.options.location_id]
        lon, lat = Transformer.from_crs("EPSG:32632", "EPSG:4326", always_xy=True).transform(*origin)
        return RecordingMeta(
            dataset="exid", recording_id=recording_id, location_id=self.options.location_id, frame_rate=25.0,
            speed_limit=self.options.speed_limit, first_frame=0, utm_origin=origin,
            attributes={"weekday": "tuesday", "startTime": 9, "latLocation": round(lat, 6),
                        "lonLocation": round(lon, 6), "orthoPxToMeter": 0.0126, "exportVersion": "2.1"})
