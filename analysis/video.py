"""Videos of a recording's replay (``simcars render``), optionally with a counterfactual world overlaid.

Frames are drawn by the environments' top-down renderer (``envs.render.Renderer``: lanes, boxes coloured by role,
ids) over the region the vehicles of the window drive in: the scene's agents blue, the other vehicles grey. The
video is real time: at ``fps`` frames per second, video frame n shows recorded frame first + round(n·rate/fps)
(rate: the recording's frame rate, Hz), up to the window's last frame.

Counterfactual (``Counterfactual(C, k)``): the world in which vehicle C did not take its action k — from t_c, the
start of k, C is simulated holding its previous action k − 1 (for k = 0 the speed and lane its record starts
with: the intervention of the twin-world test, ``do(C, twins.kept_action(...), t_c, causing=True)``; C's actions
extracted as ``simcars analyse`` does) while every other
vehicle replays its log. C's counterfactual box is blended over the replay with OVERLAY_ALPHA, in the
renderer's colour of a controlled agent (green).

Files (written atomically): ``.gif`` through imageio's Pillow plugin (which merges identical consecutive frames);
``.mp4`` (H.264) through imageio-ffmpeg, or a GIF beside it (the same name with ``.gif``) when imageio-ffmpeg is
not installed.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simcars.envs import ROLE_COLOURS, EnvConfig, Renderer
from simcars.envs.world import Action, ExtractionParams, World, WorldConfig, extract_actions
from simcars.replay import ConfigError, Recording, SceneError, atomic_paths

from .twin_pairs import kept_action

__all__ = ["Counterfactual", "OVERLAY_ALPHA", "recording_window", "render_video", "video_frames", "write_video"]

log = logging.getLogger(__name__)

#: Renderer roles: a scene agent (replayed, blue), any other vehicle (grey), the counterfactual body (green).
AGENT_ROLE, OTHER_ROLE, OVERLAY_ROLE = 3, 0, 2
OVERLAY_ALPHA = 0.55
FRAME_WIDTH = 1600          # px
BLOCK = 16                  # px: frame sizes are multiples of the H.264 macro block
VIEW_MARGIN = 10.0          # m of road around the vehicles' region
SUFFIXES = (".gif", ".mp4")


@dataclass(frozen=True)
class Counterfactual:
    """Vehicle ``cause_id`` keeps its action ``action_index`` − 1 instead of taking its action ``action_index``
    (≥ 1)."""

    cause_id: int
    action_index: int


def recording_window(recording: Recording, first: int, last: int) -> Recording:
    """The recording cut to frames ``first..last``; SceneError unless they lie inside its frames."""
    lo, hi = recording.frame_range
    if not lo <= first <= last <= hi:
        raise SceneError(f"frames {first}..{last} are not a window of recording {recording.meta.recording_id} "
                         f"({recording.source or recording.meta.dataset}), whose frames are {lo}..{hi}")
    return recording.window(first, last)


def _shown_frames(first: int, last: int, rate: float, fps: float) -> list[int]:
    """Recorded frames of the video frames (module docstring), ascending and distinct."""
    count = math.floor((last - first) * fps / rate + 1e-9) + 1
    return sorted({first + round(n * rate / fps) for n in range(count)})


def _renderer(window: Recording) -> Renderer:
    """A renderer of the region the window's vehicles drive in (plus VIEW_MARGIN), FRAME_WIDTH wide."""
    points = np.concatenate([t.position for t in window.tracks.values()])
    (x0, y0), (x1, y1) = points.min(axis=0) - VIEW_MARGIN, points.max(axis=0) + VIEW_MARGIN
    height = max(BLOCK * math.ceil(FRAME_WIDTH * (y1 - y0) / (x1 - x0) / BLOCK), 4 * BLOCK)
    return Renderer(window.road_map, EnvConfig(render_size=(FRAME_WIDTH, height)), bounds=(x0, y0, x1, y1))


def _counterfactual_action(recording: Recording, counterfactual: Counterfactual, last: int) -> tuple[Action, int]:
    """(the previous action C keeps, t_c) of ``counterfactual``, from C's actions extracted from ``recording``;
    SceneError / ConfigError for a vehicle or an action that does not exist or starts after frame ``last``."""
    cause, k = counterfactual.cause_id, counterfactual.action_index
    recording.track(cause)                                        # SceneError naming the recording's ids
    actions = extract_actions(recording, cause, ExtractionParams(), unwrap_heading=WorldConfig().unwrap_heading)
    if not 0 <= k < len(actions):
        raise ConfigError(f"vehicle {cause} has {len(actions)} action(s), 0..{len(actions) - 1}; got action {k}")
    t_c = int(actions[k].start_frame)
    if t_c > last:
        raise ConfigError(f"vehicle {cause}'s action {k} starts at frame {t_c}, after the window's last frame {last}")
    return kept_action(recording, cause, actions, k).action, t_c


def video_frames(recording: Recording, first: int, last: int, *, fps: float | None = None,
                 agent_ids: Sequence[int] = (), counterfactual: Counterfactual | None = None) -> Iterator[np.ndarray]:
    """(H, W, 3) uint8 frames of frames ``first..last`` of ``recording`` (module docstring); ``fps`` default: the
    recording's frame rate (every frame). A counterfactual's actions are extracted from ``recording`` (pass the
    recording the analysis read: a scene's trimmed recording, or the analysed window); for a t_c before ``first``
    its world runs from t_c. Errors (SceneError, ConfigError) are raised before the first frame."""
    rate = recording.meta.frame_rate
    fps = rate if fps is None else fps
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        raise ConfigError(f"fps must be a positive number of frames per second, got {fps!r}")
    first, last = int(first), int(last)
    window = recording_window(recording, first, last)
    start, overlay_roles = first, None
    if counterfactual is not None:
        previous, t_c = _counterfactual_action(recording, counterfactual, last)
        start = min(first, t_c)
    world = World.from_recording(recording, start, last_frame=last)
    agents = {int(i) for i in agent_ids}
    roles = np.array([AGENT_ROLE if int(i) in agents else OTHER_ROLE for i in world.body_ids])
    if counterfactual is not None:
        world = world.clone(2)
        world.do(counterfactual.cause_id, previous, t_c, worlds=[1], causing=True)
        overlay_roles = roles.copy()
        overlay_roles[world.column(counterfactual.cause_id)] = OVERLAY_ROLE
    return _frames(world, _renderer(window), _shown_frames(first, last, rate, fps), roles, overlay_roles)


def _frames(world: World, renderer: Renderer, shown: list[int], roles: np.ndarray,
            overlay_roles: np.ndarray | None) -> Iterator[np.ndarray]:
    """Step ``world`` through ``shown`` frames, drawing world 0 and, with ``overlay_roles``, world 1's
    counterfactual body blended over it."""
    overlay_colour = np.array(ROLE_COLOURS[OVERLAY_ROLE], dtype=np.uint8)
    for frame in shown:
        while world.frame < frame:
            world.step()
        image = renderer.draw(world, roles)
        if overlay_roles is not None:
            over = renderer.draw(world.select([1]), overlay_roles)
            mask = np.all(over == overlay_colour, axis=-1)
            image[mask] = np.round((1 - OVERLAY_ALPHA) * image[mask] + OVERLAY_ALPHA * over[mask]).astype(np.uint8)
        yield image


def _ffmpeg():
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    return imageio_ffmpeg


def _write_mp4(frames: Iterable[np.ndarray], path: Path, fps: float) -> int:
    writer, count = None, 0
    for frame in frames:
        if writer is None:
            writer = _ffmpeg().write_frames(str(path), (frame.shape[1], frame.shape[0]), fps=fps, codec="libx264",
                                            pix_fmt_out="yuv420p", macro_block_size=BLOCK,
                                            output_params=["-f", "mp4"], ffmpeg_log_level="error")
            writer.send(None)
        writer.send(np.ascontiguousarray(frame))
        count += 1
    if writer is not None:
        writer.close()
    return count


def _write_gif(frames: Iterable[np.ndarray], path: Path, fps: float) -> int:
    try:
        import imageio.v3 as iio
    except ImportError:
        raise ConfigError("a GIF needs imageio: pip install 'simcars[render]' (or pip install imageio)") from None
    images = list(frames)
    iio.imwrite(path, images, extension=".gif", plugin="pillow", duration=round(1000 / fps), loop=0)
    return len(images)


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float) -> tuple[Path, int]:
    """Write ``frames`` at ``fps`` to ``path`` (``.mp4`` or ``.gif``, module docstring), atomically; (the path
    written, which is a ``.gif`` in place of an ``.mp4`` without imageio-ffmpeg; the number of frames)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ConfigError(f"the video file {path} must end in {' or '.join(SUFFIXES)}")
    if suffix == ".mp4" and _ffmpeg() is None:
        path = path.with_suffix(".gif")
        log.warning("imageio-ffmpeg is not installed (pip install 'simcars[render]'): writing the GIF %s instead",
                    path)
    with atomic_paths(path) as (temp,):
        count = (_write_gif if path.suffix.lower() == ".gif" else _write_mp4)(frames, temp, fps)
    return path, count


def render_video(recording: Recording, first: int, last: int, out: str | Path, *, fps: float | None = None,
                 agent_ids: Sequence[int] = (), counterfactual: Counterfactual | None = None) -> tuple[Path, int]:
    """``video_frames`` written by ``write_video``: (the path written, the number of frames)."""
    frames = video_frames(recording, first, last, fps=fps, agent_ids=agent_ids, counterfactual=counterfactual)
    return write_video(frames, out, recording.meta.frame_rate if fps is None else fps)
