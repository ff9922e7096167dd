"""The causal graph and its JSON (``simcars.analysis.graph``): published schema and key order, agent-level links,
round trip, byte-identical output, the published files, malformed input."""

from __future__ import annotations

import json
import math

import pytest
from reference_data import REFERENCE

from simcars.analysis.graph import PUBLISHED_KEYS, CausalGraph, Link, canonical
from simcars.envs import Action
from simcars.envs.world.extraction import TimedAction
from simcars.replay import SceneError

META = {"scene_id": 1, "convoy_head_id": 1, "convoy_tail_id": 2, "independent_ids": [3, 4]}


def graph() -> CausalGraph:
    actions = {
        2: [TimedAction(3, 30.0, 131, 7, 3), TimedAction(131, 20.0, 239, 7, 3)],
        1: [TimedAction(3, 30.0, 95, 7, 3), TimedAction(95, 20.0, 203, 7, 3), TimedAction(323, 26.0, 407, 7, 3)],
        3: [TimedAction(3, 28.0, 227, 8, 3), TimedAction(227, 24.0, 311, 8, 3)],
    }
    links = [
        Link(2, 1, 3, 1, 0.329, Action(15.0, 352.0, 7, 227.0), Action(40.0, 352.0, 8, 227.0), "asymmetric"),
        Link(2, 1, 1, 2, 0.52, Action(15.0, 448.0, 6, 323.0), Action(2.5, 323.0, 6, 323.0), "asymmetric"),
        Link(1, 1, 2, 1, 1 / 3, Action(20.0, 131.0, 8, 131.0), Action(22.5, 193.5, 7, 131.0), "asymmetric"),
        Link(2, 1, 1, 2, 9.9, None, None, "asymmetric"),                   # same action pair: first one kept
    ]
    return CausalGraph(actions, links, frame_rate=25.0, first_frame=1)


def test_agent_links_and_edges():
    g = graph()
    assert g.agent_links() == {1: [2], 2: [1, 3]}
    assert len(g) == 3 and [link.key for link in g.links] == [(1, 1, 2, 1), (2, 1, 1, 2), (2, 1, 3, 1)]
    assert next(link for link in g.links if link.key == (2, 1, 1, 2)).impact == 0.52
    assert len(g.vertices) == 7 and g.vertices[0].agent_id == 1


def test_published_schema_and_key_order():
    data = json.loads(graph().to_json(META, time_elapsed_us=123))
    keys = list(data)
    assert keys[:6] == list(PUBLISHED_KEYS)
    assert keys[6:] == sorted(keys[6:])
    assert data["causal_links"] == {"1": [2], "2": [1, 3]}
    assert data["time_elapsed_in_microseconds"] == 123
    link = data["links"][0]
    assert list(link) == sorted(link)
    assert link["impact"] == 1 / 3 and link["cause_start_s"] == pytest.approx(3.76)
    window = json.loads(graph().to_json())
    assert list(window)[:2] == ["causal_links", "time_elapsed_in_microseconds"]


def test_floats_are_repr_and_nan_is_null():
    text = graph().to_json(META, extra_value=0.1 + 0.2, nan_value=math.nan)
    assert '"extra_value":0.30000000000000004' in text and '"nan_value":null' in text
    assert canonical({"b": 1, "a": (2.0, float("inf"))}) == {"a": [2.0, None], "b": 1}


def test_round_trip_is_byte_identical():
    text = graph().to_json(META, time_elapsed_us=5, profiles=[{"z": 1.5, "a": None}], threshold=0.0)
    assert text == graph().to_json(META, time_elapsed_us=5, profiles=[{"z": 1.5, "a": None}], threshold=0.0)
    back, data = CausalGraph.from_json(text)
    again = back.to_json(data, time_elapsed_us=data["time_elapsed_in_microseconds"], **back.extras_of(data))
    assert again == text
    assert back.agent_links() == graph().agent_links()
    assert back.links[0].factual_best == Action(20.0, 131, 8, 131)


def test_reads_the_published_outputs():
    for name, expected in (("output_lambda0.json", {1: [2], 2: [1, 3]}), ("output_lambda0.5.json", {2: [1]})):
        g, data = CausalGraph.from_json((REFERENCE / "cpp_outputs" / name).read_text())
        assert g.agent_links() == expected
        assert data["convoy_head_id"] == 1 and all(link.cause_index is None for link in g.links)


def test_malformed_json():
    for bad in ("{", "[]", '{"causal_links": 3}', '{"causal_links": {"x": [1]}}',
                '{"causal_links": {}, "links": [{"cause_id": 1}]}'):
        with pytest.raises(SceneError):
            CausalGraph.from_json(bad)
    with pytest.raises(SceneError, match="lacks the published keys"):
        graph().to_json({"scene_id": 1})
    with pytest.raises(SceneError, match="overwrite"):
        graph().to_json(META, links=[])
    with pytest.raises(SceneError, match="microseconds"):
        graph().to_json(META, time_elapsed_us=1.5)
