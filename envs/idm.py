"""IDM car following and MOBIL lane changes of the ``idm`` background, over arrays of vehicles of one world.

IDM (intelligent driver model): a vehicle at speed v with desired speed v0, bumper gap s to its leader and approach
rate Δv = v − v_leader accelerates at

    a = a_max [1 − (v/v0)^δ − (s*/s)²],   s* = s0 + max(0, v T + v Δv / (2 √(a_max b)))

(free road: s = ∞, so a = a_max [1 − (v/v0)^δ]; the max(0, ·) keeps a leader pulling away from braking the
follower). The leader is the nearest body ahead (centre distance along the vehicle's heading up to
``IdmParams.reach``) whose centre lies in the vehicle's lane or its goal lane, or whose lane goal is one of them
(a vehicle changing lanes counts in both lanes) and is not alongside (positive bumper gap), or whose centre lies
within the half-width sum of the vehicle's centre line (``lane_neighbours``).

MOBIL (minimising overall braking induced by lane changes): a vehicle in its goal lane, whose last lane change began
at least ``cooldown`` s ago, changes to the left or right neighbour lane when

    ã_me − a_me + p [(ã_new follower − a_new follower) + (ã_old follower − a_old follower)] > Δa_th
    and ã_new follower ≥ −b_safe and both new bumper gaps are positive

(a: IDM accelerations now, ã: after the change, p the politeness; the followers' leaders before / after are the
vehicle's new leader and its current leader). Several candidate lanes qualifying: the largest incentive (equal:
the first). A vehicle changing lanes (centre not yet in its goal lane) for which the goal lane's rear condition
no longer holds (its follower there would brake harder than b_safe, or a bumper gap there is not positive) turns
back to its current lane. Bodies whose desired speed is unknown (agents, replayed vehicles) count with v0 = their
current speed (at least ``IdmParams.min_desired_speed``).

The functions here are the readable statement of both; the ``idm`` background runs their compiled equivalents
(``world.following``: ``idm_speed_goals``, ``mobil_lane_changes``, ``unsafe_lane_changes``), which give the same
values bit for bit (``tests/envs/test_background_idm.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from simcars.replay import ConfigError

from .world import INT, REAL, lane_neighbours

__all__ = ["IdmParams", "Traffic", "idm_acceleration", "lane_changes", "unsafe_changes"]

_PX, _PY, _VX, _VY, _COS, _SIN = (REAL[k] for k in ("px", "py", "vx", "vy", "cos_h", "sin_h"))
_PRESENT, _LG = INT["present"], INT["lane_goal"]
#: Smallest bumper gap (m) in the IDM's interaction term: at contact the demanded braking is very large, not ∞.
MIN_GAP = 1e-3


@dataclass(frozen=True)
class IdmParams:
    """IDM and MOBIL parameters (the motorway values of the IDM's and MOBIL's authors).

    Attributes:
        max_accel: a_max, maximum acceleration (m/s²).  comfort_decel: b, comfortable deceleration (m/s²).
        time_headway: T, desired time headway (s).  standstill: s0, jam distance (m).  exponent: δ.
        desired_speed: v0 (m/s) of every vehicle; None: each vehicle's highest recorded speed (at least
            ``min_desired_speed``) — the built-in and highD maps carry no speed limit, and the recorded speed keeps
            the mix of lorries and cars of the log.
        min_desired_speed: floor of the recorded v0 (m/s).
        reach: the farthest centre distance (m) at which a leader or follower counts.
        politeness: p.  threshold: Δa_th (m/s²).  safe_decel: b_safe, the braking a change may impose on the new
            follower (m/s²).  cooldown: s between the starts of two lane changes of a vehicle.
    """

    max_accel: float = 1.0
    comfort_decel: float = 1.5
    time_headway: float = 1.0
    standstill: float = 2.0
    exponent: float = 4.0
    desired_speed: float | None = None
    min_desired_speed: float = 1.0
    reach: float = 150.0
    politeness: float = 0.5
    threshold: float = 0.2
    safe_decel: float = 4.0
    cooldown: float = 5.0

    def compiled(self) -> tuple[float, ...]:
        """The IDM's parameters as the compiled kernels take them (``world.following.idm_acceleration``): (T, a_max,
        2·sqrt(a_max·b), s0, δ, the smallest bumper gap ``MIN_GAP``), floats."""
        return (float(self.time_headway), float(self.max_accel), 2.0 * math.sqrt(self.max_accel * self.comfort_decel),
                float(self.standstill), float(self.exponent), MIN_GAP)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name == "desired_speed":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0 or (value == 0 and f.name not in ("politeness", "threshold", "cooldown")):
                raise ConfigError(f"IdmParams.{f.name} must be a finite number > 0 (>= 0 for politeness, threshold "
                                  f"and cooldown), got {value!r}")


def idm_acceleration(speed, desired, gap, approach, params: IdmParams):
    """IDM acceleration (m/s², module docstring) at speed ``speed`` (m/s, negative counts as 0) with desired speed
    ``desired`` (m/s, > 0), bumper gap ``gap`` (m; +inf: free road) and approach rate ``approach`` = v − v_leader
    (m/s); arrays broadcast."""
    p = params
    v = np.maximum(speed, 0.0)
    dynamic = v * p.time_headway + v * approach / (2.0 * math.sqrt(p.max_accel * p.comfort_decel))
    wanted = p.standstill + np.maximum(dynamic, 0.0)
    interaction = (wanted / np.maximum(gap, MIN_GAP)) ** 2
    return p.max_accel * (1.0 - (v / desired) ** p.exponent - interaction)


@dataclass(frozen=True, eq=False)
class Traffic:
    """World 0 of a World at its current frame, as the IDM and MOBIL read it: per column (N,) position (m), heading
    cos/sin, longitudinal speed u (m/s), presence, lane index containing the centre and lane goal index (−1 none),
    half length / width (m) and desired speed v0 (m/s)."""

    px: np.ndarray
    py: np.ndarray
    cos_h: np.ndarray
    sin_h: np.ndarray
    speed: np.ndarray
    present: np.ndarray
    lane: np.ndarray
    goal: np.ndarray
    half_length: np.ndarray
    half_width: np.ndarray
    desired: np.ndarray

    @classmethod
    def of(cls, world, columns: np.ndarray, desired: np.ndarray, min_desired: float) -> Traffic:
        """The traffic of ``world`` with desired speeds ``desired`` (m/s) at ``columns`` (the others: their speed u,
        at least ``min_desired``)."""
        real, ints = world.state.real[:, 0], world.state.ints[:, 0]
        speed = real[_VX] * real[_COS] + real[_VY] * real[_SIN]
        lanes = world.state.lanes[0]
        lane = np.where(lanes.any(axis=1), lanes.argmax(axis=1), -1) if lanes.shape[1] else \
            np.full(len(speed), -1, dtype=np.int64)
        v0 = np.maximum(speed, min_desired)
        v0[columns] = desired
        return cls(real[_PX], real[_PY], real[_COS], real[_SIN], speed, ints[_PRESENT] == 1, lane.astype(np.int64),
                   ints[_LG], world.geometry.half_length, world.geometry.half_width, v0)

    def neighbours(self, columns: np.ndarray, lane_a: np.ndarray, lane_b: np.ndarray, overlap: bool, reach: float):
        """``lane_neighbours`` of ``columns``: (leader, leader gap, follower, follower gap), each (M,)."""
        return lane_neighbours(columns, lane_a, lane_b, overlap, self.px, self.py, self.cos_h, self.sin_h,
                               self.present, self.lane, self.goal, self.half_length, self.half_width, reach)

    def follow(self, columns: np.ndarray, leader: np.ndarray, gap: np.ndarray, params: IdmParams) -> np.ndarray:
        """IDM accelerations (m/s²) of ``columns`` behind ``leader`` (−1: none) at bumper gaps ``gap`` (m)."""
        speed = self.speed[columns]
        lead = np.where(leader >= 0, self.speed[leader], speed)
        return idm_acceleration(speed, self.desired[columns], np.where(leader >= 0, gap, np.inf), speed - lead,
                                params)

    def accelerations(self, columns: np.ndarray, params: IdmParams) -> np.ndarray:
        """(M,) IDM accelerations (m/s²) of ``columns`` behind their leaders (module docstring)."""
        leader, gap, _, _ = self.neighbours(columns, self.lane[columns], self.goal[columns], True, params.reach)
        return self.follow(columns, leader, gap, params)


def lane_changes(traffic: Traffic, columns: np.ndarray, targets: tuple[np.ndarray, ...], params: IdmParams):
    """MOBIL (module docstring) for the vehicles ``columns`` (in their lane ``traffic.lane``) and the candidate lanes
    ``targets`` (each (M,) lane indices, −1 none, in order of preference): (M,) the lane index to change to, −1
    to stay."""
    t, p = traffic, params
    own = t.lane[columns]
    none = np.full(len(columns), -1, dtype=np.int64)
    leader, leader_gap, old, old_gap = t.neighbours(columns, own, none, False, p.reach)
    mine = t.follow(columns, leader, leader_gap, p)
    stay = np.maximum(old, 0)
    old_now = t.follow(stay, columns, old_gap, p)
    old_then = t.follow(stay, leader, old_gap + 2.0 * t.half_length[columns] + leader_gap, p)
    old_gain = np.where(old >= 0, old_then - old_now, 0.0)
    best, chosen = np.full(len(columns), -np.inf), none.copy()
    for target in targets:
        ahead, ahead_gap, new, new_gap = t.neighbours(columns, target, none, False, p.reach)
        gain = t.follow(columns, ahead, ahead_gap, p) - mine
        behind = np.maximum(new, 0)
        new_then = t.follow(behind, columns, new_gap, p)
        new_now = t.follow(behind, ahead, new_gap + 2.0 * t.half_length[columns] + ahead_gap, p)
        incentive = gain + p.politeness * (np.where(new >= 0, new_then - new_now, 0.0) + old_gain)
        safe = ((new < 0) | (new_then >= -p.safe_decel)) & (new_gap > 0.0) & (ahead_gap > 0.0)
        better = (target >= 0) & safe & (incentive > p.threshold) & (incentive > best)
        best, chosen = np.where(better, incentive, best), np.where(better, target, chosen)
    return chosen


def unsafe_changes(traffic: Traffic, columns: np.ndarray, params: IdmParams) -> np.ndarray:
    """(M,) bool: the vehicles ``columns``, changing to their lane goal ``traffic.goal``, for which that lane's
    rear condition fails (module docstring)."""
    t, p = traffic, params
    ahead, ahead_gap, behind, behind_gap = t.neighbours(columns, t.goal[columns], np.full(len(columns), -1), False,
                                                        p.reach)
    braking = t.follow(np.maximum(behind, 0), columns, behind_gap, p)
    return ((behind >= 0) & (braking < -p.safe_decel)) | ~(behind_gap > 0.0) | ~(ahead_gap > 0.0)
