"""SimCARS v1 discovery (docs/simcars-v1.md, "Four worlds"): candidate pairs and shared worlds, the decision rules of
the
three variants, an end-to-end run on a built-in highD scene, and ``simcars analyse --method v1`` / ``evaluate``."""

from __future__ import annotations

import csv
import gzip
import json

import numpy as np
import pytest
from v1_scenes import car, recording

from simcars.analysis.cli import main
from simcars.analysis.v1 import LINK_FIELDS, V1Analysis, V1Config, analyse_scene_v1
from simcars.analysis.v1.goals import goal_table
from simcars.analysis.v1.scene import read_highd_ttc, v1_scene
from simcars.analysis.v1.worlds import CandidatePairs, candidate_pairs, pair_worlds
from simcars.replay import ConfigError, read_highd
from simcars.replay.builtin import builtin_scenes_dir

STEM = "scene-1-51_follows_43-5_independent"
META_PATH = builtin_scenes_dir() / f"{STEM}.json"
META = json.loads(META_PATH.read_text())
AGENTS = [META["convoy_head_id"], META["convoy_tail_id"], *META["independent_ids"]]


def test_pairs_need_two_agents_and_a_strictly_earlier_cause_and_share_their_worlds():
    # car 1: initial goal (frame 1), manoeuvres at frames 50 and 200; car 2: initial goal (frame 1), one at 100
    tracks = (car(1, 100.0, 20.0, [(2.0, 1.0, 2.0), (8.0, -1.0, 2.0)]), car(2, 50.0, 20.0, [(4.0, 1.0, 2.0)]))
    scene = v1_scene(recording(*tracks), {t.id: np.zeros(len(t)) for t in tracks})
    goals = goal_table(scene)
    assert [s.frames[1:].tolist() for s in goals.sequences] == [[1, 50, 200], [1, 100]]
    pairs = candidate_pairs(scene, goals, [0, 1], horizon_rows=0)
    found = list(zip(pairs.cause.tolist(), pairs.cause_row.tolist(), pairs.effect.tolist(), pairs.effect_row.tolist()))
    # equal-time events (both initial goals at frame 1) are tested in neither order
    assert found == [(0, 0, 1, 99), (0, 49, 1, 99), (1, 0, 0, 49), (1, 0, 0, 199), (1, 99, 0, 199)]
    batch, world = pair_worlds(scene, pairs)
    # CE per (A, B): 2; C¬E per (A, B, E): 3; ¬CE per (A, C, B): 4; ¬C¬E per pair: 5
    assert len(batch) == 14 and [len(set(world[:, k])) for k in range(4)] == [2, 3, 4, 5]
    ce, cne, nce, ncne = world[1]                          # car 1's manoeuvre at frame 50 → car 2's at 100
    assert batch.removed[[ce, cne, nce, ncne]].tolist() == [[-1, -1], [-1, 2], [2, -1], [2, 2]]
    assert batch.start[[ce, cne, nce, ncne]].tolist() == [500, 99, 49, 49]   # min(ends), min(t_E, end A), t_C
    assert batch.first[ce] == 100 and batch.last[ce] == 500                  # from the earliest t_E + 1 to T_B


def _analysis(minima, losses) -> V1Analysis:
    count = len(minima)
    pairs = CandidatePairs(*(np.array(v) for v in ([0, 0, 1, 2], [1] * 4, [0] * 4, [1, 2, 2, 0], [1] * 4,
                                                   [5] * 4, [9] * 4)))
    assert len(pairs) == count
    return V1Analysis((10, 20, 30), None, V1Config(), None, np.array([10, 20, 30]), pairs, np.array(minima),
                      np.array(losses, dtype=bool), {}, 0.0)


def test_decision_rules_of_the_three_variants():
    analysis = _analysis(
        minima=[[0.5, 0.5, 0.5, 0.5],        # I = 0, no loss
                [0.5, 1.0, 0.5, 0.5],        # I = −0.5, active
                [0.9, 0.0, 0.5, 0.5],        # I = 0.9, facilitation
                [0.75, 0.5, 0.5, 0.5]],      # I = 0.25, mutual
        losses=[[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1], [0, 1, 0, 1]])
    assert analysis.contrast.tolist() == [0.0, -0.5, 0.9, 0.25]
    assert analysis.passed("reward", 0.0).tolist() == [True, False, True, True]      # I ≥ λ, non-strict
    assert analysis.passed("reward", 0.25).tolist() == [False, False, True, True]
    assert analysis.passed("agency", 0.0).tolist() == [False, True, False, False]
    assert analysis.passed("hybrid", 0.0).tolist() == [True, True, False, False]      # the veto drops reward links
    assert analysis.passed("hybrid", 0.5).tolist() == [False, True, False, False]
    assert analysis.links("reward", 0.25) == {20: [30], 30: [10]}
    assert analysis.links("hybrid", 0.0) == {10: [20, 30]}
    with pytest.raises(ConfigError, match="variant must be one of"):
        analysis.passed("granger", 0.0)


@pytest.fixture(scope="module")
def scene_analysis():
    return analyse_scene_v1(read_highd(builtin_scenes_dir(), STEM), AGENTS, meta=META)


def test_a_built_in_scene_end_to_end(scene_analysis):
    analysis = scene_analysis
    assert analysis.stats["pairs"] == len(analysis.pairs) > 0 and analysis.stats["worlds"] > 0
    document = analysis.document(0.5)
    assert list(document)[:8] == ["scene_id", "convoy_head_id", "convoy_tail_id", "independent_ids",
                                  *LINK_FIELDS.values(), "time_elapsed_in_microseconds"]
    assert document["time_elapsed_in_microseconds"] > 0 and document["threshold"] == 0.5
    assert document["agency_causal_links"] == {"43": [51]}           # the convoy head → tail
    for low, high in ((0.0, 0.5), (0.5, 1.0)):
        strict, loose = analysis.links("reward", high), analysis.links("reward", low)
        assert all(set(e) <= set(loose.get(c, [])) for c, e in strict.items())
        assert analysis.links("agency", low) == analysis.links("agency", high)        # agency ignores λ
    hybrid, agency = analysis.links("hybrid", 0.5), analysis.links("agency", 0.5)
    assert all(set(e) <= set(hybrid.get(c, [])) for c, e in agency.items())
    assert set(document["events"]) == {str(a) for a in AGENTS}


def test_highd_ttc_is_the_ttc_column_of_the_tracks_file():
    ttc = read_highd_ttc(read_highd(builtin_scenes_dir(), STEM))
    with gzip.open(builtin_scenes_dir() / f"{STEM}-tracks.csv.gz", "rt") as handle:
        rows = [row for row in csv.DictReader(handle) if row["id"] == "51"]
    assert ttc[51].tolist() == [float(row["ttc"]) for row in rows] and max(ttc[51]) > 0


def test_cli_writes_one_file_per_threshold_resumes_and_evaluates_each_variant(tmp_path, capsys, scene_analysis):
    out = tmp_path / "v1"
    argv = ["analyse", "--method", "v1", "--scenes", str(META_PATH), "--threshold", "0", "0.5", "--out", str(out),
            "--no-time", "--quiet"]
    assert main(argv) == 0
    files = [out / "0" / f"{STEM}.json", out / "0.5" / f"{STEM}.json"]
    assert files[1].read_text(encoding="utf-8") == json.dumps(scene_analysis.document(0.5, include_time=False),
                                                               separators=(",", ":"), ensure_ascii=False)
    stamps = [f.stat().st_mtime_ns for f in files]
    assert main(argv) == 0 and [f.stat().st_mtime_ns for f in files] == stamps     # finished: skipped
    capsys.readouterr()
    assert main(["evaluate", str(out / "0"), str(out / "0.5"), "--field", "agency_causal_links"]) == 0
    report = capsys.readouterr().out
    assert "links: agency_causal_links" in report and "λ=0.5" in report
    assert main(["evaluate", str(out / "0")]) == 2
    assert "pick one with --field" in capsys.readouterr().err


@pytest.mark.parametrize("options, message", [
    (["--twin", "both"], "--twin only applies to --method v2"),
    (["--recording", "x:1"], "--method v1 analyses convoy scenes"),
])
def test_cli_rejects_what_v1_does_not_do(tmp_path, capsys, options, message):
    assert main(["analyse", "--method", "v1", *options, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err
    assert main(["analyse", "--uniform-ttc", "--demo"]) == 2
    assert "--uniform-ttc only applies to --method v1" in capsys.readouterr().err
