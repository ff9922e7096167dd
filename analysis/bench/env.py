"""``bench_env``: speed of the PettingZoo environment (``simcars.envs.parallel_env``) against highway-env.

Measured on one core, in one run, on the built-in highD recording (default episode: 20 s, decisions every 0.2 s =
5 frames of 40 ms):

(a) ``replay``: every vehicle an agent, following its log (``agent_mode="replay"``, replay background);
(b) ``controlled``: every vehicle an agent, controlled (goal actions: the speed goal nearest the current speed and
    "keep lane"; every vehicle is simulated by the World);
(c) ``ego``: one controlled agent (the first vehicle), every other vehicle replayed (replay background);
(d) ``idm``: one controlled agent, every other vehicle simulated by the ``idm`` background (IDM + MOBIL);
(e) ``reactive``: one controlled agent, the ``reactive`` background (the planner, one batched rollout per decision
    for every planned vehicle);
(f) highway-env's ``highway-fast-v0`` (1 controlled vehicle + 20 others, random actions, 1 s and 5 simulation
    frames per step).

Vehicle-steps/s = Σ over env steps of the vehicles in the scene (present bodies of the World; highway-env: its
road's vehicles) / wall time, resets included. Every row gives both units: env steps/s and simulated
vehicle-seconds per wall second (vehicle-steps/s × simulated seconds per step: an env step is 0.2 s here and 1 s
in highway-fast-v0, while both run 5 simulation frames per step), each with its ratio to highway-env's.
"""

from __future__ import annotations

import math
import os
import time

#: Configurations of ``parallel_env`` measured (name → options).
CONFIGS = {
    "replay": {"agents": "all", "agent_mode": "replay"},
    "controlled": {"agents": "all"},
    "ego": {"agents": "first"},
    "idm": {"agents": "first", "background": "idm"},
    "reactive": {"agents": "first", "background": "reactive"},
}


def _episode_loop(env, seconds: float) -> tuple[float, int, int]:
    """(wall s, env steps, vehicle-steps) of whole episodes run for at least ``seconds``. Controlled agents with
    goal actions hold the action chosen when they enter (``keep_action``: nearest speed goal, keep lane)."""
    from simcars.envs import GoalAction
    from simcars.envs.world import INT

    goal = isinstance(env._actions, GoalAction) and env.controlled
    present = INT["present"]
    steps = vehicles = 0
    start = time.perf_counter()
    while True:
        env.reset(seed=0)
        held: dict = {}
        while env.agents:
            if goal:
                for agent in env.agents:
                    if agent not in held:
                        held[agent] = env.keep_action(agent)
                actions = {agent: held[agent] for agent in env.agents}
            else:
                actions = {}
            env.step(actions)
            steps += 1
            vehicles += int(env.world.state.ints[present].sum())
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return elapsed, steps, vehicles


def simcars_rate(options: dict, seconds: float = 3.0) -> dict[str, float]:
    """Figures of ``parallel_env(**options)`` on the built-in highD recording."""
    import simcars.envs as envs

    options = dict(options)
    if options.get("agents") == "first":
        probe = envs.parallel_env(**{k: v for k, v in options.items() if k != "agents"})
        options["agents"] = [int(probe.agent_ids[0])]
    env = envs.parallel_env(**options)
    _episode_loop(env, 0.0)                                           # warm-up: one episode
    elapsed, steps, vehicles = _episode_loop(env, seconds)
    step_s = env.frames.step / env.recording.meta.frame_rate
    rate = vehicles / elapsed
    return {"steps_per_s": steps / elapsed, "vehicles_per_step": vehicles / steps, "vehicle_steps_per_s": rate,
            "step_seconds": step_s, "vehicle_seconds_per_s": rate * step_s, "agents": len(env.possible_agents),
            "bodies": env.world.num_bodies}


def highway_env_rate(seconds: float = 3.0) -> dict[str, float] | None:
    """Figures of highway-env's ``highway-fast-v0`` with random actions, or None if it is not installed."""
    try:
        import gymnasium as gym
        import highway_env  # noqa: F401  (registers the environments)
        from highway_env.envs.common.abstract import AbstractEnv
    except ImportError:
        return None
    env = gym.make("highway-fast-v0")
    highway: AbstractEnv = env.unwrapped
    env.action_space.seed(0)
    env.reset(seed=0)
    for _ in range(5):                                                 # warm-up
        env.step(env.action_space.sample())
    env.reset(seed=0)
    steps = vehicles = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        vehicles += len(highway.road.vehicles)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    config = highway.config
    step_s = 1.0 / config["policy_frequency"]
    env.close()
    rate = vehicles / elapsed
    return {"steps_per_s": steps / elapsed, "vehicles_per_step": vehicles / steps, "vehicle_steps_per_s": rate,
            "step_seconds": step_s, "vehicle_seconds_per_s": rate * step_s}


def bench_env(seconds: float = 3.0, highway_seconds: float = 3.0) -> dict:
    """Run the measurements (module docstring); returns {config: figures, "highway_env": figures | None,
    "ratios": {config: ours / highway-env vehicle-steps/s | None}, "cpu_count": ...}."""
    result: dict = {name: simcars_rate(options, seconds) for name, options in CONFIGS.items()}
    highway = highway_env_rate(highway_seconds) if highway_seconds > 0 else None
    result["highway_env"] = highway
    result["ratios"] = {name: (result[name]["vehicle_steps_per_s"] / highway["vehicle_steps_per_s"]
                               if highway else None) for name in CONFIGS}
    result["simulated_time_ratios"] = {name: (result[name]["vehicle_seconds_per_s"] / highway["vehicle_seconds_per_s"]
                                              if highway else None) for name in CONFIGS}
    result["target_ratio"] = 20.0
    result["idm_target_simulated_time_ratio"] = 10.0
    result["cpu_count"] = os.cpu_count()
    return result


def format_bench_env(figures: dict) -> str:
    """Human-readable lines of ``bench_env``'s figures."""
    def num(value):
        return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:,.0f}"

    lines = []
    labels = {"replay": "all vehicles replayed (agents + replay background)",
              "controlled": "all vehicles controlled", "ego": "one controlled agent, replay background",
              "idm": "one controlled agent, idm background", "reactive": "one controlled agent, reactive background"}
    for name in CONFIGS:
        f = figures[name]
        ratio, simulated = figures["ratios"][name], figures["simulated_time_ratios"][name]
        lines.append(f"parallel_env highD, {labels[name]}: {f['steps_per_s']:.0f} env steps/s, "
                     f"{num(f['vehicle_seconds_per_s'])} simulated vehicle-s/s ({num(f['vehicle_steps_per_s'])} "
                     f"vehicle-steps/s, {f['vehicles_per_step']:.1f} vehicles, {f['step_seconds']:g} s/step)"
                     + (f"; {ratio:.1f}x highway-env in vehicle-steps/s, {simulated:.1f}x in vehicle-s/s"
                        if ratio else ""))
    h = figures["highway_env"]
    if h:
        lines.append(f"highway-env highway-fast-v0: {h['steps_per_s']:.0f} env steps/s, "
                     f"{num(h['vehicle_seconds_per_s'])} simulated vehicle-s/s ({num(h['vehicle_steps_per_s'])} "
                     f"vehicle-steps/s, {h['vehicles_per_step']:.1f} vehicles, {h['step_seconds']:g} s/step)")
    else:
        lines.append("highway-env not installed: no comparison")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_bench_env(bench_env()))
