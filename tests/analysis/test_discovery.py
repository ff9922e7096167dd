"""Causal discovery (``simcars.analysis.discovery``) on the reference scene against the reference's outputs, the JSON,
windows of a recording, and bad inputs.

The reference (λ_a = 0) tests 24 action pairs and links {2→3, 2→1, 1→2}; at λ_a = 0.5 only {2→1}. We run the same
loop and test the same 24 pairs. With ``AnalysisConfig.reference()`` (the reference's pairs, metric and World
defects where reproducible):

- agreeing exactly (both best actions, impact 0): 4.2→2.2, 3.2→2.2, 4.1→1.2, 3.2→1.2, 2.1→4.2, 1.2→4.2, 3.2→4.2
  (7 pairs), and the factual best of 4 of the 10 affected actions: (1,1), (1,2), (2,2), (4,2) — the affected
  actions whose fit is well conditioned and whose learnt profile lands on the same near-tie;
- linked in both, with the same factual best but another counterfactual one: 1.2→2.2 (reference 0.405, ours 0.251)
  and 2.1→1.2 (0.520 vs 0.450): the counterfactuals are crashes (the causing car keeps its old speed into the car
  ahead / behind), and crash outcomes depend on the reference's contact-geometry defects (docs/deviations.md,
  "Contacts": an
  out-of-bounds corner read, mixed corner indices), which cannot be reproduced;
- differing because the learnt profile differs: the colliding candidates (216 of 513 rows for car 1 action 2) enter
  every least-squares fit with outcomes we cannot reproduce, which moves the weights by ~1e-2 and so the argmax
  among near-tied candidates for (1,3), (2,1), (3,2) and their pairs; and the degenerate fits (4,1), (3,1), (2,3)
  where the reference's weights of ±1e11..1e12 are rounding noise (docs/deviations.md, "Deterministic least squares")
  and our deterministic solve picks
  another lane (car 4: lane 2 like min-norm lstsq; the reference lane 1).
- the reference's NaN impacts (3.2 with both best speeds 0) become finite here, because our profile for (3,2) picks
  7.5 m/s.

Agent level: at λ_a = 0 our links are the reference's {1: [2], 2: [1, 3]} (2→3 via 2.1→3.2 here, via 2.1→3.1 in the
reference); at λ_a = 0.5 we find none (the reference's 2→1 at 0.520 is 0.450 here, see above).
With the World's defects fixed (−3260 N·m braking for the causing car, least-penetration contacts, exact
trigonometry) but the reference's pairs and metric, the links are {2: [1]}; the pairs 2.1→4.2, 1.2→4.2, 3.2→4.2
and the profile of (1,1), (4,2) still agree with the reference. The default config (also action-0 causes, no link
from a crashed counterfactual, the lane-keeping metric, asymmetric twins) links {1: [2], 2: [1], 3: [1]}.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace

import pytest
from reference_data import REFERENCE
from stop_and_go import stop_and_go

from simcars.analysis import discovery
from simcars.analysis.discovery import AnalysisConfig, analyse_scene, analyse_window
from simcars.envs import WorldConfig
from simcars.envs.world.extraction import extract_actions
from simcars.replay import ConfigError, Recording, SceneError, read_highd

STEM = "scene-1-2_follows_1-2_independent"
META = json.loads((REFERENCE / "synthetic_scene" / "meta.json").read_text())
AGENTS = [2, 1, 4, 3]            # the reference's processing order (its output lists agent 2 first)
_ACTION = r"Speed = ([\d.]+) m/s @ ([\d.]+) s, Lane = (\d+) @ [\d.]+ s"
AGREEING_PAIRS = [(4, 2, 2, 2), (3, 2, 2, 2), (4, 1, 1, 2), (3, 2, 1, 2), (2, 1, 4, 2), (1, 2, 4, 2), (3, 2, 4, 2)]


@pytest.fixture(scope="module")
def recording():
    return read_highd(REFERENCE / "synthetic_scene", STEM)


@pytest.fixture(scope="module")
def reference_log():
    text = (REFERENCE / "cpp_outputs" / "explanation_lambda0.log").read_text()
    pairs = {}
    for m in re.finditer(r"PAIR causing (\d+) action (\d+) .*?affected (\d+) action (\d+) .*?best_sim: " + _ACTION
                         + r" \| best_alt: " + _ACTION + r".*?impact (\S+)", text):
        g = m.groups()
        pairs[tuple(int(v) for v in g[:4])] = ((float(g[4]), float(g[5]), int(g[6])),
                                               (float(g[7]), float(g[8]), int(g[9])), float(g[10]))
    best = {(int(m[0]), int(m[1])): (float(m[2]), float(m[3]), int(m[4]))
            for m in re.findall(r"OBS affected (\d+) action (\d+) .*?best_sim: " + _ACTION, text)}
    return pairs, best


def reference_units(action) -> tuple[float, float, int]:
    """(speed m/s, speed-goal time s in the reference's clock, reference lane id)."""
    return float(action.speed), round((float(action.speed_frame) - 1) / 25.0, 6), int(action.lane) - 1


@pytest.fixture(scope="module")
def faithful(recording):
    return analyse_scene(recording, AGENTS, AnalysisConfig.reference(), meta=META)


def test_the_same_pairs_are_tested(faithful, reference_log):
    pairs, best = reference_log
    assert len(pairs) == 24 and len(faithful.pairs) == 24
    assert {(p.cause_id, p.cause_index, p.effect_id, p.effect_index) for p in faithful.pairs} == set(pairs)
    assert set(faithful.profiles) == set(best)


def test_well_conditioned_pairs_and_profiles_agree(faithful, reference_log):
    pairs, best = reference_log
    ours = {(p.cause_id, p.cause_index, p.effect_id, p.effect_index): p for p in faithful.pairs}
    for key in AGREEING_PAIRS:
        factual, counter, impact = pairs[key]
        assert reference_units(ours[key].factual_best) == factual, key
        assert reference_units(ours[key].counterfactual_best) == counter, key
        assert ours[key].impact == impact == 0.0
    for key in [(1, 1), (1, 2), (2, 2), (4, 2)]:
        assert reference_units(faithful.profiles[key].best_action) == best[key], key
    for key in [(1, 2, 2, 2), (2, 1, 1, 2)]:            # linked in both, same factual best
        assert ours[key].linked and reference_units(ours[key].factual_best) == pairs[key][0]
    # the degenerate car 4 action 1: min-norm picks lane 2 where Eigen's noise picks lane 1 (docs/deviations.md,
    # "Deterministic least squares")
    assert reference_units(faithful.profiles[(4, 1)].best_action) == (15.0, 15.0, 2)
    assert sorted(faithful.profiles[(4, 1)].dropped) == ["collision", "headway"]


def test_links_against_the_published_outputs(recording, faithful):
    reference_0 = json.loads((REFERENCE / "cpp_outputs" / "output_lambda0.json").read_text())["causal_links"]
    assert faithful.links == {int(k): sorted(v) for k, v in reference_0.items()}
    config = AnalysisConfig.reference(threshold=0.5)
    half = analyse_scene(recording, AGENTS, config, meta=META)
    assert half.links == {}                                 # reference {2: [1]}: impact 0.520 there, 0.450 here
    assert [p.impact for p in half.pairs] == [p.impact for p in faithful.pairs]
    assert len(faithful.explanations) == len(faithful.graph) == 5


def test_the_world_fixes_alone_keep_the_reference_agreement(recording, reference_log):
    """The World's fixes (−3260 N·m braking for the causing car, least-penetration contacts, exact trigonometry) with
    the reference's method otherwise: the well-conditioned pairs and profiles still agree with the reference."""
    pairs, best = reference_log
    config = AnalysisConfig.reference(world=WorldConfig(causing_keeps_gap=False))
    analysis = analyse_scene(recording, AGENTS, config, meta=META)
    assert analysis.links == {2: [1]}
    ours = {(p.cause_id, p.cause_index, p.effect_id, p.effect_index): p for p in analysis.pairs}
    for key in [(2, 1, 4, 2), (1, 2, 4, 2), (3, 2, 4, 2)]:
        assert reference_units(ours[key].factual_best) == pairs[key][0]
        assert ours[key].impact == 0.0
    for key in [(1, 1), (4, 2)]:
        assert reference_units(analysis.profiles[key].best_action) == best[key]
    assert analysis.explanations[0] == ("vehicle 2 braking at 5.2 s caused vehicle 1 to speed up to 26 m/s, as "
                                        "vehicle 1 prioritises safety; had vehicle 2 not braked, vehicle 1 would "
                                        "have aimed for 5 m/s instead of 22.5 m/s")


def test_default_config(recording):
    """The default method finds the convoy's one link, leader 1 → follower 2, and no other (the reference also
    links 2 → 1 and 2 → 3); an agent's action 0 is tested as a cause and profiled too."""
    analysis = analyse_scene(recording, AGENTS, meta=META)
    assert analysis.links == {1: [2]}
    assert any(p.cause_index == 0 for p in analysis.pairs)
    assert all(p.linked == (p.impact > 0 and not p.cause_crashed) for p in analysis.pairs)
    timing = analysis.timing
    assert set(timing) == {"extraction", "learning", "twin_worlds", "total"}
    assert timing["total"] >= timing["extraction"] + timing["learning"] + timing["twin_worlds"] - 1e-6
    data = json.loads(analysis.to_json())
    assert list(data)[:6] == ["scene_id", "convoy_head_id", "convoy_tail_id", "independent_ids", "causal_links",
                              "time_elapsed_in_microseconds"]
    assert data["causal_links"] == {"1": [2]} and data["time_elapsed_in_microseconds"] > 0
    assert data["twin"] == "asymmetric" and data["threshold"] == 0.0
    assert len(data["profiles"]) == 14  # 10 later actions and the 4 agents' action 0
    assert {"first_action_causes", "first_action_effects", "discard_crashed",
            "signed_lane_change"} <= set(data["config"])


def test_split_window_parts_test_exactly_the_window_pairs(recording):
    """The parts of a split window (affected actions by start frame, every agent a cause) together run exactly the
    whole window's twin tests, with the same results."""
    def tested(analysis):
        return {(p.cause_id, p.cause_index, p.effect_id, p.effect_index): (p.impact, p.factual_index,
                                                                            p.counterfactual_index)
                for p in analysis.pairs}

    whole = analyse_window(recording, 1, 600)
    parts = [analyse_window(recording, 1, 600, affected_frames=frames) for frames in ((1, 250), (251, 600))]
    assert all(part.pairs for part in parts)
    assert tested(parts[0]) | tested(parts[1]) == tested(whole) and not tested(parts[0]).keys() & tested(parts[1])
    with pytest.raises(SceneError, match="affected frames 9..3 are empty"):
        analyse_window(recording, 1, 600, affected_frames=(9, 3))


def test_windows_are_deterministic(recording):
    config = AnalysisConfig(twin="symmetric")
    first = analyse_window(recording, 200, 420, config=config)
    second = analyse_window(recording, 200, 420, config=config)
    assert first.agent_ids == (1, 2, 3, 4)
    assert first.to_json(include_time=False) == second.to_json(include_time=False)
    data = json.loads(first.to_json(include_time=False))
    assert "scene_id" not in data and data["time_elapsed_in_microseconds"] == 0
    only = analyse_window(recording, 200, 420, agent_ids=[1, 2], config=config)
    assert only.agent_ids == (1, 2)


def test_bad_inputs(recording):
    with pytest.raises(SceneError, match=r"no track\(s\) \[7\]"):
        analyse_scene(recording, [1, 2, 7])
    with pytest.raises(SceneError, match="distinct"):
        analyse_scene(recording, [1, 1])
    with pytest.raises(ConfigError, match="threshold"):
        AnalysisConfig(threshold=-0.1)
    with pytest.raises(ConfigError, match="twin"):
        AnalysisConfig(twin="both")
    with pytest.raises(ConfigError, match="unknown"):
        AnalysisConfig().replace(lambda_a=0.2)
    with pytest.raises(SceneError, match="empty window"):
        analyse_window(recording, 300, 200)
    with pytest.raises(SceneError, match="empty window"):
        analyse_window(recording, 600, 700)
    late = Recording(recording.meta, [recording.track(1), recording.track(3).between(400, 500)], recording.road_map)
    with pytest.raises(SceneError, match=r"agents \[3\] are not recorded in frames 1..300"):
        analyse_window(late, 1, 300, agent_ids=[1, 3])


# ----------------------------------------------------------------------------------------- one vehicle never sinks


@pytest.fixture
def swept(monkeypatch):
    """The affected actions handed to the twin-world sweep (``run_twin_tests``), recorded."""
    seen = []
    real = discovery.run_twin_tests

    def spy(recording, group, config):
        seen.extend(group)
        return real(recording, group, config)

    monkeypatch.setattr(discovery, "run_twin_tests", spy)
    return seen


def test_a_car_on_the_shoulder_never_sinks_a_stop_and_go_analysis(swept):
    """Car 6 passes a stop-and-go queue and drives on the shoulder for a while: its action that starts there cannot
    be planned (no lane to offer), so it is left out — before the twin worlds run — with the reason in
    ``skipped_agents``, while the queue's actions and car 6's other actions (as effects and as causes) are tested."""
    recording = stop_and_go(cars=5, seed=0, shoulder=True)
    actions = extract_actions(recording, 6)
    off = [k for k, a in enumerate(actions) if k and not recording.road_map.lanes_at(
        recording.track(6).position[a.start_frame - 1])]
    assert off and len(off) < len(actions) - 1
    analysis = analyse_window(recording, 1, 750)
    note = json.loads(analysis.to_json(include_time=False))["skipped_agents"]["6"]
    assert all(f"action {k} (frame {actions[k].start_frame}) cannot be planned: no lane options" in note for k in off)
    assert analysis.agent_ids == (1, 2, 3, 4, 5, 6)
    assert not {(6, k) for k in off} & {a.key for a in swept}
    effects = {(p.effect_id, p.effect_index) for p in analysis.pairs}
    assert {(6, k) for k in range(1, len(actions)) if k not in off} <= effects
    assert {1, 2, 3, 4, 5} <= {e for e, _ in effects} and 6 in {p.cause_id for p in analysis.pairs}


@pytest.mark.parametrize("twin", ["asymmetric", "symmetric"])
def test_a_cause_with_an_invalid_goal_is_left_out_of_the_tests_it_would_drive(monkeypatch, swept, twin):
    """A causing action whose goal the World rejects (here a negative speed goal, as extraction once made near a
    standstill) is left out of the twin-world tests that would simulate it, before they run; the rest goes on."""
    real = discovery.extract_actions

    def with_a_bad_goal(recording, agent, *args, **kwargs):
        actions = real(recording, agent, *args, **kwargs)
        return actions[:1] + (replace(actions[1], speed=-0.5),) + actions[2:] if agent == 3 else actions

    monkeypatch.setattr(discovery, "extract_actions", with_a_bad_goal)
    recording = stop_and_go(cars=5, seed=1)
    analysis = analyse_window(recording, 1, 750, config=AnalysisConfig(twin=twin))
    needs_it = {2} if twin == "asymmetric" else {0, 1, 2}          # counterfactual keeps action 1 / factual runs it
    used = {(c.agent_id, c.index) for a in swept for c in a.causes}
    assert not {(3, k) for k in needs_it} & used
    assert not {(3, k) for k in needs_it} & {(p.cause_id, p.cause_index) for p in analysis.pairs}
    assert "speed goal -0.5 m/s is not a finite speed >= 0" in analysis.skipped[3]
    assert (3, 1) in analysis.profiles and len({p.effect_id for p in analysis.pairs}) == 5
