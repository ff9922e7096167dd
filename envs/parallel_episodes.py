"""The episodes of the PettingZoo environment: one fixed episode, or one drawn at every reset (option ``max_agents``).

Fixed (``max_agents`` None, the default): the window of option ``window`` (or ``duration`` s from the recording's first
frame; a convoy scene's common window for ``agents="scene"``) and the vehicles chosen by ``agents``, named
``vehicle_<trackId>``; every reset replays this episode.

Drawn (``max_agents`` = N): the agents are N slots ``agent_0``..``agent_<N-1>`` and each reset fills them anew, so that
``possible_agents`` stays the same while the episodes change. The reset seed draws, in this order and with the
environment's generator, the recording among option ``recording`` (one, a list, or ``"all"`` of ``data_dir``) or the
scene among the folder of option ``scenes``, then the first frame: ``window``'s first frame when given; else uniformly
among the recording's frames that leave one decision interval (``random_start``; False: the recording's first frame);
a scene starts at its agents' common window. The episode runs ``duration`` s from there (``window``: to its last
frame), to the recording's end at most. Its agents are the vehicles of ``agents`` (a scene: the scene's agents) that
can enter it (``env_data.agent_candidates``), the first N by first recorded frame (then track id) filling the slots in
that order; the others drive as background. Reset options ``recording`` and ``start_frame`` fix the draws. A draw
whose window has no vehicle that can be an agent is drawn again (at most ``MAX_DRAWS`` times, when draws can differ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcars.replay import ConfigError, Recording

from .env_config import EnvConfig
from .env_data import (
    EpisodeFrames,
    agent_candidates,
    load_scene_agents,
    resolve_recording,
    scene_window,
)
from .scenarios import Scenarios

__all__ = ["MAX_DRAWS", "Episode", "ParallelEpisodes"]

#: Draws of a window before a reset gives up finding one with an agent.
MAX_DRAWS = 100


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode of the parallel environment: its recording, frames and agents (track ids, in slot order)."""

    recording: Recording
    frames: EpisodeFrames
    agent_ids: tuple[int, ...]


class ParallelEpisodes:
    """The episodes of an environment's options (module docstring), or only ``fixed`` (validated parts); ConfigError
    for options naming none."""

    def __init__(self, config: EnvConfig, fixed: Episode | None = None):
        self.config = config
        self.drawn = config.max_agents is not None and fixed is None
        if fixed is not None:
            self.first = fixed
        elif not self.drawn:
            if config.scenes is not None or config.recording == "all" or isinstance(config.recording, tuple):
                raise ConfigError("options 'recording' (a list or 'all') and 'scenes' draw another episode at every "
                                  "reset; the agents of a PettingZoo environment may not change across resets, so give "
                                  "option max_agents=N as well (agents named agent_0..agent_<N-1>, filled per episode)")
            self.first = self._fixed()
        else:
            self._check_drawn(config)
            self._scenarios = Scenarios(config)
            if config.window is not None and (config.scenes is not None or len(self._scenarios) > 1):
                raise ConfigError("option 'window' names the frames of one recording; it cannot be used with "
                                  "'scenes' or several recordings")
            self.first = self.draw(np.random.default_rng(0))           # the options checked by one draw

    @staticmethod
    def _check_drawn(config: EnvConfig) -> None:
        if config.agents == "scene" and config.scenes is None:
            raise ConfigError("agents='scene' plays one scene (option 'scene'); with max_agents, give option 'scenes' "
                              "(a folder of scenes) to draw one per episode")
        if config.scene is not None:
            raise ConfigError("option 'scene' is used only with agents='scene' and without max_agents; give option "
                              "'scenes' (a folder) to draw scenes")
        if config.scenes is not None and config.agents not in ("all", "scene"):
            raise ConfigError("with option 'scenes' the agents are each scene's agents; leave option 'agents' at 'all'")

    def draw(self, rng: np.random.Generator, recording=None, start_frame=None) -> Episode:
        """The next episode (module docstring): the fixed one, or one drawn with ``rng``; ``recording`` and
        ``start_frame`` are the reset options (None to draw)."""
        if not self.drawn:
            if recording is not None or start_frame is not None:
                raise ConfigError("reset options 'recording' and 'start_frame' need option max_agents (without it the "
                                  "episode is fixed when the environment is made)")
            return self.first
        if start_frame is not None and self.config.window is not None:
            raise ConfigError("reset option 'start_frame' cannot move the frames of option 'window'")
        for _ in range(MAX_DRAWS):
            scenario = self._scenarios.scenario(self._scenarios.index(rng, recording))
            if self.config.window is not None:
                frames = EpisodeFrames.of(scenario.recording, self.config.window, self.config.duration, scenario.step)
            else:
                frames = scenario.frames(self._start(scenario, rng, start_frame))
            agents = list(scenario.starts) if self.config.scenes is not None else self.config.agents
            ids = self._slots(scenario.recording, frames, agents)
            if ids:
                return Episode(scenario.recording, frames, ids)
            if start_frame is not None or self.config.window is not None or not self._varies(scenario):
                break
        raise ConfigError(f"no vehicle can be an agent in the drawn episode ({scenario.label}, frames "
                          f"{frames.first}..{frames.last})")

    def _varies(self, scenario) -> bool:
        """Whether another draw can give another episode (several sources, or several start frames)."""
        lo, hi = scenario.window_starts
        return len(self._scenarios) > 1 or hi > lo

    @staticmethod
    def _start(scenario, rng: np.random.Generator, start_frame) -> int:
        lo, hi = scenario.window_starts
        if start_frame is None:
            return int(rng.integers(lo, hi + 1)) if hi > lo else lo
        latest = scenario.recording.frame_range[1] - scenario.step
        if isinstance(start_frame, bool) or not isinstance(start_frame, (int, np.integer)) \
                or not lo <= start_frame <= latest:
            raise ConfigError(f"reset option 'start_frame' = {start_frame!r}: {scenario.label} can start an episode "
                              f"at frames {lo}..{latest}")
        return int(start_frame)

    def _slots(self, recording: Recording, frames: EpisodeFrames, agents) -> tuple[int, ...]:
        """The first ``max_agents`` agents of the episode by first recorded frame, then track id."""
        ids = agent_candidates(recording, frames, agents, self.config.agent_mode == "controlled")
        ordered = sorted(ids, key=lambda i: (recording.tracks[i].first_frame, i))
        return tuple(ordered[:self.config.max_agents])

    def _fixed(self) -> Episode:
        config = self.config
        window: tuple[int, int] | None
        if config.agents == "scene":
            if config.recording is not None or config.data_dir is not None:
                raise ConfigError("agents='scene' reads the scene's trimmed recording (option 'scene'); do not pass "
                                  "options 'recording' or 'data_dir' with it")
            recording, ids = load_scene_agents(config.scene)
            window = config.window or scene_window(recording, ids)
        else:
            if config.scene is not None:
                raise ConfigError("option 'scene' is used only with agents='scene'")
            recording = resolve_recording(config.dataset, config.data_dir, config.recording)
            ids, window = config.agents, config.window
        step = config.decision_frames(recording.meta.frame_rate)
        frames = EpisodeFrames.of(recording, window, config.duration, step)
        agent_ids = agent_candidates(recording, frames, ids, config.agent_mode == "controlled")
        if not agent_ids:
            raise ConfigError(f"no vehicle can be an agent in frames {frames.first}..{frames.last} of recording "
                              f"{recording.meta.recording_id}")
        return Episode(recording, frames, agent_ids)
