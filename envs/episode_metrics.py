"""Episode metrics of the PettingZoo (and so the Gymnasium) environment, in the spirit of Waymax's and nuPlan's: per
step and agent the facts ``infos`` report, per agent a summary when it leaves, and a summary of the whole episode.

Per step (``infos[agent]``, at the decision frame that ends the interval):

    crashed           max |F_env| over the interval > ``crash_force`` (bool)
    at_fault          max |F_fault| over the interval > ``crash_force``: it drove into someone (the rear-end rule:
                      closing on the other and moving towards it; the World's contacts, docs/method.md "Fault")
    collided_with     track ids of the bodies whose boxes overlap the agent's (sorted list; empty without contact)
    off_road          its centre is on no lane and it has not left the map along a road (bool)
    progress_m        distance driven since it entered: the straight distances between its positions at
                      consecutive decisions, summed (m)
    log_divergence_m  distance from its logged position at this frame (m; None where its log has no record)

When an agent leaves, ``infos[agent]["summary"]`` holds ``crashed``, ``at_fault`` and ``off_road`` (ever during the
episode), ``progress_m``, ``ade_m`` (mean log divergence over its decisions with a record) and ``fde_m`` (the
divergence at the last of them), None without a record. ``SimCARSParallelEnv.episode_summary()`` pools the agents
that have entered: ``agents``, ``collision_rate`` and ``at_fault_rate`` and ``off_road_rate`` (fractions),
``progress_m``, ``ade_m`` and ``fde_m`` (means over the agents with a value; None when none has one).

The accumulators live in the environment's per-agent arrays, so ``clone`` / ``restore`` carry them.
"""

from __future__ import annotations

import math

import numpy as np

from .world import World, boxes_overlap

__all__ = ["ACCUMULATORS", "agent_summary", "collision_partners", "episode_summary", "logged_positions",
           "metre_or_none", "new_accumulators", "record_step", "start_agents"]

#: Per-agent accumulator arrays (float64) kept beside the environment's bookkeeping.
ACCUMULATORS = ("progress_m", "divergence_sum_m", "divergence_count", "divergence_last_m", "previous_x", "previous_y",
                "ever_crashed", "ever_at_fault", "ever_off_road")


def new_accumulators(count: int) -> dict[str, np.ndarray]:
    """Zeroed accumulators of ``count`` agents (``divergence_last_m`` NaN)."""
    arrays = {name: np.zeros(count) for name in ACCUMULATORS}
    arrays["divergence_last_m"][:] = math.nan
    return arrays


def start_agents(arrays: dict[str, np.ndarray], rows: np.ndarray, positions: np.ndarray) -> None:
    """Agents ``rows`` enter at ``positions`` (K, 2) m."""
    arrays["previous_x"][rows], arrays["previous_y"][rows] = positions[:, 0], positions[:, 1]


def logged_positions(world: World, columns: np.ndarray, lives: np.ndarray, frame: int) -> np.ndarray:
    """(K, 2) logged positions (m) at ``frame`` of the bodies ``columns`` of ``world``, whose logs span the frames
    ``lives`` (K, 2) (first, last); NaN where a log has no record then."""
    recorded = world.recorded
    out = np.full((len(columns), 2), math.nan)
    row = recorded.row(frame)
    if row is None:
        return out
    logged = (lives[:, 0] <= frame) & (frame <= lives[:, 1]) & recorded.present[row, columns]
    out[logged, 0] = recorded.field("px")[row, columns[logged]]
    out[logged, 1] = recorded.field("py")[row, columns[logged]]
    return out


def collision_partners(world: World, columns: np.ndarray) -> list[list[int]]:
    """Per column of world 0, the sorted track ids of the present bodies whose boxes overlap its box now: the pairs
    within contact reach (sum of the half diagonals) are tested at once."""
    s, g = world.state, world.geometry
    px, py, cos_h, sin_h = s.px[0], s.py[0], s.cos_h[0], s.sin_h[0]
    present = s.present[0] == 1
    dx, dy = px[None, :] - px[columns, None], py[None, :] - py[columns, None]                  # (K, N)
    reach = g.half_diagonal[columns, None] + g.half_diagonal[None, :]
    near = (dx * dx + dy * dy <= reach * reach) & present[None, :] & present[columns, None]
    near[np.arange(len(columns)), columns] = False
    k, j = np.nonzero(near)
    i = columns[k]
    hit = boxes_overlap(px[i], py[i], cos_h[i], sin_h[i], g.half_length[i], g.half_width[i], px[j], py[j],
                        cos_h[j], sin_h[j], g.half_length[j], g.half_width[j]) if len(k) else np.zeros(0, bool)
    partners: list[list[int]] = [[] for _ in range(len(columns))]
    for row, body in zip(k[hit].tolist(), world.body_ids[j[hit]].tolist()):
        partners[row].append(int(body))
    return [sorted(ids) for ids in partners]


def record_step(arrays: dict[str, np.ndarray], rows: np.ndarray, positions: np.ndarray, logged: np.ndarray,
                crashed: np.ndarray, at_fault: np.ndarray, off_road: np.ndarray) -> np.ndarray:
    """Add one decision interval of agents ``rows``: their positions (K, 2) m now, their logged positions (K, 2)
    (NaN without a record) and the (K,) bool facts. Returns the (K,) log divergences (m)."""
    step = np.hypot(positions[:, 0] - arrays["previous_x"][rows], positions[:, 1] - arrays["previous_y"][rows])
    arrays["progress_m"][rows] += step
    start_agents(arrays, rows, positions)
    divergence = np.hypot(*(positions - logged).T)
    known = np.isfinite(divergence)
    arrays["divergence_sum_m"][rows[known]] += divergence[known]
    arrays["divergence_count"][rows[known]] += 1
    arrays["divergence_last_m"][rows[known]] = divergence[known]
    for name, facts in (("ever_crashed", crashed), ("ever_at_fault", at_fault), ("ever_off_road", off_road)):
        arrays[name][rows[facts]] = 1.0
    return divergence


def metre_or_none(value: float) -> float | None:
    """``value`` (m) as a float, None for NaN (no record): infos and summaries compare equal and write as JSON."""
    return float(value) if math.isfinite(value) else None


def agent_summary(arrays: dict[str, np.ndarray], row: int) -> dict[str, float | bool | None]:
    """The summary of agent ``row`` (module docstring)."""
    count = arrays["divergence_count"][row]
    return {"crashed": bool(arrays["ever_crashed"][row]), "at_fault": bool(arrays["ever_at_fault"][row]),
            "off_road": bool(arrays["ever_off_road"][row]), "progress_m": float(arrays["progress_m"][row]),
            "ade_m": metre_or_none(arrays["divergence_sum_m"][row] / count if count else math.nan),
            "fde_m": metre_or_none(arrays["divergence_last_m"][row])}


def episode_summary(arrays: dict[str, np.ndarray], rows: np.ndarray) -> dict[str, float | int | None]:
    """The summary of the agents ``rows`` that have entered (module docstring)."""
    summaries = [agent_summary(arrays, int(a)) for a in rows.tolist()]
    out: dict[str, float | int | None] = {"agents": len(summaries)}
    for name, key in (("collision_rate", "crashed"), ("at_fault_rate", "at_fault"), ("off_road_rate", "off_road"),
                      ("progress_m", "progress_m"), ("ade_m", "ade_m"), ("fde_m", "fde_m")):
        values = [float(value) for s in summaries if (value := s[key]) is not None]
        out[name] = float(np.mean(values)) if values else None
    return out
