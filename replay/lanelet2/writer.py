"""Writing a RoadMap as a Lanelet2 map (OSM XML, ``.osm``) that ``reader`` reads back (``format_lanelet2``)."""

from __future__ import annotations

import logging
import math
import os
from xml.sax.saxutils import quoteattr

import numpy as np
from pyproj.enums import TransformDirection

from ..atomic import write_text_atomic
from ..errors import ConfigError
from ..roadmap import Lane, RoadMap
from .projection import DEFAULT_UTM_ZONE, local_origin, utm_transformer

__all__ = ["format_lanelet2", "write_lanelet2"]

logger = logging.getLogger(__name__)

#: Boundary polylines / end points closer than this (m) become one way / one node.
SHARE_TOLERANCE = 1e-3


def write_lanelet2(road_map: RoadMap, path: str | os.PathLike, utm_origin: tuple[float, float],
                   utm_zone: int = DEFAULT_UTM_ZONE) -> None:
    """Write ``road_map`` (local frame of ``utm_origin``, m) as a Lanelet2 .osm file, atomically.

    See ``format_lanelet2`` for what the file holds; ``read_lanelet2`` with the same origin and zone gives the map
    back (bounds within 1 µm, neighbours, change permissions of vehicle lanes, successors, kinds, speed limits).
    """
    write_text_atomic(path, format_lanelet2(road_map, utm_origin, utm_zone))


def format_lanelet2(road_map: RoadMap, utm_origin: tuple[float, float], utm_zone: int = DEFAULT_UTM_ZONE) -> str:
    """The Lanelet2 OSM XML text of ``road_map``.

    * Nodes in WGS84 (local + origin → UTM ``utm_zone`` north → lat/lon at full float precision), no ``ele``.
    * One way (``type=line_thin``) per distinct boundary polyline: boundaries of two lanes that agree within 1 mm,
      point by point and possibly reversed, become one way, except for two lanes of the same direction that the
      map does not declare neighbours (they keep coincident but separate ways, so reading adds no adjacency).
      Polyline ends within 1 mm become one node, so successive lanes share their end nodes.
    * ``subtype`` of a way: ``dashed`` when the lanes on both sides may change across it, ``solid`` when neither,
      ``dashed_solid`` / ``solid_dashed`` when only the lane on its left / right may (seen along the way).
    * One ``relation`` per lane with the lane's id: members ``left``/``right``; tags ``type=lanelet``,
      ``subtype=kind``, ``location`` (``nonurban`` for highway lanes, else ``urban``), ``one_way=yes`` and
      ``speed_limit`` in km/h when the lane has one. Way and node ids follow the largest lane id, so ids are
      positive and unique across all element kinds.
    """
    origin = local_origin(utm_origin)
    transformer = utm_transformer(int(utm_zone), True)
    lanes = list(road_map.lanes.values())
    if any(lane.id <= 0 for lane in lanes):
        raise ConfigError(f"Lanelet2 ids must be positive; the map has lanes {sorted(road_map.lane_ids)}")
    ways, assignment = _share_boundaries(lanes)
    _warn_lost_neighbours(lanes, assignment)
    first_way = max((lane.id for lane in lanes), default=0) + 1
    node_points, way_nodes = _nodes(ways)
    first_node = first_way + len(ways)
    easting, northing = (node_points + origin).T
    lon, lat = transformer.transform(easting, northing, direction=TransformDirection.INVERSE)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="simcars">']
    lines += [f'  <node id="{first_node + k}" visible="true" version="1" lat="{float(la)!r}" lon="{float(lo)!r}"/>'
              for k, (la, lo) in enumerate(zip(lat, lon))]
    for w, subtype in enumerate(_way_subtypes(lanes, ways, assignment)):
        lines.append(f'  <way id="{first_way + w}" visible="true" version="1">')
        lines += [f'    <nd ref="{first_node + n}"/>' for n in way_nodes[w]]
        lines += ['    <tag k="type" v="line_thin"/>', f'    <tag k="subtype" v="{subtype}"/>', "  </way>"]
    for k, lane in enumerate(lanes):
        lines.append(f'  <relation id="{lane.id}" visible="true" version="1">')
        for side in ("left", "right"):
            lines.append(f'    <member type="way" role="{side}" ref="{first_way + assignment[k, side][0]}"/>')
        tags = {"type": "lanelet", "subtype": lane.kind,
                "location": "nonurban" if lane.kind == "highway" else "urban", "one_way": "yes"}
        if math.isfinite(lane.speed_limit):
            tags["speed_limit"] = _number(round(lane.speed_limit * 3.6, 6))
        lines += [f"    <tag k={quoteattr(k_)} v={quoteattr(v)}/>" for k_, v in tags.items()]
        lines.append("  </relation>")
    lines.append("</osm>")
    return "\n".join(lines) + "\n"


def _number(value: float) -> str:
    """Shortest text of a number: an integer without decimals, else Python's round-trip repr."""
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _declared_neighbours(lanes: list[Lane], i: int, side: str, j: int) -> bool:
    """Whether the map says lane j lies across lane i's ``side`` boundary (same direction)."""
    a, b = lanes[i], lanes[j]
    if side == "left":
        return a.left_id == b.id or b.right_id == a.id
    return a.right_id == b.id or b.left_id == a.id


def _share_boundaries(lanes: list[Lane]) -> tuple[list[np.ndarray], dict[tuple[int, str], tuple[int, bool]]]:
    """Distinct way polylines, and (lane index, side) → (way index, reversed relative to the way)."""
    ways: list[np.ndarray] = []
    owners: list[tuple[int, str]] = []
    ends = np.zeros((2 * len(lanes), 4))
    assignment: dict[tuple[int, str], tuple[int, bool]] = {}
    for i, lane in enumerate(lanes):
        for side, points in (("left", lane.left_boundary), ("right", lane.right_boundary)):
            assignment[i, side] = _match_way(lanes, ways, owners, ends, i, side, points)
            if assignment[i, side][0] == len(ways):
                ends[len(ways)] = [*points[0], *points[-1]]
                ways.append(points)
                owners.append((i, side))
    return ways, assignment


def _match_way(lanes, ways, owners, ends, i: int, side: str, points: np.ndarray) -> tuple[int, bool]:
    """The existing way this boundary shares (index, reversed), or (len(ways), False) for a new one."""
    known = ends[:len(ways)]
    start, end = points[0], points[-1]
    forward = (np.hypot(*(known[:, :2] - start).T) <= SHARE_TOLERANCE) & \
              (np.hypot(*(known[:, 2:] - end).T) <= SHARE_TOLERANCE)
    backward = (np.hypot(*(known[:, :2] - end).T) <= SHARE_TOLERANCE) & \
               (np.hypot(*(known[:, 2:] - start).T) <= SHARE_TOLERANCE)
    for w in np.flatnonzero(forward | backward):
        j, owner_side = owners[w]
        if j == i or len(ways[w]) != len(points):
            continue
        for reversed_, candidate in ((False, points), (True, points[::-1])):
            if np.max(np.hypot(*(ways[w] - candidate).T)) > SHARE_TOLERANCE:
                continue
            same_direction_pair = not reversed_ and {side, owner_side} == {"left", "right"}
            if same_direction_pair and not _declared_neighbours(lanes, i, side, j):
                continue
            return int(w), reversed_
    return len(ways), False


def _warn_lost_neighbours(lanes: list[Lane], assignment) -> None:
    index = {lane.id: k for k, lane in enumerate(lanes)}
    for k, lane in enumerate(lanes):
        if lane.left_id is not None and assignment[k, "left"] != assignment[index[lane.left_id], "right"]:
            logger.warning("lanes %d and %d are neighbours, but lane %d's left boundary and lane %d's right boundary "
                           "differ by more than %g m; the .osm cannot record them as neighbours",
                           lane.id, lane.left_id, lane.id, lane.left_id, SHARE_TOLERANCE)


def _nodes(ways: list[np.ndarray]) -> tuple[np.ndarray, list[list[int]]]:
    """Node coordinates (N, 2) and each way's node indices; way ends within SHARE_TOLERANCE share one node."""
    points: list[np.ndarray] = []
    ends = np.zeros((2 * len(ways), 2))
    end_nodes: list[int] = []
    way_nodes = []

    def end_node(point: np.ndarray) -> int:
        if end_nodes:
            gaps = np.hypot(*(ends[:len(end_nodes)] - point).T)
            nearest = int(np.argmin(gaps))
            if gaps[nearest] <= SHARE_TOLERANCE:
                return end_nodes[nearest]
        ends[len(end_nodes)] = point
        end_nodes.append(len(points))
        points.append(point)
        return end_nodes[-1]

    for way in ways:
        first = end_node(way[0])
        interior = list(range(len(points), len(points) + len(way) - 2))
        points.extend(way[1:-1])
        way_nodes.append([first, *interior, end_node(way[-1])])
    return (np.array(points) if points else np.zeros((0, 2))), way_nodes


def _way_subtypes(lanes: list[Lane], ways, assignment) -> list[str]:
    """Marking subtype per way from the lanes' change permissions across it."""
    to_left = [False] * len(ways)
    to_right = [False] * len(ways)
    for k, lane in enumerate(lanes):
        for side, neighbour, allowed in (("left", lane.left_id, lane.change_left),
                                         ("right", lane.right_id, lane.change_right)):
            if neighbour is None or not allowed:
                continue
            way, reversed_ = assignment[k, side]
            towards_left = (side == "left") != reversed_
            if towards_left:
                to_left[way] = True
            else:
                to_right[way] = True
    names = {(True, True): "dashed", (False, True): "dashed_solid", (True, False): "solid_dashed",
             (False, False): "solid"}
    return [names[pair] for pair in zip(to_left, to_right)]
