"""``run``: skip what is finished, schedule the rest on an engine, write each output as it arrives."""

from __future__ import annotations

import contextlib
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from simcars.replay import OutputError, Recording, write_bytes_atomic, write_text_atomic

from .core import analyse_with_core
from .pools import _locally
from .protocol import (
    FAILURES_FILE,
    AnalyseFunction,
    RunReport,
    RunSettings,
    SceneTask,
    TaskFailure,
    TaskOutcome,
    figures_folder,
    plural,
)
from .ray_engine import _on_ray
from .records import check_outputs_apart, check_records

logger = logging.getLogger("simcars.analysis.runner")


def run(tasks: Sequence[SceneTask], settings: RunSettings, analyse: AnalyseFunction = analyse_with_core,
        preloaded: dict[str, Recording] | None = None, on_outcome: Callable[[TaskOutcome], None] | None = None,
        ) -> RunReport:
    """Run ``tasks``: skip finished ones (unless ``settings.force``), analyse the rest on ``settings.engine``
    (``settings.jobs`` at a time), write each output atomically as it arrives (its figures first), record failures
    in ``failures.json``.

    ``preloaded`` maps a task name to its already-loaded recording (used in-process only). ``on_outcome`` is
    called in the parent for every finished or failed task (not for skipped ones), in completion order.
    ConfigError before any work when an output would replace an input (``check_outputs_apart``) or an output
    folder holds results made otherwise (``check_records``);
    OutputError when a write fails mid-run (e.g. the disk is full): the run stops, what was written is kept.
    """
    preloaded = preloaded or {}
    check_outputs_apart(tasks, settings)
    for path, record in check_records(tasks, settings):
        write_text_atomic(path, json.dumps(record, indent=2, ensure_ascii=False) + "\n")
    outcomes = {task.name: TaskOutcome(task) for task in tasks}
    pending = _pending(tasks, settings)
    started = {task.name for task, _ in pending}
    for task in tasks:
        outcomes[task.name].skipped = task.name not in started
    if len(pending) < len(tasks):
        logger.info("%d of %d scenes already analysed in %s: skipped (force recomputes)",
                    len(tasks) - len(pending), len(tasks), settings.out_dir)
    written: list[Path] = []

    def finish(outcome: TaskOutcome) -> None:
        _write_outputs(outcome, settings, written)
        if on_outcome is not None:
            on_outcome(outcome)

    schedule = _on_ray if settings.engine == "ray" else _locally
    bar = _progress_bar(len(pending), settings.progress)
    try:
        with contextlib.closing(schedule(pending, settings, analyse, preloaded)) as results:
            for task, result in results:
                outcome = outcomes[task.name]
                if isinstance(result, TaskFailure):
                    _record_failure(outcome, result)
                else:
                    outcome.outputs = result
                finish(outcome)
                bar.update(1)
    except OutputError as error:
        raise OutputError(f"{error}; stopped, keeping the {plural(len(written), 'file')} written so far (a rerun "
                          f"resumes)") from error
    finally:
        bar.close()
    report = RunReport(settings, [outcomes[task.name] for task in tasks], written)
    _write_failures(report)
    return report


def _pending(tasks: Sequence[SceneTask], settings: RunSettings) -> list[tuple[SceneTask, dict[str, tuple[float, ...]]]]:
    """(task, twin → thresholds still to answer) of every task with an output missing (all with ``force``)."""
    pending = []
    for task in tasks:
        needed = {}
        for twin in settings.twins:
            missing = tuple(t for t in settings.thresholds
                            if settings.force or not settings.output_path(task.name, twin, t).exists())
            if missing:
                needed[twin] = missing
        if needed:
            pending.append((task, needed))
    return pending


def _write_outputs(outcome: TaskOutcome, settings: RunSettings, written: list[Path]) -> None:
    """Write the outputs of a finished task, each JSON after its figures (a scene interrupted before its JSON is
    recomputed), adding the paths to ``written``."""
    for output in outcome.outputs:
        path = settings.output_path(outcome.task.name, output.twin, output.threshold)
        for name, png in output.figures.items():
            figure = figures_folder(path) / name
            write_bytes_atomic(figure, png)
            written.append(figure)
        write_text_atomic(path, output.text)
        written.append(path)


def _record_failure(outcome: TaskOutcome, failure: TaskFailure) -> None:
    outcome.outputs = []
    outcome.error_type, outcome.message, outcome.trace = failure.error_type, failure.message, failure.trace
    logger.debug("%s failed: %s", outcome.task.source, failure.trace or failure.message)


def _write_failures(report: RunReport) -> None:
    path = report.settings.out_dir / FAILURES_FILE
    failed = report.failed
    if failed:
        entries = [{"scene": o.task.name, "input": o.task.source, "error": o.error_type, "message": o.message,
                    **({"traceback": o.trace} if o.trace else {})} for o in failed]
        write_text_atomic(path, json.dumps(entries, indent=2, ensure_ascii=False) + "\n")
    elif path.exists():
        path.unlink()


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, wanted: bool):
    """A tqdm bar on stderr when ``wanted``, stderr is a terminal and there is work; else a silent stand-in."""
    if not wanted or total == 0 or not sys.stderr.isatty():
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="scene", file=sys.stderr, dynamic_ncols=True)
