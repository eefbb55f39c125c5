"""The tracking figure: several seeds of several entrants on ``UBVMS-Track-v0`` episodes.

``plot_tracking`` draws, keyed by entrant, every episode's x-y path (earth frame, m) against the
reference (dashed; ``figure_base._references``) and its |e_xy| to the moving reference over time
(m, log scale: millimetres and decimetres in one panel), one line per episode in its entrant's
colour. Re-exported by ``ubvms_gym.viz.plotting``, its public path.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ubvms_gym.envs.registration import TRACK_ENV_ID
from ubvms_gym.eval import metrics
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.viz.figure_base import Traj, _entrant_colors, _new_figure, _references, _save, drawable, is_track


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
    trs = {n: [drawable(tr, n) for tr in group] for n, group in groups.items()}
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


__all__ = ["plot_tracking"]
