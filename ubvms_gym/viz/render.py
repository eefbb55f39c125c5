"""See the vehicle: top-down frames, a pygame window, videos and recorded trajectories.

``Renderer`` draws a ``ubvms_gym.sim.Simulation`` with Pillow alone, so ``render_mode="rgb_array"``
needs no optional package; ``render_mode="human"`` shows the same frames in a pygame window
(``pip install "ubvms-gym[render]"``). The envs create it on their first ``render()``.

The frame is the earth plane seen from above, x to the right and y up (psi counter-clockwise, as in
``J(psi)``), centred on the target. It shows the body (0.8 m x 0.5 m) with its nose, the four
flippers at their flipping angle ``sigma = A sin(Phi + phi) + theta`` with an arrow per flipper for
its step-mean thrust (green forward along its thrust axis, red backward), the gait (each flipper's
bias ``theta`` as a line in the flipper's colour, its amplitude ``A`` as a fan ``theta +- A`` around
it, and a gait panel of A, theta and f with a bar for the frequency), the target pose as a ghost
outline, the trail of the last ``TRAIL_SECONDS``, the true current ``d`` (earth frame) in an inset,
a scale bar, a thrust legend, the time and the true pose error. The view zooms out in steps when the
vehicle or its trail leaves it. A frame is a function of the state and the trail only, so identical
rollouts give identical frames.

A ``UBVMS-Track-v0`` frame adds the reference: its curve (one lap of a closed reference, or for a
line the stretch from its start through the view), the target outline at the reference's current
pose, a dot per look-ahead point (``sim.look``, s ahead) drawn over the vehicle, and a text line
with the along- and cross-track errors. A station frame draws none of it.

A ``UBVMS-Intervention-v0`` frame adds the arm's top-down projection, drawn over the hull (the arm
hangs below it): its three links from the mount through the elbow and the wrist to the tip
(``ubvms_gym.sim.arm.arm_points`` at the joints the schedule prescribes now,
``manipulation.schedule_at``), a dot per joint and the gripper at ``arm.TIP``. A held payload is a
filled disc of its diameter at the tip; a payload still to be grasped is a dashed ring at the tip of
the reach it will be taken at (its target, in the vehicle's frame now: the kernel takes it at
rest wherever the tip then is). A text line gives the joints (rad), the step-mean arm wrench
``info["arm_wrench"]`` (body frame; N, N, N m) and the payload's state.

This module holds the frame and its layers; its rooms are ``ubvms_gym.viz.canvas`` (the frame's size,
palette, fonts, the metres-to-pixels view and the drawing primitives, ``MAX_DASHES``),
``ubvms_gym.viz.gait_panel`` (the gait panel) and ``ubvms_gym.viz.arm_view`` (the arm); their public
names are importable from here as before.

The renderer runs no episodes: ``record_trajectory`` (``ubvms_gym.eval.rollout``) records one as a
``Trajectory``, ``record_episode`` (``ubvms_gym.eval.video``) as a video; their old names here still
work, with a DeprecationWarning, until 0.3. ``save_video`` (``ubvms_gym.viz.video``) writes frames.
"""

from __future__ import annotations

import math
import os
import sys
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from PIL import Image, ImageDraw

from ubvms_gym import _compat
from ubvms_gym.envs.registration import ENV_ID, INTERVENTION_ENV_ID, TRACK_ENV_ID
from ubvms_gym.eval.metrics import along_cross
from ubvms_gym.sim import paths
from ubvms_gym.viz.arm_view import ARM_WIDTH as ARM_WIDTH
from ubvms_gym.viz.arm_view import JOINT_RADIUS as JOINT_RADIUS
from ubvms_gym.viz.arm_view import TIP_RADIUS as TIP_RADIUS
from ubvms_gym.viz.arm_view import arm_chain, arm_lines, draw_arm
from ubvms_gym.viz.canvas import (
    _AXIS,
    _BG,
    _BODY,
    _BODY_EDGE,
    _CURRENT,
    _DIM,
    _FIN,
    _FIN_EDGE,
    _FLIPPER_NAMES,
    _FLIPPER_RGB,
    _GRID,
    _LOOK,
    _LOOK_EDGE,
    _NOSE,
    _PANEL,
    _PULL,
    _PUSH,
    _REFERENCE,
    _SS,
    _TARGET,
    _TEXT,
    _TRAIL,
    FRAME_HEIGHT,
    FRAME_WIDTH,
    _arrow,
    _dashed,
    _font,
    _rot,
    _View,
)
from ubvms_gym.viz.canvas import MAX_DASHES as MAX_DASHES
from ubvms_gym.viz.gait_panel import VEHICLE_REACH, draw_gait_panel, gait_panel_origin
from ubvms_gym.viz.video import save_video

BODY_LENGTH, BODY_WIDTH = 0.8, 0.5  # m, the paper's box
FIN_LENGTH = 0.2  # m, drawn length of a flipper blade from its hinge
FAN_RADIUS = 1.3 * FIN_LENGTH  # m, the amplitude fan and the bias line: past the blade's tip, so they show
THRUST_SCALE = 0.035  # m of arrow per N of thrust (the 10 N limit draws 0.35 m)
CURRENT_FULL_SCALE = 0.5  # m/s drawn as the inset's radius
TRAIL_SECONDS = 10.0  # s of past positions drawn
ZOOM_LEVELS = (1.25, 2.0, 3.0, 4.5, 6.5)  # m, half the view's height, smallest that fits is used
REFERENCE_SAMPLES = 480  # points of the drawn reference curve (per lap of a closed one)
LOOK_RADIUS = 0.035  # m, the look-ahead dots
#: A flipper's fan: its colour at this opacity over whatever lies below (water, body, trail).
_FAN_ALPHA = 0.45

_INSTALL_HINT = 'render_mode="human" needs pygame: pip install "ubvms-gym[render]"'


def _nice_length(target: float) -> float:
    """Largest of 1, 2, 5 x 10^k (m) not above ``target``."""
    k = math.floor(math.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**k <= target:
            return m * 10.0**k
    return 10.0**k


def reference_curve(sim: Any, i: int, t: float, reach: float) -> np.ndarray:
    """Env i's reference positions to draw, earth frame (m), shape (``REFERENCE_SAMPLES`` + 1, 2).

    A closed reference (finite lap time ``H_PERIOD``): one lap, from t = 0 s. A line: from its
    position at ``max(0, t - reach / speed)`` to ``t + reach / speed`` (``t`` s, ``reach`` m).
    """
    kind, heading = int(sim.rcodes[0]), int(sim.rcodes[1])
    period = float(sim.ref[i, paths.H_PERIOD])
    if math.isfinite(period):
        times = np.linspace(0.0, period, REFERENCE_SAMPLES + 1)
    else:
        span = reach / float(sim.ref[i, paths.H_SPEED])
        times = np.linspace(max(0.0, t - span), t + span, REFERENCE_SAMPLES + 1)
    return paths.reference_series(kind, heading, sim.ref, i, times)[:, :2]


def reference_ahead(sim: Any, i: int, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Env i's look-ahead positions ``eta_d(t + look)[:2]`` (len(sim.look), 2) and its velocity
    ``(x_d', y_d')`` at ``t`` (2,); earth frame, m and m/s."""
    kind, heading = int(sim.rcodes[0]), int(sim.rcodes[1])
    times = np.concatenate([[t], t + np.asarray(sim.look, dtype=np.float64)])
    terms = paths.reference_series(kind, heading, sim.ref, i, times)
    return terms[1:, :2], terms[0, 3:5]


class Renderer:
    """Frames of ``sim``'s vehicles; ``render(i)`` returns env i's frame or shows it in a window.

    Args:
        sim: the env's ``ubvms_gym.sim.Simulation``; only read.
        render_mode: ``"rgb_array"`` (``render`` returns uint8 (480, 640, 3)) or ``"human"``
            (pygame window, ``render`` returns None; raises ``gymnasium.error.DependencyNotInstalled``
            without pygame).
        fps: frames per second of the window (the env's ``metadata["render_fps"]``).
    """

    def __init__(self, sim: Any, render_mode: str, fps: float) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: ['rgb_array', 'human']")
        self.sim = sim
        self.render_mode = render_mode
        self.fps = float(fps)
        fl = sim.config.flippers
        self._hinges = np.asarray(fl.positions, dtype=np.float64)  # (4, 2) body m
        self._axes = np.asarray(fl.angles, dtype=np.float64)  # (4,) rad
        self._f_max = float(fl.f_max)
        self._freq_max = float(fl.freq_max)
        self._trails: dict[int, deque[tuple[float, float, float]]] = {}
        # What the kernel's stage set adds to the picture: a reference path, or an arm.
        self._track = sim.stages == "track"
        self._arm = sim.config.manipulator.arm if sim.stages == "intervention" else None
        self._pygame: Any = None
        self._window: Any = None
        self._clock: Any = None
        if render_mode == "human":
            os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
            try:
                import pygame
            except ImportError as e:
                raise gym.error.DependencyNotInstalled(_INSTALL_HINT) from e
            self._pygame = pygame

    def reset(self) -> None:
        """Forget every env's trail (the env calls this on reset)."""
        self._trails.clear()

    def close(self) -> None:
        """Close the window, if one is open."""
        if self._window is not None:
            self._pygame.display.quit()
            self._pygame.quit()
            self._window = None

    def render(self, i: int = 0) -> np.ndarray | None:
        """Env i's frame, uint8 (480, 640, 3), for ``"rgb_array"``; draws it and returns None for ``"human"``."""
        frame = self.frame(i)
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        pg = self._pygame
        if self._window is None:
            # The display only: pg.init() would start the audio too (the frames are drawn by NumPy,
            # no font is needed), which headless prints ALSA and XDG_RUNTIME_DIR errors. On a Linux
            # without a display, SDL's probing of x11 and wayland prints errors too: unless told
            # otherwise (SDL_VIDEODRIVER), take SDL's dummy driver there, which no window could use.
            if sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            ):
                os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
            pg.display.init()
            pg.display.set_caption(
                TRACK_ENV_ID if self._track else INTERVENTION_ENV_ID if self._arm is not None else ENV_ID
            )
            self._window = pg.display.set_mode((frame.shape[1], frame.shape[0]))
            self._clock = pg.time.Clock()
        pg.event.pump()
        surface = pg.surfarray.make_surface(np.ascontiguousarray(frame.swapaxes(0, 1)))
        self._window.blit(surface, (0, 0))
        pg.display.flip()
        self._clock.tick(self.fps)

    def _update_trail(self, i: int, t: float, x: float, y: float) -> deque[tuple[float, float, float]]:
        trail = self._trails.setdefault(i, deque())
        if trail and t < trail[-1][0] - 1e-9:  # time went back: a new episode (e.g. a vector autoreset)
            trail.clear()
        if math.isfinite(x) and math.isfinite(y):
            if trail and abs(t - trail[-1][0]) <= 1e-9:
                trail[-1] = (t, x, y)
            else:
                trail.append((t, x, y))
        while trail and trail[0][0] < t - TRAIL_SECONDS - 1e-9:
            trail.popleft()
        return trail

    def frame(self, i: int = 0) -> np.ndarray:
        """Draw env i now and return the frame, uint8 (480, 640, 3); also extends env i's trail."""
        sim = self.sim
        st = sim.state[i]
        x, y, psi, t = float(st[0]), float(st[1]), float(st[2]), float(st[10])
        xd, yd, psid = (float(v) for v in sim.target[i])
        trail = self._update_trail(i, t, x, y)
        pts = np.array([(p[1], p[2]) for p in trail]) if trail else np.zeros((0, 2))
        finite = math.isfinite(x) and math.isfinite(y) and math.isfinite(psi)

        # Zoom: the smallest level that holds the trail and the vehicle with a body length to spare.
        aspect = FRAME_WIDTH / FRAME_HEIGHT
        reach = 0.0
        if len(pts):
            reach = float(np.max(np.maximum(np.abs(pts[:, 0] - xd) / aspect, np.abs(pts[:, 1] - yd))))
        half = next((h for h in ZOOM_LEVELS if reach + 0.6 <= h), ZOOM_LEVELS[-1])
        view = _View(xd, yd, half)

        img = Image.new("RGB", (_SS * FRAME_WIDTH, _SS * FRAME_HEIGHT), _BG)
        draw = ImageDraw.Draw(img)
        self._draw_grid(draw, view)
        if self._track:  # under the trail: where the vehicle went shows over where it should go
            reach = 1.2 * math.hypot(half * aspect, half)  # m, past the view's corners
            draw.line(view.px(reference_curve(sim, i, t, reach)), fill=_REFERENCE, width=2 * _SS, joint="curve")
        self._draw_trail(draw, view, pts)
        self._draw_target(draw, view, xd, yd, psid)
        extra: list[str] = []
        if finite:
            self._draw_vehicle(img, view, i, x, y, psi)
            if self._arm is not None:
                draw_arm(draw, view, sim, self._arm, i, x, y, psi, t)
        if self._arm is not None:
            extra = arm_lines(sim, i, t)
        if self._track:  # over the vehicle: the default look-ahead (0.25-1 s) lies under the body
            ahead, velocity = reference_ahead(sim, i, t)
            self._draw_lookahead(draw, view, ahead)
            extra = self._track_lines(i, velocity)
        d = np.asarray(sim.info_d[i], dtype=np.float64)
        self._draw_current_inset(draw, d)
        scale_m = self._draw_scale_bar(draw, view, self._f_max)
        img = img.reduce(_SS)
        self._draw_text(ImageDraw.Draw(img), i, t, d, scale_m, finite, extra)
        self._draw_gait_panel(img, i, view.px(np.array([x, y]))[0] if finite else None, view.scale)
        return np.asarray(img, dtype=np.uint8).copy()

    # --- layers (supersampled px) -------------------------------------------------------------

    @staticmethod
    def _draw_grid(draw: ImageDraw.ImageDraw, view: _View) -> None:
        step = 0.5 if view.half_height <= 2.0 else 1.0
        hw = view.half_height * FRAME_WIDTH / FRAME_HEIGHT
        w, h = _SS * FRAME_WIDTH, _SS * FRAME_HEIGHT
        for k in range(math.floor((view.x0 - hw) / step), math.ceil((view.x0 + hw) / step) + 1):
            u = view.cx + (k * step - view.x0) * view.scale
            draw.line([(u, 0), (u, h)], fill=_AXIS if k == 0 else _GRID, width=_SS)
        for k in range(
            math.floor((view.y0 - view.half_height) / step), math.ceil((view.y0 + view.half_height) / step) + 1
        ):
            v = view.cy - (k * step - view.y0) * view.scale
            draw.line([(0, v), (w, v)], fill=_AXIS if k == 0 else _GRID, width=_SS)

    @staticmethod
    def _draw_trail(draw: ImageDraw.ImageDraw, view: _View, pts: np.ndarray) -> None:
        if len(pts) < 2:
            return
        chunks = 5  # older segments fade into the background
        edges = np.linspace(0, len(pts) - 1, chunks + 1).round().astype(int)
        for c in range(chunks):
            a, b = edges[c], edges[c + 1]
            if b <= a:
                continue
            f = (c + 1) / chunks
            color = tuple(int(round(bg + f * (tr - bg))) for bg, tr in zip(_BG, _TRAIL))
            draw.line(view.px(pts[a : b + 1]), fill=color, width=2 * _SS, joint="curve")

    @staticmethod
    def _box(x: float, y: float, psi: float, chamfer: float) -> np.ndarray:
        """The body outline in earth m, corners chamfered by ``chamfer`` m, shape (8, 2)."""
        a, b, c = BODY_LENGTH / 2, BODY_WIDTH / 2, chamfer
        local = np.array([(a, b - c), (a - c, b), (-a + c, b), (-a, b - c),
                          (-a, -b + c), (-a + c, -b), (a - c, -b), (a, -b + c)])  # fmt: skip
        return local @ _rot(psi).T + (x, y)

    def _draw_target(self, draw: ImageDraw.ImageDraw, view: _View, xd: float, yd: float, psid: float) -> None:
        _dashed(draw, view.px(self._box(xd, yd, psid, 0.04)), _TARGET, _SS, 7 * _SS, 5 * _SS)
        c = view.px(np.array([xd, yd]))[0]
        r = 0.06 * view.scale
        draw.ellipse([c[0] - r, c[1] - r, c[0] + r, c[1] + r], outline=_TARGET, width=_SS)
        nose = view.px(np.array([xd, yd]) + 0.55 * np.array([math.cos(psid), math.sin(psid)]))[0]
        _arrow(draw, c, nose, _TARGET, _SS, 9 * _SS)

    @staticmethod
    def _draw_lookahead(draw: ImageDraw.ImageDraw, view: _View, ahead: np.ndarray) -> None:
        """A dot of radius ``LOOK_RADIUS`` at each look-ahead position (earth m, (k, 2))."""
        r = LOOK_RADIUS * view.scale
        for u, v in view.px(ahead):
            draw.ellipse([u - r, v - r, u + r, v + r], fill=_LOOK, outline=_LOOK_EDGE, width=_SS)

    def _track_lines(self, i: int, velocity: np.ndarray) -> list[str]:
        """The track frame's text: along/cross-track errors, the reference's kind, speed and look-ahead."""
        sim = self.sim
        along, cross = (float(c) for c in along_cross(np.asarray(sim.info_err[i, :2], dtype=np.float64), velocity))
        kind = next(k for k, v in paths.KINDS.items() if v == int(sim.rcodes[0]))
        look = " ".join(f"{s:g}" for s in sim.look)
        return [
            f"along {along:+7.3f} m   cross {cross:+7.3f} m",
            f"ref {kind} {math.hypot(*velocity):.2f} m/s  ahead {look} s",
        ]

    def arm_chain(self, i: int, t: float | None = None) -> np.ndarray:
        """Env i's arm seen from above, body frame (m), shape (5, 2): the mount, the elbow, the wrist,
        the tip (``arm.TIP``) and, last, the tip of the reach the payload is grasped at (NaN without
        a payload still to grasp), at time ``t`` (s; default the env's time now).
        ``ubvms_gym.viz.arm_view.arm_chain`` of this env; a ValueError on a task without an arm."""
        return arm_chain(self.sim, self._arm, i, t)

    def _draw_vehicle(self, img: Image.Image, view: _View, i: int, x: float, y: float, psi: float) -> None:
        sim = self.sim
        draw = ImageDraw.Draw(img)
        rot = _rot(psi)
        cmd = np.asarray(sim.cmd[i], dtype=np.float64).reshape(4, 4)  # (A, f, phi, theta) per flipper
        phase = np.asarray(sim.state[i, 6:10], dtype=np.float64)
        sigma = cmd[:, 0] * np.sin(phase + cmd[:, 2]) + cmd[:, 3]
        forces = np.asarray(sim.info_f[i], dtype=np.float64)
        hinges = self._hinges @ rot.T + (x, y)
        # Earth angle of each blade at its bias (sigma = theta): the blade trails aft of its thrust axis.
        rest = self._axes + psi + math.pi
        draw.polygon(view.px(self._box(x, y, psi, 0.04)), fill=_BODY, outline=_BODY_EDGE, width=_SS)
        nose = np.array([(0.4, 0.0), (0.26, 0.09), (0.26, -0.09)]) @ rot.T + (x, y)
        draw.polygon(view.px(nose), fill=_NOSE, outline=_BODY_EDGE)
        self._draw_fans(img, view, hinges, rest + cmd[:, 3], cmd[:, 0])
        for k in range(4):
            axis = self._axes[k] + psi  # thrust axis, earth
            e = np.array([math.cos(axis), math.sin(axis)])
            h = hinges[k]
            hp = view.px(h)[0]
            bias = rest[k] + cmd[k, 3]
            draw.line([hp, view.px(h + FAN_RADIUS * np.array([math.cos(bias), math.sin(bias)]))[0]],
                      fill=_FLIPPER_RGB[k], width=2 * _SS)  # fmt: skip
            # Blade: hinged at its leading edge, turned by sigma from the thrust axis' rear.
            b = rest[k] + sigma[k]
            dvec, nvec = np.array([math.cos(b), math.sin(b)]), np.array([-math.sin(b), math.cos(b)])
            blade = np.array([h + 0.035 * nvec, h + 0.55 * FIN_LENGTH * dvec + 0.03 * nvec, h + FIN_LENGTH * dvec,
                              h + 0.55 * FIN_LENGTH * dvec - 0.03 * nvec, h - 0.035 * nvec])  # fmt: skip
            draw.polygon(view.px(blade), fill=_FIN, outline=_FIN_EDGE, width=_SS)
            r = 0.03 * view.scale
            draw.ellipse([hp[0] - r, hp[1] - r, hp[0] + r, hp[1] + r], fill=_FIN_EDGE)
            f = float(forces[k]) if math.isfinite(forces[k]) else 0.0
            if abs(f) > 1e-3 * self._f_max:
                tip = view.px(h + THRUST_SCALE * f * e)[0]
                _arrow(draw, hp, tip, _PUSH if f > 0 else _PULL, 2 * _SS, 9 * _SS)

    @staticmethod
    def _draw_fans(img: Image.Image, view: _View, hinges: np.ndarray, bias: np.ndarray, amp: np.ndarray) -> None:
        """Each flipper's sweep ``bias +- amp`` (earth rad) as a translucent fan of radius
        ``FAN_RADIUS`` at its hinge: what the blade covers in a flapping period.

        Blended over the vehicle's square only (an RGBA crop), so the frame costs no full-size
        composite."""
        live = [k for k in range(4) if amp[k] > 1e-3]
        if not live:
            return
        r = FAN_RADIUS * view.scale
        hp = np.array(view.px(hinges))
        lo = np.floor(np.maximum(hp.min(axis=0) - r - 2, 0)).astype(int)
        hi = np.ceil(np.minimum(hp.max(axis=0) + r + 2, img.size)).astype(int)
        if np.any(hi <= lo):
            return
        box = (int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1]))
        layer = Image.new("RGBA", (box[2] - box[0], box[3] - box[1]), (0, 0, 0, 0))
        draw = ImageDraw.Draw(layer)
        alpha = int(round(255 * _FAN_ALPHA))
        for k in live:
            u, v = hp[k] - lo
            # PIL's angles run clockwise on screen from +x, the earth's counter-clockwise (y is up).
            start, end = -math.degrees(bias[k] + amp[k]), -math.degrees(bias[k] - amp[k])
            draw.pieslice([u - r, v - r, u + r, v + r], start, end, fill=(*_FLIPPER_RGB[k], alpha),
                          outline=(*_FLIPPER_RGB[k], 255), width=_SS)  # fmt: skip
        img.paste(Image.alpha_composite(img.crop(box).convert("RGBA"), layer).convert("RGB"), box[:2])

    @staticmethod
    def _draw_current_inset(draw: ImageDraw.ImageDraw, d: np.ndarray) -> None:
        r = 34 * _SS
        cx, cy = _SS * FRAME_WIDTH - r - 14 * _SS, r + 30 * _SS
        draw.rounded_rectangle([cx - r - 10 * _SS, cy - r - 24 * _SS, cx + r + 10 * _SS, cy + r + 26 * _SS],
                               radius=6 * _SS, fill=_PANEL)  # fmt: skip
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], outline=_GRID, width=_SS)
        draw.line([(cx - r, cy), (cx + r, cy)], fill=_GRID, width=_SS)
        draw.line([(cx, cy - r), (cx, cy + r)], fill=_GRID, width=_SS)
        dx, dy = (float(v) if math.isfinite(v) else 0.0 for v in d[:2])
        k = r / CURRENT_FULL_SCALE
        tip = (cx + k * dx, cy - k * dy)
        if math.hypot(dx, dy) * k > 0.5 * _SS:
            _arrow(draw, (cx, cy), tip, _CURRENT, 2 * _SS, 10 * _SS)

    @staticmethod
    def _draw_scale_bar(draw: ImageDraw.ImageDraw, view: _View, f_max: float) -> float:
        length = _nice_length(110 * _SS / view.scale)  # m
        x0, y0 = 16 * _SS, _SS * FRAME_HEIGHT - 22 * _SS
        x1 = x0 + length * view.scale
        draw.rounded_rectangle([x0 - 8 * _SS, y0 - 40 * _SS, x0 + 196 * _SS, y0 + 12 * _SS],
                               radius=6 * _SS, fill=_PANEL)  # fmt: skip
        draw.line([(x0, y0), (x1, y0)], fill=_TEXT, width=2 * _SS)
        for u in (x0, x1):
            draw.line([(u, y0 - 5 * _SS), (u, y0 + 5 * _SS)], fill=_TEXT, width=2 * _SS)
        # Thrust legend: an arrow of f_max / 2 at the same metres-per-newton as the vehicle's arrows.
        ya = y0 - 26 * _SS
        _arrow(draw, (x0, ya), (x0 + 0.5 * f_max * THRUST_SCALE * view.scale, ya), _PUSH, 2 * _SS, 9 * _SS)
        return length

    def _draw_text(
        self,
        draw: ImageDraw.ImageDraw,
        i: int,
        t: float,
        d: np.ndarray,
        scale_m: float,
        finite: bool,
        extra: list[str],
    ) -> None:
        """Top left: time, pose error, ``extra`` (the track lines) and the thrusts; then the insets' labels."""
        sim = self.sim
        err = np.asarray(sim.info_err[i], dtype=np.float64)
        forces = np.asarray(sim.info_f[i], dtype=np.float64)
        font, small = _font(13), _font(11)
        lines = [
            f"t {t:7.2f} s",
            f"e_x {err[0]:+7.3f} m   e_y {err[1]:+7.3f} m",
            f"e_psi {math.degrees(err[2]):+6.1f} deg  |e_xy| {math.hypot(err[0], err[1]):6.3f} m",
            *extra,
            "thrust N  " + "  ".join(f"{n} {f:+.1f}" for n, f in zip(_FLIPPER_NAMES, forces)),
        ]
        if not finite:
            lines.append("state not finite")
        line_h = 17
        width = max(draw.textlength(s, font=font) for s in lines)
        draw.rounded_rectangle([6, 6, 18 + width, 12 + line_h * len(lines)], radius=6, fill=_PANEL)
        for k, s in enumerate(lines):
            draw.text((12, 9 + line_h * k), s, font=font, fill=_TEXT)
        # current inset labels
        r = 34
        cx, cy = FRAME_WIDTH - r - 14, r + 30
        draw.text((cx, cy - r - 8), "current", font=small, fill=_DIM, anchor="mb")
        speed = math.hypot(float(d[0]), float(d[1])) if np.all(np.isfinite(d[:2])) else float("nan")
        label = f"{speed:.2f} m/s"
        if math.isfinite(d[2]) and abs(d[2]) > 1e-4:
            label += f" {d[2]:+.2f} rad/s"
        draw.text((cx, cy + r + 6), label, font=small, fill=_TEXT, anchor="mt")
        # scale bar and thrust legend labels
        x0, y0 = 16, FRAME_HEIGHT - 22
        draw.text((x0 + 118, y0), f"{scale_m:g} m", font=small, fill=_TEXT, anchor="lm")
        draw.text((x0 + 118, y0 - 26), f"{0.5 * self._f_max:g} N thrust", font=small, fill=_TEXT, anchor="lm")

    def _draw_gait_panel(
        self, img: Image.Image, i: int, vehicle: tuple[float, float] | None = None, scale: float = 1.0
    ) -> None:
        """Bottom right, or on the left where the vehicle (its centre ``vehicle`` in supersampled px,
        ``scale`` of them per m) would be under it: per flipper A and theta (deg), f (Hz) and a bar of
        f / freq_max in its colour (``ubvms_gym.viz.gait_panel``)."""
        centre = None if vehicle is None else (vehicle[0] / _SS, vehicle[1] / _SS)
        origin = gait_panel_origin(centre, VEHICLE_REACH * scale / _SS)
        draw_gait_panel(img, np.asarray(self.sim.cmd[i], dtype=np.float64).reshape(4, 4), self._freq_max, origin)


def __getattr__(name: str) -> Any:
    # The recorders moved to ``ubvms_gym.eval`` (they run episodes); their old names still work.
    return _compat.moved_name(__name__, name)


__all__ = ["FRAME_HEIGHT", "FRAME_WIDTH", "Renderer", "save_video"]
