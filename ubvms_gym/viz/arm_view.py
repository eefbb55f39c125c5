"""The arm in a ``UBVMS-Intervention-v0`` frame: its top-down projection and its text lines.

``arm_chain`` is the arm seen from above in the vehicle's body frame (m): its three links from the
mount through the elbow and the wrist to the tip (``ubvms_gym.sim.arm.arm_points`` at the joints the
schedule prescribes at a time, ``manipulation.schedule_at``) and the tip of the reach a payload still
to grasp is taken at (its target, in the vehicle's frame now: the kernel takes it at rest wherever
the tip then is). ``draw_arm`` draws it over the hull, in the earth frame via the vehicle's pose:
links ``ARM_WIDTH`` wide, a dot of ``JOINT_RADIUS`` per joint and the gripper's of ``TIP_RADIUS`` at
``arm.TIP`` (m), a held payload as a filled disc of its diameter at the tip and one still to grasp
as a dashed ring at its reach's tip. ``arm_lines`` gives the joints (rad), the step-mean arm wrench
``info["arm_wrench"]`` (body frame; N, N, N m) and the payload's state. ``ubvms_gym.viz.render``
calls them (``Renderer.arm_chain`` is ``arm_chain`` of its env); this module imports only the canvas.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from PIL import ImageDraw

from ubvms_gym.sim import arm
from ubvms_gym.sim.manipulation import (
    B_DUR,
    B_Q,
    B_START,
    BLOCK,
    H_COUNT,
    H_HELD,
    H_PICK,
    H_PMASS,
    N_HEADER,
    schedule_at,
)
from ubvms_gym.sim.params import ArmParams
from ubvms_gym.viz.canvas import _ARM, _ARM_EDGE, _JOINT, _PAYLOAD, _SS, _TIP, _dashed, _rot, _View

ARM_WIDTH = 0.035  # m, drawn width of a link (the arm's 0.05 m rods, thinner so the joints show)
JOINT_RADIUS = 0.022  # m, the joints' dots
TIP_RADIUS = 0.02  # m, the gripper's dot at ``arm.TIP``


def arm_chain(sim: Any, a: ArmParams | None, i: int, t: float | None = None) -> np.ndarray:
    """Env i's arm seen from above, body frame (m), shape (5, 2): the mount, the elbow, the wrist,
    the tip (``arm.TIP``) and, last, the tip of the reach the payload is grasped at (NaN without
    a payload still to grasp), at time ``t`` (s; default the env's time now). ``a`` is the arm of
    ``sim``'s task (``sim.config.manipulator.arm``), None on a task without one: a ValueError."""
    if a is None:
        raise ValueError(f"the arm is drawn on a task with an arm only, this is the {sim.config.task!r} task")
    t = float(sim.state[i, 10]) if t is None else float(t)
    j = schedule_at(sim.arm, i, sim.arow, t)
    pts = arm.arm_points([*j[:3], 0.0], [*j[3:6], 0.0], [*j[6:9], 0.0], a)[:, :2]
    # arm_points gives the links' centres: each link's far end is twice its centre from its near end.
    mount = np.array(a.mount[:2])
    elbow = 2.0 * pts[arm.LINK1] - mount
    wrist = 2.0 * pts[arm.LINK2] - elbow
    ghost = np.full(2, np.nan)
    row = sim.arm[i]
    if row[H_HELD] == 0.0 and math.isfinite(row[H_PICK]):
        # The payload is grasped at the end of one reach (manipulation.draw_schedule): that one's target.
        starts = N_HEADER + BLOCK * np.arange(int(row[H_COUNT]))
        o = int(starts[np.argmin(np.abs(row[starts + B_START] + row[starts + B_DUR] - row[H_PICK]))])
        q = row[o + B_Q : o + B_Q + 3]
        ghost = arm.arm_points([*q, 0.0], np.zeros(4), np.zeros(4), a)[arm.TIP, :2]
    return np.array([mount, elbow, wrist, pts[arm.TIP], ghost])


def draw_arm(
    draw: ImageDraw.ImageDraw, view: _View, sim: Any, a: ArmParams, i: int, x: float, y: float, psi: float, t: float
) -> None:
    """The arm's links, joints and tip and the payload, over the hull (earth frame via the
    vehicle's pose ``x, y`` (m), ``psi`` (rad)) at time ``t`` (s), in ``view``'s supersampled px."""
    chain = arm_chain(sim, a, i, t)
    earth = chain @ _rot(psi).T + (x, y)
    links = view.px(earth[:4])
    w = max(round(ARM_WIDTH * view.scale), _SS)
    draw.line(links, fill=_ARM_EDGE, width=w + 2 * _SS, joint="curve")
    draw.line(links, fill=_ARM, width=w, joint="curve")
    r = JOINT_RADIUS * view.scale
    for u, v in links[:3]:
        draw.ellipse([u - r, v - r, u + r, v + r], fill=_JOINT, outline=_ARM_EDGE, width=_SS)
    diameter = a.payload_diameter
    held = sim.arm[i, H_HELD] != 0.0
    u, v = links[3]
    if held:
        rp = 0.5 * diameter * view.scale
        draw.ellipse([u - rp, v - rp, u + rp, v + rp], fill=_PAYLOAD, outline=_ARM_EDGE, width=_SS)
    r = TIP_RADIUS * view.scale
    draw.ellipse([u - r, v - r, u + r, v + r], fill=_TIP, outline=_ARM_EDGE, width=_SS)
    if not held and np.all(np.isfinite(earth[4])):
        gu, gv = view.px(earth[4])[0]
        rp = 0.5 * diameter * view.scale
        n = 16
        ring = [(gu + rp * math.cos(2 * math.pi * k / n), gv + rp * math.sin(2 * math.pi * k / n)) for k in range(n)]
        _dashed(draw, ring, _PAYLOAD, _SS, 3 * _SS, 3 * _SS)


def arm_lines(sim: Any, i: int, t: float) -> list[str]:
    """The intervention frame's text at time ``t`` (s): the joints (rad), the step-mean arm wrench
    (body frame; N, N, N m) and the payload."""
    q = schedule_at(sim.arm, i, sim.arow, t)[:3]
    w = np.asarray(sim.info_arm[i], dtype=np.float64)
    row = sim.arm[i]
    if row[H_HELD] != 0.0:
        payload = f"payload {row[H_PMASS]:.2f} kg held"
    elif math.isfinite(row[H_PICK]):
        payload = f"payload {row[H_PMASS]:.2f} kg at {row[H_PICK]:.2f} s"
    else:
        payload = "no payload"
    return [
        "arm q " + " ".join(f"{v:+.2f}" for v in q) + f" rad  {payload}",
        "arm w " + " ".join(f"{v:+6.2f}" for v in w) + " N N Nm",
    ]


__all__ = ["ARM_WIDTH", "JOINT_RADIUS", "TIP_RADIUS", "arm_chain", "arm_lines", "draw_arm"]
