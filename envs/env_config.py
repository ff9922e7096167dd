"""Every option of the Gymnasium and PettingZoo environments in one place: ``default_config()`` and validation.

The environments take one flat set of keyword arguments (``gym.make("SimCARS-highD-v0", **options)``,
``simcars.envs.parallel_env(**options)``); each is checked here and a bad one raises ``ConfigError`` naming the
key, the value and what was expected. ``default_config("parallel")`` / ``default_config("gym")`` list every option
with its default; ``OPTION_DOCS`` says what each means. Units: s, m, m/s, N.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from simcars.replay import DATASETS, ConfigError, Recording

from .planner import SPEED_GOALS, RewardProfile
from .rewards import DEFAULT_REWARD_PROFILE, coerce_profile
from .world import WorldConfig

__all__ = ["EnvConfig", "OPTION_DOCS", "default_config", "make_config"]

ACTION_TYPES = ("goal", "continuous")
OBSERVATION_TYPES = ("kinematics",)
GOAL_SPACES = ("discrete", "multidiscrete")
AGENT_MODES = ("controlled", "replay")
BACKGROUNDS = ("replay", "track", "reactive")
REACTIVE_CANDIDATES = ("nearby", "full")

#: What every option means (and its unit); the defaults are the fields of ``EnvConfig``.
OPTION_DOCS: dict[str, str] = {
    "dataset": "highd | ind | exid (built-in synthetic data) or round | unid (with data_dir)",
    "data_dir": "directory of real recordings in the dataset's format; None: the built-in synthetic recording",
    "recording": "recording id or file prefix in data_dir, or a replay.Recording; None: the first recording",
    "window": "parallel env: (first, last) frame of the episode (inclusive); None: `duration` s from the first frame",
    "duration": "episode length (s) when `window` is None (Gymnasium: from the ego's first frame)",
    "agents": "parallel env: 'all' vehicles of the window, 'scene' (the vehicles of a convoy scene), or track ids",
    "scene": "agents='scene': a scene meta JSON (trimmed recording beside it); None: the first built-in highD scene",
    "agent_mode": "'controlled' (agents drive by their actions) or 'replay' (agents follow their logs)",
    "ego_id": "Gymnasium: track id of the ego vehicle; None: chosen by the reset seed among eligible vehicles",
    "background": "non-agent vehicles: 'replay' (log), 'track' (simulated, tracking the log's extracted actions), "
                  "'reactive' (the paper's planner re-planning near the agents every decision step)",
    "decision_interval": "time between decisions (s); a whole number of frames (0.2 s = 5 frames at 25 Hz)",
    "action_type": "'goal' (speed goal index x lane change, executed by the controller) or 'continuous' "
                   "(normalised motor torque and steering angle in [-1, 1])",
    "speed_goals": "speed goals (m/s) of the goal action, indexed by the action",
    "goal_time": "time (s) after a decision by which the speed goal is to be reached",
    "goal_space": "goal action space: 'discrete' (index = speed index * 3 + lane change) or 'multidiscrete'",
    "observation_type": "'kinematics': ego block + K nearest neighbours, ego-centred, normalised (see observations)",
    "neighbours": "K, the number of neighbours observed",
    "observation_range": "neighbours farther than this (m) are not observed",
    "reward_profile": "reward weights of every agent: a RewardProfile, {metric: weight, 'bias': b} or 5 weights",
    "reward_profiles": "per-agent reward profiles {track id: profile} (e.g. fitted by simcars.analysis)",
    "crash_force": "a controlled agent whose |F_env| exceeds this (N) within a decision interval has crashed",
    "terminate_off_road": "a controlled agent whose centre is on no lane at a decision step has left the road",
    "world_config": "the World's WorldConfig (or a dict of its fields); None: WorldConfig()",
    "extraction": "ExtractionParams of the 'track' background (or a dict); None: the paper's parameters",
    "reactive_profile": "reward profile of the 'reactive' background's planner",
    "reactive_radius": "'reactive': background vehicles within this distance (m) of an agent are re-planned",
    "reactive_context": "'reactive': bodies within this distance (m) of a planned vehicle take part in its rollouts",
    "reactive_horizon": "'reactive': planning horizon (s)",
    "reactive_candidates": "'reactive': 'nearby' (speed goals within 5 m/s of the current speed, goal time "
                           "+2.5 s, every lane option) or 'full' (the paper's grid of spec §5.1)",
    "render_size": "(width, height) of rendered frames (pixels)",
    "render_scale": "pixels per metre; None: fit the whole map (or 4 px/m when following a vehicle)",
    "render_follow": "None: the whole map; 'ego': centred on the ego / first live agent; or a track id",
}


@dataclass(frozen=True)
class EnvConfig:
    """The validated options (see ``OPTION_DOCS``)."""

    dataset: str = "highd"
    data_dir: str | None = None
    recording: Any = None
    window: tuple[int, int] | None = None
    duration: float = 20.0
    agents: Any = "all"
    scene: str | None = None
    agent_mode: str = "controlled"
    ego_id: int | None = None
    background: str = "replay"
    decision_interval: float = 0.2
    action_type: str = "goal"
    speed_goals: tuple[float, ...] = tuple(float(v) for v in SPEED_GOALS)
    goal_time: float = 2.5
    goal_space: str = "discrete"
    observation_type: str = "kinematics"
    neighbours: int = 6
    observation_range: float = 100.0
    reward_profile: RewardProfile = DEFAULT_REWARD_PROFILE
    reward_profiles: Mapping[int, RewardProfile] | None = None
    crash_force: float = 2000.0
    terminate_off_road: bool = True
    world_config: WorldConfig | None = None
    extraction: Any = None
    reactive_profile: RewardProfile = DEFAULT_REWARD_PROFILE
    reactive_radius: float = 50.0
    reactive_context: float = 60.0
    reactive_horizon: float = 2.5
    reactive_candidates: str = "nearby"
    render_size: tuple[int, int] = (800, 400)
    render_scale: float | None = None
    render_follow: Any = None

    def decision_frames(self, frame_rate: float) -> int:
        """The decision interval in frames; ConfigError if it is not a whole, positive number of frames."""
        value = self.decision_interval * frame_rate
        frames = round(value)
        if frames < 1 or abs(value - frames) > 1e-6:
            raise ConfigError(f"decision_interval = {self.decision_interval} s is not a whole number of frames at "
                              f"{frame_rate:g} Hz; use e.g. {max(frames, 1) / frame_rate:g} s")
        return int(frames)


#: Options only one kind of environment takes.
PARALLEL_ONLY = ("window", "agents", "scene", "agent_mode")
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
    from .extraction import ExtractionParams

    result["extraction"] = ExtractionParams()
    result["reward_profiles"] = {}
    if kind == "gym":
        result["render_follow"] = "ego"
    return result


# ---------------------------------------------------------------------------------------------- validation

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


def _bool(key: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"option {key!r} must be True or False, got {value!r}")
    return bool(value)


def _window(value):
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise ConfigError(f"option 'window' must be a (first, last) pair of frames, got {value!r}")
    first, last = (_integer("window", v) for v in value)
    if last <= first:
        raise ConfigError(f"option 'window' must have last > first, got {value!r}")
    return (first, last)


def _agents(value):
    if isinstance(value, str):
        return _choice("agents", value, ("all", "scene"))
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return (int(value),)
    if not isinstance(value, Sequence) or not value:
        raise ConfigError(f"option 'agents' must be 'all', 'scene' or a non-empty list of track ids, got {value!r}")
    ids = tuple(_integer("agents", v) for v in value)
    if len(set(ids)) != len(ids):
        raise ConfigError(f"option 'agents' lists a track id twice: {list(ids)}")
    return ids


def _speed_goals(value):
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) == 0:
        raise ConfigError(f"option 'speed_goals' must be a non-empty list of speeds (m/s), got {value!r}")
    goals = tuple(_number("speed_goals", v, minimum=0.0) for v in value)
    return goals


def _size(value):
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise ConfigError(f"option 'render_size' must be (width, height) in pixels, got {value!r}")
    width, height = (_integer("render_size", v, minimum=16) for v in value)
    return (width, height)


def _world_config(value):
    if value is None or isinstance(value, WorldConfig):
        return value
    if isinstance(value, Mapping):
        return WorldConfig().replace(**value)
    raise ConfigError(f"option 'world_config' must be a WorldConfig or a dict of its fields, got {value!r}")


def _extraction(value):
    from .extraction import ExtractionParams

    if value is None or isinstance(value, ExtractionParams):
        return value
    if isinstance(value, Mapping):
        known = {f.name for f in fields(ExtractionParams)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise ConfigError(f"option 'extraction': unknown field(s) {unknown}; fields are {sorted(known)}")
        return ExtractionParams(**value)
    raise ConfigError(f"option 'extraction' must be ExtractionParams or a dict of its fields, got {value!r}")


def _profiles(value):
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ConfigError(f"option 'reward_profiles' must be a dict {{track id: profile}}, got {value!r}")
    result = {}
    for key, profile in value.items():
        track = _integer("reward_profiles", int(key[len("vehicle_"):]) if isinstance(key, str)
                         and key.startswith("vehicle_") and key[len("vehicle_"):].isdigit() else key)
        result[track] = coerce_profile(profile, f"reward_profiles[{key!r}]")
    return result


def _path(key: str, value):
    if value is None:
        return None
    if not isinstance(value, (str, os.PathLike)):
        raise ConfigError(f"option {key!r} must be a path, got {value!r}")
    return os.fspath(value)


def _recording(value):
    if value is None or isinstance(value, Recording):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, str) and value:
        return value
    raise ConfigError(f"option 'recording' must be a recording id, a file prefix or a Recording, got {value!r}")


def _follow(value):
    if value is None or value == "ego":
        return value
    return _integer("render_follow", value)


_VALIDATORS = {
    "dataset": lambda v: _choice("dataset", v, DATASETS),
    "data_dir": lambda v: _path("data_dir", v),
    "recording": _recording,
    "window": _window,
    "duration": lambda v: _number("duration", v, minimum=0.0, strict=True),
    "agents": _agents,
    "scene": lambda v: _path("scene", v),
    "agent_mode": lambda v: _choice("agent_mode", v, AGENT_MODES),
    "ego_id": lambda v: _integer("ego_id", v, allow_none=True),
    "background": lambda v: _choice("background", v, BACKGROUNDS),
    "decision_interval": lambda v: _number("decision_interval", v, minimum=0.0, strict=True),
    "action_type": lambda v: _choice("action_type", v, ACTION_TYPES),
    "speed_goals": _speed_goals,
    "goal_time": lambda v: _number("goal_time", v, minimum=0.0),
    "goal_space": lambda v: _choice("goal_space", v, GOAL_SPACES),
    "observation_type": lambda v: _choice("observation_type", v, OBSERVATION_TYPES),
    "neighbours": lambda v: _integer("neighbours", v, minimum=0),
    "observation_range": lambda v: _number("observation_range", v, minimum=0.0, strict=True),
    "reward_profile": lambda v: coerce_profile(v, "reward_profile"),
    "reward_profiles": _profiles,
    "crash_force": lambda v: _number("crash_force", v, minimum=0.0, strict=True),
    "terminate_off_road": lambda v: _bool("terminate_off_road", v),
    "world_config": _world_config,
    "extraction": _extraction,
    "reactive_profile": lambda v: coerce_profile(v, "reactive_profile"),
    "reactive_radius": lambda v: _number("reactive_radius", v, minimum=0.0),
    "reactive_context": lambda v: _number("reactive_context", v, minimum=0.0),
    "reactive_horizon": lambda v: _number("reactive_horizon", v, minimum=0.0, strict=True),
    "reactive_candidates": lambda v: _choice("reactive_candidates", v, REACTIVE_CANDIDATES),
    "render_size": _size,
    "render_scale": lambda v: _number("render_scale", v, minimum=0.0, strict=True, allow_none=True),
    "render_follow": _follow,
}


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
    values = {name: _VALIDATORS[name](value) for name, value in options.items()}
    if kind == "gym" and "render_follow" not in values:
        values["render_follow"] = "ego"
    return EnvConfig(**values)
