"""``simcars bench``: throughput and memory against a baseline run side by side."""

from __future__ import annotations

import argparse
import json

from simcars.replay import ConfigError, write_text_atomic


def add_parser(commands) -> None:
    """Add the ``bench`` command to the subparsers ``commands``."""
    bench = commands.add_parser(
        "bench", help="measure throughput and memory against a baseline run side by side",
        description="world: body-steps/s of one 40-body world and of 512 worlds x 8 bodies, clone() time, and "
                    "highway-env's road simulation with 40 vehicles in the same run (ratios). io: write a "
                    "highD-sized synthetic recording (about 1,500 tracks and 1.2 M rows for 17 minutes), then load "
                    "it with SimCARS and with plain pandas.read_csv, each in a fresh process; prints seconds, peak "
                    "memory (MB) and the ratio. env: env steps/s, vehicle-steps/s and simulated vehicle-seconds per "
                    "wall second of parallel_env on the built-in highD recording (all replayed, all controlled, one "
                    "agent with a replay, idm or reactive background) next to highway-env's highway-fast-v0. "
                    "analysis: "
                    "wall and CPU seconds of the causal analysis per built-in convoy scene on one core, with the "
                    "breakdown (extraction, learning, twin worlds), the median and the work done (--profile: "
                    "instead, where the time goes: compiled kernels, numpy and Python per module, under cProfile). "
                    "dense: core-seconds per tested pair of a whole generated highD recording analysed with every "
                    "vehicle an agent, the default traffic against dense close-following traffic (ratio). all: every "
                    "one.")
    bench.add_argument("target", choices=["world", "env", "io", "analysis", "dense", "all"], help="what to measure")
    bench.add_argument("--minutes", type=float, default=17.0, help="recording length for io (default 17)")
    bench.add_argument("--seconds", type=float, default=20.0, help="recording length for dense (default 20)")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--out", default=None, help="also save the figures as JSON here")
    bench.add_argument("--profile", action="store_true",
                       help="analysis only: profile the built-in scenes' analysis instead of timing it")
    bench.set_defaults(run=run)



def run(args: argparse.Namespace) -> int:
    from simcars.analysis.bench.analysis import bench_analysis, format_bench_analysis
    from simcars.analysis.bench.env import bench_env, format_bench_env
    from simcars.analysis.bench.io import bench_io
    from simcars.analysis.bench.world import bench_world, format_bench_world

    if not args.minutes > 0:
        raise ConfigError(f"--minutes must be positive, got {args.minutes}")
    if not args.seconds > 0:
        raise ConfigError(f"--seconds must be positive, got {args.seconds}")
    if args.profile and args.target != "analysis":
        raise ConfigError(f"--profile applies to 'simcars bench analysis' only, not to {args.target!r}")
    targets = ["io", "world", "env", "analysis", "dense"] if args.target == "all" else [args.target]
    result = {}
    if args.profile:
        from simcars.analysis.bench.profile import format_profile, profile_analysis

        result["analysis_profile"] = profile_analysis()
        print(format_profile(result["analysis_profile"]))
    elif "analysis" in targets:
        result["analysis"] = bench_analysis()
        print(format_bench_analysis(result["analysis"]))
    if "env" in targets:
        result["env"] = bench_env()
        print(format_bench_env(result["env"]))
    if "world" in targets:
        result["world"] = bench_world()
        print(format_bench_world(result["world"]))
    if "dense" in targets:
        from simcars.analysis.bench.dense import bench_dense, format_bench_dense

        result["dense"] = bench_dense(seconds=args.seconds, seed=args.seed)
        print(format_bench_dense(result["dense"]))
    if "io" in targets:
        result["io"] = bench_io(minutes=args.minutes, seed=args.seed)
        print(json.dumps({"io": result["io"]}, indent=2))
    if args.out:
        write_text_atomic(args.out, json.dumps(result, indent=2) + "\n")
    return 0
