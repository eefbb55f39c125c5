"""What the figures share: the trajectory type they take, which task a trajectory is of, its moving
target, colours, and the making, labelling and saving of a figure.

``Traj`` is what the plots accept, a ``ubvms_gym.eval.Trajectory`` or an old trajectory dict
(deprecated). ``is_track`` and ``is_intervention`` tell a ``UBVMS-Track-v0`` and a
``UBVMS-Intervention-v0`` episode from the observation's columns and ``arm_wrench``;
``reference_path`` is the moving target ``pose + pose_error`` (earth frame; m, m, rad) and
``_references`` the distinct ones of several trajectories. ``_new_figure`` makes a figure on an Agg
canvas (no pyplot), ``_save`` writes it atomically in its suffix's format, ``_edges`` are a
trajectory's step edges (s), ``_label`` its entrant, scenario and seed, ``_entrant_colors`` the
entrants' colours (``_PALETTE`` in order), ``_XYZ`` the colours of x / surge, y / sway and psi / yaw.
``ubvms_gym.viz.plotting``, ``tracking_figure`` and ``intervention_figure`` import this module; it
imports none of them.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ubvms_gym.envs.track import OBS_NAMES, REFERENCE_OBS_NAMES
from ubvms_gym.eval.trajectory import Trajectory, as_trajectory
from ubvms_gym.io import atomic_save

#: What the plots accept: a Trajectory, or an old trajectory dict (deprecated).
Traj = Trajectory | Mapping[str, Any]

_XYZ = ("#1f77b4", "#d62728", "#2ca02c")  # x / surge, y / sway, psi / yaw
_PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
            "#bcbd22", "#17becf")  # fmt: skip


#: Columns of a track observation before its look-ahead: a trajectory with at least these is a track one.
_TRACK_OBS = len(OBS_NAMES) + len(REFERENCE_OBS_NAMES)


def is_track(traj: Traj) -> bool:
    """Whether ``traj`` is a ``UBVMS-Track-v0`` episode (its observation carries the reference's rate)."""
    tr = as_trajectory(traj)
    return tr.obs.ndim == 2 and tr.obs.shape[1] >= _TRACK_OBS and not is_intervention(tr)


def is_intervention(traj: Traj) -> bool:
    """Whether ``traj`` is a ``UBVMS-Intervention-v0`` episode (it has ``arm_wrench``)."""
    return as_trajectory(traj).arm_wrench is not None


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


#: Line styles of the entrants in a comparison, in order: the first widest and under the others, each
#: later one narrower, dashed or dotted and marked, so entrants whose lines coincide all stay visible.
_STYLES = (
    {"ls": "-", "lw": 3.0, "marker": "o"},
    {"ls": (0, (5.0, 2.0)), "lw": 1.9, "marker": "s"},
    {"ls": (0, (1.2, 1.4)), "lw": 1.5, "marker": "^"},
    {"ls": "-.", "lw": 1.3, "marker": "D"},
    {"ls": (0, (3.0, 1.0, 1.0, 1.0, 1.0, 1.0)), "lw": 1.2, "marker": "v"},
)


def _entrant_styles(names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Each entrant's line keywords (``ls``, ``lw``, ``zorder``) and marks (``marker``, ``markevery``,
    ``ms``: staggered so coinciding lines show every marker), ``_STYLES`` in order; for
    ``Axes.plot``, and without ``marker``, ``markevery`` and ``ms`` for ``Axes.stairs``."""
    out = {}
    for k, n in enumerate(names):
        style = _STYLES[k % len(_STYLES)]
        out[n] = {**style, "zorder": 2.0 + 0.01 * k, "markevery": (0.02 + 0.045 * (k % 4), 0.18), "ms": 5.0}
    return out


def _line_only(style: dict[str, Any]) -> dict[str, Any]:
    """``style`` (``_entrant_styles``) without its marks: for stairs and the other unmarked lines."""
    return {k: v for k, v in style.items() if k in ("ls", "lw", "zorder")}


def _fit_table(fig: Figure, table: Any, rounds: int = 3) -> None:
    """Shrink ``table``'s font until each cell's text fits its cell (its padding inside), drawing
    ``fig`` (no output) to measure: a table scaled to its box keeps its text inside the figure."""
    for _ in range(rounds):
        fig.draw_without_rendering()
        renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
        ratio = 1.0
        for cell in table.get_celld().values():
            text = cell.get_text()
            if not text.get_text():
                continue
            room = cell.get_window_extent(renderer).width * (1.0 - 2.0 * cell.PAD)
            ratio = min(ratio, room / max(text.get_window_extent(renderer).width, 1e-9))
        if ratio >= 1.0:
            return
        size = min(cell.get_fontsize() for cell in table.get_celld().values())
        table.set_fontsize(max(0.95 * ratio * size, 4.0))


def _entrant_colors(names: Sequence[str], colors: Mapping[str, str] | None) -> dict[str, str]:
    """``colors`` checked to hold every entrant of ``names`` (ValueError naming the missing), or the
    comparison palette in order."""
    if colors is None:
        return {n: _PALETTE[k % len(_PALETTE)] for k, n in enumerate(names)}
    missing = [n for n in names if n not in colors]
    if missing:
        raise ValueError(f"colors has no colour for {missing}")
    return dict(colors)


__all__ = ["Traj", "is_intervention", "is_track", "reference_path"]


#: The fields every figure draws; each must be finite (the env's trajectories always are).
DRAWN_FIELDS: tuple[str, ...] = ("t", "pose", "pose_error", "wrench")


def drawable(traj: Traj, name: str = "") -> Trajectory:
    """``traj`` as a Trajectory whose drawn fields (``DRAWN_FIELDS``) are finite and within
    1e100 (beyond, matplotlib's transforms overflow); ValueError naming the trajectory, the field
    and the first bad sample otherwise (matplotlib failed deep inside with an IndexError)."""
    tr = as_trajectory(traj)
    who = f"trajectory {name!r}" if name else "the trajectory"
    if np.iscomplexobj(tr.t):
        raise ValueError(f"{who}: t must be real times, got complex values")
    t = np.asarray(tr.t, dtype=np.float64)
    if t.ndim != 1 or len(t) < 1 or len(t) != len(tr.pose) or np.any(np.diff(t) <= 0):
        raise ValueError(
            f"{who}: t must be increasing times, one per pose sample (got {t.shape} for {np.shape(tr.pose)})"
        )
    shapes = {"pose": (len(t), 3), "pose_error": (len(t), 3), "wrench": (len(t) - 1, 3)}
    for field, shape in shapes.items():
        values = getattr(tr, field, None)
        if values is not None and np.shape(values) != shape:
            raise ValueError(f"{who}: {field} must have shape {shape} (samples or steps x 3), got {np.shape(values)}")
    for field in DRAWN_FIELDS:
        values = getattr(tr, field, None)
        if values is None:
            continue
        a = np.asarray(values, dtype=np.float64)
        bad = ~np.isfinite(a) | (np.abs(a) > 1e100)
        if bad.any():
            k = int(np.argwhere(bad)[0][0])
            raise ValueError(
                f"{who}: {field} is not finite (or beyond 1e100) at sample {k}: a figure draws finite values"
            )
    return tr
