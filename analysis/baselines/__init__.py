"""Causal-discovery baselines of the paper's comparison (docs/datasets.md, "Baselines"), run on the per-scene time
series of ``simcars scenes --series`` (columns ``c0.X`` head, ``c1.X`` tail, ``i0.X``… independents).

Every baseline is a function ``(data, names, *, max_lag, alpha, seed) -> list[(cause, effect)]``: ``data`` a (T, V)
float array (one column per variable, frames in order), ``names`` the V column names; it returns the directed
summary edges between distinct variables (no self-loops). The baselines: ``granger`` (multivariate Granger
causality), ``pcmci`` (PCMCI with partial correlations), ``timino`` (TiMINo's DAG search, linear, our own
implementation), ``dynotears`` and ``random``.

``BASELINES`` maps a name to (function, variable suffix of the series it runs on). It is built on first access, so
that ``series`` and ``scoring`` do not load statsmodels and tigramite (the ``benchmark`` extra).
"""

from __future__ import annotations

__all__ = ["BASELINES"]


def _registry() -> dict:
    from . import dynotears, granger, pcmci, random_graph, timino

    # the variables of the published comparison: ``a`` acceleration, ``v`` velocity
    return {
        "granger": (granger.granger, "a"),
        "pcmci": (pcmci.pcmci, "a"),
        "timino": (timino.timino, "a"),
        "dynotears": (dynotears.dynotears, "v"),
        "random": (random_graph.random_graph, "v"),
    }


def __getattr__(name: str):
    if name == "BASELINES":
        globals()["BASELINES"] = registry = _registry()
        return registry
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
