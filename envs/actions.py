"""Action types of the environments, chosen by name (``action_type``): how an agent's action becomes a
controller input of the World, held for one decision interval.

``goal`` — a speed goal index × a lane change {0: left, 1: keep, 2: right} (``Discrete(n·3)``: index = speed
index·3 + lane change, or ``MultiDiscrete([n, 3])``). At decision frame b the agent's controller gets the Action
(speed goal ``speed_goals[i]`` m/s by b + ``goal_time``, lane goal L by the same time; docs/method.md, "The
controller"), which the World executes for every frame of the interval (``World.do_many``). L is relative to the agent's
current goal lane (highway-env's target-lane rule, so "keep" during a lane change does not undo it;
``update_lane_goals``): the lane containing the centre at the agent's first decision; kept while the centre is on its
carriageway; replaced by the lane containing the centre once the car has moved on along successors (lanelet maps); then
"left" / "right" take its left / right neighbour where one exists. At a fork the controller follows the successor chain
nearest its look-ahead point (``lanes.LaneIndex``): the goal action has no "turn" choice.

``continuous`` — (torque, steer) in [-1, 1]²: motor torque = torque·3260 N·m and steering angle = steer·0.616 rad
(the controller's clamps), applied directly in every frame of the interval (``World.step(torque=, steer=)``). The
agent's controller meanwhile holds a "keep speed and lane" goal (its speed at b, its goal lane), which is what the
'reactive' background's planner predicts for it.

A recorded driver's extracted action (``world.extract_actions``: speed goal m/s, lane goal) becomes the goal action
whose speed goal is the nearest one (``GoalAction.nearest_speed_index``) and whose lane change moves the agent's goal
lane towards the lane goal (``lane_change_towards``).

A live agent missing from the action dict repeats its previous action (goal time renewed); one that never acted
keeps its speed (m/s, exactly) and lane.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from simcars.replay import ConfigError

from .world import MAX_STEER, MAX_TORQUE, LaneIndex

__all__ = ["ContinuousAction", "GoalAction", "LANE_CHANGES", "action_type", "lane_change_towards", "update_lane_goals"]

#: Lane changes of the goal action, by value.
LANE_CHANGES = ("left", "keep", "right")
LEFT, KEEP, RIGHT = 0, 1, 2


class GoalAction:
    """The ``goal`` action type (module docstring)."""

    name = "goal"

    def __init__(self, speed_goals: Sequence[float], goal_space: str = "discrete"):
        self.speed_goals = np.asarray(speed_goals, dtype=np.float64)
        self.goal_space = goal_space

    def space(self) -> spaces.Space:
        n = len(self.speed_goals)
        if self.goal_space == "multidiscrete":
            return spaces.MultiDiscrete([n, len(LANE_CHANGES)])
        return spaces.Discrete(n * len(LANE_CHANGES))

    def encode(self, speed_index: int, change: int = KEEP):
        """The action value for speed goal index ``speed_index`` and lane change ``change`` (0 left, 1 keep,
        2 right)."""
        if self.goal_space == "multidiscrete":
            return np.array([speed_index, change], dtype=np.int64)
        return int(speed_index) * len(LANE_CHANGES) + int(change)

    def nearest_speed_index(self, speed: float) -> int:
        """Index of the speed goal nearest ``speed`` (m/s; the first of equals)."""
        return int(np.argmin(np.abs(self.speed_goals - speed)))

    def decode(self, values: list, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """(speed goal m/s (K,), lane change (K,)) of K action values; ConfigError naming the agent of a bad one."""
        n = len(self.speed_goals)
        if self.goal_space == "multidiscrete":
            array = _integers(values, names, (2,))
            bad = (array[:, 0] < 0) | (array[:, 0] >= n) | (array[:, 1] < 0) | (array[:, 1] > 2)
            index, change = array[:, 0], array[:, 1]
        else:
            array = _integers(values, names, ())
            bad = (array < 0) | (array >= n * 3)
            index, change = array // 3, array % 3
        if bad.any():
            k = int(np.nonzero(bad)[0][0])
            raise ConfigError(f"action {values[k]!r} of agent {names[k]} is outside its action space {self.space()}")
        return self.speed_goals[index], change


class ContinuousAction:
    """The ``continuous`` action type (module docstring)."""

    name = "continuous"

    def space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def decode(self, values: list, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """(torque N·m (K,), steer rad (K,)) of K actions, clipped to [-1, 1] first; ConfigError for a bad one."""
        try:
            array = np.array(values, dtype=np.float64).reshape(len(values), 2)
        except (TypeError, ValueError):
            k = next((k for k, v in enumerate(values) if np.size(v) != 2), 0)
            raise ConfigError(f"action {values[k]!r} of agent {names[k]} must be (torque, steer) in [-1, 1]") from None
        finite = np.isfinite(array).all(axis=1)
        if not finite.all():
            k = int(np.argmin(finite))
            raise ConfigError(f"action {values[k]!r} of agent {names[k]} must be finite (torque, steer) in [-1, 1]")
        array = np.clip(array, -1.0, 1.0)
        return array[:, 0] * MAX_TORQUE, array[:, 1] * MAX_STEER


def _integers(values: list, names: list[str], shape: tuple) -> np.ndarray:
    try:
        array = np.array(values)
    except (TypeError, ValueError):
        array = np.array([], dtype=object)
    if array.shape != (len(values),) + shape or array.dtype.kind not in "iub":
        if array.dtype.kind == "f" and array.shape == (len(values),) + shape and np.all(array == np.round(array)):
            return array.astype(np.int64)
        k = next((k for k, v in enumerate(values) if np.shape(v) != shape
                  or np.asarray(v).dtype.kind not in "iu"), 0)
        raise ConfigError(f"action {values[k]!r} of agent {names[k]} must be " +
                          ("an integer" if not shape else f"{shape[0]} integers"))
    return array.astype(np.int64)


def action_type(name: str, speed_goals: Sequence[float], goal_space: str):
    """The action type called ``name`` ('goal' or 'continuous')."""
    if name == "goal":
        return GoalAction(speed_goals, goal_space)
    if name == "continuous":
        return ContinuousAction()
    raise ConfigError(f"unknown action type {name!r}; types are ['goal', 'continuous']")


_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def lateral_groups(lanes: LaneIndex) -> np.ndarray:
    """(L,) id of each lane's lateral group: lanes connected through left / right neighbours (one carriageway of
    a highD road; one cross-section of a lanelet road)."""
    groups = np.arange(len(lanes))
    changed = True
    while changed:
        changed = False
        for neighbour in (lanes.left, lanes.right):
            has = neighbour >= 0
            lowest = np.minimum(groups[has], groups[neighbour[has]])
            if np.any(lowest != groups[has]) or np.any(lowest != groups[neighbour[has]]):
                changed = True
            groups[has] = lowest
            np.minimum.at(groups, neighbour[has], lowest)
    return groups


def lane_tables(lanes: LaneIndex) -> tuple[np.ndarray, np.ndarray]:
    """Lookup tables of ``update_lane_goals``, indexed by lane index with a last row for −1 (no lane), cached per
    LaneIndex: ``same_group`` (L + 1, L) bool, lane j is in the lateral group of lane i (row −1: none);
    ``moves`` (L + 1, 3), the goal lane after change 0 left / 1 keep / 2 right from lane i (the lane itself where
    the neighbour does not exist; row −1: −1)."""
    tables = _TABLES.get(lanes)
    if tables is None:
        groups = lateral_groups(lanes)
        same_group = np.zeros((len(lanes) + 1, len(lanes)), dtype=bool)
        same_group[:-1] = groups[:, None] == groups[None, :]
        own = np.arange(len(lanes))
        moves = np.full((len(lanes) + 1, len(LANE_CHANGES)), -1, dtype=np.int64)
        moves[:-1, LEFT] = np.where(lanes.left >= 0, lanes.left, own)
        moves[:-1, KEEP] = own
        moves[:-1, RIGHT] = np.where(lanes.right >= 0, lanes.right, own)
        tables = _TABLES[lanes] = (same_group, moves)
    return tables


def update_lane_goals(goal: np.ndarray, containing: np.ndarray, lanes: LaneIndex,
                      change: np.ndarray | None = None) -> np.ndarray:
    """New goal lane indices (K,) of K agents (module docstring): the goal is kept while a lane of its lateral
    group (itself or a lane reached through neighbours) contains the centre, so a lane change in progress is not
    undone; otherwise (no goal yet, or the car has moved on to a successor lanelet or another road) it becomes the
    first lane containing the centre. Then ``change`` moves it to its left / right neighbour where one exists.

    Args:
        goal: (K,) current goal lane index, −1 none yet.  containing: (K, L) lanes containing each centre.
        lanes: the World's LaneIndex.  change: (K,) lane change 0 left / 1 keep / 2 right (None: keep).
    Returns (K,) lane indices, −1 where the agent has no goal and is on no lane.
    """
    goal = np.asarray(goal, dtype=np.int64)
    if containing.shape[1] == 0:
        return goal.copy()
    same_group, moves = lane_tables(lanes)
    related = (containing & same_group[goal]).any(axis=1)
    goal = np.where(containing.any(axis=1) & ~related, np.argmax(containing, axis=1), goal)
    return goal if change is None else moves[goal, change]


def lane_change_towards(goal: np.ndarray, target: np.ndarray, lanes: LaneIndex) -> np.ndarray:
    """(K,) lane changes (0 left / 1 keep / 2 right) that move K agents' goal lanes towards lanes they are asked
    for: left / right where ``target`` is the goal's left / right neighbour, keep otherwise (the goal itself, a
    lane of the goal's successor chain, a lane two or more away, another road, or no lane).

    Args:
        goal: (K,) goal lane indices as ``update_lane_goals`` leaves them without a change (−1: none).
        target: (K,) lane indices asked for, e.g. an extracted action's lane goal (−1: none).
        lanes: the World's LaneIndex.
    """
    goal = np.asarray(goal, dtype=np.int64)
    target = np.asarray(target, dtype=np.int64)
    change = np.full(goal.shape, KEEP, dtype=np.int64)
    if len(lanes) == 0:
        return change
    moves = lane_tables(lanes)[1]
    moved = (target >= 0) & (target != goal)
    change[moved & (moves[goal, LEFT] == target)] = LEFT
    change[moved & (moves[goal, RIGHT] == target)] = RIGHT
    return change
