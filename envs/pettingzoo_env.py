"""The PettingZoo environment: ``parallel_env(...)`` → ``SimCARSParallelEnv``, a ParallelEnv over a window of a
recording whose agents are the recorded vehicles.

Episode (``parallel_episodes``): one window fixed at construction, agents ``vehicle_<trackId>`` (the default), or with
``max_agents`` one drawn at every reset (recording or scene, start frame), agents the slots ``agent_0``... The window
is cut into decision steps of ``decision_interval`` (k frames); one ``step()`` advances the World k frames.
``possible_agents`` are the vehicles that enter before the episode's last decision (or the slots). An agent enters at
the first decision frame at or after its first recorded frame, in its recorded state. It leaves:

* ``agent_mode="replay"`` (agents follow their logs, actions are accepted and ignored): truncated at the first
  decision frame at or after its log's last frame, with the observation, reward and infos of that last recorded
  frame;
* ``agent_mode="controlled"`` (default; agents drive by their actions, ``actions``): terminated when it crashes
  (|F_env| > ``crash_force`` within the interval) or leaves the road (centre on no lane beside the road,
  ``terminate_off_road``), truncated when it leaves the map along a road (past the end of a lane no lane continues,
  ``RoadMap.past_end``: the end of the recorded area), and then removed from the World (``World.remove``). A
  controlled agent is simulated from its entry (from the frame after its first recorded frame when it enters there:
  a simulation starts where the recorded acceleration exists, docs/method.md, "Recorded bodies") and goes on after
  its log ends.

Every live agent is truncated at the episode's last decision frame. ``infos[agent]`` holds ``metrics`` (r0..r4 of
the interval, ``rewards``), ``outcome`` (lane transitions, final speed m/s, headway m, max |F_env| N), ``track_id``,
``frame``, the step's facts ``crashed``, ``at_fault``, ``collided_with``, ``off_road``, ``progress_m``,
``log_divergence_m`` (``episode_metrics``) and, when it leaves, ``end`` ("crash", "off_road", "map_exit",
"log_end", "episode_end") with its ``summary``; ``episode_summary()`` pools the agents. No wall-clock timings.
Terminations and truncations are Python bools; rewards Python floats. The other bodies move by the ``background``
mode (``background``). Everything is deterministic (no randomness in stepping).

``env.clone()`` → ``EnvSnapshot`` / ``env.restore(snapshot)``: the World state (three arrays) and the episode's
bookkeeping (a few (A,) arrays), for planning agents (MCTS etc.); a snapshot can be restored many times, within its
episode. The World that steps is the *active* World (``env.world``, ``active_world``): the bodies on the road.

``fixed_agents=True`` keeps every possible agent in ``agents`` for the whole episode (``fixed_agents``). As in
highway-env, ``parallel_env(config={...})`` may hold the options and ``env.configure({...})`` changes them (the
environment is rebuilt; call ``reset()`` next). Environments pickle and deep-copy.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from simcars.replay import ConfigError

from .actions import KEEP, ContinuousAction, GoalAction, action_type, update_lane_goals
from .active_world import REBASE_STEPS, ActiveWorld
from .background import make_background
from .env_config import EnvConfig, make_config, merge_options
from .env_data import EpisodeFrames
from .episode_metrics import episode_summary, new_accumulators, start_agents
from .fixed_agents import done_together, every_agent
from .interval_results import IntervalResults
from .observations import GlobalState, observation_type
from .parallel_episodes import Episode, ParallelEpisodes
from .rewards import ProfileTable, interval_rewards
from .routes import AgentRoutes
from .world import INT, REAL, Action, BodyMode, World, WorldConfig, WorldState

__all__ = ["EnvSnapshot", "SimCARSParallelEnv", "parallel_env"]

logger = logging.getLogger(__name__)

_PX, _PY, _VX, _VY, _COS, _SIN = (REAL[k] for k in ("px", "py", "vx", "vy", "cos_h", "sin_h"))
_CUMLT, _PRESENT, _MODE = INT["lane_transitions"], INT["present"], INT["mode"]
PENDING, LIVE, DONE = 0, 1, 2
#: ``end`` reasons that terminate an agent (the others truncate it: "map_exit", "log_end", "episode_end").
TERMINAL_ENDS = ("crash", "off_road")
#: ``end`` reasons after which the agent's body leaves the World.
REMOVED_ENDS = (*TERMINAL_ENDS, "map_exit")


def parallel_env(dataset: str | None = None, data_dir=None, recording=None, window=None, agents=None, *,
                 render_mode: str | None = None, config: Mapping[str, Any] | None = None,
                 **options) -> SimCARSParallelEnv:
    """A PettingZoo ParallelEnv over a recording window (module docstring; every option and its default:
    ``default_config``; the first five may be given by position, None meaning the default)."""
    named = {"dataset": dataset, "data_dir": data_dir, "recording": recording, "window": window, "agents": agents}
    options.update({name: value for name, value in named.items() if value is not None})
    return SimCARSParallelEnv(render_mode=render_mode, config=config, **options)


@dataclass(frozen=True, eq=False)
class EnvSnapshot:
    """A saved episode state (``SimCARSParallelEnv.clone``): the active World (shared constants) with a copy of
    its state, which window bodies it holds, and the episode's bookkeeping (of the episode of World ``master``)."""

    master: World
    world: World
    state: WorldState
    active: np.ndarray
    gone: np.ndarray
    arrays: dict[str, np.ndarray]
    agents: tuple[str, ...]


class SimCARSParallelEnv(ActiveWorld, IntervalResults, ParallelEnv):
    """See the module docstring. Build with ``parallel_env(...)``."""

    metadata: dict[str, Any] = {"name": "simcars_parallel_v0", "render_modes": ["human", "rgb_array"],
                                "render_fps": 5, "is_parallelizable": True}

    def __init__(self, render_mode: str | None = None, config: Mapping[str, Any] | None = None, **options):
        self._build(merge_options(config, options), render_mode)

    def configure(self, config: Mapping[str, Any]) -> None:
        """Change options, as highway-env's ``configure``: the options of ``config`` replace the current ones (the
        rest are kept) and the environment is rebuilt with them; call ``reset()`` next. ConfigError (nothing
        changed) for an unknown option or a bad value."""
        before = dict(self.__dict__)
        try:
            self._build({**self._options, **merge_options(config, {})}, self.render_mode)
        except ConfigError:
            self.__dict__.clear()
            self.__dict__.update(before)
            raise

    def _build(self, options: dict[str, Any], render_mode: str | None) -> None:
        self._options = options
        config = make_config(options, "parallel")
        self._episodes, self._rng = ParallelEpisodes(config), np.random.default_rng()
        first = self._episodes.first
        self._setup(config, first.recording, first.frames, first.agent_ids, render_mode)

    @classmethod
    def _from_parts(cls, config: EnvConfig, recording, frames: EpisodeFrames, agent_ids, render_mode=None):
        """An environment from validated parts (the Gymnasium environment builds one per episode)."""
        env = cls.__new__(cls)
        env._episodes = ParallelEpisodes(config, Episode(recording, frames, tuple(agent_ids)))
        env._rng = np.random.default_rng()
        env._setup(config, recording, frames, tuple(agent_ids), render_mode)
        return env

    def _setup(self, config: EnvConfig, recording, frames: EpisodeFrames, agent_ids, render_mode) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be one of {self.metadata['render_modes']} or None, got "
                              f"{render_mode!r}")
        self.config = config
        self.render_mode = render_mode
        self.recording = recording
        self.frames = frames
        self.metadata = {**type(self).metadata, "render_fps": recording.meta.frame_rate / frames.step}
        self.controlled = config.agent_mode == "controlled"
        world_config = config.world_config or WorldConfig()
        master = World.from_recording(recording, frames.first, last_frame=frames.last, config=world_config)
        self._master = master
        self._master_lives = master._lives()
        self.world = master
        ids = np.array(agent_ids, dtype=np.int64)
        self.agent_ids = ids
        slots = config.max_agents
        self.possible_agents = [f"vehicle_{i}" for i in ids] if slots is None else [f"agent_{k}" for k in range(slots)]
        self._names = self.possible_agents[:len(ids)]                 # the agent of each row
        self._row = {name: a for a, name in enumerate(self._names)}
        self._agent_master = np.array([master.column(int(i)) for i in ids], dtype=np.int64)
        self._columns = self._agent_master.copy()
        self._active = np.arange(master.num_bodies)
        self._lookahead = (REBASE_STEPS + 1) * frames.step
        lives = np.array([[recording.tracks[int(i)].first_frame, recording.tracks[int(i)].last_frame] for i in ids],
                         dtype=np.int64).reshape(-1, 2)
        self._lives, self._log_end = lives, lives[:, 1]
        self._entry = np.array([frames.entry(int(f)) for f in lives[:, 0]], dtype=np.int64)
        self._sim_start = np.maximum(self._entry, lives[:, 0] + 1)
        self._actions = action_type(config.action_type, config.speed_goals, config.goal_space)
        self._observation = observation_type(config)
        self._global = GlobalState(master, slots)
        self.state_space = self._global.space()
        profiles = config.reward_profiles or {}
        self._profiles = ProfileTable([profiles.get(int(i), config.reward_profile) for i in ids])
        self._observation_spaces = {name: self._observation.space() for name in self.possible_agents}
        self._action_spaces = {name: self._actions.space() for name in self.possible_agents}
        background = np.setdiff1d(np.arange(master.num_bodies), self._agent_master)
        self._background = make_background(config.background, master, background, frames, config)
        self._routes = AgentRoutes(recording.road_map, [recording.tracks[int(i)] for i in ids], master.lane_index.ids)
        self._goal_frames = config.goal_time * recording.meta.frame_rate
        self._renderer = None
        self.agents: list[str] = []
        self._arrays: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------------------------------------ spaces

    def observation_space(self, agent: str):
        """The agent's observation Box of the ``observation_type`` (``observations``; fixed shape)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str):
        """The agent's action space: Discrete / MultiDiscrete goals (speed goal × lane change) or a continuous Box."""
        return self._action_spaces[agent]

    @property
    def observation_names(self) -> tuple[str, ...]:
        """Names of the observation entries (``observations``)."""
        return self._observation.names

    # ------------------------------------------------------------------------------------------------ episode

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode: (observations, infos) of the agents recorded at its first frame. With ``max_agents`` the
        seed draws it, ``options`` ``recording`` and ``start_frame`` fixing the draws (``parallel_episodes``); other
        options are ignored. ``seed`` also seeds every possible agent's spaces (seed + the agent's index)."""
        if seed is not None:
            self._rng = np.random.default_rng(int(seed))
        options = dict(options or {})
        recording, start_frame = options.pop("recording", None), options.pop("start_frame", None)
        if self._episodes.drawn:
            self._draw(recording, start_frame)
        else:
            self._episodes.draw(self._rng, recording, start_frame)      # ConfigError for options that move it
        if options:
            logger.debug("reset options %s ignored", sorted(options))
        if seed is not None:
            for index, agent in enumerate(self.possible_agents):
                self._action_spaces[agent].seed(int(seed) + index)
                self._observation_spaces[agent].seed(int(seed) + index)
        self._rebase(None)
        count = len(self.agent_ids)
        self._arrays = {
            "status": np.zeros(count, dtype=np.int8),
            "lane_goal": np.full(count, -1, dtype=np.int64),
            "speed_goal": np.full(count, np.nan),
            "torque": np.full(count, np.nan),
            "steer": np.full(count, np.nan),
            "lt_base": np.zeros(count, dtype=np.int64),
            "terminated": np.zeros(count, dtype=bool),
            **new_accumulators(count),
        }
        entering = np.nonzero(self._entry == self.frames.first)[0]
        self._enter(entering)
        self._background.at_decision(self.world, self.world.frame, self._columns[self._live_rows()])
        observations = self._observe(entering)
        self.agents = [self._names[a] for a in entering]
        infos = {self._names[a]: {"track_id": int(self.agent_ids[a]), "frame": self.world.frame,
                                           **self._routes.info(a)} for a in entering}
        if self.render_mode == "human":
            self.render()
        if self.config.fixed_agents:
            self.agents = list(self.possible_agents)
            every_agent(self.possible_agents, set(observations), self._zero_observation(), observations, infos)
        return observations, infos

    def _draw(self, recording, start_frame) -> None:
        """Set up the next drawn episode; the slots' spaces (and their seeds) and a renderer of the same map stay."""
        episode = self._episodes.draw(self._rng, recording, start_frame)
        kept = self._observation_spaces, self._action_spaces, self._renderer
        self._setup(self.config, episode.recording, episode.frames, episode.agent_ids, self.render_mode)
        self._observation_spaces, self._action_spaces, self._renderer = kept
        if self._renderer is not None and self._renderer.road_map is not self.recording.road_map:
            self.close()

    def step(self, actions: dict[str, Any]):
        """Apply the live agents' ``actions`` for one decision interval: (observations, rewards, terminations,
        truncations, infos) of the agents that acted and of those entering now (reward 0); ``agents`` is then the
        live agents. ConfigError before ``reset()`` and once every agent is done (the episode has ended)."""
        if not self._arrays:
            raise ConfigError("call reset() before step()")
        arrays = self._arrays
        rows = self._live_rows()
        if len(rows) == 0 and not (self.config.fixed_agents and (arrays["status"] == PENDING).any()):
            raise ConfigError("the episode has ended (every agent is terminated or truncated): call reset() to start "
                              "a new one before step()")
        frame = self.world.frame
        if frame > self.frames.first and ((frame - self.frames.first) // self.frames.step) % REBASE_STEPS == 0:
            self._rebase(self.world)          # at the start of a step: the last step's agents keep their columns
        world = self.world
        self._act(rows, actions, frame)
        following = frame + self.frames.step
        captured = self._advance(rows, frame, following)
        outcome = self._interval_outcome(rows, captured)
        rewards, metrics = interval_rewards(outcome, self._profiles, rows)
        facts = self._facts(rows, outcome, following)
        ends = self._ends(rows, facts, following)
        infos = self._infos(rows, [self._names[a] for a in rows.tolist()], following, metrics, outcome,
                            captured, ends, facts)
        for a, end in ends.items():
            arrays["status"][a] = DONE
            arrays["terminated"][a] = end in TERMINAL_ENDS
            if end in REMOVED_ENDS:
                world.remove(int(self.agent_ids[a]))
        entering = np.nonzero((arrays["status"] == PENDING) & (self._entry == following))[0]
        self._enter(entering)
        live = self._live_rows()
        self._background.at_decision(world, following, self._columns[live])
        if not self.controlled:
            self._follow_recorded_lanes(rows)
        observations = self._observe(np.concatenate([rows, entering]), captured)
        names = self._names
        acted = [names[a] for a in rows.tolist()]
        rewards_out = dict(zip(acted, rewards.tolist()))
        terminations, truncations = dict.fromkeys(acted, False), dict.fromkeys(acted, False)
        for a, end in ends.items():
            (terminations if end in TERMINAL_ENDS else truncations)[names[a]] = True
        for a in entering.tolist():
            name = names[a]
            rewards_out[name] = 0.0
            terminations[name] = False
            truncations[name] = False
            infos[name] = {"track_id": int(self.agent_ids[a]), "frame": following}
        self.agents = [names[a] for a in live.tolist()]
        if self.render_mode == "human":
            self.render()
        if self.config.fixed_agents:
            over = not (arrays["status"] != DONE).any()
            every = self.possible_agents
            self.agents = [] if over else list(every)
            every_agent(every, set(rewards_out), self._zero_observation(), observations, infos)
            rewards_out = {name: rewards_out.get(name, 0.0) for name in every}
            terminations, truncations = done_together(every, over, {names[a] for a in np.flatnonzero(
                arrays["terminated"]).tolist()})
        return observations, rewards_out, terminations, truncations, infos

    # ------------------------------------------------------------------------------------------------ parts

    def _advance(self, rows: np.ndarray, frame: int, following: int) -> dict[int, tuple]:
        """Step the World from ``frame`` to the next decision ``following`` (the background moving before each
        frame, continuous actions applied as direct controls); the values captured at the last recorded frame of
        replayed agents ``rows`` whose log ends inside the interval (``_capture_rows``)."""
        world = self.world
        overrides = self._overrides(rows) if isinstance(self._actions, ContinuousAction) and self.controlled else None
        capture = self._capture_rows(rows, frame, following)
        captured: dict[int, tuple] = {}
        for f in range(frame, following):
            self._background.before_step(world, f)
            if overrides is None:
                world.step()
            else:
                world.step(overrides[0], overrides[1])
            if capture is not None:
                for a in capture.get(f + 1, ()):
                    captured[int(a)] = self._snapshot_of(int(a))
        return captured

    def _live_rows(self) -> np.ndarray:
        return np.nonzero(self._arrays["status"] == LIVE)[0]

    def _enter(self, rows: np.ndarray) -> None:
        """Agents ``rows`` enter at the current frame: live, with their initial goal lane."""
        if len(rows) == 0:
            return
        arrays = self._arrays
        arrays["status"][rows] = LIVE
        columns = self._columns[rows]
        start_agents(arrays, rows, np.stack([self.world.state.px[0, columns], self.world.state.py[0, columns]], 1))
        containing = self.world.state.lanes[0, self._columns[rows]]
        arrays["lane_goal"][rows] = update_lane_goals(arrays["lane_goal"][rows], containing, self.world.lane_index)

    def _act(self, rows: np.ndarray, actions: dict, frame: int) -> None:
        """Decode the live agents' actions and hand them to the World (``actions``); restart the outcome
        accumulators of every live agent at ``frame``."""
        arrays = self._arrays
        acting, values = self._acting(actions)
        world = self.world
        ids = self.agent_ids[rows]
        columns = self._columns[rows]
        if not self.controlled:
            world.reset_outcome(ids.tolist())
            arrays["lt_base"][rows] = world.state.ints[_CUMLT, 0, columns]
            return
        goal = isinstance(self._actions, GoalAction)
        change = np.full(len(self.agent_ids), KEEP, dtype=np.int64)
        if len(acting):
            first, second = self._actions.decode(values, [self._names[a] for a in acting.tolist()])
            if goal:
                arrays["speed_goal"][acting], change[acting] = first, second
            else:
                arrays["torque"][acting], arrays["steer"][acting] = first, second
        if goal:
            speed = arrays["speed_goal"][rows]
            never = np.isnan(speed)
            if never.any():                   # agents that never acted keep their speed
                speed[never] = self._speeds(columns[never])
                arrays["speed_goal"][rows[never]] = speed[never]
        else:
            speed = self._speeds(columns)
        goals = update_lane_goals(arrays["lane_goal"][rows], world.state.lanes[0, columns], world.lane_index,
                                  change[rows])
        arrays["lane_goal"][rows] = goals
        goal_frames = np.full(len(rows), frame + self._goal_frames)
        starts = np.maximum(self._sim_start[rows], frame)
        has_lane = goals >= 0
        for mask, lanes in ((has_lane, world.lane_index.ids[np.maximum(goals, 0)]), (~has_lane, None)):
            if mask.any():
                world.do_many(ids[mask].tolist(), Action(speed[mask], goal_frames[mask],
                                                         None if lanes is None else lanes[mask], goal_frames[mask]),
                              starts[mask])
        arrays["lt_base"][rows] = world.state.ints[_CUMLT, 0, columns]

    def _acting(self, actions: dict) -> tuple[np.ndarray, list]:
        """(rows, values) of the live agents among the keys of ``actions`` (others are ignored); ConfigError for a
        name that is no agent."""
        unknown = [name for name in actions if name not in self._row and name not in self._observation_spaces]
        if unknown:
            raise ConfigError(f"action for unknown agent {unknown[0]!r}; the agents are {self.possible_agents[:3]}...")
        filled = [(self._row[name], value) for name, value in actions.items() if name in self._row]
        acting = np.array([row for row, _ in filled], dtype=np.int64)
        values = [value for _, value in filled]
        live = self._arrays["status"][acting] == LIVE
        if not live.all():
            values = [value for value, ok in zip(values, live.tolist()) if ok]
            acting = acting[live]
        return acting, values

    def _speeds(self, columns: np.ndarray) -> np.ndarray:
        """Longitudinal speeds u (m/s, at least 0) of the World bodies ``columns``."""
        real = self.world.state.real[:, 0]
        return np.maximum(real[_VX, columns] * real[_COS, columns] + real[_VY, columns] * real[_SIN, columns], 0.0)

    def _overrides(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        torque = np.full(self.world.num_bodies, np.nan)
        steer = np.full(self.world.num_bodies, np.nan)
        torque[self._columns[rows]] = self._arrays["torque"][rows]
        steer[self._columns[rows]] = self._arrays["steer"][rows]
        return torque, steer

    # ------------------------------------------------------------------------------------------------ extras

    def state(self) -> np.ndarray:
        """The global state for centralised critics (``observations.GlobalState``): (N·10,) float32."""
        if not self._arrays:
            raise ConfigError("call reset() before state()")
        return self._global.state(self.world, self._active, self._agent_master[self._live_rows()],
                                  self._agent_master)

    def _zero_observation(self) -> np.ndarray:
        space = self._observation_spaces[self.possible_agents[0]]
        return np.zeros(space.shape, dtype=space.dtype)

    def episode_summary(self) -> dict[str, float | int | None]:
        """Collision, at-fault and off-road rates, mean progress (m) and ADE / FDE (m) against the log of the
        agents that have entered so far (``episode_metrics``); ConfigError before ``reset()``."""
        if not self._arrays:
            raise ConfigError("call reset() before episode_summary()")
        return episode_summary(self._arrays, np.flatnonzero(self._arrays["status"] != PENDING))

    def keep_action(self, agent: str):
        """The ``goal`` action that keeps the agent's lane with the speed goal nearest its current speed."""
        if not isinstance(self._actions, GoalAction):
            raise ConfigError("keep_action() exists for action_type='goal' only")
        a = self._row[agent]
        column = self._columns[a]
        real = self.world.state.real[:, 0]
        speed = real[_VX, column] * real[_COS, column] + real[_VY, column] * real[_SIN, column]
        return self._actions.encode(self._actions.nearest_speed_index(float(speed)), KEEP)

    def clone(self) -> EnvSnapshot:
        """Save the episode state (World state arrays + bookkeeping); see ``restore``."""
        if not self._arrays:
            raise ConfigError("call reset() before clone()")
        return EnvSnapshot(self._master, self.world, self.world.state.copy(), self._active.copy(), self._gone.copy(),
                           {k: v.copy() for k, v in self._arrays.items()}, tuple(self.agents))

    def restore(self, snapshot: EnvSnapshot) -> None:
        """Return to a state saved by ``clone`` (the snapshot stays valid for further restores)."""
        if not isinstance(snapshot, EnvSnapshot) or snapshot.master is not self._master:
            raise ConfigError("restore() takes a snapshot made by clone() of this environment in this episode")
        snapshot.world.state = snapshot.state.copy()
        self._set_world(snapshot.world, snapshot.active.copy())
        self._gone = snapshot.gone.copy()
        self._background.rebase(self.world, ())
        self._arrays = {k: v.copy() for k, v in snapshot.arrays.items()}
        self.agents = list(snapshot.agents)

    def roles(self) -> np.ndarray:
        """(N,) role of every World body for rendering: 0 background recorded, 1 background simulated, 2 live
        controlled agent, 3 live replayed agent, 4 agent not live."""
        it = self.world.state.ints[:, 0]
        simulated = (it[INT["mode"]] == BodyMode.CONTROLLED) & (it[INT["sim_start"]] <= self.world.frame)
        roles = simulated.astype(np.int8)
        if self._arrays:
            status = self._arrays["status"]
            inside = self._columns >= 0
            roles[self._columns[inside]] = np.where(status[inside] == LIVE, 2 if self.controlled else 3, 4)
        return roles

    def render(self):
        """The top-down view: an (H, W, 3) uint8 image for ``rgb_array``, a window for ``human``."""
        if self.render_mode is None:
            logger.warning("render() called without a render_mode (use 'rgb_array' or 'human')")
            return None
        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.recording.road_map, self.config, human=self.render_mode == "human",
                                      fps=self.metadata["render_fps"])
        follow = self.config.render_follow
        if follow == "ego":
            rows = self._live_rows() if self._arrays else []
            follow = int(self.agent_ids[rows[0]]) if len(rows) else None
        image = self._renderer.draw(self.world, self.roles(), follow)
        return image if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        """Release the renderer (and its window)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
