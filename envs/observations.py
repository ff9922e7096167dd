"""Observation types of the environments, chosen by name (``observation_type``), and the global state for
centralised critics. Everything is computed for all agents at once from the World's (N,) body arrays.

``kinematics`` — a flat float32 vector in [-1, 1] (``Box``), ego-centred and normalised:

    ego block (10):  speed u/40 m/s, lateral speed v_lat/5 m/s, yaw rate ω/1 rad/s, lateral offset from the
                     goal lane's centre line /4 m (positive left), cos and sin of the heading relative to that
                     centre line, left lane exists (0/1), right lane exists (0/1), length/20 m, width/5 m
    K neighbour blocks (9 each, nearest first, zeros when fewer than K are within ``observation_range``):
                     presence (1), x/range and y/(range/5) of the neighbour's centre in the ego frame (x ahead,
                     y left), its velocity relative to the ego in the ego frame /20 m/s (x, y), cos and sin of its
                     heading relative to the ego's, length/20 m, width/5 m

Values beyond the scales are clipped to ±1. The ego frame: origin at the ego centre, x along its heading. The goal
lane is the agent's goal lane under the ``goal`` action, else the first lane containing its centre (no lane: offset
0, relative heading to the ego heading). ``names`` lists the entries.

Global state (``state()``): per body of the episode's window (agents and background, in id order) presence,
is-live-agent, x and y (m) relative to the map centre / half the map extent, velocity /40 m/s, cos and sin of the
heading, length/20 m, width/5 m: (N·10,) float32 in [-1, 1].
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from simcars.replay import ConfigError

from .state import INT, REAL

__all__ = ["EGO_FEATURES", "KinematicsObservation", "NEIGHBOUR_FEATURES", "STATE_FEATURES", "GlobalState",
           "observation_type"]

EGO_FEATURES = ("speed", "lateral_speed", "yaw_rate", "lane_offset", "lane_cos", "lane_sin", "left_lane",
                "right_lane", "length", "width")
NEIGHBOUR_FEATURES = ("presence", "x", "y", "vx", "vy", "cos", "sin", "length", "width")
STATE_FEATURES = ("presence", "agent", "x", "y", "vx", "vy", "cos", "sin", "length", "width")

SPEED_SCALE = 40.0           # m/s
LATERAL_SPEED_SCALE = 5.0    # m/s
YAW_RATE_SCALE = 1.0         # rad/s
OFFSET_SCALE = 4.0           # m
RELATIVE_SPEED_SCALE = 20.0  # m/s
LENGTH_SCALE = 20.0          # m
WIDTH_SCALE = 5.0            # m

_PX, _PY, _VX, _VY, _W, _COS, _SIN = (REAL[k] for k in ("px", "py", "vx", "vy", "yaw_rate", "cos_h", "sin_h"))
_PRESENT_ROW = INT["present"]


class KinematicsObservation:
    """The ``kinematics`` observation (module docstring) of ``neighbours`` = K neighbours within ``range`` m."""

    name = "kinematics"

    def __init__(self, neighbours: int = 6, range_m: float = 100.0):
        self.neighbours = int(neighbours)
        self.range = float(range_m)
        self.size = len(EGO_FEATURES) + self.neighbours * len(NEIGHBOUR_FEATURES)

    def space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(self.size,), dtype=np.float32)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the entries: ``ego.speed``, …, ``n1.presence``, …"""
        return tuple(f"ego.{f}" for f in EGO_FEATURES) + tuple(
            f"n{k + 1}.{f}" for k in range(self.neighbours) for f in NEIGHBOUR_FEATURES)

    def observe(self, world, columns: np.ndarray, lane_goals: np.ndarray) -> np.ndarray:
        """(A, size) float32 observations of the bodies ``columns`` (A,) of world 0, with goal lane indices
        ``lane_goals`` (A,) (−1: use the first containing lane)."""
        r = world.state.real[:, 0]
        present = world.state.ints[_PRESENT_ROW, 0] == 1
        px, py, vx, vy = r[_PX], r[_PY], r[_VX], r[_VY]
        cos_h, sin_h = r[_COS], r[_SIN]
        params = world.params
        count = len(columns)
        out = np.zeros((count, self.size))
        if count == 0:
            return out.astype(np.float32)
        ex, ey, evx, evy = px[columns], py[columns], vx[columns], vy[columns]
        ec, es = cos_h[columns], sin_h[columns]
        ego = out[:, :len(EGO_FEATURES)]
        ego[:, 0] = (evx * ec + evy * es) / SPEED_SCALE
        ego[:, 1] = (-evx * es + evy * ec) / LATERAL_SPEED_SCALE
        ego[:, 2] = r[_W][columns] / YAW_RATE_SCALE
        lanes = world.state.lanes[0, columns]
        lane = np.where(lane_goals >= 0, lane_goals, np.where(lanes.any(axis=1), np.argmax(lanes, axis=1), -1)) \
            if lanes.shape[1] else np.full(count, -1)
        offset, lane_cos, lane_sin = lane_frame(world.lane_index, ex, ey, ec, es, lane)
        ego[:, 3] = offset / OFFSET_SCALE
        ego[:, 4], ego[:, 5] = lane_cos, lane_sin
        safe = np.maximum(lane, 0)
        if len(world.lane_index):
            ego[:, 6] = (lane >= 0) & (world.lane_index.left[safe] >= 0)
            ego[:, 7] = (lane >= 0) & (world.lane_index.right[safe] >= 0)
        ego[:, 8] = params.length[columns] / LENGTH_SCALE
        ego[:, 9] = params.width[columns] / WIDTH_SCALE
        if self.neighbours:
            self._neighbours(out, columns, present, px, py, vx, vy, cos_h, sin_h, params)
        np.clip(out, -1.0, 1.0, out=out)
        return out.astype(np.float32)

    def _neighbours(self, out, columns, present, px, py, vx, vy, cos_h, sin_h, params) -> None:
        count, k = len(columns), self.neighbours
        ec, es = cos_h[columns, None], sin_h[columns, None]
        dx = px[None, :] - px[columns, None]                       # (A, N)
        dy = py[None, :] - py[columns, None]
        distance2 = dx * dx + dy * dy
        visible = present[None, :] & (distance2 <= self.range * self.range)
        visible[np.arange(count), columns] = False
        key = np.where(visible, distance2, np.inf)
        take = min(k, key.shape[1])
        if take < key.shape[1]:
            nearest = np.argpartition(key, take - 1, axis=1)[:, :take]
            order = np.argsort(np.take_along_axis(key, nearest, axis=1), axis=1, kind="stable")
            nearest = np.take_along_axis(nearest, order, axis=1)
        else:
            nearest = np.argsort(key, axis=1, kind="stable")[:, :take]
        rows = np.arange(count)[:, None]
        seen = visible[rows, nearest]                                # (A, take)
        ndx, ndy = dx[rows, nearest], dy[rows, nearest]
        rvx = vx[nearest] - vx[columns, None]
        rvy = vy[nearest] - vy[columns, None]
        nc, ns = cos_h[nearest], sin_h[nearest]
        block = np.zeros((count, take, len(NEIGHBOUR_FEATURES)))
        block[..., 0] = 1.0
        block[..., 1] = (ndx * ec + ndy * es) / self.range
        block[..., 2] = (-ndx * es + ndy * ec) / (self.range / 5.0)
        block[..., 3] = (rvx * ec + rvy * es) / RELATIVE_SPEED_SCALE
        block[..., 4] = (-rvx * es + rvy * ec) / RELATIVE_SPEED_SCALE
        block[..., 5] = nc * ec + ns * es
        block[..., 6] = ns * ec - nc * es
        block[..., 7] = params.length[nearest] / LENGTH_SCALE
        block[..., 8] = params.width[nearest] / WIDTH_SCALE
        block[~seen] = 0.0
        start = len(EGO_FEATURES)
        out[:, start:start + take * len(NEIGHBOUR_FEATURES)] = block.reshape(count, -1)


def lane_frame(lane_index, x, y, cos_h, sin_h, lane):
    """(offset m, cos, sin) of bodies at (x, y) heading (cos_h, sin_h) relative to the centre line of lane indices
    ``lane`` (K,): signed lateral offset (positive left of the driving direction) and the heading relative to the
    centre line's direction there (estimated from the projections of the centre and of a point 1 m ahead). No
    lane (−1): offset 0 and relative heading 0."""
    if len(lane_index) == 0:
        return np.zeros_like(x), np.ones_like(x), np.zeros_like(x)
    mx, my = lane_index.map_point(x, y, lane)
    ax, ay = lane_index.map_point(x + cos_h, y + sin_h, lane)
    tx, ty = ax - mx, ay - my
    norm = np.hypot(tx, ty)
    valid = (lane >= 0) & (norm > 1e-9)
    tx = np.where(valid, tx / np.where(valid, norm, 1.0), cos_h)
    ty = np.where(valid, ty / np.where(valid, norm, 1.0), sin_h)
    offset = np.where(valid, tx * (y - my) - ty * (x - mx), 0.0)
    return offset, cos_h * tx + sin_h * ty, sin_h * tx - cos_h * ty


class GlobalState:
    """The global state of a World (module docstring)."""

    def __init__(self, world):
        xmin, ymin, xmax, ymax = world.recording.road_map.bounds() if len(world.recording.road_map) else (
            -1.0, -1.0, 1.0, 1.0)
        self.centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
        self.half = np.maximum(np.array([(xmax - xmin) / 2, (ymax - ymin) / 2]), 1.0)
        self.bodies = world.num_bodies

    def space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(self.bodies * len(STATE_FEATURES),), dtype=np.float32)

    def state(self, world, rows: np.ndarray, live_rows: np.ndarray) -> np.ndarray:
        """(N·10,) state of the window's N bodies; ``world`` holds the bodies ``rows`` (window body indices, one per
        column), the others are absent; ``live_rows``: window indices of the live agents."""
        r = world.state.real[:, 0]
        present = world.state.ints[_PRESENT_ROW, 0] == 1
        out = np.zeros((self.bodies, len(STATE_FEATURES)))
        part = out[rows]
        part[:, 0] = present
        part[:, 2] = (r[_PX] - self.centre[0]) / self.half[0]
        part[:, 3] = (r[_PY] - self.centre[1]) / self.half[1]
        part[:, 4] = r[_VX] / SPEED_SCALE
        part[:, 5] = r[_VY] / SPEED_SCALE
        part[:, 6] = r[_COS]
        part[:, 7] = r[_SIN]
        part[:, 8] = world.params.length / LENGTH_SCALE
        part[:, 9] = world.params.width / WIDTH_SCALE
        part[~present] = 0.0
        out[rows] = part
        out[live_rows, 1] = 1.0
        out = np.nan_to_num(out, nan=0.0)
        np.clip(out, -1.0, 1.0, out=out)
        return out.reshape(-1).astype(np.float32)


def observation_type(name: str, neighbours: int, range_m: float):
    """The observation type called ``name``."""
    if name == "kinematics":
        return KinematicsObservation(neighbours, range_m)
    raise ConfigError(f"unknown observation type {name!r}; types are ['kinematics']")
