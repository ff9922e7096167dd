"""The twin-world test (docs/method.md, "Twin worlds", ``simcars.analysis.twins``): actions in force, the batched
rollout, both twin
forms, and the replayed bodies."""

from __future__ import annotations

import numpy as np
import pytest
from reference_data import REFERENCE

from simcars.analysis.config import AnalysisConfig
from simcars.analysis.observed import RecordedTimeline
from simcars.analysis.profiles import action_horizon, fit_profile, learn_profile, outcome_row
from simcars.analysis.twin_pairs import (
    CausingAction,
    action_in_force,
    affected_action,
    causing_action,
    recorded_followers,
)
from simcars.analysis.twins import run_twin_tests, twin_tests
from simcars.envs import World, WorldConfig
from simcars.envs.world.contacts import boxes_overlap
from simcars.envs.world.extraction import ExtractionParams, TimedAction, extract_all
from simcars.envs.world.planner import first_best, rewards, simulate_candidates
from simcars.replay import ConfigError, SceneError, read_highd
from simcars.replay.builtin import builtin_scenes_dir
from simcars.replay.scenes import load_scene

STEM = "scene-1-2_follows_1-2_independent"


@pytest.fixture(scope="module")
def recording():
    return read_highd(REFERENCE / "synthetic_scene", STEM)


@pytest.fixture(scope="module")
def actions(recording):
    """The reference's actions (sample-grid starts), so that the pairs are the reference's."""
    return extract_all(recording, params=ExtractionParams(refine_starts=False))


def test_action_in_force():
    acts = [TimedAction(3, 30.0, 95, 7, 3), TimedAction(95, 20.0, 203, 7, 3), TimedAction(323, 26.0, 407, 7, 3)]
    assert action_in_force(acts, 3) is None and action_in_force(acts, 4) == 0          # start_k < t_a
    assert action_in_force(acts, 95) == 0 and action_in_force(acts, 95, first_action=False) is None
    assert action_in_force(acts, 96) == 1 and action_in_force(acts, 323) == 1          # start_{k+1} ≥ t_a
    assert action_in_force(acts, 324) == 2 and action_in_force(acts, 10_000) == 2      # the last one stays
    assert action_in_force(acts[:1], 500) == 0 and action_in_force(acts[:1], 500, first_action=False) is None


def test_causing_action_needs_the_cause_to_exist(recording, actions):
    cause = causing_action(recording, 2, actions[2], 323)
    assert (cause.agent_id, cause.index, cause.start_frame) == (2, 1, 131)
    assert cause.previous == actions[2][0]
    assert causing_action(recording, 2, actions[2], 600) is None                        # its record has ended
    assert causing_action(recording, 2, actions[2], 600, after_log=True).index == len(actions[2]) - 1   # it drives on
    assert causing_action(recording, 2, actions[2], 100, first_action=False) is None


def test_a_first_action_causes_by_holding_what_the_record_starts_with(recording, actions):
    """Action 0 has no previous action: its counterfactual keeps the recorded speed and lane of its start."""
    first = actions[2][0]
    cause = causing_action(recording, 2, actions[2], 100)
    assert (cause.index, cause.action, cause.start_frame) == (0, first, first.start_frame)
    held = cause.previous
    track = recording.track(2)
    row = first.start_frame - track.first_frame
    step = track.position[row] - track.position[row - 1]
    heading = track.heading[row]
    speed = step @ [np.cos(heading), np.sin(heading)] * recording.meta.frame_rate
    assert held.speed == pytest.approx(speed, abs=1e-9) and held.speed != first.speed
    assert (held.start_frame, held.speed_frame, held.lane, held.lane_frame) == (
        first.start_frame, first.start_frame, first.lane, first.start_frame)


def test_reference_pairs_of_car_1_action_2(recording, actions):
    """Affected: car 1 action 2 (12880 ms); causes: car 2 action 1, car 4 action 1, car 3 action 2 — the reference's
    three PAIR lines. With the reference config the factual best is the reference's (15 m/s @ 17880 ms, reference
    lane 5), cars 4 and 3 change nothing (impact 0, as the reference), and car 2's braking links (the reference:
    impact 0.520 with a counterfactual best 2.5 m/s @ 12880 ms; ours 0.45 with 0 m/s @ 15380 ms: that
    counterfactual is a crash of car 2 into car 1, whose outcome depends on the contact defects of docs/deviations.md,
    "Contacts")."""
    causes = [causing_action(recording, c, actions[c], 323) for c in (2, 4, 3)]
    result = twin_tests(recording, 1, actions[1], 2, causes, AnalysisConfig.reference())
    assert result.worlds == 4 and result.candidates == 171
    factual = result.profile.best_action
    assert (factual.speed, factual.speed_frame, factual.lane) == (15.0, 448.0, 6)
    by_cause = {p.cause_id: p for p in result.pairs}
    for quiet in (4, 3):
        assert by_cause[quiet].impact == 0.0 and not by_cause[quiet].linked
        assert by_cause[quiet].counterfactual_index == result.profile.best_index
    braking = by_cause[2]
    assert braking.linked and braking.impact == pytest.approx(0.45)
    assert braking.factual_index == result.profile.best_index
    assert braking.counterfactual_best.speed == 0.0


def test_the_batched_world_0_is_the_recorded_world(recording, actions):
    """Learning in world 0 of the batch (built at the causes' earliest action start, rolled to t_a) gives exactly the
    profile of a World built at t_a without the causes that follow car 1 (car 2, its convoy follower)."""
    causes = [causing_action(recording, c, actions[c], 323) for c in (2, 4, 3)]
    config = AnalysisConfig()
    batched = twin_tests(recording, 1, actions[1], 2, causes, config).profile
    horizon = config.horizon_frames(recording.meta.frame_rate)
    timeline = RecordedTimeline(recording, 323, 323 + horizon, config=config.world, observed_ids=[1])
    alone = learn_profile(recording, 1, actions[1], 2, config=config.world, timeline=timeline,
                          body_ids=[1, 3, 4], max_horizon=horizon, right_of_way=True, metrics=config.metrics)
    assert batched.profile.weights.tolist() == alone.profile.weights.tolist()
    assert batched.profile.bias == alone.profile.bias and batched.best_index == alone.best_index


def test_a_cause_that_crashes_into_someone_else_in_its_counterfactual_never_links():
    """Built-in scene 244, the causing car blind (no gap keeping, the reference's causing car) and the reference's
    headway metric: car 242 keeping its action 0 instead of action 1 crashes into a third car before car 244's
    action 2 ends; the pair is tested (impact > 0) but does not link unless crashed counterfactuals are kept. The
    crash is checked on a plain World holding every body: C's first collision (|F_env| > 1000 N) is not with A."""
    meta, rec = load_scene(sorted(builtin_scenes_dir().glob("scene-1-244_*.json"))[0])
    params = ExtractionParams(refine_starts=False)
    acts = {i: extract_all(rec, [i], params)[i] for i in meta.agent_ids}
    t_a = acts[244][2].start_frame
    cause = causing_action(rec, 242, acts[242], t_a)
    blind = WorldConfig(causing_keeps_gap=False)
    config = AnalysisConfig(world=blind, extraction=params, outcome_horizon_s=None, raw_time_headway=True)
    discarded, kept = (twin_tests(rec, 244, acts[244], 2, [cause], config.replace(discard_crashed=discard)).pairs[0]
                       for discard in (True, False))
    assert discarded.cause_crashed and discarded.impact > 0 and not discarded.linked
    assert kept.cause_crashed and kept.linked and kept.impact == discarded.impact
    end = t_a + action_horizon(rec, 244, acts[244], 2)
    world = World.from_recording(rec, cause.start_frame, last_frame=end, config=blind)
    world.do(242, cause.previous.action, cause.start_frame, causing=True)
    c = world.column(242)
    while world.frame < end and np.hypot(world.state.env_fx[0, c], world.state.env_fy[0, c]) <= 1000.0:
        world.step()
    assert world.frame < end
    s, g = world.state, world.geometry
    others = np.flatnonzero((s.present[0] == 1) & (np.arange(world.num_bodies) != c))
    touching = boxes_overlap(*(np.full(len(others), v[c]) for v in (s.px[0], s.py[0], s.cos_h[0], s.sin_h[0],
                                                                      g.half_length, g.half_width)),
                             s.px[0, others], s.py[0, others], s.cos_h[0, others], s.sin_h[0, others],
                             g.half_length[others], g.half_width[others])
    partners = set(world.body_ids[others[touching]].tolist())
    assert partners and 244 not in partners


def test_symmetric_twins_differ_only_by_the_intervention(recording, actions):
    """A 'cause' whose previous action is its action: in the symmetric form both worlds are the same simulation, so
    the impact is exactly 0; the asymmetric form compares C's record with C's simulation instead."""
    real = causing_action(recording, 2, actions[2], 323)
    fake = CausingAction(2, real.index, real.action, real.action)
    symmetric = twin_tests(recording, 1, actions[1], 2, [fake], AnalysisConfig(twin="symmetric")).pairs[0]
    assert symmetric.impact == 0.0 and symmetric.factual_index == symmetric.counterfactual_index
    assert symmetric.factual_outcome == symmetric.counterfactual_outcome
    asymmetric = twin_tests(recording, 1, actions[1], 2, [fake], AnalysisConfig(twin="asymmetric")).pairs[0]
    assert asymmetric.twin == "asymmetric" and symmetric.twin == "symmetric"


@pytest.fixture(scope="module")
def builtin_case():
    """A built-in scene's short affected action with causes."""
    meta, rec = load_scene(sorted(builtin_scenes_dir().glob("scene-*.json"))[0])
    acts = extract_all(rec, meta.agent_ids)
    effect, index = 183, 2
    t_a = acts[effect][index].start_frame
    causes = [c for c in (causing_action(rec, o, acts[o], t_a) for o in meta.agent_ids if o != effect) if c]
    return rec, acts, effect, index, causes


@pytest.mark.parametrize("twin", ["asymmetric", "symmetric"])
def test_replayed_bodies_give_the_results_of_a_world_holding_every_body(builtin_case, twin):
    """twin_tests keeps only A and the causes in the World's state (the rest replayed) and forks a candidate's twin
    worlds only when A comes within reach of the cause's contact or gap keeping: the same candidates' outcomes,
    profile and best actions as a World with every body in its state, built here by hand with the method's rules —
    the causing car keeps a gap (``causing=True``), its factual self (symmetric) takes its later actions too, A has
    the right of way, and the causes following A are left out of A's candidate worlds except, in its own twin
    worlds, the cause under test."""
    rec, acts, effect, index, causes = builtin_case
    assert causes
    config = AnalysisConfig(twin=twin)
    timeline = RecordedTimeline(rec, *rec.frame_range, observed_ids=[effect], config=config.world)
    result = twin_tests(rec, effect, acts[effect], index, causes, config, timeline=timeline)
    t_a = acts[effect][index].start_frame
    horizon = action_horizon(rec, effect, acts[effect], index, config.horizon_frames(rec.meta.frame_rate))
    first = min(c.start_frame for c in causes)
    world = World.from_recording(rec, first, result.bodies, last_frame=t_a + horizon, config=config.world)
    assert world.num_bodies > 1 + len(causes)
    count = len(causes)
    world = world.clone(1 + (2 if twin == "symmetric" else 1) * count)
    for n, cause in enumerate(causes):
        world.do(cause.agent_id, cause.previous.action, cause.start_frame, worlds=[1 + n], causing=True)
        if twin == "symmetric":
            world.do(cause.agent_id, cause.action.action, cause.start_frame, worlds=[1 + count + n], causing=True,
                     then=[(a.start_frame, a.action) for a in cause.later])
    world.rollout(t_a - first)
    followers = recorded_followers(world, effect, {c.agent_id for c in causes})
    for follower in followers:
        carrying = [1 + n for n, c in enumerate(causes) if c.agent_id == follower]
        if twin == "symmetric":
            carrying += [1 + count + n for n, c in enumerate(causes) if c.agent_id == follower]
        world.remove(follower, worlds=[w for w in range(world.batch_size) if w not in carrying])
    plan = simulate_candidates(world, effect, t_a, horizon, profile=config.metrics, right_of_way=True)
    learnt = fit_profile(plan, timeline.observed(effect, t_a, horizon), acts[effect][index], body_id=effect,
                         action_index=index, horizon=horizon, metrics=config.metrics)
    assert result.profile.profile.weights.tolist() == learnt.profile.weights.tolist()
    best = first_best(rewards(plan.features, learnt.profile))
    for n, pair in enumerate(result.pairs):
        factual = 0 if twin == "asymmetric" else 1 + count + n
        assert (pair.factual_index, pair.counterfactual_index) == (best[factual], best[1 + n])
        assert pair.factual_outcome == outcome_row(plan.outcome, factual, pair.factual_index)
        assert pair.counterfactual_outcome == outcome_row(plan.outcome, 1 + n, pair.counterfactual_index)
    # forking simulated more than world 0's candidates, and at most every twin world's candidates and its carrier
    every = result.worlds * result.candidates * horizon
    assert result.candidates * horizon < result.simulated_world_steps <= every + (result.worlds - 1) * horizon


def test_a_shared_sweep_gives_each_action_its_own_results(builtin_case):
    """Affected actions of several agents in one TwinSweep (shared intervention worlds, overlapping horizons)
    give exactly the results of each action alone."""
    rec, acts, _, _, _ = builtin_case
    agents = sorted(acts)
    chosen = []
    for effect in agents[:3]:
        for index in range(1, len(acts[effect])):
            t_a = acts[effect][index].start_frame
            causes = [c for c in (causing_action(rec, o, acts[o], t_a) for o in agents if o != effect) if c]
            if causes and action_horizon(rec, effect, acts[effect], index) > 0:
                chosen.append(affected_action(rec, effect, acts[effect], index, causes, 125))
    assert len({a.agent_id for a in chosen}) >= 2
    timeline = RecordedTimeline(rec, *rec.frame_range, observed_ids=agents)
    config = AnalysisConfig(twin="symmetric")
    together, _ = run_twin_tests(rec, chosen, config, timeline=timeline)
    for a in chosen:
        alone = twin_tests(rec, a.agent_id, acts[a.agent_id], a.index, a.causes, config, timeline=timeline)
        shared = together[a.key]
        assert shared.profile.profile.weights.tolist() == alone.profile.profile.weights.tolist()
        assert [(p.impact, p.factual_index, p.counterfactual_index) for p in shared.pairs] == \
            [(p.impact, p.factual_index, p.counterfactual_index) for p in alone.pairs]


def test_bad_twin_inputs(recording, actions):
    cause = causing_action(recording, 2, actions[2], 323)
    with pytest.raises(ConfigError, match="twin must be"):
        twin_tests(recording, 1, actions[1], 2, [cause], AnalysisConfig(twin="mirror"))
    with pytest.raises(ConfigError, match="λ_a"):
        twin_tests(recording, 1, actions[1], 2, [cause], AnalysisConfig(threshold=-0.1))
    with pytest.raises(ConfigError, match="AnalysisConfig"):
        twin_tests(recording, 1, actions[1], 2, [cause], AnalysisConfig().world)
    with pytest.raises(ConfigError, match="cannot cause"):
        twin_tests(recording, 1, actions[1], 1, [cause])                  # car 2 acts after car 1's action 1
    with pytest.raises(SceneError):
        twin_tests(recording, 9, actions[1], 2, [cause])
