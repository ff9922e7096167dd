"""``AnalysisConfig``: every option of a causal analysis, in one frozen dataclass that travels from the command line
(or the library call) to the twin-world tests and the World, and is written into every output.

The defaults are SimCARS' method; ``AnalysisConfig.reference()`` is the reference implementation's as far as it can
be reproduced. Each option that changes the reference's method is a switch, so that every change can be measured on
its own (README, "What lifts SimCARS v2 here").
"""

from __future__ import annotations

import math
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path

from simcars.envs.world import ExtractionParams, RewardProfile, WorldConfig
from simcars.replay import ConfigError

__all__ = ["TWIN_FORMS", "AnalysisConfig"]

#: The twin-world forms (``twins`` module docstring).
TWIN_FORMS = ("asymmetric", "symmetric")


def _analysis_world() -> WorldConfig:
    return WorldConfig(continue_logs=True)


@dataclass(frozen=True)
class AnalysisConfig:
    """Every option of a causal analysis.

    Attributes:
        threshold: λ_a ≥ 0, the link threshold on the action distance (strict >; the paper's best F1 is at 0).
        twin: ``asymmetric`` (the reference's form and the default: the two forms tie on the development scenes of
            the convoy benchmark and the asymmetric one is ahead on the built-in scenes, README "Which way the
            links run") or ``symmetric`` (``twins``).
        extraction: ExtractionParams of the action extraction (the paper's 0.48/2.48/0.1/1.0/0.48, with the
            manoeuvre starts refined to the frame, ``envs.extraction``).
        world: WorldConfig of every World (defaults fix the reference's defects; the analysis's default also
            continues logged vehicles past the end of their logs, ``WorldConfig.continue_logs``, and the causing car
            of a counterfactual keeps a safe gap, ``WorldConfig.causing_keeps_gap``).
        restrict_to_scene_agents: only the scene's agents are affected / causing agents (the paper's runs); else
            every vehicle of the recording.
        first_action_causes: an agent's action 0 can be a cause, its counterfactual keeping the speed and lane it
            had when the action started (``twins.held_action``); the reference never tests action 0.
        first_action_effects: an agent's action 0 is explained too (by the causes whose actions started before it:
            the vehicles already in view when it appeared); the reference never explains action 0.
        discard_crashed: a pair whose causing agent crashes into a third party in its counterfactual world never
            links (the reference links it; ``twins`` module docstring, "Crashed counterfactuals").
        signed_lane_change: the reference's lane-change metric (``envs.planner`` module docstring).
        at_fault_collisions: the collision metric counts only collisions the planned car is at fault for
            (``envs.planner.RewardProfile``); the reference counts every collision.
        raw_time_headway: the reference's headway metric, dh/fs without the speed floor
            (``envs.planner`` module docstring).
        affected_right_of_way: the affected car's candidates feel only the contacts they are at fault for
            (``World.do``'s ``right_of_way``): the recorded drivers around it cannot react to its alternative
            actions, so one that would run into it from behind or from the side does not push it.
        followers_yield: the recorded agents following the affected car in its lane when its action starts are
            left out of its factual candidate worlds (``twins`` module docstring, "Followers").
        outcome_horizon_s: the longest horizon (s) over which an action's outcome is simulated and observed (None:
            until the agent's next action starts, as the reference; ``twins`` module docstring, "Horizon").
        headway_time_s: n of the headway metric r1 = min(dh / (n·fs), 1), the time gap (s) above which a gap counts
            as fully safe (``envs.planner.RewardProfile.headway_time``). 1 s, the gap motorway drivers keep, by default;
            the reference's 2 s ("two-second rule") sits above the gap of most followers, so every speed a follower
            actually chose scores as unsafe and the fit cannot use the metric (``twins`` module docstring, "Headway").
    """

    threshold: float = 0.0
    twin: str = "asymmetric"
    extraction: ExtractionParams = field(default_factory=ExtractionParams)
    world: WorldConfig = field(default_factory=_analysis_world)
    restrict_to_scene_agents: bool = True
    first_action_causes: bool = True
    first_action_effects: bool = True
    discard_crashed: bool = True
    signed_lane_change: bool = False
    at_fault_collisions: bool = False
    raw_time_headway: bool = False
    affected_right_of_way: bool = True
    followers_yield: bool = True
    outcome_horizon_s: float | None = 5.0
    headway_time_s: float = 1.0

    @classmethod
    def reference(cls, **changes) -> AnalysisConfig:
        """The reference's method as far as it can be reproduced: asymmetric twins, ``WorldConfig.reference()``,
        the sample-grid action starts, action 0 never a cause nor explained, crashed counterfactuals kept, the signed
        lane-change metric and unguarded time headway with the two-second rule, every collision counted and felt, the
        recorded followers kept, horizons until the next action."""
        return cls(twin="asymmetric", world=WorldConfig.reference(), extraction=ExtractionParams(refine_starts=False),
                   first_action_causes=False, first_action_effects=False, discard_crashed=False,
                   signed_lane_change=True,
                   at_fault_collisions=False, raw_time_headway=True, affected_right_of_way=False,
                   followers_yield=False, outcome_horizon_s=None, headway_time_s=2.0).replace(**changes)

    @property
    def metrics(self) -> RewardProfile:
        """The reward metrics' constants of the analysis (a RewardProfile without weights)."""
        return RewardProfile(signed_lane_change=self.signed_lane_change, at_fault_collisions=self.at_fault_collisions,
                             raw_time_headway=self.raw_time_headway, headway_time=self.headway_time_s)

    def horizon_frames(self, frame_rate: float) -> int | None:
        """``outcome_horizon_s`` in whole frames at ``frame_rate`` Hz (None without a cap)."""
        return None if self.outcome_horizon_s is None else int(round(self.outcome_horizon_s * frame_rate))

    def __post_init__(self) -> None:
        threshold = self.threshold
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not math.isfinite(threshold) \
                or threshold < 0:
            raise ConfigError(f"AnalysisConfig.threshold (λ_a) must be a finite number >= 0, got {threshold!r}")
        object.__setattr__(self, "threshold", float(threshold))
        if self.twin not in TWIN_FORMS:
            raise ConfigError(f"AnalysisConfig.twin must be one of {TWIN_FORMS}, got {self.twin!r}")
        if not isinstance(self.extraction, ExtractionParams):
            raise ConfigError(f"AnalysisConfig.extraction must be ExtractionParams, got {self.extraction!r}")
        if not isinstance(self.world, WorldConfig):
            raise ConfigError(f"AnalysisConfig.world must be a WorldConfig, got {self.world!r}")
        for name in ("restrict_to_scene_agents", "first_action_causes", "first_action_effects", "discard_crashed",
                     "signed_lane_change",
                     "at_fault_collisions", "raw_time_headway", "affected_right_of_way", "followers_yield"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"AnalysisConfig.{name} must be True or False, got {getattr(self, name)!r}")
        horizon = self.outcome_horizon_s
        if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, (int, float))
                                    or not math.isfinite(horizon) or horizon <= 0):
            raise ConfigError(f"AnalysisConfig.outcome_horizon_s must be a number of seconds > 0 or None, got "
                              f"{horizon!r}")
        gap = self.headway_time_s
        if isinstance(gap, bool) or not isinstance(gap, (int, float)) or not math.isfinite(gap) or gap <= 0:
            raise ConfigError(f"AnalysisConfig.headway_time_s must be a number of seconds > 0, got {gap!r}")
        object.__setattr__(self, "headway_time_s", float(gap))

    def replace(self, **changes) -> AnalysisConfig:
        """A copy with some options changed (ConfigError for unknown names)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ConfigError(f"unknown AnalysisConfig option(s) {unknown}; options are {sorted(known)}")
        return replace(self, **changes)

    def as_dict(self) -> dict:
        """Every option as plain values (nested for ``extraction`` and ``world``); ``from_dict`` reads it back."""
        out: dict = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = {g.name: getattr(value, g.name) for g in fields(value)} \
                if f.name in ("extraction", "world") else value
        return out

    @classmethod
    def from_dict(cls, options: Mapping, base: AnalysisConfig | None = None) -> AnalysisConfig:
        """``base`` (default: ``AnalysisConfig()``) with the options of ``options`` changed: a mapping shaped like
        ``as_dict()``'s, any subset of its keys, ``extraction`` and ``world`` mappings of some of their options.
        Numbers may be ints; an optional number (``outcome_horizon_s``) may be None or the string ``"none"`` (TOML
        has no null). ConfigError naming the key for an unknown key or a value of the wrong type or range.
        ``from_dict(c.as_dict()) == c``."""
        return _changed(cls() if base is None else base, options, "")

    @classmethod
    def from_toml(cls, path: str | Path, base: AnalysisConfig | None = None) -> AnalysisConfig:
        """``from_dict`` of the TOML file ``path``: top-level keys are AnalysisConfig options, the ``[world]`` table
        WorldConfig's, ``[extraction]`` ExtractionParams'. ConfigError naming the file (and the key) for a file
        that cannot be read, is not TOML or has a bad option."""
        try:
            options = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except OSError as error:
            raise ConfigError(f"{path}: cannot read it: {error.strerror or error}") from None
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
            raise ConfigError(f"{path}: not a TOML file: {error}") from None
        try:
            return cls.from_dict(options, base)
        except ConfigError as error:
            raise ConfigError(f"{path}: {error}") from None


def _changed(current, options: object, prefix: str):
    """The config dataclass ``current`` with the options of the mapping ``options`` changed (nested dataclass
    options from nested mappings); ``prefix`` names ``current``'s key in messages (``""`` or ``"world."``)."""
    if not isinstance(options, Mapping):
        raise ConfigError(f"{prefix[:-1]} must be a table of options, got {options!r}")
    hints = typing.get_type_hints(type(current))
    names = [f.name for f in fields(current)]
    unknown = [key for key in options if key not in names]
    if unknown:
        raise ConfigError(f"unknown key {prefix}{unknown[0]}; the keys{' of ' + prefix[:-1] if prefix else ''} are "
                          f"{', '.join(names)}")
    changes = {}
    for key, value in options.items():
        if is_dataclass(hints[key]):
            changes[key] = _changed(getattr(current, key), value, f"{prefix}{key}.")
        else:
            changes[key] = _checked(f"{prefix}{key}", hints[key], value)
    return replace(current, **changes)


#: What an option of each type of ``_checked`` must be, as its error message says.
_WANTED: dict[object, str] = {bool: "true or false", float: "a number", str: "a string"}


def _checked(name: str, hint: object, value: object) -> object:
    """``value`` of the option ``name`` of type ``hint`` (bool, float, str or float | None), ints as floats and
    ``"none"`` as None; ConfigError if it has another type."""
    optional = isinstance(hint, types.UnionType)
    if optional and (value is None or value == "none"):
        return None
    kind = float if optional else hint
    if kind is bool and isinstance(value, bool) or kind is str and isinstance(value, str):
        return value
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    wanted = _WANTED[kind] + (' or "none"' if optional else "")
    raise ConfigError(f"{name} must be {wanted}, got {value!r}")
