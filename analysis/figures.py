"""Figures of a causal analysis (the SimCARS paper's Fig. 3 and Fig. 4), drawn with matplotlib's Agg backend.

- ``twin_world_figure``: a twin-world test (C, k) → (A, i) at t_a, the start of A's action i: the lanes of the road
  map, the vehicle boxes as recorded at t_a (A magenta, C cyan, the others green, each with its id), and over A's
  horizon H (frames t_a .. t_a + H) A's paths: observed (solid: the recording), planned in the factual world
  (dashed: A's best candidate there) and planned in the counterfactual world (dotted); C's paths the same way
  (thinner) and C's counterfactual box at t_a (hollow, dotted). The caption is the link's explanation; the view is
  the region of the paths (plus ``margin`` m, within the road), in metres, equal aspect.
- ``profile_figure``: the learnt reward profile of an affected action: one bar per metric, its contribution
  w_k·r_k at the best candidate (what the explanation's "prioritises ..." is read from), the weight w_k beneath.
- ``figure_pngs`` / ``save_figures``: both figures of every link as PNG, ``link-C.k-to-A.i.png`` and
  ``profile-A.i.png`` (vehicle id.action index).

The planned paths come from re-simulating just that pair (``twin_paths``) in the worlds of the twin-world test
(``twins``): a World from the recording at t_c (the start of C's action k) with A and C simulated and every other
vehicle replayed; the counterfactual world ``do(C, a_{k−1}, t_c, causing=True)``; the factual world C's record
(asymmetric form; left out from t_a when C follows A in its lane, as the analysis's ``followers_yield``) or
``do(C, a_k, t_c, causing=True)`` with C's later actions (symmetric); at t_a ``do(A, best action of that world,
t_a)`` with the analysis's right of way. matplotlib is imported only when a figure is drawn
(``pip install 'simcars[render]'``).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simcars.envs import box_corners
from simcars.envs.world import METRICS, BodyMode, World, tracks_in_window
from simcars.replay import ConfigError, Recording, SceneError, write_bytes_atomic

from .explain import METRIC_PHRASES
from .profiles import LearntProfile
from .twin_pairs import kept_action, recorded_followers

__all__ = ["AFFECTED_COLOUR", "BACKGROUND_COLOUR", "CAUSE_COLOUR", "LINE_STYLES", "TwinPaths", "figure_pngs",
           "profile_figure", "require_matplotlib", "save_figures", "twin_paths", "twin_world_figure"]

AFFECTED_COLOUR = "#e600e6"       # magenta
CAUSE_COLOUR = "#00c8e6"          # cyan
BACKGROUND_COLOUR = "#3a9a3a"     # green
ROAD_COLOUR = "#d4d4d4"
MARKING_COLOUR = "white"
#: Line style of each world's path.
LINE_STYLES = {"observed": "-", "factual": "--", "counterfactual": ":"}
PATH_WIDTHS = {"observed": 4.5, "factual": 1.8, "counterfactual": 2.4}     # points
PATH_LABELS = {"observed": "observed", "factual": "planned, factual world",
               "counterfactual": "planned, counterfactual world"}
#: Road shown around the paths (m); the view stays within the road's bounds plus ROAD_EDGE (m).
MARGIN = 15.0
ROAD_EDGE = 1.5
#: Smallest height / width of the view (a long, thin view is made taller).
MIN_ASPECT = 0.15
FIGURE_WIDTH = 12.0               # inches
DPI = 150


@dataclass(frozen=True)
class TwinPaths:
    """Where A and C go over A's horizon in each world: ``affected`` and ``cause`` map ``observed``, ``factual`` and
    ``counterfactual`` to (H + 1, 3) box centre x, y (m) and heading (rad) at frames ``start_frame`` (t_a) ..
    t_a + H, NaN where the body is absent."""

    start_frame: int
    affected: dict[str, np.ndarray]
    cause: dict[str, np.ndarray]


def _pair_key(item) -> tuple:
    """(cause id, cause action index, effect id, effect action index) of a Link or a PairResult."""
    return item.cause_id, item.cause_index, item.effect_id, item.effect_index


def _pair_result(analysis, link):
    """The twin-world test (PairResult) of ``analysis`` matching ``link`` (a Link or a PairResult)."""
    key = _pair_key(link)
    for pair in analysis.pairs:
        if _pair_key(pair) == key:
            return pair
    raise SceneError(f"the analysis has no twin-world test of vehicle {key[0]} action {key[1]} -> vehicle {key[2]} "
                     f"action {key[3]}")


def _recorded(recording: Recording, body_id: int, frames: np.ndarray) -> np.ndarray:
    """(F, 3) recorded x, y (m) and heading (rad) of ``body_id`` at ``frames``, NaN outside its life."""
    track = recording.track(body_id)
    rows = frames - track.first_frame
    alive = (rows >= 0) & (rows < len(track))
    state = np.full((len(frames), 3), np.nan)
    state[alive] = np.column_stack([track.position[rows[alive]], track.heading[rows[alive]]])
    return state


def _simulated(world: World) -> np.ndarray:
    """(B, N, 3) x (m), y (m), heading (rad) of every world and body, NaN where a body is absent."""
    state = np.concatenate([world.positions, world.headings[..., None]], axis=-1)
    return np.where((world.modes != BodyMode.ABSENT)[..., None], state, np.nan)


def twin_paths(recording: Recording, analysis, link) -> TwinPaths:
    """Re-simulate the twin worlds of ``link`` (a graph Link or a PairResult of ``analysis``, the SceneAnalysis of
    ``recording``; module docstring). SceneError when the analysis has no such test."""
    pair = _pair_result(analysis, link)
    a, c = pair.effect_id, pair.cause_id
    cause_actions = analysis.graph.actions[c]
    profile = analysis.profiles[(a, pair.effect_index)]
    t_c = int(cause_actions[pair.cause_index].start_frame)
    t_a, horizon = profile.start_frame, profile.horizon
    last = t_a + horizon
    config = analysis.config
    others = [t.id for t in tracks_in_window(recording, t_c, last, config.world.continue_logs) if t.id not in (a, c)]
    world = World.from_recording(recording, t_c, [a, c], last_frame=last, config=config.world,
                                 replayed=others).clone(2)                       # world 0 factual, 1 counterfactual
    if pair.twin == "symmetric":
        later = [(action.start_frame, action.action) for action in cause_actions[pair.cause_index + 1:]]
        world.do(c, cause_actions[pair.cause_index].action, t_c, worlds=[0], causing=True, then=later)
    kept = kept_action(recording, c, cause_actions, pair.cause_index)
    world.do(c, kept.action, t_c, worlds=[1], causing=True)
    while world.frame < t_a:
        world.step()
    if config.followers_yield and recorded_followers(world, a, {c}):
        world.remove(c, worlds=[0])
    world.do(a, pair.factual_best, t_a, worlds=[0], right_of_way=config.affected_right_of_way)
    world.do(a, pair.counterfactual_best, t_a, worlds=[1], right_of_way=config.affected_right_of_way)
    states = [_simulated(world)]
    for _ in range(horizon):
        world.step()
        states.append(_simulated(world))
    simulated = np.stack(states)                                             # (H + 1, 2 worlds, [A, C], 3)
    frames = np.arange(t_a, last + 1)
    affected, cause = ({"observed": _recorded(recording, body, frames), "factual": simulated[:, 0, column],
                        "counterfactual": simulated[:, 1, column]} for column, body in enumerate((a, c)))
    return TwinPaths(t_a, affected, cause)


def _explanation(analysis, pair) -> str:
    """The explanation sentence of ``pair``'s link, or why it is no link."""
    for link, sentence in zip(analysis.graph.links, analysis.explanations):
        if _pair_key(link) == _pair_key(pair):
            return sentence
    return (f"no link: vehicle {pair.cause_id}'s action {pair.cause_index} does not change vehicle "
            f"{pair.effect_id}'s best action beyond λ_a = {pair.threshold:g} (d_a = {pair.impact:.3f})")


def require_matplotlib() -> None:
    """ConfigError telling how to install matplotlib when it is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ConfigError("figures need matplotlib: pip install 'simcars[render]' (or pip install matplotlib)") \
            from None


def _new_figure(width: float, height: float):
    """An empty matplotlib Figure (inches) on the Agg canvas (no display, no pyplot state)."""
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(figure)
    return figure


def _view(points: np.ndarray, road_bounds, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners (m) of the view: ``points`` plus ``margin``, cut to the road (plus ROAD_EDGE) but never
    cutting a point, at least MIN_ASPECT high for its width."""
    inside = points.min(axis=0), points.max(axis=0)
    road_lo, road_hi = np.array(road_bounds[:2]) - ROAD_EDGE, np.array(road_bounds[2:]) + ROAD_EDGE
    lo = np.minimum(inside[0], np.maximum(inside[0] - margin, road_lo))
    hi = np.maximum(inside[1], np.minimum(inside[1] + margin, road_hi))
    grow = max(MIN_ASPECT * (hi[0] - lo[0]) - (hi[1] - lo[1]), 0.0) / 2
    return lo - [0.0, grow], hi + [0.0, grow]


def _draw_road(ax, road_map) -> None:
    """Lane surfaces and markings: dashed between lanes, solid at the road's edges."""
    from matplotlib.patches import Polygon

    for lane in road_map.lanes.values():
        ax.add_patch(Polygon(lane.outline, closed=True, facecolor=ROAD_COLOUR, edgecolor="none", zorder=0))
    for lane in road_map.lanes.values():
        for line, neighbour in ((lane.left_boundary, lane.left_id), (lane.right_boundary, lane.right_id)):
            ax.plot(line[:, 0], line[:, 1], color=MARKING_COLOUR, linewidth=1.0, zorder=1,
                    linestyle="-" if neighbour is None else (0, (6, 5)))


def _draw_box(ax, centre, heading: float, length: float, width: float, colour: str, gid: str, label: str | None,
              **style) -> None:
    """A vehicle box (m, rad) with its id label above it."""
    from matplotlib.patches import Polygon

    corners = box_corners(centre[0], centre[1], math.cos(heading), math.sin(heading), length, width)
    edge = {"facecolor": colour, "edgecolor": "black", "linewidth": 0.6, **style}
    background = gid == "box-background"
    ax.add_patch(Polygon(corners, closed=True, zorder=3 if background else 6, gid=gid, **edge))
    left, right = ax.get_xlim()
    if label is not None and left < corners[:, 0].min() and corners[:, 0].max() < right:
        ax.text(centre[0], corners[:, 1].max() + 0.3, label, ha="center", va="bottom", fontsize=8, zorder=7,
                fontweight="normal" if background else "bold")


def _draw_paths(ax, body: str, track, colour: str, scale: float, worlds: dict[str, np.ndarray]) -> None:
    """One body's path in each world (line widths times ``scale``) and its hollow box at the path's end."""
    for world, line in worlds.items():
        observed = world == "observed"
        ax.plot(line[:, 0], line[:, 1], color=colour, linestyle=LINE_STYLES[world], zorder=4 if observed else 5,
                linewidth=PATH_WIDTHS[world] * scale, alpha=0.45 if observed else 1.0, gid=f"path-{body}-{world}",
                label=f"{'A' if body == 'affected' else 'C'} {PATH_LABELS[world]}")
        present = np.flatnonzero(np.isfinite(line).all(axis=1))
        if len(present):
            x, y, heading = line[present[-1]]
            _draw_box(ax, (x, y), heading, track.length, track.width, "none", f"end-{body}-{world}", None,
                      edgecolor=colour, linewidth=1.3 * scale, linestyle=LINE_STYLES[world])


def twin_world_figure(recording: Recording, analysis, link, *, margin: float = MARGIN):
    """The paper's Fig. 3 for ``link`` (a graph Link or a PairResult of ``analysis``, the SceneAnalysis of
    ``recording``): a matplotlib Figure (module docstring). ``margin``: road shown around the paths (m)."""
    pair = _pair_result(analysis, link)
    paths = twin_paths(recording, analysis, pair)
    t_a, a, c = paths.start_frame, pair.effect_id, pair.cause_id
    points = np.concatenate([p[:, :2] for p in (*paths.affected.values(), *paths.cause.values())])
    lo, hi = _view(points[np.isfinite(points).all(axis=1)], recording.road_map.bounds(), margin)

    axes_width = FIGURE_WIDTH - 1.4
    axes_height = axes_width * (hi[1] - lo[1]) / (hi[0] - lo[0])
    top, bottom = 0.45, 2.0                                       # inches: title; x label, legend and caption
    height = axes_height + top + bottom
    figure = _new_figure(FIGURE_WIDTH, height)
    ax = figure.add_axes((1.0 / FIGURE_WIDTH, bottom / height, axes_width / FIGURE_WIDTH, axes_height / height))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    _draw_road(ax, recording.road_map)

    roles = {a: ("box-affected", AFFECTED_COLOUR, f"A {a}"), c: ("box-cause", CAUSE_COLOUR, f"C {c}")}
    for body in recording.tracks_at(t_a):
        track, row = recording.track(body), recording.track(body).index(t_a)
        gid, colour, label = roles.get(body, ("box-background", BACKGROUND_COLOUR, str(body)))
        _draw_box(ax, track.position[row], track.heading[row], track.length, track.width, colour, gid, label)
    cause = recording.track(c)
    x, y, heading = paths.cause["counterfactual"][0]
    _draw_box(ax, (x, y), heading, cause.length, cause.width, "none", "box-cause-counterfactual", None,
              edgecolor=CAUSE_COLOUR, linewidth=1.4, linestyle=":")
    for role, vehicle, colour, scale, worlds in (("affected", a, AFFECTED_COLOUR, 1.0, paths.affected),
                                                 ("cause", c, CAUSE_COLOUR, 0.7, paths.cause)):
        _draw_paths(ax, role, recording.track(vehicle), colour, scale, worlds)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    rate, first = recording.meta.frame_rate, recording.meta.first_frame
    ax.set_title(f"Twin worlds ({pair.twin}) at t_a = {(t_a - first) / rate:.1f} s: vehicle {c} action "
                 f"{pair.cause_index} → vehicle {a} action {pair.effect_index}, d_a = {pair.impact:.3f}",
                 fontsize=11)
    _legend(figure, ax, a, c, legend_top=(bottom - 0.55) / height)
    figure.text(0.5, 0.12 / height, _explanation(analysis, pair), ha="center", va="bottom", fontsize=11,
                style="italic", wrap=True, gid="caption")
    return figure


def _legend(figure, ax, a: int, c: int, legend_top: float) -> None:
    """Boxes in the first column, A's paths in the second, C's in the third."""
    from matplotlib.patches import Patch

    boxes = [Patch(facecolor=AFFECTED_COLOUR, edgecolor="black", label=f"A: vehicle {a} (affected) at t_a"),
             Patch(facecolor=CAUSE_COLOUR, edgecolor="black", label=f"C: vehicle {c} (causing) at t_a"),
             Patch(facecolor="none", edgecolor=CAUSE_COLOUR, linestyle=":", label="C at t_a, counterfactual world"),
             Patch(facecolor="none", edgecolor="black", label="hollow: at t_a + H, edge as its world's path"),
             Patch(facecolor=BACKGROUND_COLOUR, edgecolor="black", label="other vehicles")]
    lines, _ = ax.get_legend_handles_labels()
    blank = Patch(visible=False, label=" ")
    handles = [*boxes, *lines[:3], blank, blank, *lines[3:], blank, blank]
    figure.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, legend_top), ncol=3, fontsize=9,
                  frameon=False)


def profile_figure(profile: LearntProfile, *, frame_rate: float = 25.0):
    """The paper's Fig. 4: the learnt reward profile of an affected action as a bar chart (module docstring);
    ``frame_rate`` (Hz) turns the best candidate's goal frames into seconds."""
    contributions = np.array([profile.contributions[m] for m in METRICS])
    dominant = profile.dominant_metric
    figure = _new_figure(7.0, 4.2)
    ax = figure.add_axes((0.12, 0.2, 0.84, 0.66))
    colours = [AFFECTED_COLOUR if m == dominant else "#9a9a9a" for m in METRICS]
    bars = ax.bar(range(len(METRICS)), contributions, color=colours, edgecolor="black", linewidth=0.6)
    ax.bar_label(bars, labels=[f"{v:.3g}" for v in contributions], padding=2, fontsize=8)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ticks = [f"{m.replace('_', ' ')}\nw = {w:.3g}" + (" (dropped)" if m in profile.dropped else "")
             for m, w in zip(METRICS, profile.profile.weights)]
    ax.set_xticks(range(len(METRICS)), ticks, fontsize=9)
    ax.set_ylabel("contribution w·r at the best candidate")
    ax.margins(y=0.18)
    best = profile.best_action
    ax.set_title(f"Reward profile of vehicle {profile.body_id}, action {profile.action_index} "
                 f"(bias {profile.profile.bias:.3g})", fontsize=11)
    reason = (f"dominant: {dominant} ({METRIC_PHRASES[dominant]})" if dominant is not None
              else "no metric contributes positively")
    offset = (float(best.speed_frame) - profile.start_frame) / frame_rate
    figure.text(0.5, 0.03, f"best candidate: speed goal {float(best.speed):g} m/s at t_a + {offset:g} s, lane "
                f"{best.lane}; {reason}", ha="center", fontsize=9)
    return figure


def _png(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()


def figure_pngs(recording: Recording, analysis) -> dict[str, bytes]:
    """File name → PNG bytes of both figures of every link of ``analysis`` (the SceneAnalysis of ``recording``):
    ``link-C.k-to-A.i.png`` (twin worlds) and ``profile-A.i.png`` (once per affected action)."""
    pngs = {}
    for link in analysis.graph.links:
        cause, effect = f"{link.cause_id}.{link.cause_index}", f"{link.effect_id}.{link.effect_index}"
        pngs[f"link-{cause}-to-{effect}.png"] = _png(twin_world_figure(recording, analysis, link))
        profile = f"profile-{effect}.png"
        if profile not in pngs:
            pngs[profile] = _png(profile_figure(analysis.profiles[(link.effect_id, link.effect_index)],
                                                frame_rate=recording.meta.frame_rate))
    return pngs


def save_figures(recording: Recording, analysis, out_dir) -> list[Path]:
    """Write ``figure_pngs`` into ``out_dir`` (created if needed), each file atomically; the paths written."""
    paths = []
    for name, png in figure_pngs(recording, analysis).items():
        path = Path(out_dir) / name
        write_bytes_atomic(path, png)
        paths.append(path)
    return paths
