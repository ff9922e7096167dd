"""``simcars evaluate``: precision, recall, fallout and F1 of outputs against the convoy ground truth."""

from __future__ import annotations

import argparse
import json
import sys

from simcars.replay import check_writable_file, write_text_atomic


def add_parser(commands) -> None:
    """Add the ``evaluate`` command to the subparsers ``commands``."""
    evaluate = commands.add_parser(
        "evaluate", help="precision, recall, fallout and F1 of analysis outputs against the convoy ground truth",
        description="Pooled TP/FP/FN/TN over per-scene result JSONs (truth: the head-tail link). Clean counting "
                    "(unique unordered non-self pairs, plus a directed variant) or --legacy: the published "
                    "evaluate_performance.py counting, quirks included. Several folders or thresholds (a "
                    "'threshold' field or folders named like 0.3) give a table per threshold and twin form, ROC "
                    "points (fallout, recall) and the best threshold by F1.")
    evaluate.add_argument("results", nargs="+", metavar="OUT_GLOB",
                          help="result files: globs (quote them; ** allowed) or folders (their *.json)")
    evaluate.add_argument("--legacy", action="store_true", help="the published evaluator's counting")
    evaluate.add_argument("--field", default="causal_links",
                          help="the link field to evaluate (default causal_links; e.g. reward_causal_links)")
    evaluate.add_argument("--out", metavar="JSON", help="also write the report as JSON here")
    evaluate.set_defaults(run=run)



def run(args: argparse.Namespace) -> int:
    from simcars.analysis.evaluation import evaluate_paths, format_report

    exclude = [args.out] if args.out else []
    if args.out:
        check_writable_file(args.out, "--out")
    report = evaluate_paths(args.results, legacy=args.legacy, field=args.field, exclude=exclude)
    for path in report.not_results:
        print(f"simcars: note: skipped {path}: not a per-scene result (no 'scene_id')", file=sys.stderr)
    print(format_report(report))
    if args.out:
        write_text_atomic(args.out, json.dumps(report.to_json(), indent=2, ensure_ascii=False) + "\n")
    return 0
