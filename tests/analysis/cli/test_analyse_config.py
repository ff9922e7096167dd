"""The whole AnalysisConfig from the command line to the World: ``AnalysisConfig.from_dict`` / ``from_toml``,
``simcars analyse --config FILE.toml`` / ``--reference``, the request's config, the folder record."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simcars.analysis import runner
from simcars.analysis.cli import main
from simcars.analysis.config import AnalysisConfig
from simcars.analysis.discovery import analyse_scene
from simcars.analysis.runner import RUN_FILE, AnalysisRequest, RunSettings, ThresholdResult, load_task, run, scene_tasks
from simcars.envs.world import ExtractionParams, WorldConfig, reward_features
from simcars.replay import ConfigError
from simcars.replay.builtin import builtin_scenes_dir

SCENE = sorted(builtin_scenes_dir().glob("scene-*.json"))[0]
SWITCHES = [f.name for f in fields(AnalysisConfig) if isinstance(getattr(AnalysisConfig(), f.name), bool)]
WORLD_SWITCHES = [f.name for f in fields(WorldConfig) if isinstance(getattr(WorldConfig(), f.name), bool)]


@given(st.sampled_from([AnalysisConfig(), AnalysisConfig.reference()]),
       st.dictionaries(st.sampled_from(SWITCHES), st.booleans()),
       st.dictionaries(st.sampled_from(WORLD_SWITCHES), st.booleans()),
       st.one_of(st.none(), st.floats(0.04, 60.0)), st.floats(0.0, 5.0), st.floats(0.1, 5.0))
def test_from_dict_reads_back_as_dict(base, switches, world, horizon, threshold, gap):
    config = base.replace(**switches, world=base.world.replace(**world), outcome_horizon_s=horizon,
                          threshold=threshold, headway_time_s=gap)
    assert AnalysisConfig.from_dict(config.as_dict()) == config
    assert AnalysisConfig.from_dict(config.as_dict(), base=AnalysisConfig.reference()) == config


def test_from_dict_changes_only_the_keys_given_of_its_base():
    reference = AnalysisConfig.reference()
    changed = AnalysisConfig.from_dict({"discard_crashed": True, "world": {"causing_keeps_gap": True},
                                        "extraction": {"min_accel": 0}, "outcome_horizon_s": 3}, base=reference)
    assert changed == reference.replace(discard_crashed=True, world=reference.world.replace(causing_keeps_gap=True),
                                        extraction=ExtractionParams(min_accel=0.0, refine_starts=False),
                                        outcome_horizon_s=3.0)
    assert AnalysisConfig.from_dict({}) == AnalysisConfig()
    assert AnalysisConfig.from_dict({"outcome_horizon_s": "none"}).outcome_horizon_s is None


@pytest.mark.parametrize(("options", "message"), [
    ({"discard_crashd": True}, "unknown key discard_crashd; the keys are threshold, twin"),
    ({"world": {"keeps_gap": False}}, "unknown key world.keeps_gap; the keys of world are unwrap_heading"),
    ({"world": {"causing_keeps_gap": "no"}}, "world.causing_keeps_gap must be true or false, got 'no'"),
    ({"world": True}, "world must be a table of options, got True"),
    ({"threshold": True}, "threshold must be a number, got True"),
    ({"twin": 1}, "twin must be a string, got 1"),
    ({"twin": "mirrored"}, "AnalysisConfig.twin must be one of"),
    ({"outcome_horizon_s": "never"}, 'outcome_horizon_s must be a number or "none", got \'never\''),
    ({"headway_time_s": 0}, "AnalysisConfig.headway_time_s must be a number of seconds > 0, got 0.0"),
    ({"headway_time_s": "2s"}, "headway_time_s must be a number, got '2s'"),
    ({"extraction": {"interval_s": -1}}, "ExtractionParams.interval_s must be > 0 s"),
])
def test_from_dict_names_the_bad_key(options, message):
    with pytest.raises(ConfigError) as error:
        AnalysisConfig.from_dict(options)
    assert message in str(error.value)


def test_the_headway_metric_counts_a_gap_as_safe_from_the_analysis_gap():
    outcome = SimpleNamespace(lane_transitions=np.zeros(3), final_speed=np.full(3, 20.0),
                              dist_headway=np.array([10.0, 20.0, 40.0]), max_env_force=np.zeros(3))
    default, reference = AnalysisConfig(), AnalysisConfig.reference()
    assert reward_features(outcome, default.metrics)[:, 1].tolist() == [0.5, 1.0, 1.0]          # 0.5 s, 1 s, 2 s
    assert reward_features(outcome, reference.metrics)[:, 1].tolist() == [0.25, 0.5, 1.0]       # the 2 s rule
    assert reward_features(outcome, default.replace(headway_time_s=0.5).metrics)[:, 1].tolist() == [1.0] * 3


def test_from_toml_reads_tables_and_names_the_file(tmp_path):
    path = tmp_path / "gapless.toml"
    path.write_text('twin = "symmetric"\n[world]\ncausing_keeps_gap = false\n[extraction]\nrefine_starts = false\n')
    config = AnalysisConfig.from_toml(path)
    assert config == AnalysisConfig(twin="symmetric", world=AnalysisConfig().world.replace(causing_keeps_gap=False),
                                    extraction=ExtractionParams(refine_starts=False))
    path.write_text("[world\n")
    with pytest.raises(ConfigError, match=f"{path}: not a TOML file"):
        AnalysisConfig.from_toml(path)
    with pytest.raises(ConfigError, match=f"{tmp_path / 'absent.toml'}: cannot read it"):
        AnalysisConfig.from_toml(tmp_path / "absent.toml")


def test_a_request_config_pickles_to_the_worker_processes(tmp_path):
    config = AnalysisConfig.reference(discard_crashed=True)
    tasks = scene_tasks([str(p) for p in sorted(builtin_scenes_dir().glob("scene-*.json"))[:2]])
    report = run(tasks, RunSettings(tmp_path, (0.0, 0.3), jobs=2, config=config), config_echo)
    assert not report.failed
    for path in report.written:
        assert json.loads(path.read_text())["config"] == config.replace(threshold=float(path.parent.name)).as_dict()


def config_echo(request: AnalysisRequest) -> list[ThresholdResult]:
    """A stand-in analysis writing the config it would run at each threshold."""
    return [ThresholdResult({"causal_links": {}, "config": request.config.replace(
        threshold=t, twin=request.twin).as_dict()}) for t in request.thresholds]


def _analyse(tmp_path: Path, *options: str, out: str = "out") -> tuple[int, Path]:
    folder = tmp_path / out
    status = main(["analyse", "--scenes", str(SCENE), "--out", str(folder), "--no-time", "--quiet", *options])
    return status, folder


def _direct(config: AnalysisConfig) -> dict:
    """The output of ``analyse_scene`` on SCENE with ``config``, without times."""
    recording, meta = load_task(scene_tasks([str(SCENE)])[0])
    request_meta = {"scene_id": meta.scene_id, "convoy_head_id": meta.head_id, "convoy_tail_id": meta.tail_id,
                    "independent_ids": list(meta.independent_ids)}
    return json.loads(analyse_scene(recording, meta.agent_ids, config, meta=request_meta).to_json(False))


def test_a_config_file_reaches_the_world_and_every_output(tmp_path):
    path = tmp_path / "gapless.toml"
    path.write_text("[world]\ncausing_keeps_gap = false\n")
    wanted = AnalysisConfig(world=AnalysisConfig().world.replace(causing_keeps_gap=False))
    status, out = _analyse(tmp_path, "--config", str(path))
    assert status == 0
    document = json.loads((out / f"{SCENE.stem}.json").read_text())
    assert document["config"] == wanted.as_dict()
    assert json.loads((out / RUN_FILE).read_text())["config"] == wanted.as_dict()
    assert document == _direct(wanted)


def test_reference_gives_the_links_of_the_reference_config(tmp_path):
    status, out = _analyse(tmp_path, "--reference")
    assert status == 0
    document = json.loads((out / f"{SCENE.stem}.json").read_text())
    direct = _direct(AnalysisConfig.reference())
    assert document["causal_links"] == direct["causal_links"]
    assert document["config"] == AnalysisConfig.reference().as_dict() == direct["config"]


@pytest.fixture
def echo_core(monkeypatch):
    monkeypatch.setattr(runner, "analyse_with_core", config_echo)


def test_reference_is_the_base_of_the_config_file_and_threshold_twin_override(tmp_path, echo_core):
    path = tmp_path / "crashless.toml"
    path.write_text('discard_crashed = true\nthreshold = 0.5\ntwin = "symmetric"\n')
    status, out = _analyse(tmp_path, "--reference", "--config", str(path), "--threshold", "0.2")
    assert status == 0
    document = json.loads((out / f"{SCENE.stem}.json").read_text())
    assert document["config"] == AnalysisConfig.reference(discard_crashed=True, threshold=0.2,
                                                          twin="symmetric").as_dict()


def test_a_rerun_with_another_config_is_refused_unless_forced(tmp_path, echo_core, capsys):
    path = tmp_path / "gapless.toml"
    path.write_text("[world]\ncausing_keeps_gap = false\n")
    assert _analyse(tmp_path, "--config", str(path))[0] == 0
    assert _analyse(tmp_path, "--config", str(path))[0] == 0
    capsys.readouterr()
    assert _analyse(tmp_path)[0] == 2
    err = capsys.readouterr().err
    assert "other settings (config.world.causing_keeps_gap: false there, true now)" in err and "--force" in err
    status, out = _analyse(tmp_path, "--force")
    assert status == 0
    assert json.loads((out / RUN_FILE).read_text())["config"] == AnalysisConfig().as_dict()


@pytest.mark.parametrize(("text", "message"), [
    ("[world\n", "not a TOML file: "),
    ("[world]\nkeeps_gap = false\n", "unknown key world.keeps_gap; the keys of world are"),
    ("[world]\ncausing_keeps_gap = 0\n", "world.causing_keeps_gap must be true or false, got 0"),
])
def test_a_bad_config_file_is_one_error_line(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert _analyse(tmp_path, "--config", str(path))[0] == 2
    err = capsys.readouterr().err
    assert err.startswith(f"simcars: error: --config {path}: {message}") and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", [["--config", "x.toml"], ["--reference"]])
def test_config_options_are_v2_only(tmp_path, capsys, option):
    assert _analyse(tmp_path, "--method", "v1", *option)[0] == 2
    assert f"{option[0]} only applies to --method v2" in capsys.readouterr().err
