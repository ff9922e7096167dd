"""TiMINo (Peters, Janzing & Schölkopf 2013, "Causal inference on time series using restricted structural equation
models"): the "TiMINo" baseline (docs/datasets.md, "Baselines"), our own implementation of its DAG search
(``timino_dag``) with a linear time-series model, no instantaneous effects and a cross-covariance independence test.

Model: every variable is a linear function of lags 1…p (frames) of its parents and of itself, plus noise that is
independent over time and across variables::

    x_k,t = c_k + Σ_{j ∈ parents(k) ∪ {k}} Σ_{τ=1..p} b_kjτ · x_j,t−τ + ε_k,t

Every fit is OLS with an intercept (``numpy.linalg.lstsq``, minimum norm for collinear lags) on the frames
t = p…T−1−p (those with p lags and p leads), the columns standardised first.

**Independence test.** Whether a residual e (of y fitted on regressors B) is independent of a set of series Z
(each at a few time shifts) is tested on its cross-covariances with them: c = Z̃ᵀe, with Z̃ = Z residualised on B
(the part of Z that B does not already explain). Without a dependence, c has covariance σ²·Z̃ᵀZ̃, and the
quadratic form cᵀ(Z̃ᵀZ̃)⁺c / σ̂² is χ²(rank Z̃) asymptotically; we use its finite-sample form, the F-statistic of
adding Z to the fit of y, with F(df₁ = rank Z̃, df₂ = rows − rank [B Z]) p-values (no permutations). This is
the χ² test of the cross-correlations normalised by their covariance, so lags of an autocorrelated series (every
acceleration series is one) are not counted as independent evidence.

1. Causal order, sink first. Among the remaining variables S, k is a sink (causes none of S) iff its noise ε_k,t
   is independent of the other variables of S at every time. Their past (lags 1…p) is among ε_k's regressors, so
   the test looks where a cause shows: k fitted on the lags of all of S, against the present and future
   x_j,t+h (h = 0…p) of every other j ∈ S. If k is a sink, S∖{k} evolves on its own noises, independent of
   ε_k,t; if k → j at lag d, x_j,t+d carries b·ε_k,t. The sink is the variable with the largest p-value (ties:
   the first column). If even that p-value is below ``alpha``, no variable of S fits as a sink: the search is
   **undecided** (the R code's NA) and every ordered pair of S becomes an edge, in both directions, as the
   published protocol does. Otherwise the sink is removed with the rest of S as its
   candidate parents, and the search goes on; the last variable is a source.
2. Pruning. For each sink k and each candidate parent c in column order, k is fitted on its own lags and those of
   the kept parents but c, and tested against c's lags 1…p. A p-value ≥ ``alpha`` (the residual stays
   independent of c's past) drops c for good.

The edges are parent → child for the kept parents, plus the undecided pairs; no self-loops.

The order is p = min(max_lag, (T − 2V) // (4V)) for T frames of V non-constant variables: a sink test has
1 + Vp + (V − 1)(p + 1) coefficients, and the cap keeps them at most half of its T − 2p rows (so the F test has
residual degrees of freedom left; on 251 frames of 7 independent AR(1) series it rejects a true sink at 4 % for
α = 5 %), e.g. p = 8 for a 10 s scene of 7 variables; one order for the whole search. A scene too short for
p = 1 gives no edges and a logged warning. Constant variables are left out (no edges); a fit that leaves no
variance (a perfectly predicted series) counts as independent of anything added.

Differences from the published runs (the authors' R code, which we do not use): the test is ours (above); the
order is capped on short scenes (the published runs used 25 throughout); no 300 s timeout is needed.
Deterministic: ``seed`` is unused.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from scipy import stats

from .series import varying_part

log = logging.getLogger(__name__)

#: Residual sum of squares per row (of a standardised column) below which a fit counts as exact.
_EXACT_FIT = 1.0e-18


def timino(data: np.ndarray, names: Sequence[str], *, max_lag: int = 25, alpha: float = 0.05,
           seed: int | None = None) -> list[tuple[str, str]]:
    """Edges (cause, effect) of the TiMINo DAG search at significance ``alpha`` (module docstring).

    ``data`` (T, V) one column per variable, frames in order; ``max_lag`` the largest lag of the linear model
    (frames), lowered on short series (module docstring). Undecided variables give edges in both directions.
    """
    series, kept = varying_part(data, names)
    if len(kept) < 2:
        return []
    frames, count = series.shape
    order = min(max_lag, (frames - 2 * count) // (4 * count))  # coefficients ≤ half the rows of a sink test
    if order < 1:
        log.warning("TiMINo: %d frames of %d variables are too few for lag 1; no edges", frames, count)
        return []
    window = _window((series - series.mean(axis=0)) / series.std(axis=0), order)
    sinks, undecided = _causal_order(window, alpha)
    edges = {(parent, sink) for sink, candidates in sinks for parent in _parents(window, sink, candidates, alpha)}
    edges |= {(i, j) for i in undecided for j in undecided if i != j}
    return [(names[kept[i]], names[kept[j]]) for i, j in sorted(edges)]


def _window(series: np.ndarray, order: int) -> np.ndarray:
    """(n, 2·order + 1, V) array of a (T, V) series, n = T − 2·order: [:, order + h] holds x_t+h for the frames
    t = order…T−1−order, h = −order…order."""
    frames = series.shape[0]
    return np.stack([series[order + h:frames - order + h] for h in range(-order, order + 1)], axis=1)


def _shifted(window: np.ndarray, columns: Sequence[int], shifts: range) -> np.ndarray:
    """(n, len(shifts)·len(columns)) regressors: ``columns`` at every shift h of ``shifts`` (frames)."""
    middle = window.shape[1] // 2
    return window[:, [middle + h for h in shifts]][:, :, list(columns)].reshape(window.shape[0], -1)


def _fit(regressors: np.ndarray, y: np.ndarray) -> tuple[float, int]:
    """Residual sum of squares and rank of the OLS fit of (n,) ``y`` on (n, q) ``regressors``."""
    coefficients, _, rank, _ = np.linalg.lstsq(regressors, y, rcond=None)
    residual = y - regressors @ coefficients
    return float(residual @ residual), int(rank)


def _independence_pvalue(y: np.ndarray, base: np.ndarray, added: np.ndarray) -> float:
    """p-value of "the residual of (n,) ``y`` on (n, q) ``base`` is independent of (n, m) ``added``": the F test of
    adding ``added`` to the fit (module docstring)."""
    rss_base, rank_base = _fit(base, y)
    rss_full, rank_full = _fit(np.concatenate([base, added], axis=1), y)
    extra, residual_df = rank_full - rank_base, len(y) - rank_full
    if rss_base <= _EXACT_FIT * len(y) or extra == 0:
        return 1.0
    if rss_full <= _EXACT_FIT * len(y):
        return 0.0
    statistic = (rss_base - rss_full) / extra / (rss_full / residual_df)
    return float(stats.f.sf(statistic, extra, residual_df))


def _with_intercept(regressors: np.ndarray) -> np.ndarray:
    return np.concatenate([np.ones((regressors.shape[0], 1)), regressors], axis=1)


def _sink_pvalue(window: np.ndarray, k: int, remaining: Sequence[int]) -> float:
    """p-value of "k is a sink of ``remaining``": k on the lags of ``remaining`` against the others at leads
    0…p."""
    order = window.shape[1] // 2
    base = _with_intercept(_shifted(window, remaining, range(-order, 0)))
    others = [j for j in remaining if j != k]
    return _independence_pvalue(window[:, order, k], base, _shifted(window, others, range(order + 1)))


def _causal_order(window: np.ndarray, alpha: float) -> tuple[list[tuple[int, tuple[int, ...]]], list[int]]:
    """Sinks in the order found, each with its candidate parents (the variables still remaining then), and the
    variables left undecided (none if the search reached a single variable)."""
    remaining = list(range(window.shape[2]))
    sinks: list[tuple[int, tuple[int, ...]]] = []
    while len(remaining) > 1:
        p_values = [_sink_pvalue(window, k, remaining) for k in remaining]
        best = int(np.argmax(p_values))
        if p_values[best] < alpha:
            return sinks, remaining
        sink = remaining.pop(best)
        sinks.append((sink, tuple(remaining)))
    return sinks, []


def _parents(window: np.ndarray, k: int, candidates: Sequence[int], alpha: float) -> list[int]:
    """The ``candidates`` kept as parents of k: c is dropped when k's residual without c's lags stays independent
    of c's lags 1…p at ``alpha``."""
    order = window.shape[1] // 2
    lags = range(-order, 0)
    parents = list(candidates)
    for c in candidates:
        rest = [q for q in parents if q != c]
        base = _with_intercept(_shifted(window, [k, *rest], lags))
        if _independence_pvalue(window[:, order, k], base, _shifted(window, [c], lags)) >= alpha:
            parents = rest
    return parents
