"""Which pairs a twin-world test is about (``twins`` module docstring): the action of a causing agent C in force
at an affected action's start (``causing_action``, ``CausingAction``) and the action C keeps in the counterfactual
world (``kept_action``, ``held_action``), the affected action with its horizon and causes (``affected_action``,
``AffectedAction``), and the recorded followers of A that yield to its candidates (``recorded_followers``).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from simcars.envs.world import (
    GAP_RANGE,
    BodyMode,
    TimedAction,
    World,
    recorded_speed,
)
from simcars.replay import ConfigError, Recording, SceneError

from .profiles import (
    action_horizon,
)

__all__ = ["AffectedAction", "CausingAction", "action_in_force", "affected_action", "causing_action", "held_action",
           "kept_action", "recorded_followers"]


def action_in_force(actions: Sequence[TimedAction], frame: int, first_action: bool = True) -> int | None:
    """Index k of the action in force at ``frame`` (start_k < frame and (k last or start_{k+1} ≥ frame)), or None;
    with ``first_action`` False action 0 is never a cause (the reference; docs/deviations.md, "First actions")."""
    for k in range(0 if first_action else 1, len(actions)):
        if actions[k].start_frame < frame and (k == len(actions) - 1 or actions[k + 1].start_frame >= frame):
            return k
    return None


def held_action(recording: Recording, agent_id: int, action: TimedAction) -> TimedAction:
    """What an agent did before its first extracted ``action``, as far as the record shows: keep the recorded
    longitudinal speed (m/s, at least 0) and the lane of the action's start, from that start on."""
    track = recording.track(agent_id)
    start = int(action.start_frame)
    speed = recorded_speed(track, recording.meta.dataset, recording.meta.frame_rate)[start - track.first_frame]
    return TimedAction(start, max(float(speed), 0.0), start, action.lane, start)


def kept_action(recording: Recording, agent_id: int, actions: Sequence[TimedAction], index: int) -> TimedAction:
    """The action an agent keeps in the counterfactual of its action ``index``: action ``index`` − 1, or for
    action 0 its ``held_action``."""
    return actions[index - 1] if index else held_action(recording, agent_id, actions[0])


@dataclass(frozen=True)
class CausingAction:
    """Agent ``agent_id``'s action ``index`` (``action``) in force at the affected action's start, and the
    previous action it keeps in the counterfactual world; the intervention starts at ``start_frame`` = t_c."""

    agent_id: int
    index: int
    action: TimedAction
    previous: TimedAction
    later: tuple[TimedAction, ...] = ()

    @property
    def start_frame(self) -> int:
        return int(self.action.start_frame)


def causing_action(recording: Recording, agent_id: int, actions: Sequence[TimedAction], frame: int,
                   first_action: bool = True, after_log: bool = False) -> CausingAction | None:
    """The CausingAction of ``agent_id`` at affected frame ``frame``, or None when it has no action in force (none
    but action 0 when ``first_action`` is False), its record does not cover ``frame`` (it has left the field of
    view; with ``after_log`` — the World continues logs, ``WorldConfig.continue_logs`` — it is still a cause), or
    its action starts where it cannot be simulated. The previous action is ``kept_action``."""
    k = action_in_force(actions, frame, first_action)
    if k is None:
        return None
    track = recording.track(agent_id)
    start = int(actions[k].start_frame)
    if (track.last_frame < frame and not after_log) or not track.first_frame < start < track.last_frame:
        return None
    return CausingAction(int(agent_id), k, actions[k], kept_action(recording, agent_id, actions, k),
                         tuple(actions[k + 1:]))


@dataclass(frozen=True)
class AffectedAction:
    """An affected action to test: agent ``agent_id``'s action ``index`` (``action``, from t_a), its horizon H
    (frames) and the causing actions in force at t_a."""

    agent_id: int
    index: int
    action: TimedAction
    horizon: int
    causes: tuple[CausingAction, ...]

    @property
    def start_frame(self) -> int:
        return int(self.action.start_frame)

    @property
    def end_frame(self) -> int:
        return self.start_frame + self.horizon

    @property
    def key(self) -> tuple[int, int]:
        return self.agent_id, self.index


def recorded_followers(world: World, agent: int, among: Collection[int], row: int = 0) -> list[int]:
    """The bodies ``among`` (ids) that are RECORDED in ``world``'s state and follow ``agent`` in its lane in world
    ``row`` now: centre behind A's along A's heading, within 100 m, lateral offset below the half-width sum (``twins``
    module docstring, "Followers")."""
    s, g = world.state, world.geometry
    a = world.column(agent)
    dx, dy = s.px[row] - s.px[row, a], s.py[row] - s.py[row, a]
    along = s.cos_h[row, a] * dx + s.sin_h[row, a] * dy
    across = -s.sin_h[row, a] * dx + s.cos_h[row, a] * dy
    behind = (along < 0) & (along >= -GAP_RANGE) & (np.abs(across) < g.half_width + g.half_width[a])
    behind &= (s.present[row] == 1) & (world.modes[row] == BodyMode.RECORDED)
    behind[a] = False
    return [int(i) for i in world.body_ids[behind] if int(i) in among]


def affected_action(recording: Recording, agent_id: int, actions: Sequence[TimedAction], index: int,
                    causes: Sequence[CausingAction] = (), max_horizon: int | None = None) -> AffectedAction:
    """The AffectedAction of action ``index`` of ``agent_id``'s extracted ``actions`` with ``causes`` and a horizon
    of at most ``max_horizon`` frames (``profiles.action_horizon``), checked: SceneError when it cannot be planned,
    ConfigError for a cause that cannot precede it."""
    start = int(actions[index].start_frame)
    horizon = action_horizon(recording, agent_id, actions, index, max_horizon)
    track = recording.track(agent_id)
    if horizon < 1 or not track.first_frame < start < track.last_frame:
        raise SceneError(f"action {index} of body {agent_id} (frame {start}, horizon {horizon}) cannot be planned: "
                         f"it must start inside the body's life {track.first_frame}..{track.last_frame}, before its "
                         f"end")
    for cause in causes:
        if cause.agent_id == agent_id or not cause.start_frame < start:
            raise ConfigError(f"cause {cause.agent_id} action {cause.index} (frame {cause.start_frame}) cannot cause "
                              f"body {agent_id}'s action at frame {start}")
    return AffectedAction(int(agent_id), int(index), actions[index], horizon, tuple(causes))
