"""The World's structural outputs for recorded bodies, every frame of a window at once (docs/method.md, "Recorded
bodies"): what a World in which every body stays RECORDED reads at each step — longitudinal speed u = v·d,
environment force (drag plus the contacts among the recorded boxes), distance headway and lane transitions — from
the World's own equations (``recorded``, ``forces``, ``lanes``, ``trig``) without stepping it frame by frame; the
numbers of a stepped World (``tests/envs/world/test_recorded_window.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simcars.replay import Recording, SceneError

from .forces import BodyGeometry, entry_forces, entry_headways
from .lanes import LaneIndex
from .recorded import recorded_states, tracks_in_window
from .trig import Trig
from .vehicles import body_params
from .world_config import WorldConfig

#: Pair elements (bodies² × frames) per chunk of frames whose forces are evaluated together.
CHUNK_ELEMENTS = 2_000_000


@dataclass(frozen=True, eq=False)
class RecordedOutputs:
    """Per frame and body the outputs of recorded bodies over frames ``first_frame .. last_frame``: arrays (T, R)
    for the bodies ``body_ids`` (columns in order), NaN (0 for ``transition``) where a body is absent.

    Attributes:
        speed: longitudinal speed u = v·d (m/s).
        env_fx, env_fy: environment force (N).
        headway: distance headway (m, at most 100).
        transition: the lane transition LT at that frame (from the frame before), int64.
    """

    first_frame: int
    body_ids: tuple[int, ...]
    speed: np.ndarray
    env_fx: np.ndarray
    env_fy: np.ndarray
    headway: np.ndarray
    transition: np.ndarray

    @property
    def last_frame(self) -> int:
        return self.first_frame + self.speed.shape[0] - 1


def recorded_outputs(recording: Recording, first_frame: int, last_frame: int, body_ids: Sequence[int] | None = None,
                     observed_ids: Sequence[int] | None = None, config: WorldConfig | None = None) -> RecordedOutputs:
    """The RecordedOutputs of a World of ``body_ids`` (default every track recorded in the window, as
    ``World.from_recording``) over frames first_frame..last_frame (both in the recording), kept for the bodies
    ``observed_ids`` (default all): their forces and headways still involve every body of the World.

    Raises SceneError when the window holds no track or an observed body is not one of the World's.
    """
    config = WorldConfig() if config is None else config
    first, last = int(first_frame), int(last_frame)
    if body_ids is None:
        tracks = tracks_in_window(recording, first, last, config.continue_logs)
    else:
        tracks = [recording.track(int(i)) for i in body_ids]
    if not tracks:
        raise SceneError(f"no track of recording {recording.meta.recording_id} is recorded in frames {first}..{last}")
    column = {t.id: n for n, t in enumerate(tracks)}
    chosen = list(column) if observed_ids is None else [int(i) for i in observed_ids]
    missing = [i for i in chosen if i not in column]
    if missing:
        raise SceneError(f"bodies {missing} are not recorded in frames {first}..{last}")
    rows = np.array([column[i] for i in chosen], dtype=np.int64)
    states = recorded_states(recording, tracks, first - 1, last, config.unwrap_heading,    # row 0: first − 1
                             config.continue_logs)
    geometry = BodyGeometry.of(body_params(tracks, recording.meta.dataset))
    trig = Trig(table=config.trig_table, mirrored=recording.meta.dataset == "highd")
    lanes = LaneIndex(recording.road_map, config.follow_successors, config.reference_lane_projection)
    px, py, heading, vx, vy = (states.field(name) for name in ("px", "py", "heading", "vx", "vy"))
    present, known = states.present, states.velocity_valid
    cos_h, sin_h = trig.cos_sin(heading)
    mine = present[:, rows]
    count = present.shape[0] - 1
    speed = np.where(mine, vx[:, rows] * cos_h[:, rows] + vy[:, rows] * sin_h[:, rows], np.nan)[1:]
    env_fx, env_fy, headway = (np.full((count, len(rows)), np.nan) for _ in range(3))
    dt = 1.0 / recording.meta.frame_rate
    chunk = max(1, CHUNK_ELEMENTS // max(1, len(tracks) * len(rows)))
    with np.errstate(all="ignore"):
        for lo in range(1, count + 1, chunk):
            frames = slice(lo, min(lo + chunk, count + 1))
            here = frames.stop - frames.start
            worlds, bodies = np.repeat(np.arange(here), len(rows)), np.tile(rows, here)
            fx, fy, *_ = entry_forces(px[frames], py[frames], vx[frames], vy[frames], cos_h[frames], sin_h[frames],
                                      present[frames], known[frames], worlds, bodies, geometry, dt,
                                      config.exact_contact, config.contact_model)
            dh = entry_headways(px[frames], py[frames], cos_h[frames], sin_h[frames], present[frames], worlds, bodies,
                                geometry)
            out = slice(frames.start - 1, frames.stop - 1)
            for target, values in ((env_fx, fx), (env_fy, fy), (headway, dh)):
                target[out] = np.where(mine[frames], values.reshape(here, len(rows)), np.nan)
        inside = lanes.contains(px[:, rows], py[:, rows]) & mine                           # (L, T + 1, R)
        transition = np.where(mine[1:], lanes.transitions(inside[:, :-1], inside[:, 1:]), 0)
    return RecordedOutputs(first, tuple(chosen), speed, env_fx, env_fy, headway, transition)
