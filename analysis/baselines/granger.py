"""Multivariate (conditional) Granger causality: the "GrangerMV" baseline (docs/datasets.md, "Baselines"), with
statsmodels.

One VAR (OLS, with a constant) is fitted on all non-constant variables; its order p is the AIC minimum over
1…max_lag (frames; 25 = 1 s at 25 Hz), compared on a common sample. For every ordered pair i → j,
``VARResults.test_causality(j, i, kind="f")`` tests that the p lag coefficients of i in j's equation are all zero,
conditioned on every other variable; the V(V−1) p-values are corrected by Benjamini–Hochberg at ``alpha`` and a
rejected null gives the edge i → j.

Differences from the published MATLAB MVGC v1.0 runs:

* order selection by AIC over full OLS fits, not MVGC's LWR information-criteria regression. The order is at least 1
  (an AIC minimum at 0 lags is replaced by the best order ≥ 1) and at most (T − 2) // (2V + 1), so that each
  equation's 1 + Vp coefficients are at most half of its T − p observations: the OLS residual covariance shrinks by
  about −V·ln(1 − Vp/n) in log-determinant, which overtakes AIC's penalty 2V²p/n once Vp/n ≳ 0.8, and AIC then
  picks the largest order tried (seen on 251 frames of 7 independent AR(1) series with 25 lags: a 10 s scene);
* the statistic is the Wald F test on the full model's coefficients (F(p, V·df_resid)), not the log ratio of
  residual variances from MVGC's autocovariance route with Geweke's χ² and nobs hard-coded to 1000;
* a mutually significant pair keeps both directions (MVGC's graph conversion kept only one);
* constant variables are left out (no edges), instead of failing the whole scene; a VAR that still cannot be
  fitted (too few frames, singular regressors) gives no edges and a logged warning, as the published failed runs
  (75 of 115 graphs empty at α = 0.05) left their scenes empty;
* deterministic: ``seed`` is unused.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from statsmodels.stats.multitest import multipletests
from statsmodels.tsa.api import VAR

from .series import varying_part

log = logging.getLogger(__name__)


def granger(data: np.ndarray, names: Sequence[str], *, max_lag: int = 25, alpha: float = 0.05,
            seed: int | None = None) -> list[tuple[str, str]]:
    """Edges (cause, effect) significant by conditional Granger tests at FDR ``alpha`` (BH over all pairs).

    ``data`` (T, V) one column per variable, frames in order; ``max_lag`` the largest VAR order tried (frames),
    lowered on short series (see the module docstring).
    """
    series, kept = varying_part(data, names)
    if len(kept) < 2:
        return []
    frames, count = series.shape
    largest = min(max_lag, (frames - 2) // (2 * count + 1))  # coefficients ≤ half the observations
    if largest < 1:
        log.warning("Granger: %d frames of %d variables are too few for a VAR of order 1; no edges", frames, count)
        return []
    try:
        model = VAR(series)
        aic = model.select_order(largest).ics["aic"]  # orders 0…largest
        order = 1 + int(np.argmin(aic[1:]))
        results = model.fit(order)
        pairs = [(i, j) for i in range(count) for j in range(count) if i != j]
        p_values = [results.test_causality(j, i, kind="f").pvalue for i, j in pairs]
    except (np.linalg.LinAlgError, ValueError) as error:
        log.warning("Granger: the VAR cannot be fitted (%s); no edges", error)
        return []
    if not np.all(np.isfinite(p_values)):
        log.warning("Granger: non-finite p-values (degenerate VAR); no edges")
        return []
    rejected = multipletests(p_values, alpha=alpha, method="fdr_bh")[0]
    return [(names[kept[i]], names[kept[j]]) for (i, j), significant in zip(pairs, rejected) if significant]
