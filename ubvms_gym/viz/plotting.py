"""Figures of recorded episodes: one episode in detail, or several entrants on one scenario.

Both functions take ``ubvms_gym.eval.Trajectory``s (from ``record_trajectory``, ``rollout`` or
``run``; the old trajectory dicts still work, with a DeprecationWarning). Samples are drawn at their
times, step quantities (wrench, thrust, reward) as stairs over their control period, the estimate
``d_hat`` at the start of its step. The metrics box is ``summary``, computed by
``ubvms_gym.eval.metrics``. Figures are made without pyplot (Agg canvas), so nothing is shown and
nothing is kept by pyplot's global state; ``path`` saves a PNG, or the format of its suffix if
matplotlib knows it (another suffix is a ValueError naming the known ones), atomically.

A ``UBVMS-Track-v0`` trajectory (its observation has the reference's rate and acceleration) is drawn
with its reference: the path panel shows the reference's curve over the episode (the moving target
``pose + pose_error``) and its pose at the end, the error panel the along- and cross-track errors,
and the tables add them. Station trajectories are drawn as before. ``plot_tracking`` overlays
several seeds of several entrants on one reference (paths and |e_xy| over time).

A ``UBVMS-Intervention-v0`` trajectory (it has ``arm_wrench``) adds a row: the joints q1-q3, the arm's
wrench ``arm_wrench`` (body frame) and the arm's lumped disturbance in the channel dynamics,
``arm_channel_acceleration``; its disturbance panel is the observer's channel, where the true lumped
disturbance is the current d alone (docs/manipulator.md, "Seeing it"). The grasp is a vertical line.
``plot_intervention`` overlays several entrants on one reach.

This module holds the one-episode and the comparison figures; its rooms are
``ubvms_gym.viz.figure_base`` (the trajectory predicates, ``reference_path`` and the figure helpers
all the figures share), ``ubvms_gym.viz.tracking_figure`` (``plot_tracking``) and
``ubvms_gym.viz.intervention_figure`` (``plot_intervention``, ``arm_channel_acceleration`` and the
arm's panels); their public names are importable from here as before.
"""

from __future__ import annotations

import inspect
import math
import os
from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.table import Table
from matplotlib.transforms import Bbox, ScaledTranslation

from ubvms_gym.envs.registration import ENV_ID, INTERVENTION_ENV_ID, TRACK_ENV_ID
from ubvms_gym.eval import metrics
from ubvms_gym.eval.trajectory import Trajectory, as_trajectory
from ubvms_gym.sim.params import NOMINAL_FLIPPERS
from ubvms_gym.viz.figure_base import (
    _PALETTE,
    _XYZ,
    Traj,
    _edges,
    _entrant_styles,
    _fit_table,
    _label,
    _line_only,
    _new_figure,
    _references,
    _save,
    drawable,
    is_intervention,
    is_track,
    reference_path,
)
from ubvms_gym.viz.intervention_figure import _arm_panels, _mark_grasp, arm_channel_acceleration, plot_intervention
from ubvms_gym.viz.style import FLIPPER_COLOURS, FLIPPER_NAMES
from ubvms_gym.viz.tracking_figure import plot_tracking

_FLIPPERS = tuple(zip(FLIPPER_NAMES, FLIPPER_COLOURS))
#: Start (s) of the window of the tracking maximum: ``metrics.max_tracking_error``'s default.
_TRACK_START: float = inspect.signature(metrics.max_tracking_error).parameters["start"].default


def _grid(fig: Figure, gait: bool = False, extra: int = 0) -> tuple[list[Axes], Axes, Axes]:
    """A 3 x 2 grid of time panels sharing x (column-major), the x-y path and a table box.

    ``gait``: a row of three more time panels (amplitude, frequency, bias); ``extra`` more such rows
    (the arm's) after it; their panels are appended to the panel list, all sharing the time axis.
    """
    rows = 3 + int(gait) + extra
    gs = fig.add_gridspec(rows, 3, width_ratios=(1.0, 1.0, 1.05))
    first = fig.add_subplot(gs[0, 0])
    cells = [(1, 0), (2, 0), (0, 1), (1, 1), (2, 1)] + [(r, c) for r in range(3, rows) for c in range(3)]
    panels = [first] + [fig.add_subplot(gs[r, c], sharex=first) for r, c in cells]
    return panels, fig.add_subplot(gs[0:2, 2]), fig.add_subplot(gs[2, 2])


def _shade_events(axes: list[Axes], tr: Trajectory) -> None:
    """Grey band over ``[onset, offset]`` (s), the first step/impulse disturbance, if there is one."""
    if tr.onset is None:
        return
    end = float(tr.t[-1]) if tr.offset is None or not math.isfinite(tr.offset) else float(tr.offset)
    for k, ax in enumerate(axes):
        ax.axvspan(float(tr.onset), end, color="0.88", lw=0, zorder=0, label="disturbance active" if k == 0 else None)


def summary(traj: Traj) -> dict[str, float]:
    """Scalar metrics of one episode, by ``ubvms_gym.eval.metrics`` (samples k >= 1).

    ``rms_exy`` RMS |e_xy| (m), ``max_exy`` max |e_xy| (m), ``final_exy`` |e_xy| at the end (m),
    ``iae`` (m s), ``rms_epsi_deg`` RMS e_psi (deg), ``rms_force`` RMS |(tau_u, tau_v)| over the
    steps (N), ``return``, ``duration`` (s). A track episode adds ``max_track`` (max |e_xy| from
    5 s, m), ``rms_along`` and ``rms_cross`` (m): ``metrics.max_tracking_error``, ``rms_along_track``
    and ``rms_cross_track``.
    """
    tr = as_trajectory(traj)
    w = tr.wrench
    track = {}
    if is_track(tr):
        track = {
            "max_track": metrics.max_tracking_error(tr),
            "rms_along": metrics.rms_along_track(tr),
            "rms_cross": metrics.rms_cross_track(tr),
        }
    return {
        "rms_exy": metrics.rms_position(tr),
        "max_exy": metrics.max_deviation(tr, start=0.0),
        "final_exy": float(metrics.position_error(tr)[-1]),
        "iae": metrics.iae(tr),
        "rms_epsi_deg": math.degrees(metrics.rms_heading(tr)),
        "rms_force": float(np.sqrt(np.mean(np.sum(w[:, :2] ** 2, axis=1)))) if len(w) else 0.0,
        "return": metrics.episode_return(tr),
        "duration": float(tr.t[-1] - tr.t[0]),
        **track,
    }


def _heading_marks(pose: np.ndarray, t: np.ndarray) -> list[int]:
    """Sample indices for heading arrows: every ~2 s, skipping places already marked."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    idx: list[int] = []
    for k in range(0, len(pose), max(1, int(round(2.0 / dt)))):
        if not idx or np.hypot(*(pose[k, :2] - pose[idx[-1], :2])) > 0.05:
            idx.append(k)
    return idx


#: Heading arrows' length (m) in the path panel: the vehicle's and the target's (quiver scales 6 and 4).
_ARROW, _TARGET_ARROW = 1.0 / 6.0, 1.0 / 4.0


def _path_limits(xy: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y limits (m) around the points ``xy`` (N, 2): their box with a margin of 8% of its larger
    side (at least 5 cm), the shorter side widened to at least 40% of the longer (equal aspect)."""
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = hi - lo
    big = float(max(np.max(span), 0.1))
    half = np.maximum(span, 0.4 * big) / 2.0 + max(0.08 * big, 0.05)
    centre = (lo + hi) / 2.0
    return (float(centre[0] - half[0]), float(centre[0] + half[0])), (
        float(centre[1] - half[1]),
        float(centre[1] + half[1]),
    )


def _path_panel(
    ax: Axes,
    trajs: Mapping[str, Trajectory],
    colors: Mapping[str, str],
    styles: Mapping[str, dict[str, object]] | None = None,
) -> None:
    """x-y paths with start (circle), end (square), headings every ~2 s and the target pose (star);
    for track trajectories the reference over the episode (dashed) and its pose at the end (star).
    ``styles``: each entrant's line style (``_entrant_styles``; default solid). The view is zoomed to
    the paths, the marks and the arrows' tips (``_path_limits``)."""
    first = next(iter(trajs.values()))
    target = first.target
    refs = _references(list(trajs.values())) if is_track(first) else []
    for k, ref in enumerate(refs):
        ax.plot(ref[:, 0], ref[:, 1], color="k", lw=1.1, ls="--", label="reference" if k == 0 else None)
    # Solid paths (dashed is the reference's): the entrants differ by width and marks here.
    styles = {
        n: {k: v for k, v in st.items() if k != "ls"} for n, st in (styles or {n: {"lw": 1.6} for n in trajs}).items()
    }
    tips = []
    for name, tr in trajs.items():
        pose, c = tr.pose, colors[name]
        ax.plot(pose[:, 0], pose[:, 1], color=c, label=name if len(trajs) > 1 else "path", **styles[name])  # type: ignore[arg-type]
        ax.plot(*pose[0, :2], "o", color=c, ms=6, mfc="white", zorder=4)
        ax.plot(*pose[-1, :2], "s", color=c, ms=6, zorder=4)
        idx = _heading_marks(pose, tr.t)
        ax.quiver(pose[idx, 0], pose[idx, 1], np.cos(pose[idx, 2]), np.sin(pose[idx, 2]), color=c,
                  angles="xy", scale_units="xy", scale=1.0 / _ARROW, width=0.006, alpha=0.8)  # fmt: skip
        tips.append(pose[idx, :2] + _ARROW * np.column_stack([np.cos(pose[idx, 2]), np.sin(pose[idx, 2])]))
    marks = [ref[-1] for ref in refs] if refs else [target]
    tips += [m[None, :2] + _TARGET_ARROW * np.array([[math.cos(m[2]), math.sin(m[2])]]) for m in marks]
    xy = np.concatenate(
        [tr.pose[:, :2] for tr in trajs.values()] + [r[:, :2] for r in refs] + [m[None, :2] for m in marks] + tips
    )
    (x0, x1), (y0, y1) = _path_limits(xy)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    for k, m in enumerate(marks):
        label = ("reference at the end" if refs else "target") if k == 0 else None
        ax.plot(m[0], m[1], "*", color="k", ms=14, label=label, zorder=5)
        ax.quiver([m[0]], [m[1]], [math.cos(m[2])], [math.sin(m[2])], color="k",
                  angles="xy", scale_units="xy", scale=1.0 / _TARGET_ARROW, width=0.008)  # fmt: skip
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m, earth)")
    ax.set_ylabel("y (m, earth)")
    what = "path against the reference (dashed)\n" if refs else "path "  # two lines: the panel is narrow
    ax.set_title(f"{what}(o start, \u25a0 end, arrows heading)", fontsize=10)
    ax.grid(alpha=0.3)
    # Under the x label (0.45 inch below the panel, whatever its zoomed height), off the paths.
    below = ax.transAxes + ScaledTranslation(0.0, -0.45, ax.figure.dpi_scale_trans)  # type: ignore[union-attr]
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=below, ncol=2, frameon=False)


# --- one episode ------------------------------------------------------------------------------


def _error_panels(ax_e: Axes, ax_psi: Axes, tr: Trajectory) -> None:
    """Position error (e_x, e_y; along- and cross-track for a track episode), |e_xy| and e_psi."""
    err = tr.pose_error
    if is_track(tr):
        along, cross = metrics.along_cross_track(tr)
        ax_e.plot(tr.t, along, color=_XYZ[0], label="along-track")
        ax_e.plot(tr.t, cross, color=_XYZ[1], label="cross-track")
        ax_e.plot(tr.t, metrics.position_error(tr), color="k", lw=1.0, ls="--", label="$|e_{xy}|$")
        ax_e.set_ylabel("position error (m)")
        ax_e.set_title("tracking error = reference - pose", fontsize=10)
    else:
        ax_e.plot(tr.t, err[:, 0], color=_XYZ[0], label="$e_x$")
        ax_e.plot(tr.t, err[:, 1], color=_XYZ[1], label="$e_y$")
        ax_e.plot(tr.t, metrics.position_error(tr), color="k", lw=1.0, ls="--", label="$|e_{xy}|$")
        ax_e.set_ylabel("position error (m, earth)")
        ax_e.set_title("pose error = target - pose", fontsize=10)
    ax_psi.plot(tr.t, np.degrees(err[:, 2]), color=_XYZ[2], label=r"$e_\psi$")
    ax_psi.set_ylabel("heading error (deg)")


def _disturbance_panel(ax: Axes, tr: Trajectory) -> None:
    """The true current d and, dashed, the policy's estimate d_hat (at the start of each step)."""
    dist, d_hat = tr.disturbance, tr.d_hat
    ax.plot(tr.t, dist[:, 0], color=_XYZ[0], label="$d_x$ (m/s)")
    ax.plot(tr.t, dist[:, 1], color=_XYZ[1], label="$d_y$ (m/s)")
    if np.any(dist[:, 2] != 0):
        ax.plot(tr.t, dist[:, 2], color=_XYZ[2], label=r"$d_\psi$ (rad/s)")
    if d_hat is not None:
        th = _edges(tr)[: len(d_hat)]
        for j, name in enumerate(("x", "y", r"\psi")):
            if j < 2 or np.any(d_hat[:, 2] != 0) or np.any(dist[:, 2] != 0):
                ax.plot(th, d_hat[:, j], color=_XYZ[j], ls="--", lw=1.2, label=rf"$\hat d_{{{name}}}$")
    ax.set_ylabel("kinematic disturbance\n(m/s, rad/s; earth)")
    title = "true current d" + (" and estimate (dashed)" if d_hat is not None else "")
    ax.set_title(
        title + ("\n(the observer's channel: the arm adds nothing)" if is_intervention(tr) else ""), fontsize=10
    )
    ax.set_xlabel("t (s)")


def _actuation_panels(ax_w: Axes, ax_f: Axes, tr: Trajectory) -> None:
    """Step-mean body wrench and flipper thrusts against their limit, as stairs."""
    edges = _edges(tr)
    for j, name in enumerate((r"$\tau_u$ (N)", r"$\tau_v$ (N)", r"$\tau_r$ (N m)")):
        ax_w.stairs(tr.wrench[:, j], edges, color=_XYZ[j], label=name, baseline=None)
    ax_w.set_ylabel("body wrench (N, N m)")
    ax_w.set_title("applied mean wrench per step", fontsize=10)
    f_max = NOMINAL_FLIPPERS.f_max
    for k, (name, c) in enumerate(_FLIPPERS):
        ax_f.stairs(tr.flipper_forces[:, k], edges, color=c, label=name, baseline=None)
    for s in (-f_max, f_max):
        ax_f.axhline(s, color="0.5", ls=":", lw=1.0)
    ax_f.set_ylabel("flipper thrust (N)")
    ax_f.set_title(f"mean thrust per flipper (limit \u00b1{f_max:g} N)", fontsize=10)


#: The gait panels: (column of the parameter in a flipper's four, name, unit, deg per rad or 1,
#: limit of ``NOMINAL_FLIPPERS``, symmetric limit).
_GAIT = (
    (0, "amplitude A", "deg", math.degrees(1.0), "amp_max", False),
    (1, "frequency f", "Hz", 1.0, "freq_max", False),
    (3, r"bias $\theta$", "deg", math.degrees(1.0), "bias_max", True),
)


def _gait_panels(axes: list[Axes], params: np.ndarray, edges: np.ndarray) -> None:
    """Each flipper's applied amplitude, frequency and bias per step (``params`` (T, 16) as
    ``Trajectory.flipper_params``) as stairs in the flippers' colours, against the limits (dotted).
    The phase is left out: it only shifts a flipper's flapping in time within a period."""
    for ax, (col, name, unit, scale, limit, symmetric) in zip(axes, _GAIT):
        for k, (flipper, c) in enumerate(_FLIPPERS):
            ax.stairs(scale * params[:, 4 * k + col], edges, color=c, label=flipper, baseline=None)
        top = scale * getattr(NOMINAL_FLIPPERS, limit)
        for s in (-top, top) if symmetric else (top,):
            ax.axhline(s, color="0.5", ls=":", lw=1.0)
        ax.set_ylabel(f"{name} ({unit})")
        sign = "\u00b1" if symmetric else ""
        ax.set_title(f"{name.split()[0]} per flipper (limit {sign}{top:.3g} {unit})", fontsize=10)
        ax.set_xlabel("t (s)")


def _reward_panel(ax: Axes, tr: Trajectory) -> None:
    edges = _edges(tr)
    ax.stairs(tr.reward, edges, color="0.3", label="reward per step", baseline=None)
    ax.set_ylabel("reward")
    ax_ret = ax.twinx()
    ax_ret.plot(edges, np.concatenate([[0.0], np.cumsum(tr.reward)]), color="#8c564b", label="return so far")
    ax_ret.set_ylabel("return", color="#8c564b")
    ax.set_xlabel("t (s)")
    ax.set_title("reward and return", fontsize=10)
    lines = ax.get_legend_handles_labels()[0] + ax_ret.get_legend_handles_labels()[0]
    ax.legend(lines, [str(h.get_label()) for h in lines], fontsize=8, loc="lower left")


def _summary_table(ax: Axes, tr: Trajectory) -> None:
    m = summary(tr)
    rows = [
        ("entrant", tr.entrant or "-"),
        ("scenario", tr.scenario or "-"),
        ("seed", "-" if tr.seed is None else str(tr.seed)),
        ("duration", f"{m['duration']:.2f} s ({tr.steps} steps)"),
        ("RMS |e_xy|", f"{m['rms_exy']:.3f} m"),
        ("max / final |e_xy|", f"{m['max_exy']:.3f} / {m['final_exy']:.3f} m"),
        ("IAE", f"{m['iae']:.3f} m s"),
        ("RMS |e_psi|", f"{m['rms_epsi_deg']:.2f} deg"),
        ("RMS |(tau_u, tau_v)|", f"{m['rms_force']:.2f} N"),
        ("return", f"{m['return']:.3f}"),
    ]
    if "rms_along" in m:
        rows[5:5] = [
            (f"max |e_xy| from {_TRACK_START:g} s", f"{m['max_track']:.3f} m"),
            ("RMS along / cross", f"{m['rms_along']:.3f} / {m['rms_cross']:.3f} m"),
        ]
    ax.axis("off")
    table = ax.table(cellText=[[v] for _, v in rows], rowLabels=[k for k, _ in rows], loc="center",
                     colWidths=[0.6], edges="horizontal")  # fmt: skip
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    table.scale(1.0, 1.2)


def plot_trajectory(traj: Traj, path: str | os.PathLike[str] | None = None, title: str | None = None) -> Figure:
    """One episode: pose error, heading error, disturbance (and estimate), wrench, flipper forces,
    return, the x-y path with the target and a metrics box; with ``flipper_params`` recorded, a
    fourth row of the gait (each flipper's amplitude, frequency and bias). Saved to ``path`` if given.
    ValueError for a trajectory with non-finite values drawn (``figure_base.drawable``)."""
    tr = drawable(traj)
    gait = tr.flipper_params is not None
    arm_row = is_intervention(tr)
    fig = _new_figure((14.0, 8.6 + 2.6 * (int(gait) + int(arm_row))))
    panels, ax_xy, ax_txt = _grid(fig, gait, int(arm_row))
    (ax_e, ax_psi, ax_d, ax_w, ax_f, ax_r), ax_gait = panels[:6], panels[6 : 9 if gait else 6]
    ax_arm = panels[9 if gait else 6 :]
    if arm_row:
        _arm_panels(ax_arm[0], ax_arm[1], ax_arm[2], tr)
        _mark_grasp([ax_e, ax_psi, ax_d, ax_w, ax_f, *ax_arm], tr)
    _error_panels(ax_e, ax_psi, tr)
    _disturbance_panel(ax_d, tr)
    _actuation_panels(ax_w, ax_f, tr)
    _reward_panel(ax_r, tr)
    if tr.flipper_params is not None:
        _gait_panels(ax_gait, tr.flipper_params, _edges(tr))
    _shade_events([ax_d, ax_e, ax_psi, ax_w, ax_f, ax_r, *ax_gait], tr)
    for ax in (ax_e, ax_psi, ax_d, ax_w, ax_f, *ax_gait, *ax_arm):
        ax.axhline(0.0, color="0.6", lw=0.8, zorder=0.9)  # under the stairs (patches, zorder 1): a zero gait shows
        ax.grid(alpha=0.3)
    for ax in (ax_e, ax_psi, ax_d, ax_w, ax_f, *ax_gait[:1], *ax_arm):  # the flippers' colours: one legend of the gait
        ax.legend(fontsize=8, loc="best", ncol=2)
    ax_r.grid(alpha=0.3)
    ax_e.set_xlim(tr.t[0], tr.t[-1])
    _path_panel(ax_xy, {"path": tr}, {"path": "#1f77b4"})
    _summary_table(ax_txt, tr)
    env_id = TRACK_ENV_ID if is_track(tr) else INTERVENTION_ENV_ID if arm_row else ENV_ID
    fig.suptitle(title if title is not None else f"{env_id} episode ({_label(tr)})", fontsize=12)
    _save(fig, path)
    return fig


# --- several entrants -------------------------------------------------------------------------


def _comparison_lines(axes: list[Axes], trajs: Mapping[str, Trajectory], colors: Mapping[str, str]) -> None:
    """|e_xy|, e_psi, the wrench per axis and each entrant's |d_hat_xy| (dashed), per entrant."""
    ax_e, ax_tu, ax_tr, ax_psi, ax_tv, ax_d = axes
    styles = _entrant_styles(list(trajs))
    for n, tr in trajs.items():
        c, edges, st = colors[n], _edges(tr), styles[n]
        ax_e.plot(tr.t, metrics.position_error(tr), color=c, label=n, **st)
        ax_psi.plot(tr.t, np.degrees(tr.pose_error[:, 2]), color=c, label=n, **st)
        for ax, j in ((ax_tu, 0), (ax_tv, 1), (ax_tr, 2)):
            ax.stairs(tr.wrench[:, j], edges, color=c, label=n, baseline=None, alpha=0.85, **_line_only(st))
        if tr.d_hat is not None:
            dh = tr.d_hat
            ax_d.plot(edges[: len(dh)], np.hypot(dh[:, 0], dh[:, 1]), color=c, ls="--", lw=1.2,
                      marker=st["marker"], markevery=st["markevery"], ms=4.0,
                      label=rf"$|\hat d_{{xy}}|$ {n}")  # fmt: skip
    # The scenario's true current, from each entrant (identical when the seeds match).
    seen: list[np.ndarray] = []
    for n, tr in trajs.items():
        d = tr.disturbance
        if any(len(s) == len(d) and np.allclose(s, d) for s in seen):
            continue
        seen.append(d)
        lab = "true |d_xy|" if len(seen) == 1 else f"true |d_xy| ({n})"
        ax_d.plot(tr.t, np.hypot(d[:, 0], d[:, 1]), color="k", lw=1.6 if len(seen) == 1 else 1.0, label=lab)


def _comparison_labels(axes: list[Axes], first: Trajectory, t_end: float) -> None:
    ax_e, ax_tu, ax_tr, ax_psi, ax_tv, ax_d = axes
    for ax, ylabel, title in (
        (ax_e, "|e_xy| (m)", "position error"),
        (ax_psi, "heading error (deg)", "heading error"),
        (ax_tu, r"$\tau_u$ (N)", "surge force"),
        (ax_tv, r"$\tau_v$ (N)", "sway force"),
        (ax_tr, r"$\tau_r$ (N m)", "yaw moment"),
        (ax_d, "current speed (m/s, earth)", "disturbance (estimates dashed)"),
    ):
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="0.6", lw=0.8)
    for ax in (ax_tr, ax_d):
        ax.set_xlabel("t (s)")
    _shade_events([ax_d, ax_e, ax_psi, ax_tu, ax_tv, ax_tr], first)
    ax_e.legend(fontsize=8, loc="best")
    ax_d.legend(fontsize=7, loc="best")
    ax_e.set_xlim(0.0, t_end)


def _wrap_name(name: str, width: int = 16) -> str:
    """``name`` on two lines, broken after its last ``_`` within ``width`` characters, if longer."""
    cut = name.rfind("_", 0, width)
    return name if len(name) <= width or cut < 1 else f"{name[: cut + 1]}\n{name[cut + 1 :]}"


def _comparison_table(ax: Axes, trajs: Mapping[str, Trajectory], colors: Mapping[str, str]) -> Table:
    """One row of ``summary`` per entrant, the name cell in the entrant's colour; returns the table."""
    ax.axis("off")
    header = ["entrant", "RMS |e_xy|\nm", "IAE\nm s", "final |e_xy|\nm", "RMS e_psi\ndeg", "return"]
    keys = ["rms_exy", "iae", "final_exy", "rms_epsi_deg", "return"]
    if all(is_track(tr) for tr in trajs.values()):  # the tracking errors instead of IAE and the final error
        header[1:5] = ["RMS |e_xy|\nm", f"max |e_xy| m\nfrom {_TRACK_START:g} s", "RMS along\ntrack m",
                       "RMS cross\ntrack m", "RMS e_psi\ndeg"]  # fmt: skip
        keys[1:3] = ["max_track", "rms_along", "rms_cross"]
    cells = []
    for n, tr in trajs.items():
        m = summary(tr)
        cells.append([_wrap_name(n), *(f"{m[k]:.2f}" if k == "rms_epsi_deg" else f"{m[k]:.3f}" for k in keys)])
    # In its box: the columns sized to their text, then scaled together to the axes' width.
    height = min(1.0, 0.16 * (len(cells) + 1.5))
    table = ax.table(
        cellText=cells, colLabels=header, edges="horizontal", bbox=Bbox.from_bounds(0.0, 1.0 - height, 0.96, height)
    )
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.auto_set_column_width(list(range(len(header))))
    for k, n in enumerate(trajs):
        cell = table[(k + 1, 0)]
        cell.visible_edges = "closed"
        cell.set_facecolor(colors[n])
        cell.set_edgecolor("white")
        cell.get_text().set_color("white")
        cell.get_text().set_fontweight("bold")
    return table


def plot_comparison(
    trajs: Mapping[str, Traj], path: str | os.PathLike[str] | None = None, title: str | None = None
) -> Figure:
    """Several entrants on one scenario, keyed by entrant name: |e_xy|, e_psi, the wrench per axis, the
    true disturbance (and each entrant's estimate, dashed), the x-y paths and a metrics table."""
    if not trajs:
        raise ValueError("plot_comparison needs at least one trajectory")
    trs = {n: drawable(tr, n) for n, tr in trajs.items()}
    colors = {n: _PALETTE[k % len(_PALETTE)] for k, n in enumerate(trs)}
    fig = _new_figure((14.0, 9.0))
    axes, ax_xy, ax_txt = _grid(fig)
    first = next(iter(trs.values()))
    _comparison_lines(axes, trs, colors)
    _comparison_labels(axes, first, max(float(tr.t[-1]) for tr in trs.values()))
    _path_panel(ax_xy, trs, colors, _entrant_styles(list(trs)))
    table = _comparison_table(ax_txt, trs, colors)
    default = (TRACK_ENV_ID if is_track(first) else ENV_ID) + (f": {first.scenario}" if first.scenario else "")
    if first.seed is not None:
        default += f", seed {first.seed}"
    fig.suptitle(title if title is not None else default, fontsize=12)
    _fit_table(fig, table)
    _save(fig, path)
    return fig


__all__ = [
    "arm_channel_acceleration",
    "is_intervention",
    "is_track",
    "plot_comparison",
    "plot_intervention",
    "plot_tracking",
    "plot_trajectory",
    "reference_path",
    "summary",
]
