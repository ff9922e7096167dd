"""``bench_world``: speed of the SCM world (``simcars.envs.World``) against highway-env's road simulation.

Measured on one core, in one run:
(a) one world with 40 bodies, all controlled: body-steps/s (target ≥ 2,000,000);
(b) 512 worlds × 8 bodies, all controlled: body-steps/s (target ≥ 20,000,000);
(c) ``clone()`` of a 40-body world: µs per clone (target ≤ 5 µs);
(d) highway-env's ``road.act(); road.step(dt)`` with the same number of vehicles as (a), vehicle-steps/s, and the
    ratios (a)/(d) and (b)/(d). Skipped (reported as None) when highway-env is not installed;
(e) a real-sized world: the built-in highD recording half-way through, every vehicle on the road controlled (its
    recorded speed as speed goal, its lane as lane goal), the others recorded, in 1 and in 256 worlds: controlled
    body-steps/s.

The scene is synthetic and deterministic: a 3 + 3-lane highD road with ``bodies`` cars spread over the lanes at
25–33 m/s, each given a speed goal and a lane goal so the controller, tyres and headway all work.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from simcars.envs.world import Action, World, WorldConfig
from simcars.replay import Recording, RecordingMeta, Track, highd_road_map

#: highD markings (image y, m) of the benchmark road: 3 lanes per carriageway.
UPPER = (7.5, 11.25, 15.0, 18.75)
LOWER = (20.25, 24.75, 28.5, 32.25)


def benchmark_recording(bodies: int, seconds: float = 20.0) -> Recording:
    """A highD-like recording of ``bodies`` cars cruising in the 3 lower (+x) lanes, ≥ 30 m apart per lane."""
    frames = int(round(seconds * 25))
    road = highd_road_map(UPPER, LOWER, x_range=(-200.0, 200.0 + 35.0 * frames * 0.04 + 40.0 * bodies))
    tracks = []
    lane_centres = [-(LOWER[k] + LOWER[k + 1]) / 2 for k in range(3)]
    for n in range(bodies):
        lane = n % 3
        speed = 25.0 + (n * 7919 % 9)
        x0 = 40.0 * (n // 3) + 13.0 * lane
        t = np.arange(frames) * 0.04
        position = np.column_stack([x0 + speed * t, np.full(frames, lane_centres[lane])])
        tracks.append(Track(
            id=n + 1, frames=np.arange(1, frames + 1), position=position, heading=np.zeros(frames),
            velocity=np.tile([speed, 0.0], (frames, 1)), acceleration=np.zeros((frames, 2)),
            length=4.5, width=1.9, vehicle_class="car", driving_direction=2,
            lane_ids=np.full(frames, 6 + lane)))
    return Recording(RecordingMeta("highd", 1, frame_rate=25.0, first_frame=1), tracks, road)


def controlled_world(bodies: int, worlds: int, config: WorldConfig | None = None) -> World:
    """``worlds`` clones of a world of ``bodies`` controlled cars at frame 2 with per-world speed goals."""
    recording = benchmark_recording(bodies)
    world = World.from_recording(recording, 2, config=config).clone(worlds)
    goals = 20.0 + 15.0 * np.arange(worlds) / max(worlds - 1, 1)
    for n, body in enumerate(world.body_ids):
        lane = 6 + (n + 1) % 3
        world.do(int(body), Action(goals, 2 + 62.5, lane, 2), 2)
    return world


def recording_world(worlds: int) -> tuple[World, int]:
    """(World, controlled bodies): ``worlds`` clones of the built-in highD recording half-way through with every
    vehicle on the road controlled — speed goal its recorded speed, lane goal its lane (case (e))."""
    from simcars.envs.env_data import resolve_recording
    from simcars.envs.world import REAL

    recording = resolve_recording("highd", None, None)
    first, last = recording.frame_range
    frame = (first + last) // 2
    world = World.from_recording(recording, frame)
    s = world.state
    speed = s.real[REAL["vx"], 0] * s.real[REAL["cos_h"], 0] + s.real[REAL["vy"], 0] * s.real[REAL["sin_h"], 0]
    lanes = s.lanes[0]
    controlled = [n for n, body in enumerate(world.body_ids)
                  if recording.tracks[int(body)].first_frame < frame < recording.tracks[int(body)].last_frame]
    world = world.clone(worlds)
    for n in controlled:
        lane = int(world.lane_index.ids[lanes[n].argmax()]) if lanes[n].any() else -1
        world.do(int(world.body_ids[n]), Action(float(speed[n]), frame, lane, frame), frame)
    return world, len(controlled)


def _rate(world: World, steps: int, bodies: int | None = None) -> float:
    """Body-steps/s of ``steps`` steps (of ``bodies`` bodies per world; default every body)."""
    world.step()                                    # warm-up (first step uses recorded accelerations)
    start = time.perf_counter()
    for _ in range(steps):
        world.step()
    elapsed = time.perf_counter() - start
    return world.batch_size * (world.num_bodies if bodies is None else bodies) * steps / elapsed


def _clone_us(world: World, repeats: int) -> float:
    world.clone()
    start = time.perf_counter()
    for _ in range(repeats):
        world.clone()
    return (time.perf_counter() - start) / repeats * 1e6


def highway_env_rate(vehicles: int, steps: int) -> tuple[float, int] | None:
    """(vehicle-steps/s, vehicles) of highway-env's road simulation (``road.act(); road.step(dt)``) on a 3-lane
    highway with ``vehicles`` vehicles (ego included), or None if highway-env is not installed."""
    try:
        import gymnasium as gym
        import highway_env  # noqa: F401  (registers the environments)
        from highway_env.envs.common.abstract import AbstractEnv
    except ImportError:
        return None
    env = gym.make("highway-v0", config={"vehicles_count": vehicles - 1, "lanes_count": 3,
                                         "simulation_frequency": 25, "duration": 10_000})
    env.reset(seed=0)
    highway: AbstractEnv = env.unwrapped
    road = highway.road
    count = len(road.vehicles)
    dt = 1.0 / 25
    road.act()
    road.step(dt)
    start = time.perf_counter()
    for _ in range(steps):
        road.act()
        road.step(dt)
    elapsed = time.perf_counter() - start
    env.close()
    return count * steps / elapsed, count


def bench_world(single_bodies: int = 40, batch_worlds: int = 512, batch_bodies: int = 8, steps: int = 200,
                clone_repeats: int = 2000, highway_steps: int = 100,
                recording_worlds: tuple[int, ...] = (1, 256)) -> dict:
    """Run the measurements; returns a dict of figures (rates in steps/s, clone in µs, ratios)."""
    single = _rate(controlled_world(single_bodies, 1), steps)
    batched = _rate(controlled_world(batch_bodies, batch_worlds), max(steps // 4, 1))
    real_sized = {}
    for worlds in recording_worlds:
        world, controlled = recording_world(worlds)
        real_sized[worlds] = (_rate(world, max(steps // worlds, 4), controlled), controlled)
    clone = _clone_us(World.from_recording(benchmark_recording(single_bodies), 2), clone_repeats)
    measured = highway_env_rate(single_bodies, highway_steps) if highway_steps > 0 else None
    highway, highway_vehicles = measured if measured else (None, None)
    return {
        "single_world_bodies": single_bodies,
        "single_world_body_steps_per_s": single,
        "batch_worlds": batch_worlds,
        "batch_bodies": batch_bodies,
        "batch_body_steps_per_s": batched,
        "clone_bodies": single_bodies,
        "clone_us": clone,
        "highway_env_vehicles": highway_vehicles,
        "highway_env_vehicle_steps_per_s": highway,
        "ratio_single_vs_highway_env": None if not highway else single / highway,
        "ratio_batch_vs_highway_env": None if not highway else batched / highway,
        "recording_controlled_bodies": {w: c for w, (_, c) in real_sized.items()},
        "recording_controlled_body_steps_per_s": {w: r for w, (r, _) in real_sized.items()},
        "cpu_count": os.cpu_count(),
    }


def format_bench_world(figures: dict) -> str:
    """Human-readable lines of ``bench_world``'s figures."""
    def num(value, unit=""):
        return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:,.0f}{unit}"

    lines = [
        f"single world, {figures['single_world_bodies']} controlled bodies: "
        f"{num(figures['single_world_body_steps_per_s'])} body-steps/s (target >= 2,000,000)",
        f"{figures['batch_worlds']} worlds x {figures['batch_bodies']} bodies: "
        f"{num(figures['batch_body_steps_per_s'])} body-steps/s (target >= 20,000,000)",
        f"clone() of a {figures['clone_bodies']}-body world: {figures['clone_us']:.1f} us (target <= 5 us)",
        f"highway-env road, {figures['highway_env_vehicles'] or 'no'} vehicles: "
        f"{num(figures['highway_env_vehicle_steps_per_s'])} vehicle-steps/s",
    ]
    for worlds, rate in figures["recording_controlled_body_steps_per_s"].items():
        lines.append(f"built-in highD recording half-way, {figures['recording_controlled_bodies'][worlds]} vehicles "
                     f"controlled, {worlds} world{'s' if worlds > 1 else ''}: {num(rate)} controlled body-steps/s")
    if figures["ratio_single_vs_highway_env"] is not None:
        lines.append(f"ratio single/highway-env: {figures['ratio_single_vs_highway_env']:.1f}x; "
                     f"batch/highway-env: {figures['ratio_batch_vs_highway_env']:.1f}x")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_bench_world(bench_world()))
