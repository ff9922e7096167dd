"""Top-down rendering of an environment's World: lanes from the road map, oriented vehicle boxes coloured by role,
track ids.

``rgb_array`` needs no display: frames are drawn on an off-screen pygame Surface (pygame-ce / pygame, when
installed) or, without pygame, rasterised with numpy (same picture without the id labels). ``human`` opens a
pygame window (with ``SDL_VIDEODRIVER=dummy`` it runs headless too).

View: the whole map (``render_follow=None``; scale fitted unless ``render_scale`` px/m is given; ``bounds`` fits
another region instead, e.g. where the vehicles drive) or centred on a vehicle (``"ego"``: the Gymnasium ego / the
first live agent, or a track id; ``render_scale`` default 4 px/m).
Screen y points down; the recording's y points up.

Colours: live controlled agent green, live replayed agent blue, simulated background orange, recorded background
and agents not (yet / any more) live grey.
"""

from __future__ import annotations

import os
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from .world import INT, REAL

if TYPE_CHECKING:
    import pygame

__all__ = ["ROLE_COLOURS", "Renderer", "box_corners"]

BACKGROUND = (34, 40, 49)
ROAD = (88, 92, 98)
MARKING = (215, 215, 215)
TEXT = (255, 255, 255)
#: role (``SimCARSParallelEnv.roles``) → RGB.
ROLE_COLOURS = {0: (165, 165, 165), 1: (240, 160, 40), 2: (60, 200, 90), 3: (80, 160, 240), 4: (120, 120, 120)}
FOLLOW_SCALE = 4.0          # px/m
MIN_BOX_PX = 2.0
LABEL_SCALE = 3.0           # px/m from which every body is labelled (below: live agents only)

_PX, _PY, _COS, _SIN = (REAL[k] for k in ("px", "py", "cos_h", "sin_h"))
_PRESENT = INT["present"]


def _pygame() -> ModuleType | None:
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        return None
    return pygame


class Renderer:
    """Draws frames of one road map (module docstring); ``bounds`` (x_min, y_min, x_max, y_max) in m is the region
    of the whole-map view (default: the map's bounds)."""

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
        self._lanes = [(np.asarray(lane.outline), np.asarray(lane.left_boundary), np.asarray(lane.right_boundary))
                       for lane in road_map.lanes.values()]
        if bounds is not None:
            xmin, ymin, xmax, ymax = bounds
        elif len(road_map):
            xmin, ymin, xmax, ymax = road_map.bounds()
        else:
            xmin, ymin, xmax, ymax = -50.0, -50.0, 50.0, 50.0
        self._map_centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
        fit = 0.95 * min(self.width / max(xmax - xmin, 1.0), self.height / max(ymax - ymin, 1.0))
        self._map_scale = self.scale_option or fit
        self._static: _PygameCanvas | _NumpyCanvas | None = None
        self._window: tuple[pygame.Surface, pygame.time.Clock] | None = None     # screen and clock (human mode)
        self._font = None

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
        if follow is not None:
            column = world.column(follow)
            centre = np.array([r[_PX, column], r[_PY, column]])
            scale = self.scale_option or FOLLOW_SCALE
        else:
            centre, scale = self._map_centre, self._map_scale
        canvas = self._canvas(centre, scale, static=follow is None)
        length, width = world.params.length, world.params.width
        for n in np.nonzero(present)[0]:
            corners = box_corners(r[_PX, n], r[_PY, n], r[_COS, n], r[_SIN, n], max(length[n], MIN_BOX_PX / scale),
                                  max(width[n], MIN_BOX_PX / scale))
            canvas.polygon(self._screen_points(corners, centre, scale), ROLE_COLOURS.get(int(roles[n]), (255, 0, 255)))
        for n in np.nonzero(present)[0]:
            if scale >= LABEL_SCALE or roles[n] in (2, 3):
                x, y = self._screen_points(np.array([[r[_PX, n], r[_PY, n]]]), centre, scale)[0]
                canvas.text(str(int(world.body_ids[n])), x + 3, y - 12)
        image = canvas.array()
        if self.human:
            self._show(canvas)
        return image

    def _screen_points(self, points: np.ndarray, centre: np.ndarray, scale: float) -> np.ndarray:
        u = (points[:, 0] - centre[0]) * scale + self.width / 2
        v = self.height / 2 - (points[:, 1] - centre[1]) * scale
        return np.column_stack([u, v])

    def _canvas(self, centre, scale, static: bool):
        if static and self._static is not None:
            return self._static.copy()
        canvas = _PygameCanvas(self.pygame, self.width, self.height, self._get_font()) if self.pygame else \
            _NumpyCanvas(self.width, self.height)
        canvas.fill(BACKGROUND)
        for outline, _, _ in self._lanes:
            canvas.polygon(self._screen_points(outline, centre, scale), ROAD)
        for _, left, right in self._lanes:
            for line in (left, right):
                canvas.lines(self._screen_points(line, centre, scale), MARKING)
        if static:
            self._static = canvas
            return canvas.copy()
        return canvas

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
        height, width = self.image.shape[:2]
        if len(points) < 3 or not np.isfinite(points).all():
            return
        u0, v0 = np.floor(points.min(axis=0)).astype(int)
        u1, v1 = np.ceil(points.max(axis=0)).astype(int)
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, width - 1), min(v1, height - 1)
        if u1 < u0 or v1 < v0:
            return
        us, vs = np.meshgrid(np.arange(u0, u1 + 1) + 0.5, np.arange(v0, v1 + 1) + 0.5)
        a, b = points, np.roll(points, -1, axis=0)
        qx, qy = us[..., None], vs[..., None]
        straddles = (a[:, 1] > qy) != (b[:, 1] > qy)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[:, 0] + (qy - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        inside = (np.count_nonzero(straddles & (qx < x_cross), axis=-1) % 2) == 1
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
