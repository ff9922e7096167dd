"""``simcars generate``: a synthetic recording in a dataset's exact file format."""

from __future__ import annotations

import argparse
from pathlib import Path

from simcars.replay import DATASETS, ConfigError, check_writable_folder


def add_parser(commands) -> None:
    """Add the ``generate`` command to the subparsers ``commands``."""
    generate = commands.add_parser(
        "generate", help="generate a synthetic recording in a dataset's exact file format",
        description="Simulate traffic with an IDM + MOBIL driver model (reaction delays, speed changes, trucks, "
                    "lane changes) and write it in the highD / inD / exiD format, with a ground-truth file of who "
                    "reacted to whom (<stem>_groundTruth.json) and, for inD / exiD, a lanelet2 map.")
    generate.add_argument("--dataset", required=True, choices=[d for d in DATASETS if d in ("highd", "ind", "exid")])
    generate.add_argument("--seconds", type=float, required=True, help="recording length (s)")
    generate.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    generate.add_argument("--out", required=True, help="output directory")
    generate.add_argument("--recording-id", type=int, default=None,
                          help="recording id / file prefix (default 99, an id no real highD, inD or exiD recording "
                               "has: they use 1-60, 0-32, 0-92)")
    generate.add_argument("--force", action="store_true",
                          help="replace files of the same recording id in --out (default: refuse)")
    generate.set_defaults(run=run)



def run(args: argparse.Namespace) -> int:
    from simcars.replay.synthetic import existing_outputs, generate, write_generated

    check_writable_folder(args.out, "--out")
    existing = existing_outputs(args.dataset, args.out, args.recording_id)
    if existing and not args.force:
        raise ConfigError(f"--out {args.out} already holds {', '.join(str(p) for p in existing)}: pass --force to "
                          f"replace, or choose another --recording-id or --out")
    generated = generate(args.dataset, seconds=args.seconds, seed=args.seed)
    paths = write_generated(generated, args.out, recording_id=args.recording_id)
    recording = generated.recording
    written_id = recording.meta.recording_id if args.recording_id is None else args.recording_id
    print(f"generated {args.dataset} recording {written_id}: {len(recording.tracks)} tracks, "
          f"{args.seconds:g} s, seed {args.seed} -> {Path(args.out)} ({len(paths)} files)")
    return 0
