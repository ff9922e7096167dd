"""The observation types (``simcars.envs.observations``, ``observation_grids``): fixed shapes in both environments,
and what the occupancy grid, the time-to-collision bins and the rgb image show of hand-made traffic."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import simcars.envs as envs
from simcars.envs.observation_grids import GRID_CHANNELS, TTC_SPEED_OFFSETS
from simcars.envs.observations import EGO_COLOUR, OBSERVATION_TYPES
from simcars.envs.render import ROLE_COLOURS
from simcars.replay import ConfigError, Recording, RecordingMeta, Track
from simcars.replay.highd_map import highd_road_map

UPPER = (7.5, 11.25, 15.0, 18.75)
LOWER = (20.25, 24.75, 28.5, 32.25)
MIDDLE = -(LOWER[1] + LOWER[2]) / 2                  # the middle lane of the +x carriageway (map y, m)
LEFTMOST = -(LOWER[0] + LOWER[1]) / 2                # its left lane (no left neighbour for +x drivers)
START = 6                                            # first frame with a recorded velocity (a backward difference)


def cruising(track_id: int, x0: float, speed: float, y: float = MIDDLE, frames: int = 100) -> Track:
    """A car at ``x0`` (m) at frame ``START``, driving at ``speed`` (m/s) along +x."""
    t = (np.arange(frames) + 1 - START) * 0.04
    return Track(id=track_id, frames=np.arange(1, frames + 1),
                 position=np.column_stack([x0 + speed * t, np.full(frames, y)]), heading=np.zeros(frames),
                 velocity=np.tile([speed, 0.0], (frames, 1)), acceleration=np.zeros((frames, 2)), length=4.5,
                 width=1.9, vehicle_class="car", driving_direction=2, lane_ids=np.full(frames, 7))


def road(*tracks: Track) -> Recording:
    return Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1), tracks,
                     highd_road_map(UPPER, LOWER, x_range=(-100.0, 400.0)))


def first_observation(observation_type: str, *tracks: Track, **options) -> np.ndarray:
    """The observation of vehicle 1 (the only agent) at frame ``START`` on a road with ``tracks``."""
    env = envs.parallel_env(recording=road(*tracks), agents=[1], window=(START, START + 50),
                            observation_type=observation_type, **options)
    observations, _ = env.reset(seed=0)
    return observations["vehicle_1"]


TRAFFIC = (cruising(1, 0.0, 25.0), cruising(2, 30.0, 20.0), cruising(3, -20.0, 30.0, y=LEFTMOST))


@pytest.mark.parametrize("observation_type", OBSERVATION_TYPES)
def test_every_type_has_a_fixed_shape_in_both_environments(observation_type):
    parallel = envs.parallel_env(recording=road(*TRAFFIC), duration=2.0, observation_type=observation_type)
    space = parallel.observation_space("vehicle_1")
    observations, _ = parallel.reset(seed=0)
    while parallel.agents:
        assert all(o.shape == space.shape and o.dtype == space.dtype and space.contains(o)
                   for o in observations.values())
        observations, *_ = parallel.step({agent: parallel.keep_action(agent) for agent in parallel.agents})
    names = parallel.observation_names
    assert len(names) == (space.shape[-1] if observation_type == "rgb" else space.shape[0])
    single = envs.SimCARSEnv(recording=road(*TRAFFIC), ego_id=1, duration=2.0, observation_type=observation_type)
    assert single.observation_space == space
    observation, _ = single.reset(seed=0)
    assert single.observation_space.contains(observation)
    observation, *_ = single.step(single.action_space.sample())
    assert single.observation_space.contains(observation)


def test_grid_marks_a_vehicle_ahead_in_its_cell():
    grid = first_observation("occupancy_grid", cruising(1, 0.0, 25.0), cruising(2, 30.0, 20.0))
    assert grid.shape == (len(GRID_CHANNELS), 21, 9)
    presence, vx, vy, on_road = grid
    row, col = int((52.5 - 30.0) // 5.0), 4                        # 30 m ahead, on the ego's centre line
    assert np.argwhere(presence == 1.0).tolist() == [[row, col]]
    assert vx[row, col] == pytest.approx(-5.0 / 20.0) and vy[row, col] == pytest.approx(0.0, abs=1e-6)
    assert on_road[10, 4] == 1.0 and not on_road[:, -1].any()      # the right edge (8 m right) is beside the road
    behind = first_observation("occupancy_grid", cruising(1, 0.0, 25.0), cruising(2, -12.0, 25.0, y=LEFTMOST))
    assert np.argwhere(behind[0] == 1.0).tolist() == [[int((52.5 + 12.0) // 5.0), int((9.0 - 4.125) // 2.0)]]


def test_grid_cells_and_steps_are_options():
    grid = first_observation("occupancy_grid", cruising(1, 0.0, 25.0), cruising(2, 30.0, 20.0), grid_cells=(8, 3),
                             grid_step=(10.0, 4.0))
    assert grid.shape == (4, 8, 3) and np.argwhere(grid[0] == 1.0).tolist() == [[1, 1]]
    with pytest.raises(ConfigError, match="grid_cells"):
        envs.parallel_env(grid_cells=(0, 3))


def test_ttc_marks_the_bin_of_a_closing_vehicle_ahead():
    ttc = first_observation("time_to_collision", cruising(1, 0.0, 30.0), cruising(2, 40.0, 20.0))
    assert ttc.shape == (len(TTC_SPEED_OFFSETS), 3, 10)
    gap = 40.0 - 4.5                                                # bumper to bumper (m)
    for s, offset in enumerate(TTC_SPEED_OFFSETS):
        expected = np.zeros((3, 10))
        time = gap / (30.0 + offset - 20.0)
        if time < 5.0:
            expected[1, int(time // 0.5)] = 1.0                     # own lane; both neighbours exist and are empty
        assert np.array_equal(ttc[s], expected), offset
    assert ttc[1, 1].argmax() == 7                                  # 3.55 s at the current speed


def test_ttc_marks_nothing_for_a_vehicle_driving_away_and_fills_a_missing_lane():
    ttc = first_observation("time_to_collision", cruising(1, 0.0, 30.0, y=LEFTMOST),
                            cruising(2, 40.0, 40.0, y=LEFTMOST))
    assert (ttc[:, 0] == 1.0).all()                                 # no lane left of the leftmost lane
    assert not ttc[:, 1:].any()


def test_rgb_shows_the_ego_at_the_centre_and_is_deterministic():
    tracks = (cruising(1, 0.0, 25.0), cruising(2, 20.0, 25.0))
    image = first_observation("rgb", *tracks)
    assert image.shape == (84, 84, 3) and image.dtype == np.uint8
    assert tuple(image[42, 42]) == EGO_COLOUR
    assert tuple(image[42, 42 + 30]) == ROLE_COLOURS[0]            # the recorded leader 20 m ahead at 1.5 px/m
    assert np.array_equal(image, first_observation("rgb", *tracks))
    small = first_observation("rgb", *tracks, image_size=(32, 24), image_scale=2.0)
    assert small.shape == (24, 32, 3) and tuple(small[12, 16]) == EGO_COLOUR


@pytest.mark.parametrize("observation_type", OBSERVATION_TYPES)
def test_check_env_and_parallel_api_test(observation_type):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(envs.SimCARSEnv(recording=road(*TRAFFIC), duration=2.0, observation_type=observation_type),
                  skip_render_check=True)
        parallel_api_test(envs.parallel_env(recording=road(*TRAFFIC), duration=2.0,
                                            observation_type=observation_type), num_cycles=100)


@pytest.mark.parametrize("observation_type", OBSERVATION_TYPES)
def test_environments_pickle_mid_episode(observation_type):
    env = envs.parallel_env(recording=road(*TRAFFIC), duration=2.0, observation_type=observation_type)
    env.reset(seed=0)
    env.step({agent: env.keep_action(agent) for agent in env.agents})
    copied = pickle.loads(pickle.dumps(env))
    actions = {agent: env.keep_action(agent) for agent in env.agents}
    ours, theirs = env.step(actions)[0], copied.step(actions)[0]
    assert ours.keys() == theirs.keys() and all(np.array_equal(ours[k], theirs[k]) for k in ours)
