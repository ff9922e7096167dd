"""The fused World step: one compiled call per frame advancing every world and body (``stepping``'s order of the
structural equations), with no Python or numpy work between the parts.

``world_step`` runs, inside one kernel, what ``Stepping`` runs by parts: the controller of the simulated entries (motor
torque, gap keeping, look-ahead onto the goal lane, steering, direct controls), the dynamics and integration, the
recorded bodies' log, heading cos/sin, presence, air drag, contacts (``contact_kernels``) and headway, and the lane
transitions and outcome accumulators, by calling the kernels of ``kernels`` in the same order on the same values,
contact forces summed in the same order — so its state is the one the parts give, bit for bit
(``tests/envs/world/test_fused.py``). Maps whose lanes are not straight bands (the lanelet maps of inD and exiD)
are stepped by parts: their lane containment and look-ahead projection are numpy (``lanes``).

Trigonometry is evaluated here (libm's sin/cos, or the reference's table): numpy's float64 sin/cos give the same
values on every build we know of (they call the C library); a build whose numpy rounded differently would make the
fused step differ from the parts in the last bit, which the golden rollouts (1e-9) would still bound.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .contact_kernels import pair_contact
from .contacts import BOUNDS_SLACK, HEADWAY_CAP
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
from .forces import SWEEP_SLACK
from .indices import (
    _ACCELERATIONS_FROM_RECORD,
    _AL,
    _AX,
    _AY,
    _CONTROLLED,
    _COS,
    _CUMLT,
    _DH,
    _FF,
    _FLG,
    _FVG,
    _FX,
    _FY,
    _KG,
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
from .jit import kernel
from .kernels import (
    _maximum,
    _minimum,
    accumulate_outcomes,
    advance,
    band_containment,
    entry_contact_pairs,
    gap_speed_limits,
    headways_and_contact_pairs,
    lane_transitions,
    load_recorded,
    look_ahead,
    motor_torques,
    replayed_contact_pairs,
    steering,
)
from .vehicles import AIR_DENSITY

if TYPE_CHECKING:
    from .forces import BodyGeometry
    from .lanes import LaneIndex
    from .replayed import ReplayedBodies
    from .vehicles import BodyParams

#: Rows of ``world_step``'s ``body`` constants (N,) and ``rep_constants`` (K,).
MASS, INERTIA, AXLE, WHEEL_RADIUS, CORNERING, MAX_SLIP, HALF_LENGTH, HALF_WIDTH, HALF_DIAGONAL, DRAG_AREA = range(10)
R_HALF_LENGTH, R_HALF_WIDTH, R_HALF_DIAGONAL, R_MASS = range(4)
#: Rows of ``world_step``'s band lanes (L,): bounds widened by the boundary tolerance (m) and the centre line's y (m).
X_LO, X_HI, Y_LO, Y_HI, CENTRE_Y = range(5)
_TWO_PI = 2.0 * np.pi
_KINEMATIC_ROWS = np.arange(_PX, _W + 1)
_ACCELERATION_ROWS = np.arange(_AX, _AL + 1)
_CONTROL_ROWS = np.arange(_TQ, _PHI + 1)
_KINEMATICS_FROM = np.array(_KINEMATICS_FROM_RECORD, dtype=np.int64)
_ACCELERATIONS_FROM = np.array(_ACCELERATIONS_FROM_RECORD, dtype=np.int64)


@kernel
def _cos_sin(angle, table, mirrored, cos_table, sin_table):
    """``trig.Trig.cos_sin`` of one angle (rad): (cos θ, sin θ), exact or from the reference's table."""
    if not table:
        return np.cos(angle), np.sin(angle)
    if mirrored:
        angle = -angle
    turns = np.ceil(-angle / _TWO_PI) if angle < 0.0 else 0.0
    bins = len(cos_table)
    index = np.int64(np.floor((angle + turns * _TWO_PI) * bins / _TWO_PI)) % bins
    return (cos_table[index], -sin_table[index]) if mirrored else (cos_table[index], sin_table[index])


@kernel
def _entries(mask):
    """(worlds, bodies), (M,) int64 each: the entries where ``mask`` (B, N), world-major (``np.nonzero``'s order)."""
    count = 0
    for b in range(mask.shape[0]):
        for n in range(mask.shape[1]):
            count += mask[b, n]
    worlds, bodies = np.empty(count, np.int64), np.empty(count, np.int64)
    m = 0
    for b in range(mask.shape[0]):
        for n in range(mask.shape[1]):
            if mask[b, n]:
                worlds[m], bodies[m] = b, n
                m += 1
    return worlds, bodies


@kernel
def _controls(real, ints, frame, body, replayed_frame, torque_in, steer_in, centre_y, frame_ms, dt, max_torque):
    """``Stepping._simulate`` up to the dynamics: (simulated, worlds, bodies, torque, steer, phi) — the (B, N) mask of
    the simulated entries, the entries (worlds, bodies) and their controls T (N·m), δ (rad) and term φ from the state
    at ``frame``."""
    simulated = (ints[_MODE] == _CONTROLLED) & (ints[_START] <= frame)
    worlds, bodies = _entries(simulated)
    mass, wheel_radius = body[MASS], body[WHEEL_RADIUS]
    torque = motor_torques(worlds, bodies, real[_VX], real[_VY], real[_COS], real[_SIN], real[_FX], real[_FY],
                           real[_VG], real[_FVG], real[_TMIN], mass, wheel_radius, frame, frame_ms, max_torque,
                           SPEED_HORIZON_MIN)
    keeping = np.flatnonzero(ints[_KG].ravel()[worlds * ints.shape[2] + bodies] == 1)
    if len(keeping):
        kw, kb = worlds[keeping], bodies[keeping]
        r = replayed_frame
        safe = gap_speed_limits(kw, kb, real[_PX], real[_PY], real[_COS], real[_SIN], real[_VX], real[_VY],
                                ints[_PRESENT] == 1, body[HALF_LENGTH], body[HALF_WIDTH], r[0], r[1], r[2], r[3],
                                r[4], r[5], GAP_RANGE, GAP_DECEL, GAP_REACTION, GAP_STANDSTILL)
        goal, goal_frame = real[_VG].copy(), real[_FVG].copy()
        binding = np.zeros(len(kw), np.bool_)
        for k in range(len(kw)):
            binding[k] = safe[k] < goal[kw[k], kb[k]]
        if binding.any():
            bw, bb, limit = kw[binding], kb[binding], safe[binding]
            for k in range(len(bw)):
                goal[bw[k], bb[k]], goal_frame[bw[k], bb[k]] = limit[k], frame
            torque[keeping[binding]] = motor_torques(bw, bb, real[_VX], real[_VY], real[_COS], real[_SIN], real[_FX],
                                                     real[_FY], goal, goal_frame, real[_TMIN], mass, wheel_radius,
                                                     frame, frame_ms, max_torque, dt)
    point_x, point_y, reach_x, reach_y = look_ahead(worlds, bodies, real[_PX], real[_PY], real[_VX], real[_VY],
                                                    real[_FLG], frame, frame_ms, STEER_HORIZON_MIN)
    target_y = point_y.copy()
    for m in range(len(worlds)):
        lane = ints[_LG, worlds[m], bodies[m]]
        if lane >= 0:
            target_y[m] = centre_y[lane]
    steer, phi = steering(worlds, bodies, real[_PX], real[_PY], reach_x, reach_y, point_x, target_y, STEER_GAIN,
                          MAX_STEER)
    for m in range(len(worlds)):
        b, n = worlds[m], bodies[m]
        if torque_in.shape[0] and np.isfinite(torque_in[b, n]):
            torque[m] = _minimum(_maximum(torque_in[b, n], real[_TMIN, b, n]), max_torque)
        if steer_in.shape[0] and np.isfinite(steer_in[b, n]):
            steer[m] = _minimum(_maximum(steer_in[b, n], -MAX_STEER), MAX_STEER)
    return simulated, worlds, bodies, torque, steer, phi


@kernel
def _replayed_at(values, present, velocity_valid, cos_h, sin_h, constants, row):
    """The replayed bodies present at recorded ``row`` (``replayed.ReplayedBodies.at``; none for row < 0 or past the
    window) as one (11, K) array: p_x, p_y, v_x, v_y (m, m/s), half length, half width (m), cos θ, sin θ, moving
    (1.0 or 0.0), half diagonal (m), mass (kg)."""
    if row < 0 or row >= present.shape[0]:
        return np.zeros((11, 0))
    keep = np.flatnonzero(present[row])
    frame = np.empty((11, len(keep)))
    for t in range(len(keep)):
        k = keep[t]
        frame[0, t], frame[1, t], frame[2, t], frame[3, t] = values[0, row, k], values[1, row, k], \
            values[3, row, k], values[4, row, k]
        frame[4, t], frame[5, t] = constants[R_HALF_LENGTH, k], constants[R_HALF_WIDTH, k]
        frame[6, t], frame[7, t] = cos_h[row, k], sin_h[row, k]
        frame[8, t] = 1.0 if velocity_valid[row, k] else 0.0
        frame[9, t], frame[10, t] = constants[R_HALF_DIAGONAL, k], constants[R_MASS, k]
    return frame


@kernel
def _drag(vx, vy, drag_area):
    """``dynamics.drag_force`` of one body: (F_x, F_y) N."""
    scale = -0.5 * AIR_DENSITY * drag_area * np.hypot(vx, vy)
    return scale * vx, scale * vy


@kernel
def _contact_sums(real, b, i, j_list, body, other, dt, exact, penetration):
    """The contact force, torque and at-fault parts on entry (b, i) from the world's bodies ``j_list`` and the
    replayed bodies ``other`` (11, P) (``_replayed_at`` columns), summed in that order as ``np.add.at`` would:
    (F_x, F_y, τ, F_fault,x, F_fault,y, τ_fault)."""
    sums = np.zeros(6)
    a = (real[_PX, b, i], real[_PY, b, i], real[_COS, b, i], real[_SIN, b, i], body[HALF_LENGTH, i],
         body[HALF_WIDTH, i])
    for j in j_list:
        o = (real[_PX, b, j], real[_PY, b, j], real[_COS, b, j], real[_SIN, b, j], body[HALF_LENGTH, j],
             body[HALF_WIDTH, j])
        _add_contact(sums, pair_contact(a, o, real[_VX, b, i], real[_VY, b, i], real[_VX, b, j], real[_VY, b, j],
                                        body[MASS, i], body[MASS, j], dt, exact, penetration))
    for k in range(other.shape[1]):
        o = (other[0, k], other[1, k], other[6, k], other[7, k], other[4, k], other[5, k])
        _add_contact(sums, pair_contact(a, o, real[_VX, b, i], real[_VY, b, i], other[2, k], other[3, k],
                                        body[MASS, i], other[10, k], dt, exact, penetration))
    return sums


@kernel
def _add_contact(sums, contact):
    """Adds one pair's ``pair_contact`` to ``_contact_sums``' sums."""
    hit, fx, fy, tau, fault = contact
    if hit:
        sums[0] += fx
        sums[1] += fy
        sums[2] += tau
        if fault:
            sums[3] += fx
            sums[4] += fy
            sums[5] += tau


@kernel
def _write_forces(real, b, n, moving, ruled, body, sums):
    """F_env, τ_env and |F_fault| of (b, n): air drag plus the contact sums, the at-fault ones where ``ruled``."""
    fx, fy = _drag(real[_VX, b, n], real[_VY, b, n], body[DRAG_AREA, n]) if moving else (0.0, 0.0)
    fault_x, fault_y = fx + sums[3], fy + sums[4]
    if ruled:
        real[_FX, b, n], real[_FY, b, n], real[_TAU, b, n] = fault_x, fault_y, sums[5]
    else:
        real[_FX, b, n], real[_FY, b, n], real[_TAU, b, n] = fx + sums[0], fy + sums[1], sums[2]
    real[_FF, b, n] = np.hypot(fault_x, fault_y)


@kernel
def _environment(real, ints, simulated, known, body, pair, replayed, rep, dt, exact, penetration):
    """``Stepping._update_environment`` after cos/sin and presence: F_env, τ_env, F_fault and the headway (NaN with
    ``replayed`` bodies, whose World evaluates the forces of its controlled bodies only)."""
    present = ints[_PRESENT] == 1
    moving = present & known
    if not replayed:
        headway, pair_b, pair_i, pair_j = headways_and_contact_pairs(
            real[_PX], real[_PY], real[_COS], real[_SIN], present, moving, body[HALF_LENGTH], body[HALF_WIDTH],
            pair[0], pair[1], HEADWAY_CAP, BOUNDS_SLACK)
        real[_DH] = headway
        start, none = 0, np.zeros(6)
        for b in range(real.shape[1]):
            for n in range(real.shape[2]):
                stop = start
                while stop < len(pair_b) and pair_b[stop] == b and pair_i[stop] == n:
                    stop += 1
                sums = _contact_sums(real, b, n, pair_j[start:stop], body, rep, dt, exact, penetration) \
                    if stop > start else none
                _write_forces(real, b, n, moving[b, n], ints[_ROW, b, n] == 1 and simulated[b, n], body, sums)
                start = stop
        return
    real[_FX], real[_FY], real[_TAU], real[_FF], real[_DH] = 0.0, 0.0, 0.0, 0.0, np.nan
    worlds, bodies = _entries(present & (ints[_MODE] == _CONTROLLED))
    entry, other = entry_contact_pairs(real[_PX], real[_PY], real[_COS], real[_SIN], moving, worlds, bodies,
                                       body[HALF_LENGTH], body[HALF_WIDTH], pair[1], BOUNDS_SLACK)
    rep_entry, rep_other = _replayed_candidates(real, worlds, bodies, moving, body, rep)
    start = rep_start = 0
    none = np.zeros(6)
    for m in range(len(worlds)):
        stop, rep_stop = start, rep_start
        while stop < len(entry) and entry[stop] == m:
            stop += 1
        while rep_stop < len(rep_entry) and rep_entry[rep_stop] == m:
            rep_stop += 1
        b, n = worlds[m], bodies[m]
        sums = _contact_sums(real, b, n, other[start:stop], body, rep[:, rep_other[rep_start:rep_stop]], dt, exact,
                             penetration) if stop > start or rep_stop > rep_start else none
        _write_forces(real, b, n, moving[b, n], ints[_ROW, b, n] == 1, body, sums)
        start, rep_start = stop, rep_stop


@kernel
def _replayed_candidates(real, worlds, bodies, moving, body, rep):
    """The candidate contact pairs (entry m, replayed column k of ``rep``) of the entries with the replayed bodies,
    as ``forces._replayed_pairs`` finds them (by entry, then by the replayed bodies' x)."""
    count = len(worlds)
    if rep.shape[1] == 0 or count == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    window = body[HALF_DIAGONAL].max() + rep[9].max() + SWEEP_SLACK
    x, y, c, s = np.empty(count), np.empty(count), np.empty(count), np.empty(count)
    hl, hw, hd, mine = np.empty(count), np.empty(count), np.empty(count), np.empty(count, np.bool_)
    for m in range(count):
        b, n = worlds[m], bodies[m]
        x[m], y[m], c[m], s[m] = real[_PX, b, n], real[_PY, b, n], real[_COS, b, n], real[_SIN, b, n]
        hl[m], hw[m], hd[m], mine[m] = body[HALF_LENGTH, n], body[HALF_WIDTH, n], body[HALF_DIAGONAL, n], moving[b, n]
    order = np.argsort(rep[0], kind="mergesort")
    return replayed_contact_pairs(x, y, c, s, hl, hw, hd, mine, order, rep[0], rep[1], rep[6], rep[7], rep[8] == 1.0,
                                  rep[4], rep[5], rep[9], window, BOUNDS_SLACK)


@kernel
def _dynamics(real, ints, worlds, bodies, torque, steer, phi, body, recorded, recorded_row, frame, dt, table,
              mirrored, cos_table, sin_table):
    """``Stepping._simulate`` from the controls on: the entries' dynamics and integration (``kernels.advance``)."""
    count = len(worlds)
    cos_s, sin_s = np.empty(count), np.empty(count)
    for m in range(count):
        cos_s[m], sin_s[m] = _cos_sin(steer[m], table, mirrored, cos_table, sin_table)
    accelerations = np.zeros((3, real.shape[2]))
    if 0 <= recorded_row < recorded.shape[1]:
        for k in range(3):
            accelerations[k] = recorded[_ACCELERATIONS_FROM[k], recorded_row]
    advance(worlds, bodies, real[_PX], real[_PY], real[_VX], real[_VY], real[_TH], real[_W], real[_COS], real[_SIN],
            real[_FX], real[_FY], real[_TAU], ints[_START], torque, steer, phi, cos_s, sin_s, body[AXLE],
            body[WHEEL_RADIUS], body[CORNERING], body[MAX_SLIP], body[MASS], body[INERTIA], accelerations, frame, dt,
            real[_AX], real[_AY], real[_AL], real[_TQ], real[_ST], real[_PHI])


@kernel
def world_step(real, ints, lanes, frame, body, pair, bands, neighbours, recorded, recorded_present, recorded_velocity,
               recorded_row, replayed, rep_values, rep_present, rep_velocity, rep_cos, rep_sin, rep_constants,
               rep_row, torque_in, steer_in, frame_ms, dt, max_torque, exact, penetration, table, mirrored, cos_table,
               sin_table):
    """One World step from ``frame`` to frame + 1, in place (module docstring).

    Args:
        real, ints: (R, B, N), (I, B, N) the state fields (``state``).  lanes: (L, B, N) bool, the lane containment
            (the state's ``lanes`` lane-major).
        frame: the current frame.  body: (10, N) constants (rows ``MASS`` … ``DRAG_AREA``: kg, kg·m², m, m, N/rad,
            rad, m, m, m, m²).  pair: (2, N, N) squared half-width sums and squared reaches (m², ``BodyGeometry``).
        bands: (5, L) band lanes (rows ``X_LO`` … ``CENTRE_Y``, m).  neighbours: (2, L) int64 left / right lanes.
        recorded, recorded_present, recorded_velocity: the log (``RecordedStates.values``, ``present``,
            ``velocity_valid``); recorded_row: the log's row of ``frame`` (may lie outside it).
        replayed: whether the World has replayed bodies; rep_values, rep_present, rep_velocity, rep_cos, rep_sin:
            their log and heading cos/sin (T', K); rep_constants: (4, K) rows ``R_HALF_LENGTH`` … ``R_MASS``;
            rep_row: their log's row of ``frame``.
        torque_in, steer_in: (B, N) direct controls (NaN: none) or (0, 0) arrays for none.
        frame_ms: ms per frame.  dt: s per frame.  max_torque: T_max (N·m).
        exact, penetration: the contact geometry and model (``contact_kernels.pair_contact``).
        table, mirrored, cos_table, sin_table: the trigonometry (``trig.Trig`` and its tables).
    Returns the (L, B, N) bool lane containment at frame + 1 (the state's ``lanes`` transposed).
    """
    frames = recorded_present.shape[0]
    rep_now = _replayed_at(rep_values, rep_present, rep_velocity, rep_cos, rep_sin, rep_constants, rep_row)
    simulated, worlds, bodies, torque, steer, phi = _controls(real, ints, frame, body, rep_now, torque_in, steer_in,
                                                              bands[CENTRE_Y], frame_ms, dt, max_torque)
    if len(worlds):
        _dynamics(real, ints, worlds, bodies, torque, steer, phi, body, recorded, recorded_row, frame, dt, table,
                  mirrored, cos_table, sin_table)
    following, row = frame + 1, recorded_row + 1
    removed = ints[_MODE] == _REMOVED
    logged = 0 <= row < frames
    values, present = np.zeros((recorded.shape[0], real.shape[2])), np.zeros(real.shape[2], np.bool_)
    if logged:
        values[:], present[:] = recorded[:, row], recorded_present[row]
    load_recorded(real, ints, ~simulated & ~removed, values, present, _KINEMATIC_ROWS, _KINEMATICS_FROM,
                  _ACCELERATION_ROWS, _ACCELERATIONS_FROM, _CONTROL_ROWS, _PRESENT, logged)
    known = simulated.copy()
    for b in range(real.shape[1]):
        for n in range(real.shape[2]):
            if removed[b, n]:
                ints[_PRESENT, b, n] = 0
            real[_COS, b, n], real[_SIN, b, n] = _cos_sin(real[_TH, b, n], table, mirrored, cos_table, sin_table)
            if simulated[b, n]:
                ints[_PRESENT, b, n] = 1
            elif logged:
                known[b, n] = recorded_velocity[row, n]
    rep_next = _replayed_at(rep_values, rep_present, rep_velocity, rep_cos, rep_sin, rep_constants, rep_row + 1)
    lanes_now = np.zeros(lanes.shape, np.bool_)
    _environment(real, ints, simulated, known, body, pair, replayed, rep_next, dt, exact, penetration)
    _accumulate(real, ints, lanes, lanes_now, following, bands, neighbours)
    return lanes_now


@kernel
def _accumulate(real, ints, lanes, lanes_now, frame, bands, neighbours):
    """``Stepping._accumulate``: the lane containment at ``frame`` into ``lanes_now`` (L, B, N), the transitions
    from ``lanes`` (L, B, N) and the outcome accumulators."""
    worlds, bodies = real.shape[1], real.shape[2]
    inside = band_containment(real[_PX].ravel(), real[_PY].ravel(), bands[X_LO], bands[X_HI], bands[Y_LO],
                              bands[Y_HI])
    present = (ints[_PRESENT] == 1).ravel()
    for lane in range(inside.shape[0]):
        for m in range(inside.shape[1]):
            inside[lane, m] &= present[m]
    old = lanes.reshape(inside.shape)
    transition = lane_transitions(old, inside, neighbours[0], neighbours[1]).reshape((worlds, bodies))
    lanes_now[:] = inside.reshape(lanes_now.shape)
    accumulate_outcomes(real, ints, transition, frame, _LASTLT, _CUMLT, _OSTART, _FX, _FY, _FF, _MAXEF, _MAXFF)


@dataclass(frozen=True, eq=False)
class StepConstants:
    """What ``world_step`` reads besides the state, packed once per World (shared by its clones): see its Args."""

    body: np.ndarray
    pair: np.ndarray
    bands: np.ndarray
    neighbours: np.ndarray
    replayed: bool
    rep_values: np.ndarray
    rep_present: np.ndarray
    rep_velocity: np.ndarray
    rep_cos: np.ndarray
    rep_sin: np.ndarray
    rep_constants: np.ndarray
    rep_first_frame: int

    @classmethod
    def of(cls, params: BodyParams, geometry: BodyGeometry, lanes: LaneIndex,
           replayed: ReplayedBodies | None) -> StepConstants | None:
        """The constants of a World, or None when its map is not straight bands (the World steps by parts)."""
        bands = lanes.band_table()
        if bands is None:
            return None
        body = np.stack([params.mass, params.inertia, params.axle, params.wheel_radius, params.cornering,
                         params.max_slip, geometry.half_length, geometry.half_width, geometry.half_diagonal,
                         params.drag_area])
        pair = np.stack([geometry.half_width_sum2, geometry.reach2])
        neighbours = np.stack([lanes.left, lanes.right])
        if replayed is None:
            empty = np.zeros((0, 0))
            return cls(body, pair, bands, neighbours, False, np.zeros((9, 0, 0)), empty.astype(bool),
                       empty.astype(bool), empty, empty, np.zeros((4, 0)), 0)
        rec = replayed.recorded
        constants = np.stack([replayed.half_length, replayed.half_width, replayed.half_diagonal, replayed.mass])
        return cls(body, pair, bands, neighbours, True, rec.values, rec.present, rec.velocity_valid, replayed.cos_h,
                   replayed.sin_h, constants, rec.first_frame)
