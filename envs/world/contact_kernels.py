"""The contact of one pair of boxes as a compiled kernel: ``contacts.pair_contact_forces`` for a single pair (A, O),
with the same operations in the same order (``tests/envs/world/test_fused.py`` checks it against the numpy
functions), for the fused World step (``fused``). The module docstring of ``contacts`` states the rules.
"""

from __future__ import annotations

import numpy as np

from .jit import kernel


@kernel
def _corners(px, py, c, s, hl, hw):
    """``contacts.box_corners`` of one box: (x, y), each (4,) m."""
    x, y = np.empty(4), np.empty(4)
    lx = (hl, -hl, -hl, hl)
    ly = (hw, hw, -hw, -hw)
    for k in range(4):
        x[k] = px + c * lx[k] - s * ly[k]
        y[k] = py + s * lx[k] + c * ly[k]
    return x, y


@kernel
def _local_overlap(ax, ay, a_cos, a_sin, a_hl, a_hw, bx, by):
    """Condition (3) of ``contacts``: B's corners (4,) in A's frame have a bounding box overlapping A's extent."""
    lx, ly = np.empty(4), np.empty(4)
    for k in range(4):
        dx, dy = bx[k] - ax, by[k] - ay
        lx[k] = a_cos * dx + a_sin * dy
        ly[k] = -a_sin * dx + a_cos * dy
    return lx.min() <= a_hl and lx.max() >= -a_hl and ly.min() <= a_hw and ly.max() >= -a_hw


@kernel
def _boxes_overlap(a, o, a_x, a_y, o_x, o_y):
    """``contacts.boxes_overlap`` of boxes a, o = (px, py, cos, sin, hl, hw) with corners (a_x, a_y), (o_x, o_y)."""
    near = np.hypot(a[0] - o[0], a[1] - o[1]) <= np.hypot(a[4], a[5]) + np.hypot(o[4], o[5])
    world = a_x.min() <= o_x.max() and o_x.min() <= a_x.max() and a_y.min() <= o_y.max() and o_y.min() <= a_y.max()
    return (near and world and _local_overlap(a[0], a[1], a[2], a[3], a[4], a[5], o_x, o_y)
            and _local_overlap(o[0], o[1], o[2], o[3], o[4], o[5], a_x, a_y))


@kernel
def _map_onto_box(px, py, corners_x, corners_y, exact):
    """``contacts.map_onto_box`` of one point onto one box: the nearest edge point (x, y) m."""
    best_x = best_y = best_d2 = 0.0
    for k in range(4):
        sx, sy = corners_x[k], corners_y[k]
        ex, ey = (corners_x[(k + 1) % 4], corners_y[(k + 1) % 4]) if k < 3 or exact else (0.0, 0.0)
        edge_x, edge_y = ex - sx, ey - sy
        length = np.hypot(edge_x, edge_y)
        safe = length if length > 0.0 else 1.0
        ux, uy = edge_x / safe, edge_y / safe
        t = (px - sx) * ux + (py - sy) * uy
        on_edge = t >= 0.0 and t <= length
        cx, cy = (sx + t * ux, sy + t * uy) if on_edge else (sx, sy)
        d2 = (cx - px) * (cx - px) + (cy - py) * (cy - py)
        if k == 0 or d2 < best_d2:
            best_x, best_y, best_d2 = cx, cy, d2
    return best_x, best_y


@kernel
def _corner_contact(a, o, a_x, a_y, o_x, o_y, exact):
    """``contacts.contact`` of one colliding pair: (q_x, q_y, n_x, n_y)."""
    best_cx = best_cy = best_mx = best_my = best_depth = 0.0
    best_in = False
    for candidate in range(8):
        k = candidate % 4
        if candidate < 4:                                   # A's corners mapped onto B
            px, py, centre_x, centre_y = a_x[k], a_y[k], o[0], o[1]
            mx, my = _map_onto_box(px, py, o_x, o_y, exact)
            corner_x, corner_y = px, py
        else:                                               # B's corners mapped onto A
            px, py, centre_x, centre_y = o_x[k], o_y[k], a[0], a[1]
            mx, my = _map_onto_box(px, py, a_x, a_y, exact)
            corner_x, corner_y = (px, py) if exact else (a_x[k], a_y[k])
        inside = np.hypot(centre_x - px, centre_y - py) <= np.hypot(centre_x - mx, centre_y - my)
        depth = np.hypot(corner_x - mx, corner_y - my)
        take = candidate == 0 or ((inside and depth > best_depth) if best_in else (inside or depth < best_depth))
        if take:
            best_cx, best_cy, best_mx, best_my, best_in, best_depth = corner_x, corner_y, mx, my, inside, depth
    dx, dy = best_cx - best_mx, best_cy - best_my
    norm = np.hypot(dx, dy)
    if norm > 0.0:
        return best_mx, best_my, dx / norm, dy / norm
    return best_mx, best_my, 0.0, 0.0


@kernel
def _axis_overlaps(a, o):
    """``contacts.axis_overlaps`` of one pair: (overlap, centre, axes_x, axes_y), each (4,)."""
    axes_x = np.array((a[2], -a[3], o[2], -o[3]))
    axes_y = np.array((a[3], a[2], o[3], o[2]))
    dx, dy = o[0] - a[0], o[1] - a[1]
    overlap, centre = np.empty(4), np.empty(4)
    for k in range(4):
        ax, ay = axes_x[k], axes_y[k]
        radius_a = a[4] * abs(a[2] * ax + a[3] * ay) + a[5] * abs(-a[3] * ax + a[2] * ay)
        radius_o = o[4] * abs(o[2] * ax + o[3] * ay) + o[5] * abs(-o[3] * ax + o[2] * ay)
        centre[k] = dx * ax + dy * ay
        overlap[k] = radius_a + radius_o - abs(centre[k])
    return overlap, centre, axes_x, axes_y


@kernel
def _penetration_contact(a_x, a_y, o_x, o_y, overlap, centre, axes_x, axes_y):
    """``contacts.penetration_contact`` of one colliding pair: (q_x, q_y, n_x, n_y)."""
    best = np.argmin(overlap)
    sign = 1.0 if centre[best] >= 0.0 else -1.0
    nx, ny = sign * axes_x[best], sign * axes_y[best]
    if best < 2:
        k = np.argmin(o_x * nx + o_y * ny)
        return o_x[k], o_y[k], nx, ny
    k = np.argmax(a_x * nx + a_y * ny)
    return a_x[k], a_y[k], nx, ny


@kernel
def pair_contact(a, o, a_vx, a_vy, o_vx, o_vy, a_mass, o_mass, dt, exact, penetration):
    """``contacts.pair_contact_forces`` of one candidate pair (conditions 1 and 2 hold) on body A from O.

    Args: a, o: (px, py, cos θ, sin θ, half length, half width) tuples (m); the velocities (m/s) and masses (kg);
    dt (s); exact, penetration: the contact geometry and model (``penetration``: "penetration", else "corner").
    Returns (hit, F_x, F_y, τ, at_fault): whether the boxes overlap and, if they do, the force (N), torque (N·m)
    and whether A drove into O.
    """
    a_x, a_y = _corners(a[0], a[1], a[2], a[3], a[4], a[5])
    o_x, o_y = _corners(o[0], o[1], o[2], o[3], o[4], o[5])
    if penetration:
        overlap, centre, axes_x, axes_y = _axis_overlaps(a, o)
        if not overlap.min() >= 0.0:
            return False, 0.0, 0.0, 0.0, False
        qx, qy, nx, ny = _penetration_contact(a_x, a_y, o_x, o_y, overlap, centre, axes_x, axes_y)
    else:
        if not _boxes_overlap(a, o, a_x, a_y, o_x, o_y):
            return False, 0.0, 0.0, 0.0, False
        qx, qy, nx, ny = _corner_contact(a, o, a_x, a_y, o_x, o_y, exact)
    vin = nx * a_vx + ny * a_vy
    vjn = nx * o_vx + ny * o_vy
    common = (a_mass * vin + o_mass * vjn) / (a_mass + o_mass)
    magnitude = a_mass * (common - vin) / dt
    fx, fy = nx * magnitude, ny * magnitude
    tau = (qx - a[0]) * fy - (qy - a[1]) * fx
    towards = 1.0 if nx * (o[0] - a[0]) + ny * (o[1] - a[1]) >= 0.0 else -1.0
    closing = towards * (nx * (a_vx - o_vx) + ny * (a_vy - o_vy)) > 0.0
    return True, fx, fy, tau, closing and towards * (nx * (a_vx + o_vx) + ny * (a_vy + o_vy)) > 0.0
