"""The frame's canvas: its size, palette, fonts, the metres-to-pixels view and the drawing primitives.

A frame is ``FRAME_WIDTH`` x ``FRAME_HEIGHT`` output px, drawn at ``_SS`` times that (supersampled,
for antialiased geometry) and reduced at the end; text is drawn after the reduction, in output px.
``_View`` maps the earth plane (m, x to the right and y up) to supersampled px centred on a point;
``_arrow`` and ``_dashed`` draw in px on a Pillow ``ImageDraw``. The colours are RGB tuples, the
flippers' from ``ubvms_gym.viz.style`` (the figures' colours too). ``MAX_DASHES`` bounds the cost of
a dashed line. Used by ``ubvms_gym.viz.render`` and its panels (``gait_panel``, ``arm_view``);
imports none of them.
"""

from __future__ import annotations

import math
import os
from functools import cache

import numpy as np
from PIL import ImageDraw, ImageFont

from ubvms_gym.viz.style import FLIPPER_COLOURS, FLIPPER_NAMES, rgb

FRAME_WIDTH, FRAME_HEIGHT = 640, 480  # px; multiples of 16 so video encoders keep the size
_SS = 2  # supersampling factor for antialiased geometry

_BG = (12, 34, 58)
_GRID = (25, 52, 82)
_AXIS = (44, 80, 116)
_TRAIL = (86, 200, 232)
_TARGET = (214, 226, 238)
_BODY = (244, 172, 60)
_BODY_EDGE = (112, 66, 8)
_NOSE = (255, 232, 170)
_FIN = (226, 236, 246)
_FIN_EDGE = (54, 76, 98)
_PUSH = (92, 222, 126)
_PULL = (242, 96, 96)
_CURRENT = (128, 196, 255)
_TEXT = (232, 240, 246)
_DIM = (150, 172, 194)
_PANEL = (5, 19, 34)
_REFERENCE = (150, 206, 120)
_LOOK = (255, 214, 102)
_LOOK_EDGE = (70, 52, 10)
_ARM = (188, 200, 214)
_ARM_EDGE = (40, 56, 74)
_JOINT = (92, 110, 132)
_TIP = (236, 84, 200)
_PAYLOAD = (120, 232, 214)
_FLIPPER_NAMES = FLIPPER_NAMES
_FLIPPER_RGB = tuple(rgb(c) for c in FLIPPER_COLOURS)


@cache
def _font(size: int, mono: bool = True) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """DejaVu from matplotlib's data (a core dependency), else Pillow's bundled default."""
    import matplotlib

    name = "DejaVuSansMono.ttf" if mono else "DejaVuSans.ttf"
    path = os.path.join(matplotlib.get_data_path(), "fonts", "ttf", name)
    try:
        return ImageFont.truetype(path, size)
    except OSError:
        try:
            return ImageFont.load_default(size)
        except TypeError:  # Pillow < 10.1
            return ImageFont.load_default()


def _rot(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


class _View:
    """Earth metres to supersampled pixels: centre ``(x0, y0)`` at the image centre, ``scale`` px/m."""

    def __init__(self, x0: float, y0: float, half_height: float) -> None:
        self.x0, self.y0 = x0, y0
        self.half_height = half_height
        self.scale = _SS * (FRAME_HEIGHT / 2.0) / half_height
        self.cx, self.cy = _SS * FRAME_WIDTH / 2.0, _SS * FRAME_HEIGHT / 2.0

    def px(self, xy: np.ndarray) -> list[tuple[float, float]]:
        xy = np.atleast_2d(xy)
        u = self.cx + (xy[:, 0] - self.x0) * self.scale
        v = self.cy - (xy[:, 1] - self.y0) * self.scale
        return list(zip(u.tolist(), v.tolist()))


def _arrow(
    draw: ImageDraw.ImageDraw,
    p0: tuple[float, float],
    p1: tuple[float, float],
    color: tuple[int, int, int],
    width: int,
    head: float,
) -> None:
    """Line ``p0 -> p1`` (px) with a filled head of length ``head`` px (shrunk on short arrows)."""
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    n = math.hypot(dx, dy)
    if n < 1e-9:
        return
    ux, uy = dx / n, dy / n
    h = min(head, 0.8 * n)
    base = (p1[0] - ux * h, p1[1] - uy * h)
    if n > h:
        draw.line([p0, base], fill=color, width=width)
    w = 0.45 * h
    draw.polygon([p1, (base[0] - uy * w, base[1] + ux * w), (base[0] + uy * w, base[1] - ux * w)], fill=color)


#: The most dash-and-gap patterns a dashed line is drawn with (a payload ring of 1e6 m took 90 s).
MAX_DASHES = 256


def _dashed(
    draw: ImageDraw.ImageDraw,
    pts: list[tuple[float, float]],
    color: tuple[int, int, int],
    width: int,
    dash: float,
    gap: float,
) -> None:
    """Closed dashed polyline through ``pts`` (px); the pattern runs on across corners. A polyline
    longer than ``MAX_DASHES`` patterns gets a longer dash and gap, so its cost is bounded."""
    edges = list(zip(pts, pts[1:] + pts[:1]))
    stretch = max(1.0, sum(math.hypot(x1 - x0, y1 - y0) for (x0, y0), (x1, y1) in edges) / (MAX_DASHES * (dash + gap)))
    dash, gap = dash * stretch, gap * stretch
    on, left = True, dash
    for (x0, y0), (x1, y1) in edges:
        n = math.hypot(x1 - x0, y1 - y0)
        pos = 0.0
        while pos < n - 1e-9:
            step = min(left, n - pos)
            if on:
                a, b = pos / n, (pos + step) / n
                draw.line([(x0 + a * (x1 - x0), y0 + a * (y1 - y0)), (x0 + b * (x1 - x0), y0 + b * (y1 - y0))],
                          fill=color, width=width)  # fmt: skip
            pos += step
            left -= step
            if left <= 1e-9:
                on = not on
                left = dash if on else gap
