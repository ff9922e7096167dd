"""The observed outcome of a recorded action (docs/method.md, "Observed outcome"; ``profiles`` module docstring): the
recorded quantities of a World in which every body stays RECORDED (``RecordedTimeline``) and the outcome read off them
over an action's horizon (``ObservedOutcome``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simcars.envs.world import WorldConfig, recorded_outputs
from simcars.replay import Recording, SceneError

__all__ = ["ObservedOutcome", "RecordedTimeline"]


@dataclass(frozen=True)
class ObservedOutcome:
    """The outcome of a recorded action: lane transitions, final longitudinal speed (m/s), distance headway
    (m), max |F_env| (N), action done (always True for an observed action)."""

    lane_transitions: int
    final_speed: float
    dist_headway: float
    max_env_force: float
    action_done: bool = True

    def as_dict(self) -> dict[str, float | int | bool]:
        return {"lane_transitions": int(self.lane_transitions), "final_speed": float(self.final_speed),
                "dist_headway": float(self.dist_headway), "max_env_force": float(self.max_env_force),
                "action_done": bool(self.action_done)}


class RecordedTimeline:
    """Per frame and body the recorded quantities of a World in which every body stays RECORDED
    (``envs.world.recorded_outputs``): longitudinal speed u (m/s), distance headway (m), |F_env| (N) and the lane
    transition LT at that frame, over frames ``first_frame .. last_frame`` (arrays (T, N), NaN where a body is
    absent).

    ``observed(body, t_a, H)`` is the observed outcome (module docstring). ``body_ids``: the World's bodies
    (default every track recorded in the window); ``observed_ids``: the bodies whose quantities are kept (default
    all of them) — their contacts and headways still involve every body.
    """

    def __init__(self, recording: Recording, first_frame: int, last_frame: int,
                 body_ids: Sequence[int] | None = None, config: WorldConfig | None = None,
                 observed_ids: Sequence[int] | None = None):
        first_rec, last_rec = recording.frame_range
        first_frame, last_frame = max(int(first_frame), first_rec), min(int(last_frame), last_rec)
        if last_frame < first_frame:
            raise SceneError(f"empty timeline: frames {first_frame}..{last_frame}")
        outputs = recorded_outputs(recording, first_frame, last_frame, body_ids, observed_ids, config)
        self.first_frame: int = first_frame
        self.last_frame: int = last_frame
        self.body_ids: tuple[int, ...] = outputs.body_ids
        self.speed: np.ndarray = outputs.speed
        self.headway: np.ndarray = outputs.headway
        self.force: np.ndarray = np.hypot(outputs.env_fx, outputs.env_fy)
        self.transition: np.ndarray = outputs.transition
        self._column = {b: n for n, b in enumerate(self.body_ids)}

    def column(self, body_id: int) -> int:
        try:
            return self._column[int(body_id)]
        except KeyError:
            raise SceneError(f"body {body_id} is not in the recorded timeline; bodies are {list(self.body_ids)}") \
                from None

    def observed(self, body_id: int, start_frame: int, horizon: int) -> ObservedOutcome:
        """Observed outcome of the action of ``body_id`` from ``start_frame`` over ``horizon`` frames."""
        end = start_frame + horizon
        if start_frame < self.first_frame or end > self.last_frame or horizon < 1:
            raise SceneError(f"observation frames {start_frame}..{end} of body {body_id} are outside the timeline "
                             f"{self.first_frame}..{self.last_frame} (or the horizon {horizon} is < 1)")
        column = self.column(body_id)
        lo, hi = start_frame - self.first_frame, end - self.first_frame
        force = self.force[lo:hi + 1, column]
        return ObservedOutcome(
            lane_transitions=int(self.transition[lo + 1:hi + 1, column].sum()),
            final_speed=float(self.speed[hi, column]),
            dist_headway=float(self.headway[hi, column]),
            max_env_force=float(np.nanmax(force)) if np.isfinite(force).any() else math.nan,
            action_done=True)
