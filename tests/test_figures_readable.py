"""The figures a reader keeps, read back from their artists: text inside the figure, lines that stay
visible when entrants coincide, axes zoomed to the data, intervals inside a metric's range, the arm
drawn in the intervention figure and the gait panel off the vehicle."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from PIL import Image

from ubvms_bench import leaderboard
from ubvms_gym.envs.intervention import ARM_OBS_NAMES
from ubvms_gym.envs.track import OBS_NAMES
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.sim import arm
from ubvms_gym.sim.params import NOMINAL_ARM
from ubvms_gym.viz import gait_panel as G
from ubvms_gym.viz.canvas import _PANEL, FRAME_HEIGHT, FRAME_WIDTH
from ubvms_gym.viz.plotting import plot_comparison, plot_intervention

T = 200  # steps of 0.05 s: 10 s


def _station(entrant: str, arm_obs: np.ndarray | None = None) -> Trajectory:
    """A synthetic station episode: the vehicle moves from (-0.6, 0.2) to the target at the origin
    along a shallow arc (a wide, short path: most of a square view would be empty)."""
    t = np.arange(T + 1) * 0.05
    s = 1.0 - np.exp(-t / 1.5)
    pose = np.column_stack([-0.6 * (1 - s), 0.2 * (1 - s) ** 2, 0.3 * (1 - s)])
    obs = np.zeros((T + 1, len(OBS_NAMES)))
    if arm_obs is not None:
        obs = np.hstack([obs, arm_obs])
    return Trajectory(
        t=t,
        pose=pose,
        target=np.zeros(3),
        pose_error=-pose,
        disturbance=np.tile([0.1, 0.05, 0.0], (T + 1, 1)),
        obs=obs,
        wrench=np.column_stack([np.sin(t[:T]), np.cos(t[:T]), 0.1 * np.sin(3 * t[:T])]),
        flipper_forces=np.zeros((T, 4)),
        action=np.zeros((T, 3)),
        reward=-np.hypot(pose[1:, 0], pose[1:, 1]),
        dt=0.05,
        entrant=entrant,
        scenario="synthetic",
        seed=0,
        arm_wrench=None if arm_obs is None else np.zeros((T, 3)),
    )


def _inside(fig: Figure, artists: list[Any]) -> None:
    """Every artist's drawn extent lies inside the figure (1 px of rounding)."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    box = fig.bbox
    for a in artists:
        e = a.get_window_extent(renderer)
        assert e.x0 >= box.x0 - 1 and e.x1 <= box.x1 + 1 and e.y0 >= box.y0 - 1 and e.y1 <= box.y1 + 1, (
            a.get_text() if hasattr(a, "get_text") else a,
            e,
            box,
        )


def _shown(axis: Any) -> list[Any]:
    """The tick labels ``axis`` (an x or y axis) draws: those of ticks inside its view, with text."""
    lo, hi = sorted(axis.get_view_interval())
    span = hi - lo
    return [
        lab
        for loc, lab in zip(axis.get_majorticklocs(), axis.get_majorticklabels())
        if lo - 1e-9 * span <= loc <= hi + 1e-9 * span and lab.get_text() and lab.get_visible()
    ]


def _axes(fig: Figure, title_start: str) -> Axes:
    return next(ax for ax in fig.axes if ax.get_title().startswith(title_start))


# --- trajectories_*.png: plot_comparison ------------------------------------------------------


def test_identical_entrants_keep_distinct_visible_lines() -> None:
    same = _station("a")
    fig = plot_comparison({"dobc_mpc": same, "ppo_residual_mpc": _station("b"), "pid": _station("c")})
    ax_e = _axes(fig, "position error")
    lines = [ln for ln in ax_e.get_lines() if ln.get_label() in ("dobc_mpc", "ppo_residual_mpc", "pid")]
    assert [ln.get_label() for ln in lines] == ["dobc_mpc", "ppo_residual_mpc", "pid"]
    # The same data under three names: each line still differs in width, dashes and marker.
    np.testing.assert_array_equal(lines[0].get_ydata(), lines[1].get_ydata())
    widths = [ln.get_linewidth() for ln in lines]
    assert widths[0] > widths[1] > widths[2]  # the first widest, under the narrower ones
    assert len({ln.get_marker() for ln in lines}) == 3
    dashes = [tuple(ln._dash_pattern[1] or ()) for ln in lines]  # (offset, on-off sequence)
    assert len(set(dashes)) == 3 and dashes[0] == ()  # solid, then two different dash patterns
    assert [ln.get_zorder() for ln in lines] == sorted(ln.get_zorder() for ln in lines)
    # The wrench stairs differ too (no markers on stairs: style and width).
    ax_tu = _axes(fig, "surge force")
    stairs = [p for p in ax_tu.patches if p.get_label() in ("dobc_mpc", "ppo_residual_mpc", "pid")]
    assert len({(p.get_linewidth(), p.get_linestyle()) for p in stairs}) == 3


def test_the_path_panel_is_zoomed_to_the_data_and_the_table_fits_the_figure() -> None:
    fig = plot_comparison({"dobc_mpc": _station("a"), "a_long_entrant_name_x": _station("b")})
    fig.draw_without_rendering()
    ax = _axes(fig, "path")
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    # The data: x in [-0.6, 0] and the target's arrow to 0.25; y in [0, 0.2]. A square view of the
    # longest side (0.85 m plus margins) would put y in about [-0.4, 0.6].
    assert -0.75 < x0 < -0.6 and 0.25 < x1 < 0.4
    assert -0.3 < y0 < -0.05 and 0.2 < y1 < 0.45
    assert (y1 - y0) < 0.6 * (x1 - x0)  # zoomed in y, not the longest side's square
    # The legend sits under the panel, not over the paths.
    legend = ax.get_legend()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    assert legend.get_window_extent(renderer).y1 < ax.get_window_extent(renderer).y0
    table = next(a for a in fig.axes if a.tables).tables[0]
    cells = [c for c in table.get_celld().values() if c.get_text().get_text()]
    _inside(fig, [c.get_text() for c in cells] + [ax.xaxis.label, ax.yaxis.label, legend])
    for c in cells:  # each text inside its own cell
        te, ce = c.get_text().get_window_extent(renderer), c.get_window_extent(renderer)
        assert te.x0 >= ce.x0 - 0.5 and te.x1 <= ce.x1 + 0.5, c.get_text().get_text()


def test_the_comparison_figure_keeps_every_text_inside() -> None:
    fig = plot_comparison({"dobc_mpc": _station("a"), "ppo_residual_mpc": _station("b")})
    fig.draw_without_rendering()
    shown = [ax for ax in fig.axes if ax.axison]  # the table's axes draws no axis
    texts = [t for ax in fig.axes for t in (ax.title, ax.xaxis.label, ax.yaxis.label) if t.get_text()]
    texts += [t for ax in shown for t in _shown(ax.xaxis) + _shown(ax.yaxis)]
    _inside(fig, texts)


# --- relative_score.png -----------------------------------------------------------------------


def _rel() -> dict[str, Any]:
    est = {
        "dobc_mpc": {"iqm": 1.0, "ci": [1.0, 1.0], "p_improvement": 0.5, "training_seeds": 1},
        "ppo_residual_mpc": {"iqm": 1.0, "ci": [1.0, 1.0], "p_improvement": 0.17, "training_seeds": 3},
        "pid": {"iqm": 0.92, "ci": [0.82, 0.96], "p_improvement": 0.23, "training_seeds": 1},
        "zero": {"iqm": 0.03, "ci": [0.02, 0.05], "p_improvement": 0.0, "training_seeds": 1},
    }
    return {"entrants": est}


def test_relative_score_labels_fit_ticks_stay_apart_and_a_one_value_interval_shows() -> None:
    fig = leaderboard.relative_score_figure(_rel())
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    ax, ax2 = fig.axes[:2]
    assert "over best classical" in ax2.get_xlabel()
    _inside(fig, [ax.xaxis.label, ax2.xaxis.label, ax.title, ax2.title, *ax.get_yticklabels()])
    # The left panel's last x tick label ends before the right panel's first begins.
    left = [t.get_window_extent(renderer) for t in _shown(ax.xaxis)]
    right = [t.get_window_extent(renderer) for t in _shown(ax2.xaxis)]
    assert max(e.x1 for e in left) + 4 < min(e.x0 for e in right)
    # The entrants at exactly 1 (an interval of one value) show a diamond at (1, their row), inside the view.
    assert ax.get_xlim()[1] > 1.02
    marks = np.concatenate([c.get_offsets() for c in ax.collections if len(c.get_offsets())])
    order = sorted(_rel()["entrants"], key=lambda n: _rel()["entrants"][n]["iqm"])
    rows = {n: k for k, n in enumerate(order)}
    for name in ("dobc_mpc", "ppo_residual_mpc"):
        assert any(np.allclose(m, [1.0, rows[name]]) for m in marks), name
    assert not any(np.isclose(m[1], rows["pid"]) for m in marks)  # a real interval is a bar, not a diamond


# --- bar_*.png --------------------------------------------------------------------------------


def _bar_rows() -> list[dict[str, Any]]:
    """Episodes of three entrants and the do-nothing one: a skewed non-negative chattering (most near
    0, a few large: mean - std < 0) and failures (none for two entrants, 2 of 20 for one)."""
    rng = np.random.default_rng(3)
    rows = []
    for name, fails, ret in (
        ("dobc_mpc", 0, -0.6),
        ("a_very_long_entrant_name", 2, -0.8),
        ("pid", 0, -0.7),
        ("zero", 6, -100.0),
    ):
        for seed in range(20):
            chat = float(rng.exponential(5.0) if seed % 5 else rng.exponential(200.0))
            rows.append({"entrant": name, "scenario": "s", "seed": seed, "return": ret + 0.01 * seed,
                         "chattering": chat, "failure": 1.0 if seed < fails else 0.0})  # fmt: skip
    return rows


def _bar(metric: str) -> tuple[Figure, Axes]:
    table = {k: leaderboard.METRICS[k] for k in ("return", "chattering", "failure")}
    rows = _bar_rows()
    agg = leaderboard.aggregate(rows, table)
    fig = Figure(figsize=(7, 3.8), layout="constrained")
    ax = fig.subplots()
    leaderboard._bar_chart(ax, agg, metric, table, rows)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.draw_without_rendering()
    return fig, ax


def _error_ends(ax: Axes) -> np.ndarray:
    """(n, 2) lower and upper end of each bar's error bar."""
    from matplotlib.container import ErrorbarContainer

    bars = next(c for c in ax.containers if isinstance(c, ErrorbarContainer))
    lines = bars.lines[2][0]
    return np.array([[seg[:, 1].min(), seg[:, 1].max()] for seg in lines.get_segments()])


def test_a_non_negative_metric_has_no_error_bar_below_zero_and_labels_do_not_overlap() -> None:
    rows = _bar_rows()
    stds = [np.std([r["chattering"] for r in rows if r["entrant"] == n], ddof=1) for n in ("dobc_mpc", "pid")]
    means = [np.mean([r["chattering"] for r in rows if r["entrant"] == n]) for n in ("dobc_mpc", "pid")]
    assert any(m - s < 0 for m, s in zip(means, stds))  # mean - std would dip below zero
    fig, ax = _bar("chattering")
    ends = _error_ends(ax)
    assert ends.shape == (3, 2) and np.all(ends[:, 0] >= 0.0) and np.all(ends[:, 1] > ends[:, 0])
    assert ax.get_ylim()[0] == 0.0 and ax.get_ylim()[1] >= ends[:, 1].max()
    heights = np.array([p.get_height() for p in ax.patches])
    assert np.all((ends[:, 0] <= heights) & (heights <= ends[:, 1]))  # each interval holds its mean
    renderer = fig.canvas.get_renderer()
    labels = [t.get_window_extent(renderer) for t in ax.get_xticklabels()]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["dobc_mpc", "pid", "a_very_long_entrant_name"]
    for a, b in zip(labels, labels[1:]):
        assert not a.overlaps(b)
    _inside(fig, [*ax.get_xticklabels(), ax.title, ax.yaxis.label])


def test_the_failure_chart_is_a_rate_with_a_wilson_interval_and_counts() -> None:
    fig, ax = _bar("failure")
    heights = [p.get_height() for p in ax.patches]
    assert heights == pytest.approx([0.0, 0.0, 10.0])  # %, best first: 0/20, 0/20, 2/20
    ends = _error_ends(ax)
    lo, hi = leaderboard.wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-3)  # no failure in 20: up to 16%
    np.testing.assert_allclose(ends[0], [0.0, 100 * hi])
    assert np.all(ends >= 0.0) and np.all(ends <= 100.0)
    counts = [t.get_text() for t in ax.texts]
    assert counts == ["0/20", "0/20", "2/20"]
    assert ax.get_ylabel() == "failure (%)" and ax.get_ylim()[0] == 0.0
    # The do-nothing entrant's 30% is inside the scale (2/20's interval reaches 30.1%): a dashed line.
    ref = next(ln for ln in ax.get_lines() if ln.get_label() == "zero (do nothing): 30% (6/20)")
    assert ref.get_linestyle() == "--" and list(ref.get_ydata()) == [30.0, 30.0]
    assert ax.get_ylim()[1] > 100 * leaderboard.wilson_interval(2, 20)[1] > 30.0
    _inside(fig, [*ax.texts, ax.title])


def test_mean_interval_stays_inside_the_values_range() -> None:
    x = [0.0] * 18 + [100.0, 300.0]
    lo, hi = leaderboard.mean_interval(x)
    assert 0.0 <= lo < np.mean(x) < hi <= 300.0
    assert leaderboard.mean_interval([2.0]) == (2.0, 2.0)
    assert all(math.isnan(v) for v in leaderboard.mean_interval([math.nan]))


# --- the intervention figure shows the arm ----------------------------------------------------


def _reach_obs() -> np.ndarray:
    """The arm's columns (q, q_dot, q_goal): from the stow to a first target in 1-2 s, a second in 3-4 s."""
    t = np.arange(T + 1) * 0.05
    stow, g1, g2 = np.array([0.0, -1.57, 1.57]), np.array([0.2, -0.5, 0.6]), np.array([-0.4, -0.3, 0.8])
    q, goal = np.tile(stow, (T + 1, 1)), np.tile(g1, (T + 1, 1))
    for a, b, start, end in ((stow, g1, 1.0, 2.0), (g1, g2, 3.0, 4.0)):
        s = np.clip((t - start) / (end - start), 0.0, 1.0)[:, None]
        moving = (t >= start) & (t <= end)
        q[t >= start] = (a + (b - a) * s)[t >= start]
        if b is g2:
            goal[t >= start] = g2
        q[moving] = (a + (b - a) * s)[moving]
    qdot = np.vstack([np.zeros((1, 3)), np.diff(q, axis=0) / 0.05])
    assert len(ARM_OBS_NAMES) == 9
    return np.hstack([q, qdot, goal])


def _tip(q: np.ndarray) -> np.ndarray:
    return arm.arm_points([*q, 0.0], np.zeros(4), np.zeros(4), NOMINAL_ARM)[arm.TIP, :2]


def test_the_intervention_figure_shows_the_joints_their_targets_and_the_arm_from_above() -> None:
    obs = _reach_obs()
    fig = plot_intervention({"antsmc": _station("a", obs), "dobc_arm_ff": _station("b", obs)})
    ax_q = _axes(fig, "the arm's joints")
    lines = {ln.get_label(): ln for ln in ax_q.get_lines()}
    np.testing.assert_allclose(lines["q1"].get_ydata(), obs[:, 0])
    np.testing.assert_allclose(lines["q2 target"].get_ydata(), obs[:, 7])
    assert lines["q2 target"].get_linestyle() == "--" and lines["q2"].get_linestyle() == "-"
    ax_top = _axes(fig, "the arm from above")
    stars = [ln for ln in ax_top.get_lines() if ln.get_marker() == "*"]
    got = sorted((round(float(s.get_xdata()[0]), 6), round(float(s.get_ydata()[0]), 6)) for s in stars)
    want = sorted((round(float(p[0]), 6), round(float(p[1]), 6)) for p in (_tip(obs[0, 6:9]), _tip(obs[-1, 6:9])))
    assert got == want  # one star per reach target, at its tip
    arms = [ln for ln in ax_top.get_lines() if len(ln.get_xdata()) == 4]  # mount, elbow, wrist, tip
    assert len(arms) == 3  # at the start and at the two reaches' ends
    np.testing.assert_allclose(arms[-1].get_xydata()[0], NOMINAL_ARM.mount[:2])
    np.testing.assert_allclose(arms[-1].get_xydata()[3], _tip(obs[-1, :3]), atol=1e-9)
    fig.draw_without_rendering()
    (x0, x1), (y0, y1) = ax_top.get_xlim(), ax_top.get_ylim()
    for p in (_tip(obs[0, 6:9]), _tip(obs[-1, 6:9])):
        assert x0 < p[0] < x1 and y0 < p[1] < y1
    _inside(fig, [ax.title for ax in fig.axes])


# --- the gait panel keeps off the vehicle -----------------------------------------------------


def test_the_gait_panel_moves_left_when_the_vehicle_would_be_under_it() -> None:
    right, left = G.GAIT_SPOTS
    l0, t0, r0, b0 = G.gait_panel_box(right)
    assert G.gait_panel_origin(None, 50.0) == right
    assert G.gait_panel_origin((FRAME_WIDTH / 2, FRAME_HEIGHT / 2), 60.0) == right  # centred: the default
    assert G.gait_panel_origin(((l0 + r0) / 2, (t0 + b0) / 2), 30.0) == left
    lb = G.gait_panel_box(left)
    assert lb[2] < l0 and lb[0] >= 0 and lb[3] <= FRAME_HEIGHT - 62  # on the left, above the scale bar
    img = Image.new("RGB", (FRAME_WIDTH, FRAME_HEIGHT), (200, 0, 0))
    G.draw_gait_panel(img, np.zeros((4, 4)), 2.0, left)
    px = np.asarray(img)
    assert tuple(px[lb[1] + 2, lb[0] + 120]) == _PANEL and tuple(px[t0 + 2, l0 + 120]) == (200, 0, 0)


def test_a_rendered_frame_with_the_vehicle_bottom_right_draws_the_panel_on_the_left() -> None:
    import gymnasium as gym

    import ubvms_gym  # noqa: F401  (registers the envs)

    env = gym.make("UBVMS-Station-v0", render_mode="rgb_array", disturbances=[])
    env.reset(seed=0)
    sim = env.unwrapped.sim  # type: ignore[attr-defined]
    xd, yd = (float(v) for v in sim.target[0, :2])
    sim.state[0, 0], sim.state[0, 1] = xd + 1.6, yd - 1.35  # the view zooms to 2 m: bottom right
    frame = env.render()
    env.close()
    lb, rb = G.gait_panel_box(G.GAIT_SPOTS[1]), G.gait_panel_box(G.GAIT_SPOTS[0])
    assert tuple(frame[lb[1] + 2, lb[0] + 120]) == _PANEL  # above the header text
    hull = np.array([243, 176, 64])  # the hull's orange (canvas._HULL) shows where the default panel was
    region = frame[rb[1] : rb[3], rb[0] : rb[2]].reshape(-1, 3)
    assert np.any(np.all(np.abs(region.astype(int) - hull) < 40, axis=1))


def test_the_intervention_leaderboard_draws_its_trajectories_with_the_arm(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import ubvms_gym.viz.plotting as plotting

    made: list[Figure] = []

    def spy(trajs: Any, path: Any = None, title: Any = None, colors: Any = None) -> Figure:
        made.append(plot_intervention(trajs, path, title, colors))
        return made[-1]

    monkeypatch.setattr(plotting, "plot_intervention", spy)
    obs = _reach_obs()
    trajs = {"s": {"dobc_mpc": [_station("a", obs)], "lqr": [_station("b", obs)]}}
    rows = [{"entrant": n, "scenario": "s", "seed": 0, "return": r} for n, r in (("dobc_mpc", -1.0), ("lqr", -2.0))]
    agg = leaderboard.aggregate(rows, {"return": leaderboard.METRICS["return"]})
    path = leaderboard.plot_examples(tmp_path, agg, trajs)
    assert path.name == "trajectories_s.png" and path.is_file() and len(made) == 1
    assert any(ax.get_title().startswith("the arm from above") for ax in made[0].axes)


def test_a_long_entrant_name_wraps_in_the_comparison_table() -> None:
    from ubvms_gym.viz.plotting import _wrap_name

    assert _wrap_name("ppo_residual_intervention") == "ppo_residual_\nintervention"
    assert _wrap_name("ppo_residual_mpc") == "ppo_residual_mpc"  # 16 characters: one line
    fig = plot_comparison({"ppo_residual_intervention": _station("a"), "lqr": _station("b")})
    table = next(a for a in fig.axes if a.tables).tables[0]
    assert table[(1, 0)].get_text().get_text() == "ppo_residual_\nintervention"
    assert table[(1, 0)].get_fontsize() >= 6.5  # wrapped: about 6.7 pt (5.5 pt on one line)
