"""The plain data of a World: body modes, actions, the batched state arrays and outcomes.

The mutable state is three contiguous arrays, so that cloning a world is three array copies:
``real`` (R, B, N) float64 with one (B, N) plane per field of REAL_FIELDS, ``ints`` (I, B, N) int64 with the
fields of INT_FIELDS, and ``lanes`` (B, N, L) bool (whether lane index l of the World's LaneIndex contains each
body centre; usually a view of a lane-major (L, B, N) array). Named fields are views.
B worlds × N bodies; units SI (m, s, rad, N, N·m); time as integer frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class BodyMode(IntEnum):
    """How a body moves: ABSENT (not in the world at this frame), RECORDED (follows its log), CONTROLLED
    (controller + dynamics, from its simulation start frame on), REMOVED (taken out of the world for good by
    ``World.remove``: never present again, whatever its log says — e.g. an environment agent that crashed or
    left the road)."""

    ABSENT = 0
    RECORDED = 1
    CONTROLLED = 2
    REMOVED = 3


#: Float fields (first axis of ``WorldState.real``).
REAL_FIELDS = (
    "px", "py",              # position of the box centre (m)
    "vx", "vy",              # velocity (m/s)
    "heading",               # θ (rad), never wrapped
    "yaw_rate",              # ω (rad/s)
    "cos_h", "sin_h",        # cos θ, sin θ (cached; from the configured trigonometry)
    "env_fx", "env_fy",      # environment force F_env at the current frame (N)
    "env_torque",            # τ_env (N·m)
    "headway",               # distance headway (m), ≤ 100
    "ax", "ay", "yaw_accel",  # accelerations applied in the step that led here (at frame − 1) (m/s², rad/s²)
    "torque", "steer",       # controls applied in that step (N·m, rad); NaN when not controller-driven
    "steer_term",            # φ of the lane controller computed in that step (at frame − 1)
    "speed_goal",            # v_g of the action (m/s); NaN without action
    "speed_goal_frame",      # t_vg as a frame index (may be fractional: 2.5 s = 62.5 frames)
    "lane_goal_frame",       # t_Lg as a frame index (may be fractional)
    "min_torque",            # lower torque clamp of the body's controller (N·m)
    "max_env_force",         # running max |F_env| over (outcome start, frame] (N)
    "fault_force",           # |F_fault|: drag + the contact forces the body is at fault for, current frame (N)
    "max_fault_force",       # running max |F_fault| over (outcome start, frame] (N)
)
#: Integer fields (first axis of ``WorldState.ints``).
INT_FIELDS = (
    "mode",                  # BodyMode: RECORDED, CONTROLLED or REMOVED (ABSENT is derived from presence)
    "sim_start",             # frame from which a CONTROLLED body is simulated
    "lane_goal",             # lane *index* of L_g in the World's LaneIndex; −1 none
    "outcome_start",         # t0 of the outcome accumulators (frame)
    "lane_transitions",      # Σ LT over [outcome start, frame]
    "last_transition",       # LT at the current frame
    "present",               # 1 if the body exists at the current frame
    "keeps_gap",             # 1 if the body's controller keeps a safe gap to the bodies ahead (``controller``)
    "right_of_way",          # 1 if only the contacts the body is at fault for act on it (``World.do``)
    "schedule",              # index of the body's schedule of later actions in its World (``World.do``); −1 none
)
REAL = {name: k for k, name in enumerate(REAL_FIELDS)}
INT = {name: k for k, name in enumerate(INT_FIELDS)}


@dataclass
class WorldState:
    """The mutable state of B worlds × N bodies at integer ``frame`` (see the module docstring)."""

    frame: int
    real: np.ndarray
    ints: np.ndarray
    lanes: np.ndarray

    @classmethod
    def empty(cls, frame: int, worlds: int, bodies: int, lanes: int) -> WorldState:
        return cls(frame, np.zeros((len(REAL_FIELDS), worlds, bodies)),
                   np.zeros((len(INT_FIELDS), worlds, bodies), dtype=np.int64),
                   np.zeros((worlds, bodies, lanes), dtype=bool))

    def __getattr__(self, name: str) -> np.ndarray:
        if name in REAL:
            return self.real[REAL[name]]
        if name in INT:
            return self.ints[INT[name]]
        raise AttributeError(name)

    @property
    def worlds(self) -> int:
        return self.real.shape[1]

    @property
    def bodies(self) -> int:
        return self.real.shape[2]

    def repeat(self, n: int) -> WorldState:
        """Each world repeated n times (world b → worlds b·n .. b·n + n − 1), every array copied."""
        if n == 1:
            return self.copy()                  # the same arrays as np.repeat's, at a third of its cost
        return WorldState(self.frame, np.repeat(self.real, n, axis=1), np.repeat(self.ints, n, axis=1),
                          np.repeat(self.lanes, n, axis=0))

    def take(self, worlds: np.ndarray) -> WorldState:
        """The given worlds (index array), copied (C-contiguous, like every state array: ``np.take``, where fancy
        indexing of the world axis would give a strided layout)."""
        return WorldState(self.frame, np.take(self.real, worlds, axis=1), np.take(self.ints, worlds, axis=1),
                          self.lanes[worlds])

    def copy(self) -> WorldState:
        return WorldState(self.frame, self.real.copy(), self.ints.copy(), self.lanes.copy())


@dataclass(frozen=True)
class Action:
    """A controller input (docs/method.md, "The controller"): speed goal ``speed`` (m/s) to reach by frame
    ``speed_frame``, lane goal ``lane`` (lane id of the map; None = no lane goal, drive straight on: φ = 0) by frame
    ``lane_frame`` (None = ``speed_frame``). Each field is a scalar or an array shaped (B,) giving one value per world.

    Goal frames are frame indices of the recording and may be fractional: the paper's candidate goal times
    t0 + 2.5 s lie between frames (62.5 frames of 40 ms after t0); the controller uses them as times,
    (goal_frame − frame)·40 ms."""

    speed: float | np.ndarray
    speed_frame: float | np.ndarray
    lane: int | np.ndarray | None = None
    lane_frame: float | np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Outcome:
    """Outcome of the action in force of every body (docs/method.md, "Outcomes"), each (B, N) (or (B, K) for selected
    bodies).

    Attributes:
        lane_transitions: int64, signed Σ LT(t) over t in [t0, frame] (t0 = outcome start, included).
        final_speed: longitudinal speed u at the current frame (m/s; NaN when absent).
        dist_headway: distance headway at the current frame (m, ≤ 100).
        max_env_force: max |F_env(t)| over t in (t0, frame] (N).
        max_fault_force: max |F_fault(t)| over t in (t0, frame] (N): F_env counting only the contacts the body is
            at fault for (``contacts`` module docstring, "Fault"); None where an outcome does not carry it.
        action_done: |u − v_g| ≤ 1 m/s and the goal lane contains the centre (no lane goal: lane part true).
        present: whether the body exists at the current frame.
        body_ids: (N,) or (K,) track ids of the columns.
        frame: the frame the outcome was read at.
    """

    lane_transitions: np.ndarray
    final_speed: np.ndarray
    dist_headway: np.ndarray
    max_env_force: np.ndarray
    action_done: np.ndarray
    present: np.ndarray
    body_ids: np.ndarray
    frame: int
    max_fault_force: np.ndarray | None = None
