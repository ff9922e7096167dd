"""``simcars analyse``: the scene runner (resumable, failure isolation, atomic outputs, jobs) with a stand-in
analysis, bad inputs, and an end-to-end run of the real analysis on built-in scenes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from reference_data import REFERENCE

from simcars.analysis import runner
from simcars.analysis.cli import main
from simcars.analysis.runner import AnalysisRequest, RunSettings, ThresholdResult, run, scene_tasks, window_task
from simcars.replay import ConfigError, SceneError
from simcars.replay.builtin import builtin_dir, builtin_scenes_dir

BUILTIN_METAS = sorted(builtin_scenes_dir().glob("scene-*.json"))
SOME = [str(p) for p in BUILTIN_METAS[:3]]
CALLS: list[tuple[str, str, tuple[float, ...]]] = []  # (scene, twin, thresholds) of in-process fake runs


def fake_analysis(request: AnalysisRequest) -> list[ThresholdResult]:
    """A deterministic stand-in for the analysis core: head → tail below λ = 0.5, and one FP below 0.1."""
    meta = request.meta or {"scene_id": request.recording.meta.recording_id}
    ids = request.agent_ids or sorted(request.recording.tracks)
    head, tail, other = ids[0], ids[1], ids[-1]
    CALLS.append((str(meta.get("convoy_head_id", head)), request.twin, request.thresholds))
    results = []
    for threshold in request.thresholds:
        links = {str(head): [tail]} if threshold < 0.5 else {}
        if threshold < 0.1:
            links[str(other)] = [head]
        sentences = tuple(f"vehicle {c} caused vehicle {e} ({request.twin})" for c, es in links.items() for e in es)
        results.append(ThresholdResult({**meta, "causal_links": links, "time_elapsed_in_microseconds": 1234},
                                       sentences))
    return results


def failing_on_one_scene(request: AnalysisRequest) -> list[ThresholdResult]:
    """Fails on the scene whose head is the first built-in scene's head; the stand-in elsewhere."""
    first_head = json.loads(BUILTIN_METAS[0].read_text())["convoy_head_id"]
    if request.meta and request.meta["convoy_head_id"] == first_head:
        raise RuntimeError("the twin worlds diverged")
    return fake_analysis(request)


@pytest.fixture
def fake_core(monkeypatch):
    CALLS.clear()
    monkeypatch.setattr(runner, "analyse_with_core", fake_analysis)
    return CALLS


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_outputs_are_the_published_schema_plus_extras(tmp_path, fake_core, capsys):
    assert main(["analyse", "--scenes", *SOME, "--out", str(tmp_path), "--threshold", "0.3"]) == 0
    assert "analysed 3 scenes" in capsys.readouterr().out
    for meta_path in SOME:
        meta = json.loads(Path(meta_path).read_text())
        document = json.loads((tmp_path / Path(meta_path).name).read_text())
        assert {k: document[k] for k in meta} == meta
        assert document["causal_links"] == {str(meta["convoy_head_id"]): [meta["convoy_tail_id"]]}
        assert document["threshold"] == 0.3 and document["twin"] == "asymmetric"
        assert document["explanations"] and "time_elapsed_in_microseconds" in document
    assert not list(tmp_path.glob(".*.tmp")) and not (tmp_path / "failures.json").exists()


def test_rerun_skips_finished_scenes_and_force_recomputes(tmp_path):
    settings = RunSettings(tmp_path, (0.3,))
    tasks = scene_tasks(SOME)
    first = run(tasks, settings, fake_analysis)
    assert len(first.written) == 3 and not first.skipped
    before = {p: p.stat().st_mtime_ns for p in first.written}
    second = run(tasks, settings, fake_analysis)
    assert len(second.skipped) == 3 and second.written == []
    assert {p: p.stat().st_mtime_ns for p in first.written} == before
    first.written[1].unlink()
    third = run(tasks, settings, fake_analysis)
    assert third.written == [first.written[1]] and len(third.skipped) == 2
    forced = run(tasks, RunSettings(tmp_path, (0.3,), force=True), fake_analysis)
    assert len(forced.written) == 3 and not forced.skipped


def test_a_failing_scene_is_reported_and_the_others_continue(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(runner, "analyse_with_core", failing_on_one_scene)
    assert main(["analyse", "--scenes", *SOME, "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    failed_stem = BUILTIN_METAS[0].stem
    assert f"scene {failed_stem}" in err and "RuntimeError: the twin worlds diverged" in err
    assert "1 of 3 scenes failed" in err
    failures = json.loads((tmp_path / "failures.json").read_text())
    assert [f["scene"] for f in failures] == [failed_stem] and failures[0]["error"] == "RuntimeError"
    assert "traceback" in failures[0]
    assert sorted(p.stem for p in tmp_path.glob("scene-*.json")) == sorted(Path(p).stem for p in SOME[1:])
    # fixed: the rerun analyses only the failed scene and clears failures.json
    monkeypatch.setattr(runner, "analyse_with_core", fake_analysis)
    CALLS.clear()
    assert main(["analyse", "--scenes", *SOME, "--out", str(tmp_path), "--quiet"]) == 0
    assert len(CALLS) == 1 and not (tmp_path / "failures.json").exists()
    assert capsys.readouterr().out == ""


def test_a_failing_scene_in_a_worker_process_does_not_stop_the_others(tmp_path):
    report = run(scene_tasks(SOME), RunSettings(tmp_path, (0.0,), jobs=2), failing_on_one_scene)
    assert [o.failed for o in report.outcomes] == [True, False, False]
    assert len(report.written) == 2


def test_two_jobs_write_byte_identical_outputs_to_one(tmp_path):
    tasks = scene_tasks([str(p) for p in BUILTIN_METAS[:4]])
    serial = run(tasks, RunSettings(tmp_path / "one", (0.0, 0.3), ("asymmetric", "symmetric"), jobs=1),
                 fake_analysis)
    parallel = run(tasks, RunSettings(tmp_path / "two", (0.0, 0.3), ("asymmetric", "symmetric"), jobs=2),
                   fake_analysis)
    assert len(serial.written) == len(parallel.written) == 16
    assert _files(tmp_path / "one") == _files(tmp_path / "two")


def test_several_thresholds_reuse_one_analysis_per_twin_form(tmp_path, fake_core):
    assert main(["analyse", "--scenes", SOME[0], "--out", str(tmp_path), "--threshold", "0.5", "0", "0.05",
                 "--twin", "both"]) == 0
    assert sorted(c[1:] for c in fake_core) == [("asymmetric", (0.0, 0.05, 0.5)), ("symmetric", (0.0, 0.05, 0.5))]
    stem = Path(SOME[0]).stem
    for twin in ("asymmetric", "symmetric"):
        for folder, threshold in (("0", 0.0), ("0.05", 0.05), ("0.5", 0.5)):
            document = json.loads((tmp_path / twin / folder / f"{stem}.json").read_text())
            assert document["threshold"] == threshold and document["twin"] == twin
    # the evaluator reads the layout back as a sweep: one group per twin form and threshold
    from simcars.analysis.evaluation import evaluate_paths
    report = evaluate_paths([str(tmp_path / "**" / "*.json")])
    assert [(e.twin, e.threshold) for e in report.evaluations] == [
        (t, x) for t in ("asymmetric", "symmetric") for x in (0.0, 0.05, 0.5)]


def test_window_of_a_full_recording(tmp_path, fake_core, capsys):
    directory = builtin_dir("highd")
    assert main(["analyse", "--recording", f"{directory}:1", "--start", "100", "--end", "350", "--agents", "1,4",
                 "--out", str(tmp_path)]) == 0
    (output,) = tmp_path.glob("recording-*.json")
    assert output.name == "recording-1-frames-100-350-agents-1_4.json"
    assert json.loads(output.read_text())["causal_links"] == {"1": [4], "4": [1]}
    assert main(["analyse", "--data-dir", str(directory), "--recording-id", "1", "--start", "100", "--end", "350",
                 "--agents", "1,4", "--out", str(tmp_path)]) == 0
    assert "skipped 1" in capsys.readouterr().out


def test_demo_prints_explanations_and_an_evaluation_line(tmp_path, fake_core, capsys):
    assert main(["analyse", "--demo", "--out", str(tmp_path), "--threshold", "0.3"]) == 0
    out = capsys.readouterr().out
    assert out.count(" caused ") == len(BUILTIN_METAS)
    assert f"{len(BUILTIN_METAS)} scenes" in out and "precision 1.000, recall 1.000" in out
    assert len(list(tmp_path.glob("scene-*.json"))) == len(BUILTIN_METAS)


def test_demo_without_out_uses_a_temporary_folder(fake_core, capsys):
    assert main(["analyse", "--demo", "--quiet"]) == 0
    assert "evaluation" in capsys.readouterr().out


def _copy_scene(meta: Path, target: Path, **changes) -> Path:
    """A copy of a built-in scene in ``target`` with meta ``changes``, its trimmed files renamed to match."""
    target.mkdir(parents=True, exist_ok=True)
    data = json.loads(meta.read_text())
    data.update(changes)
    stem = (f"scene-{data['scene_id']}-{data['convoy_tail_id']}_follows_{data['convoy_head_id']}-"
            f"{len(data['independent_ids'])}_independent")
    for part in meta.parent.glob(f"{meta.stem}-*"):
        shutil.copy(part, target / part.name.replace(meta.stem, stem))
    path = target / f"{stem}.json"
    path.write_text(json.dumps(data))
    return path


def _with_absent_independent(folder: Path) -> Path:
    independents = json.loads(BUILTIN_METAS[0].read_text())["independent_ids"]
    return _copy_scene(BUILTIN_METAS[0], folder, independent_ids=[*independents[:-1], 99999])


@pytest.mark.parametrize("make_argv, message", [
    (lambda d: ["--scenes", str(_with_absent_independent(d)), "--out", str(d / "o")],
     "names tracks [99999]"),
    (lambda d: ["--recording", f"{builtin_dir('highd')}:1", "--start", "500", "--end", "100", "--out", str(d)],
     "empty window"),
    (lambda d: ["--recording", f"{builtin_dir('highd')}:1", "--agents", "99999", "--out", str(d)],
     "agents [99999] are not recorded"),
    (lambda d: ["--scenes", str(_bad_json(d)), "--out", str(d / "o")], "not valid JSON"),
    (lambda d: ["--scenes", SOME[0], "--threshold", "-0.1", "--out", str(d)], "--threshold must be"),
    (lambda d: ["--scenes", str(d / "nothing-*.json"), "--out", str(d)], "matches no scene meta"),
    (lambda d: ["--demo", "--scenes", SOME[0]], "exactly one of"),
    (lambda d: ["--scenes", SOME[0]], "--out DIR is required"),
    (lambda d: ["--scenes", SOME[0], "--out", str(d), "--map", str(d / "x.osm")], "--map is for"),
    (lambda d: ["--scenes", SOME[0], "--out", str(d), "--start", "3"], "only apply to a recording window"),
    (lambda d: ["--recording", "no-colon", "--out", str(d)], "DIR:ID"),
    (lambda d: ["--recording", f"{builtin_dir('highd')}:1", "--agents", "a,b", "--out", str(d)], "comma list"),
    (lambda d: ["--scenes", SOME[0], "--out", str(d), "--jobs", "-1"], "--jobs"),
    (lambda d: ["--demo", "--map", str(d / "x.osm")], "do not apply"),
])
def test_bad_input_is_one_error_line_and_status_2(tmp_path, capsys, fake_core, make_argv, message):
    assert main(["analyse", *make_argv(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("simcars: error:") and message in err and len(err.strip().splitlines()) == 1
    assert fake_core == []  # nothing was analysed


def _bad_json(folder: Path) -> Path:
    path = folder / "scene-1-2_follows_1-1_independent.json"
    path.write_text("{\"scene_id\": 1,")
    return path


def test_scene_tasks_and_window_task_validate_like_the_cli(tmp_path):
    with pytest.raises(SceneError, match="names tracks"):
        scene_tasks([_copy_scene(BUILTIN_METAS[0], tmp_path, convoy_head_id=424242)])
    with pytest.raises(ConfigError, match="same scene"):
        scene_tasks([BUILTIN_METAS[0], _copy_scene(BUILTIN_METAS[0], tmp_path / "copy")])
    with pytest.raises(SceneError, match="empty window"):
        window_task(builtin_dir("highd"), "1", 10, 5)
    with pytest.raises(ConfigError, match="threshold"):
        RunSettings(tmp_path, (float("nan"),))


def test_progress_stays_quiet_off_a_terminal(tmp_path, fake_core, capsys):
    assert main(["analyse", "--scenes", SOME[0], "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().err == ""


def test_end_to_end_real_analysis_on_a_builtin_scene(tmp_path, capsys):
    """The real core on one built-in scene (≈ 7 s): published schema, explanations, and two thresholds from one
    run of the twin worlds give exactly the file of a run at that threshold alone."""
    from simcars.analysis.graph import PUBLISHED_KEYS

    scene = builtin_scenes_dir() / "scene-1-198_follows_195-5_independent.json"
    swept, single = tmp_path / "swept", tmp_path / "single"
    assert main(["analyse", "--scenes", str(scene), "--threshold", "0", "0.45", "--no-time", "--out", str(swept)]) == 0
    assert main(["analyse", "--scenes", str(scene), "--threshold", "0.45", "--no-time", "--out", str(single)]) == 0
    capsys.readouterr()
    assert (swept / "0.45" / scene.name).read_bytes() == (single / scene.name).read_bytes()
    meta = json.loads(scene.read_text())
    for folder, threshold in (("0", 0.0), ("0.45", 0.45)):
        document = json.loads((swept / folder / scene.name).read_text())
        assert tuple(document)[:len(PUBLISHED_KEYS)] == PUBLISHED_KEYS
        assert {k: document[k] for k in meta} == meta and document["time_elapsed_in_microseconds"] == 0
        assert document["threshold"] == threshold and document["twin"] == "asymmetric"
        assert len(document["explanations"]) == len(document["links"])
        assert all(link["impact"] > threshold for link in document["links"])
        linked = sorted((p["cause_id"], p["effect_id"]) for p in document["pairs"] if p["linked"])
        assert linked == sorted((link["cause_id"], link["effect_id"]) for link in document["links"])
    low = json.loads((swept / "0" / scene.name).read_text())
    high = json.loads((swept / "0.45" / scene.name).read_text())
    assert len(high["links"]) < len(low["links"])  # this scene has links with impacts on both sides of 0.45
    assert main(["evaluate", str(swept)]) == 2  # a folder of folders holds no result file itself
    assert main(["evaluate", str(swept / "0"), str(swept / "0.45")]) == 0
    assert "λ=0.45" in capsys.readouterr().out


def test_progress_bar_only_on_a_terminal_and_not_when_quiet(monkeypatch):
    import sys

    from simcars.analysis.runner.running import _NoBar, _progress_bar

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    bar = _progress_bar(3, wanted=True)
    assert not isinstance(bar, _NoBar)
    bar.close()
    assert isinstance(_progress_bar(3, wanted=False), _NoBar)  # --quiet
    assert isinstance(_progress_bar(0, wanted=True), _NoBar)   # nothing to do
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert isinstance(_progress_bar(3, wanted=True), _NoBar)


def test_runner_twin_forms_and_defaults_are_the_cores():
    from simcars.analysis.discovery import AnalysisConfig
    from simcars.analysis.twins import TWIN_FORMS

    assert AnalysisConfig().twin in TWIN_FORMS and AnalysisConfig().threshold == 0.0


def test_a_split_window_writes_one_file_per_part(tmp_path, capsys):
    out = tmp_path / "parts"
    reference = REFERENCE / "synthetic_scene"
    assert main(["analyse", "--recording", f"{reference}:scene-1-2_follows_1-2_independent", "--split", "10",
                 "--no-time", "--quiet", "--out", str(out)]) == 0
    names = sorted(path.name for path in out.glob("recording-*.json"))
    assert len(names) >= 2 and all("-affected-" in name for name in names)
    assert main(["analyse", "--scenes", str(sorted(builtin_scenes_dir().glob("scene-*.json"))[0]), "--split", "5",
                 "--out", str(tmp_path / "x")]) == 2
    assert "--split only apply to a recording window" in capsys.readouterr().err
