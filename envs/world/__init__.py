"""The SCM world: batched vehicle dynamics and control of recorded traffic, cloning and interventions, the
paper's planner and the action extraction (docs/method.md, "The World (SCM)").

``World.from_recording(recording, frame)`` → ``world.clone(n)`` → ``world.do(body, Action(...), frame)`` →
``world.rollout(frames)`` → ``Outcome``. Modules, each with one job: ``vehicles`` (constants), ``recorded``
(recorded states of the logged bodies and what they read, every frame at once), ``replayed`` (recorded bodies inside
a World), ``dynamics`` (FWD bicycle, drag, integration), ``contacts`` (boxes, contact forces, fault, headway),
``forces`` (each body's environment force and headway), ``kernels`` (the compiled hot loops), ``trig``,
``controller`` (action → torque and steer; gap keeping), ``lanes`` (lane index), ``state`` (the batched state and
actions), ``indices`` (its fields as plain indices), ``arguments`` (argument checks), ``world_config``
(WorldConfig), ``world`` (the World: construction, batching, outcomes), ``interventions`` (``do``, ``then=``
schedules, ``remove``), ``stepping`` (one step, ``rollout``), ``scm`` (the structural equations as a graph),
``planner`` (candidates and reward metrics), ``extraction`` (the actions of a log), ``following`` (the
leaders and followers of car-following backgrounds, compiled).

This face is what the layers above import; the modules behind it are free to change.
"""

from .contacts import boxes_overlap
from .controller import (
    GAP_DECEL,
    GAP_RANGE,
    GAP_REACTION,
    GAP_STANDSTILL,
    MAX_STEER,
    MAX_TORQUE,
    SPEED_HORIZON_MIN,
    safe_speed,
)
from .extraction import ExtractionParams, TimedAction, extract_actions, extract_all, recorded_speed
from .following import idm_speed_goals, lane_neighbours, mobil_lane_changes, unsafe_lane_changes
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
from .recorded import tracks_in_window
from .recorded_window import RecordedOutputs, recorded_outputs
from .state import INT, REAL, Action, BodyMode, Outcome, WorldState
from .world import World
from .world_config import WorldConfig

__all__ = ["Action", "BodyMode", "Candidates", "ExtractionParams", "GAP_DECEL", "GAP_RANGE", "GAP_REACTION",
           "GAP_STANDSTILL", "INT", "LaneIndex", "MAX_STEER",
           "MAX_TORQUE", "METRICS", "MIN_HEADWAY_SPEED", "Outcome", "Plan", "REAL", "RecordedOutputs",
           "RewardProfile", "SPEED_GOALS", "SPEED_HORIZON_MIN", "TimedAction", "World", "WorldConfig", "WorldState",
           "boxes_overlap", "candidate_grid", "extract_actions", "extract_all", "first_best", "idm_speed_goals",
           "lane_neighbours", "lane_options", "mobil_lane_changes", "nearest_neighbours", "planning_candidates",
           "recorded_outputs", "recorded_speed", "reward_features", "rewards", "safe_speed", "simulate_candidates",
           "tracks_in_window", "unsafe_lane_changes"]
