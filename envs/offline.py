"""Offline RL data: the recorded vehicles of a recording window as a Minari dataset (``write_minari_dataset``), the
transitions an agent of the PettingZoo environment would have had, had it driven as it was recorded.

The replay environment (``parallel_env(agent_mode="replay", agents="all", window=...)``: every vehicle follows its
log) gives each vehicle, every decision interval of k frames, its observation, reward and end. Each vehicle is one
episode, from its entry (the first decision frame at or after its first recorded frame) to its departure (its log's
end, or the window's last decision frame). Its step t, at decision frame b, holds

    observation       the environment's observation at b ((size,) float32 in [-1, 1], ``observations``; its lane
                      features are relative to the lane the replayed vehicle is in)
    action            the vehicle's extracted action (``world.extract_actions`` with the ``extraction`` option) in
                      force over the interval — the latest one starting before b + k, the first one if none does —
                      as the environment's goal action (``actions``): the speed goal nearest its speed goal (m/s) and
                      the lane change from the vehicle's goal lane towards its lane goal (``lane_change_towards``);
                      the goal lane starts as the lane containing the centre at entry and then follows these
                      changes, as a controlled agent's does (``update_lane_goals``)
    reward            the environment's reward of the interval (the reward profile's weighting of r0..r4)
    next observation  at b + k (at the log's last frame when the log ends inside the interval)
    terminated        the environment's: False (a replayed vehicle neither crashes nor leaves the road)
    truncated         the environment's: True at the vehicle's last step only

Vehicles whose actions cannot be extracted (a log too short to sample, a car on no lane) are left out and listed in
the metadata. Episodes are numbered in track id order; each episode's ``infos`` holds ``track_id`` and ``frame``
(the frame of each of its T + 1 observations).

Storage: Minari's ``arrow`` format in ``ROOT/<dataset id>/data``, ROOT being ``root`` or Minari's own
(``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``); ``minari.load_dataset(dataset_id)`` loads it with
``MINARI_DATASETS_PATH=ROOT``, ``minari.MinariDataset("ROOT/<dataset id>/data")`` with any. The dataset's metadata
key ``simcars`` (``dataset.storage.metadata["simcars"]``) records the recording, the frames, every environment
option used, the observation names, the episodes' track ids and the vehicles left out. An existing dataset is
replaced only with ``force=True``, and only once the new one is complete. Needs minari: ``pip install
'simcars[offline]'``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from simcars.replay import ConfigError, OutputError, Recording, SceneError

from .actions import GoalAction, lane_change_towards, update_lane_goals
from .pettingzoo_env import SimCARSParallelEnv, parallel_env
from .world import ExtractionParams, TimedAction, WorldConfig, extract_actions

__all__ = ["METADATA_KEY", "minari_dataset_path", "write_minari_dataset"]

#: Key of SimCARS' record in the dataset's metadata (module docstring).
METADATA_KEY = "simcars"
#: The environment options a dataset of recorded vehicles needs (the others are the caller's).
FIXED_OPTIONS = {"agent_mode": "replay", "agents": "all", "action_type": "goal"}
#: The environment variable Minari reads its datasets' root from.
ROOT_VARIABLE = "MINARI_DATASETS_PATH"


def _minari():
    try:
        import minari
    except ImportError:
        raise ConfigError("writing a Minari dataset needs minari: pip install 'simcars[offline]'") from None
    return minari


def minari_dataset_path(dataset_id: str, root: str | os.PathLike | None = None, option: str = "dataset id") -> Path:
    """The folder ``ROOT/<dataset_id>`` of a Minari dataset (ROOT: ``root``, or Minari's own root, module
    docstring); ConfigError naming ``option`` (e.g. ``--dataset-id``) for an id that is not ``[NAMESPACE/]NAME-vN``
    (letters, digits, ``-``, ``_``)."""
    _minari()
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except (TypeError, ValueError):      # TypeError: no -vN, or not a string
        raise ConfigError(f"{option} {dataset_id!r} is malformed: Minari ids are NAMESPACE/NAME-vN (the namespace "
                          f"optional; letters, digits, '-' and '_'), e.g. simcars/highd-replay-v0") from None
    return _root(root) / dataset_id


def _root(root: str | os.PathLike | None) -> Path:
    """The datasets' root folder: ``root``, or Minari's own (module docstring)."""
    from minari.storage import get_dataset_path

    return (get_dataset_path() if root is None else Path(root)).absolute()     # minari's writer needs it absolute


def write_minari_dataset(dataset_id: str, recording: Recording | int | str | None = None,
                         window: tuple[int, int] | None = None, *, root: str | os.PathLike | None = None,
                         force: bool = False, description: str | None = None, **options) -> Any:
    """Write the transitions of every recorded vehicle of a recording window as the Minari dataset ``dataset_id``
    (module docstring) and return it (a ``minari.MinariDataset``).

    Args:
        dataset_id: ``[NAMESPACE/]NAME-vN``.
        recording: a Recording, or a recording id / file prefix in the ``data_dir`` option; None: the first
            recording of ``data_dir`` or the built-in one of the ``dataset`` option (default highd).
        window: (first, last) frames, inclusive; None: the environment's default (``duration`` s from the first).
        root: the datasets' root folder (None: Minari's).  force: replace an existing dataset of this id.
        description: the dataset's description (None: one naming the recording and frames).
        options: further options of the PettingZoo environment (``default_config("parallel")``: decision interval,
            speed goals, observation, reward profiles, world and extraction parameters); ``agent_mode``, ``agents``
            and ``action_type`` are fixed (``FIXED_OPTIONS``).

    ConfigError for a malformed id, an existing dataset without ``force``, a bad option or window, or a window
    without a vehicle whose actions can be extracted; nothing is written then.
    """
    minari = _minari()
    path = minari_dataset_path(dataset_id, root)
    if path.exists() and not force:
        raise ConfigError(f"a Minari dataset {dataset_id!r} already exists at {path}; pass force=True to replace it "
                          f"or choose another id")
    for name, value in FIXED_OPTIONS.items():
        if options.setdefault(name, value) != value:
            raise ConfigError(f"option {name!r} must be {value!r} for a dataset of recorded vehicles, got "
                              f"{options[name]!r}")
    env = parallel_env(recording=recording, window=window, **options)
    episodes, skipped = _collect(env)
    if not episodes:
        raise ConfigError(f"no vehicle of frames {env.frames.first}..{env.frames.last} has extractable actions: "
                          f"{skipped}")
    meta = env.recording.meta
    text = description or (f"SimCARS: the recorded vehicles of {meta.dataset} recording {meta.recording_id}, frames "
                           f"{env.frames.first}..{env.frames.last}, as transitions with their extracted goal actions")
    buffers = [episode.buffer(k) for k, episode in enumerate(episodes)]
    _store(minari, dataset_id, _root(root), buffers, env, text, _metadata(env, episodes, skipped))
    return minari.MinariDataset(path / "data")


@dataclasses.dataclass
class _Episode:
    """One vehicle's episode while it is collected: its extracted actions and goal lane index, and its steps."""

    track_id: int
    actions: tuple[TimedAction, ...]
    goal: int
    observations: list[np.ndarray]
    frames: list[int]
    values: list[Any] = dataclasses.field(default_factory=list)
    rewards: list[float] = dataclasses.field(default_factory=list)
    terminations: list[bool] = dataclasses.field(default_factory=list)
    truncations: list[bool] = dataclasses.field(default_factory=list)

    def in_force(self, before: int) -> TimedAction:
        """The latest action starting before frame ``before`` (the first action if none does)."""
        starts = [action.start_frame for action in self.actions]
        return self.actions[max(int(np.searchsorted(starts, before, side="left")) - 1, 0)]

    def buffer(self, episode_id: int):
        """The episode as a ``minari`` EpisodeBuffer numbered ``episode_id``."""
        from minari.data_collector import EpisodeBuffer

        return EpisodeBuffer(id=episode_id, observations=np.stack(self.observations), actions=np.array(self.values),
                             rewards=self.rewards, terminations=self.terminations, truncations=self.truncations,
                             infos={"track_id": [self.track_id] * len(self.frames), "frame": list(self.frames)})


def _collect(env: SimCARSParallelEnv) -> tuple[list[_Episode], dict[int, str]]:
    """The episodes of every agent of the replay environment ``env`` whose actions can be extracted, in track id
    order, and why the others were left out (track id → reason)."""
    goal_action = GoalAction(env.config.speed_goals, env.config.goal_space)
    params = env.config.extraction or ExtractionParams()
    episodes: dict[str, _Episode] = {}
    skipped: dict[int, str] = {}
    observations, infos = env.reset()
    _enter(env, observations, infos, episodes, skipped, params)
    while env.agents:
        live = set(env.agents)
        acting = {name: episodes[name] for name in env.agents if name in episodes}
        _decide(env, goal_action, list(acting.values()))
        observations, rewards, terminations, truncations, infos = env.step({})   # replay: the logs drive
        for name, episode in acting.items():
            episode.rewards.append(float(rewards[name]))
            episode.terminations.append(bool(terminations[name]))
            episode.truncations.append(bool(truncations[name]))
            episode.observations.append(observations[name])
            episode.frames.append(int(infos[name]["frame"]))
        entering = {name: value for name, value in observations.items() if name not in live}
        _enter(env, entering, infos, episodes, skipped, params)
    return [episodes[name] for name in env.possible_agents if name in episodes], skipped


def _enter(env: SimCARSParallelEnv, observations: Mapping[str, np.ndarray], infos: Mapping[str, dict],
           episodes: dict[str, _Episode], skipped: dict[int, str], params: ExtractionParams) -> None:
    """Start the episodes of the agents entering with ``observations``; note those without extracted actions."""
    world = env.world
    for name, observation in observations.items():
        track_id = int(infos[name]["track_id"])
        try:
            actions = extract_actions(env.recording, track_id, params)
        except SceneError as error:
            skipped[track_id] = str(error)
            continue
        containing = world.state.lanes[0, [world.column(track_id)]]
        goal = int(update_lane_goals(np.array([-1]), containing, world.lane_index)[0])
        episodes[name] = _Episode(track_id, actions, goal, [observation], [int(infos[name]["frame"])])


def _decide(env: SimCARSParallelEnv, goal_action: GoalAction, live: list[_Episode]) -> None:
    """Append to the ``live`` episodes the goal action values of their vehicles at the current decision frame (module
    docstring); their goal lanes move on."""
    if not live:
        return
    world = env.world
    lanes = world.lane_index
    position = {int(lane_id): k for k, lane_id in enumerate(lanes.ids)}
    actions = [episode.in_force(world.frame + env.frames.step) for episode in live]
    containing = world.state.lanes[0, [world.column(episode.track_id) for episode in live]]
    kept = update_lane_goals(np.array([episode.goal for episode in live]), containing, lanes)
    change = lane_change_towards(kept, np.array([position.get(int(a.lane), -1) for a in actions]), lanes)
    goals = update_lane_goals(kept, containing, lanes, change)
    for episode, action, turn, goal in zip(live, actions, change.tolist(), goals.tolist()):
        episode.goal = int(goal)
        episode.values.append(goal_action.encode(goal_action.nearest_speed_index(action.speed), turn))


def _metadata(env: SimCARSParallelEnv, episodes: list[_Episode], skipped: dict[int, str]) -> dict[str, Any]:
    """SimCARS' record of a dataset (module docstring), JSON values only."""
    recording = env.recording
    config = env.config
    used = {field.name: getattr(config, field.name) for field in dataclasses.fields(config)}
    used["world_config"] = config.world_config or WorldConfig()
    used["extraction"] = config.extraction or ExtractionParams()
    return {"recording": _plain(recording), "frame_rate": recording.meta.frame_rate,
            "frames": {"first": env.frames.first, "last": env.frames.last, "decision_frames": env.frames.step,
                       "last_decision": env.frames.end},
            "env_options": _plain(used), "observation_names": list(env.observation_names),
            "track_ids": [episode.track_id for episode in episodes],
            "skipped": {str(track): reason for track, reason in sorted(skipped.items())},
            "simcars_version": _version()}


def _plain(value: Any) -> Any:
    """``value`` as JSON values: a Recording by its dataset, id and source, dataclasses as dicts of their fields,
    mappings as dicts, sequences and arrays as lists, numpy scalars as Python numbers."""
    if isinstance(value, Recording):
        return {"dataset": value.meta.dataset, "recording_id": value.meta.recording_id, "source": value.source,
                "frames": list(value.frame_range)}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {field.name: _plain(getattr(value, field.name)) for field in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(item) for item in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _version() -> str:
    try:
        from importlib.metadata import version
        return version("simcars")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        return "unknown"


def _store(minari, dataset_id: str, root: Path, buffers: list, env: SimCARSParallelEnv, description: str,
           metadata: dict[str, Any]) -> None:
    """Write the dataset into a hidden staging folder of ``root``, then move it to ``root/<dataset_id>`` (replacing
    what is there) with the namespace records it needs; the staging folder is removed whatever happens. OutputError
    naming the dataset's folder when a write fails (what was there is kept)."""
    staging: Path | None = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".simcars-dataset-", dir=root))
        agent = env.possible_agents[0]
        with _datasets_root(staging), warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=UserWarning, module="minari")   # unset author, permalink...
            dataset = minari.create_dataset_from_buffers(
                dataset_id, buffers, observation_space=env.observation_space(agent),
                action_space=env.action_space(agent), algorithm_name="SimCARS replay with extracted goal actions",
                description=description, data_format="arrow")
            dataset.storage.update_metadata({METADATA_KEY: metadata})
        for record in staging.rglob("namespace_metadata.json"):
            target = root / record.relative_to(staging)
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(record, target)
        _replace(staging / dataset_id, root / dataset_id, staging / ".replaced")
    except OSError as error:
        raise OutputError(f"{root / dataset_id}: cannot write the dataset: {error.strerror or error}; nothing was "
                          f"replaced") from error
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)


def _replace(new: Path, target: Path, old: Path) -> None:
    """Move folder ``new`` to ``target``; a folder already at ``target`` is moved to ``old`` first (and back if the
    move fails or is interrupted)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    replaced = target.exists()
    if replaced:
        target.rename(old)
    try:
        new.rename(target)
    except BaseException:
        if replaced and not target.exists():
            old.rename(target)
        raise


@contextlib.contextmanager
def _datasets_root(path: Path) -> Iterator[None]:
    """Minari's datasets' root is ``path`` inside the block (it reads ``MINARI_DATASETS_PATH`` on every call)."""
    before = os.environ.get(ROOT_VARIABLE)
    os.environ[ROOT_VARIABLE] = str(path)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ROOT_VARIABLE, None)
        else:
            os.environ[ROOT_VARIABLE] = before
