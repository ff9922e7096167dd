"""Rewards of the environments: the planner's reward metrics r0..r4 (docs/method.md, "Reward metrics",
``planner.reward_features``) of each agent's outcome over one decision interval, weighted by the agent's reward profile.

For an agent acting at frame b with the next decision at b + k, the outcome is read at b + k:

    lt  = Σ LT(t) over t in (b, b + k]      signed lane transitions (each transition counted in one interval only;
                                            the planner's outcome also counts t = b)
    fs  = u(b + k)                          longitudinal speed (m/s)
    dh  = headway at b + k                  (m, ≤ 100)
    mef = max |F_env(t)| over (b, b + k]    (N)
    R   = w · (r0, r1, r2, r3, r4) + bias   (``planner.rewards``)

``DEFAULT_REWARD_PROFILE`` is a hand-set profile, not a fitted one: keep a headway (r1, weight 1), drive fast (r2,
weight 1), do not collide (r4, weight 2); lane changes and slowness are neutral. Profiles fitted by
``simcars.analysis`` (or any RewardProfile) can be given per agent.

Terms and signs: every metric is ≥ 0 — r0 ∈ (0, 0.5], r1 and r4 ∈ [0, 1], r2 > 0 (1 at the speed limit, more
above it), r3 > 0 — and adds w_k·r_k, so with non-negative weights a reward is never negative. There is no
separate crash penalty: a crash step loses r4's term (with the default profile it pays r1 + r2 instead of
r1 + r2 + 2) and ends the agent, which forgoes every later reward; leaving the road or the map earns nothing more
either. A negative weight (or bias) makes its term a cost.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from simcars.replay import ConfigError

from .world import METRICS, Outcome, RewardProfile, reward_features

__all__ = ["DEFAULT_REWARD_PROFILE", "METRICS", "OUTCOME_NAMES", "ProfileTable", "coerce_profile",
           "interval_rewards"]

#: The default reward profile of every agent (module docstring).
DEFAULT_REWARD_PROFILE = RewardProfile(weights=np.array([0.0, 1.0, 1.0, 0.0, 2.0]), bias=0.0)
#: Names of the outcome values reported in ``infos`` (m, m/s, N; lane transitions signed).
OUTCOME_NAMES = ("lane_transitions", "final_speed", "headway", "max_env_force")


def coerce_profile(value, key: str = "reward_profile") -> RewardProfile:
    """A RewardProfile from a RewardProfile, a {metric: weight, 'bias': b} mapping (missing metrics weigh 0) or a
    sequence of 5 weights; ConfigError naming ``key`` otherwise."""
    if isinstance(value, RewardProfile):
        return value
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(METRICS) - {"bias"})
        if unknown:
            raise ConfigError(f"option {key!r}: unknown metric(s) {unknown}; metrics are {list(METRICS)} and 'bias'")
        try:
            weights = [float(value.get(name, 0.0)) for name in METRICS]
            bias = float(value.get("bias", 0.0))
        except (TypeError, ValueError):
            raise ConfigError(f"option {key!r}: weights must be numbers, got {dict(value)!r}") from None
        return _profile(weights, bias, key)
    if isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes)):
        try:
            weights = [float(v) for v in value]
        except (TypeError, ValueError):
            raise ConfigError(f"option {key!r}: weights must be numbers, got {value!r}") from None
        if len(weights) != len(METRICS):
            raise ConfigError(f"option {key!r}: expected {len(METRICS)} weights {list(METRICS)}, got {value!r}")
        return _profile(weights, 0.0, key)
    raise ConfigError(f"option {key!r} must be a RewardProfile, a {{metric: weight}} dict or {len(METRICS)} weights, "
                      f"got {value!r}")


def _profile(weights, bias, key) -> RewardProfile:
    try:
        return RewardProfile(weights=np.array(weights), bias=bias)
    except ConfigError as error:
        raise ConfigError(f"option {key!r}: {error}") from None


class ProfileTable:
    """The reward profiles of A agents as arrays: weights (A, 5), bias (A,), and the metric constants (A,)."""

    def __init__(self, profiles: Sequence[RewardProfile]):
        self.profiles = tuple(profiles)
        self.weights = np.array([p.weights for p in profiles], dtype=np.float64).reshape(-1, len(METRICS))
        self.bias = np.array([p.bias for p in profiles], dtype=np.float64)
        self._uniform = len({(p.speed_limit, p.force_limit, p.headway_time) for p in profiles}) <= 1

    def features(self, outcome: Outcome, rows: np.ndarray) -> np.ndarray:
        """(K, 5) metrics of the outcome of agents ``rows`` (each outcome field (K,))."""
        if self._uniform and self.profiles:
            return reward_features(outcome, self.profiles[0])
        out = np.empty((len(rows), len(METRICS)))
        for k, row in enumerate(rows):
            lt, fs, dh, mef, done, present = (np.asarray(getattr(outcome, name))[k:k + 1] for name in
                                              ("lane_transitions", "final_speed", "dist_headway", "max_env_force",
                                               "action_done", "present"))
            single = Outcome(lt, fs, dh, mef, done, present, body_ids=outcome.body_ids[k:k + 1], frame=outcome.frame)
            out[k] = reward_features(single, self.profiles[row])[0]
        return out

    def rewards(self, features: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(K,) R = w · r + bias of agents ``rows``."""
        return np.einsum("km,km->k", features, self.weights[rows]) + self.bias[rows]


def interval_rewards(outcome: Outcome, table: ProfileTable, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rewards (K,), metrics (K, 5)) of the agents ``rows`` from their interval outcome (module docstring);
    NaN metrics (an outcome that does not exist) count 0."""
    features = table.features(outcome, rows)
    features[~np.isfinite(features)] = 0.0
    return table.rewards(features, rows), features
