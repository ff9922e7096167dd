"""MOBIL lane changes of the traffic simulation (``traffic`` module docstring, step 4): which vehicles consider a
change this step, the incentive and safety of a change to each side, the vehicles a blocked merger yields to, and
the start of the chosen changes (a quintic lateral move over the driver's lane-change duration).

``LaneChanges`` is a base class of ``traffic.Simulation``.
"""

from __future__ import annotations

import numpy as np

from .drivers import DriverProfile, free_road_acceleration, interaction_term, mobil_incentive
from .network import LEFT, RIGHT, Network
from .traffic_data import Controls, View

__all__ = ["CHANGE_SEPARATION", "MIN_CHANGE_GAP", "MOBIL_PERIOD", "LaneChanges"]

#: Ordinary drivers consider a lane change every this many steps (staggered by vehicle); urgent ones every step.
MOBIL_PERIOD = 5

#: Smallest bumper gap (m) a lane change may leave to the new leader and to the new follower.
MIN_CHANGE_GAP = 2.0

#: Two lane changes starting in the same step towards the same corridor must be this far apart (m).
CHANGE_SEPARATION = 60.0


class _Choice:
    """The best lane change so far of the candidates (K,): side (−1 none), score, target corridor and new follower
    (view index), and the first vehicle blocking a wanted but unsafe change (view index, −1 none)."""

    def __init__(self, count: int):
        self.side = np.full(count, -1)
        self.score = np.full(count, -np.inf)
        self.target = np.full(count, -1)
        self.follower = np.full(count, -1)
        self.blocker = np.full(count, -1)


class LaneChanges:
    """The lane-change methods of ``Simulation`` (see the module docstring).

    The attributes below are set by ``Simulation``: the current step, the road and driver profile, and per-slot
    (capacity,) arrays of the vehicles and their drivers.
    """

    step_index: int
    network: Network
    profile: DriverProfile
    _cut_ins: list[tuple[int, int, int, int]]  # (cutter serial, new follower serial, start step, end step)
    serial: np.ndarray
    max_rank: np.ndarray  # highest lane rank allowed (0 = rightmost)
    change_target: np.ndarray  # corridor of the lane change under way (−1 none)
    change_start: np.ndarray  # step
    change_steps: np.ndarray  # steps
    cooldown_until: np.ndarray  # step
    lane_change_steps: np.ndarray  # steps
    time_headway: np.ndarray  # s
    min_gap: np.ndarray  # m
    max_accel: np.ndarray  # m/s²
    comfort_decel: np.ndarray  # m/s²
    safe_decel: np.ndarray  # m/s²
    politeness: np.ndarray  # –
    change_threshold: np.ndarray  # m/s²

    def _lane_changes_start(self, view: View, controls: Controls, accel: np.ndarray, desired: np.ndarray,
                            yield_to: np.ndarray) -> None:
        """Start the lane changes of this step (module docstring); note in ``yield_to`` (in place) whom a merger
        blocked from a wanted change yields to."""
        t = self.step_index
        slots = view.slots
        eligible = ((view.target < 0) & (t >= self.cooldown_until[slots])
                    & (((self.serial[slots] + t) % MOBIL_PERIOD == 0) | controls.urgent))
        candidates = np.flatnonzero(eligible & controls.allow.any(axis=1))
        if not len(candidates):
            return
        k = candidates
        free_all = free_road_acceleration(view.speed, desired, self.max_accel[slots], self.comfort_decel[slots])
        of_old, of_new = self._old_follower_accelerations(view, k, free_all)
        choice = _Choice(len(candidates))
        for side in (LEFT, RIGHT):
            self._consider_side(view, controls, accel, free_all, k, side, of_old, of_new, choice)
        blocked = controls.merge_wanted[k] & (choice.side < 0) & (choice.blocker >= 0) & (yield_to[k] < 0)
        yield_to[k[blocked]] = self.serial[slots[choice.blocker[blocked]]]
        chosen = np.flatnonzero(choice.side >= 0)
        if len(chosen):
            self._start_changes(view, controls, k, chosen, choice)

    def _accel_behind(self, view: View, free_all: np.ndarray, follower: np.ndarray, lead_speed: np.ndarray,
                      gap: np.ndarray) -> np.ndarray:
        """IDM acceleration of view vehicles ``follower`` (−1: none → 0) behind a leader."""
        has = follower >= 0
        f = np.maximum(follower, 0)
        s = view.slots[f]
        term = interaction_term(view.speed[f], lead_speed, gap, self.time_headway[s], self.min_gap[s],
                                self.max_accel[s], self.comfort_decel[s])
        return np.where(has, free_all[f] - term, 0.0)

    def _old_follower_accelerations(self, view: View, k: np.ndarray,
                                    free_all: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Accelerations of the candidates' current followers with the candidate staying and having left."""
        station, speed, length = view.station[k], view.speed[k], view.length[k]
        old_follower = view.follower[k]
        own_leader = view.leader[k]
        old_lead_speed = np.where(own_leader >= 0, view.speed[np.maximum(own_leader, 0)], 0.0)
        of_gap_now = np.where(old_follower >= 0,
                              station - view.station[np.maximum(old_follower, 0)]
                              - 0.5 * (length + view.length[np.maximum(old_follower, 0)]), np.inf)
        of_gap_after = np.where(own_leader >= 0, of_gap_now + length + view.leader_gap[k], np.inf)
        of_old = self._accel_behind(view, free_all, old_follower, speed, of_gap_now)
        of_new = np.where(own_leader >= 0, self._accel_behind(view, free_all, old_follower, old_lead_speed,
                                                              of_gap_after),
                          np.where(old_follower >= 0, free_all[np.maximum(old_follower, 0)], 0.0))
        return of_old, of_new

    def _consider_side(self, view: View, controls: Controls, accel: np.ndarray, free_all: np.ndarray, k: np.ndarray,
                       side: int, of_old: np.ndarray, of_new: np.ndarray, choice: _Choice) -> None:
        """MOBIL for a change of the candidates ``k`` to ``side``: update ``choice`` where it is allowed, wanted,
        safe and better than the best so far, and note the blocker of a wanted unsafe change."""
        net = self.network
        fs = view.slots[k]
        corridor, station, speed, length = view.corridor[k], view.station[k], view.speed[k], view.length[k]
        own = (self.time_headway[fs], self.min_gap[fs], self.max_accel[fs], self.comfort_decel[fs])
        target = net.change_target(corridor, station, side)
        allowed = (target >= 0) & controls.allow[k, side]
        allowed &= net.lane_rank[np.maximum(target, 0)] <= self.max_rank[fs]
        if not allowed.any():
            return
        tgt = np.maximum(target, 0)
        level = net.neighbour_station(corridor, station, tgt)
        new_leader, leader_station, new_follower, follower_station = view.neighbours(tgt, level)
        nl, nf = np.maximum(new_leader, 0), np.maximum(new_follower, 0)
        gap_ahead = np.where(new_leader >= 0, leader_station - level - 0.5 * (length + view.length[nl]), np.inf)
        gap_behind = np.where(new_follower >= 0,
                              level - follower_station - 0.5 * (length + view.length[nf]), np.inf)
        lead_speed = np.where(new_leader >= 0, view.speed[nl], 0.0)
        self_new = free_all[k] - np.where(new_leader >= 0, interaction_term(speed, lead_speed, gap_ahead, *own),
                                          0.0)
        nf_new = self._accel_behind(view, free_all, new_follower, speed, gap_behind)
        nf_gap_old = np.where(new_leader >= 0, gap_behind + length + gap_ahead, np.inf)
        nf_old = np.where(new_leader >= 0, self._accel_behind(view, free_all, new_follower, lead_speed, nf_gap_old),
                          np.where(new_follower >= 0, free_all[nf], 0.0))
        safe_decel = np.maximum(self.safe_decel[fs], controls.safe_decel[k])
        safe = ((gap_ahead > MIN_CHANGE_GAP) & (gap_behind > MIN_CHANGE_GAP)
                & (nf_new >= -safe_decel) & (self_new >= -safe_decel))
        incentive = mobil_incentive(self_new, accel[k], nf_new, nf_old, of_new, of_old, self.politeness[fs])
        bias = self.profile.keep_right_bias if side == LEFT else -self.profile.keep_right_bias
        score = incentive - (self.change_threshold[fs] + bias + controls.change_bias[k, side])
        wanted = allowed & (score > 0)
        unsafe_blocker = np.where(gap_behind <= MIN_CHANGE_GAP, new_follower,
                                  np.where(nf_new < -safe_decel, new_follower, new_leader))
        choice.blocker = np.where(wanted & ~safe & (choice.blocker < 0), unsafe_blocker, choice.blocker)
        better = wanted & safe & (score > choice.score)
        choice.side = np.where(better, side, choice.side)
        choice.score = np.where(better, score, choice.score)
        choice.target = np.where(better, target, choice.target)
        choice.follower = np.where(better, new_follower, choice.follower)

    def _start_changes(self, view: View, controls: Controls, k: np.ndarray, chosen: np.ndarray,
                       choice: _Choice) -> None:
        """Start the ``chosen`` changes, towards each corridor in station order, at least CHANGE_SEPARATION apart;
        a change with a new follower is a cut-in."""
        t = self.step_index
        slots = view.slots
        fs = slots[k]
        station = view.station[k]
        order = chosen[np.lexsort((station[chosen], choice.target[chosen]))]
        last_target, last_station = -1, -np.inf
        for i in order:
            level = station[i]
            if choice.target[i] == last_target and level - last_station < CHANGE_SEPARATION:
                continue
            last_target, last_station = choice.target[i], level
            slot = fs[i]
            self.change_target[slot] = choice.target[i]
            self.change_start[slot] = t
            steps = int(max(10, min(self.lane_change_steps[slot], controls.change_steps[k[i]])))
            self.change_steps[slot] = steps
            if choice.follower[i] >= 0:
                self._cut_ins.append((int(self.serial[slot]), int(self.serial[slots[choice.follower[i]]]), t,
                                      t + steps))
