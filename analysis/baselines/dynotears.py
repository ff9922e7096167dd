"""DYNOTEARS baseline (Pamfil et al. 2020, "DYNOTEARS: Structure Learning from Time-Series Data", AISTATS).

A structural VAR of order ``p`` is fitted to one multivariate time series ``x_t`` (d variables)::

    x_t = x_t W + x_{t-1} A_1 + ... + x_{t-p} A_p + noise

``W`` (d×d) holds the intra-slice (contemporaneous) weights and must describe a DAG, ``A_k`` (d×d) the inter-slice
weights of lag k. Stacking the rows t = p..T−1 as ``X`` (n×d, n = T−p) and their lags as ``Y`` (n×p·d, lag-major:
columns ``[x_{t-1} | x_{t-2} | ... | x_{t-p}]``) and ``A = [A_1; ...; A_p]`` (p·d×d), the score is::

    F(W, A) = 1/(2n) ‖X − XW − YA‖²_F + λ_w ‖W‖₁ + λ_a ‖A‖₁     subject to  h(W) = tr(exp(W∘W)) − d = 0

It is solved as in NOTEARS: W = W⁺ − W⁻ and A = A⁺ − A⁻ with non-negative parts (so the L1 terms become linear),
each augmented-Lagrangian subproblem ``F + ρ/2·h² + α·h`` minimised by L-BFGS-B (scipy defaults) with bounds
``[0, ∞)`` and the diagonal of W⁺/W⁻ fixed to 0; ρ is multiplied by 10 (up to 1e20) until h has dropped below
0.25 × its previous value, then α += ρ·h; the dual ascent stops once h ≤ h_tol or after max_iter steps. Finally
every weight (in W *and* in A) with absolute value below ``w_threshold`` is set to 0.

Defaults are the parameters of the published GCE runs (docs/datasets.md, "Baselines"): causalnex
``from_pandas_dynamic(p=25, w_threshold=0.01, lambda_w=0.05, lambda_a=0.05)`` with its defaults ``max_iter=100,
h_tol=1e-8``.

Data preparation: **no standardisation and no centring**. causalnex's ``from_pandas_dynamic`` passes the raw column
values straight to the optimiser (it only cuts the frame at gaps of the integer index and builds the lag matrix),
and the model has no intercept; we do the same so that the baseline reproduces the published runs. Consequences
worth knowing: the penalties λ and the threshold act on weights in the data's units, so a variable with a large
scale (velocities of ~20–35 m/s) is penalised relatively less than in a standardised fit, and the mean of each series
is carried by the lag weights (a velocity series is explained almost entirely by its own lag-1 term). Standardise
the columns yourself before calling :func:`learn_dynotears` if you want the scale-free variant.

This is an independent implementation (causalnex does not install on Python 3.11 / numpy 2). The loss and gradient
are evaluated together in one vectorised pass (two (n × (d+pd)) matrix products and one d×d matrix exponential per
evaluation), there is no Python loop over weights.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla
import scipy.optimize as sopt

__all__ = ["learn_dynotears", "dynotears", "lagged_design", "acyclicity"]

_RHO_MAX = 1e20


def lagged_design(data: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray]:
    """``(X, Y)`` of a (T, d) series: X = rows t = p..T−1, Y = (n, p·d) with block k−1 holding x_{t−k}."""
    data = np.asarray(data, dtype=float)
    T = data.shape[0]
    X = data[p:]
    Y = np.concatenate([data[p - k:T - k] for k in range(1, p + 1)], axis=1) if p else np.empty((T, 0))
    return X, Y


def acyclicity(W: np.ndarray) -> float:
    """NOTEARS acyclicity h(W) = tr(exp(W∘W)) − d (0 exactly for a DAG, > 0 otherwise)."""
    W = np.asarray(W, dtype=float)
    return float(np.trace(sla.expm(W * W)) - W.shape[0])


def learn_dynotears(data, p: int = 25, lambda_w: float = 0.05, lambda_a: float = 0.05, w_threshold: float = 0.01,
                    max_iter: int = 100, h_tol: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """Fit DYNOTEARS to a (T, d) series (raw values, see the module docstring) and return ``(W, A)``.

    ``W`` is (d, d) with W[i, j] the contemporaneous weight of x_i on x_j (zero diagonal, acyclic up to h_tol);
    ``A`` is (p, d, d) with A[k−1][i, j] the weight of x_i at lag k on x_j. Weights with |w| < w_threshold are 0.
    Deterministic (zero initialisation, no randomness). Raises ValueError if T ≤ p or the data are not finite.
    """
    data, p = _checked_series(data, p)
    d = data.shape[1]
    X, Y = lagged_design(data, p)
    n = X.shape[0]
    Z = np.concatenate([X, Y], axis=1)          # regressors, (n, (p+1)·d); B = [W; A] so the residual is X − Z B
    m = (p + 1) * d                              # rows of B
    dd = d * d
    half = m * d                                 # size of B; theta = [B⁺ (row-major), B⁻ (row-major)]
    pen = np.concatenate([np.full(dd, lambda_w), np.full(half - dd, lambda_a)])
    pen = np.concatenate([pen, pen])
    bounds = np.zeros((2 * half, 2))
    bounds[:, 1] = np.inf
    diag = np.arange(d) * (d + 1)                # flat indices of W's diagonal in the B block
    bounds[diag, 1] = 0.0
    bounds[half + diag, 1] = 0.0
    bounds = sopt.Bounds(bounds[:, 0], bounds[:, 1])
    inv_n = 1.0 / n

    def objective(theta: np.ndarray, rho: float, alpha: float) -> tuple[float, np.ndarray]:
        B = (theta[:half] - theta[half:]).reshape(m, d)
        W = B[:d]
        R = X - Z @ B
        E = sla.expm(W * W)
        h = np.trace(E) - d
        f = 0.5 * inv_n * np.einsum("ij,ij->", R, R) + 0.5 * rho * h * h + alpha * h + pen @ theta
        G = -inv_n * (Z.T @ R)
        G[:d] += (rho * h + alpha) * 2.0 * W * E.T
        g = G.ravel()
        return f, np.concatenate([g, -g]) + pen

    def h_of(theta: np.ndarray) -> float:
        W = (theta[:dd] - theta[half:half + dd]).reshape(d, d)
        return acyclicity(W)

    theta = _augmented_lagrangian(objective, h_of, np.zeros(2 * half), bounds, max_iter, h_tol)
    B = (theta[:half] - theta[half:]).reshape(m, d)
    B[np.abs(B) < w_threshold] = 0.0
    W = B[:d].copy()
    A = B[d:].reshape(p, d, d).copy()
    return W, A


def _checked_series(data, p: int) -> tuple[np.ndarray, int]:
    """``learn_dynotears``'s checked (T, d) float series and lag count p (ValueError otherwise)."""
    data = np.asarray(data, dtype=float)
    if data.ndim != 2:
        raise ValueError(f"data must be a (T, d) array, got shape {data.shape}")
    T, d = data.shape
    p = int(p)
    if p < 0:
        raise ValueError("p must be >= 0")
    if d == 0 or T <= p:
        raise ValueError(f"need more than p = {p} frames of at least one variable, got shape {data.shape}")
    if not np.all(np.isfinite(data)):
        raise ValueError("data contain NaN or infinite values")
    return data, p


def _augmented_lagrangian(objective, h_of, theta: np.ndarray, bounds, max_iter: int, h_tol: float) -> np.ndarray:
    """The augmented-Lagrangian outer loop of NOTEARS from ``theta``: L-BFGS-B on ``objective(theta, rho, alpha)``,
    raising rho tenfold (up to _RHO_MAX) until the acyclicity ``h_of`` falls below a quarter of its last value."""
    rho, alpha, h = 1.0, 0.0, np.inf
    for _ in range(max_iter):
        while True:
            cand = sopt.minimize(objective, theta, args=(rho, alpha), jac=True, method="L-BFGS-B", bounds=bounds).x
            h_cand = h_of(cand)
            if h_cand > 0.25 * h and rho < _RHO_MAX:
                rho *= 10.0
                if rho < _RHO_MAX:
                    continue
            break
        theta, h = cand, h_cand
        alpha += rho * h
        if h <= h_tol:
            break
    return theta


def dynotears(data, names: Sequence[str], *, max_lag: int = 25, alpha=None, seed: int = 0) -> list[tuple[str, str]]:
    """Baseline interface (see :mod:`simcars.analysis.baselines`): DYNOTEARS summary edges of a (T, V) series.

    Runs :func:`learn_dynotears` with p = ``max_lag`` and the published parameters (λ_w = λ_a = 0.05,
    w_threshold = 0.01, max_iter 100, h_tol 1e-8) on the raw columns, and returns (names[i], names[j]) for every
    i ≠ j with a nonzero intra-slice W[i, j] or a nonzero lagged A[k][i, j] for any lag k, sorted by (i, j).
    ``alpha`` is ignored, as in the published runs (DYNOTEARS has no significance level; every α folder of the GCE
    comparison holds the same graph). ``seed`` is unused: the fit is deterministic.
    """
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] != len(names):
        raise ValueError(f"data shape {data.shape} does not match {len(names)} names")
    W, A = learn_dynotears(data, p=max_lag)
    support = (W != 0) | np.any(A != 0, axis=0)
    np.fill_diagonal(support, False)
    return [(names[i], names[j]) for i, j in zip(*np.nonzero(support))]
