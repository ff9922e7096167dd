"""The World: B worlds × N bodies of one recording, advanced together by the SCM's structural equations.

One mechanism serves RL rollouts, planning and counterfactuals (DESIGN.md, "The World"): build a World from a
recording at a frame (every body RECORDED, following its log; bodies outside their recorded life ABSENT),
``clone`` it into a batch, intervene with ``do`` (from a frame on a body is CONTROLLED: simulated by the
controller of spec §4 and the dynamics of §2–3 with the given action, per world if the action holds arrays), and
``rollout``: every world and body advances at once (vectorised numpy, and numba kernels where numpy's per-call
overhead would dominate: ``kernels``; no Python loop over bodies or worlds), while the outcome metrics of spec §5.2
accumulate on the way.

One step from frame t to t + 1 (dt = 1/frame rate, 0.04 s):
1. controlled bodies: controls T(t), δ(t) from the state at t and F_env(t) (``controller``), accelerations
   a(t), α(t) from the FWD bicycle (``dynamics``) — except in the body's first simulated step (t = t0), which uses
   the *recorded* a(t0), α(t0), so that the state at t0 + dt equals the record (spec §2.7); then integrate (§2.5);
2. recorded bodies: the state at t + 1 is their log (absent outside it);
3. at t + 1: environment force, torque and headway of every body (drag; collisions among all present bodies,
   recorded or controlled, act on the controlled ones — ``environment``); lanes containing each centre;
   accumulate signed lane transitions (t ≥ t0), max |F_env| and max |F_fault| (the environment force counting only
   the contacts the body is at fault for, ``contacts`` "Fault") (t > t0).

Fidelity switches (``WorldConfig``; DESIGN.md "Fidelity"): the defaults fix the reference's defects of spec §12 —
heading unwrapped before differencing (§12.1), the causing car brakes with −3260 N·m (§12.2), lane successors
followed (§12.3), exact contact geometry (§12.4), exact sin/cos; ``WorldConfig.reference()`` reproduces the
reference where that is possible (golden tests).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from simcars.replay import ConfigError, Recording, SceneError

from . import kernels
from .contacts import CONTACT_MODELS
from .controller import (GAP_DECEL, GAP_RANGE, GAP_REACTION, GAP_STANDSTILL, MAX_STEER, MAX_TORQUE, SPEED_HORIZON_MIN,
                         STEER_GAIN, STEER_HORIZON_MIN)
from .environment import BodyGeometry, entry_forces, entry_headways, environment
from .lanes import LaneIndex
from .recorded import RECORDED_FIELDS, RecordedStates, recorded_states, tracks_in_window
from .replayed import ReplayedBodies
from .state import INT, REAL, REAL_FIELDS, Action, BodyMode, Outcome, WorldState
from .trig import Trig
from .vehicles import BodyParams, body_params

__all__ = ["World", "WorldConfig"]

#: |u − v_g| (m/s) within which a speed goal counts as reached (spec §5.2).
SPEED_DONE_TOLERANCE = 1.0
#: The reference's lower torque clamp of a counterfactual's causing car (spec §12.2).
REFERENCE_CAUSING_MIN_TORQUE = -163.0
#: Largest recorded-state table (frames × bodies × 9 float64) a World builds; beyond it ask for a window.
MAX_RECORDED_BYTES = 1 << 30

_PX, _PY, _VX, _VY, _TH, _W = (REAL[k] for k in ("px", "py", "vx", "vy", "heading", "yaw_rate"))
_COS, _SIN = REAL["cos_h"], REAL["sin_h"]
_FX, _FY, _TAU, _DH = (REAL[k] for k in ("env_fx", "env_fy", "env_torque", "headway"))
_AX, _AY, _AL = REAL["ax"], REAL["ay"], REAL["yaw_accel"]
_TQ, _ST, _PHI = REAL["torque"], REAL["steer"], REAL["steer_term"]
_VG, _TMIN, _MAXEF = REAL["speed_goal"], REAL["min_torque"], REAL["max_env_force"]
_FF, _MAXFF = REAL["fault_force"], REAL["max_fault_force"]
_FVG, _FLG = REAL["speed_goal_frame"], REAL["lane_goal_frame"]
_MODE, _START, _LG = INT["mode"], INT["sim_start"], INT["lane_goal"]
_OSTART, _CUMLT, _LASTLT, _PRESENT = (INT[k] for k in ("outcome_start", "lane_transitions", "last_transition",
                                                        "present"))
_KG, _ROW, _SCHED = INT["keeps_gap"], INT["right_of_way"], INT["schedule"]
#: BodyMode values as plain ints for array comparisons (comparing with the IntEnum member is several times slower).
_CONTROLLED, _REMOVED = int(BodyMode.CONTROLLED), int(BodyMode.REMOVED)
#: Blocks of consecutive state fields a recorded body takes from its log (kinematics, accelerations) or sets to NaN
#: (controls), and the RecordedStates.values rows of the first two (a name missing from the log fails here).
_KINEMATICS, _ACCELERATIONS, _CONTROLS = slice(_PX, _W + 1), slice(_AX, _AL + 1), slice(_TQ, _PHI + 1)
_KINEMATICS_FROM_RECORD = [RECORDED_FIELDS.index(name) for name in REAL_FIELDS[_KINEMATICS]]
_ACCELERATIONS_FROM_RECORD = [RECORDED_FIELDS.index(name) for name in REAL_FIELDS[_ACCELERATIONS]]


@dataclass(frozen=True)
class WorldConfig:
    """Every option of a World in one place (defaults: the paper's method without the reference's defects).

    Attributes:
        unwrap_heading: difference the unwrapped recorded heading (True) or the raw one like the reference,
            whose yaw-rate spikes make left-driving highD cars spin (spec §12.1).
        min_torque, max_torque: torque clamp of a controlled body (N·m): ∓3260.
        causing_min_torque: lower clamp for a body started with ``do(..., causing=True)`` (N·m); the reference's
            −163 (spec §12.2) or, by default, the same −3260 as everyone.
        causing_keeps_gap: a body started with ``do(..., causing=True)`` keeps a safe gap to the bodies ahead
            (``controller`` module docstring, "Gap keeping"): the counterfactual holds the causing car's earlier
            decision, not a blindness to the car in front of it. The reference's causing car keeps its action
            whatever is ahead (False).
        continue_logs: a recorded body drives on at its last recorded velocity after its log ends
            (``recorded.recorded_states``) instead of vanishing: it has left the camera's field of view, not the
            road. Off by default (an environment's vehicles leave with their logs); the causal analysis turns it
            on.
        follow_successors: the lane controller follows lane successors (curved lanelet roads; spec §12.3).
        contact_model: "penetration" (default) — contact direction along the axis of least penetration
            (``contacts.penetration_contact``) — or "corner", the contact rule of spec §3.4. With the corner rule
            (even with its defects fixed) rear-end and head-on crashes mostly get a *sideways* direction, because
            after one 40 ms step the penetration exceeds the lateral margin between the boxes; the cars then pass
            through each other (on the golden design matrix of car 1 it detects 162 of the reference's 216
            colliding candidates, least penetration exactly those 216).
        exact_contact: for the corner rule: exact geometry (True), or the reference's defects as far as they can
            be reproduced (False, spec §12.4).
        trig_table: the reference's 360000-bin sin/cos table instead of exact trigonometry (spec §2.3); only for
            bit-near comparisons with the reference.
        reference_lane_projection: on lanelet maps, map the steering look-ahead point onto the goal lane with the
            reference's segment walk (spec §9.3) instead of the nearest centre-line point (highD: no difference).
    """

    unwrap_heading: bool = True
    min_torque: float = -MAX_TORQUE
    max_torque: float = MAX_TORQUE
    causing_min_torque: float = -MAX_TORQUE
    causing_keeps_gap: bool = True
    continue_logs: bool = False
    follow_successors: bool = True
    exact_contact: bool = True
    contact_model: str = "penetration"
    trig_table: bool = False
    reference_lane_projection: bool = False

    def __post_init__(self) -> None:
        if self.contact_model not in CONTACT_MODELS:
            raise ConfigError(f"WorldConfig.contact_model must be one of {CONTACT_MODELS}, got "
                              f"{self.contact_model!r}")
        for name in ("min_torque", "max_torque", "causing_min_torque"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"WorldConfig.{name} must be a finite number of N·m, got {value!r}")
        if not self.min_torque <= 0.0 <= self.max_torque or self.causing_min_torque > self.max_torque:
            raise ConfigError(f"WorldConfig torque clamps must satisfy min_torque <= 0 <= max_torque and "
                              f"causing_min_torque <= max_torque, got {self.min_torque}, {self.max_torque}, "
                              f"{self.causing_min_torque}")
        for name in ("unwrap_heading", "causing_keeps_gap", "continue_logs", "follow_successors", "exact_contact",
                     "trig_table", "reference_lane_projection"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"WorldConfig.{name} must be True or False, got {getattr(self, name)!r}")

    @classmethod
    def reference(cls) -> WorldConfig:
        """The reference implementation's behaviour where reproducible: raw heading differences, −163 N·m for the
        causing car, which keeps no gap, no lane successors, the corner contact rule with its defects, the sin/cos table, the
        reference's lanelet projection."""
        return cls(unwrap_heading=False, causing_min_torque=REFERENCE_CAUSING_MIN_TORQUE, causing_keeps_gap=False,
                   follow_successors=False, exact_contact=False, contact_model="corner", trig_table=True,
                   reference_lane_projection=True)

    def replace(self, **changes) -> WorldConfig:
        """A copy with some options changed (ConfigError for unknown names)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ConfigError(f"unknown WorldConfig option(s) {unknown}; options are {sorted(known)}")
        return replace(self, **changes)


class World:
    """B worlds × N bodies; see the module docstring. Build with ``World.from_recording``.

    Shared by every clone (never copied, never modified): the recording and its map, the bodies' constants
    (``params``), the recorded states (``recorded``), the lane index and the config. Owned by each World: its
    ``state`` (three arrays, see ``state.WorldState``).
    """

    def __init__(self, recording: Recording, body_ids: np.ndarray, params: BodyParams, recorded: RecordedStates,
                 lanes: LaneIndex, config: WorldConfig, state: WorldState, replayed: ReplayedBodies | None = None):
        self.recording = recording
        self.replayed = replayed
        self.body_ids = body_ids
        self.params = params
        self.recorded = recorded
        self.lane_index = lanes
        self.config = config
        self.state = state
        self.geometry = BodyGeometry.of(params)
        self.trig = Trig(table=config.trig_table, mirrored=recording.meta.dataset == "highd")
        self.dt = 1.0 / recording.meta.frame_rate
        self.frame_ms = 1000.0 / recording.meta.frame_rate
        self._column = {int(i): n for n, i in enumerate(body_ids)}
        self._schedules: list[dict[int, tuple[float, float, int, float]]] = []   # shared by clones (``do``)

    # ------------------------------------------------------------------------------------------- construction

    @classmethod
    def from_recording(cls, recording: Recording, frame: int, body_ids: Sequence[int] | None = None, *,
                       last_frame: int | None = None, config: WorldConfig | None = None,
                       replayed: Sequence[int] | None = None) -> World:
        """One world at ``frame`` with every body RECORDED (ABSENT where it is not recorded).

        Args:
            recording: the recording (shared, never copied).
            frame: start frame (integer frame index of the recording).
            body_ids: track ids of the bodies; default every track recorded in frames ``frame..last_frame`` (and
                the continued ones, ``recorded.tracks_in_window``).
            last_frame: last frame of recorded data the world uses (default: the recording's last frame);
                stepping beyond it leaves only controlled bodies. The recorded states are a dense
                (frames × bodies) table, so pass a window for long recordings (ConfigError beyond 1 GiB).
            config: WorldConfig (default ``WorldConfig()``).
            replayed: track ids of *replayed* bodies (``replayed`` module; not among ``body_ids``): they replay
                their log in every world outside the state, pushing the CONTROLLED bodies and counting for their
                headway. A World with replayed bodies evaluates the environment of its CONTROLLED bodies only
                (recorded ones read F_env = 0, τ = 0, max |F_env| = 0 and ``state.headway`` is not kept — NaN;
                ``outcome`` evaluates the headway of the bodies it reports). The CONTROLLED bodies' trajectories
                and outcomes are those of a World holding every body in its state, at a cost per world that
                does not grow with the number of replayed bodies.
        """
        config = WorldConfig() if config is None else config
        first_rec, last_rec = recording.frame_range
        frame = _integer(frame, "frame")
        last_frame = last_rec if last_frame is None else _integer(last_frame, "last_frame")
        if not first_rec <= frame <= last_rec:
            raise SceneError(f"frame {frame} is outside recording {recording.meta.recording_id}'s frames "
                             f"{first_rec}..{last_rec}")
        if last_frame < frame:
            raise SceneError(f"last_frame {last_frame} is before the start frame {frame}")
        if body_ids is None:
            tracks = tracks_in_window(recording, frame, last_frame, config.continue_logs)
        else:
            tracks = [recording.track(_integer(i, "body id")) for i in body_ids]
            ids = [t.id for t in tracks]
            if len(set(ids)) != len(ids):
                raise ConfigError(f"body ids must be distinct, got {list(body_ids)}")
        if not tracks:
            raise SceneError(f"no track of recording {recording.meta.recording_id} is recorded in frames "
                             f"{frame}..{last_frame}")
        size = (last_frame - frame + 2) * len(tracks) * 9 * 8
        if size > MAX_RECORDED_BYTES:
            raise ConfigError(f"frames {frame}..{last_frame} with {len(tracks)} bodies need {size / 2**30:.1f} GiB "
                              f"of recorded states; pass a smaller last_frame (or body_ids)")
        ids = np.array([t.id for t in tracks], dtype=np.int64)
        ids.setflags(write=False)
        params = body_params(tracks, recording.meta.dataset)
        recorded = recorded_states(recording, tracks, frame - 1, last_frame, config.unwrap_heading,
                                   config.continue_logs)
        lanes = LaneIndex(recording.road_map, config.follow_successors, config.reference_lane_projection)
        state = WorldState.empty(frame, 1, len(tracks), len(lanes))
        background = None
        if replayed is not None:
            others = [recording.track(_integer(i, "replayed body id")) for i in replayed]
            clash = sorted({t.id for t in others} & set(ids.tolist()))
            if clash or len({t.id for t in others}) != len(others):
                raise ConfigError(f"replayed bodies must be distinct and not among body_ids; repeated: {clash}")
            background = ReplayedBodies.of(recording, others, frame - 1, last_frame, config.unwrap_heading,
                                           Trig(table=config.trig_table, mirrored=recording.meta.dataset == "highd"),
                                           config.continue_logs)
        world = cls(recording, ids, params, recorded, lanes, config, state, background)
        world._start(frame)
        return world

    def _start(self, frame: int) -> None:
        s = self.state
        r, it = s.real, s.ints
        r[_TQ] = r[_ST] = r[_PHI] = r[_VG] = np.nan
        r[_TMIN] = self.config.min_torque
        it[_MODE] = BodyMode.RECORDED
        it[_LG] = it[_SCHED] = -1
        it[_OSTART] = frame
        previous = self.recorded.row(frame - 1)
        rec = self.recorded
        before = self.lane_index.contains(rec.field("px")[previous], rec.field("py")[previous])
        before &= rec.present[previous]
        self._load_recorded(np.ones_like(it[_MODE], dtype=bool), frame)
        self._update_environment(np.zeros_like(it[_MODE], dtype=bool))
        now = self.lane_index.contains(r[_PX], r[_PY]) & (it[_PRESENT] == 1)
        it[_LASTLT] = self.lane_index.transitions(before[:, None], now)
        it[_CUMLT] = it[_LASTLT]
        s.lanes = np.moveaxis(now, 0, -1)

    # ------------------------------------------------------------------------------------------- properties

    @property
    def frame(self) -> int:
        """The current frame (all worlds advance together)."""
        return self.state.frame

    @property
    def batch_size(self) -> int:
        """B, the number of worlds."""
        return self.state.worlds

    @property
    def num_bodies(self) -> int:
        """N, the number of bodies per world."""
        return self.state.bodies

    def __repr__(self) -> str:
        return (f"World({self.batch_size} worlds x {self.num_bodies} bodies of {self.recording!r}, "
                f"frame {self.frame})")

    def column(self, body_id: int) -> int:
        """Column (body index) of track ``body_id``; SceneError naming the bodies if it is not one."""
        try:
            return self._column[int(body_id)]
        except (KeyError, TypeError, ValueError):
            raise SceneError(f"body {body_id!r} is not in this world; its bodies are "
                             f"{[int(i) for i in self.body_ids]}") from None

    def lanes_containing(self, body_id: int, world: int = 0) -> tuple[int, ...]:
        """Ids of the lanes containing ``body_id``'s centre in world ``world`` at the current frame (map order)."""
        return tuple(int(i) for i in self.lane_index.ids[self.state.lanes[world, self.column(body_id)]])

    @property
    def modes(self) -> np.ndarray:
        """(B, N) BodyMode values at the current frame (ABSENT where the body does not exist; a CONTROLLED
        body scheduled to start later shows RECORDED until its start)."""
        it = self.state.ints
        mode = np.where((it[_MODE] == BodyMode.CONTROLLED) & (it[_START] <= self.frame),
                        BodyMode.CONTROLLED, BodyMode.RECORDED)
        return np.where(it[_PRESENT] == 1, mode, BodyMode.ABSENT).astype(np.int8)

    @property
    def positions(self) -> np.ndarray:
        """(B, N, 2) box centres (m), a copy."""
        return np.stack([self.state.real[_PX], self.state.real[_PY]], axis=-1)

    @property
    def velocities(self) -> np.ndarray:
        """(B, N, 2) velocities (m/s), a copy."""
        return np.stack([self.state.real[_VX], self.state.real[_VY]], axis=-1)

    @property
    def headings(self) -> np.ndarray:
        """(B, N) headings (rad), a copy."""
        return self.state.real[_TH].copy()

    @property
    def longitudinal_speeds(self) -> np.ndarray:
        """(B, N) u = v·d (m/s), a copy."""
        r = self.state.real
        return r[_VX] * r[_COS] + r[_VY] * r[_SIN]

    # ------------------------------------------------------------------------------------------- intervention

    def do(self, body_id: int, action: Action, from_frame: int, *, worlds=None, causing: bool = False,
           right_of_way: bool = False, then: Sequence[tuple[int, Action]] = ()) -> None:
        """Intervene on body ``body_id``'s controller input: from ``from_frame`` it is CONTROLLED with ``action``.

        A body still following its log at ``from_frame`` is simulated from its recorded state there (spec §2.7:
        the first step uses the recorded accelerations; controller forces act from the next step), so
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
        from_frame = _integer(from_frame, "from_frame")
        selected = self._worlds(worlds)
        count = len(selected)
        speed = _per_world(action.speed, count, "speed goal", float)
        if not np.all(np.isfinite(speed)) or np.any(speed < 0):
            bad = speed[~(np.isfinite(speed) & (speed >= 0))][0]
            raise ConfigError(f"speed goal of body {body_id} must be a finite speed >= 0 m/s, got {bad}")
        speed_frame = _per_world(action.speed_frame, count, "speed goal frame", float)
        lane_frame = speed_frame if action.lane_frame is None else _per_world(action.lane_frame, count,
                                                                              "lane goal frame", float)
        for name, value in (("speed goal frame", speed_frame), ("lane goal frame", lane_frame)):
            if not np.all(np.isfinite(value)):
                raise ConfigError(f"{name} of body {body_id} must be a finite frame index, got "
                                  f"{value[~np.isfinite(value)][0]}")
        if action.lane is None:
            lane_goal = np.full(count, -1, dtype=np.int64)
        else:
            lane_ids = _per_world(action.lane, count, "lane goal", int)
            lane_goal = np.array([self.lane_index.index_of(i) for i in lane_ids], dtype=np.int64)
            if np.any(lane_goal < 0):
                bad = lane_ids[lane_goal < 0][0]
                raise ConfigError(f"lane goal {bad} of body {body_id} is not a lane of the map; lanes are "
                                  f"{sorted(int(i) for i in self.lane_index.ids)}")
        if from_frame < self.frame:
            raise SceneError(f"cannot intervene on body {body_id} at frame {from_frame}: the world is already at "
                             f"frame {self.frame}")
        it, r = self.state.ints, self.state.real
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
        speed = _per_world(action.speed, count, "speed goal", float)
        if not (np.isfinite(speed) & (speed >= 0)).all():
            k = int(np.argmin(np.isfinite(speed) & (speed >= 0)))
            raise ConfigError(f"speed goal of body {body_ids[k]} must be a finite speed >= 0 m/s, got {speed[k]}")
        speed_frame = _per_world(action.speed_frame, count, "speed goal frame", float)
        lane_frame = speed_frame if action.lane_frame is None else _per_world(action.lane_frame, count,
                                                                              "lane goal frame", float)
        for name, value in (("speed goal frame", speed_frame), ("lane goal frame", lane_frame)):
            if not np.all(np.isfinite(value)):
                k = int(np.argmin(np.isfinite(value)))
                raise ConfigError(f"{name} of body {body_ids[k]} must be a finite frame index, got {value[k]}")
        if action.lane is None:
            lane_goal = np.full(count, -1, dtype=np.int64)
        else:
            lane_ids = _per_world(action.lane, count, "lane goal", int)
            lane_goal = self._lane_indices(lane_ids)
            if np.any(lane_goal < 0):
                k = int(np.argmin(lane_goal >= 0))
                raise ConfigError(f"lane goal {lane_ids[k]} of body {body_ids[k]} is not a lane of the map; lanes "
                                  f"are {sorted(int(i) for i in self.lane_index.ids)}")
        starts = np.asarray(from_frames)
        if starts.shape != (count,):
            starts = np.broadcast_to(starts, (count,))
        if starts.dtype.kind not in "iu":
            starts = np.array([_integer(f, "from_frame") for f in starts], dtype=np.int64)
        starts = starts.astype(np.int64)
        it, r = self.state.ints, self.state.real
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

    def _schedule(self, body_id: int, from_frame: int, then: Sequence[tuple[int, Action]]) -> int:
        """Index of a new schedule of later actions (−1 for none), checked: frame → (v_g, t_vg, lane index, t_Lg).
        Schedules are shared by the World and its clones (they only grow)."""
        if not then:
            return -1
        table: dict[int, tuple[float, float, int, float]] = {}
        previous = from_frame
        for frame, action in then:
            frame = _integer(frame, "scheduled action frame")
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

    # ------------------------------------------------------------------------------------------- batching

    def clone(self, n: int = 1) -> World:
        """n independent copies of every world: B → B·n (world b becomes worlds b·n .. b·n + n − 1). The state is
        copied; recording, map, constants, recorded states and config are shared. Clones never affect the
        original, nor each other."""
        n = _integer(n, "clone count")
        if n < 1:
            raise ConfigError(f"clone count must be >= 1, got {n}")
        return self._with_state(self.state.repeat(n))

    def subset(self, body_ids: Sequence[int]) -> World:
        """A World of only the given bodies (in the given order), every world, with their current state (copied)
        and their constants and recorded states (sliced). Bodies left out no longer exist for the subset: no
        contacts with them, no headway to them — for cheap local rollouts (e.g. planning one vehicle among its
        neighbours). The recorded states keep the frames from the current frame − 1 on (all that stepping on
        needs)."""
        columns = np.array([self.column(i) for i in body_ids], dtype=np.int64)
        if len(columns) == 0 or len(np.unique(columns)) != len(columns):
            raise ConfigError(f"a subset needs distinct body ids, got {list(body_ids)}")
        p, rec = self.params, self.recorded
        params = p.take(columns)
        start = min(max(self.frame - 1 - rec.first_frame, 0), rec.frames - 1)
        masks = [getattr(rec, name)[start:, columns] for name in ("present", "velocity_valid", "accel_valid")]
        values = rec.values[:, start:, columns]
        for array in (values, *masks):
            array.setflags(write=False)
        recorded = RecordedStates(rec.first_frame + start, values, *masks)
        s = self.state
        state = WorldState(s.frame, np.take(s.real, columns, axis=2), np.take(s.ints, columns, axis=2),
                           s.lanes[:, columns])
        ids = self.body_ids[columns]
        ids.setflags(write=False)
        world = World(self.recording, ids, params, recorded, self.lane_index, self.config, state)
        world._schedules = self._schedules
        return world

    def select(self, worlds) -> World:
        """A World of the chosen worlds only (state copied)."""
        return self._with_state(self.state.take(self._worlds(worlds)))

    def graft(self, worlds, donor: World, donor_worlds, body_ids: Sequence[int]) -> World:
        """A World of the chosen worlds of this one (copied, repeats allowed) in which, in its p-th world, body
        ``body_ids[p]`` takes its whole state (kinematics, mode, action, accumulators, lanes) from world
        ``donor_worlds[p]`` of ``donor`` — a clone of the same World at the same frame. For composing worlds that
        differ in one body (``analysis.twins``)."""
        chosen = np.atleast_1d(np.arange(self.batch_size)[worlds])          # a world may be chosen repeatedly
        donors = np.atleast_1d(np.arange(donor.batch_size)[donor_worlds])
        columns = np.array([self.column(i) for i in body_ids], dtype=np.int64)
        if donor.frame != self.frame or not np.array_equal(donor.body_ids, self.body_ids) or \
                not len(chosen) == len(donors) == len(columns):
            raise ConfigError("graft needs a donor of the same bodies at the same frame and one donor world and "
                              "body per chosen world")
        state = self.state.take(chosen)
        rows = np.arange(len(chosen))
        state.real[:, rows, columns] = donor.state.real[:, donors, columns]
        state.ints[:, rows, columns] = donor.state.ints[:, donors, columns]
        state.lanes[rows, columns] = donor.state.lanes[donors, columns]
        return self._with_state(state)

    def join(self, other: World) -> World:
        """A World of this one's worlds followed by ``other``'s (a clone of the same World at the same frame)."""
        if other.frame != self.frame or not np.array_equal(other.body_ids, self.body_ids):
            raise ConfigError("join needs a World of the same bodies at the same frame")
        a, b = self.state, other.state
        return self._with_state(WorldState(a.frame, np.concatenate([a.real, b.real], axis=1),
                                           np.concatenate([a.ints, b.ints], axis=1),
                                           np.concatenate([a.lanes, b.lanes], axis=0)))

    def _with_state(self, state: WorldState) -> World:
        world = World.__new__(World)
        world.__dict__.update(self.__dict__)
        world.state = state
        return world

    # ------------------------------------------------------------------------------------------- stepping

    def rollout(self, frames: int, body_ids: Sequence[int] | None = None) -> Outcome:
        """Advance ``frames`` steps and return the outcome at the new frame (of ``body_ids``, default all)."""
        frames = _integer(frames, "frames")
        if frames < 0:
            raise ConfigError(f"frames must be >= 0, got {frames}")
        for _ in range(frames):
            self.step()
        return self.outcome(body_ids)

    def step(self, torque: np.ndarray | None = None, steer: np.ndarray | None = None) -> None:
        """Advance every world and body one frame (module docstring).

        ``torque`` (N·m) and ``steer`` (rad), optional arrays broadcastable to (B, N), are direct controls: where
        finite they replace the controller's motor torque / steering angle of the simulated bodies in this step
        (clamped like the controller's: torque to [min_torque, max_torque] of the body, steer to ±0.616 rad);
        NaN leaves the controller in charge. They act on the controls T, δ of spec §4 (an intervention below the
        action), e.g. for the environments' ``continuous`` action type; a body's first simulated step still uses
        its recorded accelerations (spec §2.7).
        """
        s = self.state
        r, it = s.real, s.ints
        frame = s.frame
        following = frame + 1
        if self._schedules:
            self._apply_schedules(frame)
        mode = it[_MODE]
        simulated = (mode == _CONTROLLED) & (it[_START] <= frame)
        removed = mode == _REMOVED
        with np.errstate(all="ignore"):
            if simulated.any():
                self._simulate(simulated, frame, torque, steer)
            if removed.any():
                self._load_recorded(~simulated & ~removed, following)
                it[_PRESENT][removed] = 0
            else:
                self._load_recorded(~simulated, following)
            s.frame = following
            self._update_environment(simulated)
            self._accumulate(following)

    def _simulate(self, simulated: np.ndarray, frame: int, torque_override=None, steer_override=None) -> None:
        """State at frame + 1 of the simulated bodies (the (world, body) entries where ``simulated``), evaluated on
        those entries only (elementwise equations, fused per entry in ``kernels``): the controls T, δ (controller),
        optionally replaced by direct controls, then the dynamics and integration."""
        worlds, bodies = np.nonzero(simulated)
        r, p = self.state.real, self.params
        torque = kernels.motor_torques(worlds, bodies, r[_VX], r[_VY], r[_COS], r[_SIN], r[_FX], r[_FY], r[_VG],
                                       r[_FVG], r[_TMIN], p.mass, p.wheel_radius, frame, self.frame_ms,
                                       self.config.max_torque, SPEED_HORIZON_MIN)
        keeping = np.flatnonzero(self.state.ints[_KG][worlds, bodies] == 1)
        if len(keeping):
            self._keep_gaps(torque, worlds, bodies, keeping, frame)
        point_x, point_y, reach_x, reach_y = kernels.look_ahead(worlds, bodies, r[_PX], r[_PY], r[_VX], r[_VY],
                                                                r[_FLG], frame, self.frame_ms, STEER_HORIZON_MIN)
        target_x, target_y = self.lane_index.map_point(point_x, point_y, self.state.ints[_LG][worlds, bodies])
        steer, phi = kernels.steering(worlds, bodies, r[_PX], r[_PY], reach_x, reach_y, target_x, target_y,
                                      STEER_GAIN, MAX_STEER)
        if torque_override is not None:
            direct = np.broadcast_to(np.asarray(torque_override, dtype=np.float64), simulated.shape)[worlds, bodies]
            clamped = np.minimum(np.maximum(direct, r[_TMIN][worlds, bodies]), self.config.max_torque)
            torque = np.where(np.isfinite(direct), clamped, torque)
        if steer_override is not None:
            direct = np.broadcast_to(np.asarray(steer_override, dtype=np.float64), simulated.shape)[worlds, bodies]
            steer = np.where(np.isfinite(direct), np.clip(direct, -MAX_STEER, MAX_STEER), steer)
        cos_s, sin_s = self.trig.cos_sin(steer)
        row = self.recorded.row(frame)
        recorded = self.recorded.values[_ACCELERATIONS_FROM_RECORD, row] if row is not None else \
            np.zeros((len(_ACCELERATIONS_FROM_RECORD), self.num_bodies))
        kernels.advance(worlds, bodies, r[_PX], r[_PY], r[_VX], r[_VY], r[_TH], r[_W], r[_COS], r[_SIN], r[_FX],
                        r[_FY], r[_TAU], self.state.ints[_START], torque, steer, phi, cos_s, sin_s, p.axle,
                        p.wheel_radius, p.cornering, p.max_slip, p.mass, p.inertia, recorded, frame, self.dt,
                        r[_AX], r[_AY], r[_AL], r[_TQ], r[_ST], r[_PHI])

    def _keep_gaps(self, torque: np.ndarray, worlds: np.ndarray, bodies: np.ndarray, keeping: np.ndarray,
                   frame: int) -> None:
        """Where the gap keeping binds (``controller`` "Gap keeping") the torque of entry m in ``keeping`` becomes
        the one reaching the safe speed within this step (in place)."""
        kw, kb = worlds[keeping], bodies[keeping]
        safe = self.gap_speed_limits(kw, kb)
        r, p = self.state.real, self.params
        binding = safe < r[_VG][kw, kb]
        if not binding.any():
            return
        kw, kb = kw[binding], kb[binding]
        goal, goal_frame = r[_VG].copy(), r[_FVG].copy()
        goal[kw, kb], goal_frame[kw, kb] = safe[binding], frame
        torque[keeping[binding]] = kernels.motor_torques(kw, kb, r[_VX], r[_VY], r[_COS], r[_SIN], r[_FX], r[_FY],
                                                         goal, goal_frame, r[_TMIN], p.mass, p.wheel_radius, frame,
                                                         self.frame_ms, self.config.max_torque, self.dt)

    def gap_speed_limits(self, worlds: np.ndarray, bodies: np.ndarray) -> np.ndarray:
        """(M,) the gap keeping's speed limit (m/s; +inf with nothing ahead) of the entries (worlds[m], bodies[m])
        (column indices) at the current frame, behind every present body of their world and the replayed bodies
        (``controller`` module docstring, "Gap keeping")."""
        s, g = self.state, self.geometry
        r = s.real
        rep = self.replayed.at(self.frame) if self.replayed is not None else None
        others = (rep.px, rep.py, rep.vx, rep.vy, rep.half_length, rep.half_width) if rep is not None and len(rep) \
            else (np.zeros(0),) * 6
        return kernels.gap_speed_limits(np.asarray(worlds, dtype=np.int64), np.asarray(bodies, dtype=np.int64),
                                        r[_PX], r[_PY], r[_COS], r[_SIN], r[_VX], r[_VY], s.ints[_PRESENT] == 1,
                                        g.half_length, g.half_width, *others, GAP_RANGE, GAP_DECEL, GAP_REACTION,
                                        GAP_STANDSTILL)

    def _load_recorded(self, following_log: np.ndarray, frame: int) -> None:
        """Bodies of ``following_log`` take their recorded state at ``frame`` (zeros and absent outside it)."""
        r, it = self.state.real, self.state.ints
        row = self.recorded.row(frame)
        if row is None:
            values = np.zeros((self.recorded.values.shape[0], self.num_bodies))
            present = np.zeros(self.num_bodies, dtype=bool)
            accel_row = None
        else:
            values = self.recorded.values[:, row]
            present = self.recorded.present[row]
            accel_row = row
        mask = following_log[None]
        np.copyto(r[_KINEMATICS], values[_KINEMATICS_FROM_RECORD][:, None], where=mask)
        if accel_row is not None:
            # the recorded accelerations at ``frame`` are what the log applies from there (reporting only)
            np.copyto(r[_ACCELERATIONS], values[_ACCELERATIONS_FROM_RECORD][:, None], where=mask)
        np.copyto(r[_CONTROLS], np.nan, where=mask)
        np.copyto(it[_PRESENT], present.astype(np.int64), where=following_log)

    def _update_environment(self, simulated: np.ndarray) -> None:
        """Heading cos/sin, presence, environment force/torque and headway at the current frame."""
        r, it = self.state.real, self.state.ints
        cos_h, sin_h = self.trig.cos_sin(r[_TH])
        r[_COS], r[_SIN] = cos_h, sin_h
        it[_PRESENT] |= simulated
        present = it[_PRESENT] == 1
        row = self.recorded.row(self.frame)
        known = simulated | (self.recorded.velocity_valid[row] if row is not None else False)       # (B, N)
        if self.replayed is not None:
            worlds, bodies = np.nonzero(present & (it[_MODE] == _CONTROLLED))
            r[_FX], r[_FY], r[_TAU], r[_FF] = 0.0, 0.0, 0.0, 0.0
            r[_DH] = np.nan
            if len(worlds):
                fx, fy, tau, fault_x, fault_y, fault_tau = entry_forces(
                    r[_PX], r[_PY], r[_VX], r[_VY], cos_h, sin_h, present, known, worlds, bodies, self.geometry,
                    self.dt, self.config.exact_contact, self.config.contact_model, self.replayed.at(self.frame))
                ruled = it[_ROW][worlds, bodies] == 1
                fx, fy, tau = (np.where(ruled, fault, full) for fault, full in
                               ((fault_x, fx), (fault_y, fy), (fault_tau, tau)))
                for k, value in zip((_FX, _FY, _TAU, _FF), (fx, fy, tau, np.hypot(fault_x, fault_y))):
                    r[k][worlds, bodies] = value
            return
        fx, fy, tau, headway, fault_x, fault_y, fault_tau = environment(
            r[_PX], r[_PY], r[_VX], r[_VY], cos_h, sin_h, present, known, self.geometry, self.dt,
            self.config.exact_contact, self.config.contact_model)
        ruled = (it[_ROW] == 1) & simulated
        if ruled.any():
            fx, fy, tau = (np.where(ruled, fault, full) for fault, full in
                           ((fault_x, fx), (fault_y, fy), (fault_tau, tau)))
        r[_FX], r[_FY], r[_TAU], r[_DH], r[_FF] = fx, fy, tau, headway, np.hypot(fault_x, fault_y)

    def _accumulate(self, frame: int) -> None:
        """Lane transitions and max |F_env| at ``frame`` (the new current frame)."""
        s = self.state
        r, it = s.real, s.ints
        now = self.lane_index.contains(r[_PX], r[_PY]) & (it[_PRESENT] == 1)
        transition = self.lane_index.transitions(s.lanes.transpose(2, 0, 1), now)
        s.lanes = now.transpose(1, 2, 0)              # (B, N, L) view of the lane-major array: no copy
        it[_LASTLT] = transition
        it[_CUMLT] += np.where(frame >= it[_OSTART], transition, 0)
        force = np.hypot(r[_FX], r[_FY])
        after_start = frame > it[_OSTART]
        r[_MAXEF] = np.where(after_start, np.maximum(r[_MAXEF], force), r[_MAXEF])
        r[_MAXFF] = np.where(after_start, np.maximum(r[_MAXFF], r[_FF]), r[_MAXFF])

    # ------------------------------------------------------------------------------------------- outcomes

    def outcome(self, body_ids: Sequence[int] | None = None) -> Outcome:
        """The outcome of every body's action in force at the current frame (spec §5.2); see ``Outcome``."""
        columns = np.arange(self.num_bodies) if body_ids is None else np.array(
            [self.column(i) for i in body_ids], dtype=np.int64)
        s = self.state
        r, it = s.real[:, :, columns], s.ints[:, :, columns]
        present = it[_PRESENT] == 1
        u = np.where(present, r[_VX] * r[_COS] + r[_VY] * r[_SIN], np.nan)
        goal = it[_LG]
        in_goal = np.take_along_axis(s.lanes[:, columns], np.maximum(goal, 0)[..., None], axis=-1)[..., 0] \
            if s.lanes.shape[-1] else np.zeros_like(present)
        lane_ok = np.where(goal >= 0, in_goal, True)
        with np.errstate(invalid="ignore"):
            done = present & lane_ok & (np.abs(u - r[_VG]) <= SPEED_DONE_TOLERANCE)
        return Outcome(lane_transitions=it[_CUMLT].copy(), final_speed=u, dist_headway=self._headways(columns) if self.replayed is not None else r[_DH].copy(),
                       max_env_force=r[_MAXEF].copy(), action_done=done, present=present,
                       body_ids=self.body_ids[columns], frame=self.frame, max_fault_force=r[_MAXFF].copy())

    def _headways(self, columns: np.ndarray) -> np.ndarray:
        """(B, K) distance headway (m) of the bodies at ``columns`` at the current frame, to every present body and
        the replayed ones (the headway equations of ``contacts``; equal to the state's when it keeps one)."""
        s = self.state
        r = s.real
        worlds = np.repeat(np.arange(s.worlds), len(columns))
        bodies = np.tile(columns, s.worlds)
        present = s.ints[_PRESENT] == 1
        replayed = None if self.replayed is None else self.replayed.at(self.frame)
        headway = entry_headways(r[_PX], r[_PY], r[_COS], r[_SIN], present, worlds, bodies, self.geometry, replayed)
        return headway.reshape(s.worlds, len(columns))


def _integer(value, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            return int(value)
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    return int(value)


def _per_world(value, count: int, name: str, kind) -> np.ndarray:
    """``value`` as a (count,) array of floats (kind float) or integers (kind int); ConfigError otherwise."""
    array = np.asarray(value)
    if array.ndim == 0:
        array = np.full(count, array.item())
    if array.shape != (count,):
        raise ConfigError(f"{name} must be a scalar or an array of {count} values (one per selected world), "
                          f"got shape {array.shape}")
    if kind is float:
        try:
            return array.astype(np.float64)
        except (TypeError, ValueError):
            raise ConfigError(f"{name} must be numbers, got {value!r}") from None
    if array.dtype.kind == "f":
        bad = ~np.isfinite(array) | (array != np.round(array))
        if bad.any():
            raise ConfigError(f"{name} must be integers, got {array[bad][0]}")
    elif array.dtype.kind not in "iu":
        raise ConfigError(f"{name} must be integers, got {value!r}")
    return array.astype(np.int64)
