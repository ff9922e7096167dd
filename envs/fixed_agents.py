"""The fixed-agent view of the PettingZoo environment (option ``fixed_agents``): every possible agent is in
``agents`` from ``reset`` to the episode's end, as parameter-sharing trainers (MAPPO-style) and SuperSuit's vector
environments need (they refuse agents that come and go).

An agent that is not live — not entered yet, or gone — gets a zero observation, reward 0 and
``infos[agent]["active"]`` False, and its actions are ignored; a live agent's step is the usual one with ``active``
True (also on the step at which it leaves). Every agent is done together, on the step after which none is live nor
still to enter: terminated if its vehicle ended by a crash or a road departure (``infos[agent]["end"]`` on the
step it left), truncated otherwise; ``agents`` is then empty.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence

import numpy as np

__all__ = ["every_agent"]


def every_agent(names: Sequence[str], active: Collection[str], zero: np.ndarray, over: bool,
                terminated: Collection[str], observations: dict, rewards: dict | None, infos: dict):
    """Complete one step's (or, with ``rewards`` None, a reset's) outputs for every agent of ``names``: those not
    in ``active`` get ``zero`` (a copy) and reward 0, every info its ``active`` flag; with ``over`` every agent is
    done (terminated if in ``terminated``). Returns (observations, rewards, terminations, truncations, infos), or
    (observations, infos) for a reset."""
    for name in names:
        if name not in observations:
            observations[name] = zero.copy()
        info = infos.setdefault(name, {})
        info["active"] = name in active
    if rewards is None:
        return observations, infos
    for name in names:
        rewards.setdefault(name, 0.0)
    terminations = {name: over and name in terminated for name in names}
    truncations = {name: over and name not in terminated for name in names}
    return observations, rewards, terminations, truncations, infos
