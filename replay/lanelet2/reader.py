"""Reading Lanelet2 maps (OSM XML, ``.osm``) into a RoadMap.

Coordinates: the ``lanelet2`` package docstring (``projection``).

The lane graph follows Lanelet2 (``lanelet2_io`` loader, German vehicle traffic rules of ``lanelet2_traffic_rules``):

* one Lane per ``relation`` tagged ``type=lanelet`` (other relations, multipolygon areas and regulatory elements
  are skipped); Lane.id = relation id, kind = ``subtype`` (``road`` when absent), speed limit from the ``speed_limit``
  tag (a number in km/h, Lanelet2's default unit, or with a unit ``km/h``/``kmh``/``kph``/``mph``/``m/s``/``mps``);
* bounds are oriented as Lanelet2's ``geometry::align`` does: the left bound is inverted unless the middle point of
  the right bound lies to its right, then the right bound is inverted unless the middle point of the left bound lies
  to its left. (So a way shared as left bound by two lanelets of opposite direction serves both.) The driving
  direction is then the bounds' direction; ``one_way=no`` lanelets stay one Lane in that direction;
* successors: B follows A when A's left and right bounds end where B's left and right bounds start (the same node,
  or nodes within 1 cm: shared node ids imply equal coordinates, so one coordinate test covers both);
* neighbours: B is A's left neighbour when A's left bound and B's right bound are the same way in the same
  orientation (opposite-direction lanelets sharing a way are not neighbours);
* lane change across the shared way, as seen along the way: ``lane_change=yes|no`` overrides everything, then
  ``lane_change:left`` / ``lane_change:right``; otherwise ``line_thin``/``line_thick`` with ``subtype`` ``dashed``
  allows both ways, ``dashed_solid`` only from its left side to its right, ``solid_dashed`` only from right to left;
  anything else (``solid``, ``curbstone``, ``road_border``, ``virtual``, ...) none. A change also needs both lanelets
  to be vehicle lanelets (subtype road/highway/play_street/exit, or ``participant:vehicle=yes``).
"""

from __future__ import annotations

import logging
import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError, MapFormatError
from ..roadmap import Lane, RoadMap
from .projection import local_origin, projection, utm_transformer

__all__ = ["parse_lanelet2", "read_lanelet2"]

logger = logging.getLogger(__name__)
#: Bound ends closer than this (m) join successive lanelets.
JOIN_TOLERANCE = 0.01
#: Grid (m) that read coordinates are rounded to.
COORDINATE_GRID = 1e-6
#: A map whose centre lies farther than this (m) from the local origin probably has the wrong origin or zone.
FAR_FROM_ORIGIN = 10_000.0

#: Lanelet subtypes that Lanelet2's German rules let vehicles drive on.
VEHICLE_SUBTYPES = frozenset({"road", "highway", "play_street", "exit"})
_TRUE = frozenset({"yes", "true", "1"})
_SPEED_UNITS = {None: 1 / 3.6, "km/h": 1 / 3.6, "kmh": 1 / 3.6, "kph": 1 / 3.6, "mph": 0.44704,
                "m/s": 1.0, "mps": 1.0}
_SPEED_PATTERN = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(km/h|kmh|kph|mph|m/s|mps)?\s*$")


@dataclass(frozen=True)
class _Bound:
    """A lanelet bound: the way, whether it is inverted relative to the way, and its oriented points (K, 2)."""

    way: int
    inverted: bool
    points: np.ndarray


def read_lanelet2(path: str | os.PathLike, utm_origin: tuple[float, float], utm_zone: int | None = None,
                  lat_lon_hint: tuple[float, float] | None = None) -> RoadMap:
    """Read the Lanelet2 map at ``path`` into a RoadMap in the local frame of ``utm_origin`` (UTM x, y in m).

    The UTM zone is ``utm_zone`` (north), else that of ``lat_lon_hint`` = (lat, lon) deg (as Lanelet2's
    UtmProjector does with the recording's latLocation/lonLocation), else 32N. MapFormatError naming the file and
    the element for a file that is missing, not XML, or inconsistent.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MapFormatError(path, "file not found") from None
    except OSError as error:
        raise MapFormatError(path, f"cannot read file: {error}") from None
    return parse_lanelet2(data, utm_origin, utm_zone, lat_lon_hint, source=path)


def parse_lanelet2(data: bytes | str, utm_origin: tuple[float, float], utm_zone: int | None = None,
                   lat_lon_hint: tuple[float, float] | None = None,
                   source: str | os.PathLike = "<lanelet2 data>") -> RoadMap:
    """``read_lanelet2`` on the XML text ``data``; ``source`` names it in errors."""
    origin = local_origin(utm_origin)
    zone, north = projection(utm_zone, lat_lon_hint)
    try:
        root = ET.fromstring(data)
    except ET.ParseError as error:
        raise MapFormatError(source, f"not XML: {error}") from None
    if root.tag != "osm":
        raise MapFormatError(source, f"root element is <{root.tag}>; expected <osm>")
    node_ids, lats, lons = [], [], []
    ways: dict[int, tuple[list[int], dict[str, str]]] = {}
    lanelets: list[tuple[int, list[tuple[str, int, str]], dict[str, str]]] = []
    seen_relations: set[int] = set()
    for element in root:
        if element.tag == "node":
            node = _element_id(source, element)
            node_ids.append(node)
            lats.append(_coordinate(source, element, node, "lat", 90.0))
            lons.append(_coordinate(source, element, node, "lon", 180.0))
        elif element.tag == "way":
            way = _element_id(source, element)
            if way in ways:
                raise MapFormatError(source, "appears twice", column=f"way {way}")
            refs = [_reference(source, nd, f"way {way}") for nd in element.iter("nd")]
            ways[way] = (refs, _tags(element))
        elif element.tag == "relation":
            relation = _element_id(source, element)
            if relation in seen_relations:
                raise MapFormatError(source, "appears twice", column=f"relation {relation}")
            seen_relations.add(relation)
            tags = _tags(element)
            if tags.get("type") == "lanelet":
                members = [(m.get("type", ""), _reference(source, m, f"relation {relation}"), m.get("role", ""))
                           for m in element.iter("member")]
                lanelets.append((relation, members, tags))
    node_index = {node: k for k, node in enumerate(node_ids)}
    if len(node_index) != len(node_ids):
        duplicate = next(n for k, n in enumerate(node_ids) if node_index[n] != k)
        raise MapFormatError(source, "appears twice", column=f"node {duplicate}")
    xy = _project(lats, lons, zone, north, origin)
    bounds = [(_bound(source, relation, members, "left", ways, node_index, xy),
               _bound(source, relation, members, "right", ways, node_index, xy))
              for relation, members, _ in lanelets]
    bounds = [_align(left, right) for left, right in bounds]
    road_map = _lane_graph(source, lanelets, bounds, ways)
    if len(road_map):
        x0, y0, x1, y1 = road_map.bounds()
        distance = math.hypot(0.5 * (x0 + x1), 0.5 * (y0 + y1))
        if distance > FAR_FROM_ORIGIN:
            logger.warning("%s: the map's centre lies %.0f km from the local origin; check utm_origin %s and the "
                           "UTM zone %d", source, distance / 1000, tuple(origin.tolist()), zone)
    return road_map


def _element_id(source, element: ET.Element) -> int:
    text = element.get("id")
    try:
        if text is not None:
            return int(text)
    except ValueError:
        pass
    raise MapFormatError(source, f"<{element.tag}> with id {text!r}; expected an integer id")


def _reference(source, element: ET.Element, owner: str) -> int:
    text = element.get("ref")
    try:
        if text is not None:
            return int(text)
    except ValueError:
        pass
    raise MapFormatError(source, f"<{element.tag}> with ref {text!r}; expected an integer id", column=owner)


def _coordinate(source, element: ET.Element, node: int, name: str, limit: float) -> float:
    text = element.get(name)
    if text is None:
        raise MapFormatError(source, f"{name} missing", column=f"node {node}")
    try:
        value = float(text)
    except ValueError:
        raise MapFormatError(source, f"{name} {text!r} is not a number", column=f"node {node}") from None
    if not abs(value) <= limit:
        raise MapFormatError(source, f"{name} {text!r} is not in [-{limit:g}, {limit:g}] degrees",
                             column=f"node {node}")
    return value


def _tags(element: ET.Element) -> dict[str, str]:
    return {tag.get("k", ""): tag.get("v", "") for tag in element.iter("tag")}


def _project(lats: list[float], lons: list[float], zone: int, north: bool, origin: np.ndarray) -> np.ndarray:
    """(N, 2) local coordinates (m) of WGS84 points, rounded to COORDINATE_GRID."""
    if not lats:
        return np.zeros((0, 2))
    easting, northing = utm_transformer(zone, north).transform(np.asarray(lons), np.asarray(lats))
    local = np.column_stack([easting, northing]) - origin
    return np.round(local / COORDINATE_GRID) * COORDINATE_GRID


def _bound(source, relation: int, members, role: str, ways, node_index, xy) -> _Bound:
    matches = [(kind, ref) for kind, ref, member_role in members if member_role == role]
    element = f"relation {relation}"
    if len(matches) != 1:
        what = "no member" if not matches else f"{len(matches)} members"
        raise MapFormatError(source, f"{what} with role '{role}'; a lanelet needs exactly one", column=element)
    kind, way = matches[0]
    if kind != "way":
        raise MapFormatError(source, f"member with role '{role}' is a {kind or 'member without type'}; expected "
                             "a way", column=element)
    if way not in ways:
        raise MapFormatError(source, f"member way {way} does not exist", column=element)
    refs = ways[way][0]
    missing = [n for n in refs if n not in node_index]
    if missing:
        raise MapFormatError(source, f"node {missing[0]} does not exist", column=f"way {way}")
    if len(refs) < 2:
        raise MapFormatError(source, f"has {len(refs)} node(s); the {role} bound of {element} needs at least 2",
                             column=f"way {way}")
    return _Bound(way, False, xy[[node_index[n] for n in refs]])


def _signed_distance(line: np.ndarray, point: np.ndarray) -> float:
    """Distance (m) of ``point`` from polyline ``line`` (K, 2), positive when it lies to the left (Lanelet2's rule).

    The side is judged at the nearest segment; when the nearest point is the vertex between two segments and the
    point is left of one but right of the other, the side flips if the corner turns towards the side first found.
    """
    starts, ends = line[:-1], line[1:]
    segments = ends - starts
    length2 = np.einsum("ij,ij->i", segments, segments)
    t = np.einsum("ij,ij->i", point - starts, segments) / np.where(length2 > 0, length2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    distances = np.hypot(*(point - (starts + t[:, None] * segments)).T)
    k = int(np.argmin(distances))

    def left_of(a, b, p) -> bool:
        return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) > 0

    left = left_of(starts[k], ends[k], point)
    if t[k] == 1.0 and k + 2 < len(line):
        following = line[k + 2]
        if left != left_of(ends[k], following, point) and left == left_of(starts[k], ends[k], following):
            left = not left
    return float(distances[k]) if left else -float(distances[k])


def _middle(points: np.ndarray) -> np.ndarray:
    return points[len(points) // 2] if len(points) > 2 else 0.5 * (points[0] + points[-1])


def _inverted(bound: _Bound) -> _Bound:
    return _Bound(bound.way, not bound.inverted, bound.points[::-1])


def _align(left: _Bound, right: _Bound) -> tuple[_Bound, _Bound]:
    """Orient both bounds in the driving direction (Lanelet2's ``geometry::align``)."""
    if not _signed_distance(left.points, _middle(right.points)) < 0:
        left = _inverted(left)
    if not _signed_distance(right.points, _middle(left.points)) > 0:
        right = _inverted(right)
    return left, right


def _crossing(tags: dict[str, str]) -> tuple[bool, bool]:
    """(to_left, to_right): whether the way may be crossed from its right side to its left / left to right."""
    def true(key: str) -> bool:
        return tags.get(key, "").strip().lower() in _TRUE

    if "lane_change" in tags:
        return (true("lane_change"),) * 2
    if "lane_change:left" in tags:
        return (true("lane_change:left"), true("lane_change:left") and true("lane_change:right"))
    if "lane_change:right" in tags:
        return False, true("lane_change:right")
    if tags.get("type") in ("line_thin", "line_thick"):
        return {"dashed": (True, True), "dashed_solid": (False, True), "solid_dashed": (True, False)}.get(
            tags.get("subtype", ""), (False, False))
    return False, False


def _for_vehicles(tags: dict[str, str]) -> bool:
    """Whether Lanelet2's vehicle rules let vehicles use a lanelet with these tags."""
    if any(key.startswith("participant:") for key in tags):
        return tags.get("participant:vehicle", "").strip().lower() in _TRUE
    return tags.get("subtype", "road") in VEHICLE_SUBTYPES


def _speed_limit(source, relation: int, tags: dict[str, str]) -> float:
    """The ``speed_limit`` tag in m/s (NaN when absent)."""
    text = tags.get("speed_limit")
    if text is None:
        return math.nan
    match = _SPEED_PATTERN.match(text.lower())
    if match is None or not math.isfinite(float(match.group(1))) or float(match.group(1)) < 0:
        raise MapFormatError(source, f"speed_limit {text!r} is not a non-negative speed such as '50' or "
                             "'50 km/h'", column=f"relation {relation}")
    return float(match.group(1)) * _SPEED_UNITS[match.group(2)]


def _lane_graph(source, lanelets, bounds: list[tuple[_Bound, _Bound]], ways) -> RoadMap:
    """Lanes with successors, neighbours and change permissions from oriented bounds."""
    count = len(lanelets)
    ids = [relation for relation, _, _ in lanelets]
    successors: list[list[int]] = [[] for _ in range(count)]
    predecessors: list[list[int]] = [[] for _ in range(count)]
    if count:
        starts = np.array([[*left.points[0], *right.points[0]] for left, right in bounds])
        ends = np.array([[*left.points[-1], *right.points[-1]] for left, right in bounds])
        for first in range(0, count, 256):
            block = ends[first:first + 256]
            left_gap = np.hypot(block[:, None, 0] - starts[None, :, 0], block[:, None, 1] - starts[None, :, 1])
            right_gap = np.hypot(block[:, None, 2] - starts[None, :, 2], block[:, None, 3] - starts[None, :, 3])
            for a, b in zip(*np.nonzero((left_gap <= JOIN_TOLERANCE) & (right_gap <= JOIN_TOLERANCE))):
                a = int(a) + first
                if a != b:
                    successors[a].append(ids[b])
                    predecessors[int(b)].append(ids[a])
    by_right: dict[tuple[int, bool], int] = {}
    by_left: dict[tuple[int, bool], int] = {}
    for k, (left, right) in enumerate(bounds):
        by_right.setdefault((right.way, right.inverted), k)
        by_left.setdefault((left.way, left.inverted), k)
    vehicles = [_for_vehicles(tags) for _, _, tags in lanelets]
    lanes = []
    for k, ((relation, _, tags), (left, right)) in enumerate(zip(lanelets, bounds)):
        left_k = by_right.get((left.way, left.inverted))
        right_k = by_left.get((right.way, right.inverted))
        left_k = None if left_k == k else left_k
        right_k = None if right_k == k else right_k
        to_left, to_right = _crossing(ways[left.way][1])
        change_left = left_k is not None and vehicles[k] and vehicles[left_k] and (
            to_right if left.inverted else to_left)
        to_left, to_right = _crossing(ways[right.way][1])
        change_right = right_k is not None and vehicles[k] and vehicles[right_k] and (
            to_left if right.inverted else to_right)
        try:
            lanes.append(Lane(
                id=relation,
                left_boundary=left.points,
                right_boundary=right.points,
                left_id=None if left_k is None else ids[left_k],
                right_id=None if right_k is None else ids[right_k],
                change_left=bool(change_left),
                change_right=bool(change_right),
                successors=tuple(successors[k]),
                predecessors=tuple(predecessors[k]),
                speed_limit=_speed_limit(source, relation, tags),
                kind=tags.get("subtype", "road"),
            ))
        except ConfigError as error:
            raise MapFormatError(source, str(error), column=f"relation {relation}") from None
    try:
        return RoadMap(lanes)
    except ConfigError as error:
        raise MapFormatError(source, str(error)) from None
