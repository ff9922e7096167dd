"""Routes from the logged lanes and progress along them (``simcars.envs.routes``), on hand-made maps, the built-in
inD / exiD / highD recordings and in the environment."""

from __future__ import annotations

import numpy as np
import pytest

import simcars.envs as envs
from simcars.envs.routes import AgentRoutes, log_route
from simcars.replay import Lane, Recording, RecordingMeta, RoadMap, Track, builtin_dir, read_levelx
from simcars.replay.highd_map import highd_road_map

HALF_WIDTH = 2.0                                        # m


def straight(lane_id: int, x0: float, x1: float, **links) -> Lane:
    """A lane along +x from x0 to x1 (m), centred on y = 0."""
    return Lane(lane_id, np.array([[x0, HALF_WIDTH], [x1, HALF_WIDTH]]),
                np.array([[x0, -HALF_WIDTH], [x1, -HALF_WIDTH]]), **links)


def branching_map() -> RoadMap:
    """Lane 1 (x 0..50) continues as lane 2 (x 50..100) then lane 4 (x 100..150), or branches left as lane 3 (from
    (50, 0) to (100, 25)), which overlaps lane 2 near its start."""
    direction = np.array([50.0, 25.0]) / np.hypot(50.0, 25.0)
    normal = HALF_WIDTH * np.array([-direction[1], direction[0]])
    centre = np.array([[50.0, 0.0], [100.0, 25.0]])
    branch = Lane(3, centre + normal, centre - normal, predecessors=(1,))
    return RoadMap([straight(1, 0.0, 50.0, successors=(2, 3)), straight(2, 50.0, 100.0, successors=(4,),
                                                                         predecessors=(1,)),
                    branch, straight(4, 100.0, 150.0, predecessors=(2,))])


def along_x(track_id: int, x0: float, x1: float, y: float = 0.0, lane_ids=None, speed: float = 10.0) -> Track:
    """A track at ``speed`` m/s along +x from x0 to x1 (m), 25 Hz from frame 1."""
    x = np.arange(x0, x1 + 1e-9, speed * 0.04)
    count = len(x)
    return Track(id=track_id, frames=np.arange(1, count + 1), position=np.column_stack([x, np.full(count, y)]),
                 heading=np.zeros(count), velocity=np.tile([speed, 0.0], (count, 1)),
                 acceleration=np.zeros((count, 2)), length=4.5, width=1.9, vehicle_class="car",
                 driving_direction=2, lane_ids=lane_ids)


def progress_along_log(road_map: RoadMap, track: Track) -> tuple[AgentRoutes, np.ndarray]:
    routes = AgentRoutes(road_map, [track], np.array(road_map.lane_ids))
    return routes, routes.progress(np.zeros(len(track), dtype=np.int64), track.position)


def test_a_track_through_the_chain_has_the_chain_as_route_and_progresses_to_its_length():
    road_map = branching_map()
    track = along_x(1, 2.0, 148.0)                      # on lanes 2 and 3 both near x = 50..60
    routes, progress = progress_along_log(road_map, track)
    assert routes.info(0) == {"route": [1, 2, 4], "route_length_m": pytest.approx(146.0)}
    assert progress[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(progress) > 0.0)
    assert progress[-1] == pytest.approx(146.0)
    assert routes.progress(np.array([0]), np.array([[75.0, 1.5]]))[0] == pytest.approx(73.0)   # beside the centre


def test_a_jump_between_lanes_of_the_log_is_filled_through_the_lane_graph():
    x = along_x(2, 10.0, 140.0).position[:, 0]
    route = log_route(branching_map(), along_x(2, 10.0, 140.0, lane_ids=np.where(x < 75.0, 1, 4)))  # skips lane 2
    assert route.lanes == (1, 2, 4) and route.length == pytest.approx(130.0)


def test_the_branch_is_the_route_of_a_track_taking_it():
    road_map = branching_map()
    centre = np.array([[50.0, 0.0], [100.0, 25.0]])
    turning = along_x(3, 20.0, 49.0)
    branch = centre[0] + np.linspace(0.05, 0.95, 40)[:, None] * (centre[1] - centre[0])
    points = np.concatenate([turning.position, branch])
    count = len(points)
    track = Track(id=3, frames=np.arange(1, count + 1), position=points, heading=np.zeros(count),
                  velocity=np.zeros((count, 2)), acceleration=np.zeros((count, 2)), length=4.5, width=1.9,
                  vehicle_class="car")
    routes, progress = progress_along_log(road_map, track)
    assert routes.routes[0].lanes == (1, 3)
    assert progress[-1] == pytest.approx(routes.lengths[0]) and np.all(np.diff(progress) > 0.0)


def test_a_highd_lane_change_is_a_neighbour_step_that_adds_no_length():
    road_map = highd_road_map((7.5, 11.25, 15.0, 18.75), (20.25, 24.75, 28.5, 32.25), x_range=(-100.0, 300.0))
    track = along_x(4, 0.0, 200.0, y=-26.625)
    lateral = -26.625 - 3.75 * np.clip((track.position[:, 0] - 80.0) / 40.0, 0.0, 1.0)
    lanes = np.where(lateral > -28.5, 7, 8)
    changing = Track(id=4, frames=track.frames, position=np.column_stack([track.position[:, 0], lateral]),
                     heading=track.heading, velocity=track.velocity, acceleration=track.acceleration, length=4.5,
                     width=1.9, vehicle_class="car", driving_direction=2, lane_ids=lanes)
    routes, progress = progress_along_log(road_map, changing)
    assert routes.routes[0].lanes == (7, 8)
    assert routes.lengths[0] == pytest.approx(200.0, abs=0.5)
    assert progress[-1] == pytest.approx(routes.lengths[0]) and np.all(np.diff(progress) >= 0.0)


@pytest.mark.parametrize(("dataset", "track_id"), [("ind", 1), ("ind", 7), ("exid", 13), ("exid", 12)])
def test_built_in_tracks_get_a_route_ending_in_the_lane_of_their_last_frame(dataset, track_id):
    recording = read_levelx(builtin_dir(dataset), 1)
    track = recording.track(track_id)
    route = log_route(recording.road_map, track)
    assert len(route.lanes) >= 2 and len(set(route.lanes)) == len(route.lanes)
    last = int(track.lane_ids[-1]) or recording.road_map.lanes_at(track.position[-1])[0]
    assert route.lanes[-1] == last
    assert route.lanes[0] in (int(track.lane_ids[0]), *recording.road_map.lanes_at(track.position[0]))


@pytest.mark.parametrize("dataset", ["ind", "exid"])
def test_replayed_agents_reach_their_route_length_at_their_last_step(dataset):
    env = envs.parallel_env(dataset=dataset, agents=[1, 2], agent_mode="replay", duration=20.0)
    _, infos = env.reset()
    assert all(info["route"] for info in infos.values())
    history: dict[str, list[dict]] = {}
    while env.agents:
        *_, step_infos = env.step({agent: env.keep_action(agent) for agent in env.agents})
        for name, info in step_infos.items():
            history.setdefault(name, []).append(info)
    for name, steps in history.items():
        progress = [info["route_progress_m"] for info in steps]
        assert steps[-1]["end"] == "log_end" and all(info["on_route"] for info in steps)
        assert progress[-1] == pytest.approx(steps[-1]["route_length_m"], abs=0.5), name
        assert np.all(np.diff(progress) >= -1e-6) and steps[-1]["route"] == infos[name]["route"]


def test_a_controlled_agent_changing_off_its_route_is_not_on_it():
    upper, lower = (7.5, 11.25, 15.0, 18.75), (20.25, 24.75, 28.5, 32.25)
    recording = Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1),
                          [along_x(5, 0.0, 200.0, y=-26.625, lane_ids=None, speed=20.0)],
                          highd_road_map(upper, lower, x_range=(-100.0, 300.0)))
    env = envs.parallel_env(recording=recording, agents=[5], duration=6.0)
    _, reset_infos = env.reset()
    assert reset_infos["vehicle_5"]["route"] == [7]
    right = env._actions.encode(env._actions.nearest_speed_index(20.0), 2)
    infos = []
    while env.agents:
        *_, step = env.step({"vehicle_5": right if not infos else env.keep_action("vehicle_5")})
        infos.append(step["vehicle_5"])
    assert infos[0]["on_route"] and not any(info["off_road"] for info in infos)
    assert not infos[-1]["on_route"] and env.world.lanes_containing(5) == (8,)
    assert infos[-1]["route_progress_m"] > 100.0        # still measured along lane 7's centre line
