"""Causal-discovery baselines: recovery on simulated VARs, the Random graph, the adjacent scores (docs/datasets.md) and
the series reader."""

from __future__ import annotations

import importlib
import json
import logging

import numpy as np
import pytest

from simcars.analysis.baselines.random_graph import random_graph
from simcars.analysis.baselines.scoring import (
    agent_links,
    aggregate,
    pooled_counts,
    scene_links,
    scene_result,
    score_scene,
)
from simcars.analysis.baselines.series import read_series
from simcars.analysis.evaluation import Counts, clean_counts, directed_counts, read_scene_links
from simcars.replay.builtin import builtin_dir
from simcars.replay.errors import ConfigError, RecordingFormatError
from simcars.replay.files import find_recording
from simcars.replay.highd import read_highd_tables
from simcars.replay.scenes import extract_convoy_scenes, scene_series_csv

NAMES = ["x", "y", "z"]

def _baseline(name: str):
    """The baseline function ``name`` of its module (statsmodels and tigramite come with the test extra)."""
    return getattr(importlib.import_module(f"simcars.analysis.baselines.{name}"), name)


def _var(seed: int, frames: int = 300) -> np.ndarray:
    """x → y at lag 2 (weight 0.6); x, y, z each AR(1); z independent; unit Gaussian noise."""
    noise = np.random.default_rng(seed).standard_normal((frames, 3))
    data = np.zeros((frames, 3))
    for t in range(frames):
        data[t] = noise[t]
        if t >= 1:
            data[t] += np.array([0.5, 0.3, 0.4]) * data[t - 1]
        if t >= 2:
            data[t, 1] += 0.6 * data[t - 2, 0]
    return data


@pytest.mark.parametrize("name", ["granger", "pcmci"])
def test_lagged_link_is_recovered_with_its_direction(name):
    method = _baseline(name)
    false_edges = 0
    for seed in range(5):
        edges = method(_var(seed), NAMES, max_lag=5, alpha=0.05, seed=seed)
        assert ("x", "y") in edges
        assert ("y", "x") not in edges
        false_edges += len(set(edges) - {("x", "y")})
    assert false_edges <= 2  # 5 false candidates per run, FDR 5 %: about 0.1 expected per run (0.075-0.225 seen)


@pytest.mark.parametrize("name", ["granger", "pcmci"])
def test_independent_white_noise_gives_rare_edges(name):
    method = _baseline(name)
    # 20 runs of 12 candidate pairs each: under the global null BH at 5 % keeps P(any edge) ≤ 5 % per run.
    runs_with_edges = sum(bool(method(np.random.default_rng(100 + s).standard_normal((300, 4)), list("abcd"),
                                      max_lag=5, alpha=0.05, seed=s)) for s in range(20))
    assert runs_with_edges <= 4  # Binomial(20, 0.05): P(≥ 5) ≈ 0.3 %


@pytest.mark.parametrize("name", ["granger", "pcmci"])
def test_degenerate_input_gives_no_edges_and_a_warning(name, caplog):
    method = _baseline(name)
    with caplog.at_level(logging.WARNING):
        assert method(_var(0, frames=6), NAMES, max_lag=25, alpha=0.05, seed=0) == []
    assert "no edges" in caplog.text
    constant = _var(1)
    constant[:, 2] = 3.0
    edges = method(constant, NAMES, max_lag=5, alpha=0.05, seed=0)
    assert ("x", "y") in edges and all("z" not in pair for pair in edges)
    with pytest.raises(ConfigError, match="finite"):
        method(np.full((50, 3), np.nan), NAMES, max_lag=5, alpha=0.05, seed=0)


def test_short_scene_lowers_the_order_instead_of_failing():
    # 100 frames of 3 variables: Granger's order at most (100 − 2) // 7 = 14, PCMCI's tau_max (100 − 4) // 4 = 24
    for name in ("granger", "pcmci"):
        assert ("x", "y") in _baseline(name)(_var(3, frames=100), NAMES, max_lag=25, alpha=0.05, seed=0)


def test_scene_sized_var_keeps_a_usable_order():
    # A 10 s scene: 251 frames, 7 variables, max lag 25. Uncapped, AIC picks order 25 (residual df 49 of 225) on
    # most seeds and finds v0 → v1 on 3 of these 6 seeds; capped at (251 − 2) // 15 = 16 it finds it on all 6.
    granger = _baseline("granger")
    names = [f"v{k}" for k in range(7)]
    found = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        data = rng.standard_normal((251, 7))
        for t in range(1, 251):
            data[t] += 0.5 * data[t - 1]
            if t >= 2:
                data[t, 1] += 0.6 * data[t - 2, 0]
        found += ("v0", "v1") in granger(data, names, max_lag=25, alpha=0.05, seed=seed)
    assert found >= 5


def test_random_graph_is_seeded_and_has_no_self_loops():
    names = [f"v{k}" for k in range(7)]
    data = np.zeros((10, 7))
    first = random_graph(data, names, max_lag=25, alpha=0.05, seed=4)
    assert first == random_graph(data, names, max_lag=25, alpha=0.05, seed=4)
    assert first != random_graph(data, names, max_lag=25, alpha=0.05, seed=5)
    assert all(cause != effect for cause, effect in first)
    counts = [len(random_graph(data, names, max_lag=25, alpha=0.05, seed=s)) for s in range(200)]
    assert np.mean(counts) == pytest.approx(21.0, abs=1.0)  # 42 ordered pairs × 0.5


def test_registry_names_each_baseline_and_its_variable():
    granger = _baseline("granger")
    _baseline("pcmci")
    from simcars.analysis.baselines import BASELINES

    assert {name: variable for name, (_, variable) in BASELINES.items()} == {"granger": "a", "pcmci": "a",
                                                                             "timino": "a", "dynotears": "v",
                                                                             "random": "v"}
    assert BASELINES["granger"][0] is granger


NODES = ["c0.a", "c1.a", "i0.a", "i1.a"]  # n = 4: n(n−1)/2 − 1 = 5 negatives


def test_scene_scores_by_hand():
    scores = score_scene([("c1.a", "c0.a"), ("i0.a", "c1.a"), ("c1.a", "i0.a"), ("i1.a", "i1.a")], NODES)
    # adjacent: pairs {c0,c1} (TP), {i0,c1} (FP) → P 1/2, R 1, F1 2/3, fallout 1/5
    a = scores.adjacent
    assert (a.tp, a.fp, a.fn) == (1, 1, 0)
    assert (a.precision, a.recall, a.f1, a.fallout) == pytest.approx((0.5, 1.0, 2 / 3, 0.2))
    # oriented: c1→c0, i0→c1, c1→i0 all FP (the self-loop is dropped) → TP 0 gives P = R = F1 = 0; fallout 3/5
    o = scores.oriented
    assert (o.tp, o.fp, o.fn) == (0, 3, 1)
    assert (o.precision, o.recall, o.f1, o.fallout) == pytest.approx((0.0, 0.0, 0.0, 0.6))
    empty = score_scene([], NODES).adjacent
    assert (empty.precision, empty.recall, empty.f1, empty.fallout) == (0.0, 0.0, 0.0, 0.0)


def test_oriented_fallout_can_exceed_one_and_aggregate_is_population_std():
    every = [(c, e) for c in NODES for e in NODES if c != e]
    full = score_scene(every, NODES)
    assert full.oriented.fallout == pytest.approx(11 / 5) and full.adjacent.fallout == pytest.approx(1.0)
    summary = aggregate([full, score_scene([("c0.a", "c1.a")], NODES)])
    # precision adjacent: 1/6 and 1 → mean 7/12, population std 5/12
    assert summary["adjacent"]["precision"]["mean"] == pytest.approx(7 / 12)
    assert summary["adjacent"]["precision"]["std"] == pytest.approx(5 / 12)
    assert summary["oriented"]["fallout"]["mean"] == pytest.approx(11 / 10)
    with pytest.raises(ConfigError):
        aggregate([])


def test_scores_need_head_and_tail_and_known_variables():
    with pytest.raises(ConfigError, match="c0"):
        score_scene([], ["i0.a", "c1.a"])
    with pytest.raises(ConfigError, match="q.a"):
        score_scene([("q.a", "c1.a")], NODES)


META = {"scene_id": 1, "convoy_head_id": 43, "convoy_tail_id": 51, "independent_ids": [8, 9]}


def test_edges_become_agent_links_evaluation_reads(tmp_path):
    edges = [("c0.a", "c1.a"), ("i1.a", "c1.a"), ("i1.a", "c0.a"), ("i1.a", "c1.a"), ("c1.a", "c0.a")]
    assert agent_links(edges, NODES, META) == {"43": [51], "9": [51, 43], "51": [43]}
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scene_result(edges, NODES, META, seconds=1.5)))
    from_file = read_scene_links(path)
    in_memory = scene_links(edges, NODES, META, seconds=1.5)
    assert from_file.links == in_memory.links and from_file.seconds == in_memory.seconds == 1.5
    # clean: {43,51} TP, {9,51}, {9,43} FP, TN = 6 − 3; directed: 43→51 TP, three FP, TN = 12 − 4
    assert clean_counts(in_memory) == Counts(1, 2, 0, 3) and directed_counts(in_memory) == Counts(1, 3, 0, 8)
    assert pooled_counts([in_memory, scene_links([], NODES, META)]) == (Counts(1, 2, 1, 8), Counts(1, 3, 1, 19))
    with pytest.raises(ConfigError, match="i2.a"):
        agent_links([("i2.a", "c0.a")], [*NODES, "i2.a"], META)


def test_series_reader_round_trips_a_builtin_scene(tmp_path):
    tables = read_highd_tables(find_recording(builtin_dir("highd"), 1))
    scene = extract_convoy_scenes(tables, 1)[0]
    path = tmp_path / f"{scene.stem}.csv"
    path.write_text(scene_series_csv(scene, tables, ["a", "v"]))
    frames = tables.tracks["frame"]
    window = (frames >= scene.first_frame) & (frames <= scene.last_frame)
    agents = ["c0", "c1", *(f"i{k}" for k in range(len(scene.independent_ids)))]
    for variable, column in (("a", "xAcceleration"), ("v", "xVelocity")):
        data, names = read_series(path, variable)
        assert names == [f"{agent}.{variable}" for agent in agents]
        assert data.shape == (scene.last_frame - scene.first_frame + 1, len(agents))
        for k, track_id in enumerate(scene.agent_ids):
            np.testing.assert_array_equal(data[:, k], tables.tracks[column][window & (tables.tracks["id"] == track_id)])


def test_series_reader_errors_name_the_file_and_column(tmp_path):
    missing = tmp_path / "missing.csv"
    with pytest.raises(RecordingFormatError, match="missing.csv"):
        read_series(missing, "a")
    no_tail = tmp_path / "no_tail.csv"
    no_tail.write_text("time_index,c0.a,i0.a\n0,1.0,2.0\n")
    with pytest.raises(RecordingFormatError, match=r"no_tail.csv, column 'c1.a'"):
        read_series(no_tail, "a")
    bad = tmp_path / "bad.csv"
    bad.write_text("time_index,c0.a,c1.a\n0,1.0,2.0\n1,x,2.0\n")
    with pytest.raises(RecordingFormatError, match=r"bad.csv, column 'c0.a', row 2"):
        read_series(bad, "a")
    with pytest.raises(ConfigError, match="'q'"):
        read_series(bad, "q")
