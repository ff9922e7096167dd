"""``simcars analyse``: the causal analysis of convoy scenes or a window of a recording, SimCARS v2 or v1."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from simcars.replay import ConfigError, check_writable_folder

from .common import add_format_options, recording_argument


def add_parser(commands) -> None:
    """Add the ``analyse`` command to the subparsers ``commands``."""
    analyse = commands.add_parser(
        "analyse", help="causal analysis of convoy scenes or a window of a recording",
        description="Learn a reward profile per affected action, run the twin-world test of every action pair and "
                    "write one JSON per scene in the published schema (scene_id, convoy_head_id, convoy_tail_id, "
                    "independent_ids, causal_links, time_elapsed_in_microseconds) plus explanations and extras. "
                    "Finished scenes are skipped on a rerun (--force recomputes); a failed scene is reported (stderr "
                    "and OUT/failures.json, exit status 1) and the others continue.")
    _add_source_options(analyse.add_argument_group(
        "what to analyse (exactly one of --demo, --scenes, --recording, --data-dir)"))
    _add_method_options(analyse.add_argument_group("method"))
    _add_running_options(analyse.add_argument_group("running"))
    analyse.set_defaults(run=run)


def _add_source_options(source) -> None:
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
    source.add_argument("--end", type=int, metavar="FRAME",
                        help="last frame of the window, inclusive (default: the last)")
    source.add_argument("--agents", metavar="IDS",
                        help="comma list of track ids to analyse (default: all in the window)")
    source.add_argument("--split", type=float, metavar="SECONDS",
                        help="cut the window's work into parts of this many seconds of affected-action starts (one "
                             "output file each, all agents still causes), so that --jobs / Ray run them in parallel")
    add_format_options(source)


def _add_method_options(method) -> None:
    method.add_argument("--method", choices=["v2", "v1"], default="v2",
                        help="v2 (default): SimCARS with twin worlds and learnt reward profiles; v1: SimCARS v1 "
                             "(IV 2023, convoy scenes only) with its reward, agency and hybrid link fields, one "
                             "JSON per scene and λ; score a variant with simcars evaluate --field "
                             "reward_causal_links (or agency_…, hybrid_…)")
    method.add_argument("--uniform-ttc", action="store_true",
                        help="with --method v1: the reward reads the simulator's TTC for replayed vehicles too "
                             "(default: highD's ttc column, as the published v1)")
    method.add_argument("--config", metavar="FILE.toml",
                        help="every option of the analysis (AnalysisConfig) from a TOML file: top-level keys its "
                             "options (threshold, twin, discard_crashed, outcome_horizon_s, ...), a [world] table "
                             "WorldConfig's (causing_keeps_gap, contact_model, ...), an [extraction] table "
                             "ExtractionParams'; a key left out keeps SimCARS' default, or with --reference the "
                             "reference's; --threshold and --twin override the file's")
    method.add_argument("--reference", action="store_true",
                        help="the reference implementation's method (AnalysisConfig.reference()) instead of "
                             "SimCARS'; with --config, the base whose options the file's keys change")
    method.add_argument("--threshold", type=float, nargs="+", metavar="λ",
                        help="link threshold λ_a >= 0 on the action distance (several: one output folder per λ, "
                             "from one run of the twin worlds; default: the config's, 0); with --method v1 the "
                             "reward-contrast threshold λ (links where I >= λ; default 0.5)")
    method.add_argument("--twin", choices=["asymmetric", "symmetric", "both"], default=None,
                        help="twin-world form (both: one output folder per form; default: the config's, "
                             "asymmetric)")


def _add_running_options(running) -> None:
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



def run(args: argparse.Namespace) -> int:
    import tempfile

    from tqdm import tqdm

    from simcars.analysis import runner
    from simcars.analysis.runner import RunSettings, plural, report_line, run

    analyse, method = _method(args)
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
    RunSettings(Path(args.out or "."), jobs=jobs, engine=args.engine, address=args.address, **method)
    if args.engine == "ray":
        runner.require_ray()
    if args.out is not None:
        check_writable_folder(args.out, "--out")
    tasks, preloaded = _analysis_tasks(args)

    def report_failure(outcome) -> None:
        if outcome.failed:
            tqdm.write(report_line(outcome), file=sys.stderr)

    with tempfile.TemporaryDirectory(prefix="simcars-demo-") as temporary:
        out = Path(args.out) if args.out else Path(temporary)
        settings = RunSettings(out, jobs=jobs, force=args.force, progress=not args.quiet,
                               include_time=not args.no_time, engine=args.engine, address=args.address, **method)
        report = run(tasks, settings, analyse, preloaded=preloaded, on_outcome=report_failure)
        if args.demo:
            _print_demo(report) if args.method == "v2" else _print_v1_demo(report)
        elif not args.quiet:
            print(f"analysed {plural(len(report.analysed), 'scene')}, skipped {len(report.skipped)} already "
                  f"analysed, {len(report.failed)} failed -> {out}")
    if report.failed:
        kept = "" if args.out else " (the demo's temporary folder is deleted; pass --out to keep it)"
        print(f"simcars: {len(report.failed)} of {plural(len(tasks), 'scene')} failed; see "
              f"{out / 'failures.json'}{kept}", file=sys.stderr)
        return 1
    return 0


def _analysis_tasks(args: argparse.Namespace):
    """(tasks, preloaded recordings) of the analyse arguments; ConfigError / SceneError for bad ones."""
    from simcars.analysis.runner import scene_tasks, split_window, window_task
    from simcars.replay import builtin_scenes_dir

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
        directory, recording = recording_argument(args.recording)
    else:
        if args.recording_id is None:
            raise ConfigError("--data-dir needs --recording-id N")
        directory, recording = args.data_dir, str(args.recording_id)
    task, full = window_task(directory, recording, args.start, args.end, _agent_list(args.agents), args.dataset,
                             args.map)
    tasks = [task] if args.split is None else split_window(task, args.split, full.meta.frame_rate)
    return tasks, {part.name: full for part in tasks}


def _scene_meta_paths(patterns: list[str]) -> list[Path]:
    """Scene meta JSONs of ``--scenes``: a folder means its ``*.json``; otherwise globs (``**`` allowed)."""
    import glob

    from simcars.analysis.runner import FAILURES_FILE, RUN_FILE

    found: dict[Path, Path] = {}
    for pattern in patterns:
        if Path(pattern).is_dir():
            matches = sorted(Path(pattern).glob("*.json"))
        else:
            matches = sorted(Path(p) for p in glob.glob(pattern, recursive=True))
        matches = [p for p in matches
                   if p.is_file() and p.suffix == ".json" and p.name not in (FAILURES_FILE, RUN_FILE)]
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
    twice = sorted({i for i in ids if ids.count(i) > 1})
    if twice:
        raise ConfigError(f"--agents names track(s) {twice} more than once, got {text!r}")
    return ids


def _method(args: argparse.Namespace):
    """(analysis function, the RunSettings options of the method: ``twins``, ``thresholds``, ``made_by`` and, for v2,
    ``config``) of ``--method`` and its options; ConfigError for an option of the other method or, for v1, a
    recording window."""
    import functools

    from simcars.analysis.config import TWIN_FORMS
    from simcars.analysis.runner import analyse_with_core

    if args.method == "v1":
        from simcars.analysis.v1 import ENGINE_TWINS, V1Config, v1_analysis_function
        from simcars.analysis.v1.config import DEFAULT_THRESHOLD

        given = [name for name, value in (("--twin", args.twin is not None), ("--config", args.config is not None),
                                          ("--reference", args.reference)) if value]
        if given:
            raise ConfigError(f"{given[0]} only applies to --method v2 (SimCARS v1 has no twin worlds nor "
                              f"AnalysisConfig)")
        if not (args.scenes or args.demo):
            raise ConfigError("--method v1 analyses convoy scenes: give --scenes GLOB or --demo")
        v1_config = V1Config(uniform_ttc=args.uniform_ttc)
        method = {"twins": ENGINE_TWINS, "thresholds": args.threshold or [DEFAULT_THRESHOLD],
                  "made_by": functools.partial(_v1_made_by, v1_config)}
        return v1_analysis_function(v1_config), method
    if args.uniform_ttc:
        raise ConfigError("--uniform-ttc only applies to --method v1")
    config = _analysis_config(args)
    twins = TWIN_FORMS if args.twin == "both" else (args.twin or config.twin,)
    return analyse_with_core, {"twins": twins, "thresholds": args.threshold or [config.threshold],
                               "made_by": functools.partial(_v2_made_by, config), "config": config}


def _analysis_config(args: argparse.Namespace):
    """The AnalysisConfig of ``--reference`` (the base: ``AnalysisConfig.reference()``, else the defaults) and
    ``--config FILE`` (the file's keys change the base); ConfigError naming the file and key for a bad file."""
    from simcars.analysis.config import AnalysisConfig

    base = AnalysisConfig.reference() if args.reference else AnalysisConfig()
    if args.config is None:
        return base
    try:
        return AnalysisConfig.from_toml(args.config, base)
    except ConfigError as error:
        raise ConfigError(f"--config {error}") from None


def _v2_made_by(config, twin: str, threshold: float) -> dict:
    """What makes a SimCARS v2 output folder: every option of the AnalysisConfig ``config`` in form ``twin`` at
    λ_a = ``threshold``."""
    from simcars.analysis.discovery import _version

    return {"method": "v2", "simcars_version": _version(),
            "config": config.replace(threshold=threshold, twin=twin).as_dict()}


def _v1_made_by(config, twin: str, threshold: float) -> dict:
    """What makes a SimCARS v1 output folder: the threshold λ and every V1Config option."""
    import dataclasses

    from simcars.analysis.discovery import _version

    return {"method": "v1", "simcars_version": _version(), "twin": twin, "threshold": threshold,
            "config": dataclasses.asdict(config)}


def _with_figures(args: argparse.Namespace):
    """The analysis function of ``--figures``: the core's, drawing the figures of every link."""
    import functools

    from simcars.analysis.figures import require_matplotlib
    from simcars.analysis.runner import analyse_with_core

    if args.method != "v2":
        raise ConfigError("--figures only applies to --method v2 (the figures show its twin worlds)")
    require_matplotlib()
    return functools.partial(analyse_with_core, figures=True)


def _print_demo(report) -> None:
    from simcars.analysis.evaluation import evaluate, read_scene_links, summary_line

    settings = report.settings
    for twin, threshold, _ in settings.output_folders():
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
