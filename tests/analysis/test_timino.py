"""TiMINo baseline (simcars.analysis.baselines.timino) on simulated linear VARs with a known structure."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from simcars.analysis.baselines import BASELINES
from simcars.analysis.baselines.timino import timino
from simcars.replay.errors import ConfigError

ALPHA = 0.05


def _simulate(seed: int, frames: int, lag1: np.ndarray, lag2: np.ndarray,
              same_frame: np.ndarray | None = None) -> np.ndarray:
    """(frames, V) series x_t = lag1·x_t−1 + lag2·x_t−2 + same_frame·x_t + e_t from zeros before the start, e_t unit
    Gaussian; the (V, V) matrices have a row per effect and a column per cause (``same_frame`` acyclic)."""
    count = len(lag1)
    mix = np.linalg.inv(np.eye(count) - (np.zeros((count, count)) if same_frame is None else same_frame))
    noise = np.random.default_rng(seed).standard_normal((frames, count))
    data = np.zeros((frames + 2, count))
    for t in range(frames):
        data[t + 2] = mix @ (lag1 @ data[t + 1] + lag2 @ data[t] + noise[t])
    return data[2:]


def _var(seed: int, frames: int = 300, feedback: float = 0.0, instantaneous: float = 0.0) -> np.ndarray:
    """(frames, 3) columns x, y, z, each AR(1) (0.5, 0.3, 0.4): x → y and x → z at lag 2 (weight 0.6),
    ``feedback`` y → x at lag 2, ``instantaneous`` x → y in the same frame."""
    lag2 = np.array([[0.0, feedback, 0.0], [0.6, 0.0, 0.0], [0.6, 0.0, 0.0]])
    same_frame = np.zeros((3, 3))
    same_frame[1, 0] = instantaneous
    return _simulate(seed, frames, np.diag([0.5, 0.3, 0.4]), lag2, same_frame)


def test_two_variable_var_gives_its_direction():
    # x → y found on every seed; the exact graph needs the true sink y to pass its test (≈ 95 % at α = 5 %, 20 of
    # 20 seeds seen) and x not to be pruned; y → x would appear only in an undecided search.
    exact = 0
    for seed in range(10):
        edges = timino(_var(seed)[:, :2], ["x", "y"], max_lag=5, alpha=ALPHA, seed=seed)
        assert ("x", "y") in edges
        exact += edges == [("x", "y")]
    assert exact >= 8  # Binomial(10, 0.95): P(≤ 7) ≈ 1 %


def test_independent_series_give_no_link():
    # a false edge needs the pruning test of the second variable to reject (≈ α) or both sink tests (≈ α²)
    runs_with_links = 0
    for seed in range(20):
        series = _simulate(100 + seed, 300, 0.5 * np.eye(2), np.zeros((2, 2)))  # AR(1): own lags matter
        runs_with_links += bool(timino(series, ["x", "y"], max_lag=5, alpha=ALPHA, seed=seed))
    assert runs_with_links <= 3  # Binomial(20, 0.055): P(≥ 4) ≈ 2 %


@pytest.mark.parametrize("coupling", [{"feedback": 0.5}, {"instantaneous": 0.8}])
def test_no_sink_is_undecided_and_gives_both_directions(coupling):
    # feedback (a cycle) and a same-frame effect both break TiMINo's DAG model without instantaneous effects:
    # each variable's noise shows in the other's present or future, so neither passes as a sink
    for seed in range(5):
        edges = timino(_var(seed, **coupling)[:, :2], ["x", "y"], max_lag=5, alpha=ALPHA, seed=seed)
        assert edges == [("x", "y"), ("y", "x")]


def test_sinks_found_before_an_undecided_pair_keep_their_pruned_parents():
    # z (driven by x only) is a sink of {x, y, z}; the feedback pair x ↔ y left after it has no sink
    exact = 0
    for seed in range(10):
        edges = timino(_var(seed, feedback=-0.6), ["x", "y", "z"], max_lag=5, alpha=ALPHA, seed=seed)
        assert {("x", "y"), ("y", "x"), ("x", "z")} <= set(edges)
        exact += edges == [("x", "y"), ("x", "z"), ("y", "x")]
    assert exact >= 7  # 88 of 100 seeds exact; otherwise z failed its sink test and everything is two-way


def test_scene_sized_series_keep_a_usable_order():
    # a 10 s scene: 251 frames of 7 AR(1) variables, v0 → v1 at lag 2, max lag 25 lowered to (251 − 14) // 28 = 8
    names = [f"v{k}" for k in range(7)]
    lag2 = np.zeros((7, 7))
    lag2[1, 0] = 0.6
    for seed in range(4):
        edges = timino(_simulate(seed, 251, 0.5 * np.eye(7), lag2), names, max_lag=25, alpha=ALPHA, seed=seed)
        assert ("v0", "v1") in edges and ("v1", "v0") not in edges
        assert len(edges) <= 7  # not undecided (42 two-way edges); ≈ 1 false edge per run from 21 pruning tests


def test_deterministic_and_seed_unused():
    data = _var(7)
    first = timino(data, ["x", "y", "z"], max_lag=5, alpha=ALPHA, seed=1)
    assert first == timino(data, ["x", "y", "z"], max_lag=5, alpha=ALPHA, seed=2)
    assert BASELINES["timino"] == (timino, "a")


def test_degenerate_input_gives_no_edges_and_a_warning(caplog):
    with caplog.at_level(logging.WARNING):
        assert timino(_var(0, frames=12), ["x", "y", "z"], max_lag=25, alpha=ALPHA, seed=0) == []
    assert "no edges" in caplog.text
    constant = _var(1)
    constant[:, 2] = 3.0
    edges = timino(constant, ["x", "y", "z"], max_lag=5, alpha=ALPHA, seed=0)
    assert ("x", "y") in edges and all("z" not in pair for pair in edges)
    assert timino(constant[:, 1:], ["y", "z"], max_lag=5, alpha=ALPHA, seed=0) == []  # one varying variable


@pytest.mark.parametrize("data, names, message", [
    (np.full((50, 2), np.nan), ["x", "y"], "finite"),
    (np.zeros((50, 3)), ["x", "y"], "shape"),
    (np.zeros((50, 2)), ["x", "x"], "distinct"),
])
def test_bad_input_raises_config_error(data, names, message):
    with pytest.raises(ConfigError, match=message):
        timino(data, names, max_lag=5, alpha=ALPHA, seed=0)
