"""Interventions on a World: ``do`` (an action from a frame on, with later actions ``then=``, the causing car's
torque clamp and gap keeping, right of way), ``do_many``, ``remove`` and the restart of outcome accumulators.

``Interventions`` is a base class of ``World``: it writes the action fields of the World's state; the schedules
of later actions (``then=``) are applied by ``stepping`` at the start of their frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from simcars.replay import ConfigError, SceneError

from .arguments import integer, per_world
from .indices import (
    _CONTROLLED,
    _CUMLT,
    _FLG,
    _FVG,
    _KG,
    _LASTLT,
    _LG,
    _MAXEF,
    _MAXFF,
    _MODE,
    _OSTART,
    _PRESENT,
    _REMOVED,
    _ROW,
    _SCHED,
    _START,
    _TMIN,
    _VG,
)
from .state import Action, BodyMode, WorldState

if TYPE_CHECKING:
    from simcars.replay import Recording

    from .lanes import LaneIndex
    from .recorded import RecordedStates
    from .world_config import WorldConfig


class Interventions:
    """The intervention methods of ``World`` (see the module docstring)."""

    # The attributes of the World (``World.__init__``) and the members of ``World`` used here.
    recording: Recording
    body_ids: np.ndarray
    recorded: RecordedStates
    lane_index: LaneIndex
    config: WorldConfig
    state: WorldState
    _column: dict[int, int]
    _schedules: list[dict[int, tuple[float, float, int, float]]]

    if TYPE_CHECKING:
        @property
        def frame(self) -> int: ...

        @property
        def batch_size(self) -> int: ...

        @property
        def num_bodies(self) -> int: ...

        def column(self, body_id: int) -> int: ...

    def do(self, body_id: int, action: Action, from_frame: int, *, worlds=None, causing: bool = False,
           right_of_way: bool = False, then: Sequence[tuple[int, Action]] = ()) -> None:
        """Intervene on body ``body_id``'s controller input: from ``from_frame`` it is CONTROLLED with ``action``.

        A body still following its log at ``from_frame`` is simulated from its recorded state there (docs/method.md,
        "Integration": the first step uses the recorded accelerations; controller forces act from the next step), so
        ``from_frame`` must lie inside its recorded life, not at its first or last frame (where the recorded
        acceleration does not exist), and not before the current frame. A body already being simulated gets the
        new action at once (``from_frame`` must be the current frame). Either way its outcome accumulators
        restart at ``from_frame``.

        Args:
            body_id: track id.  action: the Action (fields scalar or shaped (number of selected worlds,)).
            from_frame: integer frame.  worlds: which worlds (index array, slice or bool mask; default all).
            causing: use ``config.causing_min_torque`` as the body's lower torque clamp (the causing car of a
                counterfactual) instead of ``config.min_torque``, and keep a gap to the bodies ahead if
                ``config.causing_keeps_gap``.
            right_of_way: only the contacts the body is at fault for act on it (``contacts`` "Fault"): a body
                that drives into it from behind or from the side pushes it no more than it would have had that
                driver reacted — what the recorded drivers around a planned car, replaying their logs, cannot do
                for its alternative actions. Its F_env, τ_env and so max |F_env| count only those contacts.
            then: later actions ``(frame, Action)`` (scalar fields, frames ascending after ``from_frame``): the body
                switches to each at the start of its frame (its goals only; the outcome accumulators run on), in
                every selected world and every world later cloned from them — e.g. a simulated car following its
                extracted actions.
        Raises SceneError for an unknown body or a frame outside its life, ConfigError for bad actions.
        """
        column = self.column(body_id)
        from_frame = integer(from_frame, "from_frame")
        selected = self._worlds(worlds)
        speed, speed_frame, lane_frame, lane_goal = self._goals(body_id, action, len(selected))
        running = self._check_start(body_id, column, from_frame, selected)
        it, r = self.state.ints, self.state.real
        starting = selected[~running]
        it[_MODE, selected, column] = BodyMode.CONTROLLED
        it[_START, starting, column] = from_frame
        r[_FVG, selected, column] = speed_frame
        it[_LG, selected, column] = lane_goal
        r[_FLG, selected, column] = lane_frame
        r[_VG, selected, column] = speed
        r[_TMIN, selected, column] = self.config.causing_min_torque if causing else self.config.min_torque
        it[_KG, selected, column] = int(causing and self.config.causing_keeps_gap)
        it[_ROW, selected, column] = int(right_of_way)
        it[_SCHED, selected, column] = self._schedule(body_id, from_frame, then)
        self._reset_outcome(selected, column, from_frame)

    def _goals(self, body_id: int, action: Action, count: int) -> tuple[np.ndarray, ...]:
        """``do``'s checked goals of ``action`` for ``count`` worlds: speed goal, its frame, lane goal frame and lane
        goal (lane index, −1 for none) — ``_many_goals`` with the one body in every entry."""
        return self._many_goals([body_id] * count, action, count)

    def _check_start(self, body_id: int, column: int, from_frame: int, selected: np.ndarray) -> np.ndarray:
        """``do``'s check that ``body_id`` can take an action from ``from_frame`` in the ``selected`` worlds; the
        (selected,) mask of the worlds where it is already simulated."""
        if from_frame < self.frame:
            raise SceneError(f"cannot intervene on body {body_id} at frame {from_frame}: the world is already at "
                             f"frame {self.frame}")
        it = self.state.ints
        if np.any(it[_MODE, selected, column] == BodyMode.REMOVED):
            raise SceneError(f"body {body_id} was removed from the world; it cannot be controlled again")
        running = (it[_MODE, selected, column] == BodyMode.CONTROLLED) & (it[_START, selected, column] < self.frame)
        if running.any() and from_frame != self.frame:
            raise SceneError(f"body {body_id} is already simulated; a new action applies from the current frame "
                             f"{self.frame}, not {from_frame}")
        if not running.all():
            track = self.recording.track(body_id)
            if not track.first_frame < from_frame < track.last_frame or from_frame > self.recorded.last_frame:
                raise SceneError(
                    f"body {body_id} cannot be simulated from frame {from_frame}: a simulation starts where the "
                    f"recorded acceleration exists, frames {track.first_frame + 1}..{track.last_frame - 1} of "
                    f"its life {track.first_frame}..{track.last_frame}"
                    + (f" within the world's data (to frame {self.recorded.last_frame})"
                       if from_frame > self.recorded.last_frame else ""))
        return running

    def do_many(self, body_ids: Sequence[int], action: Action, from_frames) -> None:
        """``do`` for K bodies at once, in every world: body ``body_ids[k]`` gets the k-th value of each field of
        ``action`` (arrays shaped (K,); ``lane=None``: no lane goal for any) from frame ``from_frames[k]`` (an
        integer or (K,) integers). The rules and errors are those of ``do`` (``causing=False``), checked for every
        body before any is changed; vectorised, for environments that act on many bodies each decision step."""
        known = self._column
        columns = np.array([known[i] if i in known else self.column(i) for i in body_ids], dtype=np.int64)
        count = len(columns)
        if count == 0:
            return
        if len(set(columns.tolist())) != count:
            raise ConfigError(f"body ids must be distinct, got {list(body_ids)}")
        speed, speed_frame, lane_frame, lane_goal = self._many_goals(body_ids, action, count)
        starts = _start_frames(from_frames, count)
        running = self._check_many_starts(body_ids, columns, starts)
        it, r = self.state.ints, self.state.real
        it[_MODE][:, columns] = _CONTROLLED
        it[_START][:, columns] = np.where(running, it[_START][:, columns], starts)
        r[_FVG][:, columns] = speed_frame
        it[_LG][:, columns] = lane_goal
        r[_FLG][:, columns] = lane_frame
        r[_VG][:, columns] = speed
        r[_TMIN][:, columns] = self.config.min_torque
        it[_KG][:, columns] = 0
        it[_ROW][:, columns] = 0
        it[_SCHED][:, columns] = -1
        it[_OSTART][:, columns] = starts
        it[_CUMLT][:, columns] = np.where(starts == self.frame, it[_LASTLT][:, columns], 0)
        r[_MAXEF][:, columns] = 0.0
        r[_MAXFF][:, columns] = 0.0

    def _many_goals(self, body_ids: Sequence[int], action: Action, count: int) -> tuple[np.ndarray, ...]:
        """``do_many``'s checked goals of ``action`` for ``count`` bodies (those of ``_goals``)."""
        speed = per_world(action.speed, count, "speed goal", float)
        if not (np.isfinite(speed) & (speed >= 0)).all():
            k = int(np.argmin(np.isfinite(speed) & (speed >= 0)))
            raise ConfigError(f"speed goal of body {body_ids[k]} must be a finite speed >= 0 m/s, got {speed[k]}")
        speed_frame = per_world(action.speed_frame, count, "speed goal frame", float)
        lane_frame = speed_frame if action.lane_frame is None else per_world(action.lane_frame, count,
                                                                             "lane goal frame", float)
        for name, value in (("speed goal frame", speed_frame), ("lane goal frame", lane_frame)):
            if not np.all(np.isfinite(value)):
                k = int(np.argmin(np.isfinite(value)))
                raise ConfigError(f"{name} of body {body_ids[k]} must be a finite frame index, got {value[k]}")
        if action.lane is None:
            lane_goal = np.full(count, -1, dtype=np.int64)
        else:
            lane_ids = per_world(action.lane, count, "lane goal", int)
            lane_goal = self._lane_indices(lane_ids)
            if np.any(lane_goal < 0):
                k = int(np.argmin(lane_goal >= 0))
                raise ConfigError(f"lane goal {lane_ids[k]} of body {body_ids[k]} is not a lane of the map; lanes "
                                  f"are {sorted(int(i) for i in self.lane_index.ids)}")
        return speed, speed_frame, lane_frame, lane_goal

    def _check_many_starts(self, body_ids: Sequence[int], columns: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """``do_many``'s checks of the start frames (those of ``_check_start``); the (B, K) mask of the entries
        already simulated."""
        it = self.state.ints
        mode = it[_MODE][:, columns]
        if np.any(starts < self.frame):
            k = int(np.argmax(starts < self.frame))
            raise SceneError(f"cannot intervene on body {body_ids[k]} at frame {starts[k]}: the world is "
                             f"already at frame {self.frame}")
        if (mode == _REMOVED).any():
            k = int(np.nonzero((mode == _REMOVED).any(axis=0))[0][0])
            raise SceneError(f"body {body_ids[k]} was removed from the world; it cannot be controlled again")
        running = (mode == _CONTROLLED) & (it[_START][:, columns] < self.frame)                # (B, K)
        late = running.any(axis=0) & (starts != self.frame)
        if late.any():
            k = int(np.nonzero(late)[0][0])
            raise SceneError(f"body {body_ids[k]} is already simulated; a new action applies from the current frame "
                             f"{self.frame}, not {starts[k]}")
        starting = ~running.all(axis=0)
        if starting.any():
            first, last = self._lives()[columns].T
            bad = starting & ((starts <= first) | (starts >= last) | (starts > self.recorded.last_frame))
            if bad.any():
                k = int(np.nonzero(bad)[0][0])
                raise SceneError(f"body {body_ids[k]} cannot be simulated from frame {starts[k]}: a simulation "
                                 f"starts where the recorded acceleration exists, frames {first[k] + 1}.."
                                 f"{last[k] - 1} of its life {first[k]}..{last[k]} (and within the world's data, to "
                                 f"frame {self.recorded.last_frame})")
        return running

    def _schedule(self, body_id: int, from_frame: int, then: Sequence[tuple[int, Action]]) -> int:
        """Index of a new schedule of later actions (−1 for none), checked: frame → (v_g, t_vg, lane index, t_Lg).
        Schedules are shared by the World and its clones (they only grow)."""
        if not then:
            return -1
        table: dict[int, tuple[float, float, int, float]] = {}
        previous = from_frame
        for frame, action in then:
            frame = integer(frame, "scheduled action frame")
            if frame <= previous:
                raise ConfigError(f"scheduled actions of body {body_id} must come at ascending frames after "
                                  f"{from_frame}, got frame {frame} after {previous}")
            speed, speed_frame = float(action.speed), float(action.speed_frame)
            lane_frame = speed_frame if action.lane_frame is None else float(action.lane_frame)
            if not (math.isfinite(speed) and speed >= 0 and math.isfinite(speed_frame) and math.isfinite(lane_frame)):
                raise ConfigError(f"scheduled action of body {body_id} at frame {frame} needs a finite speed goal >= 0 "
                                  f"m/s and finite goal frames, got {action}")
            lane = -1 if action.lane is None else self.lane_index.index_of(int(action.lane))
            if action.lane is not None and lane < 0:
                raise ConfigError(f"scheduled lane goal {action.lane} of body {body_id} is not a lane of the map")
            table[frame] = (speed, speed_frame, lane, lane_frame)
            previous = frame
        self._schedules.append(table)
        return len(self._schedules) - 1

    def _apply_schedules(self, frame: int) -> None:
        """Switch the bodies whose schedule has an action at ``frame`` to it (``do``'s ``then``)."""
        it, r = self.state.ints, self.state.real
        for index, table in enumerate(self._schedules):
            goal = table.get(frame)
            if goal is None:
                continue
            worlds, bodies = np.nonzero((it[_SCHED] == index) & (it[_MODE] == _CONTROLLED))
            r[_VG][worlds, bodies], r[_FVG][worlds, bodies] = goal[0], goal[1]
            it[_LG][worlds, bodies], r[_FLG][worlds, bodies] = goal[2], goal[3]

    def _lane_indices(self, lane_ids: np.ndarray) -> np.ndarray:
        """Lane indices of lane ids (−1 for ids the map does not have), vectorised."""
        ids = self.lane_index.ids
        if len(ids) == 0:
            return np.full(len(lane_ids), -1, dtype=np.int64)
        order = np.argsort(ids, kind="stable")
        position = np.minimum(np.searchsorted(ids[order], lane_ids), len(ids) - 1)
        found = ids[order][position] == lane_ids
        return np.where(found, order[position], -1).astype(np.int64)

    def _lives(self) -> np.ndarray:
        """(N, 2) first and last recorded frame of every body (cached)."""
        lives = self.__dict__.get("_life_frames")
        if lives is None:
            lives = np.array([[self.recording.tracks[int(i)].first_frame, self.recording.tracks[int(i)].last_frame]
                              for i in self.body_ids], dtype=np.int64).reshape(-1, 2)
            self.__dict__["_life_frames"] = lives
        return lives

    def remove(self, body_id: int, *, worlds=None) -> None:
        """Take body ``body_id`` out of the given worlds (default all) for good, from the current frame on: it is
        absent from now (no presence, no contacts, no headway partner) and never follows its log or a controller
        again (mode REMOVED). For bodies that crashed or left the road in an environment."""
        column = self.column(body_id)
        selected = self._worlds(worlds)
        it = self.state.ints
        it[_MODE, selected, column] = BodyMode.REMOVED
        it[_PRESENT, selected, column] = 0
        self.state.lanes[selected, column] = False

    def reset_outcome(self, body_ids: Sequence[int] | None = None) -> None:
        """Restart the outcome accumulators of the given bodies (default all) at the current frame."""
        columns = np.arange(self.num_bodies) if body_ids is None else np.array(
            [self.column(i) for i in body_ids], dtype=np.int64)
        it, r = self.state.ints, self.state.real
        it[_OSTART][:, columns] = self.frame
        it[_CUMLT][:, columns] = it[_LASTLT][:, columns]
        r[_MAXEF][:, columns] = 0.0
        r[_MAXFF][:, columns] = 0.0

    def _reset_outcome(self, selected: np.ndarray, column: int, start: int) -> None:
        it, r = self.state.ints, self.state.real
        it[_OSTART, selected, column] = start
        it[_CUMLT, selected, column] = it[_LASTLT, selected, column] if start == self.frame else 0
        r[_MAXEF, selected, column] = 0.0
        r[_MAXFF, selected, column] = 0.0

    def _worlds(self, worlds) -> np.ndarray:
        index = np.arange(self.batch_size)
        if worlds is None:
            return index
        try:
            chosen = np.atleast_1d(index[worlds])
        except (IndexError, TypeError, ValueError):
            raise ConfigError(f"worlds {worlds!r} do not select among the {self.batch_size} worlds") from None
        if not np.all(chosen[1:] > chosen[:-1]) and len(np.unique(chosen)) != len(chosen):   # increasing: distinct
            raise ConfigError(f"worlds {worlds!r} select a world twice")
        return chosen


def _start_frames(from_frames, count: int) -> np.ndarray:
    """``do_many``'s start frames: an integer or (count,) integers, as a (count,) int64 array."""
    starts = np.asarray(from_frames)
    if starts.shape != (count,):
        starts = np.broadcast_to(starts, (count,))
    if starts.dtype.kind not in "iu":
        starts = np.array([integer(f, "from_frame") for f in starts], dtype=np.int64)
    return starts.astype(np.int64)
