"""``simcars dataset``: the recorded vehicles of a recording window as a Minari dataset for offline RL."""

from __future__ import annotations

import argparse

from simcars.replay import ConfigError, check_writable_folder

from .common import add_format_options, recording_argument


def add_parser(commands) -> None:
    """Add the ``dataset`` command to the subparsers ``commands``."""
    dataset = commands.add_parser(
        "dataset", help="write the recorded vehicles' transitions as a Minari dataset (offline RL)",
        description="Replay a window of a recording in the PettingZoo environment (every vehicle follows its log) and "
                    "write each vehicle's transitions (observation, extracted goal action, reward, next observation, "
                    "terminated, truncated) as one episode of a Minari dataset, loadable with "
                    "minari.load_dataset(ID) once MINARI_DATASETS_PATH is the --out folder. Needs minari: "
                    "pip install 'simcars[offline]'.")
    dataset.add_argument("--recording", required=True, metavar="DIR:ID",
                         help="the recording: folder and recording id or prefix")
    dataset.add_argument("--start", type=int, metavar="FRAME", help="first frame of the window (default: the first)")
    dataset.add_argument("--end", type=int, metavar="FRAME",
                         help="last frame of the window, inclusive (default: the last)")
    add_format_options(dataset)
    dataset.add_argument("--dataset-id", required=True, metavar="NAMESPACE/NAME-vN",
                         help="the Minari dataset id, e.g. simcars/highd-01-v0 (the namespace is optional)")
    dataset.add_argument("--out", metavar="DIR",
                         help="the datasets' root folder; the dataset goes to DIR/<dataset id>/ (default: Minari's, "
                              "MINARI_DATASETS_PATH or ~/.minari/datasets)")
    dataset.add_argument("--force", action="store_true", help="replace a dataset of the same id (default: refuse)")
    dataset.add_argument("--quiet", action="store_true", help="no summary line")
    dataset.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from simcars.analysis.runner import window_task
    from simcars.envs import EnvConfig, minari_dataset_path, write_minari_dataset

    path = minari_dataset_path(args.dataset_id, args.out, option="--dataset-id")
    if path.exists() and not args.force:
        raise ConfigError(f"--dataset-id {args.dataset_id}: a dataset already exists at {path}; pass --force to "
                          f"replace it, or choose another --dataset-id or --out")
    if args.out is not None:
        check_writable_folder(args.out, "--out")
    directory, recording_id = recording_argument(args.recording)
    _, recording = window_task(directory, recording_id, args.start, args.end, dataset=args.dataset,
                               map_path=args.map)
    first, last = recording.frame_range
    for option, frame in (("--start", args.start), ("--end", args.end)):
        if frame is not None and not first <= frame <= last:
            raise ConfigError(f"{option} {frame} is outside recording {recording.meta.recording_id}'s frames "
                              f"{first}..{last}")
    window = (first if args.start is None else args.start, last if args.end is None else args.end)
    step = EnvConfig().decision_frames(recording.meta.frame_rate)
    if window[1] - window[0] < step:
        raise ConfigError(f"--start {window[0]} and --end {window[1]}: the window must span at least one decision "
                          f"interval ({step} frames)")
    written = write_minari_dataset(args.dataset_id, recording, window, root=args.out, force=args.force)
    if not args.quiet:
        left_out = len(written.storage.metadata["simcars"]["skipped"])
        print(f"wrote {written.total_episodes} vehicles ({written.total_steps} transitions; {left_out} left out "
              f"without extractable actions) of frames {window[0]}..{window[1]} as {args.dataset_id} -> {path}")
    return 0
