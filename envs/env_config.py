"""Every option of the Gymnasium and PettingZoo environments in one place: ``default_config()`` and validation.

The environments take one flat set of keyword arguments (``gym.make("SimCARS-highD-v0", **options)``,
``simcars.envs.parallel_env(**options)``); each is checked here and a bad one raises ``ConfigError`` naming the
key, the value and what was expected. ``default_config("parallel")`` / ``default_config("gym")`` list every option
with its default; ``OPTION_DOCS`` says what each means. Units: s, m, m/s, N.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from simcars.replay import DATASETS, ConfigError, Recording

from .observations import OBSERVATION_TYPES
from .rewards import DEFAULT_REWARD_PROFILE, coerce_profile
from .world import SPEED_GOALS, RewardProfile, WorldConfig

__all__ = ["EnvConfig", "OPTION_DOCS", "default_config", "make_config", "merge_options"]

ACTION_TYPES = ("goal", "continuous")
GOAL_SPACES = ("discrete", "multidiscrete")
AGENT_MODES = ("controlled", "replay")
BACKGROUNDS = ("replay", "track", "reactive", "idm")
REACTIVE_CANDIDATES = ("nearby", "full")

# ---------------------------------------------------------------------------------------------- checks
# Each check takes (key, value) and returns the validated value or raises ConfigError naming the key.

def _choice(key: str, value, choices) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"option {key!r} must be one of {list(choices)}, got {value!r}")
    return value


def _number(key: str, value, minimum: float | None = None, strict: bool = False, allow_none: bool = False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(value)):
        raise ConfigError(f"option {key!r} must be a finite number, got {value!r}")
    value = float(value)
    if minimum is not None and (value < minimum or (strict and value == minimum)):
        raise ConfigError(f"option {key!r} must be {'>' if strict else '>='} {minimum:g}, got {value:g}")
    return value


def _integer(key: str, value, minimum: int | None = None, allow_none: bool = False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"option {key!r} must be an integer, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ConfigError(f"option {key!r} must be >= {minimum}, got {value}")
    return value


def _one_of(choices) -> Callable[[str, Any], str]:
    return lambda key, value: _choice(key, value, choices)


def _positive(key: str, value) -> float:
    return _number(key, value, minimum=0.0, strict=True)


def _non_negative(key: str, value) -> float:
    return _number(key, value, minimum=0.0)


def _bool(key: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"option {key!r} must be True or False, got {value!r}")
    return bool(value)


def _window(key: str, value):
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise ConfigError(f"option {key!r} must be a (first, last) pair of frames, got {value!r}")
    first, last = (_integer(key, v) for v in value)
    if last <= first:
        raise ConfigError(f"option {key!r} must have last > first, got {value!r}")
    return (first, last)


def _agents(key: str, value):
    if isinstance(value, str):
        return _choice(key, value, ("all", "scene"))
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return (int(value),)
    if not isinstance(value, Sequence) or not value:
        raise ConfigError(f"option {key!r} must be 'all', 'scene' or a non-empty list of track ids, got {value!r}")
    ids = tuple(_integer(key, v) for v in value)
    if len(set(ids)) != len(ids):
        raise ConfigError(f"option {key!r} lists a track id twice: {list(ids)}")
    return ids


def _speed_goals(key: str, value):
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) == 0:
        raise ConfigError(f"option {key!r} must be a non-empty list of speeds (m/s), got {value!r}")
    goals = tuple(_number(key, v, minimum=0.0) for v in value)
    return goals


def _size(key: str, value):
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise ConfigError(f"option {key!r} must be (width, height) in pixels, got {value!r}")
    width, height = (_integer(key, v, minimum=16) for v in value)
    return (width, height)


def _pair(key: str, value, check: Callable, what: str):
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise ConfigError(f"option {key!r} must be a pair {what}, got {value!r}")
    first, second = (check(key, v) for v in value)
    return (first, second)


def _cells(key: str, value) -> tuple[int, int]:
    return _pair(key, value, lambda k, v: _integer(k, v, minimum=1), "(along, across) of cell counts")


def _steps(key: str, value) -> tuple[float, float]:
    return _pair(key, value, _positive, "(along, across) of cell sizes in m")


def _world_config(key: str, value):
    if value is None or isinstance(value, WorldConfig):
        return value
    if isinstance(value, Mapping):
        return WorldConfig().replace(**value)
    raise ConfigError(f"option {key!r} must be a WorldConfig or a dict of its fields, got {value!r}")


def _parameters(key: str, value, kind: type):
    """A ``kind`` parameters dataclass from itself or a dict of some of its fields; None stays None."""
    if value is None or isinstance(value, kind):
        return value
    if isinstance(value, Mapping):
        known = {f.name for f in fields(kind)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise ConfigError(f"option {key!r}: unknown field(s) {unknown}; fields are {sorted(known)}")
        return kind(**value)
    raise ConfigError(f"option {key!r} must be {kind.__name__} or a dict of its fields, got {value!r}")


def _extraction(key: str, value):
    from .world import ExtractionParams

    return _parameters(key, value, ExtractionParams)


def _idm(key: str, value):
    from .idm import IdmParams

    return _parameters(key, value, IdmParams)


def _profile(key: str, value) -> RewardProfile:
    return coerce_profile(value, key)


def _profiles(key: str, value):
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ConfigError(f"option {key!r} must be a dict {{track id: profile}}, got {value!r}")
    result = {}
    for name, profile in value.items():
        track = _integer(key, int(name[len("vehicle_"):]) if isinstance(name, str)
                         and name.startswith("vehicle_") and name[len("vehicle_"):].isdigit() else name)
        result[track] = coerce_profile(profile, f"{key}[{name!r}]")
    return result


def _path(key: str, value):
    if value is None:
        return None
    if not isinstance(value, (str, os.PathLike)):
        raise ConfigError(f"option {key!r} must be a path, got {value!r}")
    return os.fspath(value)


def _one_recording(key: str, value):
    if isinstance(value, Recording):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, str) and value:
        return value
    raise ConfigError(f"option {key!r} must be a recording id, a file prefix, a Recording, a list of them or 'all', "
                      f"got {value!r}")


def _recording(key: str, value):
    if value is None or value == "all":
        return value
    if isinstance(value, (list, tuple)):
        if not value:
            raise ConfigError(f"option {key!r}: an empty list of recordings")
        return tuple(_one_recording(key, item) for item in value)
    return _one_recording(key, value)


def _follow(key: str, value):
    if value is None or value == "ego":
        return value
    return _integer(key, value)


def option(default, check: Callable[[str, Any], Any], doc: str):
    """A field of EnvConfig: its default, its check and what it means (and its unit) — each option written once."""
    return field(default=default, metadata={"check": check, "doc": doc})


# ---------------------------------------------------------------------------------------------- the options

@dataclass(frozen=True)
class EnvConfig:
    """The validated options: name, type, default, check and meaning of each (``OPTION_DOCS``)."""

    dataset: str = option("highd", _one_of(DATASETS),
                          "highd | ind | exid (built-in synthetic data) or round | unid (with data_dir)")
    data_dir: str | None = option(None, _path, "directory of real recordings in the dataset's format; None: the "
                                               "built-in synthetic recording")
    recording: Any = option(None, _recording, "recording id or file prefix in data_dir, or a replay.Recording; "
                                              "None: the first recording. Also a list of them or 'all' (every "
                                              "recording of data_dir), one drawn per episode (parallel env: with "
                                              "max_agents)")
    window: tuple[int, int] | None = option(None, _window, "parallel env: (first, last) frame of the episode "
                                                           "(inclusive); None: `duration` s from the first frame")
    duration: float = option(20.0, _positive, "episode length (s) when `window` is None (Gymnasium: from the ego's "
                                              "first frame)")
    agents: Any = option("all", _agents, "parallel env: 'all' vehicles of the window, 'scene' (the vehicles of a "
                                         "convoy scene), or track ids")
    scene: str | None = option(None, _path, "agents='scene': a scene meta JSON (trimmed recording beside it); None: "
                                            "the first built-in highD scene")
    agent_mode: str = option("controlled", _one_of(AGENT_MODES), "'controlled' (agents drive by their actions) or "
                                                                 "'replay' (agents follow their logs)")
    fixed_agents: bool = option(False, _bool, "parallel env: every possible agent stays in `agents` from reset to the "
                                              "episode's end (zero observations, no reward and infos 'active' False "
                                              "while it is not live), for SuperSuit and parameter sharing")
    max_agents: int | None = option(None, lambda key, value: _integer(key, value, minimum=1, allow_none=True),
                                    "parallel env: agents are N slots agent_0..agent_<N-1>, filled at every reset by "
                                    "the episode's first N vehicles to enter (the others are background), so that "
                                    "possible_agents stays the same when resets draw other episodes; None: agents "
                                    "vehicle_<trackId>, one fixed episode")
    ego_id: int | None = option(None, lambda key, value: _integer(key, value, allow_none=True),
                                "Gymnasium: track id of the ego vehicle; None: chosen by the reset seed among "
                                "eligible vehicles")
    scenes: str | None = option(None, _path, "a folder of convoy scenes (meta JSONs with their trimmed "
                                             "recordings); each episode draws a scene (Gymnasium: and an ego among "
                                             "its agents; parallel env: its agents are the agents, with max_agents) "
                                             "and starts at the scene's common window")
    random_start: bool = option(True, _bool, "the reset seed draws the episode's start: Gymnasium among the ego's "
                                             "recorded frames (False: its first recorded frame); parallel env with "
                                             "max_agents and no window, among the recording's frames (False: its "
                                             "first frame)")
    background: str = option("replay", _one_of(BACKGROUNDS),
                             "non-agent vehicles: 'replay' (log), 'track' (simulated, tracking the log's extracted "
                             "actions), 'reactive' (the paper's planner re-planning near the agents every decision "
                             "step), 'idm' (simulated, IDM car following and MOBIL lane changes)")
    decision_interval: float = option(0.2, _positive, "time between decisions (s); a whole number of frames (0.2 s "
                                                      "= 5 frames at 25 Hz)")
    action_type: str = option("goal", _one_of(ACTION_TYPES),
                              "'goal' (speed goal index x lane change, executed by the controller) or 'continuous' "
                              "(normalised motor torque and steering angle in [-1, 1])")
    speed_goals: tuple[float, ...] = option(tuple(float(v) for v in SPEED_GOALS), _speed_goals,
                                            "speed goals (m/s) of the goal action, indexed by the action")
    goal_time: float = option(2.5, _non_negative, "time (s) after a decision by which the speed goal is to be "
                                                  "reached")
    goal_space: str = option("discrete", _one_of(GOAL_SPACES), "goal action space: 'discrete' (index = speed index "
                                                               "* 3 + lane change) or 'multidiscrete'")
    observation_type: str = option("kinematics", _one_of(OBSERVATION_TYPES),
                                   "'kinematics' (ego block + K nearest neighbours, ego-centred, normalised), "
                                   "'occupancy_grid' (ego-aligned grid of presence, relative velocity, on-road), "
                                   "'time_to_collision' (speed hypotheses x lanes x time bins) or 'rgb' (top-down "
                                   "image of the ego's surroundings); shapes and units in observations")
    neighbours: int = option(6, lambda key, value: _integer(key, value, minimum=0),
                             "K, the number of neighbours observed")
    observation_range: float = option(100.0, _positive, "neighbours farther than this (m) are not observed "
                                                        "(kinematics, time_to_collision)")
    grid_cells: tuple[int, int] = option((21, 9), _cells, "occupancy_grid: cells (along, across) the ego heading, "
                                                          "the grid centred on the ego")
    grid_step: tuple[float, float] = option((5.0, 2.0), _steps, "occupancy_grid: cell size (along, across) the "
                                                                "ego heading (m)")
    image_size: tuple[int, int] = option((84, 84), _size, "rgb: (width, height) of the observed image (pixels)")
    image_scale: float = option(1.5, _positive, "rgb: pixels per metre of the observed image")
    reward_profile: RewardProfile = option(DEFAULT_REWARD_PROFILE, _profile,
                                           "reward weights of every agent: a RewardProfile, {metric: weight, "
                                           "'bias': b} or 5 weights")
    reward_profiles: Mapping[int, RewardProfile] | None = option(
        None, _profiles, "per-agent reward profiles {track id: profile} (e.g. fitted by simcars.analysis)")
    crash_force: float = option(2000.0, _positive, "a controlled agent whose |F_env| exceeds this (N) within a "
                                                   "decision interval has crashed")
    terminate_off_road: bool = option(True, _bool, "a controlled agent whose centre is on no lane at a decision "
                                                   "step has left the road")
    world_config: WorldConfig | None = option(None, _world_config, "the World's WorldConfig (or a dict of its "
                                                                   "fields); None: WorldConfig()")
    extraction: Any = option(None, _extraction, "ExtractionParams of the 'track' background (or a dict); None: the "
                                                "paper's parameters")
    reactive_profile: RewardProfile = option(DEFAULT_REWARD_PROFILE, _profile,
                                             "reward profile of the 'reactive' background's planner")
    reactive_radius: float = option(50.0, _non_negative, "'reactive': background vehicles within this distance (m) "
                                                         "of an agent are re-planned")
    reactive_context: float = option(60.0, _non_negative, "'reactive': bodies within this distance (m) of a "
                                                          "planned vehicle take part in its rollouts")
    reactive_horizon: float = option(2.5, _positive, "'reactive': planning horizon (s)")
    reactive_candidates: str = option("nearby", _one_of(REACTIVE_CANDIDATES),
                                      "'reactive': 'nearby' (speed goals within 5 m/s of the current speed, goal "
                                      "time +2.5 s, every lane option) or 'full' (the paper's grid of candidates)")
    idm: Any = option(None, _idm, "IdmParams of the 'idm' background (or a dict; accelerations m/s², headway s, gaps "
                                  "m, speeds m/s, cooldown s); None: the defaults (envs.idm)")
    render_size: tuple[int, int] = option((800, 400), _size, "(width, height) of rendered frames (pixels)")
    render_scale: float | None = option(None, lambda key, value: _number(key, value, minimum=0.0, strict=True,
                                                                         allow_none=True),
                                        "pixels per metre; None: fit the whole map (a long road: its width fills 60 % "
                                        "of the height; 4 px/m when following a vehicle)")
    render_follow: Any = option(None, _follow, "None: the whole map; 'ego': centred on the ego / first live agent; "
                                               "or a track id")

    def decision_frames(self, frame_rate: float) -> int:
        """The decision interval in frames; ConfigError if it is not a whole, positive number of frames."""
        value = self.decision_interval * frame_rate
        frames = round(value)
        if frames < 1 or abs(value - frames) > 1e-6:
            raise ConfigError(f"decision_interval = {self.decision_interval} s is not a whole number of frames at "
                              f"{frame_rate:g} Hz; use e.g. {max(frames, 1) / frame_rate:g} s")
        return int(frames)


#: What every option means (and its unit); the defaults are the fields of ``EnvConfig``.
OPTION_DOCS: dict[str, str] = {f.name: f.metadata["doc"] for f in fields(EnvConfig)}
_CHECKS: dict[str, Callable[[str, Any], Any]] = {f.name: f.metadata["check"] for f in fields(EnvConfig)}


#: Options only one kind of environment takes.
PARALLEL_ONLY = ("window", "agents", "scene", "agent_mode", "fixed_agents", "max_agents")
GYM_ONLY = ("ego_id",)


def option_names(kind: str) -> tuple[str, ...]:
    """Names of the options of ``kind`` ('parallel' or 'gym')."""
    excluded = GYM_ONLY if kind == "parallel" else PARALLEL_ONLY
    return tuple(f.name for f in fields(EnvConfig) if f.name not in excluded)


def default_config(kind: str = "gym") -> dict[str, Any]:
    """Every option of the ``kind`` environment ('gym' or 'parallel') with its default value."""
    if kind not in ("gym", "parallel"):
        raise ConfigError(f"kind must be 'gym' or 'parallel', got {kind!r}")
    defaults = EnvConfig()
    result = {name: getattr(defaults, name) for name in option_names(kind)}
    result["world_config"] = WorldConfig()
    from .world import ExtractionParams

    result["extraction"] = ExtractionParams()
    result["reward_profiles"] = {}
    if kind == "gym":
        result["render_follow"] = "ego"
    return result


def make_config(options: Mapping[str, Any], kind: str) -> EnvConfig:
    """Validated EnvConfig of ``kind`` ('parallel' or 'gym') from keyword ``options`` (defaults for the rest).

    ConfigError for an unknown option (listing the known ones) or a bad value (naming the option and value)."""
    names = option_names(kind)
    unknown = sorted(set(options) - set(names))
    if unknown:
        other = "the Gymnasium" if kind == "parallel" else "the PettingZoo"
        hint = [k for k in unknown if k in (GYM_ONLY if kind == "parallel" else PARALLEL_ONLY)]
        extra = f" ({hint} belong to {other} environment)" if hint else ""
        raise ConfigError(f"unknown option(s) {unknown}{extra}; options are {sorted(names)}")
    values = {name: _CHECKS[name](name, value) for name, value in options.items()}
    if kind == "gym" and "render_follow" not in values:
        values["render_follow"] = "ego"
    return EnvConfig(**values)


def merge_options(config: object, options: Mapping[str, Any]) -> dict[str, Any]:
    """The options of highway-env's ``config={...}`` (a mapping of option names, or None) with the keyword
    ``options``; ConfigError if ``config`` is not such a mapping or names an option also given as a keyword."""
    if config is None:
        return dict(options)
    if not isinstance(config, Mapping) or not all(isinstance(key, str) for key in config):
        raise ConfigError(f"config must be a mapping of option names to values, got {config!r}")
    twice = sorted(set(config) & set(options))
    if twice:
        raise ConfigError(f"option(s) {twice} given both in config= and as keywords; give each once")
    return {**config, **options}
