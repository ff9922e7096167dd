"""The scene runner behind ``simcars analyse``: many scenes, several thresholds, a process pool or a Ray cluster,
resumable.

A *task* is one convoy scene (meta JSON + trimmed recording) or one window of a full recording. For each task and
twin form the runner loads the recording, runs the analysis **once** and thresholds it at every requested λ_a:
the planned best actions of the twin worlds do not depend on λ_a, only the final link test d_a > λ_a does.

Output layout under ``out_dir``: ``<stem>.json`` for one twin form and one threshold (with figures, the PNGs of its
links in ``<stem>-figures/`` beside it); ``<twin>/`` and/or ``<λ>/`` folders (``0``, ``0.3``) when several are asked
for; ``failures.json`` lists the tasks that failed in the latest run (removed when a run has none). Every file is
written atomically (temporary file + rename) by the parent process, so an interrupted run leaves only complete
files and a rerun skips them (``force`` recomputes).
A failing task is reported and the others continue. The same inputs give byte-identical files whatever the
number of jobs and whatever the engine (only the measured ``time_elapsed_in_microseconds`` of a real analysis
varies between runs).

An *engine* only schedules: it takes the pending tasks and yields each one's outputs (or its error) as it
completes; ``run`` does everything else (skipping, writing, failures, progress). ``local``: in this process for one
job, else a process pool of ``jobs`` workers; ``ray``: Ray tasks on the cluster at ``address`` (default: a Ray
instance this process starts, or the one it is already connected to), at most ``jobs`` at a time. Ray is an
optional dependency, imported only by the ``ray`` engine.

The analysis itself is a parameter (``analyse``, default ``analyse_with_core``), so the runner can be exercised
without the causal-analysis core.
"""

from .core import analyse_with_core
from .protocol import (
    ENGINES,
    FAILURES_FILE,
    RUN_FILE,
    AnalyseFunction,
    AnalysisRequest,
    RunReport,
    RunSettings,
    SceneTask,
    TaskOutcome,
    TaskOutput,
    ThresholdResult,
    document_text,
    figures_folder,
    plural,
    report_line,
)
from .ray_engine import require_ray
from .running import run
from .tasks import load_task, run_task, scene_tasks, split_window, window_task

__all__ = ["AnalyseFunction", "AnalysisRequest", "ENGINES", "FAILURES_FILE", "RUN_FILE", "RunReport", "RunSettings",
           "SceneTask", "TaskOutcome", "TaskOutput", "ThresholdResult", "analyse_with_core", "document_text",
           "figures_folder", "load_task", "plural", "report_line", "require_ray", "run", "run_task", "scene_tasks",
           "split_window", "window_task"]
