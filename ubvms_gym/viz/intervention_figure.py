"""The intervention figure and the arm's panels of a ``UBVMS-Intervention-v0`` episode.

``arm_channel_acceleration`` is the arm's lumped disturbance in the controllers' channel dynamics
(earth frame; m/s^2, m/s^2, rad/s^2) from the step-mean ``arm_wrench`` (body frame; N, N, N m).
``_arm_panels`` draws an episode's arm row of ``plot_trajectory``: the joints q1-q3 (rad), the arm's
wrench and that acceleration, as stairs over their steps; ``_mark_grasp`` is the grasp's vertical
line. ``plot_intervention`` overlays several entrants on one reach: |e_xy| (mm), e_psi (deg), the
observers' estimates ``d_hat`` against the true lumped disturbance of their channel (the current d:
the arm adds none; mm/s, mrad/s), the arm's wrench and its acceleration, with the arm's motion shaded
(``_shade_reaches``), and a row of the arm itself: its joints against each reach's target
(``_joint_panel``) and the arm seen from above with the target tips (``_arm_top_panel``). Re-exported by ``ubvms_gym.viz.plotting``, their public path.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ubvms_gym.envs.intervention import ARM_OBS_NAMES
from ubvms_gym.envs.registration import INTERVENTION_ENV_ID
from ubvms_gym.envs.track import OBS_NAMES
from ubvms_gym.eval import metrics
from ubvms_gym.eval.trajectory import Trajectory, as_trajectory
from ubvms_gym.sim import arm
from ubvms_gym.sim.params import NOMINAL_ARM, NOMINAL_PLANT, ArmParams, PlantParams
from ubvms_gym.sim.physics import body_to_earth
from ubvms_gym.viz.figure_base import (
    _XYZ,
    Traj,
    _edges,
    _entrant_colors,
    _entrant_styles,
    _new_figure,
    _save,
    drawable,
    is_intervention,
)


def arm_channel_acceleration(traj: Traj, plant: PlantParams = NOMINAL_PLANT) -> np.ndarray:
    """The arm's lumped disturbance in the controllers' channel dynamics, per step, (T, 3), earth frame
    (m/s^2, m/s^2, rad/s^2): ``a_k = J(psi_k) M0^-1 w_k``, with ``w_k`` the step-mean ``arm_wrench``,
    ``M0 = diag(m1, m2, m6)`` of ``plant`` (the nominal model) and ``psi_k`` the heading at the
    step's start. With ``x2 = J(psi) nu``, ``x2' = J (S(r) nu + f(nu)) + J M0^-1 tau + a`` exactly.
    ValueError for a trajectory without ``arm_wrench``."""
    tr = as_trajectory(traj)
    if tr.arm_wrench is None:
        raise ValueError("arm_channel_acceleration needs an intervention trajectory (it has no arm_wrench)")
    m = np.array([plant.m1, plant.m2, plant.m6])
    b = tr.arm_wrench / m
    return np.array([body_to_earth(float(p), *row) for p, row in zip(tr.pose[: tr.steps, 2], b)]).reshape(-1, 3)


def _mark_grasp(axes: Sequence[Axes], tr: Trajectory) -> None:
    """A vertical line at the payload's grasp (s), if there is one."""
    if tr.grasp is None:
        return
    for k, ax in enumerate(axes):
        ax.axvline(tr.grasp, color="0.35", ls="-.", lw=1.0, zorder=0.8, label="grasp" if k == 0 else None)


def _arm_stairs(ax_w: Axes, ax_a: Axes, tr: Trajectory) -> None:
    """The arm wrench (body frame) and its channel acceleration ``arm_channel_acceleration`` (earth), as stairs."""
    edges = _edges(tr)
    assert tr.arm_wrench is not None  # an intervention trajectory: _arm_panels' caller checked
    for j, name in enumerate(("$w_u$ (N)", "$w_v$ (N)", "$w_r$ (N m)")):
        ax_w.stairs(tr.arm_wrench[:, j], edges, color=_XYZ[j], label=name, baseline=None)
    ax_w.set_ylabel("arm wrench (N, N m; body)")
    acc = arm_channel_acceleration(tr)
    for j, name in enumerate(("x (m/s$^2$)", "y (m/s$^2$)", r"$\psi$ (rad/s$^2$)")):
        ax_a.stairs(acc[:, j], edges, color=_XYZ[j], label=name, baseline=None)
    ax_a.set_ylabel("channel acceleration\n(earth)")


def _arm_panels(ax_q: Axes, ax_w: Axes, ax_a: Axes, tr: Trajectory) -> None:
    """The joints q1-q3 (obs 15-17), the arm wrench (body) and its channel acceleration (earth), as stairs."""
    for j in range(3):
        ax_q.plot(tr.t, tr.obs[:, len(OBS_NAMES) + j], color=_XYZ[j], label=ARM_OBS_NAMES[j])
    ax_q.set_ylabel("joint angle (rad)")
    ax_q.set_title("arm joints", fontsize=10)
    _arm_stairs(ax_w, ax_a, tr)
    ax_w.set_title("the arm's wrench on the vehicle, $w = M_0(\\dot\\nu - \\dot\\nu_0)$", fontsize=10)
    ax_a.set_title("its lumped disturbance in the dynamics, $J M_0^{-1} w$", fontsize=10)
    for ax in (ax_q, ax_w, ax_a):
        ax.set_xlabel("t (s)")


def _joint_panel(ax: Axes, tr: Trajectory) -> None:
    """The joints q1-q3 (obs 15-17, solid) and their reach targets q_goal (obs 21-23, dashed), rad."""
    base = len(OBS_NAMES)
    for j in range(3):
        ax.plot(tr.t, tr.obs[:, base + j], color=_XYZ[j], lw=1.6, label=ARM_OBS_NAMES[j])
        ax.plot(tr.t, tr.obs[:, base + 6 + j], color=_XYZ[j], lw=1.0, ls="--", label=f"{ARM_OBS_NAMES[j]} target")
    ax.set_ylabel("joint angle (rad)")
    ax.set_title("the arm's joints (solid) and each reach's target (dashed)", fontsize=10)


def _reach_ends(tr: Trajectory) -> list[int]:
    """Sample indices where a reach ends (the joints' rates, obs 18-20, fall to 0), and the first sample."""
    base = len(OBS_NAMES)
    moving = np.any(tr.obs[:, base + 3 : base + 6] != 0.0, axis=1).astype(int)
    return [0, *(int(k) + 1 for k in np.flatnonzero(np.diff(moving) == -1))]


def _arm_top_panel(ax: Axes, tr: Trajectory, arm_params: ArmParams = NOMINAL_ARM) -> None:
    """The arm seen from above in the body frame (m): the hull, the tip's path over the episode, the
    arm (mount, elbow, wrist, tip; ``ubvms_gym.sim.arm.arm_points``) at the start and at each reach's
    end, and each reach's target tip (star) from the joints' targets q_goal (obs 21-23)."""
    base = len(OBS_NAMES)
    q, goal = tr.obs[:, base : base + 3], tr.obs[:, base + 6 : base + 9]

    def chain(joints: np.ndarray) -> np.ndarray:
        pts = arm.arm_points([*joints, 0.0], np.zeros(4), np.zeros(4), arm_params)[:, :2]
        mount = np.array(arm_params.mount[:2])
        elbow = 2.0 * pts[arm.LINK1] - mount  # arm_points gives the links' centres
        wrist = 2.0 * pts[arm.LINK2] - elbow
        return np.array([mount, elbow, wrist, pts[arm.TIP]])

    hull = np.array([[-0.4, -0.25], [0.4, -0.25], [0.4, 0.25], [-0.4, 0.25], [-0.4, -0.25]])
    ax.fill(hull[:, 0], hull[:, 1], color="0.92", ec="0.5", lw=1.0, label="hull (0.8 m x 0.5 m)")
    tips = np.array([chain(row)[3] for row in q])
    ax.plot(tips[:, 0], tips[:, 1], color="0.45", lw=1.0, label="tip's path")
    ends = _reach_ends(tr)
    shades = np.linspace(0.25, 1.0, len(ends))
    for k, (i, a) in enumerate(zip(ends, shades)):
        c = chain(q[i])
        ax.plot(c[:, 0], c[:, 1], "-o", color="#8c564b", alpha=float(a), lw=2.2, ms=5, mfc="white",
                label="arm at the start, then at each reach's end" if k == 0 else None)  # fmt: skip
    targets = np.unique(np.round(goal, 9), axis=0)
    for k, g in enumerate(targets):
        t_tip = chain(g)[3]
        ax.plot(t_tip[0], t_tip[1], "*", color="k", ms=13, zorder=5, label="reach target (tip)" if k == 0 else None)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, body: forward)")
    ax.set_ylabel("y (m, body: to port)")
    ax.set_title("the arm from above, body frame (its height not drawn)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def _shade_reaches(axes: Sequence[Axes], tr: Trajectory) -> None:
    """Grey bands where the arm moves (a joint rate, obs 18-20, is not 0), labelled once."""
    rates = tr.obs[:, len(OBS_NAMES) + 3 : len(OBS_NAMES) + 6]
    moving = np.any(rates != 0.0, axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], moving.astype(int), [0]])))
    for k, ax in enumerate(axes):
        for j, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
            end = float(tr.t[min(b, len(tr.t) - 1)])
            ax.axvspan(float(tr.t[max(a - 1, 0)]), end, color="0.9", lw=0, zorder=0,
                       label="arm moving" if k == 0 and j == 0 else None)  # fmt: skip


def plot_intervention(
    trajs: Mapping[str, Traj],
    path: str | os.PathLike[str] | None = None,
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
) -> Figure:
    """One intervention episode per entrant (keyed by name, the same schedule): |e_xy| (mm) and e_psi
    (deg), the arm's wrench (body frame; of the first entrant), the observers' estimates ``d_hat``
    against the true lumped disturbance of their channel (the current d: the arm adds none) and the
    arm's lumped disturbance in the dynamics, ``arm_channel_acceleration`` (of the first entrant).

    ``colors``: entrant -> matplotlib colour (default the comparison palette). ValueError without
    episodes or for one that is not an intervention episode."""
    trs = {n: drawable(tr, n) for n, tr in trajs.items()}
    if not trs:
        raise ValueError("plot_intervention needs at least one trajectory")
    other = [n for n, tr in trs.items() if not is_intervention(tr)]
    if other:
        raise ValueError(f"plot_intervention needs UBVMS-Intervention-v0 trajectories; {other} are not")
    colors = _entrant_colors(list(trs), colors)
    styles = _entrant_styles(list(trs))
    first_name, first = next(iter(trs.items()))
    fig = _new_figure((13.0, 13.6))
    grid = fig.add_gridspec(4, 2, height_ratios=(1.0, 1.0, 1.0, 1.15))
    ax_e = fig.add_subplot(grid[0, 0])
    ax_psi, ax_w = (fig.add_subplot(grid[r, 0], sharex=ax_e) for r in (1, 2))
    ax_d, ax_dpsi, ax_a = (fig.add_subplot(grid[r, 1], sharex=ax_e) for r in (0, 1, 2))
    ax_q, ax_top = fig.add_subplot(grid[3, 0], sharex=ax_e), fig.add_subplot(grid[3, 1])
    axes = [ax_e, ax_psi, ax_w, ax_d, ax_dpsi, ax_a, ax_q]
    for name, tr in trs.items():
        ax_e.plot(tr.t, 1e3 * metrics.position_error(tr), color=colors[name], label=name, **styles[name])
        ax_psi.plot(tr.t, np.degrees(tr.pose_error[:, 2]), color=colors[name], label=name, **styles[name])
        if tr.d_hat is not None:
            th = _edges(tr)[: len(tr.d_hat)]
            ax_d.plot(th, 1e3 * tr.d_hat[:, 0], color=colors[name], label=f"{name}: $\\hat d_x$")
            ax_d.plot(th, 1e3 * tr.d_hat[:, 1], color=colors[name], ls="--", label=f"{name}: $\\hat d_y$")
            ax_dpsi.plot(th, 1e3 * tr.d_hat[:, 2], color=colors[name], label=f"{name}: $\\hat d_\\psi$")
    for j, (ax, scale) in enumerate(((ax_d, 1e3), (ax_d, 1e3), (ax_dpsi, 1e3))):
        ax.plot(first.t, scale * first.disturbance[:, j], color="k", ls=":", lw=1.4,
                label="true d (the current)" if j != 1 else None)  # fmt: skip
    ax_e.set_ylabel("|e_xy| (mm)")
    ax_e.set_title("position deviation from the target", fontsize=10)
    ax_psi.set_ylabel("heading error (deg)")
    ax_psi.set_title("heading deviation", fontsize=10)
    _arm_stairs(ax_w, ax_a, first)
    ax_w.set_title(f"the arm's wrench on the vehicle ({first_name})", fontsize=10)
    ax_d.set_ylabel("x, y (mm/s; earth)")
    ax_d.set_title("the observer's estimate against the true lumped disturbance of its channel", fontsize=10)
    ax_dpsi.set_ylabel(r"$\psi$ (mrad/s)")
    ax_dpsi.set_title("the same, heading", fontsize=10)
    ax_a.set_title(
        "the arm's lumped disturbance in the dynamics, $J M_0^{-1} w$\n(the paper's observer does not see it)",
        fontsize=10,
    )
    _joint_panel(ax_q, first)
    _shade_reaches(axes, first)
    _mark_grasp(axes, first)
    for ax in axes:
        ax.axhline(0.0, color="0.6", lw=0.8, zorder=0.9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=2)
    for ax in (ax_a, ax_q):
        ax.set_xlabel("t (s)")
    _arm_top_panel(ax_top, first)
    ax_e.set_xlim(float(first.t[0]), float(first.t[-1]))
    fig.suptitle(title if title is not None else f"{INTERVENTION_ENV_ID}: a reach", fontsize=12)
    _save(fig, path)
    return fig


__all__ = ["arm_channel_acceleration", "plot_intervention"]
