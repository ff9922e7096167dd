"""Top-down rendering of an environment's World: lanes from the road map, oriented vehicle boxes coloured by role,
track ids.

``rgb_array`` needs no display: frames are drawn on an off-screen pygame Surface (pygame-ce / pygame, when
installed) or, without pygame, rasterised with numpy (same picture without the id labels). ``human`` opens a
pygame window (with ``SDL_VIDEODRIVER=dummy`` it runs headless too).

Views (``render_scale`` px/m, when given, replaces the scale of each):

- centred on a vehicle (``render_follow="ego"``: the Gymnasium ego / the first live agent, or a track id): 4 px/m.
- the whole map (``render_follow=None``), fitted: 95 % of the frame, centred on the map; ``bounds`` (m) fits that
  region instead (e.g. where the vehicles drive).
- the whole map, lane-aligned crop, for a strip (a highD road; no ``bounds``): a map whose length along the road is
  more than ``STRIP_RATIO`` times its width across it times the frame's width / height. "Along" is the lanes'
  length-weighted mean direction (modulo 180°, drawn rightwards); the road's width across the lanes fills
  ``ROAD_SHARE`` of the frame height (at most ``MAX_STRIP_SCALE`` px/m), and the frame (width / scale m of road) is
  centred along the road on the span of the live agents (the map's middle when none is live), kept within the
  map's length plus the fit's 2.5 % margin at either end.

Every view has a scale bar at its bottom left: the longest 1, 2 or 5 × 10^k m that spans at most a fifth of the
frame's width, labelled (e.g. "20 m") when pygame is there. Screen y points down; the recording's y points up.

Colours: live controlled agent green, live replayed agent blue, simulated background orange, recorded background
and agents not (yet / any more) live grey.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from .world import INT, REAL

if TYPE_CHECKING:
    import pygame

__all__ = ["ROLE_COLOURS", "SCALE_BAR", "Renderer", "box_corners", "scale_bar_length"]

BACKGROUND = (34, 40, 49)
ROAD = (88, 92, 98)
MARKING = (215, 215, 215)
TEXT = (255, 255, 255)
SCALE_BAR = (250, 250, 250)
#: role (``SimCARSParallelEnv.roles``) → RGB.
ROLE_COLOURS = {0: (165, 165, 165), 1: (240, 160, 40), 2: (60, 200, 90), 3: (80, 160, 240), 4: (120, 120, 120)}
LIVE_ROLES = (2, 3)
FOLLOW_SCALE = 4.0          # px/m
FIT_SHARE = 0.95            # share of the frame the fitted map fills
STRIP_RATIO = 2.0           # a map is a strip when length / width > STRIP_RATIO × frame width / height
ROAD_SHARE = 0.6            # share of the frame height the strip's width across the road fills
MAX_STRIP_SCALE = 10.0      # px/m
MIN_BOX_PX = 2.0
LABEL_SCALE = 3.0           # px/m from which every body is labelled (below: live agents only)
BAR_SHARE = 0.2             # longest scale bar, share of the frame width
BAR_MARGIN = 10             # px from the frame's left and bottom edges to the bar
BAR_THICKNESS = 3           # px
BAR_TICK = 8                # px, height of the bar's end ticks

_PX, _PY, _COS, _SIN = (REAL[k] for k in ("px", "py", "cos_h", "sin_h"))
_PRESENT = INT["present"]


def _pygame() -> ModuleType | None:
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        return None
    return pygame


@dataclass(frozen=True, eq=False)
class _View:
    """Recording frame (m) → screen (px): ``origin`` (m) lands on pixel ``offset`` (u, v); ``axes`` rows are the
    unit vectors (recording frame) drawn rightwards and upwards; ``scale`` px/m."""

    origin: np.ndarray
    axes: np.ndarray
    scale: float
    offset: tuple[float, float]

    def screen(self, points: np.ndarray) -> np.ndarray:
        """(K, 2) pixels (u right, v down) of (K, 2) points (m)."""
        local = (np.asarray(points, dtype=float) - self.origin) @ self.axes.T
        return np.column_stack([self.offset[0] + local[:, 0] * self.scale, self.offset[1] - local[:, 1] * self.scale])


@dataclass(frozen=True, eq=False)
class _Strip:
    """The lane-aligned crop of a strip map (module docstring): ``axes`` rows are the unit vectors along and
    across the road (recording frame), ``along`` the road's extent along it (m, m), ``across`` its middle across it
    (m); ``scale`` px/m."""

    axes: np.ndarray
    along: tuple[float, float]
    across: float
    scale: float

    def view(self, targets: np.ndarray, width: int, height: int) -> _View:
        """The view of a ``width`` × ``height`` px frame centred along the road on the span of ``targets`` ((K, 2)
        positions, m; the road's middle for K = 0), kept within the road's extent plus the fit's margin."""
        lo, hi = self.along
        along = targets @ self.axes[0] if len(targets) else np.array([(lo + hi) / 2])
        half = width / 2 / self.scale
        margin = (1 - FIT_SHARE) / 2 * width / self.scale
        if hi - lo + 2 * margin > 2 * half:
            centre = min(max((along.min() + along.max()) / 2, lo - margin + half), hi + margin - half)
        else:
            centre = (lo + hi) / 2
        return _View(np.array([centre, self.across]) @ self.axes, self.axes, self.scale, (width / 2, height / 2))


def _road_axes(centres: list[np.ndarray]) -> np.ndarray:
    """(2, 2) rows: the unit vector along the road, the lanes' centre lines' length-weighted mean direction modulo
    180° (doubled-angle mean; pointing rightwards, x ≥ 0), and its left normal."""
    steps = np.concatenate([np.diff(centre, axis=0) for centre in centres])
    lengths, angles = np.hypot(steps[:, 0], steps[:, 1]), np.arctan2(steps[:, 1], steps[:, 0])
    theta = 0.5 * np.arctan2((lengths * np.sin(2 * angles)).sum(), (lengths * np.cos(2 * angles)).sum())
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s], [-s, c]])


def scale_bar_length(scale: float, width: int) -> float:
    """The scale bar's length (m): the longest 1, 2 or 5 × 10^k m spanning at most ``BAR_SHARE`` of a ``width`` px
    frame at ``scale`` px/m."""
    limit = BAR_SHARE * width / scale
    power = 10.0 ** math.floor(math.log10(limit) + 1e-9)
    return max(m * power for m in (1.0, 2.0, 5.0) if m * power <= limit * (1 + 1e-9))


class Renderer:
    """Draws frames of one road map (module docstring); ``bounds`` (x_min, y_min, x_max, y_max) in m is the region
    of the whole-map view (default: the map's bounds; given, it is always fitted); ``strip`` is the map's
    lane-aligned crop, None where the whole-map view is fitted."""

    def __init__(self, road_map, config, human: bool = False, fps: float = 5.0, use_pygame: bool | None = None,
                 bounds: tuple[float, float, float, float] | None = None):
        self.road_map = road_map
        self.width, self.height = config.render_size
        self.scale_option = config.render_scale
        self.human = human
        self.fps = fps
        self.pygame = _pygame() if use_pygame in (None, True) else None
        if human and self.pygame is None:
            from simcars.replay import ConfigError

            raise ConfigError("render_mode='human' needs pygame (pip install pygame-ce)")
        lanes = list(road_map.lanes.values())
        self._lanes = [(np.asarray(lane.outline), np.asarray(lane.left_boundary), np.asarray(lane.right_boundary))
                       for lane in lanes]
        centres = [np.asarray(lane.centre) for lane in lanes]
        self.strip = None if bounds is not None or not lanes else self._strip_of(centres)
        if bounds is not None:
            xmin, ymin, xmax, ymax = bounds
        elif len(road_map):
            xmin, ymin, xmax, ymax = road_map.bounds()
        else:
            xmin, ymin, xmax, ymax = -50.0, -50.0, 50.0, 50.0
        fit = FIT_SHARE * min(self.width / max(xmax - xmin, 1.0), self.height / max(ymax - ymin, 1.0))
        self._map_view = _View(np.array([(xmin + xmax) / 2, (ymin + ymax) / 2]), np.eye(2), self.scale_option or fit,
                               (self.width / 2, self.height / 2))
        self._static: _PygameCanvas | _NumpyCanvas | None = None
        self._window: tuple[pygame.Surface, pygame.time.Clock] | None = None     # screen and clock (human mode)
        self._font = None

    def _strip_of(self, centres: list[np.ndarray]) -> _Strip | None:
        """The lane-aligned crop (module docstring) if the map is a strip, else None (the fitted view)."""
        axes = _road_axes(centres)
        local = np.concatenate([outline for outline, _, _ in self._lanes]) @ axes.T
        (a0, c0), (a1, c1) = local.min(axis=0), local.max(axis=0)
        across = max(c1 - c0, 1.0)
        if a1 - a0 <= STRIP_RATIO * self.width / self.height * across:
            return None
        scale = self.scale_option or min(ROAD_SHARE * self.height / across, MAX_STRIP_SCALE)
        return _Strip(axes, (float(a0), float(a1)), float(c0 + c1) / 2, float(scale))

    def __getstate__(self) -> dict:
        """Pickled (and deep-copied) without its pygame objects (the module, the cached map canvas, the font, the
        window): a copy draws afresh, and in human mode opens a window of its own."""
        state = dict(self.__dict__)
        state.update(pygame=self.pygame is not None, _static=None, _window=None, _font=None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, pygame=_pygame() if state["pygame"] else None)

    # ----------------------------------------------------------------------------------------------- drawing

    def draw(self, world, roles: np.ndarray, follow: int | None = None) -> np.ndarray:
        """(H, W, 3) uint8 frame of world 0; shown in the window too in human mode."""
        r = world.state.real[:, 0]
        present = world.state.ints[_PRESENT, 0] == 1
        positions = np.column_stack([r[_PX], r[_PY]])
        if follow is not None:
            view = _View(positions[world.column(follow)], np.eye(2), self.scale_option or FOLLOW_SCALE,
                         (self.width / 2, self.height / 2))
        elif self.strip is not None:
            view = self.strip.view(positions[present & np.isin(roles, LIVE_ROLES)], self.width, self.height)
        else:
            view = self._map_view
        canvas = self._canvas(view, static=view is self._map_view)
        length, width, scale = world.params.length, world.params.width, view.scale
        present &= self._on_screen(view.screen(positions), float(np.max(length, initial=0.0)) * scale)
        for n in np.nonzero(present)[0]:
            corners = box_corners(r[_PX, n], r[_PY, n], r[_COS, n], r[_SIN, n], max(length[n], MIN_BOX_PX / scale),
                                  max(width[n], MIN_BOX_PX / scale))
            canvas.polygon(view.screen(corners), ROLE_COLOURS.get(int(roles[n]), (255, 0, 255)))
        for n in np.nonzero(present)[0]:
            if scale >= LABEL_SCALE or roles[n] in LIVE_ROLES:
                x, y = view.screen(positions[n:n + 1])[0]
                canvas.text(str(int(world.body_ids[n])), x + 3, y - 12)
        self._scale_bar(canvas, scale)
        image = canvas.array()
        if self.human:
            self._show(canvas)
        return image

    def _crosses_frame(self, pixels: np.ndarray) -> bool:
        """Whether the bounding box of ``pixels`` (K, 2) — of a polygon's vertices, so of the polygon — meets the
        frame."""
        (u_lo, v_lo), (u_hi, v_hi) = pixels.min(axis=0), pixels.max(axis=0)
        return bool(u_hi >= 0 and u_lo <= self.width and v_hi >= 0 and v_lo <= self.height)

    def _on_screen(self, pixels: np.ndarray, margin: float) -> np.ndarray:
        """(K,) whether each of ``pixels`` (K, 2) lies on the frame or within ``margin`` px of it."""
        u, v = pixels[:, 0], pixels[:, 1]
        return (u >= -margin) & (u <= self.width + margin) & (v >= -margin) & (v <= self.height + margin)

    def _canvas(self, view: _View, static: bool):
        """A canvas with the lanes in ``view``; ``static``: the whole-map view's, drawn once and copied."""
        if static and self._static is not None:
            return self._static.copy()
        canvas = _PygameCanvas(self.pygame, self.width, self.height, self._get_font()) if self.pygame else \
            _NumpyCanvas(self.width, self.height)
        canvas.fill(BACKGROUND)
        outlines = [(view.screen(outline), left, right) for outline, left, right in self._lanes]
        if not static:
            outlines = [lane for lane in outlines if self._crosses_frame(lane[0])]
        for outline, _, _ in outlines:
            canvas.polygon(outline, ROAD)
        for _, left, right in outlines:
            for line in (left, right):
                canvas.lines(view.screen(line), MARKING)
        if static:
            self._static = canvas
            return canvas.copy()
        return canvas

    def scale_bar_box(self, scale: float) -> tuple[int, int, int, int]:
        """(u0, v0, u1, v1) pixels of the scale bar (without its end ticks) at ``scale`` px/m."""
        u0, v1 = BAR_MARGIN, self.height - BAR_MARGIN
        return u0, v1 - BAR_THICKNESS, u0 + round(scale_bar_length(scale, self.width) * scale), v1

    def _scale_bar(self, canvas, scale: float) -> None:
        """The scale bar (module docstring): a bar with end ticks, its length written right of it."""
        u0, v0, u1, v1 = self.scale_bar_box(scale)
        for box in ((u0, v0, u1, v1), (u0, v1 - BAR_TICK, u0 + 2, v1), (u1 - 2, v1 - BAR_TICK, u1, v1)):
            a, b, c, d = box
            canvas.polygon(np.array([[a, b], [c, b], [c, d], [a, d]], dtype=float), SCALE_BAR)
        canvas.text(f"{scale_bar_length(scale, self.width):g} m", u1 + 5, v1 - 10)

    def _get_font(self):
        if self.pygame is None:
            return None
        if self._font is None:
            self.pygame.font.init()
            self._font = self.pygame.font.Font(None, 14)
        return self._font

    def _show(self, canvas) -> None:
        pygame = self.pygame
        assert pygame is not None               # human mode, which needs pygame (``__init__``)
        if self._window is None:
            pygame.display.init()
            pygame.display.set_caption("SimCARS")
            self._window = pygame.display.set_mode((self.width, self.height)), pygame.time.Clock()
        screen, clock = self._window
        pygame.event.pump()
        screen.blit(canvas.surface, (0, 0))
        pygame.display.flip()
        clock.tick(self.fps)

    def close(self) -> None:
        if self._window is not None:
            assert self.pygame is not None      # a window opens in human mode only
            self.pygame.display.quit()
            self._window = None


def box_corners(x, y, c, s, length, width) -> np.ndarray:
    """(4, 2) corners (m) of a box centred at (x, y) (m) with heading cosine and sine (c, s), ``length`` along and
    ``width`` across the heading (m)."""
    hl, hw = length / 2, width / 2
    local = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    return np.column_stack([x + local[:, 0] * c - local[:, 1] * s, y + local[:, 0] * s + local[:, 1] * c])


class _PygameCanvas:
    def __init__(self, pygame, width, height, font, surface=None):
        self.pygame, self.font = pygame, font
        self.surface = surface if surface is not None else pygame.Surface((width, height))

    def copy(self):
        return _PygameCanvas(self.pygame, 0, 0, self.font, self.surface.copy())

    def fill(self, colour):
        self.surface.fill(colour)

    def polygon(self, points, colour):
        if len(points) >= 3 and np.isfinite(points).all():
            self.pygame.draw.polygon(self.surface, colour, points.tolist())

    def lines(self, points, colour):
        if len(points) >= 2 and np.isfinite(points).all():
            self.pygame.draw.lines(self.surface, colour, False, points.tolist(), 1)

    def text(self, label, x, y):
        if self.font is not None and np.isfinite([x, y]).all():
            self.surface.blit(self.font.render(label, True, TEXT), (int(x), int(y)))

    def array(self) -> np.ndarray:
        return np.ascontiguousarray(self.pygame.surfarray.array3d(self.surface).transpose(1, 0, 2)).astype(np.uint8)


class _NumpyCanvas:
    """Even-odd polygon fill and dotted polylines on an (H, W, 3) array; no text."""

    def __init__(self, width, height, image=None):
        self.image = image if image is not None else np.zeros((height, width, 3), dtype=np.uint8)

    def copy(self):
        return _NumpyCanvas(0, 0, self.image.copy())

    def fill(self, colour):
        self.image[:] = colour

    def polygon(self, points, colour):
        """Fills the pixels whose centres lie inside ``points`` ((K, 2) px), row by row: inside where an odd number
        of the edges crossing the row cross it left of the centre."""
        height, width = self.image.shape[:2]
        if len(points) < 3 or not np.isfinite(points).all():
            return
        u0, v0 = np.floor(points.min(axis=0)).astype(int)
        u1, v1 = np.ceil(points.max(axis=0)).astype(int)
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, width - 1), min(v1, height - 1)
        if u1 < u0 or v1 < v0:
            return
        qy = np.arange(v0, v1 + 1) + 0.5                              # row centres
        a, b = points, np.roll(points, -1, axis=0)
        rows, edges = np.nonzero((a[:, 1] > qy[:, None]) != (b[:, 1] > qy[:, None]))
        pa, pb = a[edges], b[edges]
        x_cross = pa[:, 0] + (qy[rows] - pa[:, 1]) * (pb[:, 0] - pa[:, 0]) / (pb[:, 1] - pa[:, 1])
        columns = u1 - u0 + 1
        first = np.clip(np.floor(x_cross - 0.5).astype(int) + 1 - u0, 0, columns)   # first centre right of it
        toggles = np.zeros((len(qy), columns + 1), dtype=np.int32)
        np.add.at(toggles, (rows, first), 1)
        inside = np.cumsum(toggles[:, :columns], axis=1) % 2 == 1
        self.image[v0:v1 + 1, u0:u1 + 1][inside] = colour

    def lines(self, points, colour):
        height, width = self.image.shape[:2]
        if len(points) < 2 or not np.isfinite(points).all():
            return
        for a, b in zip(points[:-1], points[1:]):
            count = int(np.hypot(*(b - a)) * 2) + 2
            t = np.linspace(0.0, 1.0, count)[:, None]
            dots = np.floor(a + t * (b - a)).astype(int)
            keep = (dots[:, 0] >= 0) & (dots[:, 0] < width) & (dots[:, 1] >= 0) & (dots[:, 1] < height)
            self.image[dots[keep, 1], dots[keep, 0]] = colour

    def text(self, label, x, y):
        pass

    def array(self) -> np.ndarray:
        return self.image.copy()
