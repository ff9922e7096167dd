"""The SimCARS v1 reward and its interaction contrast (docs/simcars-v1.md, "Reward and contrast").

Reward of the effect agent B's state (TTC in s, speed v in m/s, whether it has collided so far), in [0, 1]:
    R = (1 − exp(−TTC / 1 s)) · [no collision so far] · (1 − ½·exp(−max(0, v) / 10 m/s))
(TTC = ∞ gives 1 for its factor.) Per world w over B's post-effect window W: m_w = min(1, min_{t ∈ W} R_t).
Interaction contrast of a pair, the interaction term of the 2×2 design (C, ¬C) × (E, ¬E):
    I = [m_CE − m_C¬E] + [m_¬C¬E − m_¬CE] ∈ [−2, 2]
I > 0: E paid off for B more with C than without C.
"""

from __future__ import annotations

import numpy as np

from .config import V1Config
from .simulator import WorldRecords

__all__ = ["reward", "world_rewards", "window_minimum", "interaction_contrast"]


def reward(ttc, speed, collided, config: V1Config = V1Config()):
    """R (module docstring) of arrays of TTC (s), speed (m/s) and collided (bool)."""
    safety = 1.0 - np.exp(-np.asarray(ttc, dtype=np.float64) / config.ttc_scale_s)
    progress = 1.0 - 0.5 * np.exp(-np.maximum(0.0, speed) / config.speed_scale)
    return np.where(collided, 0.0, safety * progress)


def world_rewards(records: WorldRecords, config: V1Config = V1Config()) -> np.ndarray:
    """(W, F) R of B per world and row: 0 from B's first collision on, else 1 at rows the world did not observe
    (a world stops once both agents collided; every window reaches the world's last row, so one that holds a
    collided row has m = 0 either way)."""
    rows = np.arange(records.ttc.shape[1])
    collided = rows[None, :] >= records.loss[:, 1:2]
    observed = np.isfinite(records.speed)
    value = np.where(observed, reward(records.ttc, np.where(observed, records.speed, 0.0), False, config), 1.0)
    return np.where(collided, 0.0, value)


def window_minimum(rewards: np.ndarray, worlds: np.ndarray, first_rows: np.ndarray) -> np.ndarray:
    """m = min(1, min R) over rows ``first_rows``.. of each world in ``worlds`` (rows it did not observe count 1;
    a window starting past the last row gives 1)."""
    suffix = np.minimum.accumulate(rewards[:, ::-1], axis=1)[:, ::-1]
    suffix = np.concatenate([suffix, np.ones((len(suffix), 1))], axis=1)
    return np.minimum(1.0, suffix[worlds, np.minimum(first_rows, rewards.shape[1])])


def interaction_contrast(m_ce, m_cne, m_nce, m_ncne):
    """I (module docstring); exactly 0 when E changes nothing with or without C."""
    return (m_ce - m_cne) + (m_ncne - m_nce)
