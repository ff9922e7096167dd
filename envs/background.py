"""Background modes: how the vehicles that are not agents move (``background`` option).

``replay``   — every background body follows its log (nothing to do).
``track``    — every background vehicle is simulated (controller + dynamics) from its first simulable frame in the
               episode (the window start, or one frame after its first recorded frame), tracking the actions
               extracted from its log (``extraction.extract_actions``, the paper's parameters by default): at each
               extracted action's start frame its controller gets that action. Vehicles whose actions cannot be
               extracted (too short, on no lane) and non-vehicles (pedestrians, bicycles) replay their logs.
``reactive`` — the paper's greedy planner (docs/method.md, "The planner": candidates, outcome rollouts, reward metrics,
               first strict argmax; as ``planner.simulate_candidates``) re-plans, at every decision step, the background
               vehicles within ``reactive_radius`` m of a live agent: their candidate actions are simulated for
               ``reactive_horizon`` s and each executes its best under ``reactive_profile`` until the next
               decision. Other background vehicles replay their logs (a vehicle once planned stays simulated
               and holds its last plan while no agent is near).

Keeping ``reactive`` affordable (the paper plans one car in the whole scene with 342–513 candidates over
multi-second horizons): (1) only vehicles near agents are planned; (2) all of them are planned in ONE batched
rollout of a sub-world holding the planned vehicles and the bodies within ``reactive_context`` m of them
(``World.subset``), cloned once per candidate of every planned vehicle, so a rollout costs the nearby bodies, not
the whole window's; (3) oncoming bodies (heading more than 120° from the agent's / the planned vehicle's) are left
out of both sets (on a motorway: the other carriageway); (4) by default ``reactive_candidates="nearby"``: speed
goals of the paper's grid within 5 m/s of the current speed, one goal time (+2.5 s) and every lane option
(≈ 5 × 3 = 15 candidates instead of 342–513);
"full" gives the paper's grid. In the planner's rollouts the other bodies keep their current actions (agents
with continuous actions their "keep speed and lane" goal) and recorded bodies follow their logs, as in the paper.

``idm``      — every background vehicle is simulated from its first simulable frame on a lane (as ``track``),
               driven by IDM car following and MOBIL lane changes (``idm``, parameters ``IdmParams``): before every
               frame each one's speed goal becomes v_g = max(u + a·1 s, 0) due now, with a its IDM acceleration, so
               that the controller's speed horizon is its 1 s floor and it demands exactly a (the environment force
               fed forward; within the torque clamp, ≈ ±11 m/s²; near standstill the braking is what stops the car
               in 1 s) — the World's controller and dynamics drive the car, and its steering keeps the lane goal;
               at decision steps MOBIL may give it a neighbour lane as its lane goal (``World.do_many``): changes
               to the left at odd decision steps, to the right at even ones, so that two vehicles never start
               merging into one lane from both sides at once (a vehicle counts in its goal lane from the start),
               and a change whose goal lane became unsafe turns back (``idm``).
               One neighbour search (compiled) and a few array operations over all of them per frame.

Simulated background vehicles that leave the road (centre on no lane at a decision step) are removed.
"""

from __future__ import annotations

import weakref

import numpy as np

from simcars.replay import ConfigError, SceneError

from .env_data import is_vehicle
from .idm import IdmParams, Traffic
from .world import (
    INT,
    REAL,
    SPEED_GOALS,
    SPEED_HORIZON_MIN,
    Action,
    BodyMode,
    Candidates,
    Outcome,
    candidate_grid,
    first_best,
    idm_speed_goals,
    lane_options,
    mobil_lane_changes,
    reward_features,
    rewards,
    unsafe_lane_changes,
)

__all__ = ["Background", "IdmBackground", "ReactiveBackground", "TrackBackground", "make_background"]

_MODE, _START, _PRESENT, _LG = INT["mode"], INT["sim_start"], INT["present"], INT["lane_goal"]
_VG, _FVG = REAL["speed_goal"], REAL["speed_goal_frame"]
#: BodyMode values as plain ints for array comparisons (comparing with the IntEnum member is several times slower).
_RECORDED, _CONTROLLED = int(BodyMode.RECORDED), int(BodyMode.CONTROLLED)
_PX, _PY, _VX, _VY, _COS, _SIN = (REAL[k] for k in ("px", "py", "vx", "vy", "cos_h", "sin_h"))
#: Speed window (m/s) of the 'nearby' candidates around the current speed, and their goal-time offset (s).
NEARBY_SPEED = 5.0
NEARBY_GOAL_OFFSET = 2.5
#: Only bodies whose heading is within 120° of the agent's (planned vehicles) / the planned vehicle's (context)
#: count: oncoming traffic (the other carriageway of a motorway) neither is planned nor takes part.
MIN_HEADING_COS = -0.5


class Background:
    """The ``replay`` background, and the base of the others.

    Args:
        world: the World of the episode's window (shared constants; its state is not used).
        columns: (M,) columns of the background bodies in it.

    The environment steps an *active* World holding the window's bodies that exist around the current frame
    (rebuilt every few decisions); ``rebase`` tells the background about each new active World.
    """

    name = "replay"

    def __init__(self, world, columns: np.ndarray):
        self.ids = world.body_ids[np.asarray(columns, dtype=np.int64)]
        self._background = set(int(i) for i in self.ids)
        self.columns = np.zeros(0, dtype=np.int64)
        self.active_ids = self.ids[:0]

    def rebase(self, world, joined) -> None:
        """A new active World (at reset, every few decisions, on restore): ``joined`` are the ids of bodies new
        to the active World (all of them at reset)."""
        column = world._column
        self.columns = np.array([column[int(i)] for i in self.ids if int(i) in column], dtype=np.int64)
        self.active_ids = world.body_ids[self.columns]

    def before_step(self, world, frame: int) -> None:
        """Before the World steps from ``frame`` to ``frame + 1``."""

    def at_decision(self, world, frame: int, agent_columns: np.ndarray) -> None:
        """At a decision frame (after the agents' departures and entries), before the agents act."""

    def remove_off_road(self, world) -> None:
        """Remove the simulated background bodies whose centre is on no lane."""
        it = world.state.ints
        simulated = (it[_MODE, 0, self.columns] == _CONTROLLED) & (it[_START, 0, self.columns] <= world.frame)
        if not simulated.any() or world.state.lanes.shape[-1] == 0:
            return
        off = simulated & ~world.state.lanes[0, self.columns].any(axis=1) & (it[_PRESENT, 0, self.columns] == 1)
        for body in self.active_ids[off]:
            world.remove(int(body))


_EXTRACTED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def extracted_actions(recording, track_id: int, params):
    """The extracted actions (``extraction.TimedAction``) of a track (cached per recording and parameters), None
    if they cannot be extracted."""
    from .world import extract_actions

    cache = _EXTRACTED.setdefault(recording, {})
    key = (track_id, params)
    if key not in cache:
        try:
            cache[key] = extract_actions(recording, track_id, params)
        except (SceneError, ConfigError):
            cache[key] = None
    return cache[key]


class TrackBackground(Background):
    """The ``track`` background (module docstring)."""

    name = "track"

    def __init__(self, world, columns, frames, params=None) -> None:
        from .world import ExtractionParams

        super().__init__(world, columns)
        params = params or ExtractionParams()
        recording = world.recording
        starts: dict[int, tuple] = {}
        events: dict[int, list[tuple]] = {}
        for body in self.ids:
            track = recording.tracks[int(body)]
            if not is_vehicle(track) or track.last_frame - track.first_frame < 2:
                continue
            start = max(frames.first, track.first_frame + 1)
            if start >= track.last_frame or start > frames.end:
                continue
            actions = extracted_actions(recording, int(body), params)
            if not actions:
                continue
            in_force = actions[0]
            for action in actions:
                if action.start_frame <= start:
                    in_force = action
                elif action.start_frame < frames.end:
                    events.setdefault(action.start_frame, []).append((int(body), action))
            starts[int(body)] = (start, in_force)
        self._starts = starts
        self._events = {frame: items for frame, items in sorted(events.items())}

    def rebase(self, world, joined) -> None:
        super().rebase(world, joined)
        begin = [(int(i), *self._starts[int(i)]) for i in joined if int(i) in self._starts
                 and self._starts[int(i)][0] >= world.frame]
        if begin:
            _do(world, [b for b, _, _ in begin], [a for _, _, a in begin], [s for _, s, _ in begin])

    def before_step(self, world, frame: int) -> None:
        items = self._events.get(frame)
        if not items:
            return
        modes = world.state.ints[_MODE, 0]
        column = world._column
        live = [(body, action) for body, action in items
                if body in column and modes[column[body]] == BodyMode.CONTROLLED]
        if live:
            _do(world, [b for b, _ in live], [a for _, a in live], frame)

    def at_decision(self, world, frame: int, agent_columns: np.ndarray) -> None:
        self.remove_off_road(world)


def _do(world, ids, actions: list, frames) -> None:
    action = Action(np.array([a.speed for a in actions], dtype=np.float64),
                    np.array([a.speed_frame for a in actions], dtype=np.float64),
                    np.array([a.lane for a in actions], dtype=np.int64),
                    np.array([a.lane_frame for a in actions], dtype=np.float64))
    world.do_many(ids, action, frames)


class ReactiveBackground(Background):
    """The ``reactive`` background (module docstring)."""

    name = "reactive"

    def __init__(self, world, columns, profile, radius: float, context: float, horizon_s: float,
                 candidates: str = "nearby"):
        super().__init__(world, columns)
        recording = world.recording
        self._vehicle = {int(i) for i in self.ids if is_vehicle(recording.tracks[int(i)])}
        self.vehicle_columns = self.columns
        self.profile = profile
        self.radius = float(radius)
        self.context = float(context)
        self.rate = recording.meta.frame_rate
        self.horizon = max(1, int(round(horizon_s * self.rate)))
        self.candidates = candidates
        self.lives = world._lives()
        self.planned_calls = 0

    def rebase(self, world, joined) -> None:
        super().rebase(world, joined)
        self.vehicle_columns = np.array([c for c, i in zip(self.columns, self.active_ids) if int(i) in self._vehicle],
                                        dtype=np.int64)
        self.lives = world._lives()

    def at_decision(self, world, frame: int, agent_columns: np.ndarray) -> None:
        self.remove_off_road(world)
        columns = self._nearby(world, frame, agent_columns)
        if len(columns) == 0:
            return
        real = world.state.real[:, 0]
        present = world.state.ints[_PRESENT, 0] == 1
        px, py = real[_PX], real[_PY]
        planned, candidates = [], []
        context = np.zeros(world.num_bodies, dtype=bool)
        for column in columns:
            body = int(world.body_ids[column])
            containing = world.lanes_containing(body)
            if not containing:
                continue
            options = lane_options(world.recording.road_map, containing, world.config.follow_successors)
            u = float(real[_VX, column] * real[_COS, column] + real[_VY, column] * real[_SIN, column])
            planned.append(int(column))
            candidates.append(self._candidates(frame, options, u))
            same_way = real[_COS] * real[_COS, column] + real[_SIN] * real[_SIN, column] > MIN_HEADING_COS
            context |= present & same_way & ((px - px[column]) ** 2 + (py - py[column]) ** 2 <= self.context ** 2)
        if not planned:
            return
        best = self._plan(world, frame, planned, candidates, context)
        ids = [int(world.body_ids[c]) for c in planned]
        speed, speed_frame = (np.array([getattr(b, name) for b in best], dtype=np.float64)
                              for name in ("speed", "speed_frame"))
        world.do_many(ids, Action(speed, speed_frame, np.array([int(b.lane) for b in best], dtype=np.int64),
                                  np.array([float(b.lane_frame) for b in best])), frame)

    def _plan(self, world, frame: int, planned: list[int], candidates: list[Candidates], context: np.ndarray):
        """The best candidate of each planned column: ONE batched rollout of a sub-world (the planned vehicles and
        every body within ``reactive_context`` of one of them) cloned once per candidate of every planned vehicle;
        in the worlds of vehicle v's candidates v executes them (``World.do``; its outcome accumulators restart at
        the planning frame, as in ``planner.simulate_candidates``) while every other body keeps its current action
        or log. Scores: ``planner.reward_features`` under the profile, first strict argmax."""
        context[planned] = True
        order = planned + [int(c) for c in np.nonzero(context)[0] if int(c) not in set(planned)]
        local = world.subset([int(world.body_ids[c]) for c in order])
        sizes = [len(c) for c in candidates]
        trial = local.clone(sum(sizes))
        ids = [int(world.body_ids[c]) for c in planned]
        offset = 0
        for body, cands in zip(ids, candidates):
            trial.do(body, cands.action(np.arange(len(cands))), frame, worlds=slice(offset, offset + len(cands)))
            offset += len(cands)
        outcome = trial.rollout(self.horizon, ids)
        self.planned_calls += len(planned)
        best, offset = [], 0
        for p, cands in enumerate(candidates):
            block = slice(offset, offset + len(cands))
            offset += len(cands)
            lt, fs, dh, mef, done, present = (np.asarray(getattr(outcome, name))[block, p][None, :] for name in
                                              ("lane_transitions", "final_speed", "dist_headway", "max_env_force",
                                               "action_done", "present"))
            single = Outcome(lt, fs, dh, mef, done, present, body_ids=outcome.body_ids[p:p + 1], frame=outcome.frame)
            values = rewards(reward_features(single, self.profile), self.profile)
            best.append(cands.action(int(first_best(values)[0])))
        return best

    def _nearby(self, world, frame: int, agent_columns: np.ndarray) -> np.ndarray:
        """Background vehicle columns within the radius of a live agent that can be planned at ``frame``."""
        candidates = self.vehicle_columns
        if len(candidates) == 0 or len(agent_columns) == 0:
            return candidates[:0]
        real = world.state.real[:, 0]
        it = world.state.ints[:, 0]
        present = it[_PRESENT, candidates] == 1
        dx = real[_PX, candidates, None] - real[_PX][None, agent_columns]
        dy = real[_PY, candidates, None] - real[_PY][None, agent_columns]
        ahead = (real[_COS, candidates, None] * real[_COS][None, agent_columns]
                 + real[_SIN, candidates, None] * real[_SIN][None, agent_columns]) > MIN_HEADING_COS
        near = (((dx * dx + dy * dy) <= self.radius ** 2) & ahead).any(axis=1) & present
        mode = it[_MODE, candidates]
        simulated = (mode == _CONTROLLED) & (it[_START, candidates] <= frame)
        first, last = self.lives[candidates].T
        startable = ((mode == _RECORDED) & (first < frame) & (frame < last)
                     & (frame <= world.recorded.last_frame))
        return candidates[near & (simulated | startable)]

    def _candidates(self, frame: int, options, speed: float) -> Candidates:
        if self.candidates == "full":
            return candidate_grid(frame, options, self.rate)
        speeds = SPEED_GOALS[np.abs(SPEED_GOALS - speed) <= NEARBY_SPEED]
        if len(speeds) == 0:
            speeds = SPEED_GOALS[[int(np.argmin(np.abs(SPEED_GOALS - speed)))]]
        speed, lane = np.meshgrid(speeds, np.asarray(options, dtype=np.int64), indexing="ij")
        count = speed.size
        return Candidates(speed.ravel(), np.full(count, frame + NEARBY_GOAL_OFFSET * self.rate), lane.ravel(),
                          np.full(count, float(frame)))


class IdmBackground(Background):
    """The ``idm`` background (module docstring)."""

    name = "idm"

    def __init__(self, world, columns, params: IdmParams | None = None) -> None:
        super().__init__(world, columns)
        self.params = params or IdmParams()
        tracks = world.recording.tracks
        self.vehicle_ids = np.array([i for i in self.ids if is_vehicle(tracks[int(i)])
                                     and tracks[int(i)].last_frame - tracks[int(i)].first_frame >= 2], dtype=np.int64)
        if self.params.desired_speed is None:
            recorded = [float(tracks[int(i)].speed().max()) for i in self.vehicle_ids]
            self.desired = np.maximum(np.array(recorded, dtype=np.float64), self.params.min_desired_speed)
        else:
            self.desired = np.full(len(self.vehicle_ids), float(self.params.desired_speed))
        rate = world.recording.meta.frame_rate
        self.cooldown = int(round(self.params.cooldown * rate))
        self.changed = np.full(len(self.vehicle_ids), np.iinfo(np.int64).min // 2, dtype=np.int64)
        self.rows, self.vehicle_columns = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        self.lives = np.zeros((0, 2), dtype=np.int64)
        self.decisions = 0

    def rebase(self, world, joined) -> None:
        super().rebase(world, joined)
        column = world._column
        self.rows = np.array([r for r, i in enumerate(self.vehicle_ids) if int(i) in column], dtype=np.int64)
        self.vehicle_columns = np.array([column[int(i)] for i in self.vehicle_ids[self.rows]], dtype=np.int64)
        self.lives = world._lives()[self.vehicle_columns]

    def before_step(self, world, frame: int) -> None:
        columns = self.vehicle_columns
        if len(columns) == 0:
            return
        self._start(world, frame)
        it = world.state.ints[:, 0]
        driven = (it[_MODE, columns] == _CONTROLLED) & (it[_START, columns] < frame) \
            & (it[_PRESENT, columns] == 1)
        if not driven.any():
            return
        chosen = columns[driven]
        real, p, g = world.state.real[:, 0], self.params, world.geometry
        real[_VG, chosen] = idm_speed_goals(
            chosen, columns, self.desired[self.rows], float(p.min_desired_speed), real[_PX], real[_PY], real[_COS],
            real[_SIN], real[_VX], real[_VY], it[_PRESENT] == 1, world.state.lanes[0], it[_LG], g.half_length,
            g.half_width, float(p.reach), p.compiled(), SPEED_HORIZON_MIN)
        real[_FVG, chosen] = frame

    def _start(self, world, frame: int) -> None:
        """Simulate from ``frame`` the vehicles still following their log that can start there (inside their
        recorded life and the World's data, centre on a lane), with their current lane as the lane goal."""
        columns = self.vehicle_columns
        it = world.state.ints[:, 0]
        first, last = self.lives.T
        ready = ((it[_MODE, columns] == _RECORDED) & (it[_PRESENT, columns] == 1) & (first < frame)
                 & (frame < last))
        if not ready.any() or frame > world.recorded.last_frame:
            return
        lanes = world.state.lanes[0, columns[ready]]
        starting = columns[ready][lanes.any(axis=1)]
        lanes = lanes[lanes.any(axis=1)]
        if len(starting) == 0:
            return
        real = world.state.real[:, 0]
        speed = np.maximum(real[_VX, starting] * real[_COS, starting] + real[_VY, starting] * real[_SIN, starting], 0.0)
        lane = world.lane_index.ids[lanes.argmax(axis=1)]
        world.do_many(world.body_ids[starting].tolist(), Action(speed, np.full(len(starting), float(frame)), lane,
                                                                np.full(len(starting), float(frame))), frame)

    def at_decision(self, world, frame: int, agent_columns: np.ndarray) -> None:
        self.remove_off_road(world)
        columns = self.vehicle_columns
        if len(columns) == 0:
            return
        it = world.state.ints[:, 0]
        traffic = Traffic.of(world, columns, self.desired[self.rows], self.params.min_desired_speed)
        own = traffic.lane[columns]
        driven = ((it[_MODE, columns] == _CONTROLLED) & (it[_START, columns] < frame)
                  & traffic.present[columns] & (own >= 0))
        eligible = driven & (it[_LG, columns] == own) & (frame - self.changed[self.rows] >= self.cooldown)
        changing = driven & (it[_LG, columns] >= 0) & (it[_LG, columns] != own)
        t, p = traffic, self.params
        common = (t.px, t.py, t.cos_h, t.sin_h, t.present, t.goal, t.half_length, t.half_width, float(p.reach),
                  p.compiled())
        back = columns[changing][unsafe_lane_changes(columns[changing], t.speed, t.desired, t.lane, *common,
                                                     float(p.safe_decel))]
        self.decisions += 1
        side = world.lane_index.left if self.decisions % 2 else world.lane_index.right
        target = mobil_lane_changes(columns[eligible], side[own[eligible]][None, :], t.speed, t.desired, t.lane,
                                    *common, float(p.politeness), float(p.threshold), float(p.safe_decel))
        self.changed[self.rows[eligible][target >= 0]] = frame
        movers = np.concatenate([back, columns[eligible][target >= 0]])
        if len(movers):
            lanes = np.concatenate([traffic.lane[back], target[target >= 0]])
            frames = np.full(len(movers), float(frame))
            world.do_many(world.body_ids[movers].tolist(), Action(world.state.real[_VG, 0, movers].copy(), frames,
                                                                  world.lane_index.ids[lanes], frames), frame)


def make_background(name: str, world, columns, frames, config) -> Background:
    """The background mode ``name`` for the bodies ``columns`` of ``world``."""
    if name == "replay":
        return Background(world, columns)
    if name == "track":
        return TrackBackground(world, columns, frames, config.extraction)
    if name == "reactive":
        return ReactiveBackground(world, columns, config.reactive_profile, config.reactive_radius,
                                  config.reactive_context, config.reactive_horizon, config.reactive_candidates)
    if name == "idm":
        return IdmBackground(world, columns, config.idm)
    raise ConfigError(f"unknown background mode {name!r}; modes are ['replay', 'track', 'reactive', 'idm']")
