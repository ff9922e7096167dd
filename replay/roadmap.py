"""Road maps: lanes with boundaries, centre lines, neighbours and successors, and point queries on them.

Coordinates are the recording's local, right-handed frame in metres (x east / along the road, y north / to the
left of +x). Every lane's polylines run in its driving direction, so "left" is the driver's left.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .errors import ConfigError

#: Points within this distance (m) of a lane's outline count as inside it (a point on a marking is in both lanes).
BOUNDARY_TOLERANCE = 1e-6


def _frozen(array: np.ndarray | Iterable, dtype=np.float64) -> np.ndarray:
    result = np.array(array, dtype=dtype)
    result.setflags(write=False)
    return result


def resample_polyline(points: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at the given fractions (0..1) of the arc length of polyline ``points`` (K, 2)."""
    steps = np.hypot(*np.diff(points, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    if arc[-1] == 0.0:
        return np.repeat(points[:1], len(fractions), axis=0)
    targets = fractions * arc[-1]
    return np.column_stack([np.interp(targets, arc, points[:, 0]), np.interp(targets, arc, points[:, 1])])


def centre_line(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Centre line between two boundaries running the same way: the mean of points at equal arc-length fractions."""
    count = max(len(left), len(right))
    fractions = np.linspace(0.0, 1.0, count)
    return 0.5 * (resample_polyline(left, fractions) + resample_polyline(right, fractions))


@dataclass(frozen=True, eq=False)
class LanePoint:
    """A point projected on a lane's centre line.

    Attributes:
        lane_id: the lane projected on.
        s: arc length (m) from the start of the centre line; < 0 before it, > length past its end (the end
            segments are extended).
        offset: signed lateral distance (m) of the original point from the centre line, positive to the left.
        point: (2,) the projected point on the centre line (m).
        heading: direction (rad) of the centre line at the projected point.
    """

    lane_id: int
    s: float
    offset: float
    point: np.ndarray
    heading: float


@dataclass(frozen=True, eq=False)
class Lane:
    """One lane (a highD band between two markings, or one lanelet).

    Attributes:
        id: lane id (> 0): highD's ``laneId`` or the lanelet id.
        left_boundary, right_boundary: (K, 2) polylines (m) in the driving direction.
        centre: (C, 2) centre line (m) in the driving direction; derived from the boundaries when not given.
        left_id, right_id: the adjacent lane of the same direction on the driver's left / right, or None.
        change_left, change_right: whether a lane change into ``left_id`` / ``right_id`` is allowed.
        successors, predecessors: lanes that continue this one at its end / lead into it at its start.
        speed_limit: m/s, NaN when unknown or unlimited.
        kind: lanelet subtype (``highway``, ``road``, ...).
    """

    id: int
    left_boundary: np.ndarray
    right_boundary: np.ndarray
    centre: np.ndarray | None = None
    left_id: int | None = None
    right_id: int | None = None
    change_left: bool = False
    change_right: bool = False
    successors: tuple[int, ...] = ()
    predecessors: tuple[int, ...] = ()
    speed_limit: float = math.nan
    kind: str = "road"
    outline: np.ndarray = field(init=False, repr=False)
    centre_arc: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        left = _frozen(self.left_boundary)
        right = _frozen(self.right_boundary)
        for name, line in (("left_boundary", left), ("right_boundary", right)):
            if line.ndim != 2 or line.shape[1] != 2 or len(line) < 2 or not np.isfinite(line).all():
                raise ConfigError(f"lane {self.id}: {name} must be a finite (K >= 2, 2) polyline, got {line.shape}")
        centre = centre_line(left, right) if self.centre is None else np.asarray(self.centre, dtype=np.float64)
        set_ = object.__setattr__
        set_(self, "left_boundary", left)
        set_(self, "right_boundary", right)
        set_(self, "centre", _frozen(centre))
        set_(self, "successors", tuple(int(i) for i in self.successors))
        set_(self, "predecessors", tuple(int(i) for i in self.predecessors))
        set_(self, "outline", _frozen(np.concatenate([left, right[::-1]])))
        steps = np.hypot(*np.diff(centre, axis=0).T)
        set_(self, "centre_arc", _frozen(np.concatenate([[0.0], np.cumsum(steps)])))

    @property
    def length(self) -> float:
        """Centre-line length (m)."""
        return float(self.centre_arc[-1])

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether each of ``points`` (N, 2) lies inside the lane outline (boundary inclusive): (N,) bool."""
        return _inside_polygon(np.atleast_2d(np.asarray(points, dtype=np.float64)), self.outline)

    def project(self, point: np.ndarray) -> LanePoint:
        """Project ``point`` (2,) on the centre line; the first and last segments extend beyond the ends."""
        p = np.asarray(point, dtype=np.float64)
        assert self.centre is not None  # __post_init__ derives it
        starts, ends = self.centre[:-1], self.centre[1:]
        seg = ends - starts
        seg_len2 = np.einsum("ij,ij->i", seg, seg)
        safe = np.where(seg_len2 > 0.0, seg_len2, 1.0)
        t = np.einsum("ij,ij->i", p - starts, seg) / safe
        lower = np.zeros_like(t)
        upper = np.ones_like(t)
        lower[0] = -np.inf
        upper[-1] = np.inf
        t = np.clip(t, lower, upper)
        t[seg_len2 == 0.0] = 0.0
        feet = starts + t[:, None] * seg
        distances = np.hypot(*(p - feet).T)
        k = int(np.argmin(distances))
        direction = seg[k] / math.sqrt(seg_len2[k]) if seg_len2[k] > 0 else np.array([1.0, 0.0])
        delta = p - feet[k]
        offset = float(direction[0] * delta[1] - direction[1] * delta[0])
        s = float(self.centre_arc[k] + t[k] * math.sqrt(seg_len2[k]))
        return LanePoint(self.id, s, offset, _frozen(feet[k]), math.atan2(direction[1], direction[0]))


def _inside_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test, with points within BOUNDARY_TOLERANCE of an edge counted inside."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    px = points[:, 0:1]
    py = points[:, 1:2]
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    straddles = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
    crossings = np.count_nonzero(straddles & (px < x_cross), axis=1)
    edge = np.stack([bx - ax, by - ay], axis=-1)
    edge_len2 = np.einsum("ij,ij->i", edge, edge)
    t = ((px - ax) * edge[:, 0] + (py - ay) * edge[:, 1]) / np.where(edge_len2 > 0, edge_len2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    dx = px - (ax + t * edge[:, 0])
    dy = py - (ay + t * edge[:, 1])
    on_edge = (dx * dx + dy * dy <= BOUNDARY_TOLERANCE**2).any(axis=1)
    return (crossings % 2 == 1) | on_edge


class RoadMap:
    """The lanes of a recording's road, keyed by id, with point look-ups.

    Lane order is the order given (highD: top band to bottom band of the image; lanelet maps: file order).
    """

    def __init__(self, lanes: Iterable[Lane]):
        by_id: dict[int, Lane] = {}
        for lane in lanes:
            if lane.id in by_id:
                raise ConfigError(f"road map: lane id {lane.id} appears twice")
            by_id[lane.id] = lane
        for lane in by_id.values():
            for relation, ids in (
                ("left_id", (lane.left_id,)),
                ("right_id", (lane.right_id,)),
                ("successors", lane.successors),
                ("predecessors", lane.predecessors),
            ):
                for other in ids:
                    if other is not None and other not in by_id:
                        raise ConfigError(f"road map: lane {lane.id} names {relation} {other}, which is not a lane")
        self._lanes: Mapping[int, Lane] = MappingProxyType(by_id)
        self._ids = np.array(list(by_id), dtype=np.int64)
        self._segments: tuple[np.ndarray, ...] | None = None

    def __reduce__(self):
        """Pickled (and deep-copied) as its lanes; the read-only view cannot be."""
        return (type(self), (list(self._lanes.values()),))

    @property
    def lanes(self) -> Mapping[int, Lane]:
        """Lanes by id (read-only)."""
        return self._lanes

    @property
    def lane_ids(self) -> tuple[int, ...]:
        return tuple(self._lanes)

    def __len__(self) -> int:
        return len(self._lanes)

    def __contains__(self, lane_id: object) -> bool:
        return lane_id in self._lanes

    def lane(self, lane_id: int) -> Lane:
        """The lane with ``lane_id``; ConfigError naming the known ids if there is none."""
        try:
            return self._lanes[lane_id]
        except KeyError:
            raise ConfigError(f"road map has no lane {lane_id}; lanes are {sorted(self._lanes)}") from None

    def containment(self, points: np.ndarray) -> np.ndarray:
        """(N, L) bool: whether point n lies in lane ``lane_ids[l]`` (boundaries inclusive)."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if not self._lanes:
            return np.zeros((len(points), 0), dtype=bool)
        return np.column_stack([lane.contains(points) for lane in self._lanes.values()])

    def lanes_at(self, point: np.ndarray) -> tuple[int, ...]:
        """Ids of the lanes containing ``point`` (2,), in map order (a point on a marking is in both lanes)."""
        inside = self.containment(np.asarray(point, dtype=np.float64)[None, :])[0]
        return tuple(int(i) for i in self._ids[inside])

    def project(self, point: np.ndarray, lane_id: int | None = None) -> LanePoint:
        """Project ``point`` on the centre line of ``lane_id``, or of the lane containing it (the nearest centre
        line among containing lanes; among all lanes when none contains it). ConfigError if the map is empty."""
        if lane_id is not None:
            return self.lane(lane_id).project(point)
        if not self._lanes:
            raise ConfigError("cannot project on an empty road map")
        candidates = self.lanes_at(point) or self.lane_ids
        projections = [self._lanes[i].project(point) for i in candidates]
        return min(projections, key=lambda lp: abs(lp.offset))

    def past_end(self, points: np.ndarray) -> np.ndarray:
        """Whether each of ``points`` (K, 2) has left the map along a road: on no lane, with the nearest point of
        the nearest centre line (by distance to the line itself, not its extension) at the end of a lane no lane
        continues, the point beyond it, or at the start of a lane none leads into, the point before it. A point
        beside a lane has left the road instead. (K,) bool."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if not self._lanes:
            return np.zeros(len(points), dtype=bool)
        starts, vectors, first, last, open_start, open_end = self._centre_segments()
        length2 = np.einsum("si,si->s", vectors, vectors)
        t = np.einsum("ksi,si->ks", points[:, None, :] - starts, vectors) / np.where(length2 > 0, length2, 1.0)
        feet = starts + np.clip(t, 0.0, 1.0)[..., None] * vectors
        nearest = np.argmin(np.hypot(*np.moveaxis(points[:, None, :] - feet, -1, 0)), axis=1)       # (K,)
        t_near = t[np.arange(len(points)), nearest]
        beyond = (last[nearest] & open_end[nearest] & (t_near > 1.0)) | \
            (first[nearest] & open_start[nearest] & (t_near < 0.0))
        return beyond & ~self.containment(points).any(axis=1)

    def _centre_segments(self) -> tuple[np.ndarray, ...]:
        """Every lane's centre-line segments at once (built on first use): starts and vectors (S, 2) m, whether a
        segment is its lane's first / last, and whether that lane has no predecessor / no successor."""
        if self._segments is None:
            parts = []
            for lane in self._lanes.values():
                assert lane.centre is not None  # __post_init__ derives it
                count = len(lane.centre) - 1
                index = np.arange(count)
                parts.append((lane.centre[:-1], np.diff(lane.centre, axis=0), index == 0, index == count - 1,
                              np.full(count, not lane.predecessors), np.full(count, not lane.successors)))
            self._segments = tuple(np.concatenate(column) for column in zip(*parts))
        return self._segments

    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of every lane outline (m)."""
        if not self._lanes:
            raise ConfigError("an empty road map has no bounds")
        allpoints = np.concatenate([lane.outline for lane in self._lanes.values()])
        return (*allpoints.min(axis=0), *allpoints.max(axis=0))
