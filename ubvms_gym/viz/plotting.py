"""Figures of recorded episodes: one episode in detail, or several entrants on one scenario.

Both functions take the trajectory dict of ``ubvms_gym.viz.render.record_trajectory``:
``t`` (T+1,) s; ``pose`` (T+1, 3) true eta (m, m, rad); ``target`` (3,); ``pose_error`` (T+1, 3)
earth-frame error (m, m, rad); ``disturbance`` (T+1, 3) true kinematic d (m/s, m/s, rad/s);
``wrench`` (T, 3) step-mean body wrench (N, N, N m); ``flipper_forces`` (T, 4) N; ``action``
(T, action_dim); ``reward`` (T,); optional ``d_hat`` (T, 3) an observer's earth-frame estimate of d
at the start of each step; optional ``entrant``, ``scenario``, ``seed``. Step quantities are drawn
as stairs over their control period. Figures are made without pyplot (Agg canvas), so nothing is
shown and nothing is kept by pyplot's global state; ``path`` saves a PNG (or any suffix matplotlib
knows).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ubvms_gym.sim.params import NOMINAL_FLIPPERS

Traj = Mapping[str, Any]

_XYZ = ("#1f77b4", "#d62728", "#2ca02c")  # x / surge, y / sway, psi / yaw
_FLIPPERS = (("FR", "#1f77b4"), ("FL", "#ff7f0e"), ("RL", "#2ca02c"), ("RR", "#9467bd"))


def _new_figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike[str] | None) -> None:
    if path is not None:
        os.makedirs(os.path.dirname(os.fspath(path)) or ".", exist_ok=True)
        fig.savefig(path, dpi=110)


def _label(traj: Traj) -> str:
    parts = [str(traj[k]) for k in ("entrant", "scenario") if traj.get(k) is not None]
    if traj.get("seed") is not None:
        parts.append(f"seed {traj['seed']}")
    return ", ".join(parts)


def _edges(traj: Traj) -> np.ndarray:
    t = np.asarray(traj["t"], dtype=np.float64)
    return t[: len(np.asarray(traj["reward"])) + 1]


def _shade_events(axes: list[Axes], traj: Traj) -> None:
    """Grey band over ``[onset, offset]`` (s), the runner's first step/impulse disturbance, if given."""
    onset = traj.get("onset")
    if onset is None:
        return
    offset = traj.get("offset")
    end = float(np.asarray(traj["t"])[-1]) if offset is None or not math.isfinite(offset) else float(offset)
    for k, ax in enumerate(axes):
        ax.axvspan(float(onset), end, color="0.88", lw=0, zorder=0, label="disturbance active" if k == 0 else None)


def summary(traj: Traj) -> dict[str, float]:
    """Scalar metrics of one episode: RMS and final |e_xy| (m), RMS |e_psi| (deg), RMS |tau| (N), return."""
    err = np.asarray(traj["pose_error"], dtype=np.float64)
    exy = np.hypot(err[:, 0], err[:, 1])
    w = np.asarray(traj["wrench"], dtype=np.float64)
    return {
        "rms_exy": float(np.sqrt(np.mean(exy**2))),
        "max_exy": float(np.max(exy)),
        "final_exy": float(exy[-1]),
        "rms_epsi_deg": float(np.degrees(np.sqrt(np.mean(err[:, 2] ** 2)))),
        "rms_force": float(np.sqrt(np.mean(np.sum(w[:, :2] ** 2, axis=1)))) if len(w) else 0.0,
        "return": float(np.sum(traj["reward"])),
        "duration": float(np.asarray(traj["t"])[-1] - np.asarray(traj["t"])[0]),
    }


def _path_panel(ax: Axes, trajs: Mapping[str, Traj], colors: Mapping[str, str]) -> None:
    """x-y paths with start (circle), end (square), headings every ~2 s and the target pose (star)."""
    first = next(iter(trajs.values()))
    target = np.asarray(first["target"], dtype=np.float64)
    for name, tr in trajs.items():
        pose = np.asarray(tr["pose"], dtype=np.float64)
        t = np.asarray(tr["t"], dtype=np.float64)
        c = colors[name]
        ax.plot(pose[:, 0], pose[:, 1], color=c, lw=1.6, label=name if len(trajs) > 1 else "path")
        ax.plot(*pose[0, :2], "o", color=c, ms=6, mfc="white")
        ax.plot(*pose[-1, :2], "s", color=c, ms=6)
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        idx = []  # headings every ~2 s, skipping places already marked
        for k in range(0, len(pose), max(1, int(round(2.0 / dt)))):
            if not idx or np.hypot(*(pose[k, :2] - pose[idx[-1], :2])) > 0.05:
                idx.append(k)
        ax.quiver(pose[idx, 0], pose[idx, 1], np.cos(pose[idx, 2]), np.sin(pose[idx, 2]), color=c,
                  angles="xy", scale_units="xy", scale=6.0, width=0.006, alpha=0.8)  # fmt: skip
    xy = np.concatenate([np.asarray(tr["pose"], dtype=np.float64)[:, :2] for tr in trajs.values()] + [target[None, :2]])
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre, half = (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0 + 0.3, 0.5)  # room for the heading arrows
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.plot(target[0], target[1], "*", color="k", ms=14, label="target")
    ax.quiver([target[0]], [target[1]], [math.cos(target[2])], [math.sin(target[2])], color="k",
              angles="xy", scale_units="xy", scale=4.0, width=0.008)  # fmt: skip
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m, earth)")
    ax.set_ylabel("y (m, earth)")
    ax.set_title("path (o start, \u25a0 end, arrows heading)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def plot_trajectory(traj: Traj, path: str | os.PathLike[str] | None = None, title: str | None = None) -> Figure:
    """One episode: pose error, heading error, disturbance (and estimate), wrench, flipper forces,
    return, the x-y path with the target and a metrics box. Saved to ``path`` if given."""
    t = np.asarray(traj["t"], dtype=np.float64)
    edges = _edges(traj)
    err = np.asarray(traj["pose_error"], dtype=np.float64)
    dist = np.asarray(traj["disturbance"], dtype=np.float64)
    wrench = np.asarray(traj["wrench"], dtype=np.float64)
    forces = np.asarray(traj["flipper_forces"], dtype=np.float64)
    reward = np.asarray(traj["reward"], dtype=np.float64)
    d_hat = traj.get("d_hat")

    fig = _new_figure((14.0, 8.6))
    gs = fig.add_gridspec(3, 3, width_ratios=(1.0, 1.0, 1.05))
    ax_e = fig.add_subplot(gs[0, 0])
    ax_psi = fig.add_subplot(gs[1, 0], sharex=ax_e)
    ax_d = fig.add_subplot(gs[2, 0], sharex=ax_e)
    ax_w = fig.add_subplot(gs[0, 1], sharex=ax_e)
    ax_f = fig.add_subplot(gs[1, 1], sharex=ax_e)
    ax_r = fig.add_subplot(gs[2, 1], sharex=ax_e)
    ax_xy = fig.add_subplot(gs[0:2, 2])
    ax_txt = fig.add_subplot(gs[2, 2])

    ax_e.plot(t, err[:, 0], color=_XYZ[0], label="$e_x$")
    ax_e.plot(t, err[:, 1], color=_XYZ[1], label="$e_y$")
    ax_e.plot(t, np.hypot(err[:, 0], err[:, 1]), color="k", lw=1.0, ls="--", label="$|e_{xy}|$")
    ax_e.set_ylabel("position error (m, earth)")
    ax_e.set_title("pose error = target - pose", fontsize=10)

    ax_psi.plot(t, np.degrees(err[:, 2]), color=_XYZ[2], label=r"$e_\psi$")
    ax_psi.set_ylabel("heading error (deg)")

    ax_d.plot(t, dist[:, 0], color=_XYZ[0], label="$d_x$ (m/s)")
    ax_d.plot(t, dist[:, 1], color=_XYZ[1], label="$d_y$ (m/s)")
    if np.any(dist[:, 2] != 0):
        ax_d.plot(t, dist[:, 2], color=_XYZ[2], label=r"$d_\psi$ (rad/s)")
    if d_hat is not None:
        d_hat = np.asarray(d_hat, dtype=np.float64)
        th = edges[: len(d_hat)]
        for j, name in enumerate(("x", "y", r"\psi")):
            if j < 2 or np.any(d_hat[:, 2] != 0) or np.any(dist[:, 2] != 0):
                ax_d.plot(th, d_hat[:, j], color=_XYZ[j], ls="--", lw=1.2, label=rf"$\hat d_{{{name}}}$")
    ax_d.set_ylabel("kinematic disturbance\n(m/s, rad/s; earth)")
    ax_d.set_title("true current d" + (" and estimate (dashed)" if d_hat is not None else ""), fontsize=10)
    ax_d.set_xlabel("t (s)")

    for j, name in enumerate((r"$\tau_u$ (N)", r"$\tau_v$ (N)", r"$\tau_r$ (N m)")):
        ax_w.stairs(wrench[:, j], edges, color=_XYZ[j], label=name, baseline=None)
    ax_w.set_ylabel("body wrench (N, N m)")
    ax_w.set_title("applied mean wrench per step", fontsize=10)

    f_max = NOMINAL_FLIPPERS.f_max
    for k, (name, c) in enumerate(_FLIPPERS):
        ax_f.stairs(forces[:, k], edges, color=c, label=name, baseline=None)
    for s in (-f_max, f_max):
        ax_f.axhline(s, color="0.5", ls=":", lw=1.0)
    ax_f.set_ylabel("flipper thrust (N)")
    ax_f.set_title(f"mean thrust per flipper (limit \u00b1{f_max:g} N)", fontsize=10)

    ax_r.stairs(reward, edges, color="0.3", label="reward per step", baseline=None)
    ax_r.set_ylabel("reward")
    ax_ret = ax_r.twinx()
    ax_ret.plot(edges, np.concatenate([[0.0], np.cumsum(reward)]), color="#8c564b", label="return so far")
    ax_ret.set_ylabel("return", color="#8c564b")
    ax_r.set_xlabel("t (s)")
    ax_r.set_title("reward and return", fontsize=10)
    lines = ax_r.get_legend_handles_labels()[0] + ax_ret.get_legend_handles_labels()[0]
    ax_r.legend(lines, [h.get_label() for h in lines], fontsize=8, loc="lower left")

    _shade_events([ax_d, ax_e, ax_psi, ax_w, ax_f, ax_r], traj)
    for ax in (ax_e, ax_psi, ax_d, ax_w, ax_f):
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best", ncol=2)
    ax_r.grid(alpha=0.3)
    ax_e.set_xlim(t[0], t[-1])

    _path_panel(ax_xy, {"path": traj}, {"path": "#1f77b4"})

    m = summary(traj)
    rows = [
        ("entrant", str(traj.get("entrant", "-"))),
        ("scenario", str(traj.get("scenario", "-"))),
        ("seed", str(traj.get("seed", "-"))),
        ("duration", f"{m['duration']:.2f} s ({len(reward)} steps)"),
        ("RMS |e_xy|", f"{m['rms_exy']:.3f} m"),
        ("max / final |e_xy|", f"{m['max_exy']:.3f} / {m['final_exy']:.3f} m"),
        ("RMS |e_psi|", f"{m['rms_epsi_deg']:.2f} deg"),
        ("RMS |(tau_u, tau_v)|", f"{m['rms_force']:.2f} N"),
        ("return", f"{m['return']:.3f}"),
    ]
    ax_txt.axis("off")
    table = ax_txt.table(cellText=[[v] for _, v in rows], rowLabels=[k for k, _ in rows], loc="center",
                         colWidths=[0.6], edges="horizontal")  # fmt: skip
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    table.scale(1.0, 1.25)

    fig.suptitle(title if title is not None else f"UBVMS-Station-v0 episode ({_label(traj)})", fontsize=12)
    _save(fig, path)
    return fig


def plot_comparison(
    trajs: Mapping[str, Traj], path: str | os.PathLike[str] | None = None, title: str | None = None
) -> Figure:
    """Several entrants on one scenario, keyed by entrant name: |e_xy|, e_psi, the wrench per axis, the
    true disturbance (and each entrant's estimate, dashed), the x-y paths and a metrics table."""
    if not trajs:
        raise ValueError("plot_comparison needs at least one trajectory")
    names = list(trajs)
    palette = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
               "#bcbd22", "#17becf")  # fmt: skip
    colors = {n: palette[k % len(palette)] for k, n in enumerate(names)}

    fig = _new_figure((14.0, 9.0))
    gs = fig.add_gridspec(3, 3, width_ratios=(1.0, 1.0, 1.05))
    ax_e = fig.add_subplot(gs[0, 0])
    ax_psi = fig.add_subplot(gs[0, 1], sharex=ax_e)
    ax_tu = fig.add_subplot(gs[1, 0], sharex=ax_e)
    ax_tv = fig.add_subplot(gs[1, 1], sharex=ax_e)
    ax_tr = fig.add_subplot(gs[2, 0], sharex=ax_e)
    ax_d = fig.add_subplot(gs[2, 1], sharex=ax_e)
    ax_xy = fig.add_subplot(gs[0:2, 2])
    ax_txt = fig.add_subplot(gs[2, 2])

    t_end = 0.0
    for n in names:
        tr = trajs[n]
        c = colors[n]
        t = np.asarray(tr["t"], dtype=np.float64)
        edges = _edges(tr)
        err = np.asarray(tr["pose_error"], dtype=np.float64)
        w = np.asarray(tr["wrench"], dtype=np.float64)
        t_end = max(t_end, float(t[-1]))
        ax_e.plot(t, np.hypot(err[:, 0], err[:, 1]), color=c, label=n)
        ax_psi.plot(t, np.degrees(err[:, 2]), color=c, label=n)
        for ax, j in ((ax_tu, 0), (ax_tv, 1), (ax_tr, 2)):
            ax.stairs(w[:, j], edges, color=c, label=n, baseline=None, lw=1.0, alpha=0.85)
        if tr.get("d_hat") is not None:
            dh = np.asarray(tr["d_hat"], dtype=np.float64)
            ax_d.plot(edges[: len(dh)], np.hypot(dh[:, 0], dh[:, 1]), color=c, ls="--", lw=1.2,
                      label=rf"$|\hat d_{{xy}}|$ {n}")  # fmt: skip
    # The scenario's true current, from each entrant (identical when the seeds match).
    seen: list[np.ndarray] = []
    for n in names:
        tr = trajs[n]
        d = np.asarray(tr["disturbance"], dtype=np.float64)
        if any(len(s) == len(d) and np.allclose(s, d) for s in seen):
            continue
        seen.append(d)
        lab = "true |d_xy|" if len(seen) == 1 else f"true |d_xy| ({n})"
        ax_d.plot(np.asarray(tr["t"]), np.hypot(d[:, 0], d[:, 1]), color="k", lw=1.6 if len(seen) == 1 else 1.0,
                  label=lab)  # fmt: skip

    ax_e.set_ylabel("|e_xy| (m)")
    ax_e.set_title("position error", fontsize=10)
    ax_psi.set_ylabel("heading error (deg)")
    ax_psi.set_title("heading error", fontsize=10)
    ax_tu.set_ylabel(r"$\tau_u$ (N)")
    ax_tu.set_title("surge force", fontsize=10)
    ax_tv.set_ylabel(r"$\tau_v$ (N)")
    ax_tv.set_title("sway force", fontsize=10)
    ax_tr.set_ylabel(r"$\tau_r$ (N m)")
    ax_tr.set_title("yaw moment", fontsize=10)
    ax_d.set_ylabel("current speed (m/s, earth)")
    ax_d.set_title("disturbance (estimates dashed)", fontsize=10)
    for ax in (ax_tr, ax_d):
        ax.set_xlabel("t (s)")
    for ax in (ax_e, ax_psi, ax_tu, ax_tv, ax_tr, ax_d):
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="0.6", lw=0.8)
    _shade_events([ax_d, ax_e, ax_psi, ax_tu, ax_tv, ax_tr], trajs[names[0]])
    ax_e.legend(fontsize=8, loc="best")
    ax_d.legend(fontsize=7, loc="best")
    ax_e.set_xlim(0.0, t_end)

    _path_panel(ax_xy, trajs, colors)

    ax_txt.axis("off")
    header = ["entrant", "RMS |e_xy| m", "final |e_xy| m", "RMS e_psi deg", "return"]
    cells = []
    for n in names:
        m = summary(trajs[n])
        cells.append(
            [n, f"{m['rms_exy']:.3f}", f"{m['final_exy']:.3f}", f"{m['rms_epsi_deg']:.2f}", f"{m['return']:.3f}"]
        )
    table = ax_txt.table(cellText=cells, colLabels=header, loc="center", edges="horizontal")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.scale(1.0, 1.35)
    table.auto_set_column_width(list(range(len(header))))
    for k, n in enumerate(names):
        cell = table[(k + 1, 0)]
        cell.visible_edges = "closed"
        cell.set_facecolor(colors[n])
        cell.set_edgecolor("white")
        cell.get_text().set_color("white")
        cell.get_text().set_fontweight("bold")

    first = trajs[names[0]]
    scen = first.get("scenario")
    default = "UBVMS-Station-v0" + (f": {scen}" if scen is not None else "")
    if first.get("seed") is not None:
        default += f", seed {first['seed']}"
    fig.suptitle(title if title is not None else default, fontsize=12)
    _save(fig, path)
    return fig
