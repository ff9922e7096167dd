"""The runner's types: a task, the analysis request and result, run settings, outcomes and the report."""

from __future__ import annotations

import json
import math
import traceback
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from simcars.replay import ConfigError, Recording, SimCARSError

from ..config import TWIN_FORMS, AnalysisConfig

FAILURES_FILE = "failures.json"


RUN_FILE = "simcars-run.json"


ENGINES = ("local", "ray")


@dataclass(frozen=True)
class SceneTask:
    """One unit of work, picklable: a convoy scene or a window of a recording.

    Scene: ``meta_path`` (and ``trimmed_dir``, default the meta's folder). Window: ``recording_dir`` and
    ``recording`` (id or prefix), frames ``first_frame..last_frame`` (inclusive) and optionally ``agent_ids``;
    ``affected_frames`` limits the affected actions to those starting in these frames (one part of a split window).
    ``dataset`` is ``highd`` or an inD-family name (``None``: the reader infers it); ``map_path`` a lanelet2 map.
    """

    name: str
    source: str
    dataset: str | None = "highd"
    map_path: str | None = None
    meta_path: str | None = None
    trimmed_dir: str | None = None
    recording_dir: str | None = None
    recording: str | None = None
    first_frame: int | None = None
    last_frame: int | None = None
    agent_ids: tuple[int, ...] | None = None
    affected_frames: tuple[int, int] | None = None

    @property
    def is_scene(self) -> bool:
        return self.meta_path is not None

    @property
    def frames(self) -> tuple[int, int]:
        """(first, last) frame of a window task; ConfigError for a task without them (a scene)."""
        if self.first_frame is None or self.last_frame is None:
            raise ConfigError(f"task {self.name or self.source} is not a window of frames")
        return self.first_frame, self.last_frame


@dataclass(frozen=True)
class AnalysisRequest:
    """What the analysis function receives: the loaded recording and what to analyse of it.

    ``meta`` is the scene's published meta object (``scene_id``, ``convoy_head_id``, ``convoy_tail_id``,
    ``independent_ids``) for a scene, None for a window; ``window`` is (first, last) frame for a window.
    ``thresholds`` (λ_a ≥ 0, ascending) are all to be answered from one run of the twin worlds.
    ``include_time`` False: write ``time_elapsed_in_microseconds`` = 0 and no time breakdown (reproducible files).
    ``config``: every option of the analysis (SimCARS v2's; a function of another method may ignore it), whose
    ``twin`` and ``threshold`` give way to the request's ``twin`` and ``thresholds``.
    """

    recording: Recording
    agent_ids: tuple[int, ...] | None
    meta: dict | None
    window: tuple[int, int] | None
    twin: str
    thresholds: tuple[float, ...]
    include_time: bool = True
    affected_frames: tuple[int, int] | None = None
    config: AnalysisConfig = field(default_factory=AnalysisConfig)


@dataclass(frozen=True)
class ThresholdResult:
    """The output of one threshold: the JSON object, one explanation sentence per link, and optionally the exact
    text to write (the core's own serialisation); without ``text`` the runner serialises ``document``, adding
    ``threshold``, ``twin`` and ``explanations`` where it lacks them. ``figures``: file name → PNG bytes, written
    into ``figures_folder`` of the JSON."""

    document: dict
    explanations: tuple[str, ...] = ()
    text: str | None = None
    figures: dict[str, bytes] = field(default_factory=dict)


#: ``analyse(request) -> one ThresholdResult per request.thresholds``, in that order. Must be picklable
#: (a module-level function) for ``jobs > 1`` and importable by the Ray workers for the ``ray`` engine.
AnalyseFunction = Callable[[AnalysisRequest], Sequence[ThresholdResult]]


@dataclass(frozen=True)
class RunSettings:
    """Options of one run. ``thresholds`` ascending and unique, ``twins`` a subset of TWIN_FORMS; ``jobs`` worker
    processes (1: in this process) or, for the ``ray`` engine, the most tasks at a time (None: no cap, as many as
    the cluster's CPUs; the local engine takes None as 1); ``progress`` shows a tqdm bar on stderr (only if stderr
    is a terminal); ``include_time`` False writes zero times (see AnalysisRequest); ``engine`` one of ENGINES;
    ``address`` the Ray cluster (``ray.init(address=...)``; None: start a local instance with ``jobs`` CPUs);
    ``made_by(twin, threshold)`` the JSON object of what makes that folder's results (method, every option, version),
    recorded in its ``simcars-run.json`` and compared on a rerun (None: no record); ``config`` the options every
    AnalysisRequest carries (``AnalysisRequest.config``)."""

    out_dir: Path
    thresholds: tuple[float, ...] = (0.0,)
    twins: tuple[str, ...] = ("asymmetric",)
    jobs: int | None = 1
    force: bool = False
    progress: bool = True
    include_time: bool = True
    engine: str = "local"
    address: str | None = None
    made_by: Callable[[str, float], dict] | None = None
    config: AnalysisConfig = field(default_factory=AnalysisConfig)

    def __post_init__(self) -> None:
        thresholds = tuple(float(t) for t in self.thresholds)
        if not thresholds:
            raise ConfigError("give at least one threshold")
        bad = [t for t in thresholds if not math.isfinite(t) or t < 0]
        if bad:
            raise ConfigError(f"--threshold must be a finite number >= 0 (λ_a), got {_threshold_text(bad[0])}")
        object.__setattr__(self, "thresholds", tuple(sorted(set(thresholds))))
        twins = tuple(dict.fromkeys(self.twins))
        unknown = [t for t in twins if t not in TWIN_FORMS]
        if unknown or not twins:
            raise ConfigError(f"--twin must be one of {list(TWIN_FORMS)} or 'both', got {unknown or twins}")
        object.__setattr__(self, "twins", twins)
        if self.engine not in ENGINES:
            raise ConfigError(f"--engine must be one of {list(ENGINES)}, got {self.engine!r}")
        if self.address is not None and self.engine != "ray":
            raise ConfigError("--address only applies to --engine ray")
        if self.jobs is None and self.engine == "local":
            object.__setattr__(self, "jobs", 1)
        if self.jobs is not None and self.jobs < 1:
            raise ConfigError(f"--jobs must be at least 1, got {self.jobs}")
        object.__setattr__(self, "out_dir", Path(self.out_dir))

    def output_path(self, name: str, twin: str, threshold: float) -> Path:
        """Where the result of ``name`` for ``twin`` and ``threshold`` goes (layout in the module docstring)."""
        folder = self.out_dir
        if len(self.twins) > 1:
            folder = folder / twin
        if len(self.thresholds) > 1:
            folder = folder / _threshold_text(threshold)
        return folder / f"{name}.json"

    def output_folders(self) -> list[tuple[str, float, Path]]:
        """(twin, threshold, folder) of every output folder."""
        return [(twin, t, self.output_path("x", twin, t).parent) for twin in self.twins for t in self.thresholds]


def figures_folder(output: Path) -> Path:
    """The folder of the figures of output JSON ``output``: ``<stem>-figures`` beside it."""
    return output.with_name(f"{output.stem}-figures")


def _threshold_text(value: float) -> str:
    """``0``, ``0.3``, ``1e-05``: the folder name of a threshold (parsed back by the evaluator)."""
    return str(int(value)) if math.isfinite(value) and float(value).is_integer() else repr(float(value))


@dataclass(frozen=True)
class TaskOutput:
    """One file to write: twin form, threshold, the JSON text and the explanations; and its figures (PNG bytes)."""

    twin: str
    threshold: float
    text: str
    explanations: tuple[str, ...]
    figures: dict[str, bytes] = field(default_factory=dict)


@dataclass
class TaskOutcome:
    """What became of one task: its outputs (empty if skipped), or its error."""

    task: SceneTask
    outputs: list[TaskOutput] = field(default_factory=list)
    skipped: bool = False
    error_type: str | None = None
    message: str | None = None
    trace: str | None = None

    @property
    def failed(self) -> bool:
        return self.error_type is not None


@dataclass
class RunReport:
    """Outcomes of a run in task order, and the paths written."""

    settings: RunSettings
    outcomes: list[TaskOutcome]
    written: list[Path]

    @property
    def failed(self) -> list[TaskOutcome]:
        return [o for o in self.outcomes if o.failed]

    @property
    def skipped(self) -> list[TaskOutcome]:
        return [o for o in self.outcomes if o.skipped]

    @property
    def analysed(self) -> list[TaskOutcome]:
        return [o for o in self.outcomes if not o.skipped and not o.failed]


@dataclass(frozen=True)
class TaskFailure:
    """Why a task failed, as plain text: made where it failed, so it always pickles back (an exception need not:
    one whose ``__init__`` does not take its ``args`` fails to unpickle and would break a process pool)."""

    error_type: str
    message: str
    trace: str | None = None

    @classmethod
    def of(cls, error: BaseException) -> TaskFailure:
        """Type name and message; the traceback too unless it is a SimCARSError (bad input, said by the message)."""
        trace = None if isinstance(error, SimCARSError) else "".join(traceback.format_exception(error))
        return cls(type(error).__name__, str(error) or repr(error), trace)


Pending = Sequence[tuple[SceneTask, dict[str, tuple[float, ...]]]]


#: What an engine yields as its tasks finish; a generator, so that the runner can close it early.
Results = Generator[tuple[SceneTask, "list[TaskOutput] | TaskFailure"], None, None]


def document_text(document: dict) -> str:
    """Compact JSON text of an output object like the published files (no whitespace, key order kept, numpy
    scalars as numbers)."""
    return json.dumps(document, separators=(",", ":"), ensure_ascii=False, allow_nan=False, default=_plain)


def _plain(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (set, frozenset, tuple)):
        return list(value)
    raise TypeError(f"cannot write a {type(value).__name__} to JSON")


def plural(number: int, noun: str) -> str:
    """``1 scene``, ``2 scenes``."""
    return f"{number} {noun}{'' if number == 1 else 's'}"


def report_line(outcome: TaskOutcome) -> str:
    """The stderr line of a failed task."""
    return f"simcars: scene {outcome.task.name} ({outcome.task.source}) failed: {outcome.error_type}: {outcome.message}"
