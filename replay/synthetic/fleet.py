"""Vehicle classes of the synthetic recordings and their box sizes.

Class names are the datasets' own, lower case (highD ``car``/``truck``; exiD ``car``/``van``/``truck``; inD
``car``/``truck_bus``/``bicycle``/``pedestrian``). Sizes are drawn uniformly from the ranges below (m).
"""

from __future__ import annotations

import numpy as np

#: (length range, width range) in metres per vehicle class.
SIZE_RANGES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "car": ((3.8, 5.2), (1.7, 2.0)),
    "van": ((5.0, 6.5), (1.9, 2.2)),
    "truck": ((8.0, 18.0), (2.5, 2.5)),
    "truck_bus": ((8.0, 13.0), (2.5, 2.55)),
}

#: Classes drawn without a box (inD's vulnerable road users): length = width = 0.
VULNERABLE_CLASSES = ("bicycle", "pedestrian")

#: Classes that drive like heavy vehicles (lower desired speed, weaker acceleration, right lanes only).
HEAVY_CLASSES = ("truck", "truck_bus")


def sample_sizes(rng: np.random.Generator, classes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(length, width) in m, each (N,), for vehicle classes ``classes`` (N,) of SIZE_RANGES' keys.

    Trucks take lengths from a mix of rigid trucks (8–12 m) and articulated ones (15–18 m), as on motorways.
    """
    classes = np.asarray(classes)
    length = np.empty(len(classes))
    width = np.empty(len(classes))
    for name in sorted(set(classes.tolist())):
        rows = np.flatnonzero(classes == name)
        (l_lo, l_hi), (w_lo, w_hi) = SIZE_RANGES[name]
        length[rows] = rng.uniform(l_lo, l_hi, len(rows))
        width[rows] = rng.uniform(w_lo, w_hi, len(rows))
        if name == "truck":
            articulated = rng.random(len(rows)) < 0.65
            length[rows] = np.where(articulated, rng.uniform(15.0, 18.0, len(rows)), rng.uniform(8.0, 12.0, len(rows)))
    return length, width


def sample_classes(rng: np.random.Generator, count: int, shares: dict[str, float]) -> np.ndarray:
    """(count,) class names drawn with probabilities ``shares`` (the rest ``car``)."""
    names = ["car", *sorted(k for k in shares if k != "car")]
    heavy = [shares.get(k, 0.0) for k in names[1:]]
    probabilities = np.array([max(0.0, 1.0 - sum(heavy)), *heavy])
    return np.array(names, dtype=object)[rng.choice(len(names), size=count, p=probabilities / probabilities.sum())]
