"""Tests of the vectorised lane index (``simcars.envs.world.lanes``) against ``replay.RoadMap``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simcars.envs import Action, World, WorldConfig
from simcars.envs.world.lanes import LaneIndex
from simcars.replay import Lane, Recording, RecordingMeta, RoadMap, Track
from simcars.replay.highd_map import highd_road_map


@pytest.fixture
def highd_map():
    return highd_road_map((7.5, 11.25, 15.0, 18.75), (20.25, 24.75, 28.5, 32.25))


def curved_map() -> RoadMap:
    """Lane 1: straight, x 0..50 at y = 0 (3.5 m wide); its successor lane 2: a left quarter turn of radius 60 m
    around (50, 60); lane 3: the straight lane to the right of lane 1."""
    def arc(radius, count=24):
        angles = np.linspace(-math.pi / 2, 0.0, count)
        return np.column_stack([50 + radius * np.cos(angles), 60 + radius * np.sin(angles)])

    straight = lambda y: np.array([[0.0, y], [25.0, y], [50.0, y]])  # noqa: E731
    return RoadMap([
        Lane(1, straight(1.75), straight(-1.75), right_id=3, successors=(2,)),
        Lane(2, arc(60 - 1.75), arc(60 + 1.75), predecessors=(1,)),
        Lane(3, straight(-1.75), straight(-5.25), left_id=1),
    ])


def random_points(rng, road_map, count=4000):
    x0, y0, x1, y1 = road_map.bounds()
    return np.column_stack([rng.uniform(x0 - 5, x1 + 5, count), rng.uniform(y0 - 2, y1 + 2, count)])


@pytest.mark.parametrize("make", ["highd", "curved"])
def test_containment_equals_the_road_map(make, highd_map):
    road_map = highd_map if make == "highd" else curved_map()
    index = LaneIndex(road_map)
    assert index.bands == (make == "highd")
    rng = np.random.default_rng(3)
    points = random_points(rng, road_map)
    # points exactly on markings count in both lanes
    points[:40, 1] = -24.75 if make == "highd" else -1.75
    ours = index.contains(points[:, 0].reshape(40, -1), points[:, 1].reshape(40, -1))    # (L, 40, 100)
    np.testing.assert_array_equal(ours.reshape(len(index.ids), -1).T, road_map.containment(points))


def test_lane_transitions_are_signed_by_neighbour_side(highd_map):
    index = LaneIndex(highd_map)
    k = {int(i): n for n, i in enumerate(index.ids)}
    one = lambda *ids: np.isin(index.ids, ids)  # noqa: E731
    old = np.stack([one(7), one(7), one(7), one(7, 6), one(7), one(3)], axis=-1)   # (L, 6): lane axis first
    new = np.stack([one(6), one(8), one(7), one(6), one(), one(4)], axis=-1)
    # lower carriageway (towards +x): the left neighbour of 7 is 6; upper (towards −x): the left of 3 is 4
    np.testing.assert_array_equal(index.transitions(old, new), [1, -1, 0, 1, 0, 1])
    both = index.transitions(one(7)[:, None], one(6, 8)[:, None])
    assert both[0] == 0 and k[7] >= 0                        # a left and a right move cancel


def test_band_map_point_is_the_centre_line(highd_map):
    index = LaneIndex(highd_map)
    x, y = index.map_point(np.array([10.0, 900.0, 3.0]), np.array([-20.0, -20.0, 5.0]),
                           np.array([index.index_of(7), index.index_of(3), -1]))
    np.testing.assert_array_equal(x, [10.0, 900.0, 3.0])
    np.testing.assert_array_equal(y, [-26.625, -13.125, 5.0])
    assert index.index_of(99) == -1


def test_successors_carry_the_look_ahead_around_the_bend():
    road_map = curved_map()
    follow, straight = LaneIndex(road_map, follow_successors=True), LaneIndex(road_map, follow_successors=False)
    lane = np.array([follow.index_of(1)])
    ahead = (np.array([95.0]), np.array([20.0]))             # 5 s ahead of a car turning into lane 2
    x, y = follow.map_point(*ahead, lane)
    assert math.hypot(x[0] - 50.0, y[0] - 60.0) == pytest.approx(60.0, abs=0.05)  # on lane 2's centre arc
    x, y = straight.map_point(*ahead, lane)
    # the reference: lane 1's extension (docs/deviations.md, "Lane successors")
    assert (x[0], y[0]) == pytest.approx((95.0, 0.0))
    behind = follow.map_point(np.array([-30.0]), np.array([3.0]), lane)
    assert (behind[0][0], behind[1][0]) == pytest.approx((-30.0, 0.0))


def test_a_controlled_car_follows_the_bend_only_with_successors():
    road_map = curved_map()
    frames = np.arange(1, 101)
    position = np.column_stack([5.0 + 15.0 * (frames - 1) * 0.04, np.zeros(len(frames))])
    car = Track(1, frames, position, np.zeros(len(frames)), np.tile([15.0, 0.0], (len(frames), 1)),
                np.zeros((len(frames), 2)), 4.5, 1.9, "car", 0, np.ones(len(frames), dtype=int))
    rec = Recording(RecordingMeta("exid", 1), [car], road_map)
    headings, ends = {}, {}
    for follow in (True, False):
        world = World.from_recording(rec, 2, config=WorldConfig(follow_successors=follow))
        world.do(1, Action(15.0, 2, lane=1, lane_frame=2), 2)
        world.rollout(200)
        headings[follow], ends[follow] = world.headings[0, 0], world.positions[0, 0]
    # pure pursuit with a 5 s (75 m) look-ahead cuts the 60 m-radius bend, but it drives round it
    assert headings[True] > 1.2 and ends[True][1] > 50.0
    assert headings[False] == 0.0 and ends[False][1] == 0.0


def walk_projection(centre: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The reference's lanelet map_point , one point at a time."""
    for start, end in zip(centre[:-1], centre[1:]):
        segment = end - start
        t = (point - start) @ segment / (segment @ segment)
        if t < 0.0:
            return start
        if t <= 1.0:
            return start + t * segment
    start, end = centre[-2], centre[-1]
    segment = end - start
    return start + ((point - start) @ segment / (segment @ segment)) * segment


def test_reference_projection_walks_the_segments():
    road_map = curved_map()
    index = LaneIndex(road_map, follow_successors=True, reference_projection=True)
    assert not index.follow_successors
    rng = np.random.default_rng(5)
    points = random_points(rng, road_map, 300)
    for lane_id in (1, 2):
        lanes = np.full(len(points), index.index_of(lane_id))
        x, y = index.map_point(points[:, 0], points[:, 1], lanes)
        expected = np.array([walk_projection(road_map.lane(lane_id).centre, p) for p in points])
        np.testing.assert_allclose(np.column_stack([x, y]), expected, atol=1e-9)
    assert WorldConfig.reference().reference_lane_projection and not WorldConfig().reference_lane_projection
