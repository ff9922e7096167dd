"""The ``simcars`` command line: generate synthetic recordings and extract convoy scenes.

Every command reports bad input as one ``simcars: error: ...`` line naming the file, column or option, and
exits with status 2; nothing already written is lost (outputs are written atomically).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from simcars.replay import DATASETS, ConfigError, SimCARSError
from simcars.replay.atomic import write_text_atomic
from simcars.replay.builtin import builtin_dir


def _generate(args: argparse.Namespace) -> int:
    from simcars.replay.synthetic import generate, write_generated

    generated = generate(args.dataset, seconds=args.seconds, seed=args.seed)
    paths = write_generated(generated, args.out, recording_id=args.recording_id)
    recording = generated.recording
    print(f"generated {args.dataset} recording {recording.meta.recording_id}: {len(recording.tracks)} tracks, "
          f"{args.seconds:g} s, seed {args.seed} -> {Path(args.out)} ({len(paths)} files)")
    return 0


def _scenes(args: argparse.Namespace) -> int:
    from simcars.replay.scenes import extract_directory

    data_dir = args.data_dir or builtin_dir("highd")
    series = [s for s in args.series.split(",") if s] if args.series else []
    scenes = extract_directory(data_dir, args.out, args.trimmed_out, series)
    print(f"{len(scenes)} convoy scenes from {data_dir} -> {Path(args.out)}")
    for scene in scenes:
        print(f"  {scene.stem}: frames {scene.first_frame}..{scene.last_frame}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from simcars.analysis.bench_io import bench_io
    from simcars.analysis.bench_world import bench_world, format_bench_world

    if not args.minutes > 0:
        raise ConfigError(f"--minutes must be positive, got {args.minutes}")
    targets = ["io", "world"] if args.target == "all" else [args.target]
    result = {}
    if "world" in targets:
        result["world"] = bench_world()
        print(format_bench_world(result["world"]))
    if "io" in targets:
        result["io"] = bench_io(minutes=args.minutes, seed=args.seed)
        print(json.dumps({"io": result["io"]}, indent=2))
    if args.out:
        write_text_atomic(args.out, json.dumps(result, indent=2) + "\n")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="simcars", description="SimCARS: causal analysis of recorded traffic.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    generate = commands.add_parser(
        "generate", help="generate a synthetic recording in a dataset's exact file format",
        description="Simulate traffic with an IDM + MOBIL driver model (reaction delays, speed changes, trucks, "
                    "lane changes) and write it in the highD / inD / exiD format, with a ground-truth file of who "
                    "reacted to whom (<stem>_groundTruth.json) and, for inD / exiD, a lanelet2 map.")
    generate.add_argument("--dataset", required=True, choices=[d for d in DATASETS if d in ("highd", "ind", "exid")])
    generate.add_argument("--seconds", type=float, required=True, help="recording length (s)")
    generate.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    generate.add_argument("--out", required=True, help="output directory")
    generate.add_argument("--recording-id", type=int, default=None, help="recording id / file prefix (default: a real recording id of the simulated location)")
    generate.set_defaults(run=_generate)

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
    scenes.set_defaults(run=_scenes)

    bench = commands.add_parser(
        "bench", help="measure throughput and memory against a baseline run side by side",
        description="world: body-steps/s of one 40-body world and of 512 worlds x 8 bodies, clone() time, and "
                    "highway-env's road simulation with 40 vehicles in the same run (ratios). io: write a "
                    "highD-sized synthetic recording (about 1,500 tracks and 1.2 M rows for 17 minutes), then load "
                    "it with SimCARS and with plain pandas.read_csv, each in a fresh process; prints seconds, peak "
                    "memory (MB) and the ratio. all: both.")
    bench.add_argument("target", choices=["world", "io", "all"], help="what to measure")
    bench.add_argument("--minutes", type=float, default=17.0, help="recording length for io (default 17)")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--out", default=None, help="also save the figures as JSON here")
    bench.set_defaults(run=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    try:
        return args.run(args)
    except SimCARSError as error:
        print(f"simcars: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
