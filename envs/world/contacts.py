"""Oriented-box collisions, contact point and direction, the inelastic contact force, and distance headway
(docs/method.md, "Contacts" and "Headway"), vectorised over body pairs.

A body is a rectangle with centre p, half-length hl = l/2 along its heading θ and half-width hw = w/2 across it.
Its corners, in order, are ``p + R(θ)(hl, hw)``, ``p + R(θ)(−hl, hw)``, ``p + R(θ)(−hl, −hw)``, ``p + R(θ)(hl, −hw)``.

Collision test of A and B (all bounds inclusive): (1) |p_A − p_B| ≤ sum of the half diagonals, (2) the world-axis
bounding boxes of the rotated rectangles overlap, (3) B's corners expressed in A's frame have a bounding box that
overlaps A's extent [−hl_A, hl_A] × [−hw_A, hw_A], (4) the same with A and B swapped. (3)+(4) are a separating-axis
test on both rectangles' axes, i.e. an exact oriented-box overlap test; (1) doubles as the cheap pair prefilter.

Contact (only for colliding pairs). "Map P onto rectangle X": for each edge k from corner k to corner k+1 project
P on the edge's line; the candidate is the projection if its parameter lies in [0, edge length], else corner k;
keep the candidate nearest to P. P is *inside* X if |p_X − P| ≤ |p_X − mapped|. Selection: start with A's corner 0
mapped onto B; then A's corners 1..3 mapped onto B, then B's corners 0..3 mapped onto A; if the best so far is
inside, a candidate replaces it only if it is inside and deeper (|corner − mapped| larger); otherwise a candidate
replaces it if it is inside or closer. Contact point q = the best mapped point, direction n = (best corner − q)/|·|.
Exact geometry (default) closes the fourth edge with corner 0 and compares B's own corners in the second loop.
The reference has two defects here (docs/deviations.md, "Contacts"), reproduced with ``exact=False`` as far as possible:
its fourth edge ends at an out-of-bounds "corner 4" (memory after the array, in practice ≈ (0, 0) in world coordinates:
we use the world origin), and its second loop stores and compares A's corner k instead of B's corner k (while the
mapped point and the inside test are B's corner k's).

Inelastic contact force on body i from body j (perfectly inelastic exchange along n, realised within one step):

    v_i,n = n·v_i,  v_j,n = n·v_j,  v_c = (m_i v_i,n + m_j v_j,n)/(m_i + m_j),
    F_ij = n · m_i (v_c − v_i,n)/dt,   τ_ij = cross(q − p_i, F_ij)

(the sign of n does not matter; forces of 10⁵ N are normal in counterfactual crashes).

Fault (who drove into whom). With n oriented from i to j (n·(p_j − p_i) ≥ 0), body i is *at fault* for the contact
iff the two close in on each other, (v_i − v_j)·n > 0, and i's own motion carries it into the contact more than j's
carries j into it, (v_i + v_j)·n > 0. A rear-end collision is the follower's fault (the leader braking in front of
it is not at fault), a side-swipe that of the body moving sideways into the other; of two closing bodies exactly one
is at fault, unless (v_i + v_j)·n = 0 (neither), and bodies that already separate (one passing through the other)
are neither. ``max_fault_force`` of a World sums only the contacts a body is at fault for (with its drag), so that a
car rear-ended by a vehicle that does not react is not taken to have crashed.

Distance headway of i to j: Δ = p_j − p_i, s = d_i·Δ (d_i = heading unit vector of i); DH_ij = min(s, 100) if
s > 0 and |Δ|² < s² + (w_i/2 + w_j/2)² (lateral offset below the half-width sum), else 100; the body's headway is
min(100, min_j DH_ij). It is centre-to-centre and ignores j's heading.
"""

from __future__ import annotations

import numpy as np

#: Headway (m) when nothing is ahead, and the cap of every headway.
HEADWAY_CAP = 100.0


def box_corners(px, py, cos_h, sin_h, half_length, half_width):
    """Corners of rectangles: (corners_x, corners_y), each (..., 4), in the order of the module docstring."""
    lx = np.stack([half_length, -half_length, -half_length, half_length], axis=-1)
    ly = np.stack([half_width, half_width, -half_width, -half_width], axis=-1)
    c = cos_h[..., None]
    s = sin_h[..., None]
    return px[..., None] + c * lx - s * ly, py[..., None] + s * lx + c * ly


def _local_bounds_overlap(ax, ay, a_cos, a_sin, a_hl, a_hw, bx, by):
    """Condition (3): B's corners (P, 4) in A's frame have a bounding box overlapping A's extent."""
    dx = bx - ax[:, None]
    dy = by - ay[:, None]
    lx = a_cos[:, None] * dx + a_sin[:, None] * dy           # R(−θ_A)·(corner − p_A)
    ly = -a_sin[:, None] * dx + a_cos[:, None] * dy
    return ((lx.min(axis=1) <= a_hl) & (lx.max(axis=1) >= -a_hl)
            & (ly.min(axis=1) <= a_hw) & (ly.max(axis=1) >= -a_hw))


#: Slack (m) of the world-bounds prefilter, so that rounding never drops a pair the exact test would keep.
BOUNDS_SLACK = 1e-6


def world_extents(cos_h, sin_h, half_length, half_width):
    """Half extents (m) along world x and y of rotated rectangles: (e_x, e_y), broadcast shapes of the inputs."""
    c, s = np.abs(cos_h), np.abs(sin_h)
    return half_length * c + half_width * s, half_length * s + half_width * c


def bounds_near(dx, dy, a_extents, b_extents):
    """Condition (2) from the centre offsets and the half extents (``world_extents``) of both boxes, widened by
    ``BOUNDS_SLACK``: bool of the broadcast shape."""
    return ((np.abs(dx) <= a_extents[0] + b_extents[0] + BOUNDS_SLACK)
            & (np.abs(dy) <= a_extents[1] + b_extents[1] + BOUNDS_SLACK))


def _world_bounds_near(a_px, a_py, a_cos, a_sin, a_hl, a_hw, b_px, b_py, b_cos, b_sin, b_hl, b_hw):
    """Condition (2) from the centres and half extents, without corners, widened by ``BOUNDS_SLACK``: (P,) bool."""
    return bounds_near(a_px - b_px, a_py - b_py, world_extents(a_cos, a_sin, a_hl, a_hw),
                       world_extents(b_cos, b_sin, b_hl, b_hw))


def boxes_overlap(a_px, a_py, a_cos, a_sin, a_hl, a_hw, b_px, b_py, b_cos, b_sin, b_hl, b_hw):
    """Whether rectangles A and B overlap (boundaries touching count): (P,) bool for (P,) inputs (conditions 1–4)."""
    a_cx, a_cy = box_corners(a_px, a_py, a_cos, a_sin, a_hl, a_hw)
    b_cx, b_cy = box_corners(b_px, b_py, b_cos, b_sin, b_hl, b_hw)
    near = np.hypot(a_px - b_px, a_py - b_py) <= np.hypot(a_hl, a_hw) + np.hypot(b_hl, b_hw)
    world = ((a_cx.min(axis=1) <= b_cx.max(axis=1)) & (b_cx.min(axis=1) <= a_cx.max(axis=1))
             & (a_cy.min(axis=1) <= b_cy.max(axis=1)) & (b_cy.min(axis=1) <= a_cy.max(axis=1)))
    in_a = _local_bounds_overlap(a_px, a_py, a_cos, a_sin, a_hl, a_hw, b_cx, b_cy)
    in_b = _local_bounds_overlap(b_px, b_py, b_cos, b_sin, b_hl, b_hw, a_cx, a_cy)
    return near & world & in_a & in_b


def map_onto_box(px, py, corners_x, corners_y, exact: bool = True):
    """Nearest edge point of rectangles (P, 4 corners) to points (P,): the "map P onto X" rule of the module
    docstring. ``exact=False`` ends the fourth edge at the world origin (the reference's out-of-bounds corner)."""
    best_x = best_y = best_d2 = None
    for k in range(4):
        sx, sy = corners_x[:, k], corners_y[:, k]
        if k < 3 or exact:
            ex, ey = corners_x[:, (k + 1) % 4], corners_y[:, (k + 1) % 4]
        else:
            ex, ey = np.zeros_like(sx), np.zeros_like(sy)
        edge_x, edge_y = ex - sx, ey - sy
        length = np.hypot(edge_x, edge_y)
        safe = np.where(length > 0.0, length, 1.0)
        ux, uy = edge_x / safe, edge_y / safe
        t = (px - sx) * ux + (py - sy) * uy
        on_edge = (t >= 0.0) & (t <= length)
        cx = np.where(on_edge, sx + t * ux, sx)
        cy = np.where(on_edge, sy + t * uy, sy)
        d2 = (cx - px) ** 2 + (cy - py) ** 2
        if best_d2 is None:
            best_x, best_y, best_d2 = cx, cy, d2
        else:
            closer = d2 < best_d2
            best_x = np.where(closer, cx, best_x)
            best_y = np.where(closer, cy, best_y)
            best_d2 = np.where(closer, d2, best_d2)
    return best_x, best_y


def contact(a_px, a_py, a_cos, a_sin, a_hl, a_hw, b_px, b_py, b_cos, b_sin, b_hl, b_hw, *, exact: bool = True):
    """Contact point q and unit direction n of colliding rectangle pairs (P,): returns (q_x, q_y, n_x, n_y).

    See the module docstring for the selection rule and what ``exact=False`` (the reference's defects) changes.
    A degenerate contact (best corner exactly on the mapped point) gives n = (0, 0), i.e. no force.
    """
    a_cx, a_cy = box_corners(a_px, a_py, a_cos, a_sin, a_hl, a_hw)
    b_cx, b_cy = box_corners(b_px, b_py, b_cos, b_sin, b_hl, b_hw)
    candidates = []
    for k in range(4):                                   # A's corners mapped onto B
        mx, my = map_onto_box(a_cx[:, k], a_cy[:, k], b_cx, b_cy, exact)
        inside = np.hypot(b_px - a_cx[:, k], b_py - a_cy[:, k]) <= np.hypot(b_px - mx, b_py - my)
        candidates.append((a_cx[:, k], a_cy[:, k], mx, my, inside))
    for k in range(4):                                   # B's corners mapped onto A
        mx, my = map_onto_box(b_cx[:, k], b_cy[:, k], a_cx, a_cy, exact)
        inside = np.hypot(a_px - b_cx[:, k], a_py - b_cy[:, k]) <= np.hypot(a_px - mx, a_py - my)
        corner_x, corner_y = (b_cx[:, k], b_cy[:, k]) if exact else (a_cx[:, k], a_cy[:, k])
        candidates.append((corner_x, corner_y, mx, my, inside))
    best_cx, best_cy, best_mx, best_my, best_in = candidates[0]
    best_depth = np.hypot(best_cx - best_mx, best_cy - best_my)
    for corner_x, corner_y, mx, my, inside in candidates[1:]:
        depth = np.hypot(corner_x - mx, corner_y - my)
        take = np.where(best_in, inside & (depth > best_depth), inside | (depth < best_depth))
        best_cx = np.where(take, corner_x, best_cx)
        best_cy = np.where(take, corner_y, best_cy)
        best_mx = np.where(take, mx, best_mx)
        best_my = np.where(take, my, best_my)
        best_in = np.where(take, inside, best_in)
        best_depth = np.where(take, depth, best_depth)
    dx, dy = best_cx - best_mx, best_cy - best_my
    norm = np.hypot(dx, dy)
    safe = np.where(norm > 0.0, norm, 1.0)
    return best_mx, best_my, np.where(norm > 0.0, dx / safe, 0.0), np.where(norm > 0.0, dy / safe, 0.0)


def axis_overlaps(a_px, a_py, a_cos, a_sin, a_hl, a_hw, b_px, b_py, b_cos, b_sin, b_hl, b_hw):
    """Separating-axis overlaps of rectangle pairs (P,) on A's and B's length and width axes: (overlap, centre,
    axes_x, axes_y), each (P, 4): overlap = r_A + r_B − |Δ·n| (m; r the projected half extents, Δ = p_B − p_A),
    centre = Δ·n, and the axes n. The rectangles overlap (boundaries touching count) iff every overlap is ≥ 0 —
    the test of conditions 1–4, evaluated without corners."""
    axes_x = np.stack([a_cos, -a_sin, b_cos, -b_sin], axis=-1)         # (P, 4)
    axes_y = np.stack([a_sin, a_cos, b_sin, b_cos], axis=-1)
    dx, dy = (b_px - a_px)[:, None], (b_py - a_py)[:, None]

    def radius(cos_h, sin_h, hl, hw):
        along = np.abs(cos_h[:, None] * axes_x + sin_h[:, None] * axes_y)
        across = np.abs(-sin_h[:, None] * axes_x + cos_h[:, None] * axes_y)
        return hl[:, None] * along + hw[:, None] * across

    centre = dx * axes_x + dy * axes_y
    overlap = radius(a_cos, a_sin, a_hl, a_hw) + radius(b_cos, b_sin, b_hl, b_hw) - np.abs(centre)
    return overlap, centre, axes_x, axes_y


def penetration_contact(a_px, a_py, a_cos, a_sin, a_hl, a_hw, b_px, b_py, b_cos, b_sin, b_hl, b_hw, *,
                        overlaps=None):
    """Contact of colliding rectangle pairs (P,) by the axis of least penetration (not the reference's rule):
    returns (q_x, q_y, n_x, n_y). ``overlaps``: their ``axis_overlaps`` when already evaluated.

    Of the four separating-axis candidates (A's and B's length and width axes) n is the one with the smallest
    overlap r_A + r_B − |Δ·n| (Δ = p_B − p_A, r = projected half extents), oriented from A to B; q is the corner
    of the other box that penetrates deepest along n (B's corner with the least q·n when n is one of A's axes,
    A's corner with the largest q·n when it is one of B's). A rear-end or head-on crash so gets n along the
    vehicles' length whatever their widths, where the corner rule of ``contact`` picks the nearest side edge
    once the penetration exceeds the lateral margin between the boxes (then cars pass through each other, see the
    module docstring).
    """
    if overlaps is None:
        overlaps = axis_overlaps(a_px, a_py, a_cos, a_sin, a_hl, a_hw, b_px, b_py, b_cos, b_sin, b_hl, b_hw)
    overlap, centre, axes_x, axes_y = overlaps
    best = np.argmin(overlap, axis=-1)
    rows = np.arange(len(best))
    sign = np.where(centre[rows, best] >= 0.0, 1.0, -1.0)
    nx, ny = sign * axes_x[rows, best], sign * axes_y[rows, best]
    a_cx, a_cy = box_corners(a_px, a_py, a_cos, a_sin, a_hl, a_hw)
    b_cx, b_cy = box_corners(b_px, b_py, b_cos, b_sin, b_hl, b_hw)
    b_depth = np.argmin(b_cx * nx[:, None] + b_cy * ny[:, None], axis=-1)
    a_depth = np.argmax(a_cx * nx[:, None] + a_cy * ny[:, None], axis=-1)
    from_a = best < 2
    qx = np.where(from_a, b_cx[rows, b_depth], a_cx[rows, a_depth])
    qy = np.where(from_a, b_cy[rows, b_depth], a_cy[rows, a_depth])
    return qx, qy, nx, ny


#: Contact rules of ``collision_forces``: the reference's corner rule or least penetration.
CONTACT_MODELS = ("corner", "penetration")


def inelastic_contact_force(nx, ny, qx, qy, pix, piy, vix, viy, mi, vjx, vjy, mj, dt: float):
    """Force (N) and torque (N·m) on body i from a perfectly inelastic exchange with j along n, within ``dt`` s:
    returns (F_x, F_y, τ); all arguments (P,) arrays (module docstring)."""
    vin = nx * vix + ny * viy
    vjn = nx * vjx + ny * vjy
    common = (mi * vin + mj * vjn) / (mi + mj)
    magnitude = mi * (common - vin) / dt
    fx, fy = nx * magnitude, ny * magnitude
    return fx, fy, (qx - pix) * fy - (qy - piy) * fx


def distance_headway(dx, dy, distance2, cos_i, sin_i, half_width_sum2, valid=None):
    """Headway (m) of each body i: min(100, min_j DH_ij) of the module docstring.

    Pair arrays put the other body j on the FIRST axis (a reduction over a leading axis is fast in numpy):
        dx, dy: (N_j, ..., N_i) offsets p_j − p_i (m); distance2 = dx² + dy².
        cos_i, sin_i: (..., N_i) heading of body i.  half_width_sum2: (w_i/2 + w_j/2)² (m²), broadcastable to
            the pair arrays (e.g. (N_j, N_i) for pair arrays (N_j, N_i) or (N_j, 1, N_i) for (N_j, B, N_i)).
        valid: (N_j, ..., N_i) bool (or broadcastable), whether the pair counts (j present); None: every pair.
            The pair (i, i) never counts (s = 0).
    Returns (..., N_i) headways.
    """
    s = cos_i * dx
    s += sin_i * dy
    ahead = (s > 0.0) & (distance2 < s * s + half_width_sum2)
    if valid is not None:
        ahead &= valid
    # where(ahead, min(s, 100), 100) as arithmetic (np.where is slow on small broadcast arrays)
    pair = np.minimum(s, HEADWAY_CAP)
    pair -= HEADWAY_CAP
    pair *= ahead
    return pair.min(axis=0) + HEADWAY_CAP


def pair_contact_forces(a, o, a_velocity, o_velocity, a_mass, o_mass, dt: float, exact: bool = True,
                        model: str = "corner"):
    """Contact force and torque on body A of candidate pairs (A, O), from the inelastic exchange with O.

    Args:
        a, o: (px, py, cos θ, sin θ, half length, half width) of A and O, each (P,) (m).
        a_velocity, o_velocity: (v_x, v_y) of A and O, each (P,) (m/s).  a_mass, o_mass: (P,) kg.
        dt: step (s).  exact, model: as ``collision_forces``.
    Returns (hit, F_x, F_y, τ, at_fault): hit (P,) bool, whether the boxes overlap; F_x, F_y (N), τ (N·m) and
    at_fault (bool: A drove into O, module docstring) of the hit pairs.
    """
    near = _world_bounds_near(*a, *o)           # cheap prefilter: side-by-side cars in adjacent lanes drop out
    hit = np.zeros(len(near), dtype=bool)
    empty = np.zeros(0)
    if not near.any():
        return hit, empty, empty, empty, np.zeros(0, dtype=bool)
    a_near, o_near = tuple(x[near] for x in a), tuple(x[near] for x in o)
    if model == "penetration":                  # the separating-axis overlaps decide and give the contact axis
        overlaps = axis_overlaps(*a_near, *o_near)
        touching = overlaps[0].min(axis=-1) >= 0.0
        hit[near] = touching
    else:
        hit[near] = boxes_overlap(*a_near, *o_near)
    if not hit.any():
        return hit, empty, empty, empty, np.zeros(0, dtype=bool)
    a, o = tuple(x[hit] for x in a), tuple(x[hit] for x in o)
    if model == "penetration":
        qx, qy, nx, ny = penetration_contact(*a, *o, overlaps=tuple(x[touching] for x in overlaps))
    else:
        qx, qy, nx, ny = contact(*a, *o, exact=exact)
    avx, avy, ovx, ovy = a_velocity[0][hit], a_velocity[1][hit], o_velocity[0][hit], o_velocity[1][hit]
    fx, fy, tau = inelastic_contact_force(nx, ny, qx, qy, a[0], a[1], avx, avy, a_mass[hit], ovx, ovy, o_mass[hit],
                                          dt)
    return hit, fx, fy, tau, at_fault(nx, ny, a[0], a[1], avx, avy, o[0], o[1], ovx, ovy)


def at_fault(nx, ny, a_px, a_py, a_vx, a_vy, o_px, o_py, o_vx, o_vy) -> np.ndarray:
    """Whether A is at fault for its contacts with O (module docstring, "Fault"), (P,) bool, for contact directions
    n of either sign: n is oriented from A to O first."""
    towards = np.where(nx * (o_px - a_px) + ny * (o_py - a_py) >= 0.0, 1.0, -1.0)
    closing = towards * (nx * (a_vx - o_vx) + ny * (a_vy - o_vy)) > 0.0
    return closing & (towards * (nx * (a_vx + o_vx) + ny * (a_vy + o_vy)) > 0.0)


def collision_forces(px, py, vx, vy, cos_h, sin_h, half_length, half_width, mass, pairs, dt: float,
                     exact: bool = True, model: str = "corner"):
    """Summed collision force and torque on every body from candidate ordered pairs.

    Args:
        px, py, vx, vy, cos_h, sin_h: (B, N) body states (m, m/s).  half_length, half_width, mass: (N,).
        pairs: (b, i, j) index arrays (P,) of candidate ordered pairs, i ≠ j (``environment`` passes those that
            pass test conditions 1 and 2: ``kernels.headways_and_contact_pairs``).
        dt: step (s).  exact: contact geometry of the corner rule (see ``contact``).
        model: "corner" (``contact``, the reference's rule) or "penetration" (``penetration_contact``).
    Returns (F_x, F_y, τ, F_fault,x, F_fault,y, τ_fault) each (B, N): the sums over every contact and, for the
    fault terms, over the contacts the body is at fault for; pairs that do not overlap contribute nothing.
    """
    fx_total = np.zeros_like(px)
    fy_total = np.zeros_like(px)
    tau_total = np.zeros_like(px)
    fault_x, fault_y, fault_tau = np.zeros_like(px), np.zeros_like(px), np.zeros_like(px)
    b, i, j = pairs
    if len(b) == 0:
        return fx_total, fy_total, tau_total, fault_x, fault_y, fault_tau
    a = (px[b, i], py[b, i], cos_h[b, i], sin_h[b, i], half_length[i], half_width[i])
    o = (px[b, j], py[b, j], cos_h[b, j], sin_h[b, j], half_length[j], half_width[j])
    hit, fx, fy, tau, fault = pair_contact_forces(a, o, (vx[b, i], vy[b, i]), (vx[b, j], vy[b, j]), mass[i],
                                                  mass[j], dt, exact, model)
    b, i = b[hit], i[hit]
    np.add.at(fx_total, (b, i), fx)
    np.add.at(fy_total, (b, i), fy)
    np.add.at(tau_total, (b, i), tau)
    np.add.at(fault_x, (b[fault], i[fault]), fx[fault])
    np.add.at(fault_y, (b[fault], i[fault]), fy[fault])
    np.add.at(fault_tau, (b[fault], i[fault]), tau[fault])
    return fx_total, fy_total, tau_total, fault_x, fault_y, fault_tau
