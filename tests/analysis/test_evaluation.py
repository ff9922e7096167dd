"""Evaluation of causal links: clean, directed and legacy (published) counting on hand-made scene results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from simcars.analysis.cli import main
from simcars.analysis.evaluation import (
    Counts,
    clean_counts,
    directed_counts,
    evaluate,
    evaluate_paths,
    found_only_reversed,
    legacy_counts,
    read_scene_links,
    summary_line,
    v1_scene_scores,
)
from simcars.replay import ConfigError, SceneError

HEAD, TAIL = 1, 2


def _write(folder: Path, name: str, links: dict, independents=(3, 4), micros=2_000_000, **extra) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    document = {"scene_id": 7, "convoy_head_id": HEAD, "convoy_tail_id": TAIL, "independent_ids": list(independents),
                "causal_links": links, "time_elapsed_in_microseconds": micros, **extra}
    path = folder / f"{name}.json"
    path.write_text(json.dumps(document))
    return path


def _scene(tmp_path: Path, links: dict, independents=(3, 4), name="s"):
    return read_scene_links(_write(tmp_path, name, links, independents))


# n = 4 agents: 6 unordered pairs, 12 ordered ones.

def test_legacy_overwrite_counts_a_cause_with_two_fp_effects_once_clean_twice(tmp_path):
    scene = _scene(tmp_path, {"3": [4, 1]})
    # legacy: 3→4 stored, then 3→1 replaces the entry of cause 3: one FP; no TP so FN = 1; TN = 6 - 1 - 1
    assert legacy_counts(scene) == Counts(tp=0, fp=1, fn=1, tn=4)
    # clean: pairs {3,4} and {1,3}
    assert clean_counts(scene) == Counts(tp=0, fp=2, fn=1, tn=3)
    assert directed_counts(scene) == Counts(tp=0, fp=2, fn=1, tn=9)


def test_legacy_counting_depends_on_link_order_as_published(tmp_path):
    # 4→3 first: 3→4 then finds its reverse and increments it; 3→5 replaces cause 3's (empty) entry: 2 FPs.
    early = _scene(tmp_path, {"4": [3], "3": [4, 5]}, independents=(3, 4, 5), name="a")
    assert legacy_counts(early) == Counts(tp=0, fp=2, fn=1, tn=10 - 3)
    # 3→4 and 3→5 first: 3→5 replaces 3→4; 5→3 then increments 3→5: 1 FP.
    late = _scene(tmp_path, {"3": [4, 5], "5": [3]}, independents=(3, 4, 5), name="b")
    assert legacy_counts(late) == Counts(tp=0, fp=1, fn=1, tn=10 - 2)
    assert clean_counts(early) == Counts(tp=0, fp=2, fn=1, tn=7)
    assert clean_counts(late) == Counts(tp=0, fp=2, fn=1, tn=7)


def test_reverse_pair_is_one_undirected_link_and_two_directed_ones(tmp_path):
    both = _scene(tmp_path, {"1": [2], "2": [1]}, name="true-pair")
    assert legacy_counts(both) == clean_counts(both) == Counts(tp=1, fp=0, fn=0, tn=5)
    assert directed_counts(both) == Counts(tp=1, fp=1, fn=0, tn=10)
    false_pair = _scene(tmp_path, {"3": [4], "4": [3], "1": [2]}, name="false-pair")
    assert legacy_counts(false_pair) == clean_counts(false_pair) == Counts(tp=1, fp=1, fn=0, tn=4)
    assert directed_counts(false_pair) == Counts(tp=1, fp=2, fn=0, tn=9)


def test_tail_to_head_is_true_undirected_but_false_directed(tmp_path):
    scene = _scene(tmp_path, {"2": [1]})
    assert legacy_counts(scene) == clean_counts(scene) == Counts(tp=1, fp=0, fn=0, tn=5)
    assert directed_counts(scene) == Counts(tp=0, fp=1, fn=1, tn=10)


def test_scenes_found_only_reversed_are_counted_and_summarised(tmp_path):
    reversed_only = _scene(tmp_path, {"2": [1]}, name="r")
    both = _scene(tmp_path, {"1": [2], "2": [1]}, name="b")
    forward = _scene(tmp_path, {"1": [2], "3": [4]}, name="f")
    assert [found_only_reversed(s) for s in (reversed_only, both, forward)] == [True, False, False]
    evaluation = evaluate([reversed_only, both, forward])
    assert evaluation.reversed_only == 1 and evaluation.to_json()["reversed_only"] == 1
    assert evaluation.directed == Counts(tp=2, fp=3, fn=1, tn=30)
    line = summary_line(evaluation)
    assert "F1 0.857" in line                                          # undirected: TP 3, FP 1
    assert "directed head → tail: precision 0.400, recall 0.667, F1 0.500" in line
    assert line.endswith("found only reversed in 1 of 3 scenes")
    assert "reversed" not in summary_line(evaluate([forward], legacy=True))


def test_scene_without_the_true_link_is_a_false_negative(tmp_path):
    scene = _scene(tmp_path, {"3": [1]})
    assert legacy_counts(scene) == clean_counts(scene) == Counts(tp=0, fp=1, fn=1, tn=4)
    empty = _scene(tmp_path, {}, name="empty")
    assert legacy_counts(empty) == clean_counts(empty) == Counts(tp=0, fp=0, fn=1, tn=5)
    assert evaluate([empty]).counts.precision == 0.0  # no positives: precision 0 (published convention)


def test_clean_counting_ignores_self_links_and_adds_unlisted_ids(tmp_path):
    scene = _scene(tmp_path, {"3": [3, 9]})
    # self-link dropped; 9 is not a scene agent: an FP end, and a fifth agent (10 pairs)
    assert clean_counts(scene) == Counts(tp=0, fp=1, fn=1, tn=8)
    assert legacy_counts(scene) == Counts(tp=0, fp=1, fn=1, tn=4)  # published: 3→9 replaces 3→3


def _published_set(folder: Path) -> None:
    """115 hand-made scenes whose published (legacy) pooled counts are TP 87, FP 31, FN 28, TN 1989.

    Agents: 2 scenes of 5, 43 of 6, 70 of 7 → 2·10 + 43·15 + 70·21 = 2135 pairs. The true link (87 scenes) as
    head → tail, tail → head or both. The FPs (31 legacy, 41 clean): 10 scenes with one cause of two FP effects
    (1 each legacy, 2 clean), 2 scenes with a reverse FP pair (1 each), 19 scenes with one FP link.
    """
    sizes = [5] * 2 + [6] * 43 + [7] * 70
    fp_plan = (["double"] * 10 + ["reverse"] * 2 + ["single"] * 19 + [None] * 84)
    for k, (size, fp) in enumerate(zip(sizes, fp_plan)):
        independents = list(range(3, size + 1))
        links: dict[str, list[int]] = {}
        if k < 87:  # the true link, in a few forms
            links = [{"1": [2]}, {"2": [1]}, {"1": [2], "2": [1]}][k % 3]
            links = {c: list(e) for c, e in links.items()}
        if fp == "double":
            links.setdefault("3", []).extend([4, 1] if k % 2 else [4, 5])
        elif fp == "reverse":
            links.setdefault("3", []).append(4)
            links.setdefault("4", []).append(3)
        elif fp == "single":
            links.setdefault(str(independents[-1]), []).append(3 if k % 2 else 2)
        _write(folder, f"scene-{k:03d}", links, independents, micros=1_000_000 * (1 + k % 5), threshold=0.3,
               scene_id=k)


def test_legacy_reproduces_the_published_figures_from_the_published_counting(tmp_path):
    _published_set(tmp_path / "0.3")
    report = evaluate_paths([str(tmp_path / "0.3" / "*.json")], legacy=True)
    (evaluation,) = report.evaluations
    assert evaluation.scenes == 115 and evaluation.threshold == 0.3
    assert evaluation.counts == Counts(tp=87, fp=31, fn=28, tn=1989)
    c = evaluation.counts
    assert (round(c.precision, 3), round(c.recall, 3), round(c.f1, 3), round(c.fallout, 4)) == \
        (0.737, 0.757, 0.747, 0.0153)
    clean = evaluate_paths([str(tmp_path / "0.3")]).evaluations[0]
    assert clean.counts == Counts(tp=87, fp=41, fn=28, tn=1979)  # the 10 double-effect causes count twice
    assert clean.time_mean == pytest.approx(3.0, abs=0.05) and clean.time_stdev > 0


def test_v1_per_scene_scores(tmp_path):
    assert v1_scene_scores(_scene(tmp_path, {"1": [2, 3]})) == (0.5, 1.0, pytest.approx(2 / 3))
    assert v1_scene_scores(_scene(tmp_path, {"1": [3]}, name="b")) == (0.0, 0.0, 0.0)  # FP 1, FN 1
    assert v1_scene_scores(_scene(tmp_path, {}, name="c")) == (0.0, 0.0, 0.0)


def test_threshold_sweep_groups_by_folder_name_and_field_with_roc_and_best_f1(tmp_path):
    # λ = 0: the true link and an FP in every scene; λ = 0.5: the true link in half; λ = 1: nothing
    plans = {"0": lambda k: {"1": [2], "3": [4]}, "0.5": lambda k: {"1": [2]} if k % 2 else {},
             "lambda_1": lambda k: {}}
    for folder, links_of in plans.items():
        for k in range(4):
            _write(tmp_path / folder, f"s{k}", links_of(k), scene_id=k)
    report = evaluate_paths([str(tmp_path / folder) for folder in plans])
    assert [e.threshold for e in report.evaluations] == [0.0, 0.5, 1.0]
    assert [e.counts for e in report.evaluations] == [Counts(4, 4, 0, 16), Counts(2, 0, 2, 20), Counts(0, 0, 4, 20)]
    assert [e.counts.f1 for e in report.evaluations] == [pytest.approx(8 / 12), pytest.approx(4 / 6), 0.0]
    assert report.best[""]["threshold"] == 0.0
    assert [(p["fallout"], p["recall"]) for p in report.roc[""]] == [(4 / 20, 1.0), (0.0, 0.5), (0.0, 0.0)]
    # the same results with 'threshold' and 'twin' fields, all in one flat folder, group the same way
    flat = tmp_path / "flat"
    flat.mkdir()
    for folder, threshold in (("0", 0), ("0.5", 0.5), ("lambda_1", 1.0)):
        for path in sorted((tmp_path / folder).glob("*.json")):
            data = json.loads(path.read_text())
            data.update(threshold=threshold, twin="symmetric")
            (flat / f"{folder}-{path.name}").write_text(json.dumps(data))
    flat_report = evaluate_paths([str(flat / "*.json")])
    assert [e.counts for e in flat_report.evaluations] == [e.counts for e in report.evaluations]
    assert [e.label for e in flat_report.evaluations] == ["symmetric λ=0", "symmetric λ=0.5", "symmetric λ=1"]
    assert flat_report.best["symmetric"]["threshold"] == 0.0


def test_same_scene_twice_in_one_group_is_an_error(tmp_path):
    _write(tmp_path / "a", "s", {"1": [2]})
    _write(tmp_path / "a", "t", {"1": [2]})
    with pytest.raises(SceneError, match="already counted"):
        evaluate_paths([str(tmp_path / "a")])


def test_field_selects_v1_link_fields(tmp_path):
    path = tmp_path / "v1.json"
    path.write_text(json.dumps({"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2, "independent_id": 3,
                                "reward_causal_links": {"1": [2, 3]}, "agency_causal_links": {"1": [2]},
                                "time_elapsed_in_microseconds": 5}))
    assert clean_counts(read_scene_links(path, "reward_causal_links")) == Counts(1, 1, 0, 1)
    assert clean_counts(read_scene_links(path, "agency_causal_links")) == Counts(1, 0, 0, 2)
    with pytest.raises(SceneError, match="missing key 'causal_links'"):
        read_scene_links(path)


@pytest.mark.parametrize("text, message", [
    ("{not json", "not valid JSON"),
    ("[1, 2]", "expected a JSON object"),
    (json.dumps({"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2, "independent_ids": [3],
                 "time_elapsed_in_microseconds": 1}), "missing key 'causal_links'"),
    (json.dumps({"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2, "independent_ids": [3],
                 "causal_links": {"1": [2]}}), "missing key 'time_elapsed_in_microseconds'"),
    (json.dumps({"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2, "independent_ids": [3],
                 "causal_links": {"1": 2}, "time_elapsed_in_microseconds": 1}), "entry '1' must be a list"),
    (json.dumps({"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2, "independent_ids": [3],
                 "causal_links": {"x": [2]}, "time_elapsed_in_microseconds": 1}), "'causal_links' must hold integer"),
    (json.dumps({"scene_id": 1, "convoy_head_id": "a", "convoy_tail_id": 2, "independent_ids": [3],
                 "causal_links": {}, "time_elapsed_in_microseconds": 1}), "'convoy_head_id'"),
])
def test_malformed_results_name_the_file_and_key(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(SceneError, match=message) as error:
        read_scene_links(path)
    assert str(path) in str(error.value)


def test_empty_glob_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="no scene result files match"):
        evaluate_paths([str(tmp_path / "*.json")])


def test_failures_file_of_an_analysis_folder_is_not_a_scene(tmp_path):
    _write(tmp_path, "s", {"1": [2]})
    (tmp_path / "failures.json").write_text("[]")
    assert evaluate_paths([str(tmp_path / "*.json")]).evaluations[0].scenes == 1


def test_evaluate_command_prints_the_table_and_writes_json(tmp_path, capsys):
    _published_set(tmp_path / "0.3")
    out = tmp_path / "0.3" / "evaluation.json"  # inside the globbed folder: excluded from the inputs
    assert main(["evaluate", str(tmp_path / "0.3" / "*.json"), "--legacy", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "legacy" in text and "0.737" in text and "0.757" in text and "0.747" in text and "0.0153" in text
    report = json.loads(out.read_text())
    group = report["groups"][0]
    assert (group["tp"], group["fp"], group["fn"], group["tn"]) == (87, 31, 28, 1989)
    assert set(group) >= {"precision", "recall", "fallout", "f1_score", "execution_time"}
    assert main(["evaluate", str(tmp_path / "0.3" / "*.json"), "--out", str(out)]) == 0
    assert "dir. F1" in capsys.readouterr().out  # clean counting shows the directed variant
    assert json.loads(out.read_text())["groups"][0]["directed"]["tp"] == 58  # head → tail present (k % 3 != 1)


@pytest.mark.parametrize("make, message", [
    (lambda d: None, "no scene result files match"),
    (lambda d: (d / "x.json").write_text("{oops"), "not valid JSON"),
])
def test_evaluate_command_bad_input_is_one_error_line(tmp_path, capsys, make, message):
    make(tmp_path)
    assert main(["evaluate", str(tmp_path / "*.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("simcars: error:") and message in err and len(err.strip().splitlines()) == 1
