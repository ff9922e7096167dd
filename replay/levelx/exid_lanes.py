"""exiD's lane and surrounding-vehicle columns, derived geometrically from the road map when writing
(docs/datasets.md, inD, rounD, exiD and uniD)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..roadmap import Lane, RoadMap, resample_polyline
from .columns import EXID_ID_COLUMNS, NO_LEAD_DV, NO_VEHICLE
from .rows import WrittenRows, fixed_text, integer_text, joined_text

__all__ = ["exid_lane_columns"]


def exid_lane_columns(rows: WrittenRows, road_map: RoadMap) -> dict[str, pa.Array]:
    """The exiD columns after the common ones, derived geometrically from ``road_map``.

    * Lanelet lists: the lanelets whose outline contains the centre, in map order, except that the track's own
      lane (Track.lane_ids, when it is a lanelet of the map) comes first even if the centre lies just outside it.
      Per entry: latLaneCenterOffset = signed distance from the centre line (m, left positive), lonLaneletPos =
      arc length of the projection (m), laneWidth = distance between the bounds at that arc fraction (m),
      laneletLength = centre-line length (m).
    * traveledDistance: path length (m) since the track's first frame. laneChange: 1 where the first lanelet
      changes to one that is neither a successor nor a predecessor of the previous one.
    * Surrounding vehicles (simplified): per frame, the other vehicles whose first lanelet is the own first
      lanelet or one of its successors / predecessors (same lane), or the left / right neighbour of it or one of
      the neighbour's successors / predecessors. Their distance d is measured along the own lane's direction at
      the own projection; with reach = half the sum of both lengths, same lane: lead = smallest d > 0, rear =
      largest d < 0; side lanes: alongside |d| < reach, lead = smallest d ≥ reach, rear = largest d ≤ −reach.
      leadDHW = max(d − reach, 0) (m), leadTHW = DHW / own speed (s), leadDV = own speed − lead speed (m/s),
      leadTTC = DHW / DV when DV > 0 (s); −1 where undefined, −1 ids / DHW / THW / TTC and −1000 leadDV without a
      lead, empty alongside lists.
    """
    count = len(rows.track)
    lanes = list(road_map.lanes.values())
    pair_row, pair_lane = _lanelet_pairs(rows, lanes)
    offsets = np.concatenate([[0], np.cumsum(np.bincount(pair_row, minlength=count))]).astype(np.int64)
    s = np.zeros(len(pair_row))
    offset = np.zeros(len(pair_row))
    width = np.zeros(len(pair_row))
    direction = np.zeros((len(pair_row), 2))
    for k in np.unique(pair_lane):
        members = np.flatnonzero(pair_lane == k)
        s[members], offset[members], width[members], direction[members] = _project_many(
            lanes[k], rows.position[pair_row[members]])
    lane_length = np.array([lane.length for lane in lanes])[pair_lane]
    lane_ids = np.array([lane.id for lane in lanes], dtype=np.int64)
    has_lane = offsets[1:] > offsets[:-1]
    first_pair = offsets[:-1][has_lane]
    first_lane = np.full(count, -1, dtype=np.int64)
    first_lane[has_lane] = pair_lane[first_pair]
    own_direction = np.zeros((count, 2))
    own_direction[has_lane] = direction[first_pair]
    columns = {
        "traveledDistance": fixed_text(_travelled(rows)),
        "latLaneCenterOffset": joined_text(offsets, fixed_text(offset)),
        "laneWidth": joined_text(offsets, fixed_text(width)),
        "laneletId": joined_text(offsets, integer_text(lane_ids[pair_lane])),
        "laneChange": integer_text(_lane_changes(rows, lanes, first_lane)),
        "lonLaneletPos": joined_text(offsets, fixed_text(s)),
        "laneletLength": joined_text(offsets, fixed_text(lane_length)),
    }
    columns.update(_surroundings(rows, lanes, first_lane, own_direction))
    return columns


def _lanelet_pairs(rows: WrittenRows, lanes: list[Lane]) -> tuple[np.ndarray, np.ndarray]:
    """(row, lane index) pairs sorted by row, own lane (lane_hint) first, then map order."""
    position = rows.position
    order = np.argsort(position[:, 0], kind="stable")
    xs = position[order, 0]
    found_rows, found_lanes = [], []
    for k, lane in enumerate(lanes):
        (x0, y0), (x1, y1) = lane.outline.min(axis=0) - 1e-6, lane.outline.max(axis=0) + 1e-6
        candidates = order[np.searchsorted(xs, x0, side="left"):np.searchsorted(xs, x1, side="right")]
        candidates = candidates[(position[candidates, 1] >= y0) & (position[candidates, 1] <= y1)]
        inside = np.concatenate([lane.contains(position[candidates[i:i + 20_000]])
                                 for i in range(0, len(candidates), 20_000)] or [np.zeros(0, dtype=bool)])
        found_rows.append(candidates[inside])
        found_lanes.append(np.full(int(inside.sum()), k, dtype=np.int64))
    hint = _lane_index(lanes, rows.lane_hint)
    hinted = np.flatnonzero(hint >= 0)
    found_rows.append(hinted)
    found_lanes.append(hint[hinted])
    pair_row = np.concatenate(found_rows).astype(np.int64)
    pair_lane = np.concatenate(found_lanes).astype(np.int64)
    key = np.unique(pair_row * max(len(lanes), 1) + pair_lane)
    pair_row, pair_lane = key // max(len(lanes), 1), key % max(len(lanes), 1)
    own = (pair_lane != hint[pair_row]).astype(np.int64)
    order = np.lexsort((pair_lane, own, pair_row))
    return pair_row[order], pair_lane[order]


def _lane_index(lanes: list[Lane], lane_ids: np.ndarray) -> np.ndarray:
    """(R,) index in ``lanes`` of each lane id, −1 for ids that are no lane."""
    ids = np.array([lane.id for lane in lanes], dtype=np.int64)
    if not len(ids):
        return np.full(len(lane_ids), -1, dtype=np.int64)
    order = np.argsort(ids)
    slot = np.minimum(np.searchsorted(ids[order], lane_ids), len(ids) - 1)
    return np.where(ids[order][slot] == lane_ids, order[slot], -1).astype(np.int64)


def _project_many(lane: Lane, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Like Lane.project for (P, 2) points: arc length s (m), left-positive offset (m), the lane width at s (m)
    and the unit direction (P, 2) of the centre line there."""
    centre = lane.centre
    assert centre is not None  # Lane.__post_init__ derives it
    starts, segments = centre[:-1], np.diff(centre, axis=0)
    length2 = np.einsum("ij,ij->i", segments, segments)
    safe = np.where(length2 > 0, length2, 1.0)
    lower = np.zeros(len(segments))
    upper = np.ones(len(segments))
    lower[0], upper[-1] = -np.inf, np.inf
    s, offset = np.zeros(len(points)), np.zeros(len(points))
    direction = np.zeros((len(points), 2))
    step = max(1, 1_000_000 // len(segments))
    for i in range(0, len(points), step):
        p = points[i:i + step]
        relative = p[:, None, :] - starts[None, :, :]
        t = np.einsum("psj,sj->ps", relative, segments) / safe
        t = np.where(length2 > 0, np.clip(t, lower, upper), 0.0)
        feet = starts + t[..., None] * segments
        k = np.argmin(np.hypot(*(p[:, None, :] - feet).transpose(2, 0, 1)), axis=1)
        rows = np.arange(len(p))
        seg_len = np.sqrt(length2[k])
        unit = np.where(seg_len[:, None] > 0, segments[k] / np.where(seg_len > 0, seg_len, 1.0)[:, None],
                        np.array([1.0, 0.0]))
        delta = p - feet[rows, k]
        s[i:i + step] = lane.centre_arc[k] + t[rows, k] * seg_len
        offset[i:i + step] = unit[:, 0] * delta[:, 1] - unit[:, 1] * delta[:, 0]
        direction[i:i + step] = unit
    fractions = np.clip(s / lane.length, 0.0, 1.0) if lane.length > 0 else np.zeros(len(points))
    width = np.hypot(*(resample_polyline(lane.left_boundary, fractions)
                       - resample_polyline(lane.right_boundary, fractions)).T)
    return s, offset, width, direction


def _travelled(rows: WrittenRows) -> np.ndarray:
    """(R,) path length (m) of each track since its first row."""
    steps = np.zeros(len(rows.track))
    steps[1:] = np.hypot(*np.diff(rows.position, axis=0).T)
    steps[rows.starts] = 0.0
    total = np.cumsum(steps)
    sizes = np.diff(np.append(rows.starts, len(rows.track)))
    return total - np.repeat(total[rows.starts], sizes)


def _lane_changes(rows: WrittenRows, lanes: list[Lane], first_lane: np.ndarray) -> np.ndarray:
    """(R,) 1 where the first lanelet changes to one that does not continue the previous one."""
    change = np.zeros(len(rows.track), dtype=np.int64)
    if len(rows.track) < 2:
        return change
    index = {lane.id: k for k, lane in enumerate(lanes)}
    width = max(len(lanes), 1)
    continuing = np.array(sorted({a * width + index[b] for a, lane in enumerate(lanes)
                                  for b in (*lane.successors, *lane.predecessors)}), dtype=np.int64)
    previous, current = first_lane[:-1], first_lane[1:]
    moved = (previous >= 0) & (current >= 0) & (previous != current)
    moved &= ~np.isin(previous * width + current, continuing)
    moved[rows.starts[1:] - 1] = False
    change[1:] = moved
    return change


_SAME, _LEFT, _RIGHT = 1, 2, 3


def _relations(lanes: list[Lane]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, code) lane index triples sorted by a: lane b is in lane a's same / left / right lane group
    (the lane or its left / right neighbour, with their successors and predecessors; same before left before
    right when a lane falls in several groups)."""
    index = {lane.id: k for k, lane in enumerate(lanes)}
    codes: dict[tuple[int, int], int] = {}

    def group(lane_id: int | None) -> list[int]:
        if lane_id is None:
            return []
        lane = lanes[index[lane_id]]
        return [index[lane_id], *(index[i] for i in (*lane.successors, *lane.predecessors))]

    for i, lane in enumerate(lanes):
        for code, members in ((_SAME, group(lane.id)), (_LEFT, group(lane.left_id)), (_RIGHT, group(lane.right_id))):
            for j in members:
                codes.setdefault((i, j), code)
    pairs = sorted(codes)
    a = np.array([p[0] for p in pairs], dtype=np.int64)
    b = np.array([p[1] for p in pairs], dtype=np.int64)
    return a, b, np.array([codes[p] for p in pairs], dtype=np.int64)


def _expand(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts (N,): the owner index and the 0-based position within the owner of every expanded item."""
    owner = np.repeat(np.arange(len(counts)), counts)
    return owner, np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)


def _related_pairs(rows: WrittenRows, lanes: list[Lane], first_lane: np.ndarray, chunk: int = 100_000):
    """Yield (a, b, code) row pairs of different vehicles in the same frame whose first lanelets are related (see
    ``_relations``), in chunks of whole a's, grouped by ascending a."""
    width = len(lanes)
    rel_a, rel_b, rel_code = _relations(lanes)
    rel_start = np.searchsorted(rel_a, np.arange(width))
    rel_count = np.searchsorted(rel_a, np.arange(width), side="right") - rel_start
    on_lane = np.flatnonzero(first_lane >= 0)
    group_key = rows.frame[on_lane] * width + first_lane[on_lane]
    order = np.argsort(group_key, kind="stable")
    keys, group_start, group_count = np.unique(group_key[order], return_index=True, return_counts=True)
    members = on_lane[order]
    for first in range(0, len(on_lane), chunk):
        a_rows = on_lane[first:first + chunk]
        lane_a = first_lane[a_rows]
        owner, position = _expand(rel_count[lane_a])
        relation = rel_start[lane_a][owner] + position
        a_rows = a_rows[owner]
        wanted = rows.frame[a_rows] * width + rel_b[relation]
        slot = np.minimum(np.searchsorted(keys, wanted), len(keys) - 1)
        found = keys[slot] == wanted
        a_rows, relation, slot = a_rows[found], relation[found], slot[found]
        owner, position = _expand(group_count[slot])
        a = a_rows[owner]
        b = members[group_start[slot][owner] + position]
        code = rel_code[relation][owner]
        different = a != b
        yield a[different], b[different], code[different]


def _nearest(a: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Positions of the smallest key of each run of equal ``a`` (first on ties); ``a`` is grouped."""
    if not len(a):
        return np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.concatenate([[True], a[1:] != a[:-1]]))
    segment = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, len(a))))
    hits = np.flatnonzero(key == np.minimum.reduceat(key, starts)[segment])
    return hits[np.unique(segment[hits], return_index=True)[1]]


def _surroundings(rows: WrittenRows, lanes: list[Lane], first_lane: np.ndarray, direction: np.ndarray) -> dict:
    count = len(rows.track)
    ids = {name: np.full(count, NO_VEHICLE, dtype=np.int64) for name in EXID_ID_COLUMNS}
    gap = np.full(count, np.nan)
    beside: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {"leftAlongsideId": ([], []),
                                                                   "rightAlongsideId": ([], [])}
    speed = np.hypot(*rows.velocity.T)
    for a, b, code in (_related_pairs(rows, lanes, first_lane) if lanes else ()):
        d = np.einsum("ij,ij->i", rows.position[b] - rows.position[a], direction[a])
        reach = 0.5 * (rows.length[a] + rows.length[b])
        same, left, right = code == _SAME, code == _LEFT, code == _RIGHT
        selections = (("leadId", same & (d > 0), d), ("rearId", same & (d < 0), -d),
                      ("leftLeadId", left & (d >= reach), d), ("leftRearId", left & (d <= -reach), -d),
                      ("rightLeadId", right & (d >= reach), d), ("rightRearId", right & (d <= -reach), -d))
        for name, chosen, distance in selections:
            pairs = np.flatnonzero(chosen)[_nearest(a[chosen], distance[chosen])]
            ids[name][a[pairs]] = rows.track[b[pairs]]
            if name == "leadId":
                gap[a[pairs]] = np.maximum(d[pairs] - reach[pairs], 0.0)
        for name, side in (("leftAlongsideId", left), ("rightAlongsideId", right)):
            overlapping = side & (np.abs(d) < reach)
            beside[name][0].append(a[overlapping])
            beside[name][1].append(b[overlapping])
    lead_rows = np.flatnonzero(ids["leadId"] != NO_VEHICLE)
    lead_index = _row_of(rows, ids["leadId"][lead_rows], rows.frame[lead_rows])
    dhw = np.full(count, float(NO_VEHICLE))
    thw = np.full(count, float(NO_VEHICLE))
    ttc = np.full(count, float(NO_VEHICLE))
    dv = np.full(count, NO_LEAD_DV)
    dhw[lead_rows] = gap[lead_rows]
    dv[lead_rows] = speed[lead_rows] - speed[lead_index]
    moving = lead_rows[speed[lead_rows] > 0]
    thw[moving] = dhw[moving] / speed[moving]
    closing = lead_rows[dv[lead_rows] > 0]
    ttc[closing] = dhw[closing] / dv[closing]
    columns = {"leadDHW": fixed_text(dhw), "leadTHW": fixed_text(thw), "leadTTC": fixed_text(ttc),
               "leadDV": fixed_text(dv)}
    for name in ("leadId", "rearId", "leftLeadId", "leftRearId"):
        columns[name] = integer_text(ids[name])
    columns["leftAlongsideId"] = _alongside(rows, *beside["leftAlongsideId"])
    for name in ("rightLeadId", "rightRearId"):
        columns[name] = integer_text(ids[name])
    columns["rightAlongsideId"] = _alongside(rows, *beside["rightAlongsideId"])
    return columns


def _row_of(rows: WrittenRows, track_ids: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Row of each (track id, frame) pair (all present)."""
    order = np.argsort(rows.track, kind="stable")
    track_first = np.searchsorted(rows.track[order], track_ids)
    start = order[track_first]
    return start + (frames - rows.frame[start])


def _alongside(rows: WrittenRows, a_parts: list[np.ndarray], b_parts: list[np.ndarray]) -> pa.Array:
    a = np.concatenate(a_parts) if a_parts else np.zeros(0, dtype=np.int64)
    b = np.concatenate(b_parts) if b_parts else np.zeros(0, dtype=np.int64)
    others = rows.track[b]
    order = np.lexsort((others, a))
    offsets = np.concatenate([[0], np.cumsum(np.bincount(a, minlength=len(rows.track)))]).astype(np.int64)
    return joined_text(offsets, integer_text(others[order]))
