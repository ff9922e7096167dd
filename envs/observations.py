"""Observation types of the environments, chosen by name (option ``observation_type``), and the global state for
centralised critics. Everything is computed for all agents at once from the World's (N,) body arrays; every type
has a fixed shape (``space()``) and ``names``: the entries of ``kinematics``, the channels (first axis) of
``occupancy_grid``, the speed hypotheses (first axis) of ``time_to_collision``, the colour channels (last axis) of
``rgb``. ``occupancy_grid`` and ``time_to_collision`` are described in ``observation_grids``.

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

``rgb`` — (H, W, 3) uint8 (``Box`` 0..255), H × W = ``image_size`` (width, height) px, default 84 × 84: the
renderer's top-down view (``render``, drawn with numpy: no display, no pygame, no labels, the same pixels on every
machine) centred on the ego at ``image_scale`` px/m (default 1.5: 56 m × 56 m), in the recording's axes (x right,
y up; not turned with the ego). The ego is green, the other simulated vehicles (controlled agents, simulated
background) orange, recorded ones (replayed agents included) grey, lanes and markings as rendered; the renderer's
scale bar sits at the bottom left of every image. It costs one draw per agent and step, ≈ 6–8 ms on the built-in
highD recording (the renderer draws each of the World's bodies), against < 0.01 ms per agent for the other types.

Global state (``state()``): per body of the episode's window (agents and background, in id order) presence,
is-live-agent, x and y (m) relative to the map centre / half the map extent, velocity /40 m/s, cos and sin of the
heading, length/20 m, width/5 m: (N·10,) float32 in [-1, 1]. With ``max_agents`` (whose episodes change size) the
rows are the agents' slots instead, unfilled ones zero: (max_agents·10,).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from simcars.replay import ConfigError

from .actions import lane_tables
from .observation_grids import OccupancyGridObservation, TimeToCollisionObservation, ego_lanes
from .render import ROLE_COLOURS, Renderer
from .world import INT, REAL, BodyMode, nearest_neighbours

__all__ = ["EGO_FEATURES", "EGO_COLOUR", "GlobalState", "ImageObservation", "KinematicsObservation",
           "NEIGHBOUR_FEATURES", "OBSERVATION_TYPES", "STATE_FEATURES", "observation_type"]

OBSERVATION_TYPES = ("kinematics", "occupancy_grid", "time_to_collision", "rgb")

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

#: Renderer roles (``render.ROLE_COLOURS``) of the ``rgb`` image: the ego, simulated and recorded bodies.
EGO_ROLE, SIMULATED_ROLE, RECORDED_ROLE = 2, 1, 0
EGO_COLOUR = ROLE_COLOURS[EGO_ROLE]

_PX, _PY, _VX, _VY, _W, _COS, _SIN = (REAL[k] for k in ("px", "py", "vx", "vy", "yaw_rate", "cos_h", "sin_h"))
_PRESENT_ROW, _MODE_ROW, _SIM_START_ROW = INT["present"], INT["mode"], INT["sim_start"]
#: Rows of the World's real state the observations read together: px, py, vx, vy, cos_h, sin_h.
_KINEMATICS = np.array([_PX, _PY, _VX, _VY, _COS, _SIN])
#: Divisors of the ego features (``EGO_FEATURES``).
_EGO_SCALES = np.array([SPEED_SCALE, LATERAL_SPEED_SCALE, YAW_RATE_SCALE, OFFSET_SCALE, 1.0, 1.0, 1.0, 1.0,
                        LENGTH_SCALE, WIDTH_SCALE])


class KinematicsObservation:
    """The ``kinematics`` observation (module docstring) of ``neighbours`` = K neighbours within ``range`` m."""

    name = "kinematics"

    def __init__(self, neighbours: int = 6, range_m: float = 100.0):
        self.neighbours = int(neighbours)
        self.range = float(range_m)
        self.size = len(EGO_FEATURES) + self.neighbours * len(NEIGHBOUR_FEATURES)
        #: Divisors of the neighbour features (``NEIGHBOUR_FEATURES``).
        self._neighbour_scales = np.array([1.0, self.range, self.range / 5.0, RELATIVE_SPEED_SCALE,
                                           RELATIVE_SPEED_SCALE, 1.0, 1.0, LENGTH_SCALE, WIDTH_SCALE])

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
        count = len(columns)
        out = np.zeros((count, self.size))
        if count == 0:
            return out.astype(np.float32)
        kinematics = world.state.real[_KINEMATICS, 0]                # (6, N): px, py, vx, vy, cos, sin
        ego = kinematics[:, columns]                                 # (6, A)
        out[:, :len(EGO_FEATURES)] = self._ego(world, columns, lane_goals, ego).T
        if self.neighbours:
            present = world.state.ints[_PRESENT_ROW, 0] == 1
            self._neighbours(out, world.params, columns, present, kinematics, ego)
        np.clip(out, -1.0, 1.0, out=out)
        return out.astype(np.float32)

    @staticmethod
    def _ego(world, columns: np.ndarray, lane_goals: np.ndarray, ego: np.ndarray) -> np.ndarray:
        """(10, A) ego features (``EGO_FEATURES``, scaled) of the bodies ``columns`` with kinematics ``ego``."""
        ex, ey, evx, evy, ec, es = ego
        lane = ego_lanes(world, columns, lane_goals)
        offset, lane_cos, lane_sin = lane_frame(world.lane_index, ex, ey, ec, es, lane)
        if len(world.lane_index):
            left, _, right = (lane_tables(world.lane_index)[1][lane] != lane[:, None]).T   # a neighbour to move to
        else:
            left = right = np.zeros(len(columns))
        params = world.params
        features = np.stack([evx * ec + evy * es, -evx * es + evy * ec, world.state.real[_W, 0, columns], offset,
                             lane_cos, lane_sin, left, right, params.length[columns], params.width[columns]])
        return features / _EGO_SCALES[:, None]

    def _neighbours(self, out: np.ndarray, params, columns: np.ndarray, present: np.ndarray,
                    kinematics: np.ndarray, ego: np.ndarray) -> None:
        """Write the neighbour blocks of the bodies ``columns`` (kinematics ``ego`` (6, A)) into ``out``: the
        K nearest present bodies within range, from the World's kinematics (6, N) and presence (N,)."""
        count, take = len(columns), min(self.neighbours, len(present))
        nearest, seen = nearest_neighbours(kinematics[0], kinematics[1], present, columns, self.range * self.range,
                                           take)
        relative = kinematics[:, nearest]                            # (6, A, take)
        relative[:4] -= ego[:4, :, None]                             # x, y, vx, vy relative to the ego; cos, sin
        along, across = relative[0::2], relative[1::2]               # (x, vx, cos), (y, vy, sin)
        ec, es = ego[4, None, :, None], ego[5, None, :, None]
        block = np.empty((len(NEIGHBOUR_FEATURES), count, take))     # feature-major, rotated into the ego frame
        block[0] = 1.0
        block[1:7:2] = along * ec + across * es
        block[2:7:2] = -along * es + across * ec
        block[7] = params.length[nearest]
        block[8] = params.width[nearest]
        block /= self._neighbour_scales[:, None, None]
        block[:, ~seen] = 0.0
        start = len(EGO_FEATURES)
        out[:, start:start + take * len(NEIGHBOUR_FEATURES)] = block.transpose(1, 2, 0).reshape(count, -1)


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

    def __init__(self, world, slots: int | None = None):
        xmin, ymin, xmax, ymax = world.recording.road_map.bounds() if len(world.recording.road_map) else (
            -1.0, -1.0, 1.0, 1.0)
        self.centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
        self.half = np.maximum(np.array([(xmax - xmin) / 2, (ymax - ymin) / 2]), 1.0)
        self.bodies = world.num_bodies
        self.slots = slots

    def space(self) -> spaces.Box:
        rows = self.bodies if self.slots is None else self.slots
        return spaces.Box(-1.0, 1.0, shape=(rows * len(STATE_FEATURES),), dtype=np.float32)

    def state(self, world, rows: np.ndarray, live_rows: np.ndarray, agents: np.ndarray) -> np.ndarray:
        """(N·10,) state of the window's N bodies, or with ``slots`` (max_agents) (slots·10,) of the agents' bodies
        in slot order, unfilled slots zero; ``world`` holds the bodies ``rows`` (window body indices, one per column),
        the others are absent; ``live_rows``: window indices of the live agents; ``agents`` of every agent."""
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
        if self.slots is not None:
            slotted = np.zeros((self.slots, len(STATE_FEATURES)))
            slotted[:len(agents)] = out[agents]
            out = slotted
        out = np.nan_to_num(out, nan=0.0)
        np.clip(out, -1.0, 1.0, out=out)
        return out.reshape(-1).astype(np.float32)


class ImageObservation:
    """The ``rgb`` observation (module docstring): ``size`` (width, height) px images at ``scale`` px/m."""

    name = "rgb"
    names = ("red", "green", "blue")

    def __init__(self, size: tuple[int, int] = (84, 84), scale: float = 1.5):
        self.size = (int(size[0]), int(size[1]))
        self.scale = float(scale)
        self._renderer: Renderer | None = None

    def space(self) -> spaces.Box:
        return spaces.Box(0, 255, shape=(self.size[1], self.size[0], 3), dtype=np.uint8)

    def observe(self, world, columns: np.ndarray, lane_goals: np.ndarray) -> np.ndarray:
        """(A, H, W, 3) uint8 images centred on the bodies ``columns`` (A,) of world 0 (``lane_goals`` unused)."""
        out = np.zeros((len(columns), *self.space().shape), dtype=np.uint8)
        if len(columns) == 0:
            return out
        road_map = world.recording.road_map
        if self._renderer is None or self._renderer.road_map is not road_map:
            self._renderer = Renderer(road_map, _ImageView((self.size[0], self.size[1]), self.scale),
                                      use_pygame=False)
        ints = world.state.ints[:, 0]
        simulated = (ints[_MODE_ROW] == BodyMode.CONTROLLED) & (ints[_SIM_START_ROW] <= world.frame)
        roles = np.where(simulated, SIMULATED_ROLE, RECORDED_ROLE)
        for k, column in enumerate(columns.tolist()):
            own = roles.copy()
            own[column] = EGO_ROLE
            out[k] = self._renderer.draw(world, own, int(world.body_ids[column]))
        return out


@dataclass(frozen=True)
class _ImageView:
    """The renderer options of the ``rgb`` images: (width, height) px and px/m."""

    render_size: tuple[int, int]
    render_scale: float


def observation_type(config):
    """The observation type of ``config`` (an ``EnvConfig``): its ``observation_type`` with its options."""
    name = config.observation_type
    if name == "kinematics":
        return KinematicsObservation(config.neighbours, config.observation_range)
    if name == "occupancy_grid":
        return OccupancyGridObservation(config.grid_cells, config.grid_step)
    if name == "time_to_collision":
        return TimeToCollisionObservation(config.observation_range)
    if name == "rgb":
        return ImageObservation(config.image_size, config.image_scale)
    raise ConfigError(f"unknown observation type {name!r}; types are {list(OBSERVATION_TYPES)}")
