"""The highD road map, built from the lane markings of a recordingMeta file (docs/datasets.md, highD "Lanes").

highD lists marking positions as image y (m, y pointing down). Lane ids are highD's own ``laneId`` bands: with U
upper and L lower markings, the upper carriageway (traffic towards −x) has lanes 2..U from the top, the lower
carriageway (towards +x) lanes U+2..U+L. The map is in SimCARS' y-up frame, so image y = −map y.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .errors import ConfigError
from .roadmap import Lane, RoadMap

#: Default x extent (m) of highD lanes: the reference map's [−140, 560] around the ~420 m recorded section.
HIGHD_X_RANGE = (-140.0, 560.0)


def _check_markings(name: str, markings: Sequence[float]) -> np.ndarray:
    values = np.asarray(markings, dtype=np.float64)
    if values.ndim != 1 or len(values) < 2 or not np.isfinite(values).all() or np.any(np.diff(values) <= 0):
        raise ConfigError(f"{name} must be at least two ascending finite image-y values (m), got {list(markings)}")
    return values


def highd_road_map(upper_markings: Sequence[float], lower_markings: Sequence[float],
                   x_range: tuple[float, float] = HIGHD_X_RANGE, speed_limit: float = math.nan) -> RoadMap:
    """Straight lanes between consecutive markings (image y, ascending, m) over ``x_range`` (m).

    Interior markings of a carriageway allow lane changes both ways, its outer markings none, and the two
    carriageways are never neighbours. ``speed_limit`` in m/s (NaN for none).
    """
    upper = _check_markings("upperLaneMarkings", upper_markings)
    lower = _check_markings("lowerLaneMarkings", lower_markings)
    if lower[0] < upper[-1]:
        raise ConfigError(f"lowerLaneMarkings {list(lower_markings)} must lie below upperLaneMarkings "
                          f"{list(upper_markings)} (larger image y)")
    x0, x1 = map(float, x_range)
    if not x1 > x0:
        raise ConfigError(f"x_range must be increasing, got {x_range}")
    lanes = []
    first_upper, last_upper = 2, len(upper)
    for k in range(first_upper, last_upper + 1):
        top, bottom = upper[k - 2], upper[k - 1]          # image y: the median side is the larger y
        lanes.append(Lane(
            id=k,
            # towards −x: the driver's left is the median side
            left_boundary=np.array([(x1, -bottom), (x0, -bottom)]),
            right_boundary=np.array([(x1, -top), (x0, -top)]),
            left_id=k + 1 if k < last_upper else None,
            right_id=k - 1 if k > first_upper else None,
            change_left=k < last_upper,
            change_right=k > first_upper,
            speed_limit=speed_limit,
            kind="highway",
        ))
    first_lower, last_lower = len(upper) + 2, len(upper) + len(lower)
    for k in range(first_lower, last_lower + 1):
        top, bottom = lower[k - first_lower], lower[k - first_lower + 1]
        lanes.append(Lane(
            id=k,
            # towards +x: the driver's left is the median side
            left_boundary=np.array([(x0, -top), (x1, -top)]),
            right_boundary=np.array([(x0, -bottom), (x1, -bottom)]),
            left_id=k - 1 if k > first_lower else None,
            right_id=k + 1 if k < last_lower else None,
            change_left=k > first_lower,
            change_right=k < last_lower,
            speed_limit=speed_limit,
            kind="highway",
        ))
    return RoadMap(lanes)


def highd_markings(road_map: RoadMap) -> tuple[list[float], list[float]]:
    """The (upper, lower) image-y marking lists (m, ascending) of a map built by ``highd_road_map``."""
    upper: set[float] = set()
    lower: set[float] = set()
    for lane in road_map.lanes.values():
        assert lane.centre is not None  # Lane.__post_init__ derives it
        if lane.centre[-1, 0] < lane.centre[0, 0]:
            side = upper
        else:
            side = lower
        side.update((-float(lane.left_boundary[0, 1]), -float(lane.right_boundary[0, 1])))
    if len(upper) < 2 or len(lower) < 2:
        raise ConfigError("road map is not a highD map: need lanes in both directions")
    return sorted(upper), sorted(lower)


def lane_band_ids(road_map: RoadMap, image_y: np.ndarray) -> np.ndarray:
    """highD ``laneId`` of each centre image-y (m): the band index counted from the top, 1 above the first marking.

    Bands include the non-drivable ones (1 above the road, U+1 the median, U+L+1 below), as highD numbers them.
    """
    upper, lower = highd_markings(road_map)
    edges = np.asarray(upper + lower, dtype=np.float64)
    return np.searchsorted(edges, np.asarray(image_y, dtype=np.float64), side="right").astype(np.int64) + 1
