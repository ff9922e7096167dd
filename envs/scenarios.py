"""The episodes a Gymnasium environment draws from: recordings (option ``recording``: one, a list, or ``"all"`` of
``data_dir``) or convoy scenes (option ``scenes``: a folder of scene meta JSONs with their trimmed recordings).

Each ``reset`` draws, with the environment's seeded generator and in this order, the recording (or scene) when there
are several, the ego among the vehicles that can be one (unless ``ego_id`` is set), and the start frame uniformly
among the ego's recorded frames (``random_start``; a scene starts at its agents' common window). Reset options
``recording``, ``ego`` and ``start_frame`` fix any of them. A vehicle can be the ego from frame f when it is
recorded at f with a later frame left (a simulation starts where its recorded acceleration exists) and the recording
lasts one decision interval beyond f; the episode then runs ``duration`` s, to the recording's end at most.
Recordings are read when first drawn (and cached per process).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simcars.replay import ConfigError, Recording, load_scene

from .env_config import EnvConfig
from .env_data import EpisodeFrames, is_vehicle, recording_choices, resolve_recording, scene_window

__all__ = ["Scenario", "Scenarios"]


@dataclass(frozen=True, eq=False)
class Scenario:
    """One recording (or scene) to draw episodes from: ``starts`` maps each vehicle that can be the ego to its
    earliest and latest start frame; ``window_starts`` the earliest and latest start of a parallel env's episode
    (``parallel_episodes``); ``step`` (frames per decision) and ``length`` (frames of a full episode)."""

    label: str
    recording: Recording
    starts: dict[int, tuple[int, int]]
    window_starts: tuple[int, int]
    step: int
    length: int

    def frames(self, start: int) -> EpisodeFrames:
        """The episode from ``start``: ``length`` frames, to the recording's end at most."""
        return EpisodeFrames(start, min(self.recording.frame_range[1], start + self.length), self.step)


class Scenarios:
    """The scenarios of an environment's options (module docstring); ConfigError for options naming none."""

    def __init__(self, config: EnvConfig):
        self.config = config
        if config.scenes is not None:
            if config.recording is not None or config.data_dir is not None:
                raise ConfigError("option 'scenes' reads each scene's trimmed recording; do not pass options "
                                  "'recording' or 'data_dir' with it")
            folder = Path(config.scenes)
            if not folder.is_dir():
                raise ConfigError(f"option 'scenes': {folder} is not a directory")
            self._sources: tuple = tuple(sorted(folder.glob("*.json")))
            if not self._sources:
                raise ConfigError(f"option 'scenes': no scene meta JSON in {folder}")
        else:
            self._sources = recording_choices(config.dataset, config.data_dir, config.recording)
        self._loaded: dict[int, Scenario] = {}
        self.first = self.scenario(0)
        if config.ego_id is not None and len(self) == 1:
            _ego(self.first, config.ego_id)                       # a fixed ego must be one of the only scenario's

    def __len__(self) -> int:
        return len(self._sources)

    def scenario(self, index: int) -> Scenario:
        """The scenario of source ``index`` (read on first use)."""
        if index not in self._loaded:
            source = self._sources[index]
            self._loaded[index] = self._scene(source) if isinstance(source, Path) else self._recording(source)
        return self._loaded[index]

    def draw(self, rng: np.random.Generator, recording=None, ego=None,
             start_frame=None) -> tuple[Scenario, int, EpisodeFrames]:
        """The scenario, ego id and frames of the next episode (module docstring); the arguments are the reset
        options, None to draw."""
        scenario = self.scenario(self.index(rng, recording))
        if ego is None:
            ego = self.config.ego_id
        if ego is None:
            ids = list(scenario.starts)
            ego = ids[int(rng.integers(len(ids)))]
        ego = _ego(scenario, ego)
        lo, hi = scenario.starts[ego]
        if start_frame is None:
            start = int(rng.integers(lo, hi + 1)) if hi > lo else lo         # hi = lo without random_start
        else:
            start = _start(scenario, ego, start_frame)
        return scenario, ego, scenario.frames(start)

    def index(self, rng: np.random.Generator, recording=None) -> int:
        """The source of the next episode: the one named by reset option ``recording``, else drawn with ``rng``."""
        if recording is not None:
            return self._index_of(recording)
        return int(rng.integers(len(self))) if len(self) > 1 else 0

    def _index_of(self, recording) -> int:
        if self.config.scenes is not None:
            raise ConfigError("reset option 'recording' does not apply to scenes (option 'scenes')")
        names = []
        for index, source in enumerate(self._sources):
            name = source if isinstance(source, (int, str)) else self.scenario(index).recording.meta.recording_id
            if recording == name:
                return index
            names.append(name)
        raise ConfigError(f"reset option 'recording' = {recording!r} is not one of the environment's recordings "
                          f"{names}")

    def _recording(self, source) -> Scenario:
        recording = resolve_recording(self.config.dataset, self.config.data_dir, source)
        step, length = self._timing(recording)
        last = recording.frame_range[1]
        starts = {}
        for track_id, track in recording.tracks.items():
            latest = min(track.last_frame - 1, last - step)
            if is_vehicle(track) and track.last_frame - track.first_frame >= 2 and track.first_frame <= latest:
                starts[int(track_id)] = (track.first_frame, latest if self.config.random_start else track.first_frame)
        first = recording.frame_range[0]
        window_starts = (first, max(first, last - step) if self.config.random_start else first)
        return self._checked(Scenario(f"recording {recording.meta.recording_id}", recording, starts, window_starts,
                                      step, length))

    def _scene(self, path: Path) -> Scenario:
        meta, recording = load_scene(path)
        step, length = self._timing(recording)
        first, _ = scene_window(recording, meta.agent_ids)
        starts = {}
        for track_id in meta.agent_ids:
            track = recording.track(track_id)
            if is_vehicle(track) and track.first_frame <= first < track.last_frame and \
                    first + step <= recording.frame_range[1]:
                starts[int(track_id)] = (first, first)
        return self._checked(Scenario(f"scene {path.name}", recording, starts, (first, first), step, length))

    def _timing(self, recording: Recording) -> tuple[int, int]:
        rate = recording.meta.frame_rate
        step = self.config.decision_frames(rate)
        return step, max(int(round(self.config.duration * rate)), step)

    @staticmethod
    def _checked(scenario: Scenario) -> Scenario:
        if not scenario.starts:
            raise ConfigError(f"{scenario.label} has no vehicle that can be an ego")
        return scenario


def _ego(scenario: Scenario, ego) -> int:
    if isinstance(ego, bool) or not isinstance(ego, (int, np.integer)):
        raise ConfigError(f"ego must be a track id, got {ego!r}")
    if int(ego) not in scenario.starts:
        reason = "has no such track" if int(ego) not in scenario.recording.tracks else \
            "cannot be an ego (not a vehicle, or its log is too short for one decision step)"
        raise ConfigError(f"ego_id {ego}: {scenario.label} {reason}")
    return int(ego)


def _start(scenario: Scenario, ego: int, start_frame) -> int:
    lo, hi = scenario.starts[ego]
    if isinstance(start_frame, bool) or not isinstance(start_frame, (int, np.integer)) or not lo <= start_frame <= hi:
        raise ConfigError(f"reset option 'start_frame' = {start_frame!r}: vehicle {ego} of {scenario.label} can "
                          f"start an episode at frames {lo}..{hi}")
    return int(start_frame)
