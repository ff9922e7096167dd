"""Arrivals at the upstream end of corridors: Poisson-like demand with a minimum time headway, admitted only
when the new vehicle fits behind the rearmost vehicle already there."""

from __future__ import annotations

import numpy as np


class Inflow:
    """Arrival times of one entry (a lane start, a ramp start, a junction arm).

    Time headways are ``min_headway`` + exponential, with mean 3600 / ``flow`` s for ``flow`` veh/h. A vehicle
    that cannot be admitted yet (the entry is occupied) waits and is retried every step, so the admitted flow
    saturates when the road is congested.
    """

    def __init__(self, rng: np.random.Generator, flow: float, min_headway: float = 0.6, start: float = 0.0):
        self.flow = float(flow)
        self.min_headway = float(min_headway)
        self.next_time = start + self._headway(rng) if self.flow > 0 else np.inf

    def _headway(self, rng: np.random.Generator) -> float:
        mean = 3600.0 / self.flow
        return self.min_headway + rng.exponential(max(mean - self.min_headway, 0.05))

    def due(self, time: float) -> bool:
        """Whether a vehicle is waiting to enter at ``time`` (s)."""
        return time >= self.next_time

    def admitted(self, rng: np.random.Generator, time: float) -> None:
        """The waiting vehicle entered at ``time`` (s): schedule the next one."""
        self.next_time = max(self.next_time, time) + self._headway(rng)


def entry_speed(rearmost: tuple[float, float, float] | None, length: float, desired: float,
                time_headway: float, min_gap: float) -> float | None:
    """Speed (m/s) at which a vehicle of ``length`` (m) enters with its centre at station 0, or None if it does
    not fit yet behind ``rearmost`` = (station m, speed m/s, length m) of the vehicle nearest the entry.

    Far behind the rearmost vehicle it enters at its desired speed; closer, at most at the rearmost vehicle's
    speed; it must keep at least s0 + 0.6 v T of bumper gap.
    """
    if rearmost is None:
        return desired
    station, speed, other_length = rearmost
    gap = station - 0.5 * (other_length + length)
    comfortable = min_gap + speed * time_headway
    entry = desired if gap > 2.0 * comfortable + 40.0 else min(desired, speed + max(0.0, gap - comfortable) / 10.0)
    if gap < min_gap + 0.6 * entry * time_headway + 1.0:
        return None
    return entry
