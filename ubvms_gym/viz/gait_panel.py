"""The frame's gait panel, bottom right (or on the left, where the vehicle is not): per flipper its
amplitude A and bias theta (deg), its frequency f (Hz) and a bar of ``f / freq_max`` in the
flipper's colour.

Its layout is in output px (drawn after the supersampled frame is reduced): ``_GAIT_X0``,
``_GAIT_Y0`` the panel's top left at its default spot, one row of ``_GAIT_ROW`` px per flipper under a
header of ``_GAIT_HEAD`` px (``_gait_row_box``), the frequency bar ``_BAR_W`` x ``_BAR_H`` px from
``_BAR_X0`` spanning [0, freq_max]. ``GAIT_SPOTS`` are the panel's places (bottom right; on the left
above the scale bar) and ``gait_panel_origin`` picks the first that keeps clear of the vehicle's disc
of ``VEHICLE_REACH`` m. The static part (box, header, names, bar outlines) is ``_gait_panel_base``,
drawn once: text is most of a frame's cost. ``draw_gait_panel`` pastes it and draws the values of one
env's command ``(A, f, phi, theta)`` per flipper (rad, Hz, rad, rad).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from PIL import Image, ImageDraw

from ubvms_gym.viz.canvas import (
    _DIM,
    _FLIPPER_NAMES,
    _FLIPPER_RGB,
    _GRID,
    _PANEL,
    _TEXT,
    FRAME_HEIGHT,
    FRAME_WIDTH,
    _font,
)

# The gait panel, bottom right (output px): one row per flipper with a frequency bar.
_GAIT_W, _GAIT_HEAD, _GAIT_ROW = 252, 16, 15
_GAIT_X0 = FRAME_WIDTH - 6 - _GAIT_W
_GAIT_Y0 = FRAME_HEIGHT - 6 - (_GAIT_HEAD + 4 * _GAIT_ROW + 6)
_BAR_W, _BAR_H = 50, 7  # the frequency bar spans [0, freq_max]
_BAR_X0 = _GAIT_X0 + _GAIT_W - 8 - _BAR_W
#: The panel's height (output px).
_GAIT_H = _GAIT_HEAD + 4 * _GAIT_ROW + 6
#: The panel's places, top-left corners (output px): bottom right (the default), then on the left
#: above the scale bar's box (``Renderer._draw_scale_bar``: its top 62 px above the frame's bottom).
GAIT_SPOTS: tuple[tuple[int, int], ...] = ((_GAIT_X0, _GAIT_Y0), (6, FRAME_HEIGHT - 62 - 6 - _GAIT_H))
#: m: the radius around the vehicle's centre the panel keeps clear of (the hull's half-diagonal,
#: 0.47 m, and the flippers past its corners).
VEHICLE_REACH = 0.55


def _gait_row_box(k: int, origin: tuple[int, int] = GAIT_SPOTS[0]) -> tuple[int, int, int, int]:
    """Flipper k's row of the gait panel at ``origin`` (its top left), (left, top, right, bottom) output px."""
    top = origin[1] + 3 + _GAIT_HEAD + k * _GAIT_ROW
    return origin[0], top, origin[0] + _GAIT_W, top + _GAIT_ROW


def gait_panel_box(origin: tuple[int, int] = GAIT_SPOTS[0]) -> tuple[int, int, int, int]:
    """The panel at ``origin``, (left, top, right, bottom) output px."""
    return origin[0], origin[1], origin[0] + _GAIT_W, _gait_row_box(3, origin)[3] + 3


def gait_panel_origin(centre: tuple[float, float] | None, radius: float) -> tuple[int, int]:
    """The first of ``GAIT_SPOTS`` whose box keeps clear of the vehicle's disc, ``centre`` and
    ``radius`` (output px); the one farthest from it when none does; the first without a vehicle (None)."""
    if centre is None:
        return GAIT_SPOTS[0]
    u, v = centre

    def gap(origin: tuple[int, int]) -> float:
        left, top, right, bottom = gait_panel_box(origin)
        return math.hypot(max(left - u, 0.0, u - right), max(top - v, 0.0, v - bottom))

    clear = [o for o in GAIT_SPOTS if gap(o) > radius]
    return clear[0] if clear else max(GAIT_SPOTS, key=gap)


def draw_gait_panel(
    img: Image.Image, cmd: np.ndarray, freq_max: float, origin: tuple[int, int] = GAIT_SPOTS[0]
) -> None:
    """The gait panel on ``img`` at ``origin`` (its top left, output px): the base, then per flipper
    A and theta (deg), f (Hz) and a bar of f / ``freq_max`` (Hz) in its colour; ``cmd`` (4, 4) is
    ``(A, f, phi, theta)`` per flipper."""
    base = _gait_panel_base()
    img.paste(base, origin, base)
    draw = ImageDraw.Draw(img)
    small = _font(11)
    bar_x0 = origin[0] + _BAR_X0 - _GAIT_X0
    for k in range(4):
        amp, freq, _, bias = (float(v) for v in cmd[k])
        _, top, _, low = _gait_row_box(k, origin)
        mid = (top + low) / 2
        text = f"{math.degrees(amp):5.1f}  {math.degrees(bias):+6.1f}  {freq:4.2f} Hz"
        draw.text((origin[0] + 30, mid), text, font=small, fill=_TEXT, anchor="lm")
        fill = round(_BAR_W * min(max(freq / freq_max, 0.0), 1.0))
        if fill > 0:
            y0 = round(mid - _BAR_H / 2)
            draw.rectangle([bar_x0, y0, bar_x0 + fill - 1, y0 + _BAR_H - 1], fill=_FLIPPER_RGB[k])


@cache
def _gait_panel_base() -> Image.Image:
    """The gait panel without its values, RGBA (transparent outside the rounded box)."""
    bottom = _gait_row_box(3)[3] + 3
    img = Image.new("RGBA", (_GAIT_W + 1, bottom - _GAIT_Y0 + 1), (0, 0, 0, 0))
    draw = ImageDraw.Draw(img)
    draw.rounded_rectangle([0, 0, _GAIT_W, bottom - _GAIT_Y0], radius=6, fill=_PANEL)
    small = _font(11)
    draw.text((8, 4), "gait", font=small, fill=_DIM)
    # Columns as the values' format in ``draw_gait_panel`` (a monospaced font): A, bias (deg), f.
    draw.text((30, 4), "   A\u00b0   bias\u00b0     f", font=small, fill=_DIM)
    for k, name in enumerate(_FLIPPER_NAMES):
        _, top, _, low = _gait_row_box(k)
        mid = (top + low) / 2 - _GAIT_Y0
        draw.text((8, mid), name, font=small, fill=_FLIPPER_RGB[k], anchor="lm")
        y0 = round(mid - _BAR_H / 2)
        x0 = _BAR_X0 - _GAIT_X0
        draw.rectangle([x0, y0, x0 + _BAR_W - 1, y0 + _BAR_H - 1], outline=_GRID)
    return img


__all__ = ["GAIT_SPOTS", "VEHICLE_REACH", "draw_gait_panel", "gait_panel_box", "gait_panel_origin"]
