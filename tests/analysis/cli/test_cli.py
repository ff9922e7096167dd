"""The ``simcars`` command line: the quick start, and one clear error line for bad input."""

from __future__ import annotations

import json

import pytest

from simcars.analysis.cli import main
from simcars.replay.builtin import builtin_scenes_dir


def test_quick_start_extracts_the_builtin_scenes(tmp_path, capsys):
    assert main(["scenes", "--out", str(tmp_path)]) == 0
    made = sorted(p.name for p in tmp_path.glob("scene-*.json"))
    assert made == sorted(p.name for p in builtin_scenes_dir().glob("scene-*.json"))
    assert "convoy scenes" in capsys.readouterr().out
    for name in made:
        assert json.loads((tmp_path / name).read_text()) == json.loads((builtin_scenes_dir() / name).read_text())


def test_scenes_series_option_writes_the_baseline_csv(tmp_path):
    assert main(["scenes", "--out", str(tmp_path), "--trimmed-out", str(tmp_path / "trimmed"), "--series", "a,v"]) == 0
    series = sorted(tmp_path.glob("scene-*.csv"))
    assert series and series[0].read_text().startswith("time_index,c0.a,c0.v,c1.a,c1.v,i0.a,i0.v")
    assert sorted((tmp_path / "trimmed").glob("*-tracks.csv"))


@pytest.mark.parametrize("argv, message", [
    (["scenes", "--data-dir", "/nonexistent/dir", "--out", "x"], "/nonexistent/dir: directory not found"),
    (["generate", "--dataset", "highd", "--seconds", "-5", "--out", "x"], "seconds"),
    (["bench", "io", "--minutes", "0"], "--minutes must be positive"),
    (["bench", "world", "--profile"], "--profile applies to 'simcars bench analysis' only"),
    (["bench", "dense", "--seconds", "0"], "--seconds must be positive"),
])
def test_bad_input_is_one_error_line(tmp_path, capsys, argv, message):
    argv = [str(tmp_path / a) if a == "x" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("simcars: error:") and message in err and len(err.strip().splitlines()) == 1


def test_scenes_on_an_empty_directory_says_what_it_looked_for(tmp_path, capsys):
    assert main(["scenes", "--data-dir", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "no highD recordings" in capsys.readouterr().err
