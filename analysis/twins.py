"""The twin-world test: did agent C's action cause agent A's action?

For an affected action a_A of agent A (start t_a, horizon H frames, learnt reward profile W) and a causing agent C
whose action k is in force at t_a (start_k < t_a and (k is C's last action or start_{k+1} ≥ t_a)), the
*counterfactual* world is the one where C did not take action k: from t_c = start_k C is simulated (controller +
dynamics) holding its previous action k − 1 — the intervention ``do(C, action_{k−1}, t_c)`` on C's controller input,
as the reference does. A is planned at t_a with W fixed in the factual and the counterfactual world (every
candidate simulated, the first strict argmax kept), and

    link C → A  iff  d_a(best_factual, best_counterfactual) > λ_a  and C did not crash (below)
                                                                   (strict; NaN never links)

The cause always starts before the effect (start_k < t_a), so a link runs forward in time, and in the SCM C's
intervention is upstream of A's planning. What keeps links running from the cause to the effect (README, "Which
way the links run") — each an ``AnalysisConfig`` switch, all off in ``AnalysisConfig.reference()``:

- Reflexes. C holds its earlier *decision*, not a blindness to the car ahead: its controller keeps a safe gap to
  every body ahead of it (``WorldConfig.causing_keeps_gap``, ``controller`` "Gap keeping"). In the reference, a
  follower that braked for its leader keeps its faster previous action in its counterfactual, runs into the leader's
  braking candidates, and the leader's best plan changes to escape — a link from the follower to the leader that no
  driver model would draw.
- Right of way. A's candidates feel only the contacts A is at fault for (``World.do``'s ``right_of_way``,
  ``contacts`` "Fault"): the recorded drivers around A replay their logs and cannot react to A's alternative
  actions, so one that would run into A from behind does not push it.
- Followers. A cause that follows A in its lane at t_a (``recorded_followers``) is left out of A's factual
  candidate worlds: its blind replay would run into A's alternatives there, while its counterfactual self keeps
  its gap — it can only affect A by contact, as A's metrics look ahead. In its own counterfactual world it is
  simulated as usual.
- Horizon. The outcome of a candidate is read at most ``outcome_horizon_s`` = 5 s after t_a, the candidate grid's
  longest goal time; beyond it one held goal no longer describes a driver (the reference simulates to the next
  action, up to 18 s on the convoy scenes, over which almost every candidate crashes).
- Headway. The headway metric r1 = min(dh / (n·fs), 1) counts a gap as fully safe from n = 1 s
  (``AnalysisConfig.headway_time_s``), the gap motorway drivers keep. With the reference's n = 2 s a follower at
  1 s scores as unsafe at every speed it could choose, slower ones only a little less: the closeness of the
  candidates to what it did falls on both sides of its speed while r1 rises monotonically, so the fit gives the
  metric no weight and the profile cannot see its leader's braking.
- Continued logs and onsets (``WorldConfig.continue_logs``, ``ExtractionParams.refine_starts``): a leader that
  leaves the camera's view drives on, so its follower's outcome still sees it, and it can still be a cause;
  manoeuvre starts are found to the frame, so a follower reacting 0.3 s after its leader does not seem to act first.

First actions. The reference never tests C's action 0: it has no previous action. But action 0 is what C does
from the moment it is first seen, often the very manoeuvre A answers. Its counterfactual keeps what the record
starts with (``held_action``: the recorded speed and lane at the action's start, held from there).
``first_action=False`` restores the reference's pairs. A's own action 0 is explained too
(``AnalysisConfig.first_action_effects``): its causes are the vehicles whose actions started before A was seen.

Crashed counterfactuals. A pair links only if C's *first* collision (|F_env| > F_lim = 1000 N, the collision
metric's limit) in its counterfactual world — where A follows its record — is with A or comes after t_a + H
(``TwinSweep`` notes the boxes C's box overlaps at that frame; a body outside the World's state counts as someone
else): from a pile-up on, A's changed best action says nothing about C's decision. With gap keeping such crashes
are rare. ``discard_crashed=False`` keeps such pairs, as the reference does.

Two twin forms:
- ``asymmetric`` (the reference, and the default): in the factual world C replays its record; only the
  counterfactual simulates C, so C's simulation error also separates the two worlds.
- ``symmetric``: C is simulated from t_c in both worlds — with its actual actions (k and the later
  ones, switched at their start frames) in the factual world, holding k − 1 in the counterfactual — so only the
  intervention differs, at the price of C's simulation error in the factual world too.

Batching (``TwinSweep``): all affected actions of a scene share ONE World, stepped once per frame from the earliest
t_c: world 0 the recorded world (learning, and the asymmetric factual world), one world per distinct intervention
(counterfactual, and for the symmetric form factual) from its t_c to the last t_a that needs it (a counterfactual
one to the last t_a + H, for its crashes) — an intervention's world does not depend on the affected action — and,
from each affected action's t_a to t_a + H, its candidates: world 0 cloned per candidate, with the twin worlds'
candidates *forked* from them only when A can affect C or C can affect A (until then they are the same simulation;
``TwinSweep``). The profile W is learnt from world 0's candidates (``profiles``) and scores every world.

Bodies: the World's state holds only the affected and the causing agents; every other track alive in the window
is a *replayed* body (``simcars.envs.world.replayed``): kept once for all worlds, it replays its log, pushes the
simulated bodies and counts for their headway and their gap keeping, exactly as a recorded body of the state would
(``tests/analysis/test_twins.py`` checks the equality with a World holding every body; up to the order of summation when
three or more bodies touch one), while the cost per world stays that of the few simulated bodies.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from simcars.envs.world import (
    Action,
    RewardProfile,
    TimedAction,
    first_best,
    rewards,
)
from simcars.replay import ConfigError, Recording

from .config import TWIN_FORMS, AnalysisConfig
from .observed import RecordedTimeline
from .profiles import (
    LearntProfile,
    action_dict,
    action_distance,
    fit_profile,
    outcome_row,
)
from .twin_pairs import AffectedAction, CausingAction, affected_action
from .twin_sweep import TwinSweep

__all__ = ["TWIN_FORMS", "AffectedResult", "PairResult", "run_twin_tests", "twin_tests"]


@dataclass(frozen=True, eq=False)
class PairResult:
    """One twin-world test: cause (agent, action index) → effect (agent, action index) in twin form ``twin``.

    Attributes:
        impact: d_a(factual best, counterfactual best) (NaN when both best speeds are 0).
        cause_crashed: C's first collision (|F_env| > F_lim) in its counterfactual world, where A follows its
            record, came by A's t_a + H and was with someone other than A (module docstring, "Crashed
            counterfactuals").
        linked: ``links_at(threshold, discard_crashed)`` with the analysis's choice of ``discard_crashed``.
        factual_best, counterfactual_best: A's best candidate (Action) in each world; *_index: their indices.
        factual_outcome, counterfactual_outcome: their simulated outcomes (plain dicts).
    """

    cause_id: int
    cause_index: int
    effect_id: int
    effect_index: int
    twin: str
    threshold: float
    impact: float
    linked: bool
    factual_best: Action
    counterfactual_best: Action
    factual_index: int
    counterfactual_index: int
    factual_outcome: dict
    counterfactual_outcome: dict
    cause_crashed: bool = False

    def links_at(self, threshold: float, discard_crashed: bool = True) -> bool:
        """Whether the pair links at λ_a = ``threshold`` (``decide``)."""
        return self.decide(self.impact, self.cause_crashed, threshold, discard_crashed)

    @staticmethod
    def decide(impact: float, cause_crashed: bool, threshold: float, discard_crashed: bool) -> bool:
        """The link rule: impact > λ_a (strict; NaN never links), and C did not crash in its counterfactual world
        unless crashed counterfactuals are kept (``discard_crashed`` False)."""
        return bool(impact > threshold) and not (cause_crashed and discard_crashed)

    def as_dict(self, frame_rate: float = 25.0, first_frame: int = 0) -> dict:
        return {"cause_id": self.cause_id, "cause_action": self.cause_index, "effect_id": self.effect_id,
                "effect_action": self.effect_index, "twin": self.twin, "impact": self.impact,
                "cause_crashed": self.cause_crashed, "linked": self.linked,
                "factual_best": action_dict(self.factual_best, frame_rate, first_frame),
                "counterfactual_best": action_dict(self.counterfactual_best, frame_rate, first_frame),
                "factual_outcome": dict(self.factual_outcome),
                "counterfactual_outcome": dict(self.counterfactual_outcome)}


@dataclass(frozen=True, eq=False)
class AffectedResult:
    """Everything about one affected action: its learnt profile, the tested pairs, the World's bodies (simulated and
    replayed), the number of worlds before candidates (1 recorded + counterfactuals + symmetric factuals) and of
    candidates, and how many candidate world-steps were simulated (``simulated_world_steps``; without forking it
    would be worlds × candidates × horizon)."""

    profile: LearntProfile
    pairs: tuple[PairResult, ...]
    bodies: tuple[int, ...]
    worlds: int
    candidates: int
    simulated_world_steps: int


def _check_config(config) -> None:
    if not isinstance(config, AnalysisConfig):
        raise ConfigError(f"config must be an AnalysisConfig, got {type(config).__name__}")


def run_twin_tests(recording: Recording, affected: Sequence[AffectedAction], config: AnalysisConfig = AnalysisConfig(),
                   *, timeline: RecordedTimeline | None = None, profile: RewardProfile | None = None,
                   body_pool: Sequence[int] | None = None) -> tuple[dict[tuple[int, int], AffectedResult], dict]:
    """Learn the profile of every affected action and run the twin test of each of its causes, all in one
    TwinSweep, as ``config`` (an AnalysisConfig) says. Returns ((agent, index) → AffectedResult, timing
    {"learning", "twin_worlds"} in seconds: the sweep's wall time split by candidate world-steps — world 0's
    candidates count as learning — plus the observed outcomes, the fits and the scoring).

    Args:
        timeline: RecordedTimeline for the observed outcomes (built over the actions when not given).
        profile: use this profile instead of learning one (the learnt-profile report is still computed).
        body_pool: bodies the World may contain (default: every track of the recording).
    """
    _check_config(config)
    twin, threshold, metrics = config.twin, config.threshold, config.metrics
    tic = time.perf_counter()
    if timeline is None:
        timeline = RecordedTimeline(recording, min(a.start_frame for a in affected),
                                    max(a.end_frame for a in affected), body_pool, config.world,
                                    observed_ids=sorted({a.agent_id for a in affected}))
    observed = time.perf_counter()
    sweep = TwinSweep(recording, affected, config, body_pool)
    plans = sweep.run()
    swept = time.perf_counter() - observed
    total_steps = sum(steps for _, steps, _ in plans.values())
    learning_steps = sum(len(plans[a.key][0].candidates) * a.horizon for a in affected)
    learning_share = swept * learning_steps / max(total_steps, 1)
    timing = {"learning": observed - tic + learning_share, "twin_worlds": swept - learning_share}
    rate = recording.meta.frame_rate
    results = {}
    for a in affected:
        plan, steps, crashed = plans[a.key]
        tic = time.perf_counter()
        learnt = fit_profile(plan, timeline.observed(a.agent_id, a.start_frame, a.horizon), a.action,
                             body_id=a.agent_id, action_index=a.index, horizon=a.horizon, frame_rate=rate,
                             metrics=metrics)
        fitted = time.perf_counter()
        best = first_best(rewards(plan.features, learnt.profile if profile is None else profile))
        pairs = []
        count = len(a.causes)
        for n, cause in enumerate(a.causes):
            factual_world = 0 if twin == "asymmetric" else 1 + count + n
            counter_world = 1 + n
            f, c = int(best[factual_world]), int(best[counter_world])
            factual, counter = plan.candidates.action(f), plan.candidates.action(c)
            impact = float(action_distance(factual, counter, rate))
            linked = PairResult.decide(impact, bool(crashed[n]), threshold, config.discard_crashed)
            pairs.append(PairResult(
                cause_id=cause.agent_id, cause_index=cause.index, effect_id=a.agent_id, effect_index=a.index,
                twin=twin, threshold=float(threshold), impact=impact, linked=linked,
                factual_best=factual, counterfactual_best=counter, factual_index=f, counterfactual_index=c,
                factual_outcome=outcome_row(plan.outcome, factual_world, f),
                counterfactual_outcome=outcome_row(plan.outcome, counter_world, c),
                cause_crashed=bool(crashed[n])))
        timing["learning"] += fitted - tic
        timing["twin_worlds"] += time.perf_counter() - fitted
        results[a.key] = AffectedResult(learnt, tuple(pairs), sweep.bodies, plan.features.shape[0],
                                        len(plan.candidates), steps)
    return results, timing


def twin_tests(recording: Recording, affected_id: int, actions: Sequence[TimedAction], index: int,
               causes: Sequence[CausingAction] = (), config: AnalysisConfig = AnalysisConfig(), *,
               timeline: RecordedTimeline | None = None, profile: RewardProfile | None = None,
               body_pool: Sequence[int] | None = None) -> AffectedResult:
    """``run_twin_tests`` of one affected action: action ``index`` of ``affected_id``'s extracted ``actions`` with
    ``causes`` and the horizon cap of ``config`` (arguments as ``run_twin_tests``)."""
    _check_config(config)
    affected = affected_action(recording, affected_id, actions, index, causes,
                               config.horizon_frames(recording.meta.frame_rate))
    results, _ = run_twin_tests(recording, [affected], config, timeline=timeline, profile=profile,
                                body_pool=body_pool)
    return results[affected.key]
