"""Routes of the environment's agents from their logs: the lanes each log drives through to its logged exit, and
the progress along them. Lengths are metres in the recording's frame, lane ids those of the road map (highD
``laneId`` bands, lanelet ids for the inD family).

``route`` (``infos[agent]``): the ids of the lanes the agent's log drives through, in order, from the lane of its
first recorded position to the lane of its last recorded frame (the logged exit lane), consecutive repeats
removed. A frame's lane is the track's own lane id where the file has one that is a lane of the map (highD
``laneId``, exiD ``laneletId``), else any lane whose outline contains the box centre; frames on no lane are
skipped. Among overlapping candidates (junction lanelets, a centre on a marking) the route is the sequence with the
cheapest changes (a Viterbi path over the frames: staying costs 0, stepping to a successor or to the left / right
neighbour 1, any other step ``JUMP_COST``), so a vehicle crossing a junction keeps the connector that covers its
whole crossing. Where two consecutive lanes are neither successor nor neighbour, the shortest successor path
between them with at most ``FILL_DEPTH`` lanes in between is inserted; without one the step stays a jump. A log on
no lane at all has the lane nearest its last position. highD routes are straight: lane changes are neighbour steps.

Route geometry: the lanes' centre lines joined in route order, the first lane from the projection of the first
logged position, the last lane to the projection of the last logged position (projections clamped to the lane's
ends). A lane followed by its successor runs to its end; at a neighbour step (a lane change) or a jump the lane
stops at the projection of the logged position where the next lane begins, and the next lane starts at that
position's projection on it.

``route_length_m``: the length of the route geometry along the lanes, the used centre-line pieces summed (m); the
lateral step of a lane change or a jump adds nothing.

``route_progress_m``: the arc length (as ``route_length_m``, m) of the agent's centre projected on the nearest
point of the route geometry, whose first and last segments extend beyond its ends: < 0 before the route's start,
> ``route_length_m`` past its end; it increases as the agent drives along the route, and a replayed agent
reaches ≈ ``route_length_m`` at its last recorded frame. An agent whose body is not in the World at the step's
frame (a replayed agent whose log ended inside the interval) is measured at its last logged position.

``on_route``: its centre lies on a lane of the route (bool).

Everything is computed once per agent when the environment is set up; a step projects the live agents' centres
on their padded route polylines in one numpy pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simcars.replay import BOUNDARY_TOLERANCE, RoadMap, Track

__all__ = ["FILL_DEPTH", "JUMP_COST", "AgentRoutes", "Route", "lane_sequence", "log_route", "transition_costs"]

#: Viterbi cost of a step between lanes that are neither successor nor left / right neighbour (a step to one costs 1).
JUMP_COST = 3.0
#: Most lanes inserted between two consecutive route lanes that the log jumps between.
FILL_DEPTH = 3


@dataclass(frozen=True, eq=False)
class Route:
    """One agent's route (module docstring).

    Attributes:
        lanes: lane ids in driving order.
        points: (P >= 2, 2) the route geometry's polyline (m).
        weights: (P - 1,) the length (m) each segment adds to the route: its own length along a lane, 0 for the
            lateral step of a lane change or a jump.
    """

    lanes: tuple[int, ...]
    points: np.ndarray
    weights: np.ndarray

    @property
    def length(self) -> float:
        """``route_length_m`` (m)."""
        return float(self.weights.sum())


def transition_costs(road_map: RoadMap) -> np.ndarray:
    """(L, L) Viterbi cost of stepping from lane ``lane_ids[i]`` to ``lane_ids[j]`` (module docstring)."""
    ids = road_map.lane_ids
    index = {lane_id: k for k, lane_id in enumerate(ids)}
    costs = np.full((len(ids), len(ids)), JUMP_COST)
    np.fill_diagonal(costs, 0.0)
    for k, lane in enumerate(road_map.lanes.values()):
        for other in (*lane.successors, lane.left_id, lane.right_id):
            if other is not None:
                costs[k, index[other]] = min(costs[k, index[other]], 1.0)
    return costs


def _candidates(road_map: RoadMap, track: Track) -> np.ndarray:
    """(T, L) whether frame t may be on lane ``lane_ids[l]``: its logged lane where that is a lane of the map, else
    the lanes containing its centre (tested only for the frames inside the lane's bounding box)."""
    ids = np.array(road_map.lane_ids, dtype=np.int64)
    logged = np.asarray(track.lane_ids)
    order = np.argsort(ids)
    where = np.clip(np.searchsorted(ids[order], logged), 0, max(len(ids) - 1, 0))
    known = (logged != 0) & (ids[order][where] == logged) if len(ids) else np.zeros(len(logged), dtype=bool)
    allowed = np.zeros((len(logged), len(ids)), dtype=bool)
    allowed[np.flatnonzero(known), order[where[known]]] = True
    unknown = np.flatnonzero(~known)
    points = track.position[unknown]
    for k, lane in enumerate(road_map.lanes.values()):
        low, high = lane.outline.min(axis=0) - BOUNDARY_TOLERANCE, lane.outline.max(axis=0) + BOUNDARY_TOLERANCE
        near = ((points >= low) & (points <= high)).all(axis=1)
        if near.any():
            allowed[unknown[near], k] = lane.contains(points[near])
    return allowed


def lane_sequence(road_map: RoadMap, track: Track, costs: np.ndarray | None = None) -> list[tuple[int, int]]:
    """The logged lanes of ``track`` before filling (module docstring): (lane id, first frame row) per lane visit,
    in order; empty when no frame is on a lane. ``costs``: ``transition_costs(road_map)``, computed if None."""
    allowed = _candidates(road_map, track)
    rows = np.flatnonzero(allowed.any(axis=1))
    if len(rows) == 0:
        return []
    costs = transition_costs(road_map) if costs is None else costs
    candidates = allowed[rows]
    change = np.concatenate([[True], (candidates[1:] != candidates[:-1]).any(axis=1)])
    starts, runs = rows[change], candidates[change]
    barrier = np.where(runs, 0.0, np.inf)
    total = barrier[0]
    back = np.zeros(runs.shape, dtype=np.int64)
    columns = np.arange(runs.shape[1])
    for r in range(1, len(runs)):
        steps = total[:, None] + costs
        back[r] = np.argmin(steps, axis=0)
        total = steps[back[r], columns] + barrier[r]
    path = [int(np.argmin(total))]
    for r in range(len(runs) - 1, 0, -1):
        path.append(int(back[r, path[-1]]))
    path.reverse()
    ids = road_map.lane_ids
    return [(ids[lane], int(starts[r])) for r, lane in enumerate(path) if r == 0 or lane != path[r - 1]]


def _successor_path(road_map: RoadMap, start: int, goal: int) -> list[int] | None:
    """The lanes strictly between ``start`` and ``goal`` on the shortest successor path, at most FILL_DEPTH of
    them; None without one."""
    frontier: list[list[int]] = [[start]]
    for _ in range(FILL_DEPTH + 1):
        following = []
        for path in frontier:
            for lane in road_map.lane(path[-1]).successors:
                if lane == goal:
                    return path[1:]
                if lane not in path:
                    following.append([*path, lane])
        frontier = following
    return None


def _steps(road_map: RoadMap, visits: list[tuple[int, int]], costs: np.ndarray) -> list[tuple[int, int, bool]]:
    """(lane id, first row, joined) per route lane, the gaps filled: ``joined`` when the lane is a successor of the
    one before (inserted lanes carry the row of the lane after them)."""
    index = {lane_id: k for k, lane_id in enumerate(road_map.lane_ids)}
    out = [(visits[0][0], visits[0][1], False)]
    for (before, _), (lane, row) in zip(visits, visits[1:]):
        joined = lane in road_map.lane(before).successors
        if not joined and costs[index[before], index[lane]] >= JUMP_COST:
            filled = _successor_path(road_map, before, lane)
            if filled is not None:
                out.extend((between, row, True) for between in filled)
                joined = True
        out.append((lane, row, joined))
    return out


def _clamped_s(road_map: RoadMap, lane_id: int, point: np.ndarray, low: float = 0.0) -> float:
    """Arc length (m) of ``point`` projected on lane ``lane_id``'s centre line, clamped to [low, its length]."""
    lane = road_map.lane(lane_id)
    return float(np.clip(lane.project(point).s, low, lane.length))


def _piece(road_map: RoadMap, lane_id: int, s0: float, s1: float) -> np.ndarray:
    """The centre line of lane ``lane_id`` between arc lengths ``s0`` and ``s1`` (m): (n >= 2, 2)."""
    lane = road_map.lane(lane_id)
    assert lane.centre is not None  # a Lane derives it
    arc, centre = lane.centre_arc, lane.centre
    ends = np.column_stack([np.interp([s0, s1], arc, centre[:, 0]), np.interp([s0, s1], arc, centre[:, 1])])
    return np.concatenate([ends[:1], centre[(arc > s0) & (arc < s1)], ends[1:]])


def _geometry(road_map: RoadMap, track: Track, steps: list[tuple[int, int, bool]]) -> tuple[np.ndarray, np.ndarray]:
    """(points, weights) of the route geometry of ``steps`` (``Route``; zero-length segments dropped)."""
    points: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    position = track.position
    for k, (lane, row, joined) in enumerate(steps):
        s0 = 0.0 if joined else _clamped_s(road_map, lane, position[0 if k == 0 else row])
        if k + 1 == len(steps):
            s1 = _clamped_s(road_map, lane, position[-1], s0)
        elif steps[k + 1][2]:
            s1 = road_map.lane(lane).length
        else:
            s1 = _clamped_s(road_map, lane, position[steps[k + 1][1]], s0)
        piece = _piece(road_map, lane, s0, s1)
        if points:
            gap = float(np.hypot(*(piece[0] - points[-1][-1])))
            weights.append(np.array([gap if joined else 0.0]))
        weights.append(np.hypot(*np.diff(piece, axis=0).T))
        points.append(piece)
    polyline, weight = np.concatenate(points), np.concatenate(weights)
    real = np.hypot(*np.diff(polyline, axis=0).T) > 0.0
    polyline, weight = polyline[np.concatenate([[True], real])], weight[real]
    if len(polyline) < 2:
        polyline, weight = np.repeat(polyline[:1], 2, axis=0), np.zeros(1)
    return polyline, weight


def log_route(road_map: RoadMap, track: Track, costs: np.ndarray | None = None) -> Route:
    """The route of ``track``'s log on ``road_map`` (module docstring); a map without lanes gives an empty route
    at the track's last position. ``costs``: ``transition_costs(road_map)``, computed if None."""
    if not len(road_map):
        point = np.asarray(track.position[-1:], dtype=np.float64)
        return Route((), np.repeat(point, 2, axis=0), np.zeros(1))
    costs = transition_costs(road_map) if costs is None else costs
    visits = lane_sequence(road_map, track, costs) or [(road_map.project(track.position[-1]).lane_id, 0)]
    steps = _steps(road_map, visits, costs)
    points, weights = _geometry(road_map, track, steps)
    return Route(tuple(int(lane) for lane, _, _ in steps), points, weights)


class AgentRoutes:
    """The routes of an episode's agents (rows 0..A-1, ``tracks`` in agent order), their polylines padded into
    (A, S) segment arrays for the per-step projection. ``lane_ids``: (L,) the lane ids in the order of the World's
    lane containment (``World.lane_index.ids``)."""

    def __init__(self, road_map: RoadMap, tracks: Sequence[Track], lane_ids: np.ndarray):
        costs = transition_costs(road_map)
        self.routes = [log_route(road_map, track, costs) for track in tracks]
        count, width = len(self.routes), max([len(route.weights) for route in self.routes], default=1)
        self._starts = np.zeros((count, width, 2))
        self._vectors = np.zeros((count, width, 2))
        self._weights = np.zeros((count, width))
        self._arc = np.zeros((count, width))
        self._segments = np.array([len(route.weights) for route in self.routes], dtype=np.int64)
        for a, route in enumerate(self.routes):
            n = len(route.weights)
            self._starts[a, :n] = route.points[:-1]
            self._vectors[a, :n] = np.diff(route.points, axis=0)
            self._weights[a, :n] = route.weights
            self._arc[a, :n] = np.concatenate([[0.0], np.cumsum(route.weights[:-1])])
        self.lengths = np.array([route.length for route in self.routes])
        self._on = np.array([np.isin(lane_ids, route.lanes) for route in self.routes], dtype=bool).reshape(count, -1)
        self._exit = np.array([track.position[-1] for track in tracks], dtype=np.float64).reshape(count, 2)
        self._exit_on = np.array([any(road_map.lane(lane).contains(point)[0] for lane in route.lanes)
                                  for route, point in zip(self.routes, self._exit)], dtype=bool)

    def info(self, row: int | np.integer) -> dict[str, list[int] | float]:
        """``route`` (lane ids) and ``route_length_m`` (m) of agent ``row``."""
        return {"route": list(self.routes[row].lanes), "route_length_m": float(self.lengths[row])}

    def progress(self, rows: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """(K,) ``route_progress_m`` (m) of agents ``rows`` at ``positions`` (K, 2) m."""
        starts, vectors = self._starts[rows], self._vectors[rows]
        length2 = np.einsum("ksi,ksi->ks", vectors, vectors)
        t = np.einsum("ksi,ksi->ks", positions[:, None, :] - starts, vectors) / np.where(length2 > 0, length2, 1.0)
        index = np.arange(starts.shape[1])
        last = (self._segments[rows] - 1)[:, None]
        t = np.clip(t, np.where(index == 0, -np.inf, 0.0), np.where(index == last, np.inf, 1.0))
        feet = starts + t[..., None] * vectors
        distance = np.hypot(*np.moveaxis(positions[:, None, :] - feet, -1, 0))
        distance[index > last] = np.inf
        pick = np.arange(len(rows)), np.argmin(distance, axis=1)
        return self._arc[rows][pick] + t[pick] * self._weights[rows][pick]

    def facts(self, rows: np.ndarray, positions: np.ndarray, present: np.ndarray,
              containing: np.ndarray) -> dict[str, np.ndarray]:
        """(K,) ``route_progress_m`` and ``on_route`` of agents ``rows`` with centres ``positions`` (K, 2) m, whether
        their bodies are ``present`` (K,) and the lanes ``containing`` (K, L) them; an agent not present is measured
        at its last logged position."""
        gone = ~present
        where = np.where(gone[:, None], self._exit[rows], positions)
        on_route = (containing & self._on[rows]).any(axis=1) if containing.shape[1] else np.zeros(len(rows), bool)
        return {"route_progress_m": self.progress(rows, where),
                "on_route": np.where(gone, self._exit_on[rows], on_route)}
