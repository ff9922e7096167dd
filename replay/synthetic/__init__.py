"""Synthetic traffic in the exact dataset formats, from an IDM + lane-change driver model (not our planner)."""
