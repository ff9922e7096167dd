"""Lanelet2 maps (OSM XML, ``.osm``) read into a RoadMap and written from one.

Coordinates: nodes carry WGS84 ``lat``/``lon`` (deg), the Lanelet2 standard. They are projected to UTM (north
hemisphere) and the recording's UTM origin (xUtmOrigin, yUtmOrigin, m) is subtracted, so lanes land in the tracks'
local frame (spec/datasets.md §4.6). Other coordinate tags (``local_x``/``local_y`` of Autoware maps, ``ele``) are
ignored. Local coordinates are rounded to 1 µm, far below the maps' accuracy, so that a map written and read again
is bit-identical to the map read the first time.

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
from functools import lru_cache
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pyproj
from pyproj.enums import TransformDirection

from .atomic import write_text_atomic
from .errors import ConfigError, MapFormatError
from .roadmap import Lane, RoadMap

__all__ = ["read_lanelet2", "write_lanelet2", "parse_lanelet2", "format_lanelet2", "utm_zone_of", "wgs84_of_utm"]

logger = logging.getLogger(__name__)

#: UTM zone of every LevelX site (Aachen / Cologne, zone 32N).
DEFAULT_UTM_ZONE = 32
#: Bound ends closer than this (m) join successive lanelets.
JOIN_TOLERANCE = 0.01
#: Writer: boundary polylines / end points closer than this (m) become one way / one node.
SHARE_TOLERANCE = 1e-3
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


def utm_zone_of(longitude: float) -> int:
    """Standard 6° UTM zone (1..60) of a WGS84 longitude (deg); no Norway/Svalbard exceptions."""
    return int(math.floor((float(longitude) + 180.0) / 6.0)) % 60 + 1


@lru_cache(maxsize=16)
def _transformer(zone: int, north: bool) -> pyproj.Transformer:
    """WGS84 (lon, lat) deg → UTM (easting, northing) m of ``zone``."""
    if not 1 <= zone <= 60:
        raise ConfigError(f"UTM zone must be 1..60, got {zone}")
    return pyproj.Transformer.from_crs("EPSG:4326", f"EPSG:{(32600 if north else 32700) + zone}", always_xy=True)


def _projection(utm_zone: int | None, lat_lon_hint) -> tuple[int, bool]:
    """(zone, northern hemisphere): ``utm_zone`` if given (north), else the zone of the hint's longitude, else 32N."""
    if utm_zone is not None:
        return int(utm_zone), True
    if lat_lon_hint is not None:
        lat, lon = (float(v) for v in lat_lon_hint)
        if not (abs(lat) <= 90 and abs(lon) <= 180):
            raise ConfigError(f"lat_lon_hint must be (lat, lon) in degrees, got {lat_lon_hint}")
        return utm_zone_of(lon), lat >= 0
    return DEFAULT_UTM_ZONE, True


def wgs84_of_utm(easting: float, northing: float, zone: int = DEFAULT_UTM_ZONE) -> tuple[float, float]:
    """(lat, lon) deg of a UTM point (m) in ``zone`` north."""
    lon, lat = _transformer(int(zone), True).transform(easting, northing, direction=TransformDirection.INVERSE)
    return float(lat), float(lon)


def _origin(utm_origin) -> np.ndarray:
    origin = np.asarray(utm_origin, dtype=np.float64)
    if origin.shape != (2,) or not np.isfinite(origin).all():
        raise ConfigError(f"utm_origin must be a finite (x, y) pair in metres, got {utm_origin}")
    return origin


# ---------------------------------------------------------------------------------------------------- reading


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
    origin = _origin(utm_origin)
    zone, north = _projection(utm_zone, lat_lon_hint)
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
        return int(text)
    except (TypeError, ValueError):
        raise MapFormatError(source, f"<{element.tag}> with id {text!r}; expected an integer id") from None


def _reference(source, element: ET.Element, owner: str) -> int:
    text = element.get("ref")
    try:
        return int(text)
    except (TypeError, ValueError):
        raise MapFormatError(source, f"<{element.tag}> with ref {text!r}; expected an integer id",
                             column=owner) from None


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
    easting, northing = _transformer(zone, north).transform(np.asarray(lons), np.asarray(lats))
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
                successors=successors[k],
                predecessors=predecessors[k],
                speed_limit=_speed_limit(source, relation, tags),
                kind=tags.get("subtype", "road"),
            ))
        except ConfigError as error:
            raise MapFormatError(source, str(error), column=f"relation {relation}") from None
    try:
        return RoadMap(lanes)
    except ConfigError as error:
        raise MapFormatError(source, str(error)) from None


# ---------------------------------------------------------------------------------------------------- writing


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
    origin = _origin(utm_origin)
    transformer = _transformer(int(utm_zone), True)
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
