"""SimCARS v1 (Howard & Kunze, IV 2023): counterfactual causal discovery by reward, agency and a hybrid of both,
as specified in spec/simcars_v1.md — the baseline of our SimCARS v2.

One module per job: ``config`` (parameters, §9), ``scene`` (a highD recording in v1's conventions, §1),
``events`` (speed-goal extraction, §3), ``goals`` (the goal tables the simulator reads), ``worlds`` (candidate
pairs and their four worlds, §4), ``kinematics`` and ``steering`` (the laws of v1's kinematic simulator, §5),
``simulator`` (all worlds stepped together), ``reward`` (§6), ``agency`` (§7), ``discovery`` (decision rules and
aggregation, §8, and the JSON output). Every v1 number comes from v1's own kinematic simulator, not from our
dynamic-bicycle ``envs.World``.
"""

from __future__ import annotations

from .config import THRESHOLDS_2023, V1Config
from .discovery import (ENGINE_TWINS, LINK_FIELDS, VARIANTS, V1Analysis, analyse_scene_v1, analyse_with_v1,
                        v1_analysis_function)

__all__ = ["THRESHOLDS_2023", "V1Config", "ENGINE_TWINS", "LINK_FIELDS", "VARIANTS", "V1Analysis", "analyse_scene_v1",
           "analyse_with_v1", "v1_analysis_function"]
