"""The command line under hostile use (issue 15): nothing overwritten or lost, no silently wrong result, one
``simcars: error:`` line (status 2) for bad input, one line and status 130 when interrupted, workers that die
with their parent, a killed worker costing only its scene."""

from __future__ import annotations

import errno
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from simcars.analysis import runner
from simcars.analysis.cli import INTERRUPTED, main
from simcars.analysis.runner import RUN_FILE, AnalysisRequest, RunSettings, ThresholdResult, run, running, scene_tasks
from simcars.replay import read_highd
from simcars.replay.builtin import builtin_dir, builtin_scenes_dir

BUILTIN_METAS = sorted(builtin_scenes_dir().glob("scene-*.json"))
CALLS: list[str] = []


def stand_in(request: AnalysisRequest) -> list[ThresholdResult]:
    """A fast stand-in for the analysis core: the head causes the tail; one figure per result."""
    meta = request.meta or {"scene_id": request.recording.meta.recording_id}
    CALLS.append(request.twin)
    ids = request.agent_ids or sorted(request.recording.tracks)
    return [ThresholdResult({**meta, "causal_links": {str(ids[0]): [ids[1]]}, "time_elapsed_in_microseconds": 1},
                            (f"vehicle {ids[0]} caused vehicle {ids[1]} → λ_a {t}",), figures={"f.png": b"png"})
            for t in request.thresholds]


@pytest.fixture
def fake_core(monkeypatch):
    CALLS.clear()
    monkeypatch.setattr(runner, "analyse_with_core", stand_in)
    return CALLS


def copy_scenes(target: Path, count: int = 2) -> Path:
    """The first ``count`` built-in scenes (meta and trimmed files) copied into ``target``."""
    target.mkdir(parents=True, exist_ok=True)
    for meta in BUILTIN_METAS[:count]:
        for part in meta.parent.glob(f"{meta.stem}*"):
            shutil.copy(part, target / part.name)
    return target


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def one_error_line(capsys, *parts: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith("simcars: error:") and len(err.strip().splitlines()) == 1, err
    for part in parts:
        assert part in err, err
    return err


# ---------------------------------------------------------------------------------- 1. generate


def test_generate_refuses_to_replace_a_recording_without_force(tmp_path, capsys, monkeypatch):
    real = tmp_path / "real"
    real.mkdir()
    for part in ("recordingMeta", "tracksMeta", "tracks"):
        (real / f"99_{part}.csv").write_text("a real recording\n")
    assert main(["generate", "--dataset", "highd", "--seconds", "1", "--out", str(real)]) == 2
    one_error_line(capsys, "99_tracks.csv", "--force")
    assert all(p.read_text() == "a real recording\n" for p in real.iterdir())
    import simcars.replay.synthetic as synthetic

    written = []
    recording = SimpleNamespace(meta=SimpleNamespace(recording_id=99), tracks={})
    monkeypatch.setattr(synthetic, "generate", lambda *args, **kwargs: SimpleNamespace(recording=recording))
    monkeypatch.setattr(synthetic, "write_generated", lambda g, out, recording_id: written.append(recording_id) or [])
    assert main(["generate", "--dataset", "highd", "--seconds", "1", "--out", str(real), "--recording-id", "5"]) == 0
    assert main(["generate", "--dataset", "highd", "--seconds", "1", "--out", str(real), "--force"]) == 0
    assert written == [5, None]


def test_generated_recordings_default_to_an_id_no_real_dataset_uses():
    from simcars.replay.synthetic import HighwayOptions, JunctionOptions, OnRampOptions

    real_ids = {"highd": range(1, 61), "ind": range(0, 33), "exid": range(0, 93)}
    for options, dataset in ((HighwayOptions(), "highd"), (JunctionOptions(), "ind"), (OnRampOptions(), "exid")):
        assert options.recording_id not in real_ids[dataset]


# ---------------------------------------------------------------------------------- 2. outputs apart from inputs


@pytest.mark.parametrize("force", [[], ["--force"]], ids=["resume", "force"])
def test_analyse_refuses_an_output_that_would_be_an_input(tmp_path, capsys, fake_core, force):
    scenes = copy_scenes(tmp_path / "scenes")
    before = files_of(scenes)
    assert main(["analyse", "--scenes", str(scenes), "--out", str(scenes), *force]) == 2
    one_error_line(capsys, "would replace the input scene meta", "choose another --out")
    assert files_of(scenes) == before and fake_core == []


# ---------------------------------------------------------------------------------- 3. what made a folder


def test_each_output_folder_records_what_made_it(tmp_path, fake_core):
    from simcars.analysis.discovery import AnalysisConfig

    out = tmp_path / "out"
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[0]), "--out", str(out), "--threshold", "0", "0.3",
                 "--quiet"]) == 0
    for folder, threshold in (("0", 0.0), ("0.3", 0.3)):
        record = json.loads((out / folder / RUN_FILE).read_text())
        assert record["method"] == "v2" and record["simcars_version"]
        assert record["config"] == json.loads(json.dumps(AnalysisConfig(threshold=threshold).as_dict()))


@pytest.mark.parametrize("rerun, differs", [
    (["--twin", "symmetric"], "config.twin: asymmetric there, symmetric now"),
    (["--threshold", "0.5"], "config.threshold: 0.0 there, 0.5 now"),
    (["--method", "v1"], "method: v2 there, v1 now"),
], ids=["twin", "threshold", "method"])
def test_a_rerun_with_other_settings_stops_and_force_recomputes(tmp_path, capsys, fake_core, monkeypatch, rerun,
                                                                 differs):
    out = tmp_path / "out"
    scene = str(BUILTIN_METAS[0])
    assert main(["analyse", "--scenes", scene, "--out", str(out), "--quiet"]) == 0
    before = files_of(out)
    fake_core.clear()
    assert main(["analyse", "--scenes", scene, "--out", str(out), *rerun]) == 2
    one_error_line(capsys, str(out), differs, "--force recomputes")
    assert files_of(out) == before and fake_core == []
    if rerun[0] == "--method":
        from simcars.analysis import v1

        monkeypatch.setattr(v1, "v1_analysis_function", lambda config: stand_in)
    assert main(["analyse", "--scenes", scene, "--out", str(out), "--quiet", "--force", *rerun]) == 0
    assert json.loads((out / RUN_FILE).read_text()) != json.loads(before[RUN_FILE])
    assert main(["analyse", "--scenes", scene, "--out", str(out), *rerun]) == 0        # now it matches: resumes
    assert "skipped 1 already analysed" in capsys.readouterr().out


def test_force_with_other_settings_never_claims_other_scenes_results(tmp_path, capsys, fake_core):
    """Scene 0 analysed, then scene 1 with another twin form and --force: the new record would describe scene 0's
    result too, so the run stops before any work and nothing changes."""
    out = tmp_path / "out"
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[0]), "--out", str(out), "--quiet"]) == 0
    before = files_of(out)
    fake_core.clear()
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[1]), "--out", str(out), "--twin", "symmetric",
                 "--force"]) == 2
    one_error_line(capsys, str(out), f"{BUILTIN_METAS[0].stem}.json", "does not analyse")
    assert files_of(out) == before and fake_core == []
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[1]), "--out", str(out), "--quiet"]) == 0   # same settings


def test_v1_demo_on_a_v2_folder_is_a_clear_error_not_a_key_error(tmp_path, capsys, fake_core):
    out = tmp_path / "st"
    assert main(["analyse", "--demo", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["analyse", "--demo", "--method", "v1", "--out", str(out)]) == 2
    one_error_line(capsys, "method: v2 there, v1 now")


def test_results_without_a_record_are_not_taken_as_finished(tmp_path, capsys, fake_core):
    out = tmp_path / "out"
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[0]), "--out", str(out), "--quiet"]) == 0
    (out / RUN_FILE).unlink()                                   # e.g. made by an earlier version
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[0]), "--out", str(out)]) == 2
    one_error_line(capsys, f"but no {RUN_FILE} records what made it", "--force")


# ---------------------------------------------------------------------------------- 5. figures before the JSON


def test_an_interrupted_figure_leaves_no_json_and_the_rerun_recomputes(tmp_path, monkeypatch, fake_core):
    out = tmp_path / "out"

    def interrupted(path, data):
        raise KeyboardInterrupt

    monkeypatch.setattr(running, "write_bytes_atomic", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(scene_tasks([BUILTIN_METAS[0]]), RunSettings(out, progress=False), stand_in)
    assert not (out / BUILTIN_METAS[0].name).exists()
    monkeypatch.undo()
    report = run(scene_tasks([BUILTIN_METAS[0]]), RunSettings(out, progress=False), stand_in)
    assert not report.skipped and (out / f"{BUILTIN_METAS[0].stem}-figures" / "f.png").read_bytes() == b"png"


# ---------------------------------------------------------------------------------- 8. unwritable outputs


def _unwritable(kind: str, tmp_path: Path) -> Path:
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    return blocker if kind == "file" else blocker / "out"


@pytest.mark.parametrize("kind", ["file", "under a file"])
@pytest.mark.parametrize("command", [
    lambda out: ["analyse", "--scenes", str(BUILTIN_METAS[0]), "--out", str(out)],
    lambda out: ["generate", "--dataset", "highd", "--seconds", "1", "--out", str(out)],
    lambda out: ["scenes", "--out", str(out)],
    lambda out: ["scenes", "--out", str(out.parent.parent / "ok"), "--trimmed-out", str(out)],
    lambda out: ["evaluate", str(BUILTIN_METAS[0].parent), "--out", str(out / "evaluation.json")],
    lambda out: ["render", "--scene", str(BUILTIN_METAS[0]), "--out", str(out / "video.gif")],
], ids=["analyse", "generate", "scenes", "trimmed-out", "evaluate", "render"])
def test_an_unwritable_out_is_one_error_line_before_any_work(tmp_path, capsys, fake_core, monkeypatch, command,
                                                             kind):
    import simcars.replay.synthetic as synthetic

    monkeypatch.setattr(synthetic, "generate", lambda *a, **k: pytest.fail("generated before checking --out"))
    out = _unwritable(kind, tmp_path)
    argv = command(out)
    if argv[0] == "evaluate" and kind == "file":
        argv[-1] = str(tmp_path)                                   # --out a folder where a file belongs
    assert main(argv) == 2
    one_error_line(capsys, "--out" if "--trimmed-out" not in argv else "--trimmed-out")
    assert fake_core == []


def test_a_read_only_out_is_one_error_line(tmp_path, capsys, fake_core, monkeypatch):
    from simcars.replay import atomic

    def refused(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(atomic.tempfile, "TemporaryFile", refused)   # as if read-only (the tests may run as root)
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[0]), "--out", str(tmp_path / "out")]) == 2
    one_error_line(capsys, "--out", "cannot write there: Permission denied")
    assert fake_core == []


def test_a_full_disk_mid_run_stops_cleanly_keeping_what_was_written(tmp_path, capsys, fake_core, monkeypatch):
    from simcars.replay import atomic

    out = tmp_path / "out"
    second = BUILTIN_METAS[1].name
    mkstemp = tempfile.mkstemp

    def full_at_second_scene(*args, prefix="", **kwargs):
        if prefix.startswith(f".{second}."):
            raise OSError(errno.ENOSPC, "No space left on device")
        return mkstemp(*args, prefix=prefix, **kwargs)

    monkeypatch.setattr(atomic.tempfile, "mkstemp", full_at_second_scene)
    assert main(["analyse", "--scenes", *map(str, BUILTIN_METAS[:3]), "--out", str(out), "--quiet"]) == 2
    one_error_line(capsys, f"{out / second}: cannot write: No space left on device", "stopped, keeping")
    assert (out / BUILTIN_METAS[0].name).exists() and not (out / second).exists()
    assert not list(out.glob(".*.tmp"))
    monkeypatch.undo()
    assert main(["analyse", "--scenes", *map(str, BUILTIN_METAS[:3]), "--out", str(out)]) == 0
    assert "analysed 2 scenes, skipped 1" in capsys.readouterr().out


# ---------------------------------------------------------------------------------- 9. workers die with the parent

SLOW_RUN = textwrap.dedent('''
    import os, sys, time
    from pathlib import Path
    from simcars.analysis import runner
    from simcars.analysis.cli import main

    def slow(request):
        Path(sys.argv[1], f"worker-{os.getpid()}").write_text("")
        time.sleep(600)

    if __name__ == "__main__":
        runner.analyse_with_core = slow
        sys.exit(main(["analyse", "--scenes", *sys.argv[3:], "--jobs", "2", "--out", sys.argv[2], "--quiet"]))
''')


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sent", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_analyse_with_two_jobs_leaves_no_worker_alive(tmp_path, sent):
    script = tmp_path / "slow_run.py"
    script.write_text(SLOW_RUN)
    marks = tmp_path / "marks"
    marks.mkdir()
    parent = subprocess.Popen([sys.executable, str(script), str(marks), str(tmp_path / "out"),
                               *map(str, BUILTIN_METAS[:3])], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while len(list(marks.glob("worker-*"))) < 2:
        assert parent.poll() is None and time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.2)
    workers = [int(p.name.split("-")[1]) for p in marks.glob("worker-*")]
    parent.send_signal(sent)
    _, err = parent.communicate(timeout=30)
    if sent == signal.SIGTERM:
        assert parent.returncode == INTERRUPTED and err.strip().splitlines() == [
            "simcars: interrupted; finished outputs are kept (a rerun resumes)"]
    deadline = time.monotonic() + 10
    while any(map(_alive, workers)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(map(_alive, workers))


# ---------------------------------------------------------------------------------- 10. a killed worker


def killing_its_worker(request: AnalysisRequest) -> list[ThresholdResult]:
    """The stand-in, except that on the first built-in scene it kills its own worker process (as the OOM killer
    would): every time, or only the first time when the scene's folder has a file ``once``."""
    source = Path(request.recording.source)
    if source.name == BUILTIN_METAS[0].stem:
        killed = source.parent / "killed"
        if not ((source.parent / "once").exists() and killed.exists()):
            killed.touch()
            os.kill(os.getpid(), signal.SIGKILL)
    return stand_in(request)


@pytest.mark.parametrize("once", [True, False], ids=["dies-once", "dies-always"])
def test_a_killed_worker_costs_at_most_its_own_scene(tmp_path, once):
    scenes = copy_scenes(tmp_path / "scenes", 4)
    if once:
        (scenes / "once").touch()
    tasks = scene_tasks(sorted(scenes.glob("scene-*.json")))
    report = run(tasks, RunSettings(tmp_path / "out", jobs=2, progress=False), killing_its_worker)
    failed = [o.task.name for o in report.failed]
    assert failed == ([] if once else [BUILTIN_METAS[0].stem])
    assert len(report.analysed) == len(tasks) - len(failed)
    if not once:
        assert report.failed[0].error_type == "WorkerDied" and "died twice" in report.failed[0].message


# ---------------------------------------------------------------------------------- 13. any console encoding


def test_evaluate_prints_on_a_console_that_cannot_encode_lambda_or_arrows(tmp_path, fake_core, monkeypatch, capsys):
    out = tmp_path / "out"
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[0]), "--threshold", "0", "0.3", "--out", str(out),
                 "--quiet"]) == 0
    console = io.TextIOWrapper(io.BytesIO(), encoding="ascii")
    monkeypatch.setattr(sys, "stdout", console)
    assert main(["evaluate", str(out / "0"), str(out / "0.3")]) == 0
    console.flush()
    text = console.buffer.getvalue().decode("ascii")
    assert "\\u03bb=0.3" in text and "head \\u2192 tail" in text


# ---------------------------------------------------------------------------------- 14. Ctrl-C and SIGTERM


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_an_interrupt_prints_one_line_and_exits_130(tmp_path, capsys, monkeypatch, how):
    def interrupted(*args, **kwargs):
        if how == "ctrl-c":
            raise KeyboardInterrupt
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(10)
        pytest.fail("SIGTERM did not stop the run")

    monkeypatch.setattr(runner, "run", interrupted)
    before = signal.getsignal(signal.SIGTERM)
    assert main(["analyse", "--scenes", str(BUILTIN_METAS[0]), "--out", str(tmp_path / "out")]) == INTERRUPTED
    assert capsys.readouterr().err == "simcars: interrupted; finished outputs are kept (a rerun resumes)\n"
    assert signal.getsignal(signal.SIGTERM) == before


# ---------------------------------------------------------------------------------- 18, 19. scene and agent ids


def test_an_id_added_to_independent_ids_names_the_id_and_the_trimmed_recording(tmp_path, capsys, fake_core):
    scenes = copy_scenes(tmp_path / "scenes", 1)
    meta_path = scenes / BUILTIN_METAS[0].name
    meta = json.loads(meta_path.read_text())
    meta["independent_ids"].append(99999)
    meta_path.write_text(json.dumps(meta))
    assert main(["analyse", "--scenes", str(meta_path), "--out", str(tmp_path / "out")]) == 2
    one_error_line(capsys, str(meta_path), "names tracks [99999] that the trimmed recording",
                   f"{BUILTIN_METAS[0].stem}-tracksMeta.csv")
    assert fake_core == []


def test_a_scene_naming_a_track_twice_is_refused_up_front(tmp_path, capsys, fake_core):
    scenes = copy_scenes(tmp_path / "scenes", 1)
    meta_path = scenes / BUILTIN_METAS[0].name
    meta = json.loads(meta_path.read_text())
    meta["independent_ids"][0] = meta["convoy_head_id"]
    meta_path.write_text(json.dumps(meta))
    assert main(["analyse", "--scenes", str(meta_path), "--out", str(tmp_path / "out")]) == 2
    one_error_line(capsys, str(meta_path), f"names tracks [{meta['convoy_head_id']}] more than once")
    assert fake_core == []


def test_agents_named_twice_or_recorded_too_briefly_are_refused_up_front(tmp_path, capsys, fake_core):
    directory = builtin_dir("highd")
    last = read_highd(directory, 1).tracks[1].last_frame
    assert main(["analyse", "--recording", f"{directory}:1", "--agents", "1,4,1", "--out", str(tmp_path)]) == 2
    one_error_line(capsys, "--agents names track(s) [1] more than once")
    assert main(["analyse", "--recording", f"{directory}:1", "--start", str(last - 1), "--end", str(last + 200),
                 "--agents", "1", "--out", str(tmp_path)]) == 2
    one_error_line(capsys, f"agent 1 cannot be analysed in frames {last - 1}..{last + 200}", "too short")
    assert fake_core == []


# ---------------------------------------------------------------------------------- 20. evaluate its own output


def test_evaluate_skips_its_own_report_with_a_note(tmp_path, capsys, fake_core):
    out = tmp_path / "results"
    assert main(["analyse", "--scenes", *map(str, BUILTIN_METAS[:2]), "--out", str(out), "--quiet"]) == 0
    assert main(["evaluate", str(out / "*.json"), "--out", str(out / "evaluation.json")]) == 0
    first = capsys.readouterr().out
    assert main(["evaluate", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == f"simcars: note: skipped {out / 'evaluation.json'}: not a per-scene result (no " \
                           f"'scene_id')\n"
    assert captured.out == first


# ---------------------------------------------------------------------------------- 11. stepping a finished episode


def test_stepping_a_finished_gym_episode_says_to_reset():
    import gymnasium as gym

    from simcars.replay import ConfigError

    env = gym.make("SimCARS-highD-v0", duration=1.0)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    with pytest.raises(ConfigError, match=r"has ended .*call reset\(\)"):
        env.step(env.action_space.sample())
    env.reset(seed=0)
    env.step(env.action_space.sample())


def test_stepping_a_finished_parallel_episode_says_to_reset():
    import simcars.envs as envs
    from simcars.replay import ConfigError

    env = envs.parallel_env(window=(1, 26))
    env.reset(seed=0)
    while env.agents:
        env.step({agent: env.action_space(agent).sample() for agent in env.agents})
    with pytest.raises(ConfigError, match=r"episode has ended .*call reset\(\)"):
        env.step({})
