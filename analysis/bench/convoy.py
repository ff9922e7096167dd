"""``simcars benchmark convoy``: SimCARS against causal-discovery baselines on the same synthetic convoy scenes.

1. Data: highD recordings of 10 minutes from ``simcars generate`` (seeds seed, seed + 1, …; recording ids 1, 2, …)
   until the published convoy extraction (``simcars scenes``) yields ``scenes`` scenes; the first ``scenes`` (in
   recording and extraction order) are used, with their trimmed recordings and baseline series (``a``, ``v``).
2. SimCARS: ``simcars analyse`` on every scene, both twin forms, λ_a ∈ THRESHOLDS (one run of the twin worlds);
   SimCARS v1 (``simcars analyse --method v1``, its own kinematic simulator) at every λ of V1_THRESHOLDS (one run),
   scored per variant: reward and hybrid at every λ, agency (independent of λ) once.
3. Baselines (``simcars.analysis.baselines``): each on the variable of the published runs, max lag 25 frames, at
   every α of ALPHAS (the α-free ones once); their edges between agents become per-scene result files in the
   published schema, so both methods go through the same evaluators.
4. Scoring: the pooled evaluator of ``simcars evaluate`` (clean counting; the SimCARS paper's protocol) for every
   method, and the per-scene "adjacent" baseline protocol (docs/datasets.md, "Baselines": macro means) for every method;
   the best threshold of each method by pooled F1.
5. Report in ``OUT``: ``report.md`` (table: method, best threshold, precision, recall, fallout, F1, seconds per
   scene, under both evaluators), ``report.json``, ``f1.png`` (the bar chart of the paper's Fig. 5), ``roc.png``
   (fallout vs recall over the thresholds), and the raw per-scene outputs in ``simcars/`` and ``baselines/``. Every
   row also has the directed counts (head → tail only) and the scenes found only reversed.

Files already present are reused (the run resumes), as everywhere in SimCARS.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from pathlib import Path

from simcars.analysis.v1.config import THRESHOLDS_2023
from simcars.replay import ConfigError, write_text_atomic

log = logging.getLogger(__name__)

__all__ = ["THRESHOLDS", "V1_THRESHOLDS", "ALPHAS", "convoy_data", "convoy_benchmark", "format_report"]

#: λ_a of the SimCARS sweep.
THRESHOLDS = tuple(round(0.1 * k, 1) for k in range(11))
#: λ of the SimCARS v1 sweep: the 2023 paper's grid (which holds the 2025 re-run's 0.1 … 1.0).
V1_THRESHOLDS = THRESHOLDS_2023
#: Significance levels of the baselines that have one.
ALPHAS = (0.01, 0.05, 0.1)
#: Seconds of each generated recording.
RECORDING_SECONDS = 600.0
#: Max lag (frames) of the baselines (25 frames = 1 s).
MAX_LAG = 25


def convoy_data(scenes: int, seed: int, out: str | Path, recording_seconds: float = RECORDING_SECONDS) -> list[Path]:
    """Meta JSON paths of the first ``scenes`` convoy scenes of generated recordings (module docstring, step 1),
    generating recordings into ``out/recordings/NN`` (with ``scenes.json``: the stems of their scenes) and scenes
    into ``out/scenes`` as far as needed."""
    from simcars.replay import extract_directory
    from simcars.replay.synthetic import generate, write_generated

    if scenes < 1:
        raise ConfigError(f"--scenes must be at least 1, got {scenes}")
    out = Path(out)
    scene_dir = out / "scenes"
    found: list[Path] = []
    number = 0
    while len(found) < scenes:
        number += 1
        if number > 50:
            raise ConfigError(f"50 recordings gave only {len(found)} convoy scenes; ask for fewer")
        recording_dir = out / "recordings" / f"{number:02d}"
        if not (recording_dir / f"{number:02d}_tracks.csv").exists():
            generated = generate("highd", seconds=recording_seconds, seed=seed + number - 1)
            write_generated(generated, recording_dir, recording_id=number)
        index = recording_dir / "scenes.json"                          # its scenes' stems, once extracted
        if index.exists():
            stems = json.loads(index.read_text(encoding="utf-8"))
        else:
            stems = [scene.stem for scene in extract_directory(recording_dir, scene_dir, None, ["a", "v"])]
            write_text_atomic(index, json.dumps(stems) + "\n")
        found.extend(scene_dir / f"{stem}.json" for stem in stems)
        log.info("recording %d: %d scenes (%d in all)", number, len(stems), len(found))
    return found[:scenes]


def _require_extra() -> None:
    """ConfigError naming the ``benchmark`` extra when a library of the baselines or the figures is missing."""
    import importlib.util

    missing = [name for name in ("scipy", "statsmodels", "tigramite", "joblib", "matplotlib")
               if importlib.util.find_spec(name) is None]
    if missing:
        raise ConfigError(f"simcars benchmark needs {', '.join(missing)}: pip install 'simcars[benchmark]'")


def _simcars_settings(out: Path, jobs: int = 1, progress: bool = False):
    from simcars.analysis.config import TWIN_FORMS
    from simcars.analysis.runner import RunSettings

    return RunSettings(out / "simcars", THRESHOLDS, TWIN_FORMS, jobs, progress=progress)


def _v1_settings(out: Path, jobs: int = 1, progress: bool = False):
    from simcars.analysis.runner import RunSettings
    from simcars.analysis.v1 import ENGINE_TWINS

    return RunSettings(out / "simcars_v1", V1_THRESHOLDS, ENGINE_TWINS, jobs, progress=progress)


def _simcars(meta_paths: Sequence[Path], settings, analyse, name: str) -> None:
    """``name`` (SimCARS or SimCARS v1: ``analyse``) on every scene, as ``settings`` say."""
    from simcars.analysis import runner

    report = runner.run(runner.scene_tasks(meta_paths), settings, analyse)
    if report.failed:
        raise ConfigError(f"{len(report.failed)} scenes failed in the {name} run; see "
                          f"{settings.out_dir / 'failures.json'}")


def _baselines(meta_paths: Sequence[Path], out: Path, seed: int, jobs: int) -> None:
    """Every baseline on every scene at every α it takes (module docstring, step 3), over ``jobs`` processes;
    existing results are kept."""
    from concurrent.futures import ProcessPoolExecutor

    from simcars.analysis.baselines import BASELINES

    work = [(name, alpha, meta_path, out / "baselines" / _method_label(name, alpha) / meta_path.name,
             seed * len(meta_paths) + k)                          # a seed per scene: the random graphs differ
            for name in BASELINES for alpha in ((None,) if name in ALPHA_FREE else ALPHAS)
            for k, meta_path in enumerate(meta_paths)]
    work = [item for item in work if not item[3].exists()]
    if jobs == 1 or not work:
        for item in work:
            _baseline_scene(*item)
        return
    with ProcessPoolExecutor(jobs) as pool:
        list(pool.map(_baseline_scene, *zip(*work)))


def _baseline_scene(name: str, alpha: float | None, meta_path: Path, target: Path, seed: int) -> None:
    """One baseline on one scene, its result written to ``target`` in the published schema plus the edges."""
    from simcars.analysis.baselines import BASELINES
    from simcars.analysis.baselines.scoring import scene_result
    from simcars.analysis.baselines.series import read_series

    discover, variable = BASELINES[name]
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    data, names = read_series(meta_path.with_suffix(".csv"), variable)
    tic = time.perf_counter()
    try:
        edges = discover(data, names, max_lag=MAX_LAG, alpha=alpha, seed=seed)
    except ValueError as error:                  # the published framework left such scenes empty
        log.warning("%s on %s: %s (no edges)", name, meta_path.name, error)
        edges = []
    result = scene_result(edges, names, meta, time.perf_counter() - tic)
    result.update(method=name, alpha=alpha, variable=variable, edges=[list(edge) for edge in edges],
                  variables=list(names))
    write_text_atomic(target, json.dumps(result, indent=1) + "\n")


#: Baselines without a significance level (run once).
ALPHA_FREE = frozenset({"dynotears", "random"})


def _method_label(name: str, alpha: float | None) -> str:
    return name if alpha is None else f"{name}_alpha_{alpha:g}"


def _score_folder(files: Sequence[Path], method: str, setting: str, threshold: float | None,
                  field: str = "causal_links") -> dict:
    """Both evaluators over one folder of per-scene results (links of ``field``): the pooled clean counts and the
    per-scene adjacent protocol (macro means), plus seconds per scene."""
    from simcars.analysis.baselines.scoring import aggregate, score_scene
    from simcars.analysis.evaluation import evaluate, read_scene_links

    scenes = [read_scene_links(path, field) for path in files]
    evaluation = evaluate(scenes)
    pooled, directed = evaluation.counts, evaluation.directed
    assert directed is not None, "the clean counting (not legacy) has the directed counts"
    adjacent = aggregate([score_scene(*_agent_edges(scene)) for scene in scenes])["adjacent"]
    return {"method": method, "setting": setting, "threshold": threshold, "scenes": len(scenes),
            "pooled": {"tp": pooled.tp, "fp": pooled.fp, "fn": pooled.fn, "tn": pooled.tn,
                       "precision": pooled.precision, "recall": pooled.recall, "fallout": pooled.fallout,
                       "f1": pooled.f1},
            "directed": {"tp": directed.tp, "fp": directed.fp, "fn": directed.fn, "tn": directed.tn,
                         "precision": directed.precision, "recall": directed.recall, "fallout": directed.fallout,
                         "f1": directed.f1, "reversed_only": evaluation.reversed_only},
            "adjacent": {metric: value["mean"] for metric, value in adjacent.items()},
            "seconds_per_scene": sum(s.seconds for s in scenes) / len(scenes)}


def _agent_edges(scene) -> tuple[list[tuple[str, str]], list[str]]:
    """A scene's agent links as edges between the per-agent nodes ``c0`` (head), ``c1`` (tail), ``iK``."""
    node = {scene.head_id: "c0.", scene.tail_id: "c1.",
            **{agent: f"i{k}." for k, agent in enumerate(scene.independent_ids)}}
    edges = [(node[cause], node[effect]) for cause, effect in scene.links if cause in node and effect in node]
    return edges, list(dict.fromkeys(node.values()))


def convoy_benchmark(scenes: int = 100, seed: int = 0, out: str | Path = "benchmark", jobs: int = 1,
                     progress: bool = True, recording_seconds: float = RECORDING_SECONDS) -> dict:
    """Run the benchmark (module docstring) into ``out`` with ``jobs`` processes; returns the report (also
    ``out/report.json``)."""
    from simcars.analysis import runner
    from simcars.analysis.v1 import v1_analysis_function

    _require_extra()
    out = Path(out)
    tic = time.perf_counter()
    meta_paths = convoy_data(scenes, seed, out, recording_seconds)
    generated = time.perf_counter()
    _simcars(meta_paths, _simcars_settings(out, jobs, progress), runner.analyse_with_core, "SimCARS")
    analysed = time.perf_counter()
    _simcars(meta_paths, _v1_settings(out, jobs, progress), v1_analysis_function(), "SimCARS v1")
    analysed_v1 = time.perf_counter()
    _baselines(meta_paths, out, seed, jobs)
    done = time.perf_counter()
    names = [path.name for path in meta_paths]
    rows = []
    settings = _simcars_settings(out)
    for twin in settings.twins:
        for threshold in settings.thresholds:
            rows.append(_score_folder([settings.output_path(path.stem, twin, threshold) for path in meta_paths],
                                      f"SimCARS {twin}", f"λ_a = {threshold:g}", threshold))
    rows += _v1_rows(meta_paths, out)
    for folder in sorted((out / "baselines").iterdir()):
        method, _, alpha = folder.name.partition("_alpha_")
        rows.append(_score_folder([folder / n for n in names], method, f"α = {alpha}" if alpha else "",
                                  float(alpha) if alpha else None))
    report = {"scenes": len(meta_paths), "seed": seed, "rows": rows, "best": _best(rows),
              "wall_seconds": {"data": generated - tic, "simcars": analysed - generated,
                               "simcars_v1": analysed_v1 - analysed, "baselines": done - analysed_v1,
                               "total": done - tic}}
    write_text_atomic(out / "report.json", json.dumps(report, indent=1) + "\n")
    write_text_atomic(out / "report.md", format_report(report))
    _figures(report, out)
    return report


def _v1_rows(meta_paths: Sequence[Path], out: Path) -> list[dict]:
    """Rows of SimCARS v1: reward and hybrid at every λ, agency once (it does not depend on λ)."""
    from simcars.analysis.v1 import LINK_FIELDS

    settings = _v1_settings(out)
    twin = settings.twins[0]
    rows = []
    for variant, field in LINK_FIELDS.items():
        sweep = V1_THRESHOLDS[:1] if variant == "agency" else V1_THRESHOLDS     # agency: the same links at every λ
        for threshold in sweep:
            files = [settings.output_path(path.stem, twin, threshold) for path in meta_paths]
            setting, value = ("any λ", None) if variant == "agency" else (f"λ = {threshold:g}", threshold)
            rows.append(_score_folder(files, f"SimCARS v1 {variant}", setting, value, field))
    return rows


def _best(rows: list[dict]) -> list[dict]:
    """Per method the row of the best pooled F1 (the first of equal ones)."""
    best: dict[str, dict] = {}
    for row in rows:
        if row["method"] not in best or row["pooled"]["f1"] > best[row["method"]]["pooled"]["f1"]:
            best[row["method"]] = row
    return list(best.values())


def format_report(report: dict) -> str:
    """The markdown report: the best setting of every method under both evaluators, then every row."""
    lines = [f"# Convoy benchmark: {report['scenes']} synthetic highD scenes (seed {report['seed']})", "",
             "Best setting per method by pooled F1. Pooled: the SimCARS paper's evaluator (clean counting over "
             "all scenes, a link counts in either direction); directed: only head → tail is true, and 'rev. only' "
             "counts the scenes whose truth link was found only reversed (tail → head); adjacent: the baselines' "
             "per-scene protocol (macro means).", "",
             "| method | best setting | precision | recall | fallout | F1 | dir. P | dir. R | dir. F1 | rev. only "
             "| adjacent P | adjacent R | adjacent F1 | s per scene |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in sorted(report["best"], key=lambda r: -r["pooled"]["f1"]):
        p, d, a = row["pooled"], row["directed"], row["adjacent"]
        lines.append(f"| {row['method']} | {row['setting']} | {p['precision']:.3f} | {p['recall']:.3f} | "
                     f"{p['fallout']:.4f} | {p['f1']:.3f} | {d['precision']:.3f} | {d['recall']:.3f} | "
                     f"{d['f1']:.3f} | {d['reversed_only']} | {a['precision']:.3f} | {a['recall']:.3f} | "
                     f"{a['f1']:.3f} | {row['seconds_per_scene']:.2f} |")
    lines += ["", "## Every setting", "",
              "| method | setting | TP | FP | FN | TN | precision | recall | fallout | F1 | dir. F1 | rev. only |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in report["rows"]:
        p, d = row["pooled"], row["directed"]
        lines.append(f"| {row['method']} | {row['setting']} | {p['tp']} | {p['fp']} | {p['fn']} | {p['tn']} | "
                     f"{p['precision']:.3f} | {p['recall']:.3f} | {p['fallout']:.4f} | {p['f1']:.3f} | "
                     f"{d['f1']:.3f} | {d['reversed_only']} |")
    wall = report["wall_seconds"]
    lines += ["", f"Wall time: data {wall['data']:.0f} s, SimCARS {wall['simcars']:.0f} s, SimCARS v1 "
                  f"{wall['simcars_v1']:.0f} s, baselines {wall['baselines']:.0f} s, total {wall['total']:.0f} s."]
    return "\n".join(lines) + "\n"


def _figures(report: dict, out: Path) -> None:
    """``f1.png``: pooled F1 of every method's best setting (the paper's Fig. 5 bars); ``roc.png``: fallout vs
    recall of every setting, one line per method."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    best = sorted(report["best"], key=lambda r: -r["pooled"]["f1"])
    figure, axes = plt.subplots(figsize=(7, 3.5))
    place = np.arange(len(best))
    axes.bar(place - 0.2, [r["pooled"]["f1"] for r in best], 0.4, color="tab:blue", label="either direction")
    axes.bar(place + 0.2, [r["directed"]["f1"] for r in best], 0.4, color="tab:orange", label="directed")
    axes.set_xticks(place, [r["method"] for r in best])
    axes.set_ylabel("F1 (pooled, best setting)")
    axes.set_ylim(0, 1)
    axes.legend(fontsize="small")
    plt.setp(axes.get_xticklabels(), rotation=20, ha="right")
    figure.tight_layout()
    figure.savefig(out / "f1.png", dpi=120)
    plt.close(figure)
    figure, axes = plt.subplots(figsize=(5, 4.5))
    for method in dict.fromkeys(r["method"] for r in report["rows"]):
        points = sorted((r["pooled"]["fallout"], r["pooled"]["recall"]) for r in report["rows"]
                        if r["method"] == method)
        axes.plot(*zip(*points), marker="o", label=method)
    axes.set_xlabel("fallout (pooled)")
    axes.set_ylabel("recall (pooled)")
    axes.legend(fontsize="small")
    figure.tight_layout()
    figure.savefig(out / "roc.png", dpi=120)
    plt.close(figure)
