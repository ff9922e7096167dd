"""Replayed bodies: recorded boxes that replay their log in every world of a World, outside its state.

A World built with ``replayed=`` ids keeps those bodies once, not per world: at each frame their recorded boxes
(position, velocity, heading) push the World's CONTROLLED bodies (contacts) and are their headway targets, exactly
as recorded bodies of the state would, but they have no state, forces, outcomes or interventions of their own.
This is what the causal analysis needs — a few simulated bodies among many recorded ones, in hundreds of worlds —
at a cost per world that does not grow with the number of recorded bodies (``World`` module docstring).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from simcars.replay import Recording, Track

from .recorded import RecordedStates, recorded_states
from .trig import Trig
from .vehicles import body_params


@dataclass(frozen=True, eq=False)
class ReplayedFrame:
    """The replayed bodies present at one frame, each field (K,): position (m), velocity (m/s), heading cos/sin,
    ``moving`` (the velocity exists: a body at its first recorded frame has no collision links), half length /
    width / diagonal (m) and mass (kg)."""

    px: np.ndarray
    py: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    cos_h: np.ndarray
    sin_h: np.ndarray
    moving: np.ndarray
    half_length: np.ndarray
    half_width: np.ndarray
    half_diagonal: np.ndarray
    mass: np.ndarray

    def __len__(self) -> int:
        return len(self.px)


@dataclass(frozen=True, eq=False)
class ReplayedBodies:
    """The recorded states of the replayed bodies over a World's window and their constants (read-only; ``at``
    keeps the frame it last gave, which a World step asks for several times)."""

    body_ids: np.ndarray
    recorded: RecordedStates
    cos_h: np.ndarray
    sin_h: np.ndarray
    half_length: np.ndarray
    half_width: np.ndarray
    half_diagonal: np.ndarray
    mass: np.ndarray
    _last: dict[int, ReplayedFrame] = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def of(cls, recording: Recording, tracks: Sequence[Track], first_frame: int, last_frame: int,
           unwrap_heading: bool, trig: Trig, continue_logs: bool = False) -> ReplayedBodies:
        """The replayed ``tracks`` over frames first_frame..last_frame (heading and log continuation as the World's
        recorded bodies, ``recorded.recorded_states``)."""
        recorded = recorded_states(recording, tracks, first_frame, last_frame, unwrap_heading, continue_logs)
        params = body_params(tracks, recording.meta.dataset)
        cos_h, sin_h = trig.cos_sin(recorded.field("heading"))
        half_length, half_width = 0.5 * params.length, 0.5 * params.width
        ids = np.array([t.id for t in tracks], dtype=np.int64)
        for array in (ids, cos_h, sin_h):
            array.setflags(write=False)
        return cls(ids, recorded, cos_h, sin_h, half_length, half_width, np.hypot(half_length, half_width),
                   params.mass)

    def at(self, frame: int) -> ReplayedFrame:
        """The bodies present at ``frame`` (none outside the window; read-only arrays)."""
        if frame in self._last:
            return self._last[frame]
        row = self.recorded.row(frame)
        if row is None:
            keep = np.zeros(0, dtype=np.int64)
            row = 0
        else:
            keep = np.flatnonzero(self.recorded.present[row])
        values = self.recorded.values[:, row, keep]
        fields = dict(px=values[0], py=values[1], vx=values[3], vy=values[4], cos_h=self.cos_h[row, keep],
                      sin_h=self.sin_h[row, keep], moving=self.recorded.velocity_valid[row, keep],
                      half_length=self.half_length[keep], half_width=self.half_width[keep],
                      half_diagonal=self.half_diagonal[keep], mass=self.mass[keep])
        for array in fields.values():
            array.setflags(write=False)                   # shared by every caller of this frame
        self._last.clear()
        self._last[frame] = ReplayedFrame(**fields)
        return self._last[frame]
