"""SimCARS v1 (Howard & Kunze, IV 2023): counterfactual causal discovery by reward, agency and a hybrid of both,
as described in docs/simcars-v1.md — the baseline of our SimCARS v2.

One module per job: ``config`` (parameters), ``scene`` (a highD recording in v1's conventions),
``events`` (speed-goal extraction), ``goals`` (the goal tables the simulator reads), ``worlds`` (candidate
pairs and their four worlds), ``kinematics`` and ``steering`` (the laws of v1's kinematic simulator),
``simulator`` (all worlds stepped together), ``reward``, ``agency``, ``discovery`` (decision rules and
aggregation, and the JSON output). Every v1 number comes from v1's own kinematic simulator, not from our
dynamic-bicycle ``envs.World``.
"""

from __future__ import annotations

from .config import THRESHOLDS_2023, V1Config
from .discovery import (
    ENGINE_TWINS,
    LINK_FIELDS,
    VARIANTS,
                        V1Analysis,
                        analyse_scene_v1,
                        analyse_with_v1,
                        v1_analysis_function,
)

__all__ = ["THRESHOLDS_2023", "V1Config", "ENGINE_TWINS", "LINK_FIELDS", "VARIANTS", "V1Analysis", "analyse_scene_v1",
           "analyse_with_v1", "v1_analysis_function"]
