"""``simcars render``: a top-down video of a replay, optionally with a counterfactual world overlaid."""

from __future__ import annotations

import argparse

from simcars.replay import ConfigError, check_writable_file

from .common import add_format_options, recording_argument


def add_parser(commands) -> None:
    """Add the ``render`` command to the subparsers ``commands``."""
    render = commands.add_parser(
        "render", help="a video of a scene replay, optionally with a counterfactual world overlaid",
        description="Draw the replay of a convoy scene or of a window of a recording from above (lanes, vehicle "
                    "boxes and ids; the scene's agents blue, the others grey), in real time, as an MP4 "
                    "(imageio-ffmpeg) or a GIF. --counterfactual C:k overlays, semi-transparent green, where "
                    "vehicle C would have driven had it kept its action k-1 instead of taking action k (for k = 0: "
                    "the speed and lane its record starts with; the counterfactual world of the twin-world test; "
                    "every other vehicle replays the recording).")
    render.add_argument("--scene", metavar="META_JSON",
                        help="a scene meta JSON with its trimmed recording <stem>-{recordingMeta,tracksMeta,"
                             "tracks}.csv[.gz] beside it")
    render.add_argument("--recording", metavar="DIR:ID", help="a full recording: folder and recording id or prefix")
    render.add_argument("--start", type=int, metavar="FRAME", help="first frame (default: the first)")
    render.add_argument("--end", type=int, metavar="FRAME", help="last frame, inclusive (default: the last)")
    add_format_options(render)
    render.add_argument("--counterfactual", metavar="CAUSE_ID:ACTION_INDEX",
                        help="overlay the world in which vehicle CAUSE_ID keeps its previous action instead of "
                             "taking action ACTION_INDEX of its extracted actions (for action 0: the speed and "
                             "lane its record starts with)")
    render.add_argument("--out", required=True, metavar="FILE",
                        help="the video, .mp4 or .gif (without imageio-ffmpeg an .mp4 is written as a .gif)")
    render.add_argument("--fps", type=float, default=None,
                        help="video frames per second (default: the recording's frame rate); the video is real "
                             "time")
    render.add_argument("--quiet", action="store_true", help="no summary line")
    render.set_defaults(run=run)



def run(args: argparse.Namespace) -> int:
    from simcars.analysis.runner import plural
    from simcars.analysis.video import render_video

    counterfactual = _counterfactual(args.counterfactual)
    check_writable_file(args.out, "--out")
    recording, first, last, agents = _render_source(args)
    path, count = render_video(recording, first, last, args.out, fps=args.fps, agent_ids=agents,
                               counterfactual=counterfactual)
    if not args.quiet:
        print(f"rendered frames {first}..{last} as {plural(count, 'video frame')} -> {path}")
    return 0


def _render_source(args: argparse.Namespace):
    """(recording, first frame, last frame, agent ids) of the render arguments; ConfigError / SceneError for bad
    ones."""
    from simcars.analysis.runner import load_task, scene_tasks, window_task
    from simcars.analysis.video import recording_window

    if (args.scene is None) == (args.recording is None):
        raise ConfigError("give exactly one of --scene META_JSON or --recording DIR:ID")
    if args.scene is not None:
        recording, meta = load_task(scene_tasks([args.scene], dataset=args.dataset, map_path=args.map)[0])
        assert meta is not None, "load_task gives the meta of a scene task"
        first, last = recording.frame_range
        return (recording, first if args.start is None else args.start, last if args.end is None else args.end,
                meta.agent_ids)
    directory, recording_id = recording_argument(args.recording)
    task, full = window_task(directory, recording_id, args.start, args.end, dataset=args.dataset, map_path=args.map)
    window = recording_window(full, *task.frames)     # what analyse reads of it
    return window, *window.frame_range, ()


def _counterfactual(text: str | None):
    from simcars.analysis.video import Counterfactual

    if text is None:
        return None
    cause, sep, index = text.partition(":")
    try:
        if sep:
            return Counterfactual(int(cause), int(index))
    except ValueError:
        pass
    raise ConfigError(f"--counterfactual must be CAUSE_ID:ACTION_INDEX (track id and action index, e.g. 195:1), "
                      f"got {text!r}")
