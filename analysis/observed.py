"""The observed outcome of a recorded action (docs/method.md, "Observed outcome"; ``profiles`` module docstring): the
recorded quantities of a World in which every body stays RECORDED (``RecordedTimeline``) and the outcome read off them
over an action's horizon (``ObservedOutcome``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simcars.envs.world import (
    BodyGeometry,
    BodyMode,
    LaneIndex,
    Trig,
    World,
    WorldConfig,
    body_params,
    entry_forces,
    entry_headways,
    recorded_states,
    tracks_in_window,
)
from simcars.replay import ConfigError, Recording, SceneError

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
    """Per frame and body the recorded quantities of a World in which every body stays RECORDED: longitudinal speed
    u (m/s), distance headway (m), |F_env| (N) and the lane transition LT at that frame, over frames
    ``first_frame .. last_frame`` (arrays (T, N), NaN where a body is absent).

    ``observed(body, t_a, H)`` is the observed outcome (module docstring). ``body_ids``: the World's bodies
    (default every track recorded in the window); ``observed_ids``: the bodies whose quantities are kept (default
    all of them) — their contacts and headways still involve every body.

    ``method="vectorised"`` (default) evaluates the World's structural equations for a recorded body — drag and
    contacts among the recorded boxes (``environment.environment`` with the World's contact model), headway, lane
    containment and transitions (``LaneIndex``), u = v·d with the World's trigonometry — for every frame at once
    (in chunks of frames); ``method="rollout"`` steps a one-world World through the window instead. Both give the
    same numbers (``tests/analysis/test_profiles.py``); the vectorised form avoids ~1000 small steps per scene.
    """

    #: Pair elements (bodies² × frames) per chunk of the vectorised evaluation.
    CHUNK_ELEMENTS = 2_000_000

    def __init__(self, recording: Recording, first_frame: int, last_frame: int,
                 body_ids: Sequence[int] | None = None, config: WorldConfig | None = None,
                 method: str = "vectorised", observed_ids: Sequence[int] | None = None):
        if method not in ("vectorised", "rollout"):
            raise ConfigError(f"RecordedTimeline method must be 'vectorised' or 'rollout', got {method!r}")
        config = WorldConfig() if config is None else config
        first_rec, last_rec = recording.frame_range
        first_frame, last_frame = max(int(first_frame), first_rec), min(int(last_frame), last_rec)
        if last_frame < first_frame:
            raise SceneError(f"empty timeline: frames {first_frame}..{last_frame}")
        self.first_frame = first_frame
        self.last_frame = last_frame
        if method == "rollout":
            self._rollout(recording, body_ids, config)
            if observed_ids is not None:
                keep = [self.body_ids.index(int(i)) for i in observed_ids]
                self.body_ids = tuple(self.body_ids[k] for k in keep)
                self.speed, self.headway, self.force, self.transition = (
                    a[:, keep] for a in (self.speed, self.headway, self.force, self.transition))
        else:
            self._vectorised(recording, body_ids, observed_ids, config)
        self._column = {b: n for n, b in enumerate(self.body_ids)}

    def _rollout(self, recording, body_ids, config) -> None:
        world = World.from_recording(recording, self.first_frame, body_ids, last_frame=self.last_frame,
                                     config=config)
        self.body_ids = tuple(int(i) for i in world.body_ids)
        count = self.last_frame - self.first_frame + 1
        shape = (count, world.num_bodies)
        self.speed, self.headway, self.force = (np.full(shape, np.nan) for _ in range(3))
        self.transition = np.zeros(shape, dtype=np.int64)
        for row in range(count):
            if row:
                world.step()
            state = world.state
            present = world.modes[0] != BodyMode.ABSENT
            self.speed[row] = np.where(present, world.longitudinal_speeds[0], np.nan)
            self.headway[row] = np.where(present, state.headway[0], np.nan)
            self.force[row] = np.where(present, np.hypot(state.env_fx[0], state.env_fy[0]), np.nan)
            self.transition[row] = np.where(present, state.last_transition[0], 0)

    def _vectorised(self, recording, body_ids, observed_ids, config) -> None:
        first, last = self.first_frame, self.last_frame
        if body_ids is None:
            tracks = tracks_in_window(recording, first, last, config.continue_logs)
        else:
            tracks = [recording.track(int(i)) for i in body_ids]
        if not tracks:
            raise SceneError(f"no track of recording {recording.meta.recording_id} is recorded in frames "
                             f"{first}..{last}")
        ids = [t.id for t in tracks]
        column = {b: n for n, b in enumerate(ids)}
        chosen = ids if observed_ids is None else [int(i) for i in observed_ids]
        missing = [i for i in chosen if i not in column]
        if missing:
            raise SceneError(f"timeline bodies {missing} are not recorded in frames {first}..{last}")
        self.body_ids = tuple(chosen)
        rows = np.array([column[i] for i in chosen], dtype=np.int64)
        states = recorded_states(recording, tracks, first - 1, last, config.unwrap_heading,   # row 0: first − 1
                                 config.continue_logs)
        g = BodyGeometry.of(body_params(tracks, recording.meta.dataset))
        trig = Trig(table=config.trig_table, mirrored=recording.meta.dataset == "highd")
        lanes = LaneIndex(recording.road_map, config.follow_successors, config.reference_lane_projection)
        dt = 1.0 / recording.meta.frame_rate
        px, py, heading, vx, vy = (states.field(name) for name in ("px", "py", "heading", "vx", "vy"))
        present, known = states.present, states.velocity_valid
        cos_h, sin_h = trig.cos_sin(heading)
        count = present.shape[0] - 1
        mine = present[:, rows]
        self.speed = np.where(mine, vx[:, rows] * cos_h[:, rows] + vy[:, rows] * sin_h[:, rows], np.nan)[1:]
        self.headway = np.full((count, len(rows)), np.nan)
        self.force = np.full((count, len(rows)), np.nan)
        chunk = max(1, self.CHUNK_ELEMENTS // max(1, len(tracks) * len(rows)))
        with np.errstate(all="ignore"):
            for lo in range(1, count + 1, chunk):
                frames = slice(lo, min(lo + chunk, count + 1))
                count_here = frames.stop - frames.start
                worlds, bodies = np.repeat(np.arange(count_here), len(rows)), np.tile(rows, count_here)
                fx, fy, *_ = entry_forces(px[frames], py[frames], vx[frames], vy[frames], cos_h[frames],
                                         sin_h[frames], present[frames], known[frames], worlds, bodies, g, dt,
                                         config.exact_contact, config.contact_model)
                headway = entry_headways(px[frames], py[frames], cos_h[frames], sin_h[frames], present[frames],
                                         worlds, bodies, g)
                fx, fy, headway = (a.reshape(count_here, len(rows)) for a in (fx, fy, headway))
                out = slice(frames.start - 1, frames.stop - 1)
                self.force[out] = np.where(mine[frames], np.hypot(fx, fy), np.nan)
                self.headway[out] = np.where(mine[frames], headway, np.nan)
            inside = lanes.contains(px[:, rows], py[:, rows]) & mine                       # (L, T + 1, R)
            self.transition = np.where(mine[1:], lanes.transitions(inside[:, :-1], inside[:, 1:]), 0)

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
