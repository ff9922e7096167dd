"""The ``simcars`` command line: generate synthetic recordings, extract convoy scenes, analyse them, evaluate,
render videos.

Every command reports bad input as one ``simcars: error: ...`` line naming the file, column or option, and
exits with status 2; nothing already written is lost (outputs are written atomically).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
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
    written_id = recording.meta.recording_id if args.recording_id is None else args.recording_id
    print(f"generated {args.dataset} recording {written_id}: {len(recording.tracks)} tracks, "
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
    from simcars.analysis.bench_analysis import bench_analysis, format_bench_analysis
    from simcars.analysis.bench_env import bench_env, format_bench_env
    from simcars.analysis.bench_io import bench_io
    from simcars.analysis.bench_world import bench_world, format_bench_world

    if not args.minutes > 0:
        raise ConfigError(f"--minutes must be positive, got {args.minutes}")
    targets = ["io", "world", "env", "analysis"] if args.target == "all" else [args.target]
    result = {}
    if "analysis" in targets:
        result["analysis"] = bench_analysis()
        print(format_bench_analysis(result["analysis"]))
    if "env" in targets:
        result["env"] = bench_env()
        print(format_bench_env(result["env"]))
    if "world" in targets:
        result["world"] = bench_world()
        print(format_bench_world(result["world"]))
    if "io" in targets:
        result["io"] = bench_io(minutes=args.minutes, seed=args.seed)
        print(json.dumps({"io": result["io"]}, indent=2))
    if args.out:
        write_text_atomic(args.out, json.dumps(result, indent=2) + "\n")
    return 0


def _benchmark(args: argparse.Namespace) -> int:
    from simcars.analysis.benchmark import convoy_benchmark, format_report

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


def _scene_meta_paths(patterns: list[str]) -> list[Path]:
    """Scene meta JSONs of ``--scenes``: a folder means its ``*.json``; otherwise globs (``**`` allowed)."""
    import glob

    from simcars.analysis.engine import FAILURES_FILE

    found: dict[Path, Path] = {}
    for pattern in patterns:
        if Path(pattern).is_dir():
            matches = sorted(Path(pattern).glob("*.json"))
        else:
            matches = sorted(Path(p) for p in glob.glob(pattern, recursive=True))
        matches = [p for p in matches if p.is_file() and p.suffix == ".json" and p.name != FAILURES_FILE]
        if not matches:
            raise ConfigError(f"--scenes {pattern!r} matches no scene meta .json file")
        for path in matches:
            found.setdefault(path.resolve(), path)
    return list(found.values())


def _agent_list(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        ids = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ConfigError(f"--agents must be a comma list of track ids like 1,2,3, got {text!r}") from None
    if not ids:
        raise ConfigError(f"--agents must name at least one track id, got {text!r}")
    return ids


def _recording_argument(text: str) -> tuple[str, str]:
    """(folder, recording id or prefix) of ``--recording DIR:ID``."""
    directory, sep, recording = text.rpartition(":")
    if not sep or not directory or not recording:
        raise ConfigError(f"--recording must be DIR:ID (e.g. highD/data:5), got {text!r}")
    return directory, recording


def _analysis_tasks(args: argparse.Namespace):
    """(tasks, preloaded recordings) of the analyse arguments; ConfigError / SceneError for bad ones."""
    from simcars.analysis.engine import scene_tasks, split_window, window_task
    from simcars.replay.builtin import builtin_scenes_dir

    sources = [name for name, given in (("--demo", args.demo), ("--scenes", args.scenes),
                                        ("--recording", args.recording), ("--data-dir", args.data_dir)) if given]
    if len(sources) != 1:
        raise ConfigError("give exactly one of --demo, --scenes GLOB, --recording DIR:ID or --data-dir DIR "
                          f"--recording-id N (got {', '.join(sources) if sources else 'none'})")
    window_options = [n for n, v in (("--start", args.start), ("--end", args.end), ("--agents", args.agents),
                                     ("--recording-id", args.recording_id), ("--split", args.split)) if v is not None]
    if (args.demo or args.scenes) and window_options:
        raise ConfigError(f"{', '.join(window_options)} only apply to a recording window (--recording or --data-dir)")
    if args.trimmed_dir is not None and not args.scenes:
        raise ConfigError("--trimmed-dir only applies to --scenes")
    if args.demo and (args.map is not None or args.dataset != "auto"):
        raise ConfigError("--demo runs the built-in highD scenes; --dataset and --map do not apply")
    if args.demo:
        return scene_tasks(sorted(builtin_scenes_dir().glob("scene-*.json")), dataset="highd"), {}
    if args.scenes:
        return scene_tasks(_scene_meta_paths(args.scenes), args.trimmed_dir, args.dataset, args.map), {}
    if args.recording:
        directory, recording = _recording_argument(args.recording)
    else:
        if args.recording_id is None:
            raise ConfigError("--data-dir needs --recording-id N")
        directory, recording = args.data_dir, str(args.recording_id)
    task, full = window_task(directory, recording, args.start, args.end, _agent_list(args.agents), args.dataset,
                             args.map)
    tasks = [task] if args.split is None else split_window(task, args.split, full.meta.frame_rate)
    return tasks, {part.name: full for part in tasks}


def _analyse(args: argparse.Namespace) -> int:
    import tempfile

    from tqdm import tqdm

    from simcars.analysis import engine
    from simcars.analysis.engine import RunSettings, report_line, run

    twins, thresholds, analyse = _method(args)
    if args.figures:
        analyse = _with_figures(args)
    if args.jobs is not None and args.jobs < 0:
        raise ConfigError(f"--jobs must be >= 0 (0: one per CPU), got {args.jobs}")
    if args.engine == "ray":  # None or 0: as many at a time as the cluster's CPUs
        jobs = args.jobs or None
    else:
        jobs = (os.cpu_count() or 1) if args.jobs == 0 else (args.jobs or 1)
    if args.out is None and not args.demo:
        raise ConfigError("--out DIR is required (the folder for the per-scene JSON results)")
    # validate options before any loading
    RunSettings(Path(args.out or "."), tuple(thresholds), twins, jobs, engine=args.engine, address=args.address)
    if args.engine == "ray":
        engine.require_ray()
    tasks, preloaded = _analysis_tasks(args)

    def report_failure(outcome) -> None:
        if outcome.failed:
            tqdm.write(report_line(outcome), file=sys.stderr)

    with tempfile.TemporaryDirectory(prefix="simcars-demo-") as temporary:
        out = Path(args.out) if args.out else Path(temporary)
        settings = RunSettings(out, tuple(thresholds), twins, jobs, args.force, progress=not args.quiet,
                               include_time=not args.no_time, engine=args.engine, address=args.address)
        report = run(tasks, settings, analyse, preloaded=preloaded, on_outcome=report_failure)
        if args.demo:
            _print_demo(report) if args.method == "v2" else _print_v1_demo(report)
        elif not args.quiet:
            print(f"analysed {_count(len(report.analysed), 'scene')}, skipped {len(report.skipped)} already "
                  f"analysed, {len(report.failed)} failed -> {out}")
    if report.failed:
        kept = "" if args.out else " (the demo's temporary folder is deleted; pass --out to keep it)"
        print(f"simcars: {len(report.failed)} of {_count(len(tasks), 'scene')} failed; see "
              f"{out / 'failures.json'}{kept}", file=sys.stderr)
        return 1
    return 0


def _method(args: argparse.Namespace):
    """(twin forms, thresholds, analysis function) of ``--method`` and its options; ConfigError for an option of
    the other method or, for v1, a recording window."""
    from simcars.analysis.engine import TWIN_FORMS, analyse_with_core

    if args.method == "v1":
        from simcars.analysis.v1 import ENGINE_TWINS, V1Config, v1_analysis_function
        from simcars.analysis.v1.config import DEFAULT_THRESHOLD

        if args.twin is not None:
            raise ConfigError("--twin only applies to --method v2 (SimCARS v1 has no twin worlds)")
        if not (args.scenes or args.demo):
            raise ConfigError("--method v1 analyses convoy scenes: give --scenes GLOB or --demo")
        return ENGINE_TWINS, args.threshold or [DEFAULT_THRESHOLD], v1_analysis_function(
            V1Config(uniform_ttc=args.uniform_ttc))
    if args.uniform_ttc:
        raise ConfigError("--uniform-ttc only applies to --method v1")
    from simcars.analysis.discovery import AnalysisConfig

    defaults = AnalysisConfig()
    twins = TWIN_FORMS if args.twin == "both" else (args.twin or defaults.twin,)
    return twins, args.threshold or [defaults.threshold], analyse_with_core


def _with_figures(args: argparse.Namespace):
    """The analysis function of ``--figures``: the core's, drawing the figures of every link."""
    import functools

    from simcars.analysis.engine import analyse_with_core
    from simcars.analysis.figures import require_matplotlib

    if args.method != "v2":
        raise ConfigError("--figures only applies to --method v2 (the figures show its twin worlds)")
    require_matplotlib()
    return functools.partial(analyse_with_core, figures=True)


def _count(number: int, noun: str) -> str:
    return f"{number} {noun}{'' if number == 1 else 's'}"


def _print_demo(report) -> None:
    from simcars.analysis.evaluation import evaluate, read_scene_links, summary_line

    settings = report.settings
    for twin, threshold, folder in settings.output_folders():
        title = f"twin worlds {twin}, λ_a = {threshold:g}"
        print(title)
        scenes = []
        for outcome in report.outcomes:
            if outcome.failed:
                continue
            path = settings.output_path(outcome.task.name, twin, threshold)
            document = json.loads(path.read_text(encoding="utf-8"))
            explanations = document.get("explanations") or []
            print(f"  {outcome.task.name}: {len(explanations)} link{'s' if len(explanations) != 1 else ''}")
            for sentence in explanations:
                print(f"    {sentence}")
            scenes.append(read_scene_links(path))
        if scenes:
            print(summary_line(evaluate(scenes)))


def _print_v1_demo(report) -> None:
    from simcars.analysis.evaluation import evaluate, read_scene_links, summary_line
    from simcars.analysis.v1 import LINK_FIELDS

    settings = report.settings
    for twin, threshold, _ in settings.output_folders():
        print(f"SimCARS v1, λ = {threshold:g}")
        paths = [settings.output_path(o.task.name, twin, threshold) for o in report.outcomes if not o.failed]
        for path in paths:
            document = json.loads(path.read_text(encoding="utf-8"))
            links = "; ".join(f"{variant} {document[field]}" for variant, field in LINK_FIELDS.items())
            print(f"  {path.stem}: {links}")
        for variant, field in LINK_FIELDS.items():
            if paths:
                print(summary_line(evaluate([read_scene_links(p, field) for p in paths], label=variant)))


def _evaluate(args: argparse.Namespace) -> int:
    from simcars.analysis.evaluation import evaluate_paths, format_report

    exclude = [args.out] if args.out else []
    report = evaluate_paths(args.results, legacy=args.legacy, field=args.field, exclude=exclude)
    print(format_report(report))
    if args.out:
        write_text_atomic(args.out, json.dumps(report.to_json(), indent=2, ensure_ascii=False) + "\n")
    return 0


def _render_source(args: argparse.Namespace):
    """(recording, first frame, last frame, agent ids) of the render arguments; ConfigError / SceneError for bad
    ones."""
    from simcars.analysis.engine import load_task, scene_tasks, window_task
    from simcars.analysis.video import recording_window

    if (args.scene is None) == (args.recording is None):
        raise ConfigError("give exactly one of --scene META_JSON or --recording DIR:ID")
    if args.scene is not None:
        recording, meta = load_task(scene_tasks([args.scene], dataset=args.dataset, map_path=args.map)[0])
        first, last = recording.frame_range
        return (recording, first if args.start is None else args.start, last if args.end is None else args.end,
                meta.agent_ids)
    directory, recording = _recording_argument(args.recording)
    task, full = window_task(directory, recording, args.start, args.end, dataset=args.dataset, map_path=args.map)
    window = recording_window(full, task.first_frame, task.last_frame)     # what analyse reads of it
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


def _render(args: argparse.Namespace) -> int:
    from simcars.analysis.video import render_video

    counterfactual = _counterfactual(args.counterfactual)
    recording, first, last, agents = _render_source(args)
    path, count = render_video(recording, first, last, args.out, fps=args.fps, agent_ids=agents,
                               counterfactual=counterfactual)
    if not args.quiet:
        print(f"rendered frames {first}..{last} as {_count(count, 'video frame')} -> {path}")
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
                    "memory (MB) and the ratio. env: vehicle-steps/s of parallel_env on the built-in highD recording "
                    "(all replayed, all controlled, one agent) next to highway-env's highway-fast-v0. analysis: "
                    "wall and CPU seconds of the causal analysis per built-in convoy scene on one core, with the "
                    "breakdown (extraction, learning, twin worlds), the median and the work done. all: every one.")
    bench.add_argument("target", choices=["world", "env", "io", "analysis", "all"], help="what to measure")
    bench.add_argument("--minutes", type=float, default=17.0, help="recording length for io (default 17)")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--out", default=None, help="also save the figures as JSON here")
    bench.set_defaults(run=_bench)

    benchmark = commands.add_parser(
        "benchmark", help="SimCARS against causal-discovery baselines on the same synthetic convoy scenes",
        description="convoy: generate 10-minute highD recordings until the published convoy extraction yields "
                    "--scenes scenes, analyse them with SimCARS (both twin forms, λ_a 0..1 in steps of 0.1) and "
                    "SimCARS v1 (reward, agency, hybrid; λ 0, 0.01, 0.05, 0.1..1) and run the baselines "
                    "(multivariate Granger, PCMCI, DYNOTEARS, TiMINo, random; max lag 25 frames) on the same scenes; writes OUT/report.md (best setting per method under the pooled and the "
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
    benchmark.set_defaults(run=_benchmark)

    analyse = commands.add_parser(
        "analyse", help="causal analysis of convoy scenes or a window of a recording",
        description="Learn a reward profile per affected action, run the twin-world test of every action pair and "
                    "write one JSON per scene in the published schema (scene_id, convoy_head_id, convoy_tail_id, "
                    "independent_ids, causal_links, time_elapsed_in_microseconds) plus explanations and extras. "
                    "Finished scenes are skipped on a rerun (--force recomputes); a failed scene is reported (stderr "
                    "and OUT/failures.json, exit status 1) and the others continue.")
    source = analyse.add_argument_group("what to analyse (exactly one of --demo, --scenes, --recording, --data-dir)")
    source.add_argument("--demo", action="store_true",
                        help="the built-in convoy scenes; prints one explanation per link and an evaluation line")
    source.add_argument("--scenes", nargs="+", metavar="GLOB",
                        help="scene meta JSONs (a folder means its *.json) with their trimmed recordings "
                             "<stem>-{recordingMeta,tracksMeta,tracks}.csv[.gz] beside them or in --trimmed-dir")
    source.add_argument("--trimmed-dir", metavar="DIR", help="folder of the trimmed scene CSVs")
    source.add_argument("--recording", metavar="DIR:ID", help="a full recording: folder and recording id or prefix")
    source.add_argument("--data-dir", metavar="DIR", help="a folder of recordings (with --recording-id)")
    source.add_argument("--recording-id", type=int, metavar="N", help="the recording id in --data-dir")
    source.add_argument("--start", type=int, metavar="FRAME", help="first frame of the window (default: the first)")
    source.add_argument("--end", type=int, metavar="FRAME", help="last frame of the window, inclusive (default: the last)")
    source.add_argument("--agents", metavar="IDS", help="comma list of track ids to analyse (default: all in the window)")
    source.add_argument("--split", type=float, metavar="SECONDS",
                        help="cut the window's work into parts of this many seconds of affected-action starts (one "
                             "output file each, all agents still causes), so that --jobs / Ray run them in parallel")
    source.add_argument("--dataset", default="auto", choices=["auto", *DATASETS],
                        help="file format (default auto: highD if tracksMeta has 'id', else the inD family)")
    source.add_argument("--map", metavar="PATH", help="lanelet2 .osm map of an inD/rounD/exiD/uniD recording "
                                                      "(default: found beside the data)")
    method = analyse.add_argument_group("method")
    method.add_argument("--method", choices=["v2", "v1"], default="v2",
                        help="v2 (default): SimCARS with twin worlds and learnt reward profiles; v1: SimCARS v1 "
                             "(IV 2023, convoy scenes only) with its reward, agency and hybrid link fields, one "
                             "JSON per scene and λ; score a variant with simcars evaluate --field "
                             "reward_causal_links (or agency_…, hybrid_…)")
    method.add_argument("--uniform-ttc", action="store_true",
                        help="with --method v1: the reward reads the simulator's TTC for replayed vehicles too "
                             "(default: highD's ttc column, as the published v1)")
    method.add_argument("--threshold", type=float, nargs="+", metavar="λ",
                        help="link threshold λ_a >= 0 on the action distance (several: one output folder per λ, "
                             "from one run of the twin worlds; default: AnalysisConfig's, 0); with --method v1 the "
                             "reward-contrast threshold λ (links where I >= λ; default 0.5)")
    method.add_argument("--twin", choices=["asymmetric", "symmetric", "both"], default=None,
                        help="twin-world form (both: one output folder per form; default: AnalysisConfig's, "
                             "symmetric)")
    running = analyse.add_argument_group("running")
    running.add_argument("--out", metavar="DIR", help="output folder (required, except with --demo: temporary)")
    running.add_argument("--jobs", type=int, default=None, metavar="N",
                         help="worker processes (default 1; 0: one per CPU); with --engine ray the most scenes at "
                              "a time (default: as many as the cluster's CPUs)")
    running.add_argument("--engine", default="local", choices=["local", "ray"],
                         help="where the jobs run: local (default), a process pool on this machine; ray, Ray tasks "
                              "on the cluster at --address (needs pip install 'simcars[ray]', and simcars "
                              "installed on the cluster's nodes)")
    running.add_argument("--address", metavar="ADDR",
                         help="with --engine ray: the cluster, as for ray.init (e.g. auto, ray://host:10001; "
                              "default: start a local Ray instance with --jobs CPUs)")
    running.add_argument("--force", action="store_true", help="recompute scenes whose output exists")
    running.add_argument("--figures", action="store_true",
                         help="also draw PNG figures of every link found (twin worlds and the affected action's "
                              "reward profile) into <stem>-figures/ beside each JSON (needs matplotlib; scenes "
                              "already analysed are skipped: add --force)")
    running.add_argument("--quiet", action="store_true", help="no progress bar and no summary line")
    running.add_argument("--no-time", action="store_true",
                         help="write time_elapsed_in_microseconds = 0 and no time breakdown, so reruns give "
                              "byte-identical files")
    analyse.set_defaults(run=_analyse)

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
    evaluate.set_defaults(run=_evaluate)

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
    render.add_argument("--dataset", default="auto", choices=["auto", *DATASETS],
                        help="file format (default auto: highD if tracksMeta has 'id', else the inD family)")
    render.add_argument("--map", metavar="PATH", help="lanelet2 .osm map of an inD/rounD/exiD/uniD recording "
                                                      "(default: found beside the data)")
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
    render.set_defaults(run=_render)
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
