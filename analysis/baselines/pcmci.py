"""PCMCI (Runge et al. 2019) with partial-correlation tests, from tigramite: a baseline (docs/datasets.md, "Baselines").

Lagged links only (``tau_min = 1``, ``tau_max = max_lag`` frames; 25 = 1 s at 25 Hz), ParCorr with analytic
p-values. The PC1 condition-selection stage uses ``pc_alpha = alpha`` rather than ``None`` (which would re-run PC1
for six levels and pick one by AIC): one pass, several times faster, and the α of the benchmark grid then means the
same in both stages. The MCI p-values are corrected by Benjamini–Hochberg over all V²·tau_max lagged links
(tigramite's ``fdr_method="fdr_bh"``, autodependencies included in the pool; its default is no correction): a
summary edge is "any of tau_max lags significant", which uncorrected would be a false edge between independent
series with probability about 1 − (1 − α)^tau_max (72 % at α = 0.05, 25 lags). A link i →(lag τ ≥ 1) j with
corrected p-value ≤ ``alpha`` gives the summary edge i → j; autodependencies are dropped.

Constant variables are left out (ParCorr standardises every series). Collinear variables (a rank-deficient data
matrix, e.g. two identical series) give no edges and a logged warning, as their partial correlations are undefined.
``tau_max`` is lowered to (T − V − 1) // (V + 1), the largest lag at which a regression on every lagged variable
still has residual degrees of freedom (ParCorr's t-test accounts for them, so no further margin is needed); a scene
too short for lag 1 gives no edges and a logged warning. Deterministic: ``seed`` is unused.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats
from tigramite.data_processing import DataFrame
from tigramite.independence_tests.parcorr import ParCorr
from tigramite.pcmci import PCMCI

from .series import varying_part

log = logging.getLogger(__name__)


def pcmci(data: np.ndarray, names: Sequence[str], *, max_lag: int = 25, alpha: float = 0.05,
          seed: int | None = None) -> list[tuple[str, str]]:
    """Edges (cause, effect) with a lagged PCMCI/ParCorr link significant at FDR ``alpha``.

    ``data`` (T, V) one column per variable, frames in order; ``max_lag`` the largest lag tested (frames).
    """
    series, kept = varying_part(data, names)
    if len(kept) < 2:
        return []
    frames, count = series.shape
    tau_max = min(max_lag, (frames - count - 1) // (count + 1))
    if tau_max < 1:
        log.warning("PCMCI: %d frames of %d variables are too few for lag 1; no edges", frames, count)
        return []
    if np.linalg.matrix_rank(series - series.mean(axis=0)) < count:
        log.warning("PCMCI: collinear variables %s; no edges", [names[k] for k in kept])
        return []
    method = PCMCI(DataFrame(series), ParCorr(significance="analytic"), verbosity=0)
    with warnings.catch_warnings():         # scipy's per-test notes on (nearly) constant inputs, thousands per scene
        warnings.simplefilter("ignore", stats.NearConstantInputWarning)
        warnings.simplefilter("ignore", stats.ConstantInputWarning)
        results = method.run_pcmci(tau_min=1, tau_max=tau_max, pc_alpha=alpha, alpha_level=alpha,
                                   fdr_method="fdr_bh")
    linked = (results["graph"][:, :, 1:] == "-->").any(axis=2)
    return [(names[kept[i]], names[kept[j]]) for i in range(count) for j in range(count) if i != j and linked[i, j]]
