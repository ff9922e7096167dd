"""The eight highD neighbours of every tracks row (docs/datasets.md, highD), found by vectorised nearest-box
queries per frame, driving direction and lane."""

from __future__ import annotations

import numpy as np

__all__ = ["neighbour_rows"]


def neighbour_rows(frame: np.ndarray, direction: np.ndarray, lane: np.ndarray, rear: np.ndarray,
                front: np.ndarray) -> dict[str, np.ndarray]:
    """Row index (or -1) of each row's eight highD neighbours at its frame, in its carriageway.

    Args: (N,) arrays: frame, drivingDirection, laneId band, and the box's rear / front position (m) along
    the driving direction. The driver's left lane is laneId - 1 in direction 2 and laneId + 1 in direction 1.
    In a lane, "preceding" is the box with the nearest rear at or ahead of the ego front, "following" the box
    with the nearest front at or behind the ego rear, and "alongside" (side lanes only) the box overlapping the
    ego's [rear, front] that reaches furthest forward.

    Vectorised: each (frame, direction, lane) group is a run of a sorted integer code ``group * scale + rank``
    (rank = position of the rear or front among all rear and front values, so comparisons are exact), and every
    query is one searchsorted over all rows.
    """
    bands = int(lane.max()) + 2
    carriageway = ((frame - frame.min()) * 2 + (direction - 1)) * bands

    def group_of(lanes: np.ndarray) -> np.ndarray:
        return carriageway + lanes

    values = np.unique(np.concatenate([rear, front]))
    scale = len(values) + 1
    rear_rank, front_rank = np.searchsorted(values, rear), np.searchsorted(values, front)
    lanes = _LaneIndex(group_of(lane), rear_rank, front_rank, scale)
    left = np.where(direction == 2, lane - 1, lane + 1)
    right = np.where(direction == 2, lane + 1, lane - 1)
    result = {"precedingId": lanes.preceding(group_of(lane), front_rank),
              "followingId": lanes.following(group_of(lane), rear_rank)}
    for side, side_lane in (("left", left), ("right", right)):
        group = group_of(side_lane)
        result[f"{side}PrecedingId"] = lanes.preceding(group, front_rank)
        result[f"{side}AlongsideId"] = lanes.alongside(group, rear_rank, front_rank)
        result[f"{side}FollowingId"] = lanes.following(group, rear_rank)
    return result


class _LaneIndex:
    """Sorted codes of all boxes for nearest-box queries per (frame, direction, lane) group.

    ``group``: (N,) int group of each box; ``rear``, ``front``: (N,) exact integer ranks of the box ends along the
    driving direction, < ``scale``.
    """

    def __init__(self, group: np.ndarray, rear: np.ndarray, front: np.ndarray, scale: int):
        self.group, self.scale = group, scale
        rear_code, front_code = group * scale + rear, group * scale + front
        self.by_rear = np.argsort(rear_code, kind="stable")
        self.rear_sorted = rear_code[self.by_rear]
        self.by_front = np.argsort(front_code, kind="stable")
        self.front_sorted = front_code[self.by_front]
        fronts = front_code[self.by_rear]
        self.max_front = np.maximum.accumulate(fronts)  # per group: groups' codes ascend
        self.max_front_at = np.maximum.accumulate(np.where(fronts == self.max_front, np.arange(len(fronts)), 0))

    def _valid(self, positions: np.ndarray, order: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whether each sorted position exists and holds a box of ``group``, and the positions clipped in range."""
        inside = (positions >= 0) & (positions < len(order))
        safe = np.clip(positions, 0, len(order) - 1)
        return inside & (self.group[order[safe]] == group), safe

    def preceding(self, group: np.ndarray, ego_front: np.ndarray) -> np.ndarray:
        """Row of the box in ``group`` with the smallest rear >= ``ego_front``, or -1."""
        position = np.searchsorted(self.rear_sorted, group * self.scale + ego_front, side="left")
        valid, safe = self._valid(position, self.by_rear, group)
        return np.where(valid, self.by_rear[safe], -1)

    def following(self, group: np.ndarray, ego_rear: np.ndarray) -> np.ndarray:
        """Row of the box in ``group`` with the largest front <= ``ego_rear``, or -1."""
        position = np.searchsorted(self.front_sorted, group * self.scale + ego_rear, side="right") - 1
        valid, safe = self._valid(position, self.by_front, group)
        return np.where(valid, self.by_front[safe], -1)

    def alongside(self, group: np.ndarray, ego_rear: np.ndarray, ego_front: np.ndarray) -> np.ndarray:
        """Row of the box in ``group`` overlapping (rear < ego_front, front > ego_rear) with the largest front."""
        position = np.searchsorted(self.rear_sorted, group * self.scale + ego_front, side="left") - 1
        valid, safe = self._valid(position, self.by_rear, group)
        overlaps = valid & (self.max_front[safe] > group * self.scale + ego_rear)
        return np.where(overlaps, self.by_rear[self.max_front_at[safe]], -1)
