"""Compiled tests of ``TwinSweep``'s forking: which twin-world candidates come within reach of their cause
(``near_pairs``), and which causes keeping a gap would slow for the candidate (``gap_pairs``).

Each is one loop over the (carrier, candidate) pairs of an affected action in place of a dozen numpy operations on
(W − 1, K) arrays, whose per-call overhead was ~30 % of a scene's analysis (``simcars bench analysis --profile``).
The same float64 operations in the same order as the numpy formulas they replace (no fast-math; Gipps' safe speed
as ``simcars.envs.world.safe_speed``), so the same pairs fork (``tests/analysis/test_builtin_regression.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["gap_pairs", "near_pairs"]


@njit(cache=True, error_model="numpy")
def near_pairs(px, py, present, base, carriers, a, c, reach2, pending):
    """(W − 1, K) pending pairs (w, k) whose affected body ``a`` of candidate world ``base[k]`` is within
    ``reach2[w]`` (squared, m²) of cause column ``c[w]``, either simulated in its carrier world ``carriers[w]`` or
    recorded in ``base[k]`` itself; ``px``, ``py`` (B, N) positions (m), ``present`` (B, N) 1 when on the road."""
    out = np.zeros(pending.shape, dtype=np.bool_)
    for w in range(len(carriers)):
        cw, cc = carriers[w], c[w]
        cx, cy, simulated = px[cw, cc], py[cw, cc], present[cw, cc] == 1
        for k in range(len(base)):
            if not pending[w, k]:
                continue
            b = base[k]
            ax, ay = px[b, a], py[b, a]
            near = simulated and (ax - cx) ** 2 + (ay - cy) ** 2 <= reach2[w]
            if not near and present[b, cc] == 1:
                near = (ax - px[b, cc]) ** 2 + (ay - py[b, cc]) ** 2 <= reach2[w]
            out[w, k] = near
    return out


@njit(cache=True, error_model="numpy")
def gap_pairs(px, py, vx, vy, cos_h, sin_h, present, half_length, half_width, base, carriers, a, c, goal, keeping,
              pending, gap_range, decel, reaction, standstill, slack):
    """(W − 1, K) pending pairs (w, k) whose cause column ``c[w]``, keeping a gap in its carrier world
    ``carriers[w]`` (``keeping[w]``), has the affected body ``a`` of candidate world ``base[k]`` ahead of it
    (0 < along ≤ ``gap_range`` m, within the half-width sum across) with Gipps' safe speed behind it below the cause's
    speed goal ``goal[w]`` (m/s) plus ``slack``; states (B, N) in SI units, half sizes (N,) m."""
    out = np.zeros(pending.shape, dtype=np.bool_)
    brake_time = decel * reaction
    for w in range(len(carriers)):
        cw, cc = carriers[w], c[w]
        if not keeping[w] or present[cw, cc] != 1:
            continue
        cx, cy, cos_c, sin_c = px[cw, cc], py[cw, cc], cos_h[cw, cc], sin_h[cw, cc]
        width = half_width[a] + half_width[cc]
        for k in range(len(base)):
            b = base[k]
            if not pending[w, k] or present[b, a] != 1:
                continue
            dx, dy = px[b, a] - cx, py[b, a] - cy
            along = cos_c * dx + sin_c * dy
            if not (along > 0.0 and along <= gap_range and dx * dx + dy * dy < along * along + width * width):
                continue
            leader_speed = vx[b, a] * cos_c + vy[b, a] * sin_c
            lead = max(leader_speed, 0.0)
            room = max(along - half_length[a] - half_length[cc] - standstill, 0.0)
            safe = -brake_time + np.sqrt(brake_time * brake_time + lead * lead + 2.0 * decel * room)
            out[w, k] = safe < goal[w] + slack
    return out
