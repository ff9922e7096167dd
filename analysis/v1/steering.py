"""SimCARS v1 lane keeping (docs/simcars-v1.md, "Simulator"): the curvature that steers a vehicle along its lane.

For a vehicle at p with heading θ and look-ahead distance d > 0 (``kinematics.lookahead_distance``), in the first
lane (map order) containing p:
    s = arc length of p projected on the lane's left boundary;
    L = the first left-boundary vertex at arc length ≥ s + d (the last vertex if none), R = the right-boundary
        vertex nearest to L, m = (L + R)/2;
    φ_mid = signed angle from θ to m − p;  φ_lane = signed angle from θ to the boundary segment ending at L;
    κ = ½·(φ_mid/d + φ_lane/d)                                                                         (1/m)
Outside every lane, or with d ≤ 0, the previous κ is kept. Only the lane containing the vehicle is used, not its
successors ([X]; highD lanes have none). highD lanes are straight with two vertices per boundary, so
L is the lane's end and the aim point its end midpoint.
"""

from __future__ import annotations

import numpy as np

from simcars.envs.world import LaneIndex
from simcars.replay import RoadMap

__all__ = ["LaneKeeping"]


def _padded(lines: list[np.ndarray]) -> np.ndarray:
    """(L, V, 2) polylines, each padded with copies of its last vertex."""
    size = max(len(line) for line in lines)
    return np.stack([np.concatenate([line, np.repeat(line[-1:], size - len(line), axis=0)]) for line in lines])


def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


class LaneKeeping:
    """The lane-keeping curvature law of the module docstring over a RoadMap's lanes."""

    def __init__(self, road_map: RoadMap):
        lanes = list(road_map.lanes.values())
        self.index = LaneIndex(road_map, follow_successors=False)
        self.count = len(lanes)
        if not lanes:
            return
        self.left = _padded([lane.left_boundary for lane in lanes])                    # (L, V, 2)
        self.right = _padded([lane.right_boundary for lane in lanes])                  # (L, V', 2)
        steps = np.hypot(*np.moveaxis(np.diff(self.left, axis=1), -1, 0))               # (L, V − 1)
        self.arc = np.concatenate([np.zeros((self.count, 1)), np.cumsum(steps, axis=1)], axis=1)
        self.last_vertex = np.array([len(lane.left_boundary) - 1 for lane in lanes])

    def lane_of(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """(P,) index of the first lane containing each point (m), −1 for none."""
        if self.count == 0:
            return np.full(px.shape, -1)
        inside = self.index.contains(px, py)
        return np.where(inside.any(axis=0), np.argmax(inside, axis=0), -1)

    def curvature(self, px, py, theta, distance, kappa) -> np.ndarray:
        """κ (1/m) for (P,) vehicles at (px, py) (m) with heading θ (rad), look-ahead ``distance`` (m) and
        previous curvature ``kappa``."""
        lane = self.lane_of(px, py)
        steer = (lane >= 0) & (distance > 0)
        if not steer.any():
            return kappa
        rows = np.flatnonzero(steer)
        lane, p = lane[rows], np.stack([px[rows], py[rows]], axis=-1)                    # (Q,), (Q, 2)
        start, end = self.left[lane, :-1], self.left[lane, 1:]                           # (Q, V − 1, 2)
        segment = end - start
        length2 = np.einsum("qvk,qvk->qv", segment, segment)
        along = np.einsum("qvk,qvk->qv", p[:, None] - start, segment) / np.where(length2 > 0, length2, 1.0)
        along = np.clip(along, 0.0, 1.0)
        foot = start + along[..., None] * segment
        nearest = np.argmin(np.einsum("qvk,qvk->qv", p[:, None] - foot, p[:, None] - foot), axis=1)
        q = np.arange(len(rows))
        s = self.arc[lane, nearest] + along[q, nearest] * np.sqrt(length2[q, nearest])
        reached = self.arc[lane] >= (s + distance[rows])[:, None]
        vertex = np.where(reached.any(axis=1), np.argmax(reached, axis=1), self.last_vertex[lane])
        aim_left = self.left[lane, vertex]
        gap = self.right[lane] - aim_left[:, None]
        aim_right = self.right[lane, np.argmin(np.einsum("qvk,qvk->qv", gap, gap), axis=1)]
        aim = 0.5 * (aim_left + aim_right) - p
        direction = aim_left - self.left[lane, vertex - 1]
        heading = theta[rows]
        phi_mid = _wrap(np.arctan2(aim[:, 1], aim[:, 0]) - heading)
        phi_lane = _wrap(np.arctan2(direction[:, 1], direction[:, 0]) - heading)
        out = np.array(kappa, dtype=np.float64, copy=True)
        out[rows] = 0.5 * (phi_mid + phi_lane) / distance[rows]
        return out
