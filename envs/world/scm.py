"""A readable view of the structural causal model the World implements: its variables and structural equations as
a graph, grouped in the modules of the paper (Point Mass, Rigid Body, Vehicle, Entity, Link, Controller, Planner).

Each node is one variable of a body (``_j`` marks the other body of a link); ``lag`` on an edge says whether the
parent is taken at the same time step (0) or the previous one (1, the integration). Within one time step
the graph is acyclic: the World evaluates it in that order (controls → forces → accelerations → next state →
environment). ``state_fields`` names the World state fields (``state.REAL_FIELDS`` / ``INT_FIELDS`` or
``lanes``) that hold the variable, so the view can be checked against the code. The equations are those of
``dynamics``, ``contacts``, ``environment``, ``controller`` and ``world``; the planner's reward nodes are the
outcome metrics (docs/method.md, "Outcomes" and "Reward metrics") that the planner (``simcars.analysis``) evaluates on
rollouts.
"""

from __future__ import annotations

from dataclasses import dataclass

MODULES = ("Point Mass", "Rigid Body", "Vehicle", "Entity", "Link", "Controller", "Planner")


@dataclass(frozen=True)
class SCMNode:
    """A variable: ``name``, paper ``module``, structural ``equation`` (text), ``unit``, whether it is
    ``exogenous`` (set from outside: data, constants or the intervention ``do``), and the World ``state_fields``
    holding it."""

    name: str
    module: str
    equation: str
    unit: str
    exogenous: bool = False
    state_fields: tuple[str, ...] = ()


@dataclass(frozen=True)
class SCMEdge:
    """``parent`` → ``child``; ``lag`` 1 when the parent is taken one time step earlier."""

    parent: str
    child: str
    lag: int = 0


@dataclass(frozen=True)
class SCMGraph:
    """Nodes and edges of the SCM; ``to_dot`` / ``to_mermaid`` render it as text."""

    nodes: tuple[SCMNode, ...]
    edges: tuple[SCMEdge, ...]

    def node(self, name: str) -> SCMNode:
        for node in self.nodes:
            if node.name == name:
                return node
        raise KeyError(name)

    def parents(self, name: str, lag: int | None = None) -> tuple[str, ...]:
        return tuple(e.parent for e in self.edges if e.child == name and (lag is None or e.lag == lag))

    def step_order(self) -> list[str]:
        """Topological order of the nodes over the same-step (lag 0) edges; ValueError if they form a cycle."""
        pending = {n.name: set(self.parents(n.name, lag=0)) for n in self.nodes}
        order: list[str] = []
        while pending:
            ready = sorted(name for name, parents in pending.items() if not parents)
            if not ready:
                raise ValueError(f"the same-step graph has a cycle among {sorted(pending)}")
            for name in ready:
                order.append(name)
                del pending[name]
            for parents in pending.values():
                parents.difference_update(ready)
        return order

    def to_dot(self) -> str:
        """Graphviz text: one cluster per module; lagged edges dashed."""
        lines = ["digraph SCM {", "  rankdir=LR;", '  node [shape=box, fontsize=10];']
        for k, module in enumerate(MODULES):
            members = [n for n in self.nodes if n.module == module]
            if not members:
                continue
            lines.append(f'  subgraph cluster_{k} {{ label="{module}";')
            for n in members:
                label = f"{n.name} [{n.unit}]\\n{n.equation}".replace('"', "'")
                style = ", style=dashed" if n.exogenous else ""
                lines.append(f'    "{n.name}" [label="{label}"{style}];')
            lines.append("  }")
        for e in self.edges:
            style = " [style=dashed]" if e.lag else ""
            lines.append(f'  "{e.parent}" -> "{e.child}"{style};')
        lines.append("}")
        return "\n".join(lines)

    def to_mermaid(self) -> str:
        """Mermaid flowchart text: one subgraph per module; lagged edges dotted."""
        ids = {n.name: f"n{k}" for k, n in enumerate(self.nodes)}
        lines = ["flowchart LR"]
        for module in MODULES:
            members = [n for n in self.nodes if n.module == module]
            if not members:
                continue
            lines.append(f'  subgraph {module.replace(" ", "_")}["{module}"]')
            for n in members:
                text = f"{n.name} [{n.unit}]<br/>{n.equation}".replace('"', "'")
                lines.append(f'    {ids[n.name]}["{text}"]')
            lines.append("  end")
        for e in self.edges:
            arrow = "-.->" if e.lag else "-->"
            lines.append(f"  {ids[e.parent]} {arrow} {ids[e.child]}")
        return "\n".join(lines)


_N = SCMNode
_NODES = (
    # Point Mass
    _N("m", "Point Mass", "m = 116·l·w·h (cars; VRU nominal values)", "kg", True),
    _N("p", "Point Mass", "p(t) = p_rec(t) while recorded, else p(t−dt) + v(t)·dt", "m", False, ("px", "py")),
    _N("v", "Point Mass", "v(t) = (p_rec(t) − p_rec(t−dt))/dt while recorded, else v(t−dt) + a(t−dt)·dt", "m/s",
       False, ("vx", "vy")),
    _N("a", "Point Mass", "a(t) = (F_env(t) + F_tyre(t))/m  (recorded a(t0) in the first simulated step)",
       "m/s²", False, ("ax", "ay")),
    # Rigid Body
    _N("l, w", "Rigid Body", "box length / width from the track", "m", True),
    _N("I", "Rigid Body", "I = 0.0833·m·(l² + w²)", "kg·m²"),
    _N("θ", "Rigid Body", "θ(t) = θ_rec(t) while recorded, else θ(t−dt) + ω(t)·dt (never wrapped)", "rad", False,
       ("heading",)),
    _N("ω", "Rigid Body", "ω(t) = (θ_rec(t) − θ_rec(t−dt))/dt while recorded, else ω(t−dt) + α(t−dt)·dt",
       "rad/s", False, ("yaw_rate",)),
    _N("α", "Rigid Body", "α(t) = (τ_env(t) + τ_tyre(t))/I  (recorded α(t0) in the first simulated step)",
       "rad/s²", False, ("yaw_accel",)),
    _N("d", "Rigid Body", "d = (cos θ, sin θ)", "1", False, ("cos_h", "sin_h")),
    # Vehicle
    _N("t0", "Vehicle", "simulation start of do(): RECORDED until t0, CONTROLLED after", "frame", True,
       ("mode", "sim_start")),
    _N("u", "Vehicle", "u = v·d", "m/s"),
    _N("v_lat", "Vehicle", "v_lat = cross(d, v)", "m/s"),
    _N("α_f, α_r", "Vehicle", "α_f = clamp(δ − (v_lat + L_a ω)/|u|), α_r = clamp(−(v_lat − L_a ω)/|u|), ±π/2",
       "rad"),
    _N("F_tyre", "Vehicle", "F_tyre = R(θ)·(R(δ)·(T/r_w, C α_f) + (0, C α_r))", "N"),
    _N("τ_tyre", "Vehicle", "τ_tyre = L_a·f_f,y − L_a·C α_r", "N·m"),
    # Entity
    _N("present", "Entity", "recorded at t, or simulated", "1", False, ("present",)),
    _N("F_drag", "Entity", "F_drag = −(v/|v|)·½·1.2578·|v|²·A_d", "N"),
    _N("F_env", "Entity", "F_env = F_drag + Σ_j F_coll,ij", "N", False, ("env_fx", "env_fy")),
    _N("τ_env", "Entity", "τ_env = Σ_j τ_coll,ij (only the at-fault links with the right of way)", "N·m", False,
       ("env_torque",)),
    _N("F_fault", "Entity", "F_fault = F_drag + Σ_j fault_ij·F_coll,ij", "N", False, ("fault_force",)),
    _N("right_of_way", "Entity", "F_env = F_fault, τ_env = Σ_j fault_ij·τ_coll,ij (do(..., right_of_way))", "1",
       True, ("right_of_way",)),
    _N("DH", "Entity", "DH = min(100, min_j DH_ij)", "m", False, ("headway",)),
    # Link
    _N("p_j, v_j, θ_j", "Link", "the other body's state (recorded or simulated)", "m, m/s, rad", True),
    _N("collides_ij", "Link", "oriented-box overlap of i and j (separating axes, inclusive)", "1"),
    _N("q_ij, n_ij", "Link", "contact point and direction (corner rule or least penetration)", "m, 1"),
    _N("F_coll,ij", "Link", "F = n·m_i·(v_c − n·v_i)/dt, v_c = (m_i n·v_i + m_j n·v_j)/(m_i + m_j)", "N"),
    _N("τ_coll,ij", "Link", "τ = cross(q − p_i, F_coll,ij)", "N·m"),
    _N("fault_ij", "Link", "i closes on j and (v_i + v_j)·n_ij > 0 (i drives into j)", "1"),
    _N("DH_ij", "Link", "s = d·(p_j − p_i); s if s > 0 and lateral offset < (w_i + w_j)/2, else 100", "m"),
    # Controller
    _N("T_min", "Controller", "lower torque clamp (−3260 N·m; reference causing car −163)", "N·m", True,
       ("min_torque",)),
    _N("keeps_gap", "Controller", "the causing car keeps a safe gap (do(..., causing=True))", "1", True,
       ("keeps_gap",)),
    _N("v_safe", "Controller", "v_safe = min_j (−bτ + sqrt((bτ)² + v_j² + 2b(g_ij − s0))) for j ahead", "m/s"),
    _N("T", "Controller", "T = clamp((m·(v_g' − u)/max(t_vg − t, 1 s) − d·F_env)·r_w, T_min, 3260), "
       "v_g' = min(v_g, v_safe) when keeping a gap", "N·m", False, ("torque",)),
    _N("P*", "Controller", "P* = lane(L_g).map_point(p + v·max(t_Lg − t, 5 s))", "m"),
    _N("φ", "Controller", "φ = cross(e, g)/(e·g), e = v·h_δ, g = P* − p", "1", False, ("steer_term",)),
    _N("δ", "Controller", "δ = clamp(0.2·φ, ±0.616)", "rad", False, ("steer",)),
    # Planner
    _N("action", "Planner", "(v_g, t_vg, L_g, t_Lg): the candidate or intervened action, do(action), and its "
       "scheduled successors", "m/s, frame", True,
       ("speed_goal", "speed_goal_frame", "lane_goal", "lane_goal_frame", "schedule")),
    _N("lanes", "Planner", "lanes containing the centre p", "lane ids", False, ("lanes",)),
    _N("LT", "Planner", "+1 new lane left of an old one, −1 right, 0 neither/both", "1", False,
       ("last_transition",)),
    _N("lane_transitions", "Planner", "Σ LT(t) over [t0, t]", "1", False, ("lane_transitions", "outcome_start")),
    _N("max_env_force", "Planner", "max |F_env(t)| over (t0, t]", "N", False, ("max_env_force",)),
    _N("max_fault_force", "Planner", "max |F_fault(t)| over (t0, t]", "N", False, ("max_fault_force",)),
    _N("reward", "Planner", "R = w·(σ(−lt), min(dh/2fs, 1), e^{0.05(fs−31.3)}, e^{−0.05 fs}, [mef ≤ 1000], 1)",
       "1"),
)

_E = SCMEdge
_EDGES = (
    # point mass / rigid body integration (previous step)
    _E("v", "p", 0), _E("p", "p", 1), _E("v", "v", 1), _E("a", "v", 1), _E("t0", "p"), _E("t0", "v"),
    _E("ω", "θ", 0), _E("θ", "θ", 1), _E("ω", "ω", 1), _E("α", "ω", 1), _E("t0", "θ"), _E("t0", "ω"),
    _E("F_env", "a"), _E("F_tyre", "a"), _E("m", "a"),
    _E("τ_env", "α"), _E("τ_tyre", "α"), _E("I", "α"), _E("m", "I"), _E("l, w", "I"), _E("l, w", "m"),
    _E("θ", "d"),
    # vehicle
    _E("v", "u"), _E("d", "u"), _E("v", "v_lat"), _E("d", "v_lat"),
    _E("v_lat", "α_f, α_r"), _E("ω", "α_f, α_r"), _E("u", "α_f, α_r"), _E("δ", "α_f, α_r"),
    _E("α_f, α_r", "F_tyre"), _E("T", "F_tyre"), _E("δ", "F_tyre"), _E("d", "F_tyre"),
    _E("α_f, α_r", "τ_tyre"), _E("T", "τ_tyre"), _E("δ", "τ_tyre"),
    # entity and links
    _E("t0", "present"), _E("v", "F_drag"), _E("F_drag", "F_env"), _E("F_coll,ij", "F_env"),
    _E("τ_coll,ij", "τ_env"), _E("DH_ij", "DH"),
    _E("F_drag", "F_fault"), _E("F_coll,ij", "F_fault"), _E("fault_ij", "F_fault"), _E("fault_ij", "τ_env"),
    _E("right_of_way", "F_env"), _E("right_of_way", "τ_env"), _E("F_fault", "F_env"),
    _E("q_ij, n_ij", "fault_ij"), _E("v", "fault_ij"), _E("p_j, v_j, θ_j", "fault_ij"),
    _E("p", "collides_ij"), _E("d", "collides_ij"), _E("l, w", "collides_ij"), _E("present", "collides_ij"),
    _E("p_j, v_j, θ_j", "collides_ij"),
    _E("collides_ij", "q_ij, n_ij"), _E("p", "q_ij, n_ij"), _E("d", "q_ij, n_ij"),
    _E("p_j, v_j, θ_j", "q_ij, n_ij"),
    _E("q_ij, n_ij", "F_coll,ij"), _E("v", "F_coll,ij"), _E("m", "F_coll,ij"), _E("p_j, v_j, θ_j", "F_coll,ij"),
    _E("q_ij, n_ij", "τ_coll,ij"), _E("F_coll,ij", "τ_coll,ij"), _E("p", "τ_coll,ij"),
    _E("p", "DH_ij"), _E("d", "DH_ij"), _E("p_j, v_j, θ_j", "DH_ij"), _E("present", "DH_ij"),
    # controller
    _E("action", "T"), _E("u", "T"), _E("F_env", "T"), _E("d", "T"), _E("m", "T"), _E("T_min", "T"),
    _E("keeps_gap", "T"), _E("v_safe", "T"), _E("p", "v_safe"), _E("d", "v_safe"), _E("p_j, v_j, θ_j", "v_safe"),
    _E("l, w", "v_safe"),
    _E("action", "P*"), _E("p", "P*"), _E("v", "P*"),
    _E("P*", "φ"), _E("p", "φ"), _E("v", "φ"), _E("φ", "δ"),
    # planner outcome
    _E("p", "lanes"), _E("present", "lanes"), _E("lanes", "LT"), _E("lanes", "LT", 1),
    _E("LT", "lane_transitions"), _E("lane_transitions", "lane_transitions", 1), _E("t0", "lane_transitions"),
    _E("F_env", "max_env_force"), _E("max_env_force", "max_env_force", 1), _E("t0", "max_env_force"),
    _E("F_fault", "max_fault_force"), _E("max_fault_force", "max_fault_force", 1), _E("t0", "max_fault_force"),
    _E("max_fault_force", "reward"),
    _E("lane_transitions", "reward"), _E("u", "reward"), _E("DH", "reward"), _E("max_env_force", "reward"),
)


def scm_graph() -> SCMGraph:
    """The SCM of a body in the World (module docstring)."""
    return SCMGraph(_NODES, _EDGES)
