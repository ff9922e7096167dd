"""The Gymnasium environment ``SimCARS-{highD,inD,exiD}-v0``: one ego vehicle of a recording, the other vehicles
in a background mode.

``gym.make("SimCARS-highD-v0", **options)`` (every option: ``default_config("gym")``; unknown or bad ones raise
ConfigError); as in highway-env, ``config={...}`` may hold them and ``env.unwrapped.configure({...})`` changes them
for the next ``reset()``. Each ``reset`` draws an episode (``scenarios``): with the reset seed the recording (option
``recording``: one, a list or "all") or convoy scene (option ``scenes``), the ego among the vehicles that can be one
(or option ``ego_id``) and its start frame among its recorded frames (``random_start``);
``reset(options={"recording": ..., "ego": ..., "start_frame": ...})`` fixes any of them. The episode plays
``duration`` seconds (to the recording's end at most): the ego enters in its recorded state and is then driven by
the actions (it goes on after its log ends). The episode terminates when the ego crashes or leaves the road and
truncates when it leaves the map along a road or at the window's end (``info["end"]``, with its ``summary``).
Internally each episode is a one-agent ``SimCARSParallelEnv`` (same actions, observations, rewards, backgrounds,
``infos``).

``clone()`` / ``restore(snapshot)`` save and restore the episode (World state + bookkeeping). Environments pickle
and deep-copy (a copy's renderer draws afresh).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

from simcars.replay import ConfigError

from .actions import action_type
from .env_config import make_config, merge_options
from .observations import observation_type
from .pettingzoo_env import EnvSnapshot, SimCARSParallelEnv
from .scenarios import Scenario, Scenarios

__all__ = ["RESET_OPTIONS", "SimCARSEnv"]

#: What ``reset(options=...)`` may fix (``scenarios`` module docstring).
RESET_OPTIONS = ("recording", "ego", "ego_id", "start_frame")


class SimCARSEnv(gym.Env):
    """See the module docstring."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(self, render_mode: str | None = None, config: Mapping[str, Any] | None = None, **options):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be one of {self.metadata['render_modes']} or None, got "
                              f"{render_mode!r}")
        self.render_mode = render_mode
        self._build(merge_options(config, options))

    def configure(self, config: Mapping[str, Any]) -> None:
        """Change options, as highway-env's ``configure``: the options of ``config`` replace the current ones (the
        rest are kept); the environment is rebuilt with them (spaces included) and the next ``reset()`` starts an
        episode under them. ConfigError (nothing changed) for an unknown option or a bad value."""
        before = dict(self.__dict__)
        try:
            self._build({**self._options, **merge_options(config, {})})
        except ConfigError:
            self.__dict__.clear()
            self.__dict__.update(before)
            raise

    def _build(self, options: dict[str, Any]) -> None:
        config = make_config(options, "gym")
        scenarios = Scenarios(config)
        first = scenarios.first
        self.config, self.scenarios, self._options = config, scenarios, options
        self.recording = first.recording
        self.metadata = {**type(self).metadata, "render_fps": first.recording.meta.frame_rate / first.step}
        self.action_space = action_type(config.action_type, config.speed_goals, config.goal_space).space()
        self.observation_space = observation_type(config).space()
        self.episode: SimCARSParallelEnv | None = None
        self.scenario: Scenario | None = None
        self.ego_id: int | None = None
        self._agent: str | None = None

    # ------------------------------------------------------------------------------------------------ API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode (``scenarios`` module docstring): the seed draws the recording or scene, the ego and
        the start frame; ``options`` ``recording``, ``ego`` (or ``ego_id``) and ``start_frame`` fix them.
        (observation, info)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ConfigError(f"unknown reset option(s) {unknown}; reset options are {list(RESET_OPTIONS)}")
        if options.get("ego") is not None and options.get("ego_id") is not None:
            raise ConfigError("give reset option 'ego' or 'ego_id' (the same), not both")
        ego = options.get("ego", options.get("ego_id"))
        scenario, ego, frames = self.scenarios.draw(self.np_random, options.get("recording"), ego,
                                                    options.get("start_frame"))
        self.scenario, self.recording, self.ego_id = scenario, scenario.recording, ego
        renderer = self.episode._renderer if self.episode is not None else None
        self.episode = SimCARSParallelEnv._from_parts(self.config, self.recording, frames, (ego,), self.render_mode)
        self.episode._renderer = renderer if renderer is not None and renderer.road_map is self.recording.road_map \
            else None
        self._agent = self.episode.possible_agents[0]
        observations, infos = self.episode.reset(seed=seed)
        return observations[self._agent], infos[self._agent]

    def step(self, action):
        """One decision interval of the ego vehicle: (observation, reward, terminated, truncated, info)."""
        if self.episode is None:
            raise ConfigError("call reset() before step()")
        if self._agent not in self.episode.agents:
            raise ConfigError(f"the episode of ego vehicle {self.ego_id} has ended (terminated or truncated): call "
                              f"reset() to start a new one before step()")
        observations, rewards, terminations, truncations, infos = self.episode.step({self._agent: action})
        agent = self._agent
        return (observations[agent], rewards[agent], terminations[agent], truncations[agent], infos[agent])

    def render(self):
        """The episode's top-down view (``SimCARSParallelEnv.render``); None before reset."""
        if self.episode is None:
            return None
        return self.episode.render()

    def close(self) -> None:
        """Release the episode's renderer."""
        if self.episode is not None:
            self.episode.close()

    # ------------------------------------------------------------------------------------------------ extras

    def episode_summary(self) -> dict[str, float | int | None]:
        """The ego's episode so far: whether it collided, was at fault, left the road; its progress (m) and ADE /
        FDE (m) against its log (``SimCARSParallelEnv.episode_summary``)."""
        if self.episode is None:
            raise ConfigError("call reset() before episode_summary()")
        return self.episode.episode_summary()

    def keep_action(self):
        """The goal action keeping the ego's lane with the speed goal nearest its current speed."""
        return self.episode.keep_action(self._agent)

    def clone(self) -> tuple[SimCARSParallelEnv, EnvSnapshot]:
        """Save the episode (the World state and bookkeeping); ``restore`` returns to it."""
        if self.episode is None:
            raise ConfigError("call reset() before clone()")
        return (self.episode, self.episode.clone())

    def restore(self, snapshot) -> None:
        """Return to a state saved by ``clone`` (of this or an earlier episode of this environment)."""
        episode, saved = snapshot
        self.episode = episode
        self.ego_id = int(episode.agent_ids[0])
        self._agent = episode.possible_agents[0]
        episode.restore(saved)

    @property
    def world(self):
        """The current episode's World."""
        return None if self.episode is None else self.episode.world
