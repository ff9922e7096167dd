"""Tests of the environments' top-down rendering (headless)."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402

import simcars.envs as envs  # noqa: E402
from simcars.envs.render import ROAD, ROLE_COLOURS, SCALE_BAR, Renderer, scale_bar_length  # noqa: E402


def colour_pixels(image: np.ndarray, colour) -> int:
    return int(np.all(image == np.array(colour, dtype=np.uint8), axis=-1).sum())


def test_rgb_array_shows_lanes_and_coloured_boxes():
    env = envs.parallel_env(window=(100, 150), agents=[17, 21], background="track", render_mode="rgb_array",
                            render_size=(640, 240))
    env.reset()
    env.step({})
    image = env.render()
    assert image.shape == (240, 640, 3) and image.dtype == np.uint8
    assert colour_pixels(image, ROLE_COLOURS[2]) > 0               # controlled agents
    assert colour_pixels(image, ROLE_COLOURS[1]) > 0               # simulated background
    again = env.render()
    np.testing.assert_array_equal(image, again)                    # deterministic


def test_numpy_fallback_without_pygame_and_follow_view():
    env = envs.parallel_env(window=(100, 150), agents=[17], render_mode="rgb_array", render_follow=17)
    env.reset()
    renderer = Renderer(env.recording.road_map, env.config, use_pygame=False)
    image = renderer.draw(env.world, env.roles(), follow=17)
    assert image.shape == (400, 800, 3)
    assert colour_pixels(image, ROLE_COLOURS[2]) > 100              # the followed agent, at 4 px/m, mid-screen
    ys, xs = np.nonzero(np.all(image == np.array(ROLE_COLOURS[2], dtype=np.uint8), axis=-1))
    assert abs(xs.mean() - 400) < 5 and abs(ys.mean() - 200) < 5
    assert colour_pixels(image, (88, 92, 98)) > 1000                # road


def test_gym_human_and_rgb_modes():
    for dataset in ("SimCARS-inD-v0", "SimCARS-exiD-v0"):
        env = gym.make(dataset, render_mode="rgb_array", duration=1.0)
        env.reset(seed=0)
        image = env.render()
        assert image.ndim == 3 and image.shape[2] == 3 and image.any()
        env.close()
    human = gym.make("SimCARS-highD-v0", render_mode="human", duration=1.0)
    human.reset(seed=0)
    assert human.render() is None
    human.step(human.action_space.sample())
    human.close()


def live_box(image: np.ndarray, role: int = 2) -> tuple[int, int]:
    """(width, height) px of the bounding box of the pixels of ``role``'s colour (one live agent)."""
    ys, xs = np.nonzero(np.all(image == np.array(ROLE_COLOURS[role], dtype=np.uint8), axis=-1))
    return int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


def highd_whole_map(**options):
    env = envs.parallel_env(window=(100, 150), agents=[17], render_mode="rgb_array", **options)
    env.reset()
    return env, env.render()


def test_highd_whole_map_is_a_readable_lane_aligned_crop():
    env, image = highd_whole_map()
    strip = env._renderer.strip
    assert strip is not None and strip.scale > 5.0                  # vs ≈ 1.1 px/m for the whole 700 m strip
    np.testing.assert_allclose(strip.axes, np.eye(2), atol=1e-9)     # highD's lanes run along x
    length = env.world.params.length[env.world.column(17)]           # 4.81 m
    along, across = live_box(image)
    assert along >= 10 and abs(along - length * strip.scale) <= 2 and along > 2 * across
    rows = np.nonzero(np.all(image == np.array(ROAD, dtype=np.uint8), axis=-1).any(axis=1))[0]
    assert rows.max() - rows.min() + 1 >= 0.5 * image.shape[0]       # the road's width fills the frame's height
    x = np.nonzero(np.all(image == np.array(ROLE_COLOURS[2], dtype=np.uint8), axis=-1))[1].mean()
    assert abs(x - image.shape[1] / 2) < 5                           # the frame is centred on the live agent


def test_strip_window_is_kept_on_the_map_and_centred_without_live_agents():
    env, _ = highd_whole_map()
    strip, width, height = env._renderer.strip, *env.config.render_size
    lo, hi = strip.along
    half, margin = width / 2 / strip.scale, 0.025 * width / strip.scale
    for target, centre in ((lo - 500.0, lo - margin + half), (hi + 500.0, hi + margin - half), (None, (lo + hi) / 2)):
        targets = np.zeros((0, 2)) if target is None else np.array([[target, 0.0]])
        view = strip.view(targets, width, height)
        assert abs(view.origin[0] - centre) < 1e-9


@pytest.mark.parametrize("use_pygame", [True, False])
def test_scale_bar_bottom_left_in_both_rasterisers(use_pygame):
    env, _ = highd_whole_map()
    renderer = Renderer(env.recording.road_map, env.config, use_pygame=use_pygame)
    image = renderer.draw(env.world, env.roles())
    scale = renderer.strip.scale
    assert scale_bar_length(scale, 800) == 10.0
    u0, v0, u1, v1 = renderer.scale_bar_box(scale)
    assert u0 == 10 and v1 == 390 and u1 - u0 == round(10.0 * scale)
    assert colour_pixels(image[v0:v1, u0:u1], SCALE_BAR) == (u1 - u0) * (v1 - v0)
    assert colour_pixels(image, SCALE_BAR) < 2 * (u1 - u0 + 10) * 8                # the bar and its end ticks only
    label = image[v1 - 12:v1 + 4, u1 + 3:u1 + 40]
    assert (label.min(axis=-1) > 200).any() == use_pygame            # "10 m", where pygame's fonts are


def test_scale_bar_length_is_round():
    assert [scale_bar_length(scale, 800) for scale in (8.47, 4.0, 1.6, 1.0, 0.72, 20.0)] == \
        [10.0, 20.0, 100.0, 100.0, 200.0, 5.0]


def test_ind_whole_map_is_still_fitted_and_exid_gets_the_aligned_crop():
    ind = gym.make("SimCARS-inD-v0", render_mode="rgb_array", duration=1.0, render_follow=None)
    ind.reset(seed=0)
    image = ind.render()
    assert ind.unwrapped.episode._renderer.strip is None
    road = np.all(image == np.array(ROAD, dtype=np.uint8), axis=-1)
    rows, cols = np.nonzero(road.any(axis=1))[0], np.nonzero(road.any(axis=0))[0]
    assert rows.min() > 0 and rows.max() < image.shape[0] - 1 and cols.min() > 0 and cols.max() < image.shape[1] - 1
    assert rows.max() - rows.min() > 0.9 * image.shape[0]             # the whole junction, fitted
    ind.close()
    exid = gym.make("SimCARS-exiD-v0", render_mode="rgb_array", duration=1.0, render_follow=None)
    exid.reset(seed=0)
    exid.render()
    renderer = exid.unwrapped.episode._renderer
    assert renderer.strip is not None and renderer.strip.scale * 4.5 >= 10  # a 1 km diagonal strip: cars ≥ 10 px
    whole = Renderer(renderer.road_map, exid.unwrapped.config, bounds=renderer.road_map.bounds())
    assert whole.strip is None                                       # ``bounds`` still fits the whole map
    exid.close()


def test_render_scale_and_bounds_overrides():
    env, image = highd_whole_map(render_scale=3.0)
    assert env._renderer.strip.scale == 3.0
    assert abs(live_box(image)[0] - 4.81 * 3.0) <= 2
    bounds = env.recording.road_map.bounds()
    fitted = Renderer(env.recording.road_map, env.config, bounds=bounds)
    assert fitted.strip is None and fitted._map_view.scale == 3.0
    fitted = Renderer(env.recording.road_map, envs.EnvConfig(render_size=(800, 400)), bounds=bounds)
    image = fitted.draw(env.world, env.roles())
    cols = np.nonzero(np.all(image == np.array(ROAD, dtype=np.uint8), axis=-1).any(axis=0))[0]
    assert abs((cols.max() - cols.min() + 1) - 0.95 * 800) <= 2       # the whole 700 m strip, fitted as before


def test_record_video_writes_an_mp4(tmp_path):
    env = gym.make("SimCARS-highD-v0", render_mode="rgb_array", duration=1.0)
    recorder = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: True,
                                        disable_logger=True)
    recorder.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = recorder.step(recorder.action_space.sample())
        done = terminated or truncated
    frames = recorder.recorded_frames
    assert len(frames) > 1 and {(f.shape, f.dtype) for f in frames} == {((400, 800, 3), np.dtype(np.uint8))}
    recorder.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0
