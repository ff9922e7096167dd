"""SimCARS v1 causal discovery on a convoy scene: the three variants (docs/simcars-v1.md, "Decision rules").

    events of every vehicle  →  candidate pairs (C, E) of the agents of interest and their four worlds
    →  one batched simulation of all distinct worlds (``simulator``)  →  per pair the interaction contrast I
    and the linked agency losses  →  decisions at each λ:
        reward   I ≥ λ
        agency   (active ∨ passive) ∧ ¬(facilitation ∨ mutual)                 (independent of λ)
        hybrid   (I ≥ λ ∨ active ∨ passive) ∧ ¬(facilitation ∨ mutual)
    →  A → B is reported if at least one pair (C of A, E of B) passes.

The time reported (``time_elapsed_in_microseconds``) is the wall time from the conversion of the loaded recording
to v1's arrays to the last decision; reading files is excluded, as in the published runs. Every number comes from
v1's own kinematic simulator, not from our dynamic-bicycle World.

Output (``V1Analysis.document``): the scene meta fields of the published schema, then ``reward_causal_links``,
``agency_causal_links``, ``hybrid_causal_links`` (``{"<cause id>": [effect ids]}``, causes and effects
ascending) and ``time_elapsed_in_microseconds``, then the extras ``config``, ``events``, ``method``, ``stats``,
``threshold``. ``simcars evaluate --field reward_causal_links`` (or ``agency_…``, ``hybrid_…``) scores a variant.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from simcars.replay import ConfigError, Recording, SceneError

from ..config import TWIN_FORMS
from ..graph import canonical
from ..runner import AnalysisRequest, ThresholdResult, document_text
from .agency import agency_types, linked_loss
from .config import V1Config
from .goals import GoalTable, goal_table
from .reward import interaction_contrast, window_minimum, world_rewards
from .scene import read_highd_ttc, v1_scene
from .simulator import simulate
from .worlds import WORLDS, CandidatePairs, candidate_pairs, pair_worlds

__all__ = ["VARIANTS", "LINK_FIELDS", "V1Analysis", "analyse_scene_v1", "analyse_with_v1", "v1_analysis_function"]

VARIANTS = ("reward", "agency", "hybrid")
#: The output field of each variant.
LINK_FIELDS = {variant: f"{variant}_causal_links" for variant in VARIANTS}
_META_KEYS = ("scene_id", "convoy_head_id", "convoy_tail_id", "independent_ids")


@dataclass(frozen=True, eq=False)
class V1Analysis:
    """The result of ``analyse_scene_v1``.

    Attributes:
        agent_ids: the agents of interest.  meta: the scene meta (published keys) or None.  config: V1Config.
        goals: the GoalTable of every vehicle.  ids: (N,) track id of each scene column.
        pairs: the CandidatePairs tested.  minima: (P, 4) m_w of each pair's worlds (``worlds.WORLDS`` order).
        losses: (P, 4) bool, the linked agency loss L_w of each pair's worlds.
        stats: counts of the work done.  seconds: discovery wall time (s).
    """

    agent_ids: tuple[int, ...]
    meta: Mapping | None
    config: V1Config
    goals: GoalTable
    ids: np.ndarray
    pairs: CandidatePairs
    minima: np.ndarray
    losses: np.ndarray
    stats: Mapping[str, int]
    seconds: float

    @property
    def contrast(self) -> np.ndarray:
        """(P,) interaction contrast I of each pair (docs/simcars-v1.md, "Reward and contrast")."""
        return interaction_contrast(*self.minima.T)

    @property
    def types(self) -> dict[str, np.ndarray]:
        """Agency type (``agency.AGENCY_TYPES``) → (P,) bool (docs/simcars-v1.md, "Agency")."""
        return agency_types(*self.losses.T)

    def passed(self, variant: str, threshold: float) -> np.ndarray:
        """(P,) bool: the pairs that pass ``variant``'s decision rule at λ = ``threshold``."""
        types = self.types
        veto = types["facilitation"] | types["mutual"]
        by_reward = self.contrast >= threshold
        by_agency = types["active"] | types["passive"]
        rules = {"reward": by_reward, "agency": by_agency & ~veto, "hybrid": (by_reward | by_agency) & ~veto}
        if variant not in rules:
            raise ConfigError(f"SimCARS v1 variant must be one of {VARIANTS}, got {variant!r}")
        return rules[variant]

    def links(self, variant: str, threshold: float) -> dict[int, list[int]]:
        """{cause id: sorted effect ids} of ``variant`` at λ = ``threshold``."""
        keep = self.passed(variant, threshold)
        found: dict[int, set[int]] = {}
        for cause, effect in zip(self.ids[self.pairs.cause[keep]], self.ids[self.pairs.effect[keep]]):
            found.setdefault(int(cause), set()).add(int(effect))
        return {cause: sorted(effects) for cause, effects in sorted(found.items())}

    def document(self, threshold: float, include_time: bool = True) -> dict:
        """The output JSON object at λ = ``threshold`` (module docstring); ``include_time=False`` writes 0 µs so
        identical inputs give identical files."""
        out = {key: canonical(self.meta[key]) for key in _META_KEYS} if self.meta is not None else {}
        for variant in VARIANTS:
            out[LINK_FIELDS[variant]] = {str(c): e for c, e in self.links(variant, threshold).items()}
        out["time_elapsed_in_microseconds"] = int(round(self.seconds * 1e6)) if include_time else 0
        events = {str(s.agent_id): s.as_list() for s in self.goals.sequences if s.agent_id in self.agent_ids}
        extras = {"config": self.config.as_dict(), "events": events, "method": "SimCARS v1",
                  "stats": dict(self.stats), "threshold": float(threshold)}
        out.update(canonical(extras))
        return out


def _check_agents(recording: Recording, agent_ids: Sequence[int]) -> tuple[int, ...]:
    ids = tuple(int(i) for i in agent_ids)
    missing = [i for i in ids if i not in recording.tracks]
    if missing or not ids or len(set(ids)) != len(ids):
        raise SceneError(f"SimCARS v1 needs distinct agents of interest that recording "
                         f"{recording.source or recording.meta.recording_id} has; got {list(ids)}"
                         + (f" (no track {missing})" if missing else ""))
    return ids


def analyse_scene_v1(recording: Recording, agent_ids: Sequence[int], config: V1Config = V1Config(), *,
                     ttc: Mapping[int, np.ndarray] | None = None, meta: Mapping | None = None) -> V1Analysis:
    """SimCARS v1 on a scene (module docstring): ``recording`` holds the full tracks of every vehicle (a trimmed
    scene file), ``agent_ids`` the agents of interest (convoy head, tail, independents). ``ttc`` is highD's TTC
    per track id (s, ≤ 0: none); default: the ``ttc`` column of the file the recording was read from. ``meta`` (the
    published scene keys) is copied into the documents."""
    if not isinstance(config, V1Config):
        raise ConfigError(f"config must be a V1Config, got {type(config).__name__}")
    agents = _check_agents(recording, agent_ids)
    if meta is not None:
        missing = [key for key in _META_KEYS if key not in meta]
        if missing:
            raise SceneError(f"scene meta lacks the published keys {missing}")
    ttc = read_highd_ttc(recording) if ttc is None else ttc
    tic = time.perf_counter()
    scene = v1_scene(recording, ttc)
    goals = goal_table(scene, config)
    horizon = int(round(config.horizon_s / scene.dt))
    pairs = candidate_pairs(scene, goals, [scene.column(i) for i in agents], horizon)
    batch, world = pair_worlds(scene, pairs)
    records = simulate(scene, goals, batch, config)
    rewards = world_rewards(records, config)
    window = pairs.effect_row + 1
    minima = np.stack([window_minimum(rewards, world[:, k], window) for k in range(len(WORLDS))], axis=1)
    losses = np.stack([linked_loss(records.loss[world[:, k]], window, pairs.window_last)
                       for k in range(len(WORLDS))], axis=1)
    seconds = time.perf_counter() - tic
    stats = {"events": int(sum(len(goals.sequences[scene.column(i)]) - 1 for i in agents)), "pairs": len(pairs),
             "worlds": len(batch), "simulated_body_steps": records.simulated_steps}
    return V1Analysis(agents, meta, config, goals, scene.ids, pairs, minima, losses, stats, seconds)


#: The twin forms v1 runs under in the engine: v1 has no twin worlds, and one (unused) form keeps the engine's
#: output layout of a single form.
ENGINE_TWINS = TWIN_FORMS[-1:]


def analyse_with_v1(request: AnalysisRequest, config: V1Config = V1Config()) -> list[ThresholdResult]:
    """The engine's analysis function for SimCARS v1 (``runner.AnalyseFunction``): one document per threshold of
    ``request`` from one run (its twin form does not apply and is ignored). Convoy scenes only (a window has no
    agents of interest)."""
    if request.meta is None:
        raise ConfigError("SimCARS v1 analyses convoy scenes (--scenes or --demo), not recording windows")
    if request.agent_ids is None:
        raise SceneError("the request of a scene names no agents (agent_ids is None)")
    analysis = analyse_scene_v1(request.recording, request.agent_ids, config, meta=request.meta)
    documents = [analysis.document(threshold, request.include_time) for threshold in request.thresholds]
    return [ThresholdResult(document, (), document_text(document)) for document in documents]


def v1_analysis_function(config: V1Config = V1Config()):
    """``analyse_with_v1`` bound to ``config``: picklable, for the process pool and Ray."""
    return functools.partial(analyse_with_v1, config=config)
