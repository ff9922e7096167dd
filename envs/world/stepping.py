"""Stepping a World: one step of the structural equations for every world and body at once (``world`` module
docstring: controlled bodies simulated by controller and dynamics, recorded ones following their log, then the
environment force, headway, lanes and outcome accumulators), the gap keeping and ``rollout``.

``Stepping`` is a base class of ``World``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from simcars.replay import ConfigError

from . import fused, kernels
from .arguments import integer
from .controller import (
    GAP_DECEL,
    GAP_RANGE,
    GAP_REACTION,
    GAP_STANDSTILL,
    MAX_STEER,
    SPEED_HORIZON_MIN,
    STEER_GAIN,
    STEER_HORIZON_MIN,
)
from .forces import entry_forces, environment
from .indices import (
    _ACCELERATIONS,
    _ACCELERATIONS_FROM_RECORD,
    _AL,
    _AX,
    _AY,
    _CONTROLLED,
    _CONTROLS,
    _COS,
    _CUMLT,
    _DH,
    _FF,
    _FLG,
    _FVG,
    _FX,
    _FY,
    _KG,
    _KINEMATICS,
    _KINEMATICS_FROM_RECORD,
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
    _REMOVED,
    _ROW,
    _SIN,
    _ST,
    _START,
    _TAU,
    _TH,
    _TMIN,
    _TQ,
    _VG,
    _VX,
    _VY,
    _W,
)
from .state import Outcome, WorldState
from .trig import COS_TABLE, SIN_TABLE

#: Field rows of the recorded state's copy (``_load_recorded``), as the kernel takes them.
_KINEMATIC_ROWS = np.arange(_KINEMATICS.start, _KINEMATICS.stop)
_ACCELERATION_ROWS = np.arange(_ACCELERATIONS.start, _ACCELERATIONS.stop)
_CONTROL_ROWS = np.arange(_CONTROLS.start, _CONTROLS.stop)
_KINEMATICS_FROM = np.array(_KINEMATICS_FROM_RECORD, dtype=np.int64)
_ACCELERATIONS_FROM = np.array(_ACCELERATIONS_FROM_RECORD, dtype=np.int64)
#: No direct control, as the fused step takes it.
_NO_CONTROL = np.zeros((0, 0))

if TYPE_CHECKING:
    from .forces import BodyGeometry
    from .lanes import LaneIndex
    from .recorded import RecordedStates
    from .replayed import ReplayedBodies
    from .trig import Trig
    from .vehicles import BodyParams
    from .world_config import WorldConfig


class Stepping:
    """The stepping methods of ``World`` (see the module docstring)."""

    # The attributes of the World (``World.__init__``) and the members of ``World`` and ``Interventions`` used here.
    state: WorldState
    params: BodyParams
    recorded: RecordedStates
    replayed: ReplayedBodies | None
    lane_index: LaneIndex
    config: WorldConfig
    geometry: BodyGeometry
    trig: Trig
    dt: float
    frame_ms: float
    _schedules: list[dict[int, tuple[float, float, int, float]]]
    _step_constants: fused.StepConstants | None

    if TYPE_CHECKING:
        @property
        def frame(self) -> int: ...

        @property
        def num_bodies(self) -> int: ...

        def outcome(self, body_ids: Sequence[int] | None = None) -> Outcome: ...

        def _apply_schedules(self, frame: int) -> None: ...

    def rollout(self, frames: int, body_ids: Sequence[int] | None = None) -> Outcome:
        """Advance ``frames`` steps and return the outcome at the new frame (of ``body_ids``, default all)."""
        frames = integer(frames, "frames")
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
        NaN leaves the controller in charge. They act on the controls T, δ of the controller (an intervention below the
        action), e.g. for the environments' ``continuous`` action type; a body's first simulated step still uses
        its recorded accelerations (docs/method.md, "Integration").
        """
        if self._schedules:
            self._apply_schedules(self.state.frame)
        if self._step_constants is None:
            self._step_by_parts(torque, steer)
        else:
            self._step_fused(torque, steer)

    def _step_fused(self, torque: np.ndarray | None, steer: np.ndarray | None) -> None:
        """``step`` in one compiled call (``fused``)."""
        s, c, rec = self.state, self._step_constants, self.recorded
        assert c is not None
        frame = s.frame
        lanes = np.ascontiguousarray(s.lanes.transpose(2, 0, 1))             # lane-major, the kernel's one layout
        lanes_now = fused.world_step(
            s.real, s.ints, lanes, frame, c.body, c.pair, c.bands, c.neighbours, rec.values, rec.present,
            rec.velocity_valid, frame - rec.first_frame, c.replayed, c.rep_values, c.rep_present, c.rep_velocity,
            c.rep_cos, c.rep_sin, c.rep_constants, frame - c.rep_first_frame, self._direct(torque),
            self._direct(steer), self.frame_ms, self.dt, self.config.max_torque, self.config.exact_contact,
            self.config.contact_model == "penetration", self.trig.table, self.trig.mirrored, COS_TABLE, SIN_TABLE)
        s.frame = frame + 1
        s.lanes = lanes_now.transpose(1, 2, 0)

    def _direct(self, control: np.ndarray | None) -> np.ndarray:
        """A direct control as the fused step takes it: (B, N) float64, or (0, 0) for none."""
        if control is None:
            return _NO_CONTROL
        shape = (self.state.worlds, self.state.bodies)
        return np.ascontiguousarray(np.broadcast_to(np.asarray(control, dtype=np.float64), shape))

    def _step_by_parts(self, torque: np.ndarray | None, steer: np.ndarray | None) -> None:
        """``step`` as a sequence of kernels and numpy operations (lanes that are not bands; the fused step's
        reference in the tests)."""
        s = self.state
        it = s.ints
        frame = s.frame
        following = frame + 1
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
        if rep is not None and len(rep):
            others = (rep.px, rep.py, rep.vx, rep.vy, rep.half_length, rep.half_width)
        else:
            others = (np.zeros(0),) * 6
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
        else:
            values = self.recorded.values[:, row]
            present = self.recorded.present[row]
        # the recorded accelerations at ``frame`` are what the log applies from there (reporting only)
        kernels.load_recorded(r, it, following_log, values, present, _KINEMATIC_ROWS, _KINEMATICS_FROM,
                              _ACCELERATION_ROWS, _ACCELERATIONS_FROM, _CONTROL_ROWS, _PRESENT, row is not None)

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
        kernels.accumulate_outcomes(r, it, transition, frame, _LASTLT, _CUMLT, _OSTART, _FX, _FY, _FF, _MAXEF, _MAXFF)
