"""Every option of a World in one place: ``WorldConfig`` (the fidelity switches of docs/deviations.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from simcars.replay import ConfigError

from .contacts import CONTACT_MODELS
from .controller import MAX_TORQUE

__all__ = ["WorldConfig"]

#: The reference's lower torque clamp of a counterfactual's causing car (docs/deviations.md, "The causing car's brake").
REFERENCE_CAUSING_MIN_TORQUE = -163.0


@dataclass(frozen=True)
class WorldConfig:
    """Every option of a World in one place (defaults: the paper's method without the reference's defects).

    Attributes:
        unwrap_heading: difference the unwrapped recorded heading (True) or the raw one like the reference,
            whose yaw-rate spikes make left-driving highD cars spin (docs/deviations.md, "Heading unwrapping").
        min_torque, max_torque: torque clamp of a controlled body (N·m): ∓3260.
        causing_min_torque: lower clamp for a body started with ``do(..., causing=True)`` (N·m); the reference's
            −163 (the reference) or, by default, the same −3260 as everyone.
        causing_keeps_gap: a body started with ``do(..., causing=True)`` keeps a safe gap to the bodies ahead
            (``controller`` module docstring, "Gap keeping"): the counterfactual holds the causing car's earlier
            decision, not a blindness to the car in front of it. The reference's causing car keeps its action
            whatever is ahead (False).
        continue_logs: a recorded body drives on at its last recorded velocity after its log ends
            (``recorded.recorded_states``) instead of vanishing: it has left the camera's field of view, not the
            road. Off by default (an environment's vehicles leave with their logs); the causal analysis turns it
            on.
        follow_successors: the lane controller follows lane successors (curved lanelet roads; docs/deviations.md, "Lane
        successors"). contact_model: "penetration" (default) — contact direction along the axis of least penetration
            (``contacts.penetration_contact``) — or "corner", the reference's contact rule (docs/deviations.md,
            "Contacts"). With the corner rule (even with its defects fixed) rear-end and head-on crashes mostly get a
            *sideways* direction, because after one 40 ms step the penetration exceeds the lateral margin between the
            boxes; the cars then pass through each other (on the golden design matrix of car 1 it detects 162 of the
            reference's 216 colliding candidates, least penetration exactly those 216).
        exact_contact: for the corner rule: exact geometry (True), or the reference's defects as far as they can
            be reproduced (False).
        trig_table: the reference's 360000-bin sin/cos table instead of exact trigonometry (docs/deviations.md,
            "Trigonometry"); only for bit-near comparisons with the reference.
        reference_lane_projection: on lanelet maps, map the steering look-ahead point onto the goal lane with the
            reference's segment walk instead of the nearest centre-line point (highD: no difference).
    """

    unwrap_heading: bool = True
    min_torque: float = -MAX_TORQUE
    max_torque: float = MAX_TORQUE
    causing_min_torque: float = -MAX_TORQUE
    causing_keeps_gap: bool = True
    continue_logs: bool = False
    follow_successors: bool = True
    exact_contact: bool = True
    contact_model: str = "penetration"
    trig_table: bool = False
    reference_lane_projection: bool = False

    def __post_init__(self) -> None:
        if self.contact_model not in CONTACT_MODELS:
            raise ConfigError(f"WorldConfig.contact_model must be one of {CONTACT_MODELS}, got "
                              f"{self.contact_model!r}")
        for name in ("min_torque", "max_torque", "causing_min_torque"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"WorldConfig.{name} must be a finite number of N·m, got {value!r}")
        if not self.min_torque <= 0.0 <= self.max_torque or self.causing_min_torque > self.max_torque:
            raise ConfigError(f"WorldConfig torque clamps must satisfy min_torque <= 0 <= max_torque and "
                              f"causing_min_torque <= max_torque, got {self.min_torque}, {self.max_torque}, "
                              f"{self.causing_min_torque}")
        for name in ("unwrap_heading", "causing_keeps_gap", "continue_logs", "follow_successors", "exact_contact",
                     "trig_table", "reference_lane_projection"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"WorldConfig.{name} must be True or False, got {getattr(self, name)!r}")

    @classmethod
    def reference(cls) -> WorldConfig:
        """The reference implementation's behaviour where reproducible: raw heading differences, −163 N·m for the
        causing car, which keeps no gap, no lane successors, the corner contact rule with its defects, the sin/cos
        table, the reference's lanelet projection."""
        return cls(unwrap_heading=False, causing_min_torque=REFERENCE_CAUSING_MIN_TORQUE, causing_keeps_gap=False,
                   follow_successors=False, exact_contact=False, contact_model="corner", trig_table=True,
                   reference_lane_projection=True)

    def replace(self, **changes) -> WorldConfig:
        """A copy with some options changed (ConfigError for unknown names)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ConfigError(f"unknown WorldConfig option(s) {unknown}; options are {sorted(known)}")
        return replace(self, **changes)
