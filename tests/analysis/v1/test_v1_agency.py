"""SimCARS v1 agency (docs/simcars-v1.md, "Agency"): linked agency loss, and each causal type produced by a hand-made
collision scene simulated in its four worlds."""

from __future__ import annotations

import numpy as np
import pytest
from v1_scenes import COLLISION_SCENES, analyse, pair_index

from simcars.analysis.v1.agency import AGENCY_TYPES, linked_loss
from simcars.analysis.v1.simulator import NEVER
from simcars.analysis.v1.worlds import WORLDS


def test_linked_loss_means_losing_agency_at_the_same_step_of_the_window():
    loss = np.array([[12, 12], [12, 13], [12, NEVER], [3, 5], [3, 15], [12, 12]])
    first = np.array([10, 10, 10, 10, 10, 13])
    last = np.full(6, 20)
    # same step; different steps; only one; both before the window; one before, one in it; both at its start:
    assert linked_loss(loss, first, last).tolist() == [True, False, False, True, False, True]
    assert not linked_loss(np.array([[25, 25]]), np.array([10]), np.array([20]))[0]      # after the window
    assert not linked_loss(np.array([[5, 5]]), np.array([21]), np.array([20]))[0]        # empty window


# which worlds end in a collision of the two cars: CE, C¬E, ¬CE, ¬C¬E
EXPECTED_LOSSES = {"active": [False, True, False, False], "passive": [False, False, True, False],
                   "facilitation": [False, False, True, True], "mutual": [False, True, False, True]}


@pytest.mark.parametrize("kind", AGENCY_TYPES)
def test_each_agency_type_from_a_collision_scene(kind):
    analysis = analyse(*COLLISION_SCENES[kind]())
    pair = pair_index(analysis, 1, 2, 2, 2)
    assert dict(zip(WORLDS, analysis.losses[pair].tolist())) == dict(zip(WORLDS, EXPECTED_LOSSES[kind]))
    assert {name: bool(flags[pair]) for name, flags in analysis.types.items()} == \
        {name: name == kind for name in AGENCY_TYPES}
    linked = kind in ("active", "passive")                  # facilitation and mutual veto the link
    assert analysis.passed("agency", 0.5)[pair] == linked
    assert (2 in analysis.links("agency", 0.5).get(1, [])) == linked
