"""The analysis function of the runner: SimCARS v2 (``simcars.analysis.discovery``) answering every threshold."""

from __future__ import annotations

import json

from simcars.replay import SceneError

from .protocol import AnalysisRequest, ThresholdResult


def analyse_with_core(request: AnalysisRequest, figures: bool = False) -> list[ThresholdResult]:
    """The real analysis (``simcars.analysis.discovery``) with ``request.config`` in the request's twin form: the
    twin worlds run once, at the smallest threshold, and every threshold's links are read off the tested pairs'
    impacts (``SceneAnalysis.at_threshold``). ``figures``: also draw each threshold's link figures
    (``figures.figure_pngs``)."""
    from simcars.analysis import discovery

    config = request.config.replace(threshold=min(request.thresholds), twin=request.twin)
    if request.window is None:
        if request.agent_ids is None:
            raise SceneError("the request of a scene names no agents (agent_ids is None)")
        analysis = discovery.analyse_scene(request.recording, request.agent_ids, config, meta=request.meta)
    else:
        first, last = request.window
        analysis = discovery.analyse_window(request.recording, first, last, request.agent_ids, config=config,
                                            affected_frames=request.affected_frames)
    results = []
    for threshold in request.thresholds:
        at = analysis.at_threshold(threshold, request.recording.road_map)
        text = at.to_json(include_time=request.include_time)
        pngs = {}
        if figures:
            from simcars.analysis.figures import figure_pngs

            pngs = figure_pngs(request.recording, at)
        results.append(ThresholdResult(json.loads(text), tuple(at.explanations), text, pngs))
    return results
