"""The numba kernels of the car-following backgrounds: the neighbour search (for each of M bodies the nearest body
ahead — leader — and behind — follower — among those in a set of lanes, with bumper gaps along the body's heading)
and the IDM speed goals of one frame built on it.

Compiled like ``kernels`` (``jit.kernel``: float64, no fast-math, IEEE division). ``tests/envs/test_background_idm.py``
checks the search against a numpy statement of it and the speed goals against the numpy IDM of ``envs.idm``.
"""

from __future__ import annotations

import numpy as np

from .jit import kernel as _jit
from .kernels import _maximum


@_jit
def _member(j, lane_a, lane_b, lane, goal):
    """Whether body j's lane (the one containing its centre) or its lane goal is lane_a or lane_b (−1: none)."""
    here, target = lane[j], goal[j]
    return (here >= 0 and (here == lane_a or here == lane_b)) or (target >= 0 and (target == lane_a or
                                                                                   target == lane_b))


@_jit
def lane_neighbours(bodies, lane_a, lane_b, overlap, px, py, cos_h, sin_h, present, lane, goal, half_length,
                    half_width, reach):
    """Leader and follower of each body ``bodies[m]`` of one world: (leader, leader_gap, follower, follower_gap),
    each (M,) — column indices (−1: none) and bumper gaps (m; +inf: none).

    Body j ≠ i counts for entry m if it is present, its centre lies within ``reach`` (m) of i's along i's heading
    (s = d_i·(p_j − p_i), 0 < |s| ≤ reach) and it belongs to lane ``lane_a[m]`` or ``lane_b[m]`` (its centre's
    lane ``lane[j]`` or its lane goal ``goal[j]`` is one of them; −1 matches nothing). Where ``overlap`` (car
    following), a lane member alongside (bumper gap ≤ 0) does not count, but any body whose centre lies within the
    half-width sum of i's centre line (|p_j − p_i|² − s² < (w_i/2 + w_j/2)²) does. The leader is the one with the
    smallest s > 0, the follower the one with the largest s < 0 (ties: lowest column); the bumper gap is
    |s| − l_i/2 − l_j/2.

    Args:
        bodies, lane_a, lane_b: (M,) int64 columns and lane indices.  overlap: bool.
        px, py, cos_h, sin_h: (N,) positions (m) and heading cos/sin.  present: (N,) bool.
        lane, goal: (N,) int64 lane index containing each centre and lane goal index (−1: none).
        half_length, half_width: (N,) m.  reach: m.
    """
    count = len(bodies)
    leader = np.full(count, -1, np.int64)
    follower = np.full(count, -1, np.int64)
    leader_gap = np.full(count, np.inf)
    follower_gap = np.full(count, np.inf)
    for m in range(count):
        i = bodies[m]
        x, y, c, s = px[i], py[i], cos_h[i], sin_h[i]
        ahead, behind = np.inf, np.inf
        for j in range(len(px)):
            if j == i or not present[j]:
                continue
            dx, dy = px[j] - x, py[j] - y
            along = c * dx + s * dy
            if not abs(along) <= reach or along == 0.0:
                continue
            gap = abs(along) - half_length[i] - half_length[j]
            member = _member(j, lane_a[m], lane_b[m], lane, goal) and (gap > 0.0 or not overlap)
            if not member and overlap:
                width = half_width[i] + half_width[j]
                member = dx * dx + dy * dy - along * along < width * width
            if not member:
                continue
            if along > 0.0 and along < ahead:
                ahead, leader[m], leader_gap[m] = along, j, gap
            elif along < 0.0 and -along < behind:
                behind, follower[m], follower_gap[m] = -along, j, gap
    return leader, leader_gap, follower, follower_gap


@_jit
def idm_speed_goals(chosen, columns, desired, min_desired, px, py, cos_h, sin_h, vx, vy, present, lanes, goal,
                    half_length, half_width, reach, idm, horizon):
    """The speed goals (m/s) of one frame of the ``idm`` background for the driven bodies ``chosen`` (M,): with
    u = v·d each body's longitudinal speed and a its IDM acceleration behind its leader (``lane_neighbours`` in its
    own lane or lane goal, car following), max(u + a·horizon, 0) — ``envs.idm`` states the IDM, and these are the
    values of its numpy functions (``Traffic.of``, ``Traffic.accelerations``), bit for bit.

    Args:
        chosen: (M,) int64 columns.  columns, desired: (C,) the background's columns and their desired speeds (m/s);
            every other body's desired speed is max(u, min_desired).
        px, py, cos_h, sin_h, vx, vy: (N,) positions (m), heading cos/sin, velocities (m/s).  present: (N,) bool.
        lanes: (N, L) bool lane containment.  goal: (N,) int64 lane goal index (−1: none).
        half_length, half_width: (N,) m.  reach: the neighbour search's reach (m).  idm: the IDM's parameters
            (``idm_acceleration``).  horizon: s, the speed controller's horizon the acceleration is applied over.
    """
    speed, v0, lane = traffic(columns, desired, min_desired, vx, vy, cos_h, sin_h, lanes)
    leader, gap, _, _ = lane_neighbours(chosen, lane[chosen], goal[chosen], True, px, py, cos_h, sin_h, present, lane,
                                        goal, half_length, half_width, reach)
    goals = np.empty(len(chosen))
    for m in range(len(chosen)):
        i = chosen[m]
        goals[m] = _maximum(speed[i] + follow(i, leader[m], gap[m], speed, v0, idm) * horizon, 0.0)
    return goals


@_jit
def traffic(columns, desired, min_desired, vx, vy, cos_h, sin_h, lanes):
    """``envs.idm.Traffic.of``'s per-body speeds u = v·d (m/s), desired speeds (``idm_speed_goals``' Args) and lane
    index containing the centre (−1: none): (speed, v0, lane), each (N,)."""
    count = len(vx)
    speed, v0, lane = np.empty(count), np.empty(count), np.full(count, -1, np.int64)
    for j in range(count):
        speed[j] = vx[j] * cos_h[j] + vy[j] * sin_h[j]
        v0[j] = _maximum(speed[j], min_desired)
        for k in range(lanes.shape[1]):
            if lanes[j, k]:
                lane[j] = k
                break
    for k in range(len(columns)):
        v0[columns[k]] = desired[k]
    return speed, v0, lane


@_jit
def idm_acceleration(speed, desired, gap, approach, idm):
    """``envs.idm.idm_acceleration`` of one body (m/s²) with ``idm`` = (time headway T s, max accel a m/s²,
    2·sqrt(a·b) m/s², standstill s0 m, exponent δ, min gap m)."""
    time_headway, max_accel, scale, standstill, exponent, min_gap = idm
    v = _maximum(speed, 0.0)
    wanted = standstill + _maximum(v * time_headway + v * approach / scale, 0.0)
    ratio = wanted / _maximum(gap, min_gap)
    return max_accel * (1.0 - (v / desired) ** exponent - ratio * ratio)


@_jit
def follow(i, leader, gap, speed, v0, idm):
    """``envs.idm.Traffic.follow`` of body i behind ``leader`` (−1: none) at bumper gap ``gap`` (m): m/s², with
    speeds u (N,) and desired speeds ``v0`` (N,) m/s."""
    lead, bumper = (speed[leader], gap) if leader >= 0 else (speed[i], np.inf)
    return idm_acceleration(speed[i], v0[i], bumper, speed[i] - lead, idm)


@_jit
def mobil_lane_changes(chosen, targets, speed, v0, lane, px, py, cos_h, sin_h, present, goal, half_length,
                       half_width, reach, idm, politeness, threshold, safe_decel):
    """``envs.idm.lane_changes`` (MOBIL, ``envs.idm`` module docstring) of the bodies ``chosen`` (M,) in their lanes
    ``lane[chosen]`` with candidate lanes ``targets`` (T, M) (−1: none; in order of preference): (M,) the lane index
    to change to, −1 to stay. speed, v0, lane: ``traffic``; idm: as ``idm_acceleration``; politeness p,
    threshold Δa_th (m/s²), safe_decel b_safe (m/s²)."""
    count = len(chosen)
    none = np.full(count, -1, np.int64)
    leader, leader_gap, old, old_gap = lane_neighbours(chosen, lane[chosen], none, False, px, py, cos_h, sin_h,
                                                       present, lane, goal, half_length, half_width, reach)
    mine, old_gain = np.empty(count), np.zeros(count)
    for m in range(count):
        i = chosen[m]
        mine[m] = follow(i, leader[m], leader_gap[m], speed, v0, idm)
        if old[m] >= 0:
            then = follow(old[m], leader[m], old_gap[m] + 2.0 * half_length[i] + leader_gap[m], speed, v0, idm)
            old_gain[m] = then - follow(old[m], i, old_gap[m], speed, v0, idm)
    best, changes = np.full(count, -np.inf), none.copy()
    for t in range(targets.shape[0]):
        target = targets[t]
        ahead, ahead_gap, new, new_gap = lane_neighbours(chosen, target, none, False, px, py, cos_h, sin_h, present,
                                                         lane, goal, half_length, half_width, reach)
        for m in range(count):
            i = chosen[m]
            gain = follow(i, ahead[m], ahead_gap[m], speed, v0, idm) - mine[m]
            behind = new[m] if new[m] >= 0 else 0
            new_then = follow(behind, i, new_gap[m], speed, v0, idm)
            new_now = follow(behind, ahead[m], new_gap[m] + 2.0 * half_length[i] + ahead_gap[m], speed, v0, idm)
            incentive = gain + politeness * ((new_then - new_now if new[m] >= 0 else 0.0) + old_gain[m])
            safe = (new[m] < 0 or new_then >= -safe_decel) and new_gap[m] > 0.0 and ahead_gap[m] > 0.0
            if target[m] >= 0 and safe and incentive > threshold and incentive > best[m]:
                best[m], changes[m] = incentive, target[m]
    return changes


@_jit
def unsafe_lane_changes(chosen, speed, v0, lane, px, py, cos_h, sin_h, present, goal, half_length, half_width,
                        reach, idm, safe_decel):
    """``envs.idm.unsafe_changes``: (M,) bool, the bodies ``chosen`` changing to their lane goal for which that
    lane's rear condition fails (the new follower would brake harder than b_safe, or a gap is not positive)."""
    count = len(chosen)
    _, ahead_gap, behind, behind_gap = lane_neighbours(chosen, goal[chosen], np.full(count, -1, np.int64), False, px,
                                                       py, cos_h, sin_h, present, lane, goal, half_length, half_width,
                                                       reach)
    unsafe = np.empty(count, np.bool_)
    for m in range(count):
        braking = follow(behind[m] if behind[m] >= 0 else 0, chosen[m], behind_gap[m], speed, v0, idm)
        unsafe[m] = (behind[m] >= 0 and braking < -safe_decel) or not behind_gap[m] > 0.0 \
            or not ahead_gap[m] > 0.0
    return unsafe
