"""A vectorised lane index over a ``replay.RoadMap`` for the simulation loop: which lanes contain each body centre,
signed lane transitions, and the controller's look-ahead point mapped onto a goal lane's centre line.

Lanes are addressed by *index* (0..L−1, map order) inside the hot loop; ``ids`` maps indices to lane ids and
index −1 means "no lane". highD maps (straight bands parallel to x) take a fast path: containment is an interval
test and the mapped point is (x, centre y). Other maps (lanelet2) test point-in-polygon on the lane outlines after
a bounding-box prefilter and project on centre-line polylines.

Lane successors (docs/deviations.md, "Lane successors"; the reference never follows them): with ``follow_successors`` a
goal lane's centre line continues along its successors (every successor path up to ``SUCCESSOR_REACH`` m beyond the
lane's end, at most ``SUCCESSOR_DEPTH`` lanes deep), and the look-ahead point is projected on the nearest of these
chains, so a 5 s look-ahead on a curved lanelet road follows the road instead of the extension of the lane's last
segment. The first segment of every chain extends backwards and the last forwards without limit (as ``Lane.project``).

``reference_projection`` reproduces the reference's lanelet ``map_point`` instead of the nearest point:
walk the lane's own centre-line segments in order; at the first segment onto which P projects *before* its start
return that segment's start waypoint; at the first segment onto which it projects inside return the projection;
otherwise project on the last segment extended. (highD bands project on their centre line either way.)
"""

from __future__ import annotations

import math

import numpy as np

from simcars.replay import BOUNDARY_TOLERANCE, Lane, RoadMap

from .kernels import band_containment, lane_transitions

#: How far (m) beyond a lane's end its successor chains reach, and how many lanes deep.
SUCCESSOR_REACH = 500.0
SUCCESSOR_DEPTH = 8


def _is_band(lane) -> bool:
    """A straight lane parallel to the x axis whose outline is an axis-aligned rectangle."""
    return all(len(line) >= 2 and np.all(line[:, 1] == line[0, 1])
               for line in (lane.left_boundary, lane.right_boundary, lane.centre))


def _centre(lane: Lane) -> np.ndarray:
    """The lane's centre line (a ``Lane`` derives it from its boundaries when it is not given, so never None)."""
    assert lane.centre is not None
    return lane.centre


class LaneIndex:
    """Lane containment, transitions and centre-line mapping for points in arrays of any shape ``(...)``.

    Attributes:
        ids: (L,) lane ids in map order.  left, right: (L,) index of the driver's left / right neighbour, −1 none.
        bands: whether the fast straight-band path applies.
    """

    def __init__(self, road_map: RoadMap, follow_successors: bool = True, reference_projection: bool = False):
        self.road_map = road_map
        lanes = list(road_map.lanes.values())
        self.ids = np.array([lane.id for lane in lanes], dtype=np.int64)
        self._index = {int(lane_id): k for k, lane_id in enumerate(self.ids)}
        self.left = np.array([self._neighbour(lane.left_id) for lane in lanes], dtype=np.int64)
        self.right = np.array([self._neighbour(lane.right_id) for lane in lanes], dtype=np.int64)
        self.follow_successors = follow_successors and not reference_projection
        self.reference_projection = reference_projection
        self.bands = bool(lanes) and all(_is_band(lane) for lane in lanes)
        outlines = [lane.outline for lane in lanes]
        if self.bands:
            self._y_lo = np.array([o[:, 1].min() for o in outlines]) - BOUNDARY_TOLERANCE
            self._y_hi = np.array([o[:, 1].max() for o in outlines]) + BOUNDARY_TOLERANCE
            self._x_lo = np.array([o[:, 0].min() for o in outlines]) - BOUNDARY_TOLERANCE
            self._x_hi = np.array([o[:, 0].max() for o in outlines]) + BOUNDARY_TOLERANCE
            self._centre_y = np.array([_centre(lane)[0, 1] for lane in lanes])
        elif lanes:
            self._build_polygons(outlines)
            self._build_chains(lanes)

    def __len__(self) -> int:
        return len(self.ids)

    def band_table(self) -> np.ndarray | None:
        """(5, L) the band lanes' x_lo, x_hi, y_lo, y_hi (widened by the boundary tolerance) and centre-line y (m),
        for the fused step (``fused.world_step``); None for a map that is not straight bands."""
        if not self.bands:
            return None
        return np.stack([self._x_lo, self._x_hi, self._y_lo, self._y_hi, self._centre_y])

    def index_of(self, lane_id: int) -> int:
        """Index of ``lane_id``, or −1 if the map has no such lane."""
        return self._index.get(int(lane_id), -1)

    def _neighbour(self, lane_id: int | None) -> int:
        """Index of a neighbour lane id (−1 for None or a lane the map does not have)."""
        return -1 if lane_id is None else self._index.get(lane_id, -1)

    # ----------------------------------------------------------------------------------------------- containment

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(L, ...) bool, lane axis FIRST: whether point (x, y) (m) lies in lane l, boundaries inclusive
        (``RoadMap.containment``; the band path widens each rectangle by the 1e-6 m boundary tolerance)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if len(self.ids) == 0:
            return np.zeros((0,) + x.shape, dtype=bool)
        if self.bands:
            inside = band_containment(x.ravel(), y.ravel(), self._x_lo, self._x_hi, self._y_lo, self._y_hi)
            return inside.reshape((len(self.ids),) + x.shape)
        return np.moveaxis(self._contains_polygons(x, y), -1, 0)

    def transitions(self, old: np.ndarray, new: np.ndarray) -> np.ndarray:
        """Signed lane transition LT (docs/method.md, "Outcomes") between containment sets ``old`` and ``new`` (L, ...):
        +1 if some new lane is the left neighbour of some old lane, −1 if a right neighbour, 0 if neither or both.
        int64."""
        if old.shape != new.shape:
            old, new = np.broadcast_arrays(old, new)
        shape = (len(self.ids), math.prod(new.shape[1:]))
        flat = lane_transitions(np.ascontiguousarray(old).reshape(shape), np.ascontiguousarray(new).reshape(shape),
                                self.left, self.right)
        return flat.reshape(new.shape[1:])

    # -------------------------------------------------------------------------------------------------- mapping

    def map_point(self, x: np.ndarray, y: np.ndarray, lane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Point (x, y) (m) mapped onto the centre line of lane index ``lane`` (same shape; −1 leaves the point as
        it is, the reference's behaviour for a goal lane the map does not have)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        lane = np.asarray(lane, dtype=np.int64)
        if self.bands:
            return x, np.where(lane >= 0, self._centre_y[np.maximum(lane, 0)], y)
        out_x, out_y = x.copy(), y.copy()
        rows = np.nonzero(lane.ravel() >= 0)[0]
        if len(rows):
            project = self._project_walk if self.reference_projection else self._project_chains
            mx, my = project(x.ravel()[rows], y.ravel()[rows], lane.ravel()[rows])
            out_x.ravel()[rows] = mx
            out_y.ravel()[rows] = my
        return out_x, out_y

    # ------------------------------------------------------------------------------------------ general maps

    def _build_polygons(self, outlines: list[np.ndarray]) -> None:
        edges = max(len(o) for o in outlines)
        starts = np.empty((len(outlines), edges, 2))
        ends = np.empty((len(outlines), edges, 2))
        for k, outline in enumerate(outlines):
            closed = np.concatenate([outline, outline[:1]])
            pad = edges - len(outline)
            seg_start = np.concatenate([closed[:-1], np.repeat(closed[-1:], pad, axis=0)])
            seg_end = np.concatenate([closed[1:], np.repeat(closed[-1:], pad, axis=0)])
            starts[k], ends[k] = seg_start, seg_end
        self._edge_start, self._edge_end = starts, ends
        self._box = np.array([[o[:, 0].min(), o[:, 1].min(), o[:, 0].max(), o[:, 1].max()] for o in outlines])

    def _contains_polygons(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        shape = x.shape
        px, py = x.ravel(), y.ravel()
        tol = BOUNDARY_TOLERANCE
        box = self._box
        near = ((px[:, None] >= box[:, 0] - tol) & (px[:, None] <= box[:, 2] + tol)
                & (py[:, None] >= box[:, 1] - tol) & (py[:, None] <= box[:, 3] + tol))
        result = np.zeros(near.shape, dtype=bool)
        m, k = np.nonzero(near)
        if len(m):
            qx, qy = px[m, None], py[m, None]
            a, b = self._edge_start[k], self._edge_end[k]
            ax, ay, bx, by = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
            straddles = (ay > qy) != (by > qy)
            with np.errstate(divide="ignore", invalid="ignore"):
                x_cross = ax + (qy - ay) * (bx - ax) / (by - ay)
            crossings = np.count_nonzero(straddles & (qx < x_cross), axis=1)
            ex, ey = bx - ax, by - ay
            length2 = ex * ex + ey * ey
            t = np.clip(((qx - ax) * ex + (qy - ay) * ey) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
            dx, dy = qx - (ax + t * ex), qy - (ay + t * ey)
            on_edge = (dx * dx + dy * dy <= tol * tol).any(axis=1)
            result[m, k] = (crossings % 2 == 1) | on_edge
        return result.reshape(shape + (len(self.ids),))

    def _chains_of(self, lanes, start: int) -> list[list[int]]:
        """Successor paths (lists of lane indices) starting at lane index ``start``."""
        if not self.follow_successors:
            return [[start]]
        paths: list[list[int]] = []

        def walk(path: list[int], reach: float) -> None:
            lane = lanes[path[-1]]
            nexts = [self._index[s] for s in lane.successors if s in self._index and self._index[s] not in path]
            if not nexts or reach >= SUCCESSOR_REACH or len(path) >= SUCCESSOR_DEPTH:
                paths.append(path)
                return
            for nxt in nexts:
                walk(path + [nxt], reach + lanes[nxt].length)

        walk([start], 0.0)
        return paths

    def _build_chains(self, lanes) -> None:
        chains, owners = [], []
        for k in range(len(lanes)):
            for path in self._chains_of(lanes, k):
                points = [lanes[path[0]].centre]
                for nxt in path[1:]:
                    centre = lanes[nxt].centre
                    if np.allclose(centre[0], points[-1][-1]):
                        centre = centre[1:]
                    points.append(centre)
                chains.append(np.concatenate(points))
                owners.append(k)
        segments = max(len(c) - 1 for c in chains)
        count = len(chains)
        start = np.zeros((count, segments, 2))
        vec = np.zeros((count, segments, 2))
        lower = np.zeros((count, segments))
        upper = np.ones((count, segments))
        valid = np.zeros((count, segments), dtype=bool)
        for c, line in enumerate(chains):
            n = len(line) - 1
            start[c, :n] = line[:-1]
            vec[c, :n] = line[1:] - line[:-1]
            valid[c, :n] = True
            lower[c, 0] = -np.inf
            upper[c, n - 1] = np.inf
        per_lane = np.bincount(owners, minlength=len(lanes)).max()
        table = np.full((len(lanes), per_lane), -1, dtype=np.int64)
        fill = np.zeros(len(lanes), dtype=np.int64)
        for c, k in enumerate(owners):
            table[k, fill[k]] = c
            fill[k] += 1
        self._seg_start, self._seg_vec, self._seg_valid = start, vec, valid
        self._seg_lower, self._seg_upper, self._lane_chains = lower, upper, table

    def _project_chains(self, x: np.ndarray, y: np.ndarray, lane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        chains = self._lane_chains[lane]                               # (M, K)
        has = chains >= 0
        c = np.maximum(chains, 0)
        start, vec = self._seg_start[c], self._seg_vec[c]              # (M, K, S, 2)
        length2 = np.einsum("mksd,mksd->mks", vec, vec)
        rx = x[:, None, None] - start[..., 0]
        ry = y[:, None, None] - start[..., 1]
        t = (rx * vec[..., 0] + ry * vec[..., 1]) / np.where(length2 > 0, length2, 1.0)
        t = np.clip(t, self._seg_lower[c], self._seg_upper[c])
        t = np.where(length2 > 0, t, 0.0)
        fx = start[..., 0] + t * vec[..., 0]
        fy = start[..., 1] + t * vec[..., 1]
        d2 = (fx - x[:, None, None]) ** 2 + (fy - y[:, None, None]) ** 2
        d2 = np.where(self._seg_valid[c] & has[..., None], d2, np.inf)
        flat = d2.reshape(len(x), -1).argmin(axis=1)
        rows = np.arange(len(x))
        return fx.reshape(len(x), -1)[rows, flat], fy.reshape(len(x), -1)[rows, flat]

    def _project_walk(self, x: np.ndarray, y: np.ndarray, lane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The reference's walk along the lane's own centre line (module docstring); chain 0 of each lane is the
        lane alone when successors are not followed."""
        chain = self._lane_chains[lane, 0]
        start, vec, valid = self._seg_start[chain], self._seg_vec[chain], self._seg_valid[chain]     # (M, S, ·)
        length2 = np.einsum("msd,msd->ms", vec, vec)
        t = ((x[:, None] - start[..., 0]) * vec[..., 0] + (y[:, None] - start[..., 1]) * vec[..., 1]) \
            / np.where(length2 > 0, length2, 1.0)
        before = valid & (t < 0.0)
        inside = valid & (t >= 0.0) & (t <= 1.0)
        count = valid.sum(axis=1)
        first = np.argmax(before | inside, axis=1)
        found = (before | inside).any(axis=1)
        rows = np.arange(len(x))
        k = np.where(found, first, count - 1)
        use_start = found & before[rows, k]
        tk = np.where(use_start, 0.0, t[rows, k])
        return start[rows, k, 0] + tk * vec[rows, k, 0], start[rows, k, 1] + tk * vec[rows, k, 1]
