"""The environment (docs/method.md, "One step of the World"): per body the *entity* outputs — environment force and
torque (drag plus the collision forces of every *link* to another body) and the distance headway — for many bodies at
once.

    F_env,i = F_drag,i + Σ_j F_coll,ij,   τ_env,i = Σ_j τ_coll,ij,   DH_i = min(100, min_j DH_ij)

Links whose inputs are unavailable are skipped, as in the reference: a body that is absent takes no part; a body
whose velocity is unknown (a recorded body at its first frame) has no collision links and no drag (0).

``environment`` evaluates every body of every world; ``entry_forces`` and ``entry_headways`` only chosen (world,
body) entries against every body of their world — and a World's replayed bodies (``replayed``) — with the same
equations and summation order (identical values), for when only a few bodies per world need theirs (the
simulated ones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contacts import BOUNDS_SLACK, HEADWAY_CAP, collision_forces, distance_headway, pair_contact_forces
from .dynamics import drag_force
from .kernels import entry_contact_pairs, headways_and_contact_pairs, replayed_contact_pairs
from .replayed import ReplayedFrame
from .vehicles import BodyParams


@dataclass(frozen=True, eq=False)
class BodyGeometry:
    """Pair constants of N bodies derived once from BodyParams: half length / width / diagonal (N,) m; the squared
    half-width sums (w_i/2 + w_j/2)² and the squared half-diagonal sums (m²), each (N, N) and symmetric (so either
    axis may be the other body j's)."""

    half_length: np.ndarray
    half_width: np.ndarray
    half_diagonal: np.ndarray
    half_width_sum2: np.ndarray
    reach2: np.ndarray
    mass: np.ndarray
    drag_area: np.ndarray

    @classmethod
    def of(cls, params: BodyParams) -> BodyGeometry:
        half_length = 0.5 * params.length
        half_width = 0.5 * params.width
        half_diagonal = np.hypot(half_length, half_width)
        return cls(half_length=half_length, half_width=half_width, half_diagonal=half_diagonal,
                   half_width_sum2=(half_width[:, None] + half_width[None, :]) ** 2,
                   reach2=(half_diagonal[:, None] + half_diagonal[None, :]) ** 2,
                   mass=params.mass, drag_area=params.drag_area)


def environment(px, py, vx, vy, cos_h, sin_h, present, velocity_known, geometry: BodyGeometry, dt: float,
                exact_contact: bool = True, contact_model: str = "corner"):
    """Environment force, torque and headway of every body.

    Args:
        px, py, vx, vy, cos_h, sin_h: (B, N) positions (m), velocities (m/s), heading cos/sin.
        present: (B, N) bool, the body exists at this time.  velocity_known: (B, N) bool, its velocity exists.
        geometry: the bodies' BodyGeometry.  dt: step (s) of the inelastic exchange.
        exact_contact: contact geometry of ``contacts.contact``.  contact_model: ``contacts.CONTACT_MODELS``.
    Returns (F_x, F_y, τ, DH, F_fault,x, F_fault,y, τ_fault) each (B, N) (N, N·m, m, N, N·m); absent bodies get 0,
    0, 0, 100, 0, 0, 0. F_fault and τ_fault are the drag plus the contact forces and torques of the contacts the
    body is at fault for (``contacts`` module docstring, "Fault").
    """
    moving = present & velocity_known
    drag_x, drag_y = drag_force(vx, vy, geometry.drag_area)
    everyone = bool(moving.all())
    fx = drag_x if everyone else np.where(moving, drag_x, 0.0)
    fy = drag_y if everyone else np.where(moving, drag_y, 0.0)
    headway, *candidates = headways_and_contact_pairs(px, py, cos_h, sin_h, present, moving, geometry.half_length,
                                                      geometry.half_width, geometry.half_width_sum2, geometry.reach2,
                                                      HEADWAY_CAP, BOUNDS_SLACK)
    cx, cy, tau, fault_x, fault_y, fault_tau = collision_forces(px, py, vx, vy, cos_h, sin_h, geometry.half_length,
                                                                geometry.half_width, geometry.mass, candidates, dt,
                                                                exact_contact, contact_model)
    return fx + cx, fy + cy, tau, headway, fx + fault_x, fy + fault_y, fault_tau


def entry_forces(px, py, vx, vy, cos_h, sin_h, present, velocity_known, worlds, bodies, geometry: BodyGeometry,
                 dt: float, exact_contact: bool = True, contact_model: str = "corner",
                 replayed: ReplayedFrame | None = None):
    """Environment force and torque of the entries (worlds[m], bodies[m]) only, each from every body of its world
    and, if given, the ``replayed`` bodies.

    Args as ``environment``, plus worlds, bodies: (M,) int index arrays of distinct entries; replayed: the
    replayed bodies at this frame (``replayed.ReplayedFrame``).
    Returns (F_x, F_y, τ, F_fault,x, F_fault,y, τ_fault) each (M,). Without replayed bodies they equal
    ``environment``'s
    values at the entries; with them, those of a World holding the replayed bodies in its state (up to the order of
    summation when three or more bodies touch one).
    """
    moving = present & velocity_known
    mine = moving[worlds, bodies]
    drag_x, drag_y = drag_force(vx[worlds, bodies], vy[worlds, bodies], geometry.drag_area[bodies])
    m, j = entry_contact_pairs(px, py, cos_h, sin_h, moving, worlds, bodies, geometry.half_length, geometry.half_width,
                               geometry.reach2, BOUNDS_SLACK)
    groups = []
    if len(m):
        b, i, g = worlds[m], bodies[m], geometry
        groups.append((m, *_pair_side(px, py, cos_h, sin_h, vx, vy, b, i, g.half_length[i], g.half_width[i],
                                      g.mass[i]),
                       *_pair_side(px, py, cos_h, sin_h, vx, vy, b, j, g.half_length[j], g.half_width[j], g.mass[j])))
    if replayed is not None and len(replayed):
        group = _replayed_pairs(px, py, cos_h, sin_h, vx, vy, mine, worlds, bodies, geometry, replayed)
        if len(group[0]):
            groups.append(group)
    cx, cy, tau = np.zeros(len(worlds)), np.zeros(len(worlds)), np.zeros(len(worlds))
    fault_x, fault_y, fault_tau = np.zeros(len(worlds)), np.zeros(len(worlds)), np.zeros(len(worlds))
    if groups:
        columns = [np.concatenate(parts) for parts in zip(*groups)] if len(groups) > 1 else groups[0]
        m, a, o = columns[0], columns[1:10], columns[10:19]
        hit, fx, fy, torque, fault = pair_contact_forces(a[:6], o[:6], a[6:8], o[6:8], a[8], o[8], dt,
                                                         exact_contact, contact_model)
        np.add.at(cx, m[hit], fx)
        np.add.at(cy, m[hit], fy)
        np.add.at(tau, m[hit], torque)
        np.add.at(fault_x, m[hit][fault], fx[fault])
        np.add.at(fault_y, m[hit][fault], fy[fault])
        np.add.at(fault_tau, m[hit][fault], torque[fault])
    drag_x, drag_y = np.where(mine, drag_x, 0.0), np.where(mine, drag_y, 0.0)
    return drag_x + cx, drag_y + cy, tau, drag_x + fault_x, drag_y + fault_y, fault_tau


#: Slack (m) of the replayed bodies' sweep, so that rounding never drops a pair the exact test would keep.
SWEEP_SLACK = 1e-6


def _replayed_pairs(px, py, cos_h, sin_h, vx, vy, mine, worlds, bodies, geometry, replayed: ReplayedFrame):
    """Candidate contact pairs of the entries with the replayed bodies: (entry m, the entry's ``_pair_side``, the
    replayed body's ``_pair_side``), 19 flat (P,) arrays (only the empty m when there is none). Candidates come from
    a sweep over x (replayed bodies within the largest contact reach of an entry), then contact test conditions 1
    and 2 (``kernels.replayed_contact_pairs``)."""
    g, r = geometry, replayed
    order = np.argsort(r.px, kind="stable")
    window = g.half_diagonal.max() + r.half_diagonal.max() + SWEEP_SLACK
    m, k = replayed_contact_pairs(px[worlds, bodies], py[worlds, bodies], cos_h[worlds, bodies], sin_h[worlds, bodies],
                                  g.half_length[bodies], g.half_width[bodies], g.half_diagonal[bodies], mine, order,
                                  r.px, r.py, r.cos_h, r.sin_h, r.moving, r.half_length, r.half_width, r.half_diagonal,
                                  window, BOUNDS_SLACK)
    if not len(m):
        return (m,)
    b, i = worlds[m], bodies[m]
    return (m, *_pair_side(px, py, cos_h, sin_h, vx, vy, b, i, g.half_length[i], g.half_width[i], g.mass[i]),
            r.px[k], r.py[k], r.cos_h[k], r.sin_h[k], r.half_length[k], r.half_width[k], r.vx[k], r.vy[k], r.mass[k])


def _pair_side(px, py, cos_h, sin_h, vx, vy, worlds, columns, half_length, half_width, mass) -> tuple:
    """One side of candidate pairs as the flat (px, py, cos, sin, half length, half width, vx, vy, mass)."""
    return (px[worlds, columns], py[worlds, columns], cos_h[worlds, columns], sin_h[worlds, columns], half_length,
            half_width, vx[worlds, columns], vy[worlds, columns], mass)


def entry_headways(px, py, cos_h, sin_h, present, worlds, bodies, geometry: BodyGeometry,
                   replayed: ReplayedFrame | None = None) -> np.ndarray:
    """Distance headway (m) of the entries (worlds[m], bodies[m]) to every present body of their world and the
    ``replayed`` bodies: (M,), equal to ``environment``'s headway at the entries (without replayed bodies)."""
    dx = px.T[:, worlds] - px[worlds, bodies]                  # (N_j, M)
    dy = py.T[:, worlds] - py[worlds, bodies]
    distance2 = dx * dx
    distance2 += dy * dy
    cos_i, sin_i = cos_h[worlds, bodies], sin_h[worlds, bodies]
    pair = present.T[:, worlds] & present[worlds, bodies]
    headway = distance_headway(dx, dy, distance2, cos_i, sin_i, geometry.half_width_sum2[:, bodies], pair)
    if replayed is not None and len(replayed):
        dx = replayed.px[:, None] - px[worlds, bodies]         # (K, M)
        dy = replayed.py[:, None] - py[worlds, bodies]
        distance2 = dx * dx
        distance2 += dy * dy
        width2 = (replayed.half_width[:, None] + geometry.half_width[bodies]) ** 2
        mine = present[worlds, bodies]
        headway = np.minimum(headway, np.where(mine, distance_headway(dx, dy, distance2, cos_i, sin_i, width2),
                                               HEADWAY_CAP))
    return headway
