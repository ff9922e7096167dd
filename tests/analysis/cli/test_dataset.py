"""``simcars dataset``: a window of the built-in highD recording as a Minari dataset end to end, its refusal to
replace a dataset without --force, and one ``simcars: error:`` line (status 2) for bad input, nothing written."""

from __future__ import annotations

import sys

import minari
import pytest

from simcars.analysis.cli import main
from simcars.replay.builtin import builtin_dir

RECORDING = f"{builtin_dir('highd')}:1"
DATASET_ID = "simcars/highd-cli-v0"


def dataset_command(out, *options: str, end: str = "100") -> list[str]:
    return ["dataset", "--recording", RECORDING, "--start", "1", "--end", end, "--dataset-id", DATASET_ID,
            "--out", str(out), *options]


def test_the_command_writes_a_dataset_minari_loads(tmp_path, capsys, monkeypatch):
    assert main(dataset_command(tmp_path)) == 0
    line = capsys.readouterr().out
    assert "of frames 1..100 as simcars/highd-cli-v0" in line and "1 left out" in line
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = minari.load_dataset(DATASET_ID)
    meta = dataset.storage.metadata["simcars"]
    assert f"wrote {dataset.total_episodes} vehicles ({dataset.total_steps} transitions" in line
    assert meta["recording"]["recording_id"] == 1 and meta["recording"]["source"].endswith("01")
    assert meta["frames"]["first"] == 1 and meta["frames"]["last"] == 100
    assert dataset.total_episodes == len(meta["track_ids"]) > 40


def test_an_existing_dataset_is_kept_without_force_and_replaced_with_it(tmp_path, capsys):
    assert main(dataset_command(tmp_path, "--quiet")) == 0
    data = tmp_path / DATASET_ID / "data"
    steps = minari.MinariDataset(data).total_steps
    assert main(dataset_command(tmp_path, end="200")) == 2
    error = capsys.readouterr().err
    assert error.startswith("simcars: error: --dataset-id simcars/highd-cli-v0: a dataset already exists") \
        and "--force" in error and error.count("\n") == 1
    assert minari.MinariDataset(data).total_steps == steps
    assert main(dataset_command(tmp_path, "--force", "--quiet", end="200")) == 0
    assert capsys.readouterr().out == ""
    assert minari.MinariDataset(data).total_steps > steps


def test_a_relative_out_is_the_folder_under_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(dataset_command("offline", "--quiet", end="30")) == 0
    assert minari.MinariDataset(tmp_path / "offline" / DATASET_ID / "data").total_episodes > 0


def test_the_default_root_is_minaris(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    command = dataset_command(tmp_path, "--quiet", end="30")
    del command[-3:-1]                                               # no --out
    assert main(command) == 0
    assert minari.load_dataset(DATASET_ID).total_episodes > 0


@pytest.mark.parametrize("change, message", [
    ({"--dataset-id": "highd-cli"}, "--dataset-id 'highd-cli' is malformed"),
    ({"--dataset-id": "../up-v0"}, "is malformed"),
    ({"--recording": "nowhere"}, "--recording must be DIR:ID"),
    ({"--recording": f"{builtin_dir('highd')}:5"}, "no recording '5' here"),
    ({"--end": "99999"}, "--end 99999 is outside recording 1's frames 1..3000"),
    ({"--start": "0"}, "--start 0 is outside recording 1's frames 1..3000"),
    ({"--start": "50", "--end": "10"}, "empty window: --start 50 is after --end 10"),
    ({"--start": "10", "--end": "12"}, "the window must span at least one decision interval (5 frames)"),
])
def test_bad_input_is_one_error_line_and_nothing_is_written(tmp_path, capsys, change, message):
    command = dataset_command(tmp_path / "out")
    for option, value in change.items():
        command[command.index(option) + 1] = value
    assert main(command) == 2
    error = capsys.readouterr().err
    assert error.startswith("simcars: error: ") and message in error and error.count("\n") == 1
    assert not (tmp_path / "out" / "simcars").exists()


@pytest.mark.parametrize("under, message", [("", "is a file, not a folder"), ("out", "lies under a file")])
def test_an_out_that_is_or_lies_under_a_file_is_refused(tmp_path, capsys, under, message):
    (tmp_path / "file").write_text("")
    assert main(dataset_command(tmp_path / "file" / under)) == 2
    error = capsys.readouterr().err
    assert error.startswith("simcars: error: --out ") and message in error


def test_without_minari_the_error_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "minari", None)
    assert main(dataset_command(tmp_path)) == 2
    assert capsys.readouterr().err == ("simcars: error: writing a Minari dataset needs minari: "
                                       "pip install 'simcars[offline]'\n")
    assert list(tmp_path.iterdir()) == []
