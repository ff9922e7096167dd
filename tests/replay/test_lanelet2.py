"""Lanelet2 .osm reading and writing: round trips, the lane graph, Lanelet2 conventions, bad input."""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from simcars.replay.errors import ConfigError, MapFormatError
from simcars.replay.lanelet2 import (
    format_lanelet2,
    parse_lanelet2,
    read_lanelet2,
    utm_zone_of,
    wgs84_of_utm,
    write_lanelet2,
)
from simcars.replay.roadmap import Lane, RoadMap

ORIGIN = (295_000.0, 5_629_000.0)  # zone 32N, near Aachen


def straight(y: float, x0: float = 0.0, x1: float = 100.0, points: int = 5) -> np.ndarray:
    x = np.linspace(x0, x1, points)
    return np.column_stack([x, np.full_like(x, y)])


def arc(radius: float, start: float, stop: float, points: int = 9) -> np.ndarray:
    angle = np.linspace(start, stop, points)
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


def two_lane_road() -> RoadMap:
    return RoadMap([
        Lane(1, straight(0.0), straight(-3.5), left_id=2, change_left=True, speed_limit=50 / 3.6, kind="road"),
        Lane(2, straight(3.5), straight(0.0), right_id=1, change_right=True, speed_limit=50 / 3.6, kind="road"),
    ])


def curved_road() -> RoadMap:
    """Two successive pairs of lanelets on a left-hand arc (counter-clockwise, centre at the origin)."""
    inner, middle, outer = 50.0, 53.5, 57.0
    halves = ((0.0, math.pi / 4), (math.pi / 4, math.pi / 2))
    lanes = []
    for k, (a, b) in enumerate(halves):
        right_lane, left_lane = 10 + 2 * k, 11 + 2 * k
        after = () if k == 1 else (right_lane + 2,)
        before = () if k == 0 else (right_lane - 2,)
        lanes.append(Lane(right_lane, arc(middle, a, b), arc(outer, a, b), left_id=left_lane, change_left=True,
                          successors=after, predecessors=before, kind="road"))
        lanes.append(Lane(left_lane, arc(inner, a, b), arc(middle, a, b), right_id=right_lane, change_right=True,
                          successors=tuple(i + 1 for i in after), predecessors=tuple(i + 1 for i in before),
                          kind="road"))
    return RoadMap(lanes)


def on_ramp() -> RoadMap:
    """Two highway lanes towards +x and an acceleration lane on their right that tapers to nothing at x = 200.

    The ramp may merge left; the main lanes may not change right into the ramp (a one-sided marking).
    """
    x = np.linspace(0.0, 200.0, 5)
    ramp_right = np.column_stack([x, -7.0 - 3.5 * (1 - x / 200.0)])
    return RoadMap([
        Lane(1, straight(0.0, 0, 200), straight(-3.5, 0, 200), left_id=2, right_id=3, change_left=True,
             speed_limit=100 / 3.6, kind="highway"),
        Lane(2, straight(3.5, 0, 200), straight(0.0, 0, 200), right_id=1, change_right=True,
             speed_limit=100 / 3.6, kind="highway"),
        Lane(3, straight(-3.5, 0, 200), ramp_right, left_id=1, change_left=True, speed_limit=80 / 3.6,
             kind="highway"),
    ])


def assert_same_map(actual: RoadMap, expected: RoadMap, tolerance: float = 0.01) -> None:
    assert actual.lane_ids == expected.lane_ids
    for lane_id in expected.lane_ids:
        a, e = actual.lane(lane_id), expected.lane(lane_id)
        assert np.abs(a.left_boundary - e.left_boundary).max() <= tolerance
        assert np.abs(a.right_boundary - e.right_boundary).max() <= tolerance
        assert (a.left_id, a.right_id) == (e.left_id, e.right_id)
        assert (a.change_left, a.change_right) == (e.change_left, e.change_right)
        assert set(a.successors) == set(e.successors) and set(a.predecessors) == set(e.predecessors)
        assert a.kind == e.kind
        assert (math.isnan(a.speed_limit) and math.isnan(e.speed_limit)) or a.speed_limit == pytest.approx(
            e.speed_limit, abs=1e-6)


def elements(text: str, tag: str) -> list[ET.Element]:
    return ET.fromstring(text).findall(tag)


@pytest.mark.parametrize("build", [two_lane_road, curved_road, on_ramp])
def test_round_trip_reproduces_lanes_neighbours_permissions_and_successors(build, tmp_path):
    road_map = build()
    path = tmp_path / "map.osm"
    write_lanelet2(road_map, path, ORIGIN)
    back = read_lanelet2(path, ORIGIN)
    assert_same_map(back, road_map, tolerance=1e-5)
    write_lanelet2(back, tmp_path / "again.osm", ORIGIN)
    assert_same_map(read_lanelet2(tmp_path / "again.osm", ORIGIN), back, tolerance=0.0)


def test_written_file_shares_boundaries_and_end_nodes_and_has_unique_positive_ids():
    text = format_lanelet2(curved_road(), ORIGIN)
    ways = elements(text, "way")
    assert len(ways) == 6  # three arcs per half: shared middle lines are one way each
    subtypes = sorted(w.find("tag[@k='subtype']").get("v") for w in ways)
    assert subtypes == ["dashed", "dashed", "solid", "solid", "solid", "solid"]
    nodes = elements(text, "node")
    assert len(nodes) == 3 * 9 + 3 * 8  # the second half's first nodes are the first half's last nodes
    for tag in ("node", "way", "relation"):
        ids = [int(e.get("id")) for e in elements(text, tag)]
        assert min(ids) > 0 and len(set(ids)) == len(ids)
    all_ids = [int(e.get("id")) for tag in ("node", "way", "relation") for e in elements(text, tag)]
    assert len(set(all_ids)) == len(all_ids)
    relation = elements(text, "relation")[0]
    tags = {t.get("k"): t.get("v") for t in relation.iter("tag")}
    assert tags == {"type": "lanelet", "subtype": "road", "location": "urban", "one_way": "yes"}


def test_on_ramp_marking_is_one_sided():
    text = format_lanelet2(on_ramp(), ORIGIN)
    relations = {int(r.get("id")): r for r in elements(text, "relation")}
    ramp_left = int(relations[3].find("member[@role='left']").get("ref"))
    main_right = int(relations[1].find("member[@role='right']").get("ref"))
    assert ramp_left == main_right
    way = next(w for w in elements(text, "way") if int(w.get("id")) == ramp_left)
    # the way runs like lane 1 (+x); the ramp lies on its right and may cross to its left: solid_dashed
    assert way.find("tag[@k='subtype']").get("v") == "solid_dashed"
    tags = {t.get("k"): t.get("v") for t in relations[3].iter("tag")}
    assert tags["location"] == "nonurban" and float(tags["speed_limit"]) == pytest.approx(80)
    lanes = parse_lanelet2(text, ORIGIN).lanes
    assert lanes[3].change_left and not lanes[1].change_right


def test_opposite_directions_share_one_way_and_are_no_neighbours():
    eastbound = Lane(1, straight(0.0), straight(-3.5))
    westbound = Lane(2, straight(0.0)[::-1], straight(3.5)[::-1])
    text = format_lanelet2(RoadMap([eastbound, westbound]), ORIGIN)
    assert len(elements(text, "way")) == 3
    lanes = parse_lanelet2(text, ORIGIN).lanes
    assert lanes[1].left_id is None and lanes[2].left_id is None
    assert np.allclose(lanes[2].left_boundary, straight(0.0)[::-1], atol=1e-5)  # left bound inverted (align)
    assert lanes[2].centre[0, 0] > lanes[2].centre[-1, 0]


def test_coincident_boundaries_of_undeclared_neighbours_stay_separate():
    road_map = RoadMap([Lane(1, straight(0.0), straight(-3.5)), Lane(2, straight(3.5), straight(0.0))])
    text = format_lanelet2(road_map, ORIGIN)
    assert len(elements(text, "way")) == 4
    lanes = parse_lanelet2(text, ORIGIN).lanes
    assert lanes[1].left_id is None and lanes[2].right_id is None


def test_neighbours_with_different_shared_boundaries_are_reported(caplog):
    road_map = RoadMap([Lane(1, straight(0.0), straight(-3.5), left_id=2, change_left=True),
                        Lane(2, straight(3.5), straight(0.0, points=3), right_id=1, change_right=True)])
    with caplog.at_level(logging.WARNING, logger="simcars.replay.lanelet2"):
        lanes = parse_lanelet2(format_lanelet2(road_map, ORIGIN), ORIGIN).lanes
    assert "neighbours" in caplog.text
    assert lanes[1].left_id is None


HAND_WRITTEN = """<?xml version="1.0" encoding="UTF-8"?>
<osm version="0.6" generator="hand">
  <node id="1" {n1}/>
  <node id="2" {n2}/>
  <node id="3" {n3}/>
  <node id="4" {n4}/>
  <node id="5" {n5}/>
  <node id="6" {n6}/>
  <node id="7" {n7}/>
  <node id="8" {n8}/>
  <way id="1"><nd ref="2"/><nd ref="1"/><tag k="type" v="line_thin"/><tag k="subtype" v="solid"/></way>
  <way id="2"><nd ref="3"/><nd ref="4"/><tag k="type" v="line_thin"/><tag k="subtype" v="solid_dashed"/></way>
  <way id="3"><nd ref="5"/><nd ref="6"/><tag k="type" v="curbstone"/><tag k="subtype" v="high"/></way>
  <way id="4"><nd ref="2"/><nd ref="7"/><tag k="type" v="line_thin"/><tag k="subtype" v="dashed"/></way>
  <way id="5"><nd ref="4"/><nd ref="8"/><tag k="type" v="line_thin"/><tag k="subtype" v="dashed"/>
    <tag k="lane_change" v="no"/></way>
  <relation id="1">
    <member type="way" role="right" ref="1"/><member type="way" role="left" ref="2"/>
    <tag k="type" v="lanelet"/><tag k="subtype" v="road"/><tag k="speed_limit" v="50 km/h"/>
  </relation>
  <relation id="2">
    <member type="way" role="left" ref="3"/><member type="way" role="right" ref="2"/>
    <tag k="type" v="lanelet"/><tag k="subtype" v="road"/><tag k="speed_limit" v="30"/>
    <tag k="one_way" v="no"/>
  </relation>
  <relation id="3">
    <member type="way" role="left" ref="5"/><member type="way" role="right" ref="4"/>
    <tag k="type" v="lanelet"/><tag k="subtype" v="highway"/><tag k="speed_limit" v="20 m/s"/>
  </relation>
  <relation id="4"><member type="way" role="outer" ref="3"/><tag k="type" v="multipolygon"/></relation>
  <relation id="5"><member type="way" role="refers" ref="1"/><tag k="type" v="regulatory_element"/>
    <tag k="subtype" v="speed_limit"/></relation>
</osm>
"""


NODES = {1: (0.0, -3.5), 2: (100.0, -3.5), 3: (0.0, 0.0), 4: (100.0, 0.0), 5: (0.0, 3.5), 6: (100.0, 3.5),
         7: (200.0, -3.5), 8: (200.0, 0.0)}


def hand_written_map() -> str:
    """Lanelet 1 (x 0→100 m, y −3.5..0), lanelet 2 on its left (y 0..3.5), lanelet 3 following lanelet 1.

    Way 1 (lanelet 1's right bound) is stored against the driving direction; way 2 between lanelets 1 and 2 is
    ``solid_dashed`` along +x: solid on its left (lanelet 2's side), dashed on its right (lanelet 1's side). Node
    and way ids overlap (as in exiD files).
    """
    coordinates = {}
    for node, (x, y) in NODES.items():
        lat, lon = wgs84_of_utm(ORIGIN[0] + x, ORIGIN[1] + y)
        coordinates[f"n{node}"] = f'lat="{lat!r}" lon="{lon!r}"'
    return HAND_WRITTEN.format(**coordinates)


def test_hand_written_map_follows_lanelet2_conventions():
    lanes = parse_lanelet2(hand_written_map(), ORIGIN, utm_zone=32).lanes
    assert list(lanes) == [1, 2, 3]
    first, second, third = lanes[1], lanes[2], lanes[3]
    assert first.right_boundary[0, 0] < first.right_boundary[-1, 0]  # way 1 was reversed: inverted back
    assert np.allclose(first.right_boundary, [NODES[1], NODES[2]], atol=1e-5)
    assert first.left_id == 2 and second.right_id == 1
    assert first.change_left and not second.change_right  # solid_dashed: only from the dashed (right) side
    assert first.successors == (3,) and third.predecessors == (1,)
    assert third.left_id is None and not third.change_left
    assert first.speed_limit == pytest.approx(50 / 3.6) and second.speed_limit == pytest.approx(30 / 3.6)
    assert third.speed_limit == pytest.approx(20.0) and third.kind == "highway"


def test_lane_change_tags_override_the_marking_type():
    text = hand_written_map().replace('<tag k="subtype" v="solid_dashed"/>',
                                      '<tag k="subtype" v="solid"/><tag k="lane_change" v="yes"/>')
    lanes = parse_lanelet2(text, ORIGIN).lanes
    assert lanes[1].change_left and lanes[2].change_right
    text = hand_written_map().replace('<tag k="subtype" v="solid_dashed"/>',
                                      '<tag k="subtype" v="dashed"/><tag k="lane_change:right" v="yes"/>')
    lanes = parse_lanelet2(text, ORIGIN).lanes
    assert lanes[2].change_right and not lanes[1].change_left  # ToRight along the way: from lanelet 2 to 1


def test_lane_changes_need_vehicle_lanelets():
    text = hand_written_map().replace('<tag k="subtype" v="road"/><tag k="speed_limit" v="30"/>',
                                      '<tag k="subtype" v="bicycle_lane"/>')
    lanes = parse_lanelet2(text, ORIGIN).lanes
    assert lanes[1].left_id == 2 and not lanes[1].change_left


def test_projection_zone_from_hint_and_default():
    text = hand_written_map()
    explicit = parse_lanelet2(text, ORIGIN, utm_zone=32)
    hinted = parse_lanelet2(text, ORIGIN, lat_lon_hint=(50.78, 6.08))
    default = parse_lanelet2(text, ORIGIN)
    for other in (hinted, default):
        assert np.array_equal(other.lane(1).left_boundary, explicit.lane(1).left_boundary)
    assert utm_zone_of(6.08) == 32 and utm_zone_of(5.99) == 31 and utm_zone_of(-180.0) == 1


def test_map_far_from_origin_is_reported(caplog):
    with caplog.at_level(logging.WARNING, logger="simcars.replay.lanelet2"):
        parse_lanelet2(hand_written_map(), (ORIGIN[0] + 50_000, ORIGIN[1]))
    assert "km from the local origin" in caplog.text


def broken(old: str, new: str) -> str:
    text = hand_written_map()
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize("text, element, words", [
    ("<osm><node id='1' lat='50'", None, "not XML"),
    ("<map/>", None, "root element"),
    (broken('<node id="7" lat=', '<node id="7" lot='), "node 7", "lat missing"),
    (broken('<node id="7" lat="', '<node id="7" lat="x'), "node 7", "not a number"),
    (broken('<nd ref="2"/><nd ref="1"/>', '<nd ref="2"/><nd ref="99"/>'), "way 1", "node 99 does not exist"),
    (broken('<member type="way" role="right" ref="1"/>', ""), "relation 1", "no member with role 'right'"),
    (broken('<member type="way" role="left" ref="5"/>', '<member type="way" role="left" ref="55"/>'),
     "relation 3", "member way 55 does not exist"),
    (broken('<member type="way" role="right" ref="4"/>', '<member type="way" role="right" ref="4"/>'
            '<member type="way" role="right" ref="1"/>'), "relation 3", "2 members with role 'right'"),
    (broken('v="20 m/s"', 'v="fast"'), "relation 3", "speed_limit"),
    (broken('<node id="8"', '<node id="1"'), "node 1", "appears twice"),
])
def test_bad_osm_raises_map_format_error_naming_the_element(text, element, words, tmp_path):
    path = tmp_path / "bad.osm"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(MapFormatError) as raised:
        read_lanelet2(path, ORIGIN)
    message = str(raised.value)
    assert str(path) in message and words in message
    assert raised.value.column == element
    if element:
        assert element in message


def test_missing_file(tmp_path):
    with pytest.raises(MapFormatError, match="file not found"):
        read_lanelet2(tmp_path / "none.osm", ORIGIN)


def test_failed_write_leaves_the_old_file_and_no_temporaries(tmp_path):
    path = tmp_path / "map.osm"
    path.write_text("old", encoding="utf-8")
    with pytest.raises(ConfigError):
        write_lanelet2(RoadMap([Lane(0, straight(0.0), straight(-3.5))]), path, ORIGIN)
    assert path.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["map.osm"]


def test_reading_does_not_modify_the_file(tmp_path):
    path = tmp_path / "map.osm"
    write_lanelet2(on_ramp(), path, ORIGIN)
    before = path.read_bytes()
    read_lanelet2(path, ORIGIN)
    assert path.read_bytes() == before
