"""Golden tests: every planner candidate of three reference design matrices simulated in ONE batched rollout.

``reward_learning_design_car*_action*.csv`` list, for one affected action, every candidate of the reference's grid
(speed 0:2.5:45 × speed time {0, 2.5, 5} s × lane options × lane time) with its simulated outcome. We clone the
world at t0 to B = number of candidates, give each world its candidate with one ``do`` of (B,) arrays, roll out
the horizon in one call, and compare the outcome of the affected car.

With ``WorldConfig.reference()`` every candidate without a collision matches to ~1e-13 (tolerance 1e-6 relative),
and exactly the reference's candidates collide (max |F_env| > 1000 N: 216 of car 1's 513). The outcomes of colliding
candidates are not compared: they depend on the reference's contact-geometry defects (docs/deviations.md, "Contacts"),
one of which reads
memory after an array ("corner 4"), so they cannot be reproduced; crashes are also chaotic. Our default contact model
(least penetration) detects the same 216 colliding candidates; the corner rule with exact geometry detects fewer
(its sideways contact direction lets cars pass through each other, see ``WorldConfig.contact_model``).
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_data import REFERENCE, STEM, read_design

from simcars.envs import Action, World, WorldConfig
from simcars.replay import read_highd

#: design file → (car, t0 ms, horizon ms)
DESIGNS = {
    "reward_learning_design_car1_action2.csv": (1, 12880, 3360),
    "reward_learning_design_car3_action1.csv": (3, 9040, 3360),
    "reward_learning_design_car4_action1.csv": (4, 10000, 3360),
}
FORCE_LIMIT = 1000.0


@pytest.fixture(scope="module")
def recording():
    return read_highd(REFERENCE / "synthetic_scene", STEM)


def simulate_design(recording, name: str, config: WorldConfig):
    car, t0, horizon = DESIGNS[name]
    design = read_design(name)
    start = int(t0 / 40) + 1
    world = World.from_recording(recording, start, config=config).clone(len(design["speed_val"]))
    world.do(car, Action(speed=design["speed_val"], speed_frame=start + design["speed_time_off_s"] * 25,
                         lane=design["lane_val"].astype(int) + 1, lane_frame=start + design["lane_time_off_s"] * 25),
             start)
    outcome = world.rollout(int(horizon / 40), [car])
    return design, outcome


@pytest.mark.parametrize("name", sorted(DESIGNS))
def test_candidates_match_reference_without_collisions(recording, name):
    design, outcome = simulate_design(recording, name, WorldConfig.reference())
    ours_collide = outcome.max_env_force[:, 0] > FORCE_LIMIT
    reference_collide = design["max_env_force_mag"] > FORCE_LIMIT
    np.testing.assert_array_equal(ours_collide, reference_collide)
    calm = ~reference_collide
    assert calm.sum() >= 297
    pairs = {"lane_transitions": outcome.lane_transitions, "final_speed": outcome.final_speed,
             "dist_headway": outcome.dist_headway, "max_env_force_mag": outcome.max_env_force,
             "action_done": outcome.action_done}
    for column, ours in pairs.items():
        expected = design[column][calm]
        got = ours[calm, 0].astype(np.float64)
        assert np.all(np.abs(got - expected) <= 1e-6 * np.maximum(1.0, np.abs(expected))), column


def test_default_contact_model_detects_the_reference_collisions(recording):
    name = "reward_learning_design_car1_action2.csv"
    design, outcome = simulate_design(recording, name, WorldConfig())
    reference_collide = design["max_env_force_mag"] > FORCE_LIMIT
    assert reference_collide.sum() == 216
    np.testing.assert_array_equal(outcome.max_env_force[:, 0] > FORCE_LIMIT, reference_collide)
    calm = ~reference_collide
    np.testing.assert_allclose(outcome.final_speed[calm, 0], design["final_speed"][calm], atol=1e-3)
