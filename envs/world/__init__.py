"""The SCM world: batched vehicle dynamics and control of recorded traffic, cloning and interventions, the
paper's planner and the action extraction (docs/method.md, "The World (SCM)").

``World.from_recording(recording, frame)`` → ``world.clone(n)`` → ``world.do(body, Action(...), frame)`` →
``world.rollout(frames)`` → ``Outcome``. Modules, each with one job: ``vehicles`` (constants), ``recorded``
(recorded states of the logged bodies), ``replayed`` (recorded bodies inside a World), ``dynamics`` (FWD bicycle,
drag, integration), ``contacts`` (boxes, contact forces, fault, headway), ``forces`` (each body's environment
force and headway), ``kernels`` (the compiled hot loops), ``trig``, ``controller`` (action → torque and steer;
gap keeping), ``lanes`` (lane index), ``state`` (the batched state and actions), ``indices`` (its fields as plain
indices), ``arguments`` (argument checks), ``world_config`` (WorldConfig), ``world`` (the World: construction,
batching, outcomes), ``interventions`` (``do``, ``then=`` schedules, ``remove``), ``stepping`` (one step,
``rollout``), ``scm`` (the structural equations as a graph), ``planner`` (candidates and reward metrics),
``extraction`` (the actions of a log).

This face is what the layers above import; the modules behind it are free to change.
"""

from .contacts import boxes_overlap
from .controller import GAP_RANGE, MAX_STEER, MAX_TORQUE, safe_speed
from .extraction import ExtractionParams, TimedAction, extract_actions, extract_all, recorded_speed
from .forces import BodyGeometry, entry_forces, entry_headways
from .kernels import nearest_neighbours
from .lanes import LaneIndex
from .planner import (
    METRICS,
    MIN_HEADWAY_SPEED,
    SPEED_GOALS,
    Candidates,
    Plan,
    RewardProfile,
    candidate_grid,
    first_best,
    lane_options,
    planning_candidates,
    reward_features,
    rewards,
    simulate_candidates,
)
from .recorded import recorded_states, tracks_in_window
from .state import INT, REAL, Action, BodyMode, Outcome, WorldState
from .trig import Trig
from .vehicles import body_params
from .world import World
from .world_config import WorldConfig

__all__ = ["Action", "BodyGeometry", "BodyMode", "Candidates", "ExtractionParams", "GAP_RANGE", "INT", "LaneIndex",
           "MAX_STEER", "MAX_TORQUE", "METRICS", "MIN_HEADWAY_SPEED", "Outcome", "Plan", "REAL", "RewardProfile",
           "SPEED_GOALS", "TimedAction", "Trig", "World", "WorldConfig", "WorldState", "body_params",
           "boxes_overlap", "candidate_grid", "entry_forces", "entry_headways", "extract_actions", "extract_all",
           "first_best", "lane_options", "nearest_neighbours", "planning_candidates", "recorded_speed",
           "recorded_states", "reward_features", "rewards", "safe_speed", "simulate_candidates", "tracks_in_window"]
