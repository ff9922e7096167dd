"""Figures of a causal analysis (``simcars.analysis.figures``) and ``simcars analyse --figures``, on a built-in
scene whose link 195.1 → 198.1 has different best actions in the factual and the counterfactual world."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from simcars.analysis.cli import main
from simcars.analysis.discovery import AnalysisConfig, analyse_scene
from simcars.analysis.figures import (
    AFFECTED_COLOUR,
    BACKGROUND_COLOUR,
    CAUSE_COLOUR,
    LINE_STYLES,
    profile_figure,
    save_figures,
    twin_paths,
    twin_world_figure,
)
from simcars.analysis.graph import Link
from simcars.analysis.twin_pairs import held_action
from simcars.envs import World
from simcars.envs.world.planner import METRICS
from simcars.replay import SceneError, read_highd
from simcars.replay.builtin import builtin_scenes_dir
from simcars.replay.scenes import read_scene_meta

SCENE = builtin_scenes_dir() / "scene-1-198_follows_195-5_independent.json"
KEY = (195, 1, 198, 1)                      # cause id, cause action, effect id, effect action
RATE = 25.0


@pytest.fixture(scope="module")
def recording():
    return read_highd(SCENE.parent, read_scene_meta(SCENE).stem)


def _analysis(recording, twin: str):
    meta = read_scene_meta(SCENE)
    return analyse_scene(recording, meta.agent_ids, AnalysisConfig(twin=twin), meta=meta)


@pytest.fixture(scope="module")
def analysis(recording):
    return _analysis(recording, "symmetric")


def _key(item) -> tuple:
    return item.cause_id, item.cause_index, item.effect_id, item.effect_index


def _link(analysis) -> tuple[Link, str]:
    for link, sentence in zip(analysis.graph.links, analysis.explanations):
        if _key(link) == KEY:
            return link, sentence
    raise AssertionError(f"the built-in scene lost its link {KEY}: {analysis.graph.links}")


def _by_gid(artists, gid: str) -> list:
    return [a for a in artists if a.get_gid() == gid]


def test_twin_world_figure_shows_the_boxes_three_paths_of_a_and_the_explanation(recording, analysis):
    link, sentence = _link(analysis)
    figure = twin_world_figure(recording, analysis, link)
    ax = figure.axes[0]
    [affected], [cause] = _by_gid(ax.patches, "box-affected"), _by_gid(ax.patches, "box-cause")
    assert affected.get_facecolor() == to_rgba(AFFECTED_COLOUR) and cause.get_facecolor() == to_rgba(CAUSE_COLOUR)
    background = _by_gid(ax.patches, "box-background")
    assert background and all(p.get_facecolor() == to_rgba(BACKGROUND_COLOUR) for p in background)
    for world, style in LINE_STYLES.items():
        [line] = _by_gid(ax.lines, f"path-affected-{world}")
        assert line.get_linestyle() == style and line.get_color() == AFFECTED_COLOUR
        assert len(_by_gid(ax.lines, f"path-cause-{world}")) == 1
    [caption] = _by_gid(figure.texts, "caption")
    assert caption.get_text() == sentence
    labels = {t.get_text() for t in ax.texts}
    assert {"A 198", "C 195"} <= labels and len(labels) > 2               # background vehicles labelled too
    assert ax.get_aspect() == 1.0 and ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    xmin, _, xmax, _ = recording.road_map.bounds()
    left, right = ax.get_xlim()
    assert xmin < left < right < xmax                                     # cropped to the interaction
    legend = [t.get_text() for t in figure.legends[0].get_texts()]
    assert "A: vehicle 198 (affected) at t_a" in legend and "A planned, counterfactual world" in legend


def test_planned_paths_start_at_the_record_and_reproduce_the_twin_test(recording, analysis):
    link, _ = _link(analysis)
    pair = next(p for p in analysis.pairs if _key(p) == KEY)
    paths = twin_paths(recording, analysis, link)
    track = recording.track(198)
    t_a = analysis.profiles[(198, 1)].start_frame
    horizon = analysis.profiles[(198, 1)].horizon
    assert paths.start_frame == t_a == analysis.graph.actions[198][1].start_frame
    rows = np.arange(t_a, t_a + horizon + 1) - track.first_frame
    np.testing.assert_array_equal(paths.affected["observed"][:, :2], track.position[rows])
    for world, outcome in (("factual", pair.factual_outcome), ("counterfactual", pair.counterfactual_outcome)):
        line = paths.affected[world]
        assert line.shape == (horizon + 1, 3)
        np.testing.assert_array_equal(line[0, :2], track.position[t_a - track.first_frame])
        final_speed = np.hypot(*(line[-1, :2] - line[-2, :2])) * RATE     # m/s over the last 40 ms
        assert final_speed == pytest.approx(abs(outcome["final_speed"]), abs=0.05)
    end = paths.affected["factual"][-1, :2] - paths.affected["counterfactual"][-1, :2]
    assert np.hypot(*end) > 5.0                         # the best actions differ (17.5 vs 22.5 m/s goals)
    assert not np.allclose(paths.cause["factual"][1:, :2], paths.cause["observed"][1:, :2])  # symmetric: simulated


def test_a_first_action_cause_is_re_simulated_with_its_held_action(recording, analysis):
    """A link from a cause's action 0: its counterfactual holds the speed and lane the record starts with, as in the
    twin test (the re-simulated final speeds equal the test's outcomes)."""
    firsts = [p for p in analysis.pairs if p.cause_index == 0]
    assert firsts
    for pair in firsts:
        paths = twin_paths(recording, analysis, pair)
        for world, outcome in (("factual", pair.factual_outcome), ("counterfactual", pair.counterfactual_outcome)):
            line = paths.affected[world]
            assert np.hypot(*(line[-1, :2] - line[-2, :2])) * RATE == pytest.approx(abs(outcome["final_speed"]),
                                                                                    abs=0.05)
        held = held_action(recording, pair.cause_id, analysis.graph.actions[pair.cause_id][0])
        world = World.from_recording(recording, held.start_frame, last_frame=paths.start_frame)
        world.do(pair.cause_id, held.action, held.start_frame, causing=True)
        while world.frame < paths.start_frame:
            world.step()
        np.testing.assert_allclose(paths.cause["counterfactual"][0, :2],
                                   world.positions[0, world.column(pair.cause_id)], atol=1e-6)


def test_asymmetric_factual_world_replays_the_cause(recording):
    analysis = _analysis(recording, "asymmetric")
    link, _ = _link(analysis)
    paths = twin_paths(recording, analysis, link)
    np.testing.assert_array_equal(paths.cause["factual"], paths.cause["observed"])
    assert not np.allclose(paths.cause["counterfactual"][:, :2], paths.cause["observed"][:, :2])


def test_profile_figure_bars_are_the_contributions(analysis):
    profile = analysis.profiles[(198, 1)]
    figure = profile_figure(profile)
    ax = figure.axes[0]
    bars = ax.patches
    assert [b.get_height() for b in bars] == pytest.approx([profile.contributions[m] for m in METRICS])
    dominant = METRICS.index(profile.dominant_metric)
    assert bars[dominant].get_facecolor() == to_rgba(AFFECTED_COLOUR)
    assert all(b.get_facecolor() != to_rgba(AFFECTED_COLOUR) for n, b in enumerate(bars) if n != dominant)
    assert "vehicle 198, action 1" in ax.get_title()
    assert [t.get_text().split("\n")[0] for t in ax.get_xticklabels()] == [m.replace("_", " ") for m in METRICS]


def test_save_figures_writes_a_twin_world_and_a_profile_png_per_link(recording, analysis, tmp_path):
    paths = save_figures(recording, analysis, tmp_path / "figures")
    expected = set()
    for link in analysis.graph.links:
        expected |= {f"link-{link.cause_id}.{link.cause_index}-to-{link.effect_id}.{link.effect_index}.png",
                     f"profile-{link.effect_id}.{link.effect_index}.png"}
    assert {p.name for p in paths} == expected and len(paths) == len(expected)
    for path in paths:
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(expected)     # no temporaries


def test_an_unlinked_pair_says_so_and_an_untested_one_is_a_clear_error(recording, analysis):
    unlinked = next(p for p in analysis.pairs if not p.linked)
    [caption] = _by_gid(twin_world_figure(recording, analysis, unlinked).texts, "caption")
    assert caption.get_text().startswith(f"no link: vehicle {unlinked.cause_id}'s action {unlinked.cause_index}")
    with pytest.raises(SceneError, match="no twin-world test of vehicle 999 action 1 -> vehicle 198 action 1"):
        twin_world_figure(recording, analysis, Link(999, 1, 198, 1))


def test_analyse_figures_writes_the_pngs_of_every_link_beside_the_json(tmp_path, capsys):
    assert main(["analyse", "--scenes", str(SCENE), "--figures", "--no-time", "--quiet", "--out", str(tmp_path)]) == 0
    document = json.loads((tmp_path / SCENE.name).read_text())
    folder = tmp_path / f"{SCENE.stem}-figures"
    names = {p.name for p in folder.iterdir()}
    assert document["links"]
    for link in document["links"]:
        effect = f"{link['effect_id']}.{link['effect_action']}"
        assert {f"link-{link['cause_id']}.{link['cause_action']}-to-{effect}.png", f"profile-{effect}.png"} <= names
    assert all((folder / n).stat().st_size > 20_000 for n in names)
    assert main(["analyse", "--scenes", str(SCENE), "--method", "v1", "--figures", "--out", str(tmp_path / "v1")]) == 2
    assert "--figures only applies to --method v2" in capsys.readouterr().err
