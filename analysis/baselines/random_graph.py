"""The "Random" baseline (docs/datasets.md, "Baselines"): each ordered pair of distinct variables is an edge with
probability 0.5.

As published, one uniform draw is made for every ordered pair including self-pairs (a V × V matrix, row = cause),
an edge where the draw exceeds 0.5, and self-loops are dropped. Unlike the published (unseeded) runs, the draws come
from ``numpy.random.default_rng(seed)``, so a seed always gives the same graph. The data values, ``max_lag`` and
``alpha`` are unused; only the number of variables matters.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .series import check_series


def random_graph(data: np.ndarray, names: Sequence[str], *, max_lag: int = 25, alpha: float = 0.05,
                 seed: int | None = None) -> list[tuple[str, str]]:
    """Edges (cause, effect) drawn with probability 0.5 per ordered pair of distinct variables, seeded by ``seed``."""
    check_series(data, names)
    draws = np.random.default_rng(seed).random((len(names), len(names)))
    return [(names[i], names[j]) for i in range(len(names)) for j in range(len(names))
            if i != j and draws[i, j] > 0.5]
