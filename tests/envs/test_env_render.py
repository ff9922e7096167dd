"""Tests of the environments' top-down rendering (headless)."""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402

import simcars.envs as envs  # noqa: E402
from simcars.envs.render import ROLE_COLOURS, Renderer  # noqa: E402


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
