"""DYNOTEARS baseline (simcars.analysis.baselines.dynotears) on simulated linear SVARs with a known structure."""

import numpy as np
import pytest

from simcars.analysis.baselines.dynotears import acyclicity, dynotears, lagged_design, learn_dynotears

# Truth: lag-1 x0 -> x1 (+0.8), intra-slice x1 -> x2 (+0.7), lag-1 x2 -> x3 (-0.6); unit noise.
TRUE_W = {(1, 2): 0.7}
TRUE_A1 = {(0, 1): 0.8, (2, 3): -0.6}
# Over 30 seeds (T = 500, p = 2, no threshold) the true weights were >= 0.52 in magnitude, every other weight <= 0.18,
# and on white noise every weight <= 0.10: the thresholds below sit between those figures.
SVAR_THRESHOLD = 0.25
NOISE_THRESHOLD = 0.15


def simulate_svar(T=500, seed=0, burn=50):
    rng = np.random.default_rng(seed)
    e = rng.normal(size=(T + burn, 4))
    x = np.zeros_like(e)
    for t in range(1, T + burn):
        x[t, 0] = e[t, 0]
        x[t, 1] = 0.8 * x[t - 1, 0] + e[t, 1]
        x[t, 2] = 0.7 * x[t, 1] + e[t, 2]
        x[t, 3] = -0.6 * x[t - 1, 2] + e[t, 3]
    return x[burn:]


def test_lagged_design_layout():
    data = np.arange(20.0).reshape(10, 2)
    X, Y = lagged_design(data, 3)
    assert X.shape == (7, 2) and Y.shape == (7, 6)
    np.testing.assert_array_equal(X, data[3:])
    for k in (1, 2, 3):                                     # lag-major blocks: columns [x_{t-1} | x_{t-2} | x_{t-3}]
        np.testing.assert_array_equal(Y[:, 2 * (k - 1):2 * k], data[3 - k:10 - k])


def test_acyclicity_function():
    assert acyclicity(np.array([[0.0, 1.0], [0.0, 0.0]])) == pytest.approx(0.0, abs=1e-12)
    assert acyclicity(np.array([[0.0, 1.0], [1.0, 0.0]])) > 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_svar_structure_and_signs(seed):
    W, A = learn_dynotears(simulate_svar(seed=seed), p=2, w_threshold=SVAR_THRESHOLD)
    assert W.shape == (4, 4) and A.shape == (2, 4, 4)
    assert np.all(np.diag(W) == 0)
    assert {tuple(ij) for ij in np.argwhere(W != 0)} == set(TRUE_W)
    assert {tuple(ij) for ij in np.argwhere(A[0] != 0)} == set(TRUE_A1)
    assert not np.any(A[1])                                 # nothing at lag 2
    for (i, j), w in TRUE_W.items():
        assert np.sign(W[i, j]) == np.sign(w) and abs(W[i, j] - w) < 0.2
    for (i, j), w in TRUE_A1.items():
        assert np.sign(A[0][i, j]) == np.sign(w) and abs(A[0][i, j] - w) < 0.2


def test_published_defaults_acyclic_and_contain_truth():
    W, A = learn_dynotears(simulate_svar(seed=3), p=2)      # w_threshold 0.01: small spurious weights may survive
    assert acyclicity(W) <= 1e-8
    support = (W != 0).astype(float)                        # a DAG: the support is nilpotent
    assert not np.any(np.linalg.matrix_power(support, 4))
    assert W[1, 2] > 0.5 and A[0][0, 1] > 0.5 and A[0][2, 3] < -0.4
    assert W[2, 1] == 0                                     # the intra-slice edge is oriented x1 -> x2


def test_white_noise_gives_no_edges():
    rng = np.random.default_rng(7)
    z = rng.normal(size=(500, 4))
    W, A = learn_dynotears(z, p=2, w_threshold=0.0)
    assert max(np.abs(W).max(), np.abs(A).max()) < NOISE_THRESHOLD
    W, A = learn_dynotears(z, p=2, w_threshold=NOISE_THRESHOLD)
    assert not np.any(W) and not np.any(A)
    # and the estimated SVAR weights are well above the noise level, so the threshold separates the two
    Ws, As = learn_dynotears(simulate_svar(seed=0), p=2, w_threshold=0.0)
    assert min(Ws[1, 2], As[0][0, 1], -As[0][2, 3]) > 2 * NOISE_THRESHOLD


def test_baseline_interface_names_no_self_loops_deterministic():
    data = simulate_svar(seed=4)
    names = ["a", "b", "c", "d"]
    edges = dynotears(data, names, max_lag=2, alpha=0.05, seed=0)
    assert all(isinstance(u, str) and isinstance(v, str) for u, v in edges)
    assert all(u != v for u, v in edges)
    assert len(edges) == len(set(edges))
    assert {("a", "b"), ("b", "c"), ("c", "d")} <= set(edges)
    W, A = learn_dynotears(data, p=2)                       # the summary edges are exactly the fitted support
    support = (W != 0) | np.any(A != 0, axis=0)
    assert set(edges) == {(names[i], names[j]) for i, j in np.argwhere(support) if i != j}
    assert dynotears(data, names, max_lag=2, alpha=0.9, seed=123) == edges   # alpha ignored, seed unused


def test_baseline_default_lag_25_on_scene_sized_input():
    rng = np.random.default_rng(11)
    data = np.cumsum(rng.normal(scale=0.1, size=(250, 3)), axis=0) + [20.0, 25.0, 30.0]   # velocity-like random walks
    data[1:, 1] += 0.5 * data[:-1, 0] - 0.5 * data[1:, 0]    # lag-1 coupling 0 -> 1 on top of the walks
    W, A = learn_dynotears(data)                             # published parameters: p = 25
    assert W.shape == (3, 3) and A.shape == (25, 3, 3)
    assert acyclicity(W) <= 1e-8
    edges = dynotears(data, ["v0", "v1", "v2"])
    assert all(u != v for u, v in edges) and set(edges) <= {(u, v) for u in ("v0", "v1", "v2")
                                                             for v in ("v0", "v1", "v2")}
    support = (W != 0) | np.any(A != 0, axis=0)
    assert set(edges) == {(f"v{i}", f"v{j}") for i, j in np.argwhere(support) if i != j}


def test_rejects_short_or_bad_input():
    with pytest.raises(ValueError):
        learn_dynotears(np.zeros((5, 2)), p=5)
    bad = np.ones((50, 2))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError):
        learn_dynotears(bad, p=2)
    with pytest.raises(ValueError):
        dynotears(np.ones((50, 2)), ["only_one"], max_lag=2)
