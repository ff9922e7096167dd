"""SimCARS v1 agency and its causal types (docs/simcars-v1.md, "Agency").

An agent has agency at t while it has not collided since its simulation began (collision time 0). Linked agency
loss L_w of A and B over the post-effect window W (rows t_E + 1 .. T), in time order: with running flags
α_A = α_B = true, at each t, if α_A ∧ α_B and neither has agency at t, L_w = true; then α_X ∧= agency_X(t).
Collision time never decreases, so with f_X the first row of W at which X has no agency (losses before W count
at W's first row), L_w ⇔ f_A and f_B both exist and are equal: A and B lose agency at the same step (typically by
colliding with each other), or both had lost it before W.

Types of a pair (¬L_CE required by all):
    active        ¬L_CE ∧ L_C¬E ∧ ¬L_¬C¬E      without E they would collide, but only because of C
    passive       ¬L_CE ∧ L_¬CE ∧ ¬L_¬C¬E      dropping C alone leads to the collision, dropping both does not
    facilitation  ¬L_CE ∧ L_¬CE ∧ L_¬C¬E       C avoided the collision whatever B did
    mutual        ¬L_CE ∧ ¬L_¬CE ∧ L_C¬E ∧ L_¬C¬E   E was needed whether or not C happened
"""

from __future__ import annotations

import numpy as np

__all__ = ["AGENCY_TYPES", "linked_loss", "agency_types"]

AGENCY_TYPES = ("active", "passive", "facilitation", "mutual")


def linked_loss(loss: np.ndarray, first_rows: np.ndarray, last_rows: np.ndarray) -> np.ndarray:
    """L (P,) bool from ``loss`` (P, 2): the first rows at which A and B had collided, and the windows
    ``first_rows..last_rows`` (P,) (module docstring)."""
    lost = (loss <= last_rows[:, None]).all(axis=1) & (first_rows <= last_rows)
    at = np.maximum(loss, first_rows[:, None])
    return lost & (at[:, 0] == at[:, 1])


def agency_types(l_ce, l_cne, l_nce, l_ncne) -> dict[str, np.ndarray]:
    """The four types (module docstring) from the linked losses of the four worlds, (P,) bool each."""
    base = ~l_ce
    return {"active": base & l_cne & ~l_ncne, "passive": base & l_nce & ~l_ncne,
            "facilitation": base & l_nce & l_ncne, "mutual": base & ~l_nce & l_cne & l_ncne}
