"""Explanations (``simcars.analysis.explain``): verbs from action changes, the profile's dominant metric, times."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from simcars.analysis.explain import METRIC_PHRASES, describe_change, explain_graph, explain_link
from simcars.analysis.graph import CausalGraph, Link
from simcars.envs import Action
from simcars.envs.world.extraction import TimedAction
from simcars.replay.highd_map import highd_road_map

ROAD = highd_road_map([7.5, 11.25, 15.0, 18.75], [20.25, 24.75, 28.5, 32.25])   # lanes 2-4 (towards −x), 6-8


def acts(*rows) -> list[TimedAction]:
    return [TimedAction(start, speed, start + 60, lane, start) for start, speed, lane in rows]


def profile(**contributions):
    metrics = {"lane_change": 0.0, "headway": 0.0, "fast": 0.0, "slow": 0.0, "collision": 0.0, "bias": 0.7}
    metrics.update(contributions)
    positive = {k: v for k, v in metrics.items() if k != "bias" and v > 0}
    return SimpleNamespace(contributions=metrics, dominant_metric=max(positive, key=positive.get) if positive
                           else None)


def test_the_issue_example():
    cause = acts((3, 30.0, 7), (781, 22.0, 7))
    effect = acts((3, 30.0, 7), (800, 20.0, 7))
    sentence = explain_link(12, cause, 1, 15, effect, 1, profile(headway=0.4, collision=0.1), road_map=ROAD,
                            first_frame=1)
    assert sentence == ("vehicle 12 braking at 31.2 s caused vehicle 15 to slow to 20 m/s, as vehicle 15 "
                        "prioritises keeping its headway")


def test_the_counterfactual_is_said_with_both_best_actions():
    cause = acts((3, 30.0, 7), (781, 22.0, 7))
    effect = acts((3, 30.0, 7), (800, 20.0, 7))
    kept, slowed = Action(25.0, 862.5, 7, 800), Action(20.0, 862.5, 7, 800)
    sentence = explain_link(12, cause, 1, 15, effect, 1, profile(collision=0.3), road_map=ROAD, first_frame=1,
                            factual_best=slowed, counterfactual_best=kept)
    assert sentence.endswith("as vehicle 15 prioritises safety; had vehicle 12 not braked, vehicle 15 would have "
                             "aimed for 25 m/s instead of 20 m/s")
    later, other_lane = Action(20.0, 925.0, 7, 800), Action(20.0, 862.5, 6, 800)
    timed = explain_link(12, cause, 1, 15, effect, 1, None, first_frame=1, factual_best=slowed,
                         counterfactual_best=later)
    assert timed.endswith("would have aimed for 20 m/s by 37.0 s instead of 20 m/s by 34.5 s")
    lane = explain_link(12, cause, 0, 15, effect, 1, None, first_frame=1, factual_best=slowed,
                        counterfactual_best=other_lane)
    assert lane.endswith("had vehicle 12 not headed for 30 m/s, vehicle 15 would have aimed for 20 m/s in lane 6 "
                         "instead of 20 m/s in lane 7")


@pytest.mark.parametrize("metric", sorted(METRIC_PHRASES))
def test_every_metric_has_a_phrase(metric):
    sentence = explain_link(1, acts((3, 20.0, 7), (100, 25.5, 7)), 1, 2, acts((3, 20.0, 7), (120, 27.5, 7)), 1,
                            profile(**{metric: 0.2}), road_map=ROAD)
    assert sentence.startswith("vehicle 1 accelerating at 4.0 s caused vehicle 2 to speed up to 27.5 m/s")
    assert sentence.endswith(f"as vehicle 2 prioritises {METRIC_PHRASES[metric]}")


def test_lane_changes_and_kept_speed():
    # lower carriageway: the driver's left of lane 7 is lane 6
    assert describe_change(acts((3, 25.0, 7))[0], acts((50, 25.0, 6))[0], ROAD)["lane"] == "left"
    assert describe_change(acts((3, 25.0, 7))[0], acts((50, 25.0, 8))[0], ROAD)["lane"] == "right"
    # upper carriageway (towards −x): the driver's left of lane 3 is lane 4
    assert describe_change(acts((3, 25.0, 3))[0], acts((50, 25.0, 4))[0], ROAD)["lane"] == "left"
    sentence = explain_link(4, acts((3, 25.0, 7), (200, 25.2, 6)), 1, 5, acts((3, 24.0, 6), (210, 24.1, 6)), 1,
                            profile(), road_map=ROAD)
    assert sentence == ("vehicle 4 changing lane left at 8.0 s caused vehicle 5 to keep 24.1 m/s, although no "
                        "metric of vehicle 5's learnt profile rewards its choice")
    combined = explain_link(4, acts((3, 25.0, 7), (200, 20.0, 8)), 1, 5, acts((3, 24.0, 6), (210, 24.0, 7)), 1,
                            None, road_map=ROAD)
    assert combined == "vehicle 4 braking and changing lane right at 8.0 s caused vehicle 5 to change lane right"


def test_a_first_action_is_named_by_its_goal():
    """Action 0 has no previous action in the record to compare with (its counterfactual holds the recorded speed)."""
    sentence = explain_link(4, acts((3, 25.0, 7), (200, 25.2, 6)), 0, 5, acts((3, 24.0, 6), (210, 20.1, 6)), 1,
                            None, road_map=ROAD)
    assert sentence == "vehicle 4 heading for 25 m/s at 0.1 s caused vehicle 5 to slow to 20.1 m/s"


def test_explain_graph():
    actions = {1: acts((3, 30.0, 7), (95, 20.0, 7)), 2: acts((3, 30.0, 7), (131, 20.0, 7))}
    graph = CausalGraph(actions, [Link(1, 1, 2, 1), Link(2, None, 1, None)], first_frame=1)
    sentences = explain_graph(graph, {(2, 1): profile(collision=0.3)}, road_map=ROAD)
    assert sentences == ["vehicle 1 braking at 3.8 s caused vehicle 2 to slow to 20 m/s, as vehicle 2 prioritises "
                         "safety", "vehicle 2 caused an action of vehicle 1"]
