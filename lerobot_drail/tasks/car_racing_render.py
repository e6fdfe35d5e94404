"""A fast renderer of CarRacing's 64x64 grayscale observation.

gymnasium's CarRacing draws every frame in Python at 1000x800 (about a thousand grass and road
polygons, each vertex rotated by a pygame Vector2), scales it to 96x96 with `smoothscale`, and
our observation then converts that to gray and resizes it to 64x64. Most of a step's time goes
there. `FastFrameRenderer` draws the gray frame directly with the same camera: the polygons of
the scene are transformed in one vectorised numpy pass, the ones on screen are filled into a gray
canvas at 0.48x the window's resolution (480x384, 5 x 4 canvas pixels per pixel of the 96x96
view) with OpenCV's sub-pixel `fillConvexPoly`, and the canvas is area-averaged to 96x96 (what
`smoothscale` does), then to 64x64 with the reference's `INTER_AREA`. The indicator bar (speed,
wheel speeds, steering, angular velocity and the score text) covers exactly the bottom 12 rows of
the 96x96 view; the score text is rasterised once per string by pygame and area-averaged onto it.

Geometry, zoom, camera angle, draw order and colours follow gymnasium 1.x `car_racing.py`
(`_render`, `_render_road`, `_render_indicators`) and `car_dynamics.py` (`Car.draw`, without the
skid particles, which the state view does not draw). Colours are converted with the ITU-R BT.601
luma weights that OpenCV's `COLOR_RGB2GRAY` uses on the reference path, after subtracting the
2 levels per channel that pygame's `smoothscale` from 1000x800 to 96x96 loses to truncation
(measured on uniform surfaces: every level v > 1 comes out as v - 2).

OpenCV fills the pixels on both boundaries of a polygon (x0 .. x1 covers round(x0) .. round(x1)),
which dilates every shape by half a canvas pixel; every polygon is therefore drawn inset by half a
canvas pixel. The canvas has the same scale along both axes, so that inset is a fixed distance
in world units for a given zoom, and each polygon's inset directions are computed once.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from gymnasium.envs.box2d import car_dynamics as cd
from gymnasium.envs.box2d import car_racing as cr

FRAME = 64  # output frame size
STATE = 96  # the env's own view, which the reference path resizes to FRAME
CANVAS_SCALE = 0.48  # canvas pixels per window pixel (both axes): 480x384, 5x4 per view pixel
SMOOTHSCALE_LOSS = 2  # gray levels lost per channel by pygame's smoothscale to 96x96
SHIFT = 6  # fractional bits of the sub-pixel vertex coordinates given to OpenCV
LUMA = np.array([0.299, 0.587, 0.114])

W, H = cr.WINDOW_W, cr.WINDOW_H  # the reference's drawing surface, in window pixels
BAR_TOP = H - 5 * H / 40.0  # the indicator bar covers window rows [700, 800) ...
BAR_ROWS = round(STATE * (H - BAR_TOP) / H)  # ... = exactly the bottom 12 rows of 96
SCENE_ROWS = STATE - BAR_ROWS
assert abs(BAR_ROWS - STATE * (H - BAR_TOP) / H) < 1e-9

_CW, _CH = round(W * CANVAS_SCALE), round(H * CANVAS_SCALE)
_BAR_TOP_ROW = round(BAR_TOP * CANVAS_SCALE)
assert abs(_BAR_TOP_ROW - BAR_TOP * CANVAS_SCALE) < 1e-9
_FIX = float(1 << SHIFT)
_HALF = 0.5  # the inset, in canvas pixels


def luma(rgb: Any) -> float:
    """Gray level of an RGB colour as seen in the 96x96 view (BT.601 luma of the colour after the
    int() truncation pygame's callers apply and smoothscale's loss)."""
    return float(np.dot([max(int(c) - SMOOTHSCALE_LOSS, 0) for c in rgb], LUMA))


def inset_directions(polys: np.ndarray) -> np.ndarray:
    """For convex polygons [P, V, 2], the vertex displacements [P, V, 2] that move every edge a
    unit distance inwards (either orientation)."""
    edge = np.roll(polys, -1, axis=1) - polys
    tangent = edge / np.maximum(np.linalg.norm(edge, axis=2, keepdims=True), 1e-12)
    x, y = polys[..., 0], polys[..., 1]
    orientation = np.sign((x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(axis=1))
    normal = orientation[:, None, None] * np.stack([-tangent[..., 1], tangent[..., 0]], axis=-1)
    before = np.roll(normal, 1, axis=1)  # normal of the edge ending at each vertex
    return (before + normal) / np.maximum(1.0 + (before * normal).sum(axis=2, keepdims=True), 0.2)


def _min_width(polys: np.ndarray) -> np.ndarray:
    """A lower bound of each convex polygon's width: its smallest bounding-box side."""
    return (polys.max(axis=1) - polys.min(axis=1)).min(axis=1)


class _PolygonSet:
    """Convex polygons of one vertex count: world vertices, inset directions, culling data."""

    def __init__(self, polys: np.ndarray):
        self.polys = polys  # [P, V, 2]
        self.inset = inset_directions(polys) if len(polys) else np.zeros_like(polys)
        self.width = _min_width(polys) if len(polys) else np.zeros(0)
        self.centres = polys.mean(axis=1)
        self.radii = (
            np.linalg.norm(polys - self.centres[:, None], axis=2).max(axis=1) if len(polys) else self.width
        )

    def visible(self, a: np.ndarray, b: np.ndarray, scale: float) -> np.ndarray:
        c = self.centres @ a.T + b
        r = self.radii * scale + 1
        return np.flatnonzero(
            (c[:, 0] + r >= 0) & (c[:, 0] - r <= _CW) & (c[:, 1] + r >= 0) & (c[:, 1] - r <= _CH)
        )

    def canvas(self, idx: np.ndarray, a: np.ndarray, b: np.ndarray, scale: float) -> np.ndarray:
        """Fixed-point canvas vertices of polygons `idx`, inset by half a canvas pixel (less for
        polygons under 2 px wide, none under 1 px)."""
        depth = np.clip(self.width[idx] * scale - 1.0, 0.0, 1.0) * (_HALF / scale)
        world = self.polys[idx] + depth[:, None, None] * self.inset[idx]
        return _fixed(world @ a.T + b)


def _grass_squares() -> np.ndarray:
    g = cr.GRASS_DIM
    squares = [
        [(g * x + g, g * y), (g * x, g * y), (g * x, g * y + g), (g * x + g, g * y + g)]
        for x in range(-20, 20, 2)
        for y in range(-20, 20, 2)
    ]
    return np.asarray(squares, dtype=np.float64)


_PF = cr.PLAYFIELD
_FIELD = _PolygonSet(np.array([[(_PF, _PF), (_PF, -_PF), (-_PF, -_PF), (-_PF, _PF)]]))
_GRASS = _PolygonSet(_grass_squares())  # 400 squares
_WHEEL_W, _WHEEL_R = cd.WHEEL_W * cd.SIZE, cd.WHEEL_R * cd.SIZE
_WHEEL = np.array(
    [(-_WHEEL_W, _WHEEL_R), (_WHEEL_W, _WHEEL_R), (_WHEEL_W, -_WHEEL_R), (-_WHEEL_W, -_WHEEL_R)]
)
_HULL = [
    np.asarray(p, dtype=np.float64) * cd.SIZE
    for p in (cd.HULL_POLY1, cd.HULL_POLY2, cd.HULL_POLY3, cd.HULL_POLY4)
]
_HULL_INSET = [inset_directions(p[None])[0] for p in _HULL]
_HULL_WIDTH = [float(_min_width(p[None])[0]) for p in _HULL]
_WHEEL_INSET = inset_directions(_WHEEL[None])[0]
_HULL_GRAY = luma([c * 255 for c in (0.8, 0.0, 0.0)])
_WHEEL_GRAY = luma([c * 255 for c in cd.WHEEL_COLOR])
_WHEEL_WHITE_GRAY = luma(cd.WHEEL_WHITE)
# Indicators: (wheel index or None for the hull speed, place, gray) of the vertical bars.
_VERTICAL = tuple(
    (k, place, luma(rgb))
    for k, place, rgb in (
        (None, 5, (255, 255, 255)),
        (0, 7, (0, 0, 255)),
        (1, 8, (0, 0, 255)),
        (2, 9, (51, 0, 255)),
        (3, 10, (51, 0, 255)),
    )
)
_STEER_GRAY = luma((0, 255, 0))
_SPIN_GRAY = luma((255, 0, 0))


def _fixed(points: np.ndarray) -> np.ndarray:
    return np.rint(points * _FIX).astype(np.int32)


class FastFrameRenderer:
    """Renders the 64x64 uint8 gray observation of a `gymnasium` CarRacing env.

    Call `reset(env)` after every `env.reset()` (it reads the new track's polygons), then
    `render(env)` after each step.
    """

    def __init__(self) -> None:
        self._canvas = np.zeros((_CH, _CW), dtype=np.float32)
        self._road = _PolygonSet(np.zeros((0, 4, 2)))
        self._road_colors: list[Any] = []
        self._road_grays = np.zeros(0)
        self._touched = (0.0, 0.0)  # (red level, gray) of a road tile the car has touched
        self._bg_gray = 0.0
        self._grass_gray = 0.0
        self._text_cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._font = None
        self._car_scale = -1.0
        self._car_wheel = _WHEEL
        self._car_hull = _HULL

    def reset(self, env: Any) -> None:
        polys = env.road_poly
        self._road = _PolygonSet(
            np.asarray([p for p, _ in polys], dtype=np.float64).reshape(len(polys), 4, 2)
        )
        # The colour objects are shared with the env: a road tile's colour changes in place when
        # the car first touches it, so it is read at render time.
        self._road_colors = [c for _, c in polys]
        self._road_grays = np.array([luma(c) for c in self._road_colors])
        self._touched = (float(env.road_color[0]), luma(env.road_color))
        self._bg_gray = luma(env.bg_color)
        self._grass_gray = luma(env.grass_color)

    def _camera(self, env: Any) -> tuple[np.ndarray, np.ndarray, float]:
        """The world -> canvas map (canvas = world @ A.T + b) and its scale (canvas px per unit)."""
        hull = env.car.hull
        angle = -hull.angle
        zoom = 0.1 * cr.SCALE * max(1 - env.t, 0) + cr.ZOOM * cr.SCALE * min(env.t, 1)
        c, s = math.cos(angle), math.sin(angle)
        rot = np.array([[c, -s], [s, c]])
        px, py = hull.position
        trans = -zoom * (rot @ np.array([px, py])) + np.array([W / 2, H / 4])
        # window (x, y) -> flipped window (x, H - y) -> canvas; OpenCV's pixel c spans
        # [c - 0.5, c + 0.5], hence the half-pixel shift.
        flip = np.array([[CANVAS_SCALE, 0.0], [0.0, -CANVAS_SCALE]])
        a = flip @ (zoom * rot)
        b = flip @ trans + np.array([-0.5, H * CANVAS_SCALE - 0.5])
        return a, b, zoom * CANVAS_SCALE

    def _draw_scene(self, env: Any) -> None:
        canvas = self._canvas
        canvas.fill(0.0)
        a, b, scale = self._camera(env)
        fill = cv2.fillConvexPoly
        fill(canvas, _FIELD.canvas(np.zeros(1, dtype=int), a, b, scale)[0], self._bg_gray, cv2.LINE_8, SHIFT)
        idx = _GRASS.visible(a, b, scale)
        if len(idx):
            # The grass squares never overlap: one fillPoly call.
            cv2.fillPoly(canvas, list(_GRASS.canvas(idx, a, b, scale)), self._grass_gray, cv2.LINE_8, SHIFT)
        road = self._road
        idx = road.visible(a, b, scale)
        colors, grays = self._road_colors, self._road_grays
        touched_red, touched_gray = self._touched
        for i, poly in zip(idx.tolist(), road.canvas(idx, a, b, scale), strict=True):
            # A touched tile takes the plain road colour (FrictionDetector); borders never do.
            gray = touched_gray if colors[i][0] == touched_red else grays[i]
            fill(canvas, poly, gray, cv2.LINE_8, SHIFT)
        self._draw_car(env.car, a, b, scale)

    def _draw_car(self, car: Any, a: np.ndarray, b: np.ndarray, scale: float) -> None:
        """Wheels (each followed by its rotation stripe), then the hull, as in `Car.draw`."""

        def depth(width: float) -> float:
            return min(max(width * scale - 1.0, 0.0), 1.0) * (_HALF / scale)

        if self._car_scale != scale:  # the insets only change while the camera zooms in
            self._car_scale = scale
            self._car_wheel = _WHEEL + depth(2 * _WHEEL_W) * _WHEEL_INSET
            self._car_hull = [
                p + depth(w) * d for p, d, w in zip(_HULL, _HULL_INSET, _HULL_WIDTH, strict=True)
            ]
        # All car vertices in draw order (body-local, already inset), with the body of each.
        local, body, grays = [], [], []
        for k, wheel in enumerate(car.wheels):
            local.append(self._car_wheel)
            grays.append(_WHEEL_GRAY)
            body += [k] * 4
            stripe = _wheel_stripe(wheel.phase, depth)
            if stripe is not None:
                local.append(stripe)
                grays.append(_WHEEL_WHITE_GRAY)
                body += [k] * 4
        local += self._car_hull
        grays += [_HULL_GRAY] * len(_HULL)
        body += [4] * sum(len(p) for p in _HULL)
        poses = [(math.cos(p.angle), math.sin(p.angle), *p.position) for p in (*car.wheels, car.hull)]
        c, s, x, y = np.array(poses)[body].T
        pts = np.concatenate(local)
        world = np.stack([c * pts[:, 0] - s * pts[:, 1] + x, s * pts[:, 0] + c * pts[:, 1] + y], axis=1)
        fixed = _fixed(world @ a.T + b)
        canvas, fill, lo = self._canvas, cv2.fillConvexPoly, 0
        for poly, gray in zip(local, grays, strict=True):
            fill(canvas, fixed[lo : lo + len(poly)], gray, cv2.LINE_8, SHIFT)
            lo += len(poly)

    def _draw_bar(self, env: Any) -> None:
        """The indicator bar on the canvas (the score text is added on the 96x96 view)."""
        canvas = self._canvas
        canvas[_BAR_TOP_ROW:] = 0.0
        car = env.car
        s, h = W / 40.0, H / 40.0
        inset = _HALF / CANVAS_SCALE  # in window pixels
        rects, grays = [], []

        def rect(x0: float, x1: float, y0: float, y1: float, gray: float) -> None:
            # pygame truncates the corners and fills the boundary pixels: [x0, x1] covers pixels
            # int(x0) .. int(x1), i.e. [int(x0), int(x1) + 1).
            x0, x1 = math.floor(min(x0, x1)) + inset, math.floor(max(x0, x1)) + 1 - inset
            y0, y1 = math.floor(min(y0, y1)) + inset, math.floor(max(y0, y1)) + 1 - inset
            rects.append([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            grays.append(gray)

        for k, place, gray in _VERTICAL:
            if k is None:
                vx, vy = car.hull.linearVelocity
                value = math.sqrt(vx * vx + vy * vy)
                val = 0.02 * value
            else:
                value = car.wheels[k].omega
                val = 0.01 * value
            if abs(value) > 1e-4:
                rect(place * s, (place + 1) * s, H - (h + h * val), H - h, gray)
        steer = car.wheels[0].joint.angle
        if abs(steer) > 1e-4:
            rect(20 * s, (20 - 10.0 * steer) * s, H - 4 * h, H - 2 * h, _STEER_GRAY)
        spin = car.hull.angularVelocity
        if abs(spin) > 1e-4:
            rect(30 * s, (30 - 0.8 * spin) * s, H - 4 * h, H - 2 * h, _SPIN_GRAY)
        if rects:
            fixed = _fixed(np.asarray(rects) * CANVAS_SCALE - 0.5)
            for poly, gray in zip(fixed, grays, strict=True):
                cv2.fillConvexPoly(canvas, poly, gray, cv2.LINE_8, SHIFT)

    def _text(self, string: str) -> tuple[np.ndarray, np.ndarray]:
        """The score text's gray contribution and its box coverage on the bar's 12 x 96 grid."""
        cached = self._text_cache.get(string)
        if cached is not None:
            return cached
        import pygame

        if self._font is None:
            pygame.font.init()
            self._font = pygame.font.Font(pygame.font.get_default_font(), 42)
        surf = self._font.render(string, True, (255, 255, 255), (0, 0, 0))
        rect = surf.get_rect()
        rect.center = (60, int(H - H * 2.5 / 40.0))
        rgb = pygame.surfarray.array3d(surf).transpose(1, 0, 2).astype(np.float64)
        pixels = np.maximum(rgb - SMOOTHSCALE_LOSS, 0) @ LUMA  # [h, w]
        rows = _coverage_matrix(rect.top, pixels.shape[0], BAR_TOP, H / STATE, BAR_ROWS)
        cols = _coverage_matrix(rect.left, pixels.shape[1], 0, W / STATE, STATE)
        text = (rows @ pixels @ cols.T).astype(np.float32)
        box = np.outer(rows.sum(axis=1), cols.sum(axis=1)).astype(np.float32)
        if len(self._text_cache) > 4096:
            self._text_cache.clear()
        self._text_cache[string] = (text, box)
        return text, box

    def render(self, env: Any) -> np.ndarray:
        """The current 64x64 uint8 gray frame of `env` (a gymnasium CarRacing after reset)."""
        self._draw_scene(env)
        self._draw_bar(env)
        view = cv2.resize(self._canvas, (STATE, STATE), interpolation=cv2.INTER_AREA)
        text, box = self._text(f"{env.reward:04.0f}")
        bar = view[SCENE_ROWS:]
        bar *= 1 - box
        bar += text
        gray = np.clip(np.rint(view), 0, 255).astype(np.uint8)
        return cv2.resize(gray, (FRAME, FRAME), interpolation=cv2.INTER_AREA)


def _wheel_stripe(phase: float, depth: Any) -> np.ndarray | None:
    """The light stripe `Car.draw` paints on a wheel to show its rotation (None when hidden),
    inset by `depth(width)` (body-local units)."""
    a1, a2 = phase, phase + 1.2
    s1, s2, c1, c2 = math.sin(a1), math.sin(a2), math.cos(a1), math.cos(a2)
    if s1 > 0 and s2 > 0:
        return None
    if s1 > 0:
        c1 = float(np.sign(c1))
    if s2 > 0:
        c2 = float(np.sign(c2))
    lo, hi = sorted((_WHEEL_R * c1, _WHEEL_R * c2))
    dx, dy = depth(2 * _WHEEL_W), depth(hi - lo)
    w = _WHEEL_W - dx
    return np.array([(-w, lo + dy), (w, lo + dy), (w, hi - dy), (-w, hi - dy)])


def _coverage_matrix(start: int, length: int, origin: float, cell: float, n: int) -> np.ndarray:
    """[n, length] weights averaging unit pixels start .. start + length - 1 into the `n` cells
    [origin + k cell, origin + (k + 1) cell): the fraction of each cell each pixel covers."""
    edges = origin + cell * np.arange(n + 1)
    lo = start + np.arange(length)
    overlap = np.minimum(edges[1:, None], lo + 1) - np.maximum(edges[:-1, None], lo)
    return np.clip(overlap, 0, None) / cell
