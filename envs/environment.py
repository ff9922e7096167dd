"""The environment of spec §3.1: per body the *entity* outputs — environment force and torque (drag plus the
collision forces of every *link* to another body) and the distance headway — for many bodies at once.

    F_env,i = F_drag,i + Σ_j F_coll,ij,   τ_env,i = Σ_j τ_coll,ij,   DH_i = min(100, min_j DH_ij)

Links whose inputs are unavailable are skipped, as in the reference: a body that is absent takes no part; a body
whose velocity is unknown (a recorded body at its first frame) has no collision links and no drag (0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contacts import collision_candidates, collision_forces, distance_headway
from .dynamics import drag_force
from .vehicles import BodyParams


@dataclass(frozen=True, eq=False)
class BodyGeometry:
    """Pair constants of N bodies derived once from BodyParams: half length / width (N,) m; the squared half-width
    sums (w_i/2 + w_j/2)², the squared half-diagonal sums (m²) and the mask of distinct pairs, each (N_j, 1, N_i)
    (the other body j first, see ``contacts.distance_headway``)."""

    half_length: np.ndarray
    half_width: np.ndarray
    half_width_sum2: np.ndarray
    reach2: np.ndarray
    distinct: np.ndarray
    mass: np.ndarray
    drag_area: np.ndarray

    def take(self, columns: np.ndarray) -> BodyGeometry:
        """The geometry of the bodies at ``columns`` only."""
        pairs = np.ix_(columns, [0], columns)
        return BodyGeometry(self.half_length[columns], self.half_width[columns], self.half_width_sum2[pairs],
                            self.reach2[pairs], self.distinct[pairs], self.mass[columns], self.drag_area[columns])

    @classmethod
    def of(cls, params: BodyParams) -> BodyGeometry:
        half_length = 0.5 * params.length
        half_width = 0.5 * params.width
        half_diagonal = np.hypot(half_length, half_width)
        return cls(half_length=half_length, half_width=half_width,
                   half_width_sum2=((half_width[:, None] + half_width[None, :]) ** 2)[:, None, :],
                   reach2=((half_diagonal[:, None] + half_diagonal[None, :]) ** 2)[:, None, :],
                   distinct=~np.eye(len(params), dtype=bool)[:, None, :], mass=params.mass,
                   drag_area=params.drag_area)


def environment(px, py, vx, vy, cos_h, sin_h, present, velocity_known, geometry: BodyGeometry, dt: float,
                exact_contact: bool = True, contact_model: str = "corner"):
    """Environment force, torque and headway of every body.

    Args:
        px, py, vx, vy, cos_h, sin_h: (B, N) positions (m), velocities (m/s), heading cos/sin.
        present: (B, N) bool, the body exists at this time.  velocity_known: (B, N) bool, its velocity exists.
        geometry: the bodies' BodyGeometry.  dt: step (s) of the inelastic exchange.
        exact_contact: contact geometry of ``contacts.contact``.  contact_model: ``contacts.CONTACT_MODELS``.
    Returns (F_x, F_y, τ, DH) each (B, N) (N, N·m, m); absent bodies get 0, 0, 0, 100.
    """
    moving = present & velocity_known
    drag_x, drag_y = drag_force(vx, vy, geometry.drag_area)
    everyone = bool(moving.all())
    fx = drag_x if everyone else np.where(moving, drag_x, 0.0)
    fy = drag_y if everyone else np.where(moving, drag_y, 0.0)
    dx = px.T[:, :, None] - px                               # (N_j, B, N_i): p_j − p_i
    dy = py.T[:, :, None] - py
    distance2 = dx * dx
    distance2 += dy * dy
    if everyone:
        pair, linked = None, geometry.distinct
    else:
        pair = present.T[:, :, None] & present
        linked = pair & moving.T[:, :, None] & moving & geometry.distinct
    headway = distance_headway(dx, dy, distance2, cos_h, sin_h, geometry.half_width_sum2, pair)
    candidates = collision_candidates(distance2, geometry.reach2, linked)
    cx, cy, tau = collision_forces(px, py, vx, vy, cos_h, sin_h, geometry.half_length, geometry.half_width,
                                   geometry.mass, candidates, dt, exact_contact, contact_model)
    return fx + cx, fy + cy, tau, headway
