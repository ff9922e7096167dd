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

__all__ = ["done_together", "every_agent"]


def every_agent(names: Sequence[str], active: Collection[str], zero: np.ndarray, observations: dict,
                infos: dict) -> None:
    """Complete a reset's or a step's ``observations`` and ``infos`` for every agent of ``names``, in place: those
    not in ``active`` get ``zero`` (a copy), every info its ``active`` flag."""
    for name in names:
        if name not in observations:
            observations[name] = zero.copy()
        infos.setdefault(name, {})["active"] = name in active


def done_together(names: Sequence[str], over: bool, terminated: Collection[str]) -> tuple[dict, dict]:
    """A step's terminations and truncations: every agent of ``names`` done once the episode is ``over`` —
    terminated if in ``terminated``, else truncated — and none before."""
    return ({name: over and name in terminated for name in names},
            {name: over and name not in terminated for name in names})
