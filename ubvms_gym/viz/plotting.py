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
"""

from __future__ import annotations

import inspect
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ubvms_gym.envs.intervention import ARM_OBS_NAMES
from ubvms_gym.envs.registration import ENV_ID, INTERVENTION_ENV_ID, TRACK_ENV_ID
from ubvms_gym.envs.track import OBS_NAMES, REFERENCE_OBS_NAMES
from ubvms_gym.eval import metrics
from ubvms_gym.eval.trajectory import Trajectory, as_trajectory
from ubvms_gym.io import atomic_save
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, NOMINAL_PLANT, PlantParams
from ubvms_gym.sim.physics import body_to_earth
from ubvms_gym.viz.style import FLIPPER_COLOURS, FLIPPER_NAMES

#: What the plots accept: a Trajectory, or an old trajectory dict (deprecated).
Traj = Trajectory | Mapping[str, Any]

_XYZ = ("#1f77b4", "#d62728", "#2ca02c")  # x / surge, y / sway, psi / yaw
_FLIPPERS = tuple(zip(FLIPPER_NAMES, FLIPPER_COLOURS))
_PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
            "#bcbd22", "#17becf")  # fmt: skip


#: Columns of a track observation before its look-ahead: a trajectory with at least these is a track one.
_TRACK_OBS = len(OBS_NAMES) + len(REFERENCE_OBS_NAMES)
#: Start (s) of the window of the tracking maximum: ``metrics.max_tracking_error``'s default.
_TRACK_START: float = inspect.signature(metrics.max_tracking_error).parameters["start"].default


def is_track(traj: Traj) -> bool:
    """Whether ``traj`` is a ``UBVMS-Track-v0`` episode (its observation carries the reference's rate)."""
    tr = as_trajectory(traj)
    return tr.obs.ndim == 2 and tr.obs.shape[1] >= _TRACK_OBS and not is_intervention(tr)


def is_intervention(traj: Traj) -> bool:
    """Whether ``traj`` is a ``UBVMS-Intervention-v0`` episode (it has ``arm_wrench``)."""
    return as_trajectory(traj).arm_wrench is not None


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


def reference_path(traj: Traj) -> np.ndarray:
    """The moving target at each sample, ``pose + pose_error`` (T+1, 3), earth frame (m, m, rad; psi
    unwrapped as ``pose``): for a track episode the reference's pose, for a station one the target."""
    tr = as_trajectory(traj)
    return tr.pose + tr.pose_error


def _new_figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike[str] | None) -> None:
    """Save ``fig`` to ``path`` (if given) in its suffix's format, PNG without one."""
    if path is None:
        return
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lstrip(".").lower()
    known = fig.canvas.get_supported_filetypes()
    if suffix and suffix not in known:
        raise ValueError(f"{path}: unknown image format {suffix!r}; known: {sorted(known)}, or no suffix for PNG")
    # The format is given: matplotlib would read it from the temporary file's random suffix.
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format=suffix or "png"))


def _label(tr: Trajectory) -> str:
    parts = [str(v) for v in (tr.entrant, tr.scenario) if v]
    if tr.seed is not None:
        parts.append(f"seed {tr.seed}")
    return ", ".join(parts)


def _edges(tr: Trajectory) -> np.ndarray:
    """Step edges (T+1,) s: step k spans ``[t_k, t_{k+1}]``."""
    return tr.t[: tr.steps + 1]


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


def _references(trajs: Sequence[Trajectory]) -> list[np.ndarray]:
    """The distinct reference paths (``reference_path``, (T+1, 3)) of track trajectories: one per
    reference, the longest of those that agree over their common samples (entrants on one seed)."""
    refs: list[np.ndarray] = []
    for tr in trajs:
        ref = reference_path(tr)
        for k, kept in enumerate(refs):
            m = min(len(kept), len(ref))
            if np.allclose(kept[:m, :2], ref[:m, :2], rtol=0.0, atol=1e-9, equal_nan=True):
                refs[k] = ref if len(ref) > len(kept) else kept
                break
        else:
            refs.append(ref)
    return refs


def _path_panel(ax: Axes, trajs: Mapping[str, Trajectory], colors: Mapping[str, str]) -> None:
    """x-y paths with start (circle), end (square), headings every ~2 s and the target pose (star);
    for track trajectories the reference over the episode (dashed) and its pose at the end (star)."""
    first = next(iter(trajs.values()))
    target = first.target
    refs = _references(list(trajs.values())) if is_track(first) else []
    for k, ref in enumerate(refs):
        ax.plot(ref[:, 0], ref[:, 1], color="k", lw=1.1, ls="--", label="reference" if k == 0 else None)
    for name, tr in trajs.items():
        pose, c = tr.pose, colors[name]
        ax.plot(pose[:, 0], pose[:, 1], color=c, lw=1.6, label=name if len(trajs) > 1 else "path")
        ax.plot(*pose[0, :2], "o", color=c, ms=6, mfc="white")
        ax.plot(*pose[-1, :2], "s", color=c, ms=6)
        idx = _heading_marks(pose, tr.t)
        ax.quiver(pose[idx, 0], pose[idx, 1], np.cos(pose[idx, 2]), np.sin(pose[idx, 2]), color=c,
                  angles="xy", scale_units="xy", scale=6.0, width=0.006, alpha=0.8)  # fmt: skip
    marks = [ref[-1] for ref in refs] if refs else [target]
    xy = np.concatenate(
        [tr.pose[:, :2] for tr in trajs.values()] + [r[:, :2] for r in refs] + [m[None, :2] for m in marks]
    )
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre, half = (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0 + 0.3, 0.5)  # room for the heading arrows
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    for k, m in enumerate(marks):
        label = ("reference at the end" if refs else "target") if k == 0 else None
        ax.plot(m[0], m[1], "*", color="k", ms=14, label=label)
        ax.quiver([m[0]], [m[1]], [math.cos(m[2])], [math.sin(m[2])], color="k",
                  angles="xy", scale_units="xy", scale=4.0, width=0.008)  # fmt: skip
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m, earth)")
    ax.set_ylabel("y (m, earth)")
    what = "path against the reference (dashed)\n" if refs else "path "  # two lines: the panel is narrow
    ax.set_title(f"{what}(o start, \u25a0 end, arrows heading)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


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
    ax.legend(lines, [h.get_label() for h in lines], fontsize=8, loc="lower left")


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
    fourth row of the gait (each flipper's amplitude, frequency and bias). Saved to ``path`` if given."""
    tr = as_trajectory(traj)
    gait = tr.flipper_params is not None
    arm_row = is_intervention(tr)
    fig = _new_figure((14.0, 8.6 + 2.6 * (int(gait) + int(arm_row))))
    panels, ax_xy, ax_txt = _grid(fig, gait, int(arm_row))
    (ax_e, ax_psi, ax_d, ax_w, ax_f, ax_r), ax_gait = panels[:6], panels[6 : 9 if gait else 6]
    ax_arm = panels[9 if gait else 6 :]
    if arm_row:
        _arm_panels(*ax_arm, tr)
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
    for n, tr in trajs.items():
        c, edges = colors[n], _edges(tr)
        ax_e.plot(tr.t, metrics.position_error(tr), color=c, label=n)
        ax_psi.plot(tr.t, np.degrees(tr.pose_error[:, 2]), color=c, label=n)
        for ax, j in ((ax_tu, 0), (ax_tv, 1), (ax_tr, 2)):
            ax.stairs(tr.wrench[:, j], edges, color=c, label=n, baseline=None, lw=1.0, alpha=0.85)
        if tr.d_hat is not None:
            dh = tr.d_hat
            ax_d.plot(edges[: len(dh)], np.hypot(dh[:, 0], dh[:, 1]), color=c, ls="--", lw=1.2,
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


def _comparison_table(ax: Axes, trajs: Mapping[str, Trajectory], colors: Mapping[str, str]) -> None:
    """One row of ``summary`` per entrant, the name cell in the entrant's colour."""
    ax.axis("off")
    header = ["entrant", "RMS |e_xy| m", "IAE m s", "final |e_xy| m", "RMS e_psi deg", "return"]
    keys = ["rms_exy", "iae", "final_exy", "rms_epsi_deg", "return"]
    if all(is_track(tr) for tr in trajs.values()):  # the tracking errors instead of IAE and the final error
        header[1:5] = ["RMS |e_xy|\nm", f"max |e_xy| m\nfrom {_TRACK_START:g} s", "RMS along\ntrack m",
                       "RMS cross\ntrack m", "RMS e_psi\ndeg"]  # fmt: skip
        keys[1:3] = ["max_track", "rms_along", "rms_cross"]
    cells = []
    for n, tr in trajs.items():
        m = summary(tr)
        cells.append([n, *(f"{m[k]:.2f}" if k == "rms_epsi_deg" else f"{m[k]:.3f}" for k in keys)])
    table = ax.table(cellText=cells, colLabels=header, loc="center", edges="horizontal")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.scale(1.0, 1.35)
    table.auto_set_column_width(list(range(len(header))))
    for k, n in enumerate(trajs):
        cell = table[(k + 1, 0)]
        cell.visible_edges = "closed"
        cell.set_facecolor(colors[n])
        cell.set_edgecolor("white")
        cell.get_text().set_color("white")
        cell.get_text().set_fontweight("bold")


def plot_comparison(
    trajs: Mapping[str, Traj], path: str | os.PathLike[str] | None = None, title: str | None = None
) -> Figure:
    """Several entrants on one scenario, keyed by entrant name: |e_xy|, e_psi, the wrench per axis, the
    true disturbance (and each entrant's estimate, dashed), the x-y paths and a metrics table."""
    if not trajs:
        raise ValueError("plot_comparison needs at least one trajectory")
    trs = {n: as_trajectory(tr) for n, tr in trajs.items()}
    colors = {n: _PALETTE[k % len(_PALETTE)] for k, n in enumerate(trs)}
    fig = _new_figure((14.0, 9.0))
    axes, ax_xy, ax_txt = _grid(fig)
    first = next(iter(trs.values()))
    _comparison_lines(axes, trs, colors)
    _comparison_labels(axes, first, max(float(tr.t[-1]) for tr in trs.values()))
    _path_panel(ax_xy, trs, colors)
    _comparison_table(ax_txt, trs, colors)
    default = (TRACK_ENV_ID if is_track(first) else ENV_ID) + (f": {first.scenario}" if first.scenario else "")
    if first.seed is not None:
        default += f", seed {first.seed}"
    fig.suptitle(title if title is not None else default, fontsize=12)
    _save(fig, path)
    return fig


# --- several seeds of several entrants on one reference ----------------------------------------


def _entrant_colors(names: Sequence[str], colors: Mapping[str, str] | None) -> dict[str, str]:
    """``colors`` checked to hold every entrant of ``names`` (ValueError naming the missing), or the
    comparison palette in order."""
    if colors is None:
        return {n: _PALETTE[k % len(_PALETTE)] for k, n in enumerate(names)}
    missing = [n for n in names if n not in colors]
    if missing:
        raise ValueError(f"colors has no colour for {missing}")
    return dict(colors)


def _tracking_paths(ax: Axes, groups: Mapping[str, Sequence[Trajectory]], colors: Mapping[str, str]) -> None:
    """Every episode's x-y path (o start) in its entrant's colour over the references (dashed)."""
    refs = _references([tr for trs in groups.values() for tr in trs])
    for k, ref in enumerate(refs):
        ax.plot(ref[:, 0], ref[:, 1], color="k", lw=1.2, ls="--", label="reference" if k == 0 else None, zorder=3)
    for name, trs in groups.items():
        for k, tr in enumerate(trs):
            ax.plot(
                tr.pose[:, 0], tr.pose[:, 1], color=colors[name], lw=1.3, alpha=0.85, label=name if k == 0 else None
            )
            ax.plot(*tr.pose[0, :2], "o", color=colors[name], ms=5, mfc="white")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, earth)")
    ax.set_ylabel("y (m, earth)")
    ax.set_title("paths against the reference (o start)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def _tracking_errors(ax: Axes, groups: Mapping[str, Sequence[Trajectory]], colors: Mapping[str, str]) -> None:
    """|e_xy| of every episode over time, log scale (millimetres and decimetres in one panel)."""
    for name, trs in groups.items():
        for k, tr in enumerate(trs):
            ax.plot(
                tr.t, metrics.position_error(tr), color=colors[name], lw=1.1, alpha=0.85, label=name if k == 0 else None
            )
    ax.set_yscale("log")
    ax.set_ylabel("|e_xy| (m, log scale)")
    ax.set_xlabel("t (s)")
    ax.set_title("position error to the moving reference", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="best")


def plot_tracking(
    groups: Mapping[str, Sequence[Traj]],
    path: str | os.PathLike[str] | None = None,
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
) -> Figure:
    """Several seeds of several entrants on track episodes, keyed by entrant name: the x-y paths
    against the reference and |e_xy| over time (log scale), one line per episode.

    ``colors``: entrant -> matplotlib colour (default the comparison palette in order). ValueError
    without episodes or for a station trajectory (it has no reference to track).
    """
    trs = {n: [as_trajectory(tr) for tr in group] for n, group in groups.items()}
    if not trs or not all(trs.values()):
        raise ValueError("plot_tracking needs at least one trajectory per entrant")
    station = [n for n, group in trs.items() if not all(is_track(tr) for tr in group)]
    if station:
        raise ValueError(f"plot_tracking needs UBVMS-Track-v0 trajectories; {station} has station ones")
    colors = _entrant_colors(list(trs), colors)
    fig = _new_figure((13.0, 5.6))
    ax_xy, ax_e = fig.subplots(1, 2, width_ratios=(1.0, 1.35))
    _tracking_paths(ax_xy, trs, colors)
    _tracking_errors(ax_e, trs, colors)
    ax_e.set_xlim(0.0, max(float(tr.t[-1]) for group in trs.values() for tr in group))
    fig.suptitle(title if title is not None else f"{TRACK_ENV_ID}: tracking", fontsize=12)
    _save(fig, path)
    return fig


# --- several entrants on one reach --------------------------------------------------------------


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
    trs = {n: as_trajectory(tr) for n, tr in trajs.items()}
    if not trs:
        raise ValueError("plot_intervention needs at least one trajectory")
    other = [n for n, tr in trs.items() if not is_intervention(tr)]
    if other:
        raise ValueError(f"plot_intervention needs UBVMS-Intervention-v0 trajectories; {other} are not")
    colors = _entrant_colors(list(trs), colors)
    first_name, first = next(iter(trs.items()))
    fig = _new_figure((13.0, 10.5))
    axes = list(fig.subplots(3, 2, sharex=True).T.ravel())
    ax_e, ax_psi, ax_w, ax_d, ax_dpsi, ax_a = axes
    for name, tr in trs.items():
        ax_e.plot(tr.t, 1e3 * metrics.position_error(tr), color=colors[name], label=name)
        ax_psi.plot(tr.t, np.degrees(tr.pose_error[:, 2]), color=colors[name], label=name)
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
        "the arm's lumped disturbance in the dynamics, $J M_0^{-1} w$ (the paper's observer does not see it)",
        fontsize=10,
    )
    _shade_reaches(axes, first)
    _mark_grasp(axes, first)
    for ax in axes:
        ax.axhline(0.0, color="0.6", lw=0.8, zorder=0.9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=2)
    for ax in (ax_psi, ax_a):
        ax.set_xlabel("t (s)")
    ax_e.set_xlim(float(first.t[0]), float(first.t[-1]))
    fig.suptitle(title if title is not None else f"{INTERVENTION_ENV_ID}: a reach", fontsize=12)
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
