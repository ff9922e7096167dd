"""The goal action's lane change towards a lane asked for (``simcars.envs.actions.lane_change_towards``), on the
built-in highD road: lanes 2, 3, 4 one carriageway (4 the left neighbour of 3, 2 its right), 6, 7, 8 the other."""

from __future__ import annotations

import numpy as np
import pytest

from simcars.envs.actions import KEEP, LEFT, RIGHT, lane_change_towards, update_lane_goals
from simcars.envs.env_data import load_recording
from simcars.envs.world import LaneIndex
from simcars.replay import RoadMap


@pytest.fixture(scope="module")
def lanes() -> LaneIndex:
    return LaneIndex(load_recording("highd").road_map)


def index(lanes: LaneIndex, lane_id: int) -> int:
    return int(np.nonzero(lanes.ids == lane_id)[0][0])


@pytest.mark.parametrize("goal, target, change", [
    (3, 4, LEFT), (3, 2, RIGHT), (3, 3, KEEP), (2, 4, KEEP),      # a neighbour; the goal itself; two lanes away
    (3, 7, KEEP), (7, 6, LEFT), (7, 8, RIGHT), (2, 3, LEFT), (4, 3, RIGHT),   # another carriageway; the others
])
def test_a_neighbour_asked_for_is_a_lane_change_and_anything_else_keeps(lanes, goal, target, change):
    goals, targets = np.array([index(lanes, goal)]), np.array([index(lanes, target)])
    assert lane_change_towards(goals, targets, lanes).tolist() == [change]


def test_no_goal_or_no_target_keeps(lanes):
    three = index(lanes, 3)
    assert lane_change_towards(np.array([-1, three, -1]), np.array([three, -1, -1]), lanes).tolist() == [KEEP] * 3
    assert lane_change_towards(np.array([-1]), np.array([-1]), LaneIndex(RoadMap([]))).tolist() == [KEEP]


def test_the_change_takes_the_goal_lane_to_the_neighbour_asked_for(lanes):
    """What the environment does with the change (``update_lane_goals``) lands on the target lane."""
    goals = np.array([index(lanes, i) for i in (3, 3, 7, 7)])
    targets = np.array([index(lanes, i) for i in (4, 2, 6, 8)])
    containing = np.zeros((4, len(lanes)), dtype=bool)
    containing[np.arange(4), goals] = True                       # each car in its goal lane
    change = lane_change_towards(goals, targets, lanes)
    assert update_lane_goals(goals, containing, lanes, change).tolist() == targets.tolist()
