"""The analysis of the built-in convoy scenes stays what it was: every tested pair's impact, factual and
counterfactual best candidates and link, and every learnt profile's weights, against ``tests/data/builtin/
analysis.json`` (the default AnalysisConfig). Speed work must keep them (floats to 1e-9); a change of the method
rewrites the file on purpose: ``python tests/analysis/test_builtin_regression.py``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from simcars.analysis import AnalysisConfig, analyse_scene
from simcars.replay import builtin_scenes_dir, load_scene

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "builtin" / "analysis.json"
SCENES = sorted(builtin_scenes_dir().glob("scene-*.json"))


def digest(path: Path) -> dict:
    """What must not change of the default analysis of one scene."""
    meta, recording = load_scene(path)
    analysis = analyse_scene(recording, meta.agent_ids, AnalysisConfig(), meta=meta)
    return {"pairs": [[p.cause_id, p.cause_index, p.effect_id, p.effect_index, p.impact, p.factual_index,
                       p.counterfactual_index, p.linked] for p in analysis.pairs],
            "profiles": [[agent, index, *learnt.profile.weights.tolist(), learnt.profile.bias, learnt.best_index]
                         for (agent, index), learnt in sorted(analysis.profiles.items())]}


def _close(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9) or (math.isnan(a) and math.isnan(b))
    return a == b


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_the_built_in_scenes_give_the_same_pairs_links_and_profiles(path):
    expected = json.loads(GOLDEN.read_text(encoding="utf-8"))[path.name]
    got = digest(path)
    assert len(got["pairs"]) == len(expected["pairs"]) and len(got["profiles"]) == len(expected["profiles"])
    for kind in ("pairs", "profiles"):
        for row, want in zip(got[kind], expected[kind]):
            assert all(_close(a, b) for a, b in zip(row, want)), (kind, row, want)


if __name__ == "__main__":
    GOLDEN.write_text(json.dumps({path.name: digest(path) for path in SCENES}, indent=0) + "\n", encoding="utf-8")
    print(f"wrote {GOLDEN}")
