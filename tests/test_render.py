"""Rendering, videos and trajectory plots: frames are real pictures of the state."""

from __future__ import annotations

import math
import sys

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import ubvms_gym
from ubvms_gym.envs.vector import UBVMSStationVectorEnv
from ubvms_gym.eval.rollout import record_trajectory
from ubvms_gym.eval.video import record_episode
from ubvms_gym.viz import canvas as C
from ubvms_gym.viz import render as R

# Fixed pose so the view is the closest zoom (1.25 m half height, 192 px/m) centred on the target.
POSE = [0.5, 0.3, 0.4]
FLAP = np.tile([0.0, 0.0, 0.0, 0.4], 4)  # A = 15 deg, f = 1 Hz, theta = 0.4 rad on every flipper


def _env(**kw):
    kw.setdefault("disturbances", [])
    return gym.make(ubvms_gym.ENV_ID, render_mode="rgb_array", **kw)


def _px(x: float, y: float, half: float = 1.25) -> tuple[int, int]:
    """Row, column of the earth point (x, y) m with the target at the origin."""
    s = (R.FRAME_HEIGHT / 2) / half
    return int(round(R.FRAME_HEIGHT / 2 - y * s)), int(round(R.FRAME_WIDTH / 2 + x * s))


def test_rgb_array_frame_is_uint8_image_of_frame_size():
    env = _env()
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (R.FRAME_HEIGHT, R.FRAME_WIDTH, 3) == (480, 640, 3)
    assert frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # a picture, not a blank
    env.close()


def test_frame_draws_body_at_pose_and_nose_along_heading():
    env = _env(initial_pose=POSE)
    env.reset(seed=0)
    frame = env.render()  # zero flipper command: no thrust arrows over the body
    x, y, psi = POSE
    assert tuple(frame[_px(x, y)]) == C._BODY
    ahead = _px(x + 0.33 * math.cos(psi), y + 0.33 * math.sin(psi))  # inside the nose triangle
    assert tuple(frame[ahead]) == C._NOSE
    behind = _px(x - 0.6 * math.cos(psi), y - 0.6 * math.sin(psi))  # past the stern: water
    assert tuple(frame[behind]) != C._BODY
    env.close()


def test_same_seed_and_actions_give_identical_frames():
    a, b = _env(initial_pose=POSE, disturbances=None), _env(initial_pose=POSE, disturbances=None)
    fa, fb = [], []
    for env, out in ((a, fa), (b, fb)):
        env.reset(seed=7)
        out.append(env.render())
        for _ in range(8):
            env.step(FLAP)
            out.append(env.render())
    assert all(np.array_equal(p, q) for p, q in zip(fa, fb))
    assert not np.array_equal(fa[0], fa[-1])  # the vehicle moved and the flippers flapped
    diff = np.any(fa[0] != fa[-1], axis=2)
    assert diff.sum() > 200


def test_frame_changes_with_flapping_angle_at_the_same_pose():
    env = _env(initial_pose=POSE)
    env.reset(seed=0)
    env.step(FLAP)
    sim = env.unwrapped.sim
    first = env.render()
    sim.state[0, 6:10] += math.pi / 2  # only the flapping phase Phi changes
    assert not np.array_equal(first, env.render())
    env.close()


def test_vector_env_sub_env_frame_equals_single_env_frame():
    venv = UBVMSStationVectorEnv(num_envs=2, render_mode="rgb_array")
    env = gym.make(ubvms_gym.ENV_ID, render_mode="rgb_array")
    venv.reset(seed=5)
    env.reset(seed=5)
    for _ in range(4):
        venv.step(np.tile(FLAP, (2, 1)))
        env.step(FLAP)
        fv, fs = venv.render(), env.render()
    assert np.array_equal(fv, fs)


def test_reset_clears_trail_so_first_frame_repeats():
    env = _env(disturbances=None)
    env.reset(seed=3)
    first = env.render()
    for _ in range(10):
        env.step(FLAP)
        env.render()
    env.reset(seed=3)
    assert np.array_equal(env.render(), first)
    env.close()


def test_human_mode_runs_headless_with_dummy_video_driver(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    env = gym.make(ubvms_gym.ENV_ID, render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step(FLAP)  # the env renders each step in human mode
    assert env.render() is None
    renderer = env.unwrapped._renderer
    assert renderer._window is not None and renderer._window.get_size() == (R.FRAME_WIDTH, R.FRAME_HEIGHT)
    env.close()
    assert env.unwrapped._renderer is None


def test_human_mode_without_pygame_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame now raises ImportError
    env = gym.make(ubvms_gym.ENV_ID, render_mode="human")
    env.reset(seed=0)
    with pytest.raises(gym.error.DependencyNotInstalled, match=r'pip install "ubvms-gym\[render\]"'):
        env.render()


def test_record_trajectory_shapes_and_observer_estimate():
    class Policy:
        name = "const"
        d_hat = np.zeros((1, 3))

        def predict(self, obs, state, episode_start, deterministic):
            self.d_hat = self.d_hat + 0.01
            return np.zeros(3, dtype=np.float32), state

    env = gym.make(ubvms_gym.ENV_ID, action_mode="wrench")
    traj = record_trajectory(env, Policy(), seed=2, max_steps=12)
    assert traj.t.shape == (13,) and np.allclose(traj.t, 0.05 * np.arange(13))
    assert traj.pose.shape == traj.pose_error.shape == traj.disturbance.shape == (13, 3)
    assert traj.wrench.shape == (12, 3) and traj.flipper_forces.shape == (12, 4)
    assert traj.action.shape == (12, 3) and traj.reward.shape == (12,)
    assert np.allclose(traj.d_hat[:, 0], 0.01 * np.arange(1, 13))
    assert np.allclose(traj.pose_error[:, :2], traj.target[:2] - traj.pose[:, :2])
    assert traj.entrant == "const" and traj.seed == 2 and traj.scenario == "default"
    assert np.all(traj.reward < 0)
    env.close()


def test_record_episode_writes_mp4_and_gif(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    mp4 = record_episode(lambda: _env(), None, tmp_path / "ep.mp4", max_steps=10)
    assert mp4 == tmp_path / "ep.mp4" and mp4.read_bytes()[4:8] == b"ftyp" and mp4.stat().st_size > 1000
    gif = record_episode(_env(), lambda obs: FLAP, tmp_path / "ep.gif", max_steps=10)
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 11 and im.size == (640, 480)


def test_save_video_appends_mp4_to_a_name_without_video_suffix(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    frames = [np.full((48, 64, 3), v, dtype=np.uint8) for v in (0, 128, 255)]
    assert R.save_video(frames, tmp_path / "video_pid", fps=20) == tmp_path / "video_pid.mp4"
    assert (tmp_path / "video_pid.mp4").stat().st_size > 0


def test_save_video_falls_back_to_gif_without_ffmpeg(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    frames = [np.full((48, 64, 3), v, dtype=np.uint8) for v in (0, 128, 255)]
    path = R.save_video(frames, tmp_path / "v.mp4", fps=20)
    assert path == tmp_path / "v.gif"
    with Image.open(path) as im:
        assert im.n_frames == 3


def test_record_video_wrapper_writes_a_video(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.make(ubvms_gym.ENV_ID, render_mode="rgb_array", max_episode_steps=8)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda e: e == 0, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(FLAP)
        done = terminated or truncated
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_plot_trajectory_and_comparison_write_pngs(tmp_path):
    from ubvms_gym.viz.plotting import plot_comparison, plot_trajectory

    env = gym.make(ubvms_gym.ENV_ID, action_mode="wrench")
    traj = record_trajectory(env, None, seed=1, max_steps=20)
    traj.policy_data["d_hat"] = traj.disturbance[:-1] + 0.01
    fig = plot_trajectory(traj, tmp_path / "traj.png", title="short")
    assert fig.get_suptitle() == "short"
    with Image.open(tmp_path / "traj.png") as im:
        assert im.format == "PNG" and im.size[0] > 1000 and im.size[1] > 600
    other = record_trajectory(env, lambda obs: np.array([0.5, 0.0, 0.0]), seed=1, max_steps=20, entrant="push")
    plot_comparison({"zero": traj, "push": other}, tmp_path / "cmp.png")
    assert (tmp_path / "cmp.png").stat().st_size > 10_000
    env.close()


def test_record_trajectory_gives_the_runner_s_trajectory_for_the_same_seed():
    from ubvms_gym.eval.rollout import run

    class Zero:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((np.shape(obs)[0], 3)) if np.ndim(obs) == 2 else np.zeros(3), None

    env = gym.make("UBVMS-Station-v0", scenario="test_s1_3dof", action_mode="wrench")
    single = record_trajectory(env, Zero(), seed=3)
    batch = run(lambda venv: Zero(), "test_s1_3dof", [3], env_kwargs={"action_mode": "wrench"})[0]
    assert single.onset == batch.onset == 4.5 and single.offset == batch.offset == 8.5
    for key in ("obs", "reward", "pose_error", "wrench"):
        np.testing.assert_array_equal(getattr(single, key), getattr(batch, key))


# --- the track env: the reference, its look-ahead and the tracking errors -------------

CIRCLE = {"type": "circle", "radius": 2.0, "speed": 0.2}  # centre (0, 0), phase 0: starts at (2, 0)


def _track_env(**kw):
    kw.setdefault("disturbances", [])
    return gym.make("UBVMS-Track-v0", render_mode="rgb_array", **kw)


def _near(frame: np.ndarray, rc: tuple[int, int], color: tuple[int, int, int], r: int = 2) -> bool:
    """Whether a pixel within ``r`` px of row/column ``rc`` has exactly ``color``."""
    patch = frame[rc[0] - r : rc[0] + r + 1, rc[1] - r : rc[1] + r + 1].reshape(-1, 3)
    return bool(np.any(np.all(patch == color, axis=1)))


def test_track_frame_draws_the_reference_circle_and_the_lookahead_on_the_closed_form():
    # At the reset the view is centred on the reference's start (2, 0), 192 px/m; the vehicle sits
    # on it (zero offset), heading +y. Look-ahead 1, 2 and 3 s: angles w t = 0.1 t rad ahead.
    env = _track_env(reference=CIRCLE, initial_pose=[0.0, 0.0, 0.0], lookahead=[20, 40, 60])
    env.reset(seed=0)
    frame = env.render()
    for theta in (0.1, 0.2, 0.3):  # the dots' centres (0.035 m radius, over the vehicle)
        assert tuple(frame[_px(2 * math.cos(theta) - 2, 2 * math.sin(theta))]) == C._LOOK
    for theta in (-0.35, -0.45, -0.55):  # the lap behind the start, clear of the vehicle and panels
        on = _px(2 * math.cos(theta) - 2, 2 * math.sin(theta))
        off = _px(2.25 * math.cos(theta) - 2, 2.25 * math.sin(theta))  # 25 cm outside the circle
        assert _near(frame, on, C._REFERENCE) and not _near(frame, off, C._REFERENCE)
    station = _env(initial_pose=[0.0, 0.0, 0.0]).unwrapped  # a station frame draws none of it
    station.reset(seed=0)
    plain = station.render()
    assert not np.any(np.all(plain == C._REFERENCE, axis=2)) and not np.any(np.all(plain == C._LOOK, axis=2))
    env.close()


def test_track_frame_draws_a_line_from_its_start_only():
    env = _track_env(reference={"type": "line", "speed": 0.2}, initial_pose=[0.0, 0.0, 0.0])
    env.reset(seed=0)
    frame = env.render()  # t = 0: the line starts under the vehicle and runs along +x
    assert _near(frame, _px(1.2, 0.0), C._REFERENCE) and _near(frame, _px(1.5, 0.0), C._REFERENCE)
    assert not _near(frame, _px(-1.2, 0.0), C._REFERENCE, r=6)
    env.close()


def test_track_frame_text_has_the_along_and_cross_track_error_of_the_start_offset():
    # Pose = reference + (0.1, 0.05): the error is (-0.1, -0.05); the tangent at the start is +y, so
    # along-track = -0.05 m and cross-track (left normal -x) = +0.1 m.
    env = _track_env(reference=CIRCLE, initial_pose=[0.1, 0.05, 0.0])
    env.reset(seed=0)
    env.render()
    renderer = env.unwrapped._renderer
    text = renderer._track_lines(0, R.reference_ahead(renderer.sim, 0, 0.0)[1])
    assert text == ["along  -0.050 m   cross  +0.100 m", "ref circle 0.20 m/s  ahead 0.25 0.5 1 s"]
    env.close()


def test_track_plots_draw_the_reference_and_the_along_and_cross_track_errors(tmp_path):
    from ubvms_gym.viz.plotting import plot_comparison, plot_trajectory, summary

    env = gym.make("UBVMS-Track-v0", reference=CIRCLE, disturbances=[], action_mode="wrench")
    traj = record_trajectory(env, None, seed=1, max_steps=120)
    theta = 0.1 * traj.t  # the circle's angle, w = 0.2 / 2 rad/s
    fig = plot_trajectory(traj, tmp_path / "track.png")
    assert fig.get_suptitle().startswith("UBVMS-Track-v0 episode")
    ax_xy = next(ax for ax in fig.axes if ax.get_title().startswith("path against the reference"))
    ref = next(line for line in ax_xy.get_lines() if line.get_label() == "reference")
    np.testing.assert_allclose(ref.get_xdata(), 2 * np.cos(theta), rtol=0, atol=1e-9)
    np.testing.assert_allclose(ref.get_ydata(), 2 * np.sin(theta), rtol=0, atol=1e-9)
    # Along and cross-track by hand: the error on the tangent (-sin, cos) and on the normal -(cos, sin).
    e = np.column_stack([2 * np.cos(theta), 2 * np.sin(theta)]) - traj.pose[:, :2]
    along = -e[:, 0] * np.sin(theta) + e[:, 1] * np.cos(theta)
    cross = -e[:, 0] * np.cos(theta) - e[:, 1] * np.sin(theta)
    ax_e = next(ax for ax in fig.axes if ax.get_title() == "tracking error = reference - pose")
    lines = {line.get_label(): line.get_ydata() for line in ax_e.get_lines()}
    np.testing.assert_allclose(lines["along-track"], along, rtol=0, atol=1e-6)
    np.testing.assert_allclose(lines["cross-track"], cross, rtol=0, atol=1e-6)
    m = summary(traj)
    assert m["rms_along"] == pytest.approx(np.sqrt(np.mean(along[1:] ** 2)), abs=1e-7)
    assert m["rms_cross"] == pytest.approx(np.sqrt(np.mean(cross[1:] ** 2)), abs=1e-7)
    assert m["max_track"] == pytest.approx(np.max(np.hypot(e[100:, 0], e[100:, 1])), abs=1e-7)  # t >= 5 s
    with Image.open(tmp_path / "track.png") as im:
        assert im.format == "PNG" and im.size[0] > 1000
    # Two entrants on one seed share the reference: it is drawn once; another phase draws a second.
    push = record_trajectory(env, lambda obs: np.array([0.5, 0.0, 0.0]), seed=1, max_steps=40, entrant="push")
    ranged = gym.make("UBVMS-Track-v0", reference={**CIRCLE, "phase": [-3.0, 3.0]}, disturbances=[])
    other = record_trajectory(ranged, None, seed=2, max_steps=60, entrant="other")
    for trajs, n_refs in (({"zero": traj, "push": push}, 1), ({"zero": traj, "other": other}, 2)):
        fig = plot_comparison(trajs)
        ax_xy = next(ax for ax in fig.axes if ax.get_title().startswith("path against the reference"))
        assert sum(line.get_linestyle() == "--" for line in ax_xy.get_lines()) == n_refs
    env.close()


def test_station_summary_keys_are_unchanged():
    from ubvms_gym.viz.plotting import is_track, summary

    env = gym.make(ubvms_gym.ENV_ID, action_mode="wrench")
    traj = record_trajectory(env, None, seed=1, max_steps=10)
    assert not is_track(traj)
    assert list(summary(traj)) == [
        "rms_exy",
        "max_exy",
        "final_exy",
        "iae",
        "rms_epsi_deg",
        "rms_force",
        "return",
        "duration",
    ]


def test_plot_tracking_draws_every_episode_and_refuses_station_trajectories():
    from ubvms_gym.viz.plotting import plot_tracking

    env = gym.make("UBVMS-Track-v0", reference=CIRCLE, disturbances=[], action_mode="wrench")
    zero = [record_trajectory(env, None, seed=s, max_steps=30) for s in (1, 2)]
    push = [record_trajectory(env, lambda obs: np.array([0.5, 0.0, 0.0]), seed=1, max_steps=30)]
    fig = plot_tracking({"zero": zero, "push": push}, colors={"zero": "#000000", "push": "#ff0000"})
    ax_xy, ax_e = fig.axes
    refs = [line for line in ax_xy.get_lines() if line.get_label() == "reference"]
    assert len(refs) == 1  # one circle, the same phase for every seed: drawn once
    theta = 0.1 * zero[0].t
    np.testing.assert_allclose(refs[0].get_xdata(), 2 * np.cos(theta), rtol=0, atol=1e-9)
    curves = list(ax_e.get_lines())
    assert [c.get_color() for c in curves] == ["#000000", "#000000", "#ff0000"]
    for line, tr in zip(curves, zero + push):  # |e_xy| by hand from the true pose and the circle
        e = np.hypot(2 * np.cos(0.1 * tr.t) - tr.pose[:, 0], 2 * np.sin(0.1 * tr.t) - tr.pose[:, 1])
        np.testing.assert_allclose(line.get_ydata(), e, rtol=0, atol=1e-6)
    assert ax_e.get_yscale() == "log"
    station = record_trajectory(gym.make(ubvms_gym.ENV_ID, action_mode="wrench"), None, seed=1, max_steps=5)
    with pytest.raises(ValueError, match=r"needs UBVMS-Track-v0 trajectories; \['station'\] has station ones"):
        plot_tracking({"zero": zero, "station": [station]})
    with pytest.raises(ValueError, match=r"colors has no colour for \['push'\]"):
        plot_tracking({"zero": zero, "push": push}, colors={"zero": "k"})
    with pytest.raises(ValueError, match="at least one trajectory per entrant"):
        plot_tracking({"zero": []})
    env.close()
