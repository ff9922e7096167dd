"""``simcars analyse --engine ray``: the same files as the local engine (byte for byte with ``--no-time``), failures
reported like the local engine's, progress over completed tasks, ``--address`` and ``--jobs`` passed to Ray, a clear
error without the optional ray package, and ray never imported by the local engine."""

from __future__ import annotations

import json
import logging
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest
import ray  # not importorskip: CI installs ray, and a missing ray must fail here

from simcars.analysis.cli import main
from simcars.analysis.runner import RUN_FILE, AnalysisRequest, RunSettings, ThresholdResult, run, running, scene_tasks
from simcars.replay.builtin import builtin_scenes_dir

METAS = sorted(builtin_scenes_dir().glob("scene-*.json"))
TWO = [str(METAS[0]), str(METAS[1])]


@pytest.fixture(scope="module")
def ray_instance():
    """A local Ray instance of 2 CPUs for the module (the engine reuses a connected one and leaves it running)."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    yield ray
    ray.shutdown()


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def raising_analysis(request: AnalysisRequest) -> list[ThresholdResult]:
    """A stand-in core that fails on the first built-in scene and answers the others with one head → tail link."""
    meta = request.meta
    if meta["convoy_head_id"] == json.loads(METAS[0].read_text())["convoy_head_id"]:
        raise RuntimeError("the twin worlds diverged")
    return [ThresholdResult({**meta, "causal_links": {str(meta["convoy_head_id"]): [meta["convoy_tail_id"]]},
                             "time_elapsed_in_microseconds": 0}) for _ in request.thresholds]


def linkless_analysis(request: AnalysisRequest) -> list[ThresholdResult]:
    """A stand-in core that finds no link."""
    meta = request.meta
    return [ThresholdResult({**meta, "causal_links": {}, "time_elapsed_in_microseconds": 0})
            for _ in request.thresholds]


def test_ray_engine_writes_the_local_engines_files(tmp_path, ray_instance, capsys):
    """The real analysis of two built-in scenes: the same files, byte for byte; a rerun skips them."""
    ray_out, local_out = tmp_path / "A", tmp_path / "B"
    assert main(["analyse", "--scenes", *TWO, "--no-time", "--engine", "ray", "--jobs", "2",
                 "--out", str(ray_out)]) == 0
    assert main(["analyse", "--scenes", *TWO, "--no-time", "--engine", "local", "--out", str(local_out)]) == 0
    assert "analysed 2 scenes" in capsys.readouterr().out
    files = _files(ray_out)
    assert sorted(files) == sorted([*(Path(p).name for p in TWO), RUN_FILE])
    assert files == _files(local_out)
    assert main(["analyse", "--scenes", *TWO, "--no-time", "--engine", "ray", "--out", str(ray_out)]) == 0
    assert "analysed 0 scenes, skipped 2" in capsys.readouterr().out
    assert ray.is_initialized()  # the engine leaves a Ray instance it did not start running


def test_address_connects_to_a_running_cluster(tmp_path, ray_instance):
    """Another process given --address runs its scenes on this module's Ray instance, which keeps running."""
    address = ray.get_runtime_context().gcs_address
    out = tmp_path / "C"
    subprocess.run([sys.executable, "-m", "simcars.analysis.cli", "analyse", "--scenes", TWO[0], "--no-time",
                    "--engine", "ray", "--address", address, "--quiet", "--out", str(out)], check=True)
    assert main(["analyse", "--scenes", TWO[0], "--no-time", "--quiet", "--out", str(tmp_path / "D")]) == 0
    assert _files(out) == _files(tmp_path / "D") and sorted(_files(out)) == [Path(TWO[0]).name, RUN_FILE]
    assert ray.cluster_resources().get("CPU") == 2


def _broken_copy(folder: Path) -> list[str]:
    """TWO copied into ``folder``, the first with a tracks file that is not gzip: its task passes the up-front
    checks and fails when the worker loads it, with a RecordingFormatError (whose pickling is not trivial)."""
    folder.mkdir()
    for meta in map(Path, TWO):
        for path in meta.parent.glob(meta.stem + "*"):
            shutil.copy(path, folder / path.name)
    next(folder.glob(Path(TWO[0]).stem + "-tracks.csv*")).write_bytes(b"no")
    return [str(folder / Path(p).name) for p in TWO]


def test_a_failing_scene_on_ray_is_reported_like_locally(tmp_path, ray_instance, capsys):
    """The broken scene fails in its Ray worker with the error the local engine gives (the same failures.json,
    byte for byte); the other scene's file is written all the same."""
    metas = _broken_copy(tmp_path / "scenes")
    ray_out, local_out = tmp_path / "A", tmp_path / "B"
    assert main(["analyse", "--scenes", *metas, "--no-time", "--engine", "ray", "--out", str(ray_out)]) == 1
    err = capsys.readouterr().err
    assert f"scene {Path(TWO[0]).stem}" in err and "failed: RecordingFormatError" in err
    assert "1 of 2 scenes failed" in err
    assert main(["analyse", "--scenes", *metas, "--no-time", "--engine", "local", "--out", str(local_out)]) == 1
    capsys.readouterr()
    failures = json.loads((ray_out / "failures.json").read_text())
    assert [(f["scene"], f["error"]) for f in failures] == [(Path(TWO[0]).stem, "RecordingFormatError")]
    assert sorted(_files(ray_out)) == sorted(["failures.json", Path(TWO[1]).name, RUN_FILE])
    assert _files(ray_out) == _files(local_out)


def test_a_worker_error_that_does_not_unpickle_fails_only_its_scene_in_the_process_pool(tmp_path):
    """RecordingFormatError(path, message) cannot be rebuilt from its args: raised in a pool worker it used to
    break the pool and fail every scene."""
    metas = _broken_copy(tmp_path / "scenes")
    report = run(scene_tasks(metas), RunSettings(tmp_path / "out", (0.0,), jobs=2, progress=False),
                 linkless_analysis)
    assert [o.error_type for o in report.outcomes] == ["RecordingFormatError", None]
    assert len(report.written) == 1


def test_an_exception_in_a_ray_task_keeps_its_type_message_and_traceback(tmp_path, ray_instance):
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this module
    try:
        report = run(scene_tasks(TWO), RunSettings(tmp_path / "A", (0.0,), jobs=2, engine="ray"),
                     raising_analysis)
    finally:
        ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert [o.failed for o in report.outcomes] == [True, False] and len(report.written) == 1
    failed = report.outcomes[0]
    assert (failed.error_type, failed.message) == ("RuntimeError", "the twin worlds diverged")
    assert "in raising_analysis" in failed.trace  # the worker's own traceback
    run(scene_tasks(TWO), RunSettings(tmp_path / "B", (0.0,)), raising_analysis)
    assert _files(tmp_path / "A") == _files(tmp_path / "B")  # failures.json included, traceback and all


def test_progress_counts_completed_ray_tasks(tmp_path, ray_instance, monkeypatch):
    updates: list[int] = []

    class Bar:
        def update(self, n: int = 1) -> None:
            updates.append(n)

        def close(self) -> None:
            updates.append(0)

    monkeypatch.setattr(running, "_progress_bar", lambda total, wanted: Bar())
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        run(scene_tasks(TWO), RunSettings(tmp_path, (0.0,), engine="ray"), raising_analysis)
    finally:
        ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert updates == [1, 1, 0]


class FakeRay(types.ModuleType):
    """Records what the engine asks of ray.init; cannot reach any cluster."""

    def __init__(self) -> None:
        super().__init__("ray")
        self.calls: list[dict] = []

    def is_initialized(self) -> bool:
        return False

    def init(self, **options):
        self.calls.append(options)
        raise ConnectionError("no Ray cluster there")


@pytest.mark.parametrize("argv, expected", [
    (["--address", "ray://head:10001", "--jobs", "3"], {"address": "ray://head:10001"}),
    (["--jobs", "3"], {"address": None, "num_cpus": 3, "include_dashboard": False}),
    ([], {"address": None, "include_dashboard": False}),
])
def test_address_and_jobs_go_to_ray_init(tmp_path, monkeypatch, capsys, argv, expected):
    fake = FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert main(["analyse", "--scenes", TWO[0], "--engine", "ray", *argv, "--out", str(tmp_path)]) == 2
    [options] = fake.calls
    assert {k: options[k] for k in ("address", "num_cpus", "include_dashboard") if k in options} == expected
    assert options["logging_level"] == logging.WARNING
    err = capsys.readouterr().err
    assert err.startswith("simcars: error: --engine ray: cannot start or reach") and "no Ray cluster there" in err


def test_without_ray_the_ray_engine_is_a_clear_error_and_status_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    assert main(["analyse", "--scenes", *TWO, "--engine", "ray", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("simcars: error: --engine ray needs the optional ray package")
    assert "pip install 'simcars[ray]'" in err and err.count("\n") == 1
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("argv, message", [
    (["--address", "auto"], "--address only applies to --engine ray"),
    (["--engine", "ray", "--jobs", "-1"], "--jobs must be >= 0"),
])
def test_bad_engine_options(tmp_path, capsys, argv, message):
    assert main(["analyse", "--scenes", TWO[0], *argv, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_importing_simcars_and_the_local_engine_never_import_ray(tmp_path):
    code = f"""
import sys
import simcars, simcars.analysis, simcars.analysis.cli
from simcars.analysis.runner import RunSettings, ThresholdResult, run, scene_tasks
answer = lambda request: [ThresholdResult({{"causal_links": {{}}}}) for _ in request.thresholds]
run(scene_tasks([{TWO[0]!r}]), RunSettings({str(tmp_path)!r}, progress=False), answer)
assert "ray" not in sys.modules, "ray was imported"
"""
    subprocess.run([sys.executable, "-c", code], check=True)
    assert (tmp_path / f"{Path(TWO[0]).stem}.json").exists()
