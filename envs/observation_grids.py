"""The grid observation types (``observations`` chooses them by name): ``occupancy_grid`` and
``time_to_collision``, computed for all agents at once from the World's (N,) body arrays. Frames and units below;
the ego frame has its origin at the ego's centre and x along its heading (ahead), y to its left.

``occupancy_grid`` — (4, R, C) float32 in [-1, 1] (``Box``), R = ``grid_cells[0]`` rows along the ego heading and
C = ``grid_cells[1]`` columns across it, cells ``grid_step`` = (along, across) m, the grid centred on the ego (it
spans R·step_along × C·step_across m; default 21 × 9 cells of 5 m × 2 m: ±52.5 m along, ±9 m across). Row i
counts from the front edge backwards, column j from the left edge rightwards, so a printed channel reads as a
top-down view with the ego heading up; by default the ego sits in cell (10, 4). Channels (``GRID_CHANNELS``):

    presence   1 where the centre of a present body (not the ego) lies in the cell, else 0
    vx, vy     that body's velocity relative to the ego's, in the ego frame, /20 m/s, clipped to ±1 (of the body
               nearest the ego when several share a cell; 0 in empty cells)
    on_road    1 where some lane of the map contains the cell's centre, else 0

``time_to_collision`` — (3, 3, B) float32 in [0, 1]: for 3 ego speed hypotheses (the ego's speed along its heading
−5 m/s (not below 0), as it is, +5 m/s; ``TTC_SPEED_OFFSETS``) × 3 lanes (the left neighbour of the ego's lane, the
ego's lane, its right neighbour) × B = 10 time bins of 0.5 s (``TTC_STEP``) up to 5 s (``TTC_HORIZON``): bin k is 1
when some body in that lane (its centre contained in the lane) within ``observation_range`` m of the ego would,
with both driving on at constant speed along the ego heading, close the bumper-to-bumper gap (centre distance along
the ego heading minus the half lengths of both) within [k·0.5, (k + 1)·0.5) s — one ahead that is slower than the
hypothesis, or one behind that is faster; bin 0 also holds bodies the ego already overlaps along its heading. A
lane that does not exist (no neighbour on that side; the ego's own lane when it is on no lane) is 1 everywhere.
The ego's lane is its goal lane under the ``goal`` action, else the first lane containing its centre.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .actions import lane_tables
from .world import INT, REAL

__all__ = ["GRID_CHANNELS", "OccupancyGridObservation", "TTC_HORIZON", "TTC_SPEED_OFFSETS", "TTC_STEP",
           "TimeToCollisionObservation", "ego_lanes"]

GRID_CHANNELS = ("presence", "vx", "vy", "on_road")
GRID_SPEED_SCALE = 20.0            # m/s, relative velocity in the grid
TTC_SPEED_OFFSETS = (-5.0, 0.0, 5.0)   # m/s, ego speed hypotheses relative to its current speed
TTC_HORIZON = 5.0                  # s
TTC_STEP = 0.5                     # s, width of a time bin
TTC_LANES = ("left", "own", "right")

_PX, _PY, _VX, _VY, _COS, _SIN = (REAL[k] for k in ("px", "py", "vx", "vy", "cos_h", "sin_h"))
_PRESENT_ROW = INT["present"]


def ego_lanes(world, columns: np.ndarray, lane_goals: np.ndarray) -> np.ndarray:
    """(A,) lane index of the bodies ``columns``: the goal lane ``lane_goals`` where ≥ 0, else the first lane
    containing the centre, −1 for none."""
    lanes = world.state.lanes[0, columns]
    if not lanes.shape[1]:
        return np.full(len(columns), -1, dtype=np.int64)
    return np.where(lane_goals >= 0, lane_goals, np.where(lanes.any(axis=1), np.argmax(lanes, axis=1), -1))


def _relative(world, columns: np.ndarray) -> tuple[np.ndarray, ...]:
    """Every body relative to each of the bodies ``columns`` (A,), in its ego frame: (A, N) x, y (m) and vx, vy
    (m/s) of the relative velocity, and (A, N) ``others``: present and not the ego itself."""
    real = world.state.real[:, 0]
    present = world.state.ints[_PRESENT_ROW, 0] == 1
    c, s = real[_COS, columns, None], real[_SIN, columns, None]
    dx, dy = real[_PX] - real[_PX, columns, None], real[_PY] - real[_PY, columns, None]
    dvx, dvy = real[_VX] - real[_VX, columns, None], real[_VY] - real[_VY, columns, None]
    others = present[None, :] & (np.arange(len(present))[None, :] != columns[:, None])
    return dx * c + dy * s, -dx * s + dy * c, dvx * c + dvy * s, -dvx * s + dvy * c, others


class OccupancyGridObservation:
    """The ``occupancy_grid`` observation (module docstring): ``cells`` (rows along, columns across) of ``step``
    (m along, m across)."""

    name = "occupancy_grid"
    names = GRID_CHANNELS

    def __init__(self, cells: tuple[int, int] = (21, 9), step: tuple[float, float] = (5.0, 2.0)):
        self.cells = (int(cells[0]), int(cells[1]))
        self.step = (float(step[0]), float(step[1]))
        self.half = (self.cells[0] * self.step[0] / 2, self.cells[1] * self.step[1] / 2)   # m, along and across
        rows, cols = np.meshgrid(np.arange(self.cells[0]), np.arange(self.cells[1]), indexing="ij")
        #: (R·C,) ego-frame centres of the cells (m), row-major.
        self._centres = (self.half[0] - (rows.ravel() + 0.5) * self.step[0],
                         self.half[1] - (cols.ravel() + 0.5) * self.step[1])

    def space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(len(GRID_CHANNELS), *self.cells), dtype=np.float32)

    def observe(self, world, columns: np.ndarray, lane_goals: np.ndarray) -> np.ndarray:
        """(A, 4, R, C) float32 grids of the bodies ``columns`` (A,) of world 0 (``lane_goals`` unused)."""
        count, size = len(columns), self.cells[0] * self.cells[1]
        if count == 0:
            return np.zeros((0, len(GRID_CHANNELS), *self.cells), dtype=np.float32)
        x, y, vx, vy, others = _relative(world, columns)
        row = np.floor((self.half[0] - x) / self.step[0])
        col = np.floor((self.half[1] - y) / self.step[1])
        inside = others & (row >= 0) & (row < self.cells[0]) & (col >= 0) & (col < self.cells[1])
        agent, body = np.nonzero(inside)
        cell = agent * size + (row[agent, body] * self.cells[1] + col[agent, body]).astype(np.int64)
        order = np.lexsort((np.hypot(x, y)[agent, body], cell))     # by cell, the nearest body first
        cell, first = np.unique(cell[order], return_index=True)
        agent, body = agent[order][first], body[order][first]
        flat = np.zeros((len(GRID_CHANNELS), count * size))
        flat[0, cell] = 1.0
        flat[1, cell] = vx[agent, body] / GRID_SPEED_SCALE
        flat[2, cell] = vy[agent, body] / GRID_SPEED_SCALE
        out = flat.reshape(len(GRID_CHANNELS), count, size).transpose(1, 0, 2)
        out[:, 3] = self._on_road(world, columns)
        np.clip(out, -1.0, 1.0, out=out)
        return out.reshape(count, len(GRID_CHANNELS), *self.cells).astype(np.float32)

    def _on_road(self, world, columns: np.ndarray) -> np.ndarray:
        """(A, R·C) 1.0 where a lane contains the cell centre, in the recording frame, of each ego's grid."""
        if not len(world.lane_index):
            return np.zeros((len(columns), len(self._centres[0])))
        real = world.state.real[:, 0]
        c, s = real[_COS, columns, None], real[_SIN, columns, None]
        ax, ay = self._centres
        px = real[_PX, columns, None] + ax * c - ay * s
        py = real[_PY, columns, None] + ax * s + ay * c
        return world.lane_index.contains(px, py).any(axis=0).astype(float)


class TimeToCollisionObservation:
    """The ``time_to_collision`` observation (module docstring) of the bodies within ``range_m`` m."""

    name = "time_to_collision"
    names = tuple(f"speed{offset:+g}" for offset in TTC_SPEED_OFFSETS)

    def __init__(self, range_m: float = 100.0):
        self.range = float(range_m)
        self.bins = int(round(TTC_HORIZON / TTC_STEP))
        self.shape = (len(TTC_SPEED_OFFSETS), len(TTC_LANES), self.bins)

    def space(self) -> spaces.Box:
        return spaces.Box(0.0, 1.0, shape=self.shape, dtype=np.float32)

    def observe(self, world, columns: np.ndarray, lane_goals: np.ndarray) -> np.ndarray:
        """(A, 3, 3, B) float32 of the bodies ``columns`` (A,) of world 0 with goal lane indices ``lane_goals``
        (A,) (−1: the first containing lane)."""
        count = len(columns)
        out = np.zeros((count, *self.shape), dtype=np.float32)
        if count == 0:
            return out
        lanes = self._lane_options(world, columns, lane_goals)               # (A, 3), −1: no such lane
        missing_agent, missing_lane = np.nonzero(lanes < 0)
        out[missing_agent, :, missing_lane] = 1.0
        if len(missing_agent) == lanes.size:
            return out
        x, y, _, _, others = _relative(world, columns)
        real = world.state.real[:, 0]
        c, s = real[_COS, columns, None], real[_SIN, columns, None]
        other_speed = real[_VX][None, :] * c + real[_VY][None, :] * s       # (A, N) along each ego's heading
        ego_speed = other_speed[np.arange(count), columns]
        hypotheses = np.maximum(ego_speed[:, None] + np.array(TTC_SPEED_OFFSETS)[None, :], 0.0)   # (A, S)
        length = world.params.length
        gap = np.abs(x) - (length[columns, None] + length[None, :]) / 2                            # (A, N) m
        closing = np.sign(x)[:, None] * (hypotheses[:, :, None] - other_speed[:, None, :])         # (A, S, N) m/s
        with np.errstate(divide="ignore", invalid="ignore"):
            time = np.where(gap[:, None] <= 0.0, 0.0, np.where(closing > 0.0, gap[:, None] / closing, np.inf))
        near = others & (np.hypot(x, y) <= self.range)
        in_lane = world.state.lanes[0][:, np.maximum(lanes, 0)].transpose(1, 2, 0) & (lanes >= 0)[:, :, None]
        member = near[:, None, :] & in_lane                                  # (A, 3, N)
        bins = np.floor(time / TTC_STEP)                                     # (A, S, N)
        agent, speed, lane, body = np.nonzero(member[:, None, :, :] & (bins < self.bins)[:, :, None, :])
        out[agent, speed, lane, bins[agent, speed, body].astype(np.int64)] = 1.0
        return out

    @staticmethod
    def _lane_options(world, columns: np.ndarray, lane_goals: np.ndarray) -> np.ndarray:
        """(A, 3) lane indices left of, of and right of each ego's lane; −1 where there is none."""
        own = ego_lanes(world, columns, lane_goals)
        if not len(world.lane_index):
            return np.full((len(columns), len(TTC_LANES)), -1, dtype=np.int64)
        moves = lane_tables(world.lane_index)[1][own]                          # the lane itself without neighbour
        options = np.where(moves == own[:, None], -1, moves)
        options[:, 1] = own
        return options
