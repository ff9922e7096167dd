"""``simcars benchmark convoy`` end to end on a small set (no timing assertions)."""

from __future__ import annotations

import json

import pytest

from simcars.analysis.bench.convoy import ALPHAS, THRESHOLDS, V1_THRESHOLDS, convoy_benchmark
from simcars.analysis.cli import main
from simcars.analysis.evaluation import evaluate, read_scene_links


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("benchmark")
    return out, convoy_benchmark(scenes=2, seed=1, out=out, jobs=2, progress=False, recording_seconds=120.0)


def test_every_method_and_setting_is_scored_on_the_same_scenes(run):
    out, report = run
    settings = {(row["method"], row["threshold"]) for row in report["rows"]}
    for twin in ("asymmetric", "symmetric"):
        assert {(f"SimCARS {twin}", t) for t in THRESHOLDS} <= settings
    for name in ("granger", "pcmci", "timino"):
        assert {(name, alpha) for alpha in ALPHAS} <= settings
    assert ("dynotears", None) in settings and ("random", None) in settings
    for variant in ("reward", "hybrid"):
        assert {(f"SimCARS v1 {variant}", t) for t in V1_THRESHOLDS} <= settings
    assert ("SimCARS v1 agency", None) in settings
    assert all(row["scenes"] == 2 for row in report["rows"])
    assert {row["method"] for row in report["best"]} == {row["method"] for row in report["rows"]}
    # the pooled figures are those of simcars evaluate on the same files
    files = sorted((out / "simcars" / "symmetric" / "0").glob("*.json"))
    assert len(files) == 2
    pooled = evaluate([read_scene_links(path) for path in files]).counts
    row = next(r for r in report["rows"] if r["method"] == "SimCARS symmetric" and r["threshold"] == 0.0)
    assert (row["pooled"]["tp"], row["pooled"]["fp"], row["pooled"]["fn"]) == (pooled.tp, pooled.fp, pooled.fn)
    directed = evaluate([read_scene_links(path) for path in files])
    assert (row["directed"]["tp"], row["directed"]["fp"], row["directed"]["reversed_only"]) == (
        directed.directed.tp, directed.directed.fp, directed.reversed_only)
    assert all({"precision", "recall", "f1", "reversed_only"} <= set(r["directed"]) for r in report["rows"])
    v1 = sorted((out / "simcars_v1" / "0.5").glob("*.json"))
    hybrid = evaluate([read_scene_links(path, "hybrid_causal_links") for path in v1]).counts
    row = next(r for r in report["rows"] if r["method"] == "SimCARS v1 hybrid" and r["threshold"] == 0.5)
    assert len(v1) == 2 and (row["pooled"]["tp"], row["pooled"]["fp"]) == (hybrid.tp, hybrid.fp)
    assert row["seconds_per_scene"] > 0
    baseline = json.loads(next((out / "baselines" / "dynotears").glob("*.json")).read_text())
    assert {"causal_links", "edges", "variables", "time_elapsed_in_microseconds"} <= set(baseline)


def test_report_files_and_a_rerun_reuses_everything(run):
    out, report = run
    table = (out / "report.md").read_text()
    assert "| method | best setting |" in table and "SimCARS symmetric" in table and "pcmci" in table
    assert "| dir. P | dir. R | dir. F1 | rev. only |" in table
    for figure in ("f1.png", "roc.png"):
        assert (out / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    outputs = sorted(p for p in out.rglob("*.json") if p.name != "report.json")
    stamps = {p: p.stat().st_mtime_ns for p in outputs}
    again = convoy_benchmark(scenes=2, seed=1, out=out, jobs=1, progress=False, recording_seconds=120.0)
    assert {p: p.stat().st_mtime_ns for p in outputs} == stamps
    assert [r["pooled"] for r in again["rows"]] == [r["pooled"] for r in report["rows"]]


@pytest.mark.parametrize("argv, message", [
    (["--scenes", "0"], "--scenes must be at least 1"),
    (["--jobs", "-1"], "--jobs must be >= 0"),
    (["--recording-seconds", "0"], "--recording-seconds must be positive"),
])
def test_bad_options(tmp_path, capsys, argv, message):
    assert main(["benchmark", "convoy", "--out", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err
