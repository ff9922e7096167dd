"""``simcars benchmark convoy``: every method on the same generated convoy scenes."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from simcars.replay import ConfigError


def add_parser(commands) -> None:
    """Add the ``benchmark`` command to the subparsers ``commands``."""
    benchmark = commands.add_parser(
        "benchmark", help="SimCARS against causal-discovery baselines on the same synthetic convoy scenes",
        description="convoy: generate 10-minute highD recordings until the published convoy extraction yields "
                    "--scenes scenes, analyse them with SimCARS (both twin forms, λ_a 0..1 in steps of 0.1) and "
                    "SimCARS v1 (reward, agency, hybrid; λ 0, 0.01, 0.05, 0.1..1) and run the baselines "
                    "(multivariate Granger, PCMCI, DYNOTEARS, TiMINo, random; max lag 25 frames) on the same scenes; "
                    "writes OUT/report.md (best setting per method under the pooled and the "
                    "per-scene adjacent evaluators, seconds per scene), report.json, f1.png, roc.png and every "
                    "per-scene output. Reruns reuse what exists.")
    benchmark.add_argument("suite", choices=["convoy"], help="what to benchmark")
    benchmark.add_argument("--scenes", type=int, default=100, help="number of convoy scenes (default 100)")
    benchmark.add_argument("--seed", type=int, default=0, help="seed of the first generated recording")
    benchmark.add_argument("--out", required=True, help="output folder")
    benchmark.add_argument("--jobs", type=int, default=1, help="worker processes (0: one per CPU; default 1)")
    benchmark.add_argument("--recording-seconds", type=float, default=600.0,
                           help="length of each generated recording (default 600)")
    benchmark.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    benchmark.set_defaults(run=run)



def run(args: argparse.Namespace) -> int:
    from simcars.analysis.bench.convoy import convoy_benchmark, format_report

    if args.jobs < 0:
        raise ConfigError(f"--jobs must be >= 0 (0: one per CPU), got {args.jobs}")
    if not args.recording_seconds > 0:
        raise ConfigError(f"--recording-seconds must be positive, got {args.recording_seconds}")
    jobs = (os.cpu_count() or 1) if args.jobs == 0 else args.jobs
    report = convoy_benchmark(args.scenes, args.seed, args.out, jobs, progress=not args.quiet,
                              recording_seconds=args.recording_seconds)
    if not args.quiet:
        print(format_report(report).split("## Every setting")[0].rstrip())
        print(f"-> {Path(args.out) / 'report.md'}")
    return 0
