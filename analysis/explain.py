"""Explanations: one English sentence per causal link, from the two actions, the affected agent's reward profile and
its best actions in the twin worlds.

    "vehicle 12 braking at 31.2 s caused vehicle 15 to slow to 20 m/s, as vehicle 15 prioritises keeping its headway;
     had vehicle 12 not braked, vehicle 15 would have aimed for 25 m/s instead of 20 m/s"

- The cause's verb compares its action k with its previous action k − 1: a lower speed goal → "braking", a higher one
  → "accelerating" (changes below ``SPEED_TOLERANCE`` m/s count as none), a lane goal that is the previous lane's
  left / right neighbour → "changing lane left / right" (another lane, e.g. a successor lanelet → "moving to lane
  L"), nothing → "keeping speed"; an action 0 (no previous action in the record) → "heading for v m/s". Its time
  is the start of action k in seconds since the recording start.
- The effect compares the affected action i with i − 1 the same way: "to slow to v m/s", "to speed up to v m/s",
  "to keep v m/s", "to change lane left / right" (joined with "and").
- The reason is the affected agent's dominant metric: the largest positive contribution w_k·r_k of its learnt profile
  at its best candidate (``LearntProfile.dominant_metric``): headway → "keeping its headway", collision → "safety",
  fast → "speed", slow → "driving slowly", lane change → "its lane choice". Without a positive contribution the
  sentence says so.
- The counterfactual, when the link carries the two best actions: "had vehicle C not <done what it did>, vehicle A
  would have aimed for <its best action in the counterfactual world> instead of <its best in the factual world>"
  (speed goals, with the lane when the two lanes differ). The cause always precedes the effect (its action starts
  before the affected one), as in the SCM, where C's intervention is upstream of A's planning.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from simcars.envs.world import TimedAction
from simcars.replay import RoadMap

from .graph import CausalGraph, Link
from .profiles import LearntProfile

__all__ = ["METRIC_PHRASES", "explain_link", "explain_graph", "describe_change"]

#: Speed-goal changes (m/s) below this count as keeping speed.
SPEED_TOLERANCE = 0.5
#: Reward metric → what an agent that weights it "prioritises".
METRIC_PHRASES = {"headway": "keeping its headway", "collision": "safety", "fast": "speed", "slow": "driving slowly",
                  "lane_change": "its lane choice"}


def _speed(value: float) -> str:
    return f"{round(float(value), 1):g} m/s"


def _lane_move(previous: TimedAction, current: TimedAction, road_map: RoadMap | None) -> str | None:
    """'left' / 'right' / 'to lane L' for a lane-goal change, None without one."""
    if current.lane == previous.lane:
        return None
    if road_map is not None and previous.lane in road_map:
        lane = road_map.lane(previous.lane)
        if lane.left_id == current.lane:
            return "left"
        if lane.right_id == current.lane:
            return "right"
    return f"to lane {current.lane}"


def describe_change(previous: TimedAction | None, current: TimedAction, road_map: RoadMap | None = None) -> dict:
    """What changed from ``previous`` to ``current``: {"speed": "down" | "up" | "same" | "first" (no previous),
    "lane": "left" | "right" | "to lane L" | None, "value": current speed goal}."""
    if previous is None:
        return {"speed": "first", "lane": None, "value": float(current.speed)}
    delta = current.speed - previous.speed
    speed = "down" if delta <= -SPEED_TOLERANCE else "up" if delta >= SPEED_TOLERANCE else "same"
    return {"speed": speed, "lane": _lane_move(previous, current, road_map), "value": float(current.speed)}


#: How a cause's action is said, as "vehicle C braking caused ..." (``doing``) and as "had vehicle C not braked"
#: (``done``): its first goal, speed down, speed up, lane change, move to a lane, and nothing of these.
_CAUSE_WORDS = {
    "doing": ("heading for {}", "braking", "accelerating", "changing lane {}", "moving {}", "keeping speed"),
    "done": ("headed for {}", "braked", "accelerated", "changed lane {}", "moved {}", "kept its speed"),
}


def _cause_phrase(change: dict, form: str) -> str:
    """What the cause did (``describe_change``'s ``change``) in the words of ``form`` (``_CAUSE_WORDS``)."""
    first, down, up, change_lane, move, nothing = _CAUSE_WORDS[form]
    if change["speed"] == "first":
        return first.format(_speed(change["value"]))
    parts = {"down": [down], "up": [up]}.get(change["speed"], [])
    lane = change["lane"]
    if lane in ("left", "right"):
        parts.append(change_lane.format(lane))
    elif lane is not None:
        parts.append(move.format(lane))
    return " and ".join(parts) if parts else nothing


def _aim(action, other, frame_rate: float, first_frame: int) -> str:
    """A best action as a goal: its speed, with the goal's time when the speeds agree and its lane when the lanes
    differ from ``other``'s."""
    text = _speed(action.speed)
    if float(action.speed) == float(other.speed) and float(action.speed_frame) != float(other.speed_frame):
        text += f" by {(float(action.speed_frame) - first_frame) / frame_rate:.1f} s"
    if action.lane is not None and other.lane is not None and int(action.lane) != int(other.lane):
        text += f" in lane {int(action.lane)}"
    return text


def _effect_phrase(change: dict) -> str:
    parts = []
    lane = change["lane"]
    if lane in ("left", "right"):
        parts.append(f"change lane {lane}")
    elif lane is not None:
        parts.append(f"move {lane}")
    value = _speed(change["value"])
    if change["speed"] == "down":
        parts.append(f"slow to {value}")
    elif change["speed"] == "up":
        parts.append(f"speed up to {value}")
    elif not parts:
        parts.append(f"keep {value}")
    return " and ".join(parts)


def explain_link(cause_id: int, cause_actions: Sequence[TimedAction], cause_index: int, effect_id: int,
                 effect_actions: Sequence[TimedAction], effect_index: int, profile: LearntProfile | None = None, *,
                 road_map: RoadMap | None = None, frame_rate: float = 25.0, first_frame: int = 0,
                 factual_best=None, counterfactual_best=None) -> str:
    """The sentence for the link (cause_id, cause_index) → (effect_id, effect_index) (module docstring); times in
    seconds since ``first_frame`` (the recording's first frame number); ``factual_best`` and
    ``counterfactual_best`` (Actions) give the counterfactual clause."""
    cause = cause_actions[cause_index]
    cause_change = describe_change(cause_actions[cause_index - 1] if cause_index > 0 else None, cause, road_map)
    effect = effect_actions[effect_index]
    effect_change = describe_change(effect_actions[effect_index - 1] if effect_index > 0 else None, effect, road_map)
    seconds = (cause.start_frame - first_frame) / frame_rate
    sentence = (f"vehicle {cause_id} {_cause_phrase(cause_change, 'doing')} at {seconds:.1f} s caused vehicle "
                f"{effect_id} to {_effect_phrase(effect_change)}")
    metric = profile.dominant_metric if profile is not None else None
    if metric is not None:
        sentence += f", as vehicle {effect_id} prioritises {METRIC_PHRASES[metric]}"
    elif profile is not None:
        sentence += f", although no metric of vehicle {effect_id}'s learnt profile rewards its choice"
    if factual_best is not None and counterfactual_best is not None:
        clock = (frame_rate, first_frame)
        sentence += (f"; had vehicle {cause_id} not {_cause_phrase(cause_change, 'done')}, vehicle {effect_id} "
                     f"would have aimed for {_aim(counterfactual_best, factual_best, *clock)} instead of "
                     f"{_aim(factual_best, counterfactual_best, *clock)}")
    return sentence


def explain_graph(graph: CausalGraph, profiles: Mapping[tuple[int, int], LearntProfile] | None = None, *,
                  road_map: RoadMap | None = None) -> list[str]:
    """One sentence per link of ``graph`` (in its link order); ``profiles`` maps (agent id, action index) to the
    learnt profile of that affected action. Links without action indices (read from a published JSON) get a plain
    agent-level sentence."""
    profiles = profiles or {}
    sentences = []
    for link in graph.links:
        sentences.append(_explain(link, graph, profiles, road_map))
    return sentences


def _explain(link: Link, graph: CausalGraph, profiles, road_map) -> str:
    if link.cause_index is None or link.effect_index is None or link.cause_id not in graph.actions \
            or link.effect_id not in graph.actions:
        return f"vehicle {link.cause_id} caused an action of vehicle {link.effect_id}"
    return explain_link(link.cause_id, graph.actions[link.cause_id], link.cause_index, link.effect_id,
                        graph.actions[link.effect_id], link.effect_index,
                        profiles.get((link.effect_id, link.effect_index)), road_map=road_map,
                        frame_rate=graph.frame_rate, first_frame=graph.first_frame, factual_best=link.factual_best,
                        counterfactual_best=link.counterfactual_best)
