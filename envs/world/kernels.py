"""Numba kernels of the hot loops of a World step and an environment observation: the equations of ``controller``,
``dynamics`` and ``contacts``, the straight-band lanes of ``lanes`` and the neighbour search of ``observations``,
each one loop over the simulated (world, body) entries, the body pairs or the points, where numpy's per-call
overhead on arrays of ~50 elements dominated.

Every kernel gives the values of the numpy formulas it replaces bit for bit (``tests/envs/world/test_kernels.py``;
the numpy functions of ``controller``, ``dynamics`` and ``contacts`` stay the readable statement of the equations
and the tests' reference): float64 throughout, the same operations in the same order, no fast-math (so no fused
multiply-add or reassociation), IEEE division (``error_model="numpy"``: x/0 = ±∞, 0/0 = NaN, no exception), and
``_maximum`` / ``_minimum`` with numpy's NaN propagation and tie rule. ``fused`` chains them into the one-call World
step; called by parts (``Stepping._step_by_parts``), trigonometry and the lane map stay in numpy between them.

The kernels are compiled on first use and cached (``jit.kernel``: a cold cache costs seconds once, a warm one well
under a second per process); their arguments are scalars where they can be (an array argument costs reference
counting on every call, ~50 ns).
"""

from __future__ import annotations

import numpy as np

from .jit import kernel


@kernel
def _maximum(a, b):
    """np.maximum of two floats: NaN if either is NaN, else the larger (b when they are equal)."""
    if a != a:
        return a
    return a if a > b else b


@kernel
def _minimum(a, b):
    """np.minimum of two floats: NaN if either is NaN, else the smaller (b when they are equal)."""
    if a != a:
        return a
    return a if a < b else b


@kernel
def _guarded_ratio(numerator, denominator):
    """``dynamics.guarded_ratio`` of two floats: IEEE numerator / denominator, but 0 for 0/0."""
    if denominator == 0.0 and numerator == 0.0:
        return 0.0
    return numerator / denominator


@kernel
def motor_torques(worlds, bodies, vx, vy, cos_h, sin_h, env_fx, env_fy, speed_goal, speed_goal_frame, min_torque,
                  mass, wheel_radius, frame, frame_ms, max_torque, horizon_min):
    """``controller.motor_torque`` of the entries (worlds[m], bodies[m]): (M,) torques T (N·m).

    Args:
        worlds, bodies: (M,) int64 entry indices.
        vx, vy, cos_h, sin_h, env_fx, env_fy, speed_goal, speed_goal_frame, min_torque: (B, N) velocity (m/s),
            heading cos/sin, F_env (N), v_g (m/s), t_vg (frame), T_min (N·m).
        mass, wheel_radius: (N,) kg, m.  frame: current frame.  frame_ms: ms per frame.
        max_torque: T_max (N·m).  horizon_min: the 1 s floor of the speed horizon.
    The longitudinal speed is u = v_x cos θ + v_y sin θ and the fed-forward force d·F_env = cos θ F_x + sin θ F_y.
    """
    torque = np.empty(len(worlds))
    for m in range(len(worlds)):
        b, n = worlds[m], bodies[m]
        c, s = cos_h[b, n], sin_h[b, n]
        u = vx[b, n] * c + vy[b, n] * s
        env_along = c * env_fx[b, n] + s * env_fy[b, n]
        horizon = _maximum((speed_goal_frame[b, n] - frame) * frame_ms / 1000.0, horizon_min)
        required = mass[n] * ((speed_goal[b, n] - u) / horizon) - env_along
        torque[m] = _minimum(_maximum(required * wheel_radius[n], min_torque[b, n]), max_torque)
    return torque


@kernel
def look_ahead(worlds, bodies, px, py, vx, vy, lane_goal_frame, frame, frame_ms, horizon_min):
    """The lane controller's look-ahead of the entries (``controller.steering_angle``): (P_x, P_y, e_x, e_y),
    each (M,) m, with e = v·h_δ and P = p + e.

    Args: worlds, bodies (M,) entries; px, py, vx, vy, lane_goal_frame (B, N) position (m), velocity (m/s),
    t_Lg (frame); frame, frame_ms as ``motor_torques``; horizon_min: the 5 s floor of the steering horizon.
    """
    count = len(worlds)
    point_x, point_y, reach_x, reach_y = np.empty(count), np.empty(count), np.empty(count), np.empty(count)
    for m in range(count):
        b, n = worlds[m], bodies[m]
        horizon = _maximum((lane_goal_frame[b, n] - frame) * frame_ms / 1000.0, horizon_min)
        ex = vx[b, n] * horizon
        ey = vy[b, n] * horizon
        point_x[m], point_y[m] = px[b, n] + ex, py[b, n] + ey
        reach_x[m], reach_y[m] = ex, ey
    return point_x, point_y, reach_x, reach_y


@kernel
def steering(worlds, bodies, px, py, reach_x, reach_y, target_x, target_y, gain, max_steer):
    """Steering angle δ (rad) and term φ of the entries (``controller.steering_angle``), each (M,): g = P* − p,
    φ = cross(e, g)/(e·g) (0 for 0/0), δ = clip(gain·φ, ±max_steer).

    Args: worlds, bodies (M,) entries; px, py (B, N) positions (m); reach_x, reach_y (M,) e (m) and
    target_x, target_y (M,) P* (m), the look-ahead point mapped onto the goal lane.
    """
    count = len(worlds)
    steer, phi = np.empty(count), np.empty(count)
    for m in range(count):
        b, n = worlds[m], bodies[m]
        ex, ey = reach_x[m], reach_y[m]
        gx = target_x[m] - px[b, n]
        gy = target_y[m] - py[b, n]
        term = _guarded_ratio(ex * gy - ey * gx, ex * gx + ey * gy)
        phi[m] = term
        steer[m] = _minimum(_maximum(gain * term, -max_steer), max_steer)
    return steer, phi


@kernel
def _fwd_car_forces(c, s, vx, vy, yaw_rate, torque, steer, cos_s, sin_s, axle, wheel_radius, cornering, max_slip):
    """``dynamics.fwd_car_forces`` of one body: (F_x, F_y) N and τ_tyre N·m."""
    speed_abs = abs(vx * c + vy * s)
    lateral = c * vy - s * vx
    front = steer - _guarded_ratio(lateral + axle * yaw_rate, speed_abs)
    rear = -_guarded_ratio(lateral - axle * yaw_rate, speed_abs)
    alpha_front = _maximum(_minimum(front, max_slip), -max_slip)
    alpha_rear = _maximum(_minimum(rear, max_slip), -max_slip)
    drive = torque / wheel_radius
    side_front = cornering * alpha_front
    side_rear = cornering * alpha_rear
    front_x = drive * cos_s - side_front * sin_s
    front_y = drive * sin_s + side_front * cos_s
    tyre_torque = axle * front_y - axle * side_rear
    body_y = front_y + side_rear
    return c * front_x - s * body_y, s * front_x + c * body_y, tyre_torque


@kernel
def advance(worlds, bodies, px, py, vx, vy, heading, yaw_rate, cos_h, sin_h, env_fx, env_fy, env_torque,
            sim_start, torque, steer, phi, cos_s, sin_s, axle, wheel_radius, cornering, max_slip, mass, inertia,
            recorded_accelerations, frame, dt, ax_out, ay_out, yaw_accel_out, torque_out, steer_out, phi_out):
    """One step of the entries, written in place: FWD bicycle forces (``dynamics.fwd_car_forces``), accelerations
    (``dynamics.accelerations``; in a body's first simulated step, sim_start = frame, the recorded ones, with T
    and δ stored as NaN) and the integration (``dynamics.integrate``).

    Args:
        worlds, bodies: (M,) int64 entry indices.
        px, py, vx, vy, heading, yaw_rate: (B, N) kinematics at the frame (m, m/s, rad, rad/s), overwritten at the
            entries with those at frame + 1.  cos_h, sin_h: (B, N) heading cos/sin.
        env_fx, env_fy, env_torque: (B, N) F_env (N), τ_env (N·m).  sim_start: (B, N) int64 first simulated frame.
        torque, steer, phi, cos_s, sin_s: (M,) motor torque T (N·m), steering angle δ (rad), steering term φ and
            cos/sin δ.
        axle, wheel_radius, cornering, max_slip, mass, inertia: (N,) L_a (m), r_w (m), C (N/rad), α_max (rad),
            kg, I (kg·m²).
        recorded_accelerations: (3, N) recorded a_x, a_y (m/s²), α (rad/s²) at the frame (read in first steps).
        frame: current frame.  dt: step (s).
        ax_out, ay_out, yaw_accel_out, torque_out, steer_out, phi_out: (B, N), written at the entries: the
            accelerations applied (m/s², rad/s²), T (N·m), δ (rad) and φ.
    """
    for m in range(len(worlds)):
        b, n = worlds[m], bodies[m]
        c, s = cos_h[b, n], sin_h[b, n]
        velocity_x, velocity_y, omega = vx[b, n], vy[b, n], yaw_rate[b, n]
        if sim_start[b, n] == frame:
            ax, ay, alpha = (recorded_accelerations[0, n], recorded_accelerations[1, n],
                             recorded_accelerations[2, n])
            torque_out[b, n] = steer_out[b, n] = np.nan
        else:
            tyre_x, tyre_y, tyre_torque = _fwd_car_forces(c, s, velocity_x, velocity_y, omega, torque[m], steer[m],
                                                          cos_s[m], sin_s[m], axle[n], wheel_radius[n],
                                                          cornering[n], max_slip[n])
            ax = (env_fx[b, n] + tyre_x) / mass[n]
            ay = (env_fy[b, n] + tyre_y) / mass[n]
            alpha = (env_torque[b, n] + tyre_torque) / inertia[n]
            torque_out[b, n], steer_out[b, n] = torque[m], steer[m]
        ax_out[b, n], ay_out[b, n], yaw_accel_out[b, n], phi_out[b, n] = ax, ay, alpha, phi[m]
        new_vx = velocity_x + ax * dt
        new_vy = velocity_y + ay * dt
        new_yaw_rate = omega + alpha * dt
        vx[b, n], vy[b, n], yaw_rate[b, n] = new_vx, new_vy, new_yaw_rate
        px[b, n] = px[b, n] + new_vx * dt
        py[b, n] = py[b, n] + new_vy * dt
        heading[b, n] = heading[b, n] + new_yaw_rate * dt


@kernel
def _headway_term(dx, dy, distance2, c, s, width2, valid, cap):
    """One pair's term of ``contacts.distance_headway``: min(s, cap) − cap where j is ahead of i (s = d_i·Δ > 0 and
    |Δ|² < s² + width2) and the pair is ``valid``, else 0 (NaN stays NaN)."""
    along = c * dx + s * dy
    ahead = (along > 0.0) & (distance2 < along * along + width2) & valid
    return (_minimum(along, cap) - cap) * (1.0 if ahead else 0.0)


@kernel
def _bounds_near(dx, dy, c_i, s_i, hl_i, hw_i, c_j, s_j, hl_j, hw_j, slack):
    """Contact test condition (2) of bodies i, j with centre offset (dx, dy) = p_j − p_i: ``contacts.bounds_near``
    of their ``contacts.world_extents`` (i's first), widened by ``slack`` (m)."""
    a_i, b_i, a_j, b_j = abs(c_i), abs(s_i), abs(c_j), abs(s_j)
    near_x = abs(dx) <= hl_i * a_i + hw_i * b_i + (hl_j * a_j + hw_j * b_j) + slack
    return near_x and abs(dy) <= hl_i * b_i + hw_i * a_i + (hl_j * b_j + hw_j * a_j) + slack


@kernel
def _contact_candidate(dx, dy, reach2, c_i, s_i, hl_i, hw_i, c_j, s_j, hl_j, hw_j, slack):
    """Contact test conditions (1) and (2) of bodies i, j (heading cos/sin, half length / width m) with centre offset
    (dx, dy) = p_j − p_i (m): |Δ|² ≤ reach2, the squared sum of their half diagonals (m²), and ``_bounds_near``."""
    return dx * dx + dy * dy <= reach2 and _bounds_near(dx, dy, c_i, s_i, hl_i, hw_i, c_j, s_j, hl_j, hw_j, slack)


@kernel
def _with_room(array, needed):
    """``array`` (1-D int64) if it holds ``needed`` elements, else a copy at least twice as long (the rest
    uninitialised). The pair kernels make room before each inner loop: reassigning an array inside the loop would
    cost reference counting on every iteration."""
    if needed <= len(array):
        return array
    bigger = np.empty(max(2 * len(array), needed), np.int64)
    for k in range(len(array)):
        bigger[k] = array[k]
    return bigger


@kernel
def headways_and_contact_pairs(px, py, cos_h, sin_h, present, moving, half_length, half_width, half_width_sum2,
                               reach2, cap, slack):
    """Distance headway of every body (``contacts.distance_headway`` over every pair of present bodies) and the
    candidate contact pairs of ``contacts.collision_forces``, over all body pairs of every world.

    Args:
        px, py, cos_h, sin_h: (B, N) positions (m) and heading cos/sin.
        present: (B, N) bool, the body exists (headway pairs need both present).
        moving: (B, N) bool, present with a known velocity (contact pairs need both moving).
        half_length, half_width: (N,) m.
        half_width_sum2, reach2: (N, N) symmetric (w_i/2 + w_j/2)² and squared sums of half diagonals (m²).
        cap: the headway cap (m).  slack: widening (m) of the world-bounds test.
    Returns (headway, b, i, j): (B, N) headways (m; min(cap, min_j DH_ij)) and (P,) int64 index arrays of the
    ordered pairs (i, j ≠ i, both moving) that pass contact test conditions (1) — centre distance at most the sum
    of the half diagonals — and (2) — world-axis bounds overlapping, widened by ``slack`` — by world, then i, then j
    (so that contact forces summed per body add up in the order of j, as numpy's ``np.add.at`` over the pairs of
    ``np.nonzero`` would).
    """
    worlds, bodies = px.shape
    headway = np.empty((worlds, bodies))
    pair_b, pair_i, pair_j = np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64)
    count = 0
    for b in range(worlds):
        for i in range(bodies):
            x, y, c, s, hl, hw = px[b, i], py[b, i], cos_h[b, i], sin_h[b, i], half_length[i], half_width[i]
            here, linked = present[b, i], moving[b, i]
            pair_b, pair_i, pair_j = (_with_room(pair_b, count + bodies), _with_room(pair_i, count + bodies),
                                      _with_room(pair_j, count + bodies))
            best = np.inf
            for j in range(bodies):
                dx = px[b, j] - x
                dy = py[b, j] - y
                distance2 = dx * dx + dy * dy
                best = _minimum(best, _headway_term(dx, dy, distance2, c, s, half_width_sum2[i, j],
                                                    here & present[b, j], cap))
                if linked and moving[b, j] and j != i and _contact_candidate(
                        dx, dy, reach2[i, j], c, s, hl, hw, cos_h[b, j], sin_h[b, j], half_length[j], half_width[j],
                        slack):
                    pair_b[count], pair_i[count], pair_j[count] = b, i, j
                    count += 1
            headway[b, i] = best + cap
    return headway, pair_b[:count], pair_i[:count], pair_j[:count]


@kernel
def entry_contact_pairs(px, py, cos_h, sin_h, moving, worlds, bodies, half_length, half_width, reach2, slack):
    """Candidate contact pairs of the entries (worlds[m], bodies[m]) with the other bodies j of their world
    (``environment.entry_forces``): (m, j), (P,) int64 each, by entry, then j — both moving, contact test conditions
    (1) and (2) as ``headways_and_contact_pairs``.

    Args: px, py, cos_h, sin_h (B, N) positions (m), heading cos/sin; moving (B, N) bool; worlds, bodies (M,)
    entries; half_length, half_width (N,) m; reach2 (N, N) squared sums of half diagonals (m²); slack (m).
    """
    entry, other = np.empty(0, np.int64), np.empty(0, np.int64)
    count = 0
    for m in range(len(worlds)):
        b, i = worlds[m], bodies[m]
        if not moving[b, i]:
            continue
        x, y, c, s, hl, hw = px[b, i], py[b, i], cos_h[b, i], sin_h[b, i], half_length[i], half_width[i]
        entry, other = _with_room(entry, count + px.shape[1]), _with_room(other, count + px.shape[1])
        for j in range(px.shape[1]):
            if moving[b, j] and j != i and _contact_candidate(
                    px[b, j] - x, py[b, j] - y, reach2[i, j], c, s, hl, hw, cos_h[b, j], sin_h[b, j], half_length[j],
                    half_width[j], slack):
                entry[count], other[count] = m, j
                count += 1
    return entry[:count], other[:count]


@kernel
def replayed_contact_pairs(x, y, c, s, half_length, half_width, half_diagonal, mine, order, r_px, r_py, r_cos, r_sin,
                           r_moving, r_half_length, r_half_width, r_half_diagonal, window, slack):
    """Candidate contact pairs of entries with a World's replayed bodies (``environment.entry_forces``): (m, k),
    (P,) int64 each, by entry, then by the replayed bodies' x — for each entry with ``mine``, the replayed bodies
    whose x lies in the sweep window [x_m − window, x_m + window] that are moving and pass contact test conditions
    (1) and (2) as ``headways_and_contact_pairs``.

    Args:
        x, y, c, s, half_length, half_width, half_diagonal: (M,) the entries' positions (m), heading cos/sin and
            half length / width / diagonal (m).  mine: (M,) bool, the entry is moving.
        order: (K,) int64 a stable argsort of ``r_px``.
        r_px, r_py, r_cos, r_sin, r_moving, r_half_length, r_half_width, r_half_diagonal: (K,) the replayed bodies.
        window: half width of the sweep window (m).  slack: widening (m) of the world-bounds test.
    """
    entry, other = np.empty(0, np.int64), np.empty(0, np.int64)
    count = 0
    sorted_x = r_px[order]
    for m in range(len(x)):
        if not mine[m]:
            continue
        low, high = x[m] - window, x[m] + window
        entry, other = _with_room(entry, count + len(order)), _with_room(other, count + len(order))
        for t in range(np.searchsorted(sorted_x, low), len(order)):       # the first x >= low on
            k = order[t]
            if not r_px[k] <= high:
                break
            reach = half_diagonal[m] + r_half_diagonal[k]
            if r_moving[k] and _contact_candidate(
                    r_px[k] - x[m], r_py[k] - y[m], reach * reach, c[m], s[m], half_length[m], half_width[m],
                    r_cos[k], r_sin[k], r_half_length[k], r_half_width[k], slack):
                entry[count], other[count] = m, k
                count += 1
    return entry[:count], other[:count]


@kernel
def band_containment(x, y, x_lo, x_hi, y_lo, y_hi):
    """``lanes.LaneIndex.contains`` on straight bands: (L, M) bool, whether point (x[m], y[m]) (m) lies in lane l's
    rectangle [x_lo, x_hi] × [y_lo, y_hi] (bounds inclusive). x, y: (M,); the bounds (L,)."""
    inside = np.empty((len(x_lo), len(x)), dtype=np.bool_)
    for lane in range(len(x_lo)):
        for m in range(len(x)):
            inside[lane, m] = ((y[m] >= y_lo[lane]) & (y[m] <= y_hi[lane])
                               & (x[m] >= x_lo[lane]) & (x[m] <= x_hi[lane]))
    return inside


@kernel
def lane_transitions(old, new, left, right):
    """``lanes.LaneIndex.transitions``: (M,) int64 signed lane transitions between the containment sets ``old`` and
    ``new`` (L, M) bool: +1 if some new lane is the left neighbour of some old lane, −1 if a right neighbour, 0 if
    neither or both. left, right: (L,) int64 neighbour lane indices (−1 none)."""
    lanes, count = old.shape
    moved_left, moved_right = np.zeros(count, np.bool_), np.zeros(count, np.bool_)
    for lane in range(lanes):                  # lane by lane: the (L, M) arrays are read along their rows
        to_left, to_right = left[lane], right[lane]
        for m in range(count):
            if old[lane, m]:
                moved_left[m] |= to_left >= 0 and new[to_left, m]
                moved_right[m] |= to_right >= 0 and new[to_right, m]
    transition = np.zeros(count, dtype=np.int64)
    for m in range(count):
        transition[m] = (1 if moved_left[m] else 0) - (1 if moved_right[m] else 0)
    return transition


@kernel
def nearest_neighbours(px, py, present, columns, range2, take):
    """The ``take`` nearest present bodies within range of each of A bodies (``observations``): (nearest, seen),
    each (A, take): column indices ascending by squared centre distance (equal distances: lowest column first) and
    whether the entry is a neighbour (beyond a body's neighbours the column is 0, not seen).

    Args: px, py (N,) positions (m); present (N,) bool; columns (A,) int64 the bodies; range2 squared range (m²).
    A body's neighbours are the present bodies other than itself with |p_j − p_i|² ≤ range2.
    """
    count, bodies = len(columns), len(px)
    nearest = np.zeros((count, take), dtype=np.int64)
    seen = np.zeros((count, take), dtype=np.bool_)
    key = np.empty(bodies)
    for a in range(count):
        i = columns[a]
        for j in range(bodies):
            dx = px[j] - px[i]
            dy = py[j] - py[i]
            distance2 = dx * dx + dy * dy
            key[j] = distance2 if present[j] and j != i and distance2 <= range2 else np.inf
        for k in range(take):
            best = 0
            for j in range(1, bodies):
                if key[j] < key[best]:
                    best = j
            if key[best] == np.inf:
                break
            nearest[a, k], seen[a, k] = best, True
            key[best] = np.inf
    return nearest, seen


@kernel
def _safe_speed(gap, leader_speed, decel, reaction, standstill):
    """``controller.safe_speed`` of one leader (m/s)."""
    lead = leader_speed if leader_speed > 0.0 else 0.0
    room = gap - standstill
    if not room > 0.0:
        room = 0.0
    brake_time = decel * reaction
    return -brake_time + np.sqrt(brake_time * brake_time + lead * lead + 2.0 * decel * room)


@kernel
def gap_speed_limits(worlds, bodies, px, py, cos_h, sin_h, vx, vy, present, half_length, half_width, r_px, r_py,
                     r_vx, r_vy, r_half_length, r_half_width, reach, decel, reaction, standstill):
    """The gap keeping's speed limit min_j v_safe,j (m/s; +inf with no body ahead) of the entries
    (worlds[m], bodies[m]) behind the present bodies of their world and the replayed ones (``controller`` module
    docstring, "Gap keeping"): (M,).

    Args:
        worlds, bodies: (M,) int64 entry indices.
        px, py, cos_h, sin_h, vx, vy: (B, N) positions (m), heading cos/sin, velocities (m/s).
        present: (B, N) bool.  half_length, half_width: (N,) m.
        r_px, r_py, r_vx, r_vy, r_half_length, r_half_width: (K,) the replayed bodies present at the frame.
        reach: the largest centre distance s (m) of a body kept a gap to.  decel, reaction, standstill: b (m/s²),
            τ (s), s0 (m).
    """
    limit = np.full(len(worlds), np.inf)
    for m in range(len(worlds)):
        b, i = worlds[m], bodies[m]
        x, y, c, s, hl, hw = px[b, i], py[b, i], cos_h[b, i], sin_h[b, i], half_length[i], half_width[i]
        best = np.inf
        for j in range(px.shape[1]):
            if j == i or not present[b, j]:
                continue
            dx, dy = px[b, j] - x, py[b, j] - y
            along = c * dx + s * dy
            width = hw + half_width[j]
            if along > 0.0 and along <= reach and dx * dx + dy * dy < along * along + width * width:
                speed = _safe_speed(along - hl - half_length[j], vx[b, j] * c + vy[b, j] * s, decel, reaction,
                                    standstill)
                best = _minimum(speed, best)
        for k in range(len(r_px)):
            dx, dy = r_px[k] - x, r_py[k] - y
            along = c * dx + s * dy
            width = hw + r_half_width[k]
            if along > 0.0 and along <= reach and dx * dx + dy * dy < along * along + width * width:
                speed = _safe_speed(along - hl - r_half_length[k], r_vx[k] * c + r_vy[k] * s, decel, reaction,
                                    standstill)
                best = _minimum(speed, best)
        limit[m] = best
    return limit


@kernel
def load_recorded(real, ints, following_log, values, present, kinematics, kinematics_from, accelerations,
                  accelerations_from, controls, present_field, with_accelerations):
    """The entries (b, n) where ``following_log`` (B, N) take their recorded state, in place: the ``real`` (R, B, N)
    fields ``kinematics`` (and ``accelerations`` when ``with_accelerations``) from rows ``kinematics_from``
    (``accelerations_from``) of ``values`` (F, N), the ``controls`` fields NaN, and the ``ints`` (I, B, N) field
    ``present_field`` from ``present`` (N,) bool."""
    for b in range(following_log.shape[0]):
        for n in range(following_log.shape[1]):
            if not following_log[b, n]:
                continue
            for m in range(len(kinematics)):
                real[kinematics[m], b, n] = values[kinematics_from[m], n]
            if with_accelerations:
                for m in range(len(accelerations)):
                    real[accelerations[m], b, n] = values[accelerations_from[m], n]
            for m in range(len(controls)):
                real[controls[m], b, n] = np.nan
            ints[present_field, b, n] = 1 if present[n] else 0


@kernel
def accumulate_outcomes(real, ints, transition, frame, last_lt, cum_lt, outcome_start, fx, fy, fault_force,
                        max_force, max_fault_force):
    """The outcome accumulators at ``frame`` (in place): ``ints[last_lt]`` = ``transition`` (B, N) everywhere; from
    the outcome start on (``ints[outcome_start]`` ≤ frame) ``ints[cum_lt]`` adds it, and after it (<) the maxima
    ``real[max_force]`` of |(fx, fy)| and ``real[max_fault_force]`` of ``real[fault_force]`` (numpy's NaN rule)."""
    for b in range(transition.shape[0]):
        for n in range(transition.shape[1]):
            t = transition[b, n]
            ints[last_lt, b, n] = t
            start = ints[outcome_start, b, n]
            if frame >= start:
                ints[cum_lt, b, n] += t
            if frame > start:
                force = np.hypot(real[fx, b, n], real[fy, b, n])
                real[max_force, b, n] = _maximum(real[max_force, b, n], force)
                real[max_fault_force, b, n] = _maximum(real[max_fault_force, b, n], real[fault_force, b, n])
