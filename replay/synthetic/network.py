"""The lane graph the traffic simulation drives on: corridors with a station coordinate, lane-change links,
shared stretches and speed profiles.

A *corridor* is a path a vehicle can follow from its entry to its exit: one highD lane, the on-ramp plus its
acceleration lane, or one route (approach, connector, exit) through a junction. A vehicle's longitudinal state
is its station u (m of arc length from the corridor start). Parallel corridors share a *chainage* (m along the
road's cross-sections), through which a lane change maps a station to the neighbour's station. Corridors that
run over the same lanelet (the approach of several junction routes, their common exit) declare *shared
regions*, so that vehicles on one are seen by followers on the other. Map lanelets are stretches of corridors.

Every query is vectorised over vehicles: ``corridor`` (N,) int indices and ``station`` (N,) m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError

#: Speed (m/s) standing for "no limit" in speed profiles (finite so that profiles interpolate).
NO_LIMIT = 1.0e3

#: Side indices of lane-change links.
LEFT, RIGHT = 0, 1


def polyline_stations(points: np.ndarray) -> np.ndarray:
    """(K,) cumulative arc length (m) of polyline ``points`` (K, 2)."""
    steps = np.hypot(*np.diff(points, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(steps)])


def polyline_tangents(points: np.ndarray) -> np.ndarray:
    """(K, 2) unit tangents at the vertices of ``points`` (K, 2): the mean direction of the adjacent segments."""
    segments = np.diff(points, axis=0)
    segments /= np.maximum(np.hypot(*segments.T), 1e-12)[:, None]
    tangents = np.concatenate([segments[:1], segments[:-1] + segments[1:], segments[-1:]])
    return tangents / np.maximum(np.hypot(*tangents.T), 1e-12)[:, None]


def curve_speed_limit(points: np.ndarray, lateral_accel: float, ceiling: float) -> np.ndarray:
    """(K,) speed (m/s) at which a vehicle on polyline ``points`` (K, 2) feels ``lateral_accel`` (m/s²): √(a/κ),
    capped at ``ceiling``; curvature κ (1/m) from the heading change over the neighbouring segments."""
    stations = polyline_stations(points)
    tangents = polyline_tangents(points)
    heading = np.unwrap(np.arctan2(tangents[:, 1], tangents[:, 0]))
    curvature = np.abs(np.gradient(heading, stations)) if len(points) > 2 else np.zeros(len(points))
    with np.errstate(divide="ignore"):
        speed = np.sqrt(lateral_accel / curvature)
    return np.minimum(speed, ceiling)


@dataclass(frozen=True, eq=False)
class Corridor:
    """A path through the network.

    Attributes:
        points: (K, 2) centre line (m) in driving direction.
        lanelets: ((lanelet id, start station m), ...) in ascending station; the first starts at 0.
        chainage: (K,) cross-section coordinate (m) of the points, shared with parallel corridors; by default
            the arc length.
        speed_limit: (K,) road speed (m/s) at the points (turns, yield signs); NO_LIMIT where there is none.
        lane_rank: 0 for the rightmost lane of its carriageway, 1 the next, ... (lane restrictions).
        driving_direction: highD ``drivingDirection`` (1 or 2), 0 elsewhere.
        station: (K,) arc length (m) of the points (derived).
    """

    points: np.ndarray
    lanelets: tuple[tuple[int, float], ...]
    chainage: np.ndarray | None = None
    speed_limit: np.ndarray | None = None
    lane_rank: int = 0
    driving_direction: int = 0
    station: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        points = np.asarray(self.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
            raise ConfigError(f"corridor centre line must be a (K >= 2, 2) polyline, got {points.shape}")
        station = polyline_stations(points)
        chainage = station if self.chainage is None else np.asarray(self.chainage, dtype=np.float64)
        limit = np.full(len(points), NO_LIMIT) if self.speed_limit is None else np.asarray(self.speed_limit)
        if np.any(np.diff(chainage) <= 0):
            raise ConfigError("corridor chainage must increase along the centre line")
        if not self.lanelets or self.lanelets[0][1] != 0.0:
            raise ConfigError("corridor lanelets must start at station 0")
        set_ = object.__setattr__
        set_(self, "points", points)
        set_(self, "station", station)
        set_(self, "chainage", chainage)
        set_(self, "speed_limit", np.minimum(limit.astype(np.float64), NO_LIMIT))
        set_(self, "lanelets", tuple((int(i), float(s)) for i, s in self.lanelets))

    @property
    def length(self) -> float:
        """Arc length (m)."""
        return float(self.station[-1])


@dataclass(frozen=True)
class LaneChangeLink:
    """Vehicles on ``source`` may change to ``target`` on side ``side`` (LEFT/RIGHT) while their chainage is in
    [chainage_from, chainage_to] (m)."""

    source: int
    target: int
    side: int
    chainage_from: float
    chainage_to: float


@dataclass(frozen=True)
class SharedRegion:
    """A vehicle on ``corridor`` with station in [station_from, station_to) is also on ``other``, at its station
    plus ``shift`` (m): the two corridors run over the same lanelet there."""

    corridor: int
    other: int
    station_from: float
    station_to: float
    shift: float


class Network:
    """Corridors, lane-change links and shared regions, with vectorised geometry and topology queries.

    ``anticipation_decel`` (m/s²) turns each corridor's speed limits into a profile that a driver can follow
    by braking no harder than that before a slower stretch: v_profile(u)² = min_{u' ≥ u} v(u')² + 2 b (u' − u).
    """

    def __init__(self, corridors: Sequence[Corridor], links: Sequence[LaneChangeLink] = (),
                 shared: Sequence[SharedRegion] = (), anticipation_decel: float = 1.5):
        if not corridors:
            raise ConfigError("a network needs at least one corridor")
        self.corridors = tuple(corridors)
        count = len(self.corridors)
        self.length = np.array([c.length for c in self.corridors])
        self.lane_rank = np.array([c.lane_rank for c in self.corridors], dtype=np.int64)
        self.driving_direction = np.array([c.driving_direction for c in self.corridors], dtype=np.int64)
        gap = 10.0
        self._base = np.concatenate([[0.0], np.cumsum(self.length + gap)[:-1]])
        self._param = np.concatenate([b + c.station for b, c in zip(self._base, self.corridors)])
        points = np.concatenate([c.points for c in self.corridors])
        tangents = np.concatenate([polyline_tangents(c.points) for c in self.corridors])
        self._x, self._y = points[:, 0], points[:, 1]
        self._tx, self._ty = tangents[:, 0], tangents[:, 1]
        chainages = []
        for corridor in self.corridors:
            assert corridor.chainage is not None  # Corridor.__post_init__ sets it
            chainages.append(corridor.chainage)
        self._chainage = np.concatenate(chainages)
        spans = [chain[-1] - chain[0] + gap for chain in chainages]
        self._chain_base = np.concatenate([[0.0], np.cumsum(spans)[:-1]]) - np.array(
            [chain[0] for chain in chainages])
        self._chain_param = np.concatenate([b + chain for b, chain in zip(self._chain_base, chainages)])
        self._station = np.concatenate([c.station for c in self.corridors])
        self._chain_range = np.array([(chain[0], chain[-1]) for chain in chainages])
        self._lanelet_start = np.concatenate(
            [[b + s for _, s in c.lanelets] for b, c in zip(self._base, self.corridors)])
        self._lanelet_id = np.array([i for c in self.corridors for i, _ in c.lanelets], dtype=np.int64)
        self._build_profiles(anticipation_decel)
        self._build_links(links, count)
        self._build_shared(shared, count)

    # -- construction ---------------------------------------------------------------------------------------
    def _build_profiles(self, decel: float) -> None:
        params, values = [], []
        for base, corridor in zip(self._base, self.corridors):
            assert corridor.speed_limit is not None  # Corridor.__post_init__ sets it
            grid = np.arange(0.0, corridor.length + 1.0, 1.0)
            grid[-1] = min(grid[-1], corridor.length)
            limit = np.interp(grid, corridor.station, corridor.speed_limit)
            reachable = np.minimum.accumulate((limit**2 + 2.0 * decel * grid)[::-1])[::-1] - 2.0 * decel * grid
            params.append(base + grid)
            values.append(np.minimum(np.sqrt(np.maximum(reachable, 0.0)), NO_LIMIT))
        self._profile_param = np.concatenate(params)
        self._profile_value = np.concatenate(values)

    def _build_links(self, links: Sequence[LaneChangeLink], count: int) -> None:
        self.link_target = np.full((count, 2), -1, dtype=np.int64)
        self.link_from = np.zeros((count, 2))
        self.link_to = np.zeros((count, 2))
        for link in links:
            if self.link_target[link.source, link.side] >= 0:
                raise ConfigError(f"corridor {link.source} has two lane-change links on side {link.side}")
            self.link_target[link.source, link.side] = link.target
            self.link_from[link.source, link.side] = link.chainage_from
            self.link_to[link.source, link.side] = link.chainage_to

    def _build_shared(self, shared: Sequence[SharedRegion], count: int) -> None:
        per = [[r for r in shared if r.corridor == c] for c in range(count)]
        width = max([len(p) for p in per] + [1])
        self.shared_other = np.full((count, width), -1, dtype=np.int64)
        self.shared_from = np.zeros((count, width))
        self.shared_to = np.zeros((count, width))
        self.shared_shift = np.zeros((count, width))
        for c, regions in enumerate(per):
            for m, region in enumerate(regions):
                self.shared_other[c, m] = region.other
                self.shared_from[c, m] = region.station_from
                self.shared_to[c, m] = region.station_to
                self.shared_shift[c, m] = region.shift

    # -- queries --------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.corridors)

    def _global(self, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        return self._base[corridor] + np.clip(station, 0.0, self.length[corridor])

    def position(self, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        """(N, 2) centre-line points (m) at ``station`` on ``corridor``."""
        g = self._global(corridor, station)
        return np.column_stack([np.interp(g, self._param, self._x), np.interp(g, self._param, self._y)])

    def tangent(self, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        """(N, 2) unit driving directions at ``station`` on ``corridor``."""
        g = self._global(corridor, station)
        t = np.column_stack([np.interp(g, self._param, self._tx), np.interp(g, self._param, self._ty)])
        return t / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-12)[:, None]

    def speed_profile(self, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        """(N,) anticipated road speed (m/s) at ``station`` on ``corridor`` (NO_LIMIT where free)."""
        return np.interp(self._global(corridor, station), self._profile_param, self._profile_value)

    def lanelet(self, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        """(N,) id of the lanelet of ``corridor`` at ``station``."""
        g = self._global(corridor, station)
        return self._lanelet_id[np.searchsorted(self._lanelet_start, g, side="right") - 1]

    def chainage(self, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        """(N,) chainage (m) at ``station`` on ``corridor``."""
        return np.interp(self._global(corridor, station), self._param, self._chainage)

    def station_at(self, corridor: np.ndarray, chainage: np.ndarray) -> np.ndarray:
        """(N,) station (m) on ``corridor`` at ``chainage`` (clipped to the corridor's chainage range)."""
        lo, hi = self._chain_range[corridor, 0], self._chain_range[corridor, 1]
        g = self._chain_base[corridor] + np.clip(chainage, lo, hi)
        return np.interp(g, self._chain_param, self._station)

    def neighbour_station(self, corridor: np.ndarray, station: np.ndarray, target: np.ndarray) -> np.ndarray:
        """(N,) station on ``target`` level with ``station`` on ``corridor`` (through the chainage)."""
        return self.station_at(target, self.chainage(corridor, station))

    def change_target(self, corridor: np.ndarray, station: np.ndarray, side: int) -> np.ndarray:
        """(N,) corridor a vehicle may change to on ``side`` here, or −1."""
        target = self.link_target[corridor, side]
        chain = self.chainage(corridor, station)
        inside = (chain >= self.link_from[corridor, side]) & (chain <= self.link_to[corridor, side])
        return np.where((target >= 0) & inside, target, -1)
