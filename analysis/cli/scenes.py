"""``simcars scenes``: the published two-vehicle convoy extraction over highD recordings."""

from __future__ import annotations

import argparse
from pathlib import Path

from simcars.replay import builtin_dir, check_writable_folder


def add_parser(commands) -> None:
    """Add the ``scenes`` command to the subparsers ``commands``."""
    scenes = commands.add_parser(
        "scenes", help="extract two-vehicle convoy scenes from highD recordings",
        description="The published convoy extraction of the SimCARS v2 paper: writes <stem>.json (scene meta) "
                    "and the trimmed recording <stem>-{recordingMeta,tracksMeta,tracks}.csv per scene.")
    scenes.add_argument("--data-dir", default=None,
                        help="directory of highD recordings (NN_ or N_ prefixes); default: the built-in data")
    scenes.add_argument("--out", required=True, help="output directory for the scene meta JSONs")
    scenes.add_argument("--trimmed-out", default=None, help="directory for the trimmed CSVs (default: --out)")
    scenes.add_argument("--series", default="",
                        help="also write the baseline time series <stem>.csv with these variables: a comma list "
                             "of a (x acceleration), v (x velocity), p (distance travelled)")
    scenes.set_defaults(run=run)



def run(args: argparse.Namespace) -> int:
    from simcars.replay import extract_directory

    data_dir = args.data_dir or builtin_dir("highd")
    series = [s for s in args.series.split(",") if s] if args.series else []
    check_writable_folder(args.out, "--out")
    if args.trimmed_out is not None:
        check_writable_folder(args.trimmed_out, "--trimmed-out")
    scenes = extract_directory(data_dir, args.out, args.trimmed_out, series)
    print(f"{len(scenes)} convoy scenes from {data_dir} -> {Path(args.out)}")
    for scene in scenes:
        print(f"  {scene.stem}: frames {scene.first_frame}..{scene.last_frame}")
    return 0
