"""The World: B worlds × N bodies of one recording, advanced together by the SCM's structural equations.

One mechanism serves RL rollouts, planning and counterfactuals (docs/method.md, "The World (SCM)"): build a World from a
recording at a frame (every body RECORDED, following its log; bodies outside their recorded life ABSENT),
``clone`` it into a batch, intervene with ``do`` (from a frame on a body is CONTROLLED: simulated by the
controller and the dynamics with the given action, per world if the action holds arrays), and
``rollout``: every world and body advances at once (vectorised numpy, and numba kernels where numpy's per-call
overhead would dominate: ``kernels``; no Python loop over bodies or worlds), while the outcome metrics (docs/method.md,
"Outcomes") accumulate on the way.

One step from frame t to t + 1 (dt = 1/frame rate, 0.04 s):
1. controlled bodies: controls T(t), δ(t) from the state at t and F_env(t) (``controller``), accelerations
   a(t), α(t) from the FWD bicycle (``dynamics``) — except in the body's first simulated step (t = t0), which uses
   the *recorded* a(t0), α(t0), so that the state at t0 + dt equals the record (docs/method.md, "Integration"); then
integrate; 2. recorded bodies: the state at t + 1 is their log (absent outside it);
3. at t + 1: environment force, torque and headway of every body (drag; collisions among all present bodies,
   recorded or controlled, act on the controlled ones — ``environment``); lanes containing each centre;
   accumulate signed lane transitions (t ≥ t0), max |F_env| and max |F_fault| (the environment force counting only
   the contacts the body is at fault for, ``contacts`` "Fault") (t > t0).

Fidelity switches (``WorldConfig``; docs/deviations.md): the defaults fix the reference's defects —
heading unwrapped before differencing, the causing car brakes with −3260 N·m, lane successors
followed, exact contact geometry, exact sin/cos; ``WorldConfig.reference()`` reproduces the
reference where that is possible (golden tests).

This module builds a World, reads it and batches it (``clone``, ``subset``, ``select``, ``graft``, ``join``) and reports
outcomes; ``do`` and the other interventions come from ``interventions``, ``step`` and ``rollout`` from
``stepping`` (base classes of ``World``), the options from ``world_config``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from simcars.replay import ConfigError, Recording, SceneError

from .arguments import integer
from .forces import BodyGeometry, entry_headways
from .fused import StepConstants
from .indices import (
    _COS,
    _CUMLT,
    _DH,
    _LASTLT,
    _LG,
    _MAXEF,
    _MAXFF,
    _MODE,
    _OSTART,
    _PHI,
    _PRESENT,
    _PX,
    _PY,
    _SCHED,
    _SIN,
    _ST,
    _START,
    _TH,
    _TMIN,
    _TQ,
    _VG,
    _VX,
    _VY,
)
from .interventions import Interventions
from .lanes import LaneIndex
from .recorded import RecordedStates, recorded_states, tracks_in_window
from .replayed import ReplayedBodies
from .state import BodyMode, Outcome, WorldState
from .stepping import Stepping
from .trig import Trig
from .vehicles import BodyParams, body_params
from .world_config import WorldConfig

__all__ = ["World", "WorldConfig"]

#: |u − v_g| (m/s) within which a speed goal counts as reached (docs/method.md, "Outcomes").
SPEED_DONE_TOLERANCE = 1.0
#: Largest recorded-state table (frames × bodies × 9 float64) a World builds; beyond it ask for a window.
MAX_RECORDED_BYTES = 1 << 30


class World(Interventions, Stepping):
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
        self._step_constants = StepConstants.of(params, self.geometry, lanes, replayed)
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
        frame = integer(frame, "frame")
        last_frame = last_rec if last_frame is None else integer(last_frame, "last_frame")
        if not first_rec <= frame <= last_rec:
            raise SceneError(f"frame {frame} is outside recording {recording.meta.recording_id}'s frames "
                             f"{first_rec}..{last_rec}")
        if last_frame < frame:
            raise SceneError(f"last_frame {last_frame} is before the start frame {frame}")
        tracks = _tracks(recording, frame, last_frame, body_ids, config)
        ids = np.array([t.id for t in tracks], dtype=np.int64)
        ids.setflags(write=False)
        params = body_params(tracks, recording.meta.dataset)
        recorded = recorded_states(recording, tracks, frame - 1, last_frame, config.unwrap_heading,
                                   config.continue_logs)
        lanes = LaneIndex(recording.road_map, config.follow_successors, config.reference_lane_projection)
        state = WorldState.empty(frame, 1, len(tracks), len(lanes))
        background = None if replayed is None else _replayed_bodies(recording, replayed, ids, frame, last_frame,
                                                                     config)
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

    # ------------------------------------------------------------------------------------------- batching

    def clone(self, n: int = 1) -> World:
        """n independent copies of every world: B → B·n (world b becomes worlds b·n .. b·n + n − 1). The state is
        copied; recording, map, constants, recorded states and config are shared. Clones never affect the
        original, nor each other."""
        n = integer(n, "clone count")
        if n < 1:
            raise ConfigError(f"clone count must be >= 1, got {n}")
        return self._with_state(self.state.repeat(n))

    def subset(self, body_ids: Sequence[int] | np.ndarray) -> World:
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

    # ------------------------------------------------------------------------------------------- outcomes

    def outcome(self, body_ids: Sequence[int] | None = None) -> Outcome:
        """The outcome of every body's action in force at the current frame; see ``Outcome``."""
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
        headway = self._headways(columns) if self.replayed is not None else r[_DH].copy()
        return Outcome(lane_transitions=it[_CUMLT].copy(), final_speed=u, dist_headway=headway,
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


def _tracks(recording: Recording, frame: int, last_frame: int, body_ids: Sequence[int] | None,
            config: WorldConfig) -> list:
    """The tracks of a World's bodies (``World.from_recording``), checked: distinct, at least one, and a recorded
    state table within MAX_RECORDED_BYTES."""
    if body_ids is None:
        tracks = tracks_in_window(recording, frame, last_frame, config.continue_logs)
    else:
        tracks = [recording.track(integer(i, "body id")) for i in body_ids]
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
    return tracks


def _replayed_bodies(recording: Recording, replayed: Sequence[int], ids: np.ndarray, frame: int, last_frame: int,
                     config: WorldConfig) -> ReplayedBodies:
    """The replayed bodies of ``World.from_recording``, checked: distinct and not among the bodies ``ids``."""
    others = [recording.track(integer(i, "replayed body id")) for i in replayed]
    clash = sorted({t.id for t in others} & set(ids.tolist()))
    if clash or len({t.id for t in others}) != len(others):
        raise ConfigError(f"replayed bodies must be distinct and not among body_ids; repeated: {clash}")
    return ReplayedBodies.of(recording, others, frame - 1, last_frame, config.unwrap_heading,
                             Trig(table=config.trig_table, mirrored=recording.meta.dataset == "highd"),
                             config.continue_logs)
