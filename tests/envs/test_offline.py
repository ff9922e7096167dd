"""Offline RL data (``simcars.envs.write_minari_dataset``): the recorded vehicles of the built-in highD recording's
first 10 s as a Minari dataset, checked against the replay environment; refusals and failures leave datasets
intact. Every dataset is written under a temporary folder, never the user's ~/.minari."""

from __future__ import annotations

import os
import sys

import minari
import numpy as np
import pytest

import simcars.envs as envs
from simcars.envs.world import SPEED_GOALS, extract_actions
from simcars.replay import ConfigError, OutputError, SceneError

WINDOW = (1, 251)                # 10 s: 50 decisions of 0.2 s (5 frames)
STEP = 5
DATASET_ID = "simcars/highd-test-v0"
LEFT, KEEP, RIGHT = 0, 1, 2


@pytest.fixture(scope="module")
def replay():
    """The replay environment the dataset is made from."""
    return envs.parallel_env(dataset="highd", agent_mode="replay", agents="all", window=WINDOW)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    root = tmp_path_factory.mktemp("minari")
    return root, envs.write_minari_dataset(DATASET_ID, window=WINDOW, root=root)


@pytest.fixture
def loaded(written, monkeypatch):
    root, _ = written
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return minari.load_dataset(DATASET_ID)


def extractable(recording, track_id: int) -> bool:
    try:
        extract_actions(recording, track_id)
    except SceneError:
        return False
    return True


def test_one_episode_per_recorded_vehicle_with_extractable_actions(loaded, replay):
    ids = [int(name.removeprefix("vehicle_")) for name in replay.possible_agents]
    kept = [i for i in ids if extractable(replay.recording, i)]
    meta = loaded.storage.metadata["simcars"]
    assert loaded.total_episodes == len(kept) == len(ids) - len(meta["skipped"]) > 50
    assert meta["track_ids"] == kept and set(meta["skipped"]) == {str(i) for i in ids if i not in kept}
    assert [int(episode.infos["track_id"][0]) for episode in loaded] == kept
    assert loaded.total_steps == sum(len(episode.rewards) for episode in loaded)


def test_spaces_are_the_environments_and_actions_lie_in_them(loaded, replay):
    agent = replay.possible_agents[0]
    assert loaded.observation_space == replay.observation_space(agent)
    assert loaded.action_space == replay.action_space(agent)
    for episode in loaded:
        assert all(loaded.action_space.contains(int(action)) for action in episode.actions)
        assert all(loaded.observation_space.contains(observation) for observation in episode.observations)


def test_transitions_are_what_the_replay_environment_gives(loaded, replay):
    """Observations, rewards, ends and frames of every vehicle at every step, as the replay environment gives them."""
    observations, infos = replay.reset()
    seen = {name: ([observation], [], [], [], [infos[name]["frame"]]) for name, observation in observations.items()}
    while replay.agents:
        observations, rewards, terminations, truncations, infos = replay.step({})
        for name, observation in observations.items():
            steps = seen.setdefault(name, ([], [], [], [], []))
            steps[0].append(observation)
            steps[4].append(infos[name]["frame"])
            if name in terminations and len(steps[0]) > 1:
                steps[1].append(rewards[name])
                steps[2].append(terminations[name])
                steps[3].append(truncations[name])
    for episode in loaded:
        kept, rewards, terminations, truncations, frames = seen[f"vehicle_{episode.infos['track_id'][0]}"]
        assert np.array_equal(episode.observations, np.stack(kept))
        assert episode.rewards.tolist() == rewards and episode.infos["frame"].tolist() == frames
        assert episode.terminations.tolist() == terminations and not any(terminations)
        assert episode.truncations.tolist() == truncations == [False] * (len(truncations) - 1) + [True]


def test_speed_goals_are_the_nearest_to_the_extracted_ones(loaded, replay):
    """Step t's action: the extracted action in force over the interval (the latest starting before the next
    decision) as the nearest speed goal of the environment's."""
    for episode in loaded:
        actions = extract_actions(replay.recording, int(episode.infos["track_id"][0]))
        for frame, action in zip(episode.infos["frame"], episode.actions):
            starting = [a for a in actions if a.start_frame < frame + STEP] or [actions[0]]
            assert action // 3 == int(np.argmin(np.abs(SPEED_GOALS - starting[-1].speed)))


def test_a_recorded_lane_change_is_one_lane_change_action_in_its_direction(loaded, replay):
    recording = replay.recording
    changed = 0
    for episode in loaded:
        track = recording.track(int(episode.infos["track_id"][0]))
        first, last = (recording.road_map.lanes_at(track.position[frame - track.first_frame])
                       for frame in episode.infos["frame"][[0, -1]])
        if len(first) != 1 or len(last) != 1 or first == last:
            continue
        lane = recording.road_map.lanes[first[0]]
        expected = LEFT if last[0] == lane.left_id else RIGHT if last[0] == lane.right_id else None
        changes = episode.actions[episode.actions % 3 != KEEP] % 3
        assert expected is not None and changes.tolist() == [expected]
        changed += 1
    assert changed >= 1                                        # vehicle 22 moves from lane 7 to lane 8


def test_metadata_records_recording_frames_and_options(loaded, replay):
    meta = loaded.storage.metadata["simcars"]
    assert meta["recording"]["dataset"] == "highd" and meta["recording"]["recording_id"] == 1
    assert meta["frames"] == {"first": 1, "last": 251, "decision_frames": STEP, "last_decision": 251}
    options = meta["env_options"]
    assert options["agent_mode"] == "replay" and options["agents"] == "all" and options["window"] == list(WINDOW)
    assert options["decision_interval"] == 0.2 and options["reward_profile"]["weights"] == [0.0, 1.0, 1.0, 0.0, 2.0]
    assert options["extraction"]["interval_s"] == 0.48 and "contact_model" in options["world_config"]
    assert meta["observation_names"] == list(replay.observation_names)
    assert len(meta["observation_names"]) == loaded.observation_space.shape[0]


def test_multidiscrete_goal_actions_on_a_lanelet_map(tmp_path):
    dataset = envs.write_minari_dataset("exid-v0", window=(1, 51), root=tmp_path, dataset="exid",
                                        goal_space="multidiscrete")
    assert dataset.action_space == envs.parallel_env(dataset="exid", window=(1, 51), agent_mode="replay",
                                                     goal_space="multidiscrete").action_space("vehicle_1")
    assert dataset.total_episodes > 5
    assert all(dataset.action_space.contains(action) for episode in dataset for action in episode.actions)


def test_an_existing_dataset_is_replaced_only_with_force(tmp_path):
    first = envs.write_minari_dataset(DATASET_ID, window=(1, 51), root=tmp_path)
    with pytest.raises(ConfigError, match="already exists .* force=True"):
        envs.write_minari_dataset(DATASET_ID, window=(1, 101), root=tmp_path)
    assert minari.MinariDataset(tmp_path / DATASET_ID / "data").total_steps == first.total_steps
    second = envs.write_minari_dataset(DATASET_ID, window=(1, 101), root=tmp_path, force=True, neighbours=2)
    assert second.total_steps > first.total_steps and second.observation_space.shape == (10 + 2 * 9,)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["simcars"]           # no staging folder left
    assert sorted(p.name for p in (tmp_path / "simcars").iterdir()) == ["highd-test-v0", "namespace_metadata.json"]


def test_a_failed_write_leaves_the_old_dataset_and_nothing_else(tmp_path, monkeypatch):
    envs.write_minari_dataset(DATASET_ID, window=(1, 51), root=tmp_path)
    before = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(minari, "create_dataset_from_buffers", broken)
    with pytest.raises(OutputError, match="highd-test-v0: cannot write the dataset: disk full; nothing was replaced"):
        envs.write_minari_dataset(DATASET_ID, window=(1, 101), root=tmp_path, force=True)
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == before
    assert minari.MinariDataset(tmp_path / DATASET_ID / "data").storage.metadata["simcars"]["frames"]["last"] == 51


def test_the_default_root_is_minaris_and_the_variable_is_left_as_it_was(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = envs.write_minari_dataset("plain-v0", window=(1, 51))
    assert os.environ["MINARI_DATASETS_PATH"] == str(tmp_path)
    assert minari.load_dataset("plain-v0").total_episodes == dataset.total_episodes > 0
    assert envs.minari_dataset_path("plain-v0") == tmp_path / "plain-v0"


@pytest.mark.parametrize("dataset_id, options, message", [
    ("highd", {}, "dataset id 'highd' is malformed"),
    ("simcars/high d-v0", {}, "is malformed"),
    (DATASET_ID, {"agent_mode": "controlled"}, "option 'agent_mode' must be 'replay'"),
    (DATASET_ID, {"action_type": "continuous"}, "option 'action_type' must be 'goal'"),
    (DATASET_ID, {"window": (1, 99999)}, "outside the recording's frames"),
    (DATASET_ID, {"neighbours": -1}, "option 'neighbours' must be >= 0"),
])
def test_bad_input_is_refused_before_anything_is_written(tmp_path, dataset_id, options, message):
    with pytest.raises(ConfigError, match=message):
        envs.write_minari_dataset(dataset_id, root=tmp_path, **options)
    assert list(tmp_path.iterdir()) == []


def test_without_minari_the_error_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "minari", None)          # import minari now raises ImportError
    with pytest.raises(ConfigError, match=r"pip install 'simcars\[offline\]'"):
        envs.write_minari_dataset(DATASET_ID, window=(1, 51), root=tmp_path)
