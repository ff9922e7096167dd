"""Road maps: lane geometry, containment, projection, and the highD map from lane markings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simcars.replay import ConfigError, Lane, RoadMap
from simcars.replay.highd_map import highd_markings, highd_road_map, lane_band_ids

UPPER = [8.5, 12.6, 16.6, 20.6]
LOWER = [24.5, 28.4, 32.3, 36.3]


def test_highd_lane_ids_neighbours_and_directions():
    road = highd_road_map(UPPER, LOWER)
    assert road.lane_ids == (2, 3, 4, 6, 7, 8)
    # Upper carriageway drives towards -x; its left is the median (larger image y, lower map y).
    upper = road.lane(3)
    assert upper.centre[-1, 0] < upper.centre[0, 0]
    assert (upper.left_id, upper.right_id) == (4, 2)
    assert upper.left_boundary[0, 1] == -16.6 and upper.right_boundary[0, 1] == -12.6
    assert road.lane(2).right_id is None and not road.lane(2).change_right
    assert road.lane(4).left_id is None and not road.lane(4).change_left
    lower = road.lane(7)
    assert lower.centre[-1, 0] > lower.centre[0, 0]
    assert (lower.left_id, lower.right_id) == (6, 8)
    assert lower.change_left and lower.change_right
    assert highd_markings(road) == (UPPER, LOWER)


def test_points_on_a_marking_are_in_both_lanes_and_bands_follow_highd_numbering():
    road = highd_road_map(UPPER, LOWER)
    assert road.lanes_at((100.0, -14.0)) == (3,)
    assert road.lanes_at((100.0, -12.6)) == (2, 3)
    assert road.lanes_at((100.0, -22.0)) == ()          # the median
    assert lane_band_ids(road, [5.0, 9.0, 13.0, 22.0, 25.0, 40.0]).tolist() == [1, 2, 3, 5, 6, 9]


def test_projection_gives_arc_length_and_left_positive_offset():
    road = highd_road_map(UPPER, LOWER)
    lower = road.project((100.0, -30.0))                # lane 7, centre y = -30.35, driving +x
    assert lower.lane_id == 7
    assert lower.s == pytest.approx(240.0) and lower.offset == pytest.approx(0.35)
    assert lower.heading == pytest.approx(0.0)
    upper = road.project((100.0, -14.0))                # lane 3, centre y = -14.6, driving -x
    assert upper.lane_id == 3 and upper.offset == pytest.approx(-0.6)
    assert upper.heading == pytest.approx(math.pi)
    beyond = road.project((600.0, -30.35), lane_id=7)   # the end segment extends past the lane end
    assert beyond.s == pytest.approx(740.0) and beyond.offset == pytest.approx(0.0)


def test_past_end_is_leaving_along_a_road_not_beside_it():
    road = highd_road_map(UPPER, LOWER)
    x_lo, _, x_hi, _ = road.bounds()
    points = [(x_hi + 20.0, -30.35), (x_lo - 20.0, -30.35),      # lane 7, past both ends
              (x_lo - 20.0, -14.6),                                # lane 3, which drives -x
              (100.0, -30.35), (100.0, -22.0), (100.0, -45.0)]     # on a lane, the median, the verge
    assert road.past_end(points).tolist() == [True, True, True, False, False, False]
    first = Lane(1, np.array([[0.0, 2.0], [50.0, 2.0]]), np.array([[0.0, -2.0], [50.0, -2.0]]), successors=(2,))
    second = Lane(2, np.array([[50.0, 2.0], [100.0, 2.0]]), np.array([[50.0, -2.0], [100.0, -2.0]]),
                  predecessors=(1,))
    chained = RoadMap([first, second])
    assert chained.past_end([(120.0, 0.0), (-20.0, 0.0), (25.0, 10.0), (52.0, 5.0)]).tolist() == [True, True, False,
                                                                                                 False]


def test_curved_lane_containment_and_projection():
    angles = np.linspace(0.0, math.pi / 2, 30)
    left = np.column_stack([48.0 * np.sin(angles), 52.0 - 48.0 * np.cos(angles)])   # radius 48 (inner, left turn)
    right = np.column_stack([52.0 * np.sin(angles), 52.0 - 52.0 * np.cos(angles)])  # radius 52
    lane = Lane(1, left, right)
    road = RoadMap([lane])
    inside = 50.0 * np.array([math.sin(0.7), 0.0]) + np.array([0.0, 52.0 - 50.0 * math.cos(0.7)])
    assert road.lanes_at(inside) == (1,)
    assert road.lanes_at((0.0, 30.0)) == ()
    projected = road.project(inside)
    assert projected.offset == pytest.approx(0.0, abs=0.05)
    assert projected.s == pytest.approx(50.0 * 0.7, rel=0.01)
    assert projected.heading == pytest.approx(0.7, abs=0.06)
    assert lane.length == pytest.approx(50.0 * math.pi / 2, rel=0.01)


def test_bad_maps_are_config_errors():
    with pytest.raises(ConfigError, match="polyline"):
        Lane(1, [(0.0, 0.0)], [(0.0, 1.0), (1.0, 1.0)])
    lane = Lane(1, [(0.0, 1.0), (10.0, 1.0)], [(0.0, -1.0), (10.0, -1.0)], successors=(2,))
    with pytest.raises(ConfigError, match="successors 2"):
        RoadMap([lane])
    with pytest.raises(ConfigError, match="appears twice"):
        RoadMap([Lane(1, lane.left_boundary, lane.right_boundary)] * 2)
    with pytest.raises(ConfigError, match="no lane 9"):
        highd_road_map(UPPER, LOWER).lane(9)
    with pytest.raises(ConfigError, match="ascending"):
        highd_road_map([12.0, 8.0], LOWER)
