"""Synthetic traffic in the exact dataset formats, from an IDM + lane-change driver model (not our planner).

``generate("highd" | "exid" | "ind", seconds, seed, **options)`` simulates a highD-like motorway, an exiD-like
on-ramp merge or an inD-like junction and returns the Recording with its ground truth of who reacted to whom;
``write_generated`` writes it in the dataset's files.
"""

from .generate import SCENARIOS, GeneratedRecording, existing_outputs, generate, resolve_options, write_generated
from .ground_truth import CutIn, Follow, GroundTruth, LaneChange, SpeedChange, Yield, ground_truth_problems
from .highway import HighwayOptions
from .junction import JunctionOptions
from .onramp import OnRampOptions

__all__ = [
    "SCENARIOS", "GeneratedRecording", "existing_outputs", "generate", "resolve_options", "write_generated",
    "CutIn", "Follow", "GroundTruth", "LaneChange", "SpeedChange", "Yield", "ground_truth_problems",
    "HighwayOptions", "JunctionOptions", "OnRampOptions",
]
