"""The SimCARS v1 simulator: many counterfactual worlds of one V1Scene stepped together with vectorised numpy.

This is v1's own small kinematic simulator (the laws of ``kinematics``, lane keeping of ``steering``), not our
dynamic-bicycle ``envs.World``: every SimCARS v1 number comes from it (docs/simcars-v1.md, "Simulator", the "most
faithful" option).

A world w simulates its two agents A and B (scene columns ``agents[w]``, each with at most one event ``removed``)
from row ``start[w]`` (an agent not yet recorded there from its first row) to row ``last[w]``; every other vehicle
replays its recording. Rows ``first[w]..last[w]`` are observed (``first`` may precede ``start``: the agents then
replay until ``start``), until both agents have collided: from then on the reward of B is 0 and both loss rows
are known, so the world stops. Per world the bodies simulated are *slots*: slot 0 is A, slot 1 is B, and a replayed
vehicle that a simulated one hits becomes a new slot, simulated from that row with its own goals (``[C]``;
``V1Config.collision_response``). A simulated agent whose track has ended drives on with its last goal.

One step at row t, for every live world at once:
1. slots not simulated yet take their recorded state at t; those whose start is t become simulated (state = the
   recorded one, yaw rate 0, previous command = the recorded longitudinal acceleration);
2. collisions at t (oriented boxes, ``envs.contacts.boxes_overlap``) between a simulated slot and any other
   present body: both colliders' collision time += dt; with collision response the velocities along the centre
   line are exchanged inelastically (``kinematics.inelastic_change``), the change applied as the external
   acceleration Δu/dt of the next step, and a hit replayed vehicle becomes a slot;
3. observation of B at t: its speed and TTC — the simulator's (``kinematics.time_to_collision`` against every
   other present body) while B is simulated, highD's while it replays (the simulator's with ``uniform_ttc``) —
   and the first row at which A, B have collision time > 0;
4. simulated slots advance to t + 1: controller (``speed_command``), lane keeping, kinematic step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcars.envs.world import boxes_overlap

from .config import V1Config
from .goals import GoalTable
from .kinematics import (
    KinematicState,
    half_span,
    inelastic_change,
    kinematic_step,
    lookahead_distance,
    speed_command,
    time_to_collision,
)
from .scene import V1Scene
from .steering import LaneKeeping

__all__ = ["NEVER", "WorldBatch", "WorldRecords", "simulate"]

#: Loss row of an agent that never collides.
NEVER = np.iinfo(np.int64).max // 4

_STATE = ("px", "py", "ux", "uy", "theta", "omega", "speed", "a_prev", "ax", "ay")
_FIELDS = (*_STATE, "kappa", "ext_x", "ext_y", "collision")


@dataclass(frozen=True)
class WorldBatch:
    """Worlds to simulate (module docstring): ``agents``, ``removed`` (W, 2) int; ``start``, ``first``, ``last``
    (W,) int rows of the scene."""

    agents: np.ndarray
    removed: np.ndarray
    start: np.ndarray
    first: np.ndarray
    last: np.ndarray

    def __len__(self) -> int:
        return len(self.start)


@dataclass(frozen=True)
class WorldRecords:
    """What the worlds observed: ``ttc`` (s) and ``speed`` (m/s) of B, (W, F), ∞ at rows not observed;
    ``loss`` (W, 2) the first row at which A, B had collided (NEVER: not in the run); ``simulated_steps`` the
    body-steps simulated."""

    ttc: np.ndarray
    speed: np.ndarray
    loss: np.ndarray
    simulated_steps: int


class _Slots:
    """The simulated (or to be simulated) bodies of every world as (W, K) arrays (module docstring)."""

    # the float arrays named in _FIELDS, created by __init__ with setattr
    px: np.ndarray
    py: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    speed: np.ndarray
    a_prev: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    kappa: np.ndarray
    ext_x: np.ndarray
    ext_y: np.ndarray
    collision: np.ndarray

    def __init__(self, body: np.ndarray, removed: np.ndarray, start: np.ndarray):
        self.body, self.removed, self.start = body, removed, start
        self.simulated = np.zeros(body.shape, dtype=bool)
        for name in _FIELDS:
            setattr(self, name, np.zeros(body.shape))

    def add(self, worlds: np.ndarray, bodies: np.ndarray) -> np.ndarray:
        """New slots for (world, body) pairs (one per pair, worlds may repeat); returns their slot indices."""
        order = np.argsort(worlds, kind="stable")
        worlds, bodies = worlds[order], bodies[order]
        rank = np.arange(len(worlds)) - np.searchsorted(worlds, worlds)
        slot = (self.body >= 0).sum(axis=1)[worlds] + rank
        extra = int(slot.max()) + 1 - self.body.shape[1]
        if extra > 0:
            for name, fill in (("body", -1), ("removed", -1), ("start", NEVER), ("simulated", False),
                               *((f, 0.0) for f in _FIELDS)):
                array = getattr(self, name)
                setattr(self, name, np.concatenate([array, np.full((len(array), extra), fill, array.dtype)], 1))
        self.body[worlds, slot], self.removed[worlds, slot] = bodies, -1
        out = np.empty_like(slot)
        out[order] = slot
        return out

    def get(self, w: np.ndarray, k: np.ndarray) -> KinematicState:
        return KinematicState(*(getattr(self, name)[w, k] for name in _STATE))

    def put(self, w: np.ndarray, k: np.ndarray, state: KinematicState) -> None:
        for name in _STATE:
            getattr(self, name)[w, k] = getattr(state, name)


def _recorded(scene: V1Scene, t: int, bodies: np.ndarray) -> KinematicState:
    """Recorded state at row t of scene columns ``bodies`` (yaw rate 0, acceleration along the heading)."""
    theta, accel = scene.heading[bodies], scene.accel[t, bodies]
    return KinematicState(scene.px[t, bodies], scene.py[t, bodies], scene.ux[t, bodies], scene.uy[t, bodies],
                          theta, np.zeros(theta.shape), scene.speed[t, bodies], accel, accel * np.cos(theta),
                          accel * np.sin(theta))


class _Boxes:
    """Box size, mass (∝ length·width) and half diagonal per scene column."""

    def __init__(self, scene: V1Scene):
        self.half_length, self.half_width = 0.5 * scene.length, 0.5 * scene.width
        self.mass = scene.length * scene.width
        self.reach = np.hypot(self.half_length, self.half_width)


def simulate(scene: V1Scene, goals: GoalTable, batch: WorldBatch, config: V1Config = V1Config(),
             lanes: LaneKeeping | None = None) -> WorldRecords:
    """Run ``batch`` (module docstring) and return what its worlds observed."""
    lanes = lanes or LaneKeeping(scene.recording.road_map)
    worlds, frames = len(batch), scene.frames
    body = batch.agents.astype(np.int64).copy()
    slots = _Slots(body, batch.removed.astype(np.int64).copy(), np.maximum(batch.start[:, None], scene.first[body]))
    in_slot = np.zeros((worlds, len(scene.ids)), dtype=bool)
    in_slot[np.arange(worlds)[:, None], body] = True
    records = WorldRecords(np.full((worlds, frames), np.inf), np.full((worlds, frames), np.inf),
                           np.full((worlds, 2), NEVER), 0)
    boxes = _Boxes(scene)
    steps = 0
    for t in range(int(batch.first.min()), int(batch.last.max()) + 1):
        settled = (records.loss < NEVER).all(axis=1)            # both agents collided: nothing left to observe
        live = (batch.first <= t) & (t <= batch.last) & ~settled
        present = _replay(slots, scene, t) & live[:, None]
        _collide(slots, scene, boxes, in_slot, present, t, config)
        present = np.pad(present, ((0, 0), (0, slots.body.shape[1] - present.shape[1])))   # slots added
        present |= slots.simulated & live[:, None]
        _observe(slots, scene, boxes, in_slot, present, records, t, config)
        steps += _advance(slots, goals, lanes, live & (t < batch.last), t, scene.dt, config)
    return WorldRecords(records.ttc, records.speed, records.loss, steps)


def _replay(slots: _Slots, scene: V1Scene, t: int) -> np.ndarray:
    """Step 1: not yet simulated slots take the recording at t; those starting at t switch. Returns (W, K) whether
    each slot's body is present at t."""
    waiting = ~slots.simulated & (slots.body >= 0)
    w, k = np.nonzero(waiting)
    bodies = slots.body[w, k]
    slots.put(w, k, _recorded(scene, t, bodies))
    recorded = scene.present[t, bodies]
    starting = recorded & (slots.start[w, k] == t)
    _switch(slots, w[starting], k[starting], t)
    present = slots.simulated.copy()
    present[w, k] = recorded
    return present


def _switch(slots: _Slots, w: np.ndarray, k: np.ndarray, t: int) -> None:
    """Slots (w, k), holding their recorded state at t, are simulated from t on (curvature 0)."""
    slots.simulated[w, k] = True
    slots.start[w, k] = t
    slots.kappa[w, k] = 0.0


def _collide(slots: _Slots, scene: V1Scene, boxes: _Boxes, in_slot: np.ndarray, present: np.ndarray, t: int,
             config: V1Config) -> None:
    """Step 2 (module docstring)."""
    slots.ext_x[:] = 0.0
    slots.ext_y[:] = 0.0
    simulated = slots.simulated & present
    if not simulated.any():
        return
    w, k = np.nonzero(simulated)
    others = np.flatnonzero(scene.present[t])
    near = (np.hypot(scene.px[t, others] - slots.px[w, k][:, None], scene.py[t, others] - slots.py[w, k][:, None])
            <= boxes.reach[others] + boxes.reach[slots.body[w, k]][:, None]) & ~in_slot[w][:, others]
    p, m = np.nonzero(near)
    pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]] = [(w[p], k[p], None, others[m])]
    for k1 in range(slots.body.shape[1]):
        for k2 in range(k1 + 1, slots.body.shape[1]):
            both = present[:, k1] & present[:, k2] & (simulated[:, k1] | simulated[:, k2])
            reach = boxes.reach[slots.body[:, k1]] + boxes.reach[slots.body[:, k2]]
            ws = np.flatnonzero(both & (np.hypot(slots.px[:, k1] - slots.px[:, k2], slots.py[:, k1] - slots.py[:, k2])
                                        <= reach))
            pairs.append((ws, np.full(len(ws), k1), np.full(len(ws), k2), slots.body[ws, k2]))
    for world, slot, other_slot, other in pairs:
        _contact(slots, scene, boxes, in_slot, world, slot, other_slot, other, t, config)


def _contact(slots: _Slots, scene: V1Scene, boxes: _Boxes, in_slot: np.ndarray, world, slot, other_slot, other,
             t: int, config: V1Config) -> None:
    """The collisions among candidate pairs (slot ``slot`` of ``world`` against scene column ``other``, which is
    slot ``other_slot`` or, if None, replayed) and their response."""
    if len(world) == 0:
        return
    mine = slots.get(world, slot)
    theirs = _recorded(scene, t, other) if other_slot is None else slots.get(world, other_slot)
    body = slots.body[world, slot]
    hit = boxes_overlap(mine.px, mine.py, np.cos(mine.theta), np.sin(mine.theta), boxes.half_length[body],
                        boxes.half_width[body], theirs.px, theirs.py, np.cos(theirs.theta), np.sin(theirs.theta),
                        boxes.half_length[other], boxes.half_width[other])
    if not hit.any():
        return
    world, slot, body, other = world[hit], slot[hit], body[hit], other[hit]
    mine, theirs = (KinematicState(*(getattr(s, name)[hit] for name in _STATE)) for s in (mine, theirs))
    if other_slot is None:
        if not config.collision_response:
            np.add.at(slots.collision, (world, slot), scene.dt)
            return
        pair = np.unique(np.stack([world, other]), axis=1)
        new = slots.add(pair[0], pair[1])
        slots.put(pair[0], new, _recorded(scene, t, pair[1]))
        _switch(slots, pair[0], new, t)
        in_slot[pair[0], pair[1]] = True
        lookup = {(int(a), int(b)): int(c) for a, b, c in zip(pair[0], pair[1], new)}
        other_slot = np.array([lookup[(int(a), int(b))] for a, b in zip(world, other)])
    else:
        other_slot = other_slot[hit]
    np.add.at(slots.collision, (world, slot), scene.dt)
    np.add.at(slots.collision, (world, other_slot), scene.dt)
    if not config.collision_response:
        return
    dx, dy = theirs.px - mine.px, theirs.py - mine.py
    norm = np.hypot(dx, dy)
    safe = np.where(norm > 0, norm, 1.0)
    nx, ny = np.where(norm > 0, dx / safe, np.cos(mine.theta)), np.where(norm > 0, dy / safe, np.sin(mine.theta))
    for here, there, a, b in ((slot, other_slot, mine, theirs), (other_slot, slot, theirs, mine)):
        mass_here, mass_there = boxes.mass[slots.body[world, here]], boxes.mass[slots.body[world, there]]
        change_x, change_y = inelastic_change(nx, ny, a.ux, a.uy, mass_here, b.ux, b.uy, mass_there)
        np.add.at(slots.ext_x, (world, here), change_x / scene.dt)
        np.add.at(slots.ext_y, (world, here), change_y / scene.dt)


def _observe(slots: _Slots, scene: V1Scene, boxes: _Boxes, in_slot: np.ndarray, present: np.ndarray,
             records: WorldRecords, t: int, config: V1Config) -> None:
    """Step 3 (module docstring)."""
    for k in (0, 1):
        lost = present[:, k] & (slots.collision[:, k] > 0) & (records.loss[:, k] == NEVER)
        records.loss[lost, k] = t
    seen = np.flatnonzero(present[:, 1])
    records.speed[seen, t] = slots.speed[seen, 1]
    replayed = ~slots.simulated[seen, 1]
    records.ttc[seen, t] = scene.ttc[t, slots.body[seen, 1]]
    own = seen if config.uniform_ttc else seen[~replayed]
    if len(own):
        records.ttc[own, t] = _simulated_ttc(slots, scene, boxes, in_slot, present, own, t)


def _simulated_ttc(slots: _Slots, scene: V1Scene, boxes: _Boxes, in_slot: np.ndarray, present: np.ndarray,
                   worlds: np.ndarray, t: int) -> np.ndarray:
    """(len(worlds),) TTC (s) of slot 1 (B) against every other present body of its world."""
    me = slots.get(worlds, np.ones(len(worlds), dtype=np.int64))
    body = slots.body[worlds, 1]
    others = np.flatnonzero(scene.present[t])
    recorded = _recorded(scene, t, others)
    best = _ttc(me, body, boxes, recorded.px[None], recorded.py[None], recorded.ux[None], recorded.uy[None],
                recorded.theta[None], others[None], ~in_slot[worlds][:, others])
    k = np.arange(slots.body.shape[1])
    k = k[k != 1]
    ws = worlds[:, None]
    with_slot = _ttc(me, body, boxes, slots.px[ws, k], slots.py[ws, k], slots.ux[ws, k], slots.uy[ws, k],
                     slots.theta[ws, k], np.maximum(slots.body[ws, k], 0), present[ws, k])
    return np.minimum(best, with_slot)


def _ttc(me: KinematicState, body: np.ndarray, boxes: _Boxes, px, py, ux, uy, theta, other, valid) -> np.ndarray:
    """Smallest TTC (s) of each vehicle ``me`` (P,) to the (P, M) others where ``valid``; ∞ if none."""
    dpx, dpy = px - me.px[:, None], py - me.py[:, None]
    across_x, across_y = -np.sin(me.theta)[:, None], np.cos(me.theta)[:, None]          # i's lateral axis
    span = boxes.half_width[body][:, None] + half_span(theta, boxes.half_length[other], boxes.half_width[other],
                                                       across_x, across_y)
    ttc = time_to_collision(dpx, dpy, me.ux[:, None] - ux, me.uy[:, None] - uy, span)
    return np.where(valid, ttc, np.inf).min(axis=1, initial=np.inf)


def _advance(slots: _Slots, goals: GoalTable, lanes: LaneKeeping, moving: np.ndarray, t: int, dt: float,
             config: V1Config) -> int:
    """Step 4 for the simulated slots of the ``moving`` worlds; returns how many were advanced."""
    w, k = np.nonzero(slots.simulated & moving[:, None])
    if len(w) == 0:
        return 0
    state = slots.get(w, k)
    goal_speed, goal_row = goals.goal(t, slots.body[w, k], slots.removed[w, k])
    a_cmd = speed_command(goal_speed, goal_row * dt, t * dt, state.speed, dt, config.max_accel, config.max_brake)
    distance = lookahead_distance(state.speed, state.a_prev, a_cmd, config.lookahead_steps, dt)
    kappa = lanes.curvature(state.px, state.py, state.theta, distance, slots.kappa[w, k])
    slots.kappa[w, k] = kappa
    slots.put(w, k, kinematic_step(state, a_cmd, kappa, slots.ext_x[w, k], slots.ext_y[w, k], dt))
    return len(w)
