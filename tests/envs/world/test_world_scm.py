"""Tests of the readable SCM view (``simcars.envs.world.scm``)."""

from __future__ import annotations

import pytest

from simcars.envs.world.scm import MODULES, SCMEdge, SCMGraph, SCMNode, scm_graph
from simcars.envs.world.state import INT_FIELDS, REAL_FIELDS


def test_every_world_state_variable_is_a_node():
    graph = scm_graph()
    covered = {field for node in graph.nodes for field in node.state_fields}
    assert covered == set(REAL_FIELDS) | set(INT_FIELDS) | {"lanes"}


def test_graph_is_acyclic_within_a_time_step_and_well_formed():
    graph = scm_graph()
    names = [n.name for n in graph.nodes]
    assert len(names) == len(set(names))
    assert {e.parent for e in graph.edges} | {e.child for e in graph.edges} <= set(names)
    assert {n.module for n in graph.nodes} == set(MODULES)
    order = graph.step_order()
    assert sorted(order) == sorted(names)
    position = {name: k for k, name in enumerate(order)}
    assert all(position[e.parent] < position[e.child] for e in graph.edges if e.lag == 0)
    assert position["T"] < position["F_tyre"] < position["a"]      # controls → forces → accelerations
    assert graph.parents("v", lag=1) == ("v", "a")                  # v(t) = v(t−dt) + a(t−dt)·dt
    cyclic = SCMGraph((SCMNode("x", "Point Mass", "x = y", "1"), SCMNode("y", "Point Mass", "y = x", "1")),
                      (SCMEdge("x", "y"), SCMEdge("y", "x")))
    with pytest.raises(ValueError, match="cycle"):
        cyclic.step_order()


def test_text_renderings_show_every_node():
    graph = scm_graph()
    dot, mermaid = graph.to_dot(), graph.to_mermaid()
    assert dot.startswith("digraph SCM") and mermaid.startswith("flowchart LR")
    for node in graph.nodes:
        assert f'"{node.name}"' in dot and node.equation.replace('"', "'") in mermaid
    assert 'style=dashed' in dot and "-.->" in mermaid
    assert graph.node("δ").unit == "rad"
