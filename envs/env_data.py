"""The data of an environment episode: which recording (built-in synthetic by default, or real files), which
window of frames, which vehicles can be agents, and the convoy scene for ``agents="scene"``.

Recordings are read once per process and shared (they are immutable): ``load_recording`` caches by dataset,
directory and recording id.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simcars.replay import (
    BUILTIN,
    ConfigError,
    Recording,
    SceneError,
    builtin_dir,
    builtin_scenes_dir,
    load_scene,
    read_recording,
    recording_ids,
)

__all__ = ["EpisodeFrames", "NON_VEHICLE_CLASSES", "is_vehicle", "load_recording", "load_scene_agents",
           "recording_choices", "resolve_recording"]

#: Track classes that are never agents nor simulated (they always replay their logs).
NON_VEHICLE_CLASSES = ("pedestrian", "bicycle")


def is_vehicle(track) -> bool:
    """Whether a track is a motor vehicle (can be an agent / be simulated by the car model)."""
    return track.vehicle_class.strip().lower() not in NON_VEHICLE_CLASSES


@functools.lru_cache(maxsize=16)
def _read(dataset: str, directory: str, recording) -> Recording:
    return read_recording(directory, recording, dataset)


def _directory(dataset: str, data_dir) -> Path:
    """The folder of ``dataset``'s recordings: ``data_dir``, or the built-in data without one."""
    if data_dir is None:
        if dataset not in BUILTIN:
            raise ConfigError(f"dataset {dataset!r} has no built-in data (built-in: {sorted(BUILTIN)}); pass "
                              f"data_dir= with its recordings")
        return builtin_dir(dataset)
    directory = Path(data_dir)
    if not directory.is_dir():
        raise ConfigError(f"option 'data_dir': {directory} is not a directory")
    return directory


def load_recording(dataset: str, data_dir: str | os.PathLike | None = None, recording=None) -> Recording:
    """The recording ``recording`` (id or file prefix; None: the first) of ``dataset`` in ``data_dir`` (None: the
    built-in synthetic recording of highd / ind / exid). Cached per process."""
    directory = _directory(dataset, data_dir)
    if recording is None:
        ids = recording_ids(directory)
        if not ids:
            raise ConfigError(f"option 'data_dir': no recordings (NN_recordingMeta.csv) in {directory}")
        recording = ids[0]
    return _read(dataset, str(directory.resolve()), recording)


def recording_choices(dataset: str, data_dir, recording) -> tuple:
    """The recordings an episode is drawn from (each an id, a file prefix, a Recording or None for the first):
    option ``recording`` as one → itself; a list → its items (ids checked against ``data_dir``); ``"all"`` → every
    recording id of ``data_dir`` (of the built-in data without one). ConfigError naming the option otherwise."""
    if recording != "all" and not isinstance(recording, tuple):
        return (recording,)
    directory = _directory(dataset, data_dir)
    ids = recording_ids(directory)
    if recording == "all":
        if not ids:
            raise ConfigError(f"option 'recording' = 'all': no recordings (NN_recordingMeta.csv) in {directory}")
        return tuple(ids)
    missing = [r for r in recording if isinstance(r, int) and r not in ids]
    if missing:
        raise ConfigError(f"option 'recording': no recording {missing} in {directory}; its recordings are {ids}")
    if data_dir is not None and any(isinstance(r, Recording) for r in recording):
        raise ConfigError("give either Recording objects in option 'recording' or option 'data_dir', not both")
    return recording


def resolve_recording(dataset: str, data_dir, recording) -> Recording:
    """A Recording given as an object, or loaded by ``load_recording``; ConfigError if its dataset differs."""
    if recording == "all" or isinstance(recording, tuple):
        raise ConfigError(f"option 'recording' = {recording!r} names several recordings where one is read")
    if isinstance(recording, Recording):
        if data_dir is not None:
            raise ConfigError("give either option 'recording' as a Recording or option 'data_dir', not both")
        return recording
    return load_recording(dataset, data_dir, recording)


def load_scene_agents(scene: str | os.PathLike | None) -> tuple[Recording, tuple[int, ...]]:
    """The trimmed recording and the agents (head, tail, independents) of a convoy scene meta JSON (None: the
    first built-in highD scene)."""
    if scene is None:
        metas = sorted(builtin_scenes_dir().glob("*.json"))
        if not metas:
            raise ConfigError("no built-in convoy scene found; pass option 'scene' (a scene meta JSON)")
        scene = metas[0]
    meta, recording = load_scene(scene)
    return recording, tuple(meta.agent_ids)


@dataclass(frozen=True)
class EpisodeFrames:
    """The frames of an episode: window ``first..last`` (inclusive) and decisions every ``step`` frames at
    ``first, first + step, ...`` up to ``end`` (the last decision frame ≤ last, where the episode truncates)."""

    first: int
    last: int
    step: int

    @property
    def end(self) -> int:
        return self.first + (self.last - self.first) // self.step * self.step

    @property
    def steps(self) -> int:
        """Number of env steps of a full episode."""
        return (self.end - self.first) // self.step

    def entry(self, first_frame: int) -> int:
        """The first decision frame at or after ``first_frame``."""
        if first_frame <= self.first:
            return self.first
        return self.first + -(-(first_frame - self.first) // self.step) * self.step

    @classmethod
    def of(cls, recording: Recording, window, duration: float, step: int) -> EpisodeFrames:
        """Frames of ``window`` (or ``duration`` s from the recording's first frame), checked against it."""
        first_rec, last_rec = recording.frame_range
        if window is None:
            first = first_rec
            last = min(last_rec, first + int(round(duration * recording.meta.frame_rate)))
        else:
            first, last = window
            if first < first_rec or last > last_rec:
                raise ConfigError(f"option 'window' = {window} is outside the recording's frames "
                                  f"{first_rec}..{last_rec}")
        frames = cls(int(first), int(last), int(step))
        if frames.steps < 1:
            raise ConfigError(f"the episode window {first}..{last} is shorter than one decision interval "
                              f"({step} frames)")
        return frames


def agent_candidates(recording: Recording, frames: EpisodeFrames, agents, controlled: bool) -> tuple[int, ...]:
    """Track ids of the agents of an episode, in id order: the vehicles chosen by ``agents`` ('all' or ids) that
    can enter before the episode's last decision (replay: their log reaches the entry frame; controlled: a
    simulation can start there, which needs the recorded acceleration, so the entry is before the log's last
    frame). Explicit ids that cannot be agents raise ConfigError naming them."""
    if agents == "all":
        ids = [i for i, t in recording.tracks.items() if is_vehicle(t)
               and t.first_frame <= frames.last and t.last_frame >= frames.first]
        return tuple(i for i in ids if _can_enter(recording.tracks[i], frames, controlled))
    bad = []
    for i in agents:
        if i not in recording.tracks:
            raise ConfigError(f"option 'agents': recording {recording.meta.recording_id} has no track {i}; its "
                              f"track ids are {min(recording.tracks)}..{max(recording.tracks)}")
        track = recording.tracks[i]
        if not is_vehicle(track):
            raise ConfigError(f"option 'agents': track {i} is a {track.vehicle_class}; agents must be vehicles")
        if not _can_enter(track, frames, controlled):
            bad.append(i)
    if bad:
        raise ConfigError(f"option 'agents': track(s) {bad} cannot be agents in frames {frames.first}..{frames.last} "
                          f"(decisions every {frames.step} frames): their logs do not reach a decision frame before "
                          f"the episode's end {frames.end}" + (" with a frame left to start a simulation"
                                                                 if controlled else ""))
    return tuple(sorted(agents))


def _can_enter(track, frames: EpisodeFrames, controlled: bool) -> bool:
    entry = frames.entry(track.first_frame)
    if entry >= frames.end:
        return False
    if controlled:
        return entry < track.last_frame and track.first_frame + 1 < track.last_frame
    return entry <= track.last_frame


def scene_window(recording: Recording, agent_ids) -> tuple[int, int]:
    """The common window of a scene's agents: [max first frame, min last frame]."""
    tracks = [recording.track(i) for i in agent_ids]
    first = max(t.first_frame for t in tracks)
    last = min(t.last_frame for t in tracks)
    if last <= first:
        raise SceneError(f"the scene's agents {list(agent_ids)} share no frames")
    return first, last


def lives(recording: Recording, ids) -> np.ndarray:
    """(K, 2) first and last frame of the tracks ``ids``."""
    return np.array([[recording.tracks[i].first_frame, recording.tracks[i].last_frame] for i in ids],
                    dtype=np.int64).reshape(-1, 2)
