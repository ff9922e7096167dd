"""Every parameter of SimCARS v1 (docs/simcars-v1.md), in one place."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from simcars.replay import ConfigError

__all__ = ["V1Config", "THRESHOLDS_2023", "DEFAULT_THRESHOLD"]

#: λ grid of the 2023 paper (its 2025 re-run used 0.1 … 1.0, a subset).
THRESHOLDS_2023 = (0.0, 0.01, 0.05, *(round(0.1 * k, 1) for k in range(1, 11)))
#: λ of a run that names none: the 2025 re-run's best reward-based F1 (agency does not depend on λ).
DEFAULT_THRESHOLD = 0.5


@dataclass(frozen=True)
class V1Config:
    """SimCARS v1 options; defaults are the published parameters and our choices (docs/simcars-v1.md).

    Attributes:
        phase_accel: |a| (m/s²) from which a frame counts as accelerating / braking.
        min_phase_s: minimum phase duration (s) for a speed-goal event.
        min_speed_change: minimum speed change (m/s) of a phase for a speed-goal event.
        max_accel, max_brake: acceleration limits of the controller (m/s²; the brake limit as a positive number).
        lookahead_steps: N, the steering look-ahead in simulation steps (τ = N·dt).
        horizon_s: h, how long after the effect agent's track end the post-effect window reaches (s).
        ttc_scale_s, speed_scale: the TTC scale (s) and the speed scale (m/s) of the reward.
        uniform_ttc: the reward reads the simulator's TTC for replayed vehicles too (off: highD's, as [C]).
        collision_response: colliders exchange momentum and a replayed vehicle hit by a simulated one switches to
            simulation ([C]); off: collisions only count collision time and replayed vehicles keep
            replaying (faster; the first contact decides reward and agency anyway).
    """

    phase_accel: float = 0.2
    min_phase_s: float = 1.0
    min_speed_change: float = 1.0
    max_accel: float = 3.5
    max_brake: float = 6.56
    lookahead_steps: int = 10
    horizon_s: float = 0.0
    ttc_scale_s: float = 1.0
    speed_scale: float = 10.0
    uniform_ttc: bool = False
    collision_response: bool = True

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if item.type == "bool":
                if not isinstance(value, bool):
                    raise ConfigError(f"V1Config.{item.name} must be True or False, got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"V1Config.{item.name} must be a finite number, got {value!r}")
        positive = ("phase_accel", "max_accel", "max_brake", "ttc_scale_s", "speed_scale", "lookahead_steps")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"V1Config.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("min_phase_s", "min_speed_change", "horizon_s"):
            if getattr(self, name) < 0:
                raise ConfigError(f"V1Config.{name} must be >= 0, got {getattr(self, name)!r}")
        if not isinstance(self.lookahead_steps, int):
            raise ConfigError(f"V1Config.lookahead_steps must be a whole number of steps, got "
                              f"{self.lookahead_steps!r}")

    def as_dict(self) -> dict:
        return {item.name: getattr(self, item.name) for item in fields(self)}
