"""SimCARS v1 reward (docs/simcars-v1.md, "Reward and contrast"): the reward of a state, the window minimum, and the
interaction
contrast of a hand-made convoy simulated in its four worlds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from v1_scenes import COLLISION_SCENES, analyse, pair_index

from simcars.analysis.v1.reward import interaction_contrast, reward, window_minimum
from simcars.analysis.v1.worlds import WORLDS


def test_reward_of_a_state():
    assert reward(math.inf, 0.0, False) == 0.5
    assert reward(math.inf, 30.0, False) == pytest.approx(1 - 0.5 * math.exp(-3))           # 0.975
    assert reward(1.0, 30.0, False) == pytest.approx((1 - math.exp(-1)) * (1 - 0.5 * math.exp(-3)))
    assert reward(math.inf, -5.0, False) == 0.5                                            # max(0, v)
    assert reward(math.inf, 30.0, True) == 0.0


def test_window_minimum_reads_from_the_window_start_to_the_end():
    rewards = np.array([[0.1, 0.9, 0.8, 1.0], [1.0, 1.0, 1.0, 1.0]])
    assert window_minimum(rewards, np.array([0, 0, 0, 1]), np.array([0, 1, 4, 2])).tolist() == [0.1, 0.8, 1.0, 1.0]


def test_interaction_contrast():
    assert interaction_contrast(0.9, 0.0, 0.8, 0.9) == pytest.approx(1.0)
    # E changes nothing with or without C: exactly 0, so λ = 0 (non-strict) admits the pair
    assert interaction_contrast(0.7, 0.7, 0.31, 0.31) == 0.0


def test_contrast_of_a_convoy_where_the_follower_brakes_for_the_leader():
    """Leader 1 brakes 20 → 10.08 m/s, follower 2 brakes 1 s later. CE is the recording: 2's lowest speed is 10.08,
    no highD TTC → m = R(10.08); C¬E: 2 keeps 20 and hits 1 → 0; ¬CE: 2 brakes behind a cruising 1 → its
    simulated lowest speed ≈ 10.08; ¬C¬E: both cruise at 20, TTC ∞ → R(20). So I ≈ R(20) = 1 − e⁻²/2."""
    analysis = analyse(*COLLISION_SCENES["active"]())
    pair = pair_index(analysis, 1, 2, 2, 2)
    m = dict(zip(WORLDS, analysis.minima[pair]))
    assert m["CE"] == pytest.approx(reward(math.inf, 10.08, False))
    assert m["CnE"] == 0.0
    assert m["nCE"] == pytest.approx(reward(math.inf, 10.08, False), abs=0.005)
    assert m["nCnE"] == pytest.approx(reward(math.inf, 20.0, False))
    assert analysis.contrast[pair] == pytest.approx(1 - 0.5 * math.exp(-2), abs=0.005)
    assert analysis.passed("reward", 0.9)[pair] and not analysis.passed("reward", 0.95)[pair]
    assert analysis.links("reward", 0.9) == {1: [2]}
