"""The synthetic drivers: IDM car following (Treiber), MOBIL lane changes (Kesting/Treiber) and populations of
heterogeneous drivers. This is deliberately not SimCARS' own planner.

All functions are vectorised: arguments are (N,) arrays or scalars in SI units (m, s, m/s, m/s²).

IDM, with the IIDM free-road term above the desired speed so that a lowered desired speed brakes gently::

    free(v)      = a (1 − (v/v0)^δ)                 for v ≤ v0
                 = −b (1 − (v0/v)^(a δ / b))         for v > v0          (never harder than −b)
    s*(v, Δv)    = s0 + max(0, v T + v Δv / (2 √(a b)))                  Δv = v − v_leader
    interaction  = a (s* / s)²
    accel        = free(v) − interaction

MOBIL (a change to the side σ is made when safe and worth it)::

    safety:    ã_new_follower ≥ −b_safe
    incentive: ã_self − a_self + p (ã_new_follower − a_new_follower + ã_old_follower − a_old_follower)
               > Δa_th + bias_σ
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

#: IDM acceleration exponent δ.
ACCELERATION_EXPONENT = 4.0

#: Smallest gap (m) the IDM divides by; closer gaps are treated as this one.
MIN_GAP_SEEN = 0.1


def free_road_acceleration(speed, desired_speed, max_accel, comfort_decel) -> np.ndarray:
    """IDM free-road term (m/s²) with the IIDM form above the desired speed (see the module docstring)."""
    speed = np.asarray(speed, dtype=np.float64)
    desired_speed = np.asarray(desired_speed, dtype=np.float64)
    below = max_accel * (1.0 - (speed / desired_speed) ** ACCELERATION_EXPONENT)
    ratio_inverse = desired_speed / np.maximum(speed, 1e-9)
    above = -comfort_decel * (1.0 - ratio_inverse ** (max_accel * ACCELERATION_EXPONENT / comfort_decel))
    return np.where(speed <= desired_speed, below, above)


def interaction_term(speed, leader_speed, gap, time_headway, min_gap, max_accel, comfort_decel) -> np.ndarray:
    """IDM interaction term a (s*/s)² (m/s², ≥ 0) for a bumper gap ``gap`` (m) to a leader at ``leader_speed``."""
    speed = np.asarray(speed, dtype=np.float64)
    dynamic = speed * time_headway + speed * (speed - leader_speed) / (2.0 * np.sqrt(max_accel * comfort_decel))
    desired_gap = min_gap + np.maximum(dynamic, 0.0)
    return max_accel * (desired_gap / np.maximum(gap, MIN_GAP_SEEN)) ** 2


@dataclass(frozen=True)
class DriverProfile:
    """The distributions a scenario draws its drivers from. Ranges are (low, high) of uniform draws.

    Attributes:
        close_follower_share: share of car drivers with a short desired time headway (``close_time_headway``).
        close_speed_factor: close followers are the hurried ones: their desired speed is multiplied by this.
        close_time_headway, normal_time_headway: desired time headway T (s).
        min_gap: IDM standstill gap s0 (m).
        car_max_accel, heavy_max_accel: IDM a (m/s²) of cars/vans and of trucks/buses.
        comfort_decel: IDM b (m/s²).
        politeness: MOBIL p (–).
        change_threshold: MOBIL Δa_th (m/s²).
        keep_right_bias: MOBIL bias (m/s²) added to the threshold of changes to the left and subtracted from
            changes to the right (European keep-right rule).
        safe_decel: MOBIL b_safe (m/s²), the hardest braking a change may impose on the new follower.
        reaction_time: perception delay τ (s): a driver sees its leader's state τ ago.
        lane_change_duration: time (s) of the lateral move between lane centres.
        lane_change_cooldown: time (s) after a change before the next one is considered.
        speed_change_rate: desired-speed changes per driver per second (Poisson).
        speed_change_fraction: relative size of a desired-speed change (drop or rise).
        speed_drop_probability: probability that a change away from the driver's base desired speed is a drop.
    """

    close_follower_share: float = 0.3
    close_speed_factor: float = 1.1
    close_time_headway: tuple[float, float] = (0.4, 0.7)
    normal_time_headway: tuple[float, float] = (1.0, 1.9)
    min_gap: tuple[float, float] = (1.5, 2.5)
    car_max_accel: tuple[float, float] = (1.0, 1.8)
    heavy_max_accel: tuple[float, float] = (0.5, 0.9)
    comfort_decel: tuple[float, float] = (1.5, 2.5)
    politeness: tuple[float, float] = (0.0, 0.6)
    change_threshold: tuple[float, float] = (0.2, 0.6)
    keep_right_bias: float = 0.15
    safe_decel: tuple[float, float] = (2.0, 3.0)
    reaction_time: tuple[float, float] = (0.3, 0.9)
    lane_change_duration: tuple[float, float] = (3.0, 5.0)
    lane_change_cooldown: tuple[float, float] = (6.0, 15.0)
    speed_change_rate: float = 1.0 / 60.0
    speed_change_fraction: tuple[float, float] = (0.15, 0.35)
    speed_drop_probability: float = 0.6


@dataclass(frozen=True)
class Drivers:
    """Parameters of N drivers, each an (N,) array; units as in DriverProfile (delays in whole steps)."""

    desired_speed: np.ndarray
    time_headway: np.ndarray
    min_gap: np.ndarray
    max_accel: np.ndarray
    comfort_decel: np.ndarray
    politeness: np.ndarray
    change_threshold: np.ndarray
    safe_decel: np.ndarray
    delay_steps: np.ndarray
    lane_change_steps: np.ndarray
    cooldown_steps: np.ndarray

    def __len__(self) -> int:
        return len(self.desired_speed)

    @staticmethod
    def field_names() -> tuple[str, ...]:
        return tuple(f.name for f in fields(Drivers))


def sample_drivers(rng: np.random.Generator, profile: DriverProfile, desired_speed: np.ndarray,
                   heavy: np.ndarray, step: float) -> Drivers:
    """Draw drivers for vehicles with the given desired speeds (N,) m/s; ``heavy`` (N,) marks trucks/buses.

    ``step`` is the simulation step (s) that delays, lane-change durations and cooldowns are counted in.
    """
    count = len(desired_speed)
    heavy = np.asarray(heavy, dtype=bool)

    def uniform(bounds: tuple[float, float]) -> np.ndarray:
        return rng.uniform(bounds[0], bounds[1], count)

    close = (rng.random(count) < profile.close_follower_share) & ~heavy
    headway = np.where(close, uniform(profile.close_time_headway), uniform(profile.normal_time_headway))
    accel = np.where(heavy, uniform(profile.heavy_max_accel), uniform(profile.car_max_accel))
    return Drivers(
        desired_speed=np.asarray(desired_speed, dtype=np.float64) * np.where(close, profile.close_speed_factor, 1.0),
        time_headway=headway,
        min_gap=uniform(profile.min_gap),
        max_accel=accel,
        comfort_decel=uniform(profile.comfort_decel),
        politeness=uniform(profile.politeness),
        change_threshold=uniform(profile.change_threshold),
        safe_decel=uniform(profile.safe_decel),
        delay_steps=np.rint(uniform(profile.reaction_time) / step).astype(np.int64),
        lane_change_steps=np.rint(uniform(profile.lane_change_duration) / step).astype(np.int64),
        cooldown_steps=np.rint(uniform(profile.lane_change_cooldown) / step).astype(np.int64),
    )


def next_desired_speed(rng: np.random.Generator, profile: DriverProfile, current: np.ndarray, base: np.ndarray,
                       ceiling: np.ndarray) -> np.ndarray:
    """New desired speeds (N,) m/s after an exogenous change event.

    A driver at its base desired speed moves away from it by ``speed_change_fraction`` (down with probability
    ``speed_drop_probability``); a driver away from it returns to the base. ``ceiling`` (N,) caps rises (trucks'
    governors).
    """
    count = len(current)
    at_base = np.isclose(current, base)
    fraction = rng.uniform(*profile.speed_change_fraction, count)
    drop = rng.random(count) < profile.speed_drop_probability
    away = np.where(drop, base * (1.0 - fraction), np.minimum(base * (1.0 + fraction), ceiling))
    return np.where(at_base, away, base)


def mobil_incentive(self_new, self_old, new_follower_new, new_follower_old, old_follower_new, old_follower_old,
                    politeness) -> np.ndarray:
    """MOBIL incentive (m/s²): own acceleration gain plus ``politeness`` times the followers' gains."""
    return (self_new - self_old
            + politeness * (new_follower_new - new_follower_old + old_follower_new - old_follower_old))


def smooth_step(progress: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quintic lateral profile of a lane change: (w, dw/dprogress) for progress in [0, 1] (w from 0 to 1)."""
    x = np.clip(progress, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x), 30.0 * x * x * (1.0 - x) ** 2
