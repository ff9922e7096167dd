"""Tests of the PettingZoo environment ``simcars.envs.parallel_env`` on the built-in synthetic recordings."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test, state_test  # noqa: E402
from pettingzoo.utils.conversions import parallel_to_aec  # noqa: E402

import simcars.envs as envs  # noqa: E402
from simcars.envs.env_data import load_recording  # noqa: E402
from simcars.replay import ConfigError  # noqa: E402

WINDOW = (1, 101)             # 4 s of the built-in highD recording: 20 decisions of 0.2 s


def small_env(**options):
    options.setdefault("window", WINDOW)
    return envs.parallel_env(**options)


def test_parallel_api():
    with warnings.catch_warnings():
        warnings.simplefilter("error")                         # PettingZoo reports API problems as warnings
        parallel_api_test(small_env(), num_cycles=1000)


def test_aec_api_after_parallel_to_aec():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        api_test(parallel_to_aec(small_env()), num_cycles=1000)


@pytest.mark.parametrize("options", [{"action_type": "continuous"}, {"background": "track"},
                                     {"dataset": "ind", "window": (0, 100)}, {"dataset": "exid", "window": (0, 100)}],
                         ids=["continuous", "track", "ind", "exid"])
def test_api_variants(options):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(small_env(**options), num_cycles=1000)
        api_test(parallel_to_aec(small_env(**options)), num_cycles=1000)


def test_pettingzoo_seed_and_state_tests():
    parallel_seed_test(lambda: small_env())
    state_test(parallel_to_aec(small_env()), parallel_to_aec(small_env()))


def test_reset_seed_seeds_the_spaces_of_agents_entering_later():
    first, second = small_env(), small_env()
    sampled = []
    for env in (first, second):
        env.reset(seed=3)
        entered, actions = set(env.agents), []
        while env.agents and len(actions) < 40:
            step = {agent: env.action_space(agent).sample() for agent in env.agents}
            actions.append(step)
            env.step({agent: env.keep_action(agent) for agent in env.agents})
            entered |= set(env.agents)
        sampled.append(actions)
        assert len(entered) > len(env.possible_agents) // 2        # agents enter during the episode
    assert sampled[0] == sampled[1]
    first.reset(seed=4)
    second.reset(seed=3)
    assert [first.action_space(a).sample() for a in first.possible_agents] != \
        [second.action_space(a).sample() for a in second.possible_agents]


def test_render_headless():
    render_test(lambda render_mode=None: parallel_to_aec(small_env(window=(1, 31), render_mode=render_mode)))


def run(env, seed: int, steps: int, action_seed: int = 1):
    """Observations, rewards, terminations, truncations and infos of ``steps`` random steps."""
    rng = np.random.default_rng(action_seed)
    history = [env.reset(seed=seed)]
    for _ in range(steps):
        actions = {a: int(rng.integers(env.action_space(a).n)) for a in env.agents}
        history.append(env.step(actions))
        if not env.agents:
            break
    return history


def assert_same(one, two):
    assert len(one) == len(two)
    for a, b in zip(one, two):
        assert len(a) == len(b)
        for da, db in zip(a, b):
            assert da.keys() == db.keys()
            for key in da:
                if isinstance(da[key], np.ndarray):
                    np.testing.assert_array_equal(da[key], db[key])
                else:
                    assert da[key] == db[key]


def test_multi_step_determinism():
    one = run(small_env(), seed=3, steps=20)
    two = run(small_env(), seed=3, steps=20)
    assert_same(one, two)
    again = small_env()
    assert_same(run(again, seed=3, steps=20), run(again, seed=3, steps=20))   # reset restores everything


def test_replay_agents_enter_and_leave_as_recorded():
    window = (1, 401)
    env = envs.parallel_env(window=window, agent_mode="replay")
    recording = load_recording("highd")
    step = env.frames.step
    expected = {f"vehicle_{i}" for i, t in recording.tracks.items()
                if t.first_frame <= window[1] and t.last_frame >= window[0] and env.frames.entry(t.first_frame)
                < env.frames.end and env.frames.entry(t.first_frame) <= t.last_frame}
    assert set(env.possible_agents) == expected
    observations, _ = env.reset()
    initial = set(observations)
    frame, seen, done = window[0], set(), set()
    while env.agents:
        previous = set(env.agents)
        observations, rewards, terminations, truncations, infos = env.step({a: 0 for a in env.agents})
        frame += step
        assert env.world.frame == frame
        for name in observations:
            track = recording.tracks[int(name[len("vehicle_"):])]
            if name not in previous:                               # enters at its first decision frame
                assert env.frames.entry(track.first_frame) == frame and name not in seen | initial
                seen.add(name)
                assert not truncations[name] and not terminations[name]
            else:                                                  # leaves when its log ends
                leaving = track.last_frame <= frame or frame >= env.frames.end
                assert truncations[name] == leaving and not terminations[name]
                if leaving:
                    done.add(name)
                    assert infos[name]["end"] == ("log_end" if track.last_frame <= frame else "episode_end")
                    assert infos[name]["frame"] == min(track.last_frame, frame)
            if name in env.agents:                                 # positions equal to the log
                column = env.world.column(track.id)
                np.testing.assert_array_equal(env.world.positions[0, column], track.position[track.index(frame)])
        alive = {n for n in expected if env.frames.entry(recording.tracks[int(n[8:])].first_frame) <= frame
                 < recording.tracks[int(n[8:])].last_frame and frame < env.frames.end}
        assert set(env.agents) == alive
    assert done == expected == initial | seen


def test_keep_speed_and_lane_stays_close_to_the_log():
    recording = load_recording("highd")
    cruising = [i for i in recording.tracks_at(100) if recording.tracks[i].last_frame > 200
                and np.abs(recording.tracks[i].acceleration[recording.tracks[i].index(100):
                                                           recording.tracks[i].index(150)]).max() < 0.1][:3]
    assert cruising
    for track_id in cruising:
        track = recording.tracks[track_id]
        speed = float(np.hypot(*track.velocity[track.index(100)]))
        for options in ({"speed_goals": (speed,)}, {}):            # exact speed goal, then the nearest of the grid
            env = envs.parallel_env(window=(100, 200), agents=[track_id], **options)
            env.reset()
            agent = f"vehicle_{track_id}"
            action = env.keep_action(agent)
            for _ in range(10):                                    # 2 s
                env.step({agent: action})
                position = env.world.positions[0, env.world.column(track_id)]
                error = np.hypot(*(position - track.position[track.index(env.world.frame)]))
                assert error < (0.5 if options else 1.5), (track_id, options, error)


def test_controlled_agents_rewards_and_infos():
    env = small_env(agents=[17, 21], background="track")
    observations, infos = env.reset()
    assert set(observations) == {"vehicle_17", "vehicle_21"}
    space = env.observation_space("vehicle_17")
    assert all(space.contains(o) for o in observations.values())
    observations, rewards, terminations, truncations, infos = env.step({a: env.keep_action(a) for a in env.agents})
    info = infos["vehicle_17"]
    assert set(info["metrics"]) == {"lane_change", "headway", "fast", "slow", "collision"}
    assert set(info["outcome"]) == {"lane_transitions", "final_speed", "headway", "max_env_force"}
    weights = np.array([0.0, 1.0, 1.0, 0.0, 2.0])
    assert rewards["vehicle_17"] == pytest.approx(float(np.dot(weights, list(info["metrics"].values()))))
    assert all(type(v) is bool for v in (*terminations.values(), *truncations.values()))
    assert all(type(v) is float for v in rewards.values())
    state = env.state()
    assert env.state_space.contains(state)


def test_per_agent_reward_profiles():
    env = small_env(agents=[17, 21], reward_profiles={17: {"fast": 10.0, "bias": 1.0}})
    env.reset()
    _, rewards, _, _, infos = env.step({})
    assert rewards["vehicle_17"] == pytest.approx(10.0 * infos["vehicle_17"]["metrics"]["fast"] + 1.0)
    assert rewards["vehicle_21"] != pytest.approx(10.0 * infos["vehicle_21"]["metrics"]["fast"] + 1.0)


def test_crash_terminates_and_removes_the_agent():
    recording = load_recording("highd")
    # a follower told to drive at 45 m/s rear-ends its leader (the leader replays its log)
    env = envs.parallel_env(window=(1, 400), agents="all")
    env.reset()
    fastest = env._actions.encode(len(env.config.speed_goals) - 1, 1)
    ended = {}
    while env.agents and len(ended) < 3:
        _, _, terminations, _, infos = env.step({a: fastest for a in env.agents})
        ended.update({a: infos[a]["end"] for a, t in terminations.items() if t})
    assert "crash" in ended.values()
    crashed = next(a for a, why in ended.items() if why == "crash")
    track_id = int(crashed[len("vehicle_"):])
    assert crashed not in env.agents
    if track_id in env.world.body_ids:                             # removed: absent, or dropped from the World
        assert env.world.modes[0, env.world.column(track_id)] == envs.BodyMode.ABSENT
    assert recording                                                # (the built-in data, read once)


def test_continuous_actions():
    env = small_env(agents=[17], action_type="continuous")
    env.reset()
    space = env.action_space("vehicle_17")
    assert space.shape == (2,) and space.low.min() == -1 and space.high.max() == 1
    speed0 = env.world.longitudinal_speeds[0, env.world.column(17)]
    for _ in range(5):
        env.step({"vehicle_17": np.array([1.0, 0.0], dtype=np.float32)})
    faster = env.world.longitudinal_speeds[0, env.world.column(17)]
    assert faster > speed0 + 3.0                                    # ~11 m/s² for 1 s
    with pytest.raises(ConfigError, match="vehicle_17"):
        env.step({"vehicle_17": np.array([np.nan, 0.0])})


def test_clone_and_restore():
    env = small_env(agents=[17, 21, 30])
    env.reset()
    env.step({})
    snapshot = env.clone()
    first = [env.step({a: 40 for a in env.agents}) for _ in range(5)]
    env.restore(snapshot)
    second = [env.step({a: 40 for a in env.agents}) for _ in range(5)]
    assert_same(first, second)
    env.restore(snapshot)                                           # a snapshot can be restored again
    assert_same(first[:1], [env.step({a: 40 for a in env.agents})])


@pytest.mark.parametrize("background", ["track", "reactive"])
def test_background_modes_simulate_the_others(background):
    env = small_env(window=(100, 150), agents=[17], background=background, reactive_radius=30.0)
    env.reset()
    for _ in range(5):
        env.step({})
    roles = env.roles()
    assert (roles == 1).any()                                       # some background vehicles are simulated
    if background == "reactive":
        assert env._background.planned_calls > 0


def test_reactive_background_with_several_agents():
    env = small_env(window=(100, 150), agents=[13, 17, 18], background="reactive", reactive_radius=30.0)
    env.reset()
    for _ in range(3):
        env.step({})
    assert env._background.planned_calls > 0


def test_scene_agents():
    env = envs.parallel_env(agents="scene")
    assert set(env.possible_agents) == {f"vehicle_{i}" for i in (183, 186, 154, 169, 171, 173, 176)}
    observations, _ = env.reset()
    assert set(observations) == set(env.possible_agents)            # all present over the scene's window


def test_other_datasets():
    for dataset in ("ind", "exid"):
        env = envs.parallel_env(dataset=dataset, window=(0, 50))
        observations, _ = env.reset()
        assert observations
        env.step({a: env.keep_action(a) for a in env.agents})


def test_bad_options_raise_config_error_naming_them():
    with pytest.raises(ConfigError, match=r"unknown option\(s\) \['colour'\]"):
        envs.parallel_env(colour="red")
    with pytest.raises(ConfigError, match="'background' must be one of .* got 'smart'"):
        envs.parallel_env(background="smart")
    with pytest.raises(ConfigError, match="decision_interval = 0.1 s is not a whole number of frames"):
        envs.parallel_env(decision_interval=0.1)
    with pytest.raises(ConfigError, match="'agents': recording 1 has no track 99999"):
        envs.parallel_env(agents=[99999])
    with pytest.raises(ConfigError, match="'window'"):
        envs.parallel_env(window=(10, 5))
    with pytest.raises(ConfigError, match="ego_id.*Gymnasium"):
        envs.parallel_env(ego_id=3)
    with pytest.raises(ConfigError, match="reward_profile.*unknown metric"):
        envs.parallel_env(reward_profile={"speed": 1.0})
    env = small_env(agents=[17])
    env.reset()
    with pytest.raises(ConfigError, match="unknown agent 'car_1'"):
        env.step({"car_1": 0})
    with pytest.raises(ConfigError, match="action 1000 of agent vehicle_17"):
        env.step({"vehicle_17": 1000})


def test_default_config_lists_every_option():
    from simcars.envs.env_config import OPTION_DOCS, default_config

    parallel, gym = default_config("parallel"), default_config("gym")
    assert set(parallel) | set(gym) == set(OPTION_DOCS)
    assert "agents" in parallel and "ego_id" in gym and "ego_id" not in parallel
    assert parallel["background"] == "replay" and parallel["decision_interval"] == 0.2


def test_observation_is_ego_centred_and_normalised():
    from simcars.envs.observations import EGO_FEATURES, NEIGHBOUR_FEATURES

    env = envs.parallel_env(window=(100, 150), agent_mode="replay", neighbours=4, observation_range=80.0)
    observations, _ = env.reset()
    names = env.observation_names
    assert len(names) == len(EGO_FEATURES) + 4 * len(NEIGHBOUR_FEATURES) == observations["vehicle_17"].shape[0]
    world = env.world
    ego = world.column(17)
    observation = observations["vehicle_17"]
    speed = world.longitudinal_speeds[0, ego]
    assert observation[names.index("ego.speed")] == pytest.approx(speed / 40.0, abs=1e-6)
    assert abs(observation[names.index("ego.lane_offset")]) < 0.5          # near its lane's centre line
    present = world.state.ints[envs.world.INT["present"], 0] == 1
    offsets = world.positions[0] - world.positions[0, ego]
    distance = np.hypot(offsets[:, 0], offsets[:, 1])
    distance[~present | (np.arange(world.num_bodies) == ego)] = np.inf
    nearest = int(np.argmin(distance))
    heading = world.headings[0, ego]
    ahead = offsets[nearest, 0] * np.cos(heading) + offsets[nearest, 1] * np.sin(heading)
    left = -offsets[nearest, 0] * np.sin(heading) + offsets[nearest, 1] * np.cos(heading)
    assert observation[names.index("n1.presence")] == 1.0
    assert observation[names.index("n1.x")] == pytest.approx(ahead / 80.0, abs=1e-6)
    assert observation[names.index("n1.y")] == pytest.approx(np.clip(left / 16.0, -1, 1), abs=1e-6)
    assert np.all(np.abs(observation) <= 1.0) and observation.dtype == np.float32
