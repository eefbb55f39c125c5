"""The gait made visible: ``info["flipper_params"]``, ``Trajectory.flipper_params``,
the trajectory plot's gait panels and the renderer's fans, bias lines and gait panel."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.patches import StepPatch

import ubvms_gym
from ubvms_gym.envs.vector import UBVMSStationVectorEnv
from ubvms_gym.eval import metrics
from ubvms_gym.eval.rollout import rollout
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.sim import numpy_step as reference
from ubvms_gym.sim.flippers import invert_flipper
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, THRUST_MODELS
from ubvms_gym.viz import gait_panel as G
from ubvms_gym.viz import render as R
from ubvms_gym.viz.plotting import plot_trajectory
from ubvms_gym.viz.style import FLIPPER_COLOURS, rgb

# Flipper actions exact in float32 (the rollout casts actions to float32), one row per flipper
# (amplitude, frequency, phase, bias); RR's first two are outside [-1, 1] and get clipped.
ACTION = np.array([[0.0, 0.5, -0.5, 0.25], [-1.0, -1.0, 1.0, -1.0], [1.0, 1.0, 0.0, 1.0], [1.5, -2.0, 0.25, -0.375]])
# Scaled by hand: A = (pi / 6) (a + 1) / 2 rad (30 deg at most), f = 2 (a + 1) / 2 Hz, phi = pi a, theta = 1.0 a rad.
EXPECTED = np.array([[math.pi / 12, 1.5, -math.pi / 2, 0.25], [0.0, 0.0, math.pi, -1.0],
                     [math.pi / 6, 2.0, 0.0, 1.0], [math.pi / 6, 0.0, math.pi / 4, -0.375]]).ravel()  # fmt: skip
# Wrench actions whose allocated flipper forces are all well away from 0 (the flapping inversion's
# bias is the force's sign).
WRENCHES = np.array([[0.6, 0.2, 0.1], [0.2, -0.7, 0.3], [-0.5, -0.25, 0.125], [0.9, 0.9, 0.9]])


def test_the_limits_the_hand_scaling_assumes() -> None:
    fl = NOMINAL_FLIPPERS
    assert (fl.amp_max, fl.freq_max, fl.bias_max) == (math.radians(30.0), 2.0, 1.0)


def test_flipper_mode_records_the_scaled_action_in_both_envs_and_the_trajectory() -> None:
    env = gym.make(ubvms_gym.ENV_ID, disturbances=[])
    _, info = env.reset(seed=0)
    assert info["flipper_params"].shape == (16,) and np.all(info["flipper_params"] == 0.0)  # reset: no gait yet
    *_, info = env.step(ACTION.ravel())
    np.testing.assert_allclose(info["flipper_params"], EXPECTED, rtol=1e-15, atol=1e-15)
    info["flipper_params"][:] = 7.0  # a copy: the kernel's own array is untouched
    assert np.array_equal(env.unwrapped.sim.cmd[0], EXPECTED)

    venv = UBVMSStationVectorEnv(num_envs=2, max_episode_steps=2, disturbances=[])
    venv.reset(seed=0)
    other = np.zeros(16)  # A = 15 deg, f = 1 Hz, phi = 0, theta = 0 on every flipper
    for step in range(3):
        *_, vinfo = venv.step(np.stack([ACTION.ravel(), other]))
        assert vinfo["flipper_params"].shape == (2, 16)
        if step < 2:
            np.testing.assert_allclose(vinfo["flipper_params"][0], EXPECTED, rtol=1e-15, atol=1e-15)
            np.testing.assert_allclose(
                vinfo["flipper_params"][1], np.tile([math.pi / 12, 1.0, 0.0, 0.0], 4), rtol=1e-15
            )
        else:  # the autoreset step: the gait starts again from zero
            assert np.all(vinfo["flipper_params"] == 0.0)

    traj = rollout(env, lambda obs: ACTION.ravel(), [3], max_steps=5)[0]
    assert traj.flipper_params.shape == (5, 16)
    np.testing.assert_allclose(traj.flipper_params, np.tile(EXPECTED, (5, 1)), rtol=1e-15, atol=1e-15)


def _wrench_episode(model: str, **kw: object) -> tuple[Trajectory, np.ndarray]:
    env = gym.make(ubvms_gym.ENV_ID, action_mode="wrench", thrust_model=model, disturbances=[], **kw)
    k = iter(range(100))
    traj = rollout(env, lambda obs: WRENCHES[next(k) % len(WRENCHES)], [1], max_steps=8)[0]
    return traj, env.unwrapped.sim.fp


@pytest.mark.parametrize("model", THRUST_MODELS)
def test_wrench_mode_records_the_inversion_of_the_recorded_forces(model: str) -> None:
    # In ``flapping`` each flipper's thrust ripples at 2 f = 4 Hz, so a step's mean is the cycle
    # mean the inversion aims at only over whole ripple periods: a 0.25 s control period is one.
    kw = {"control_period": 0.25, "substeps": 10} if model == "flapping" else {}
    traj, fp = _wrench_episode(model, **kw)
    assert np.abs(traj.flipper_forces).min() > 0.5  # every bias sign well defined
    m = THRUST_MODELS.index(model)
    inverted = [[invert_flipper(m, f, j, fp) for j, f in enumerate(row)] for row in traj.flipper_forces]
    np.testing.assert_allclose(traj.flipper_params, np.reshape(inverted, (-1, 16)), rtol=1e-12, atol=1e-12)
    if model == "flapping":  # the inversion's gait: full frequency, phases pi j / 4, bias +-bias_max
        assert np.all(traj.flipper_params[:, 1::4] == 2.0)
        assert np.allclose(traj.flipper_params[:, 2::4], math.pi / 4 * np.arange(4))
        assert np.all(np.abs(traj.flipper_params[:, 3::4]) == 1.0)
    else:
        assert np.all(traj.flipper_params.reshape(-1, 4, 4)[..., :3] == 0.0)  # fal: the bias alone, no flapping


@pytest.mark.parametrize("model", THRUST_MODELS)
def test_wrench_mode_gait_equals_the_numpy_reference_of_the_actions(model: str) -> None:
    """At the default 0.05 s period: the plain-NumPy statement of allocation and inversion."""
    traj, _ = _wrench_episode(model)
    want = reference.flipper_params(traj.action, "wrench", model).reshape(-1, 16)
    np.testing.assert_allclose(traj.flipper_params, want, rtol=1e-12, atol=1e-12)


def test_trajectories_without_the_gait_still_load_score_and_plot() -> None:
    env = gym.make(ubvms_gym.ENV_ID, action_mode="wrench", disturbances=[])
    traj = rollout(env, lambda obs: WRENCHES[0], [2], max_steps=6)[0]
    old = {f.name: getattr(traj, f.name) for f in dataclasses.fields(traj) if f.name != "flipper_params"}
    loaded = Trajectory.from_dict(old)  # the dict of a release before the field existed
    assert loaded.flipper_params is None and "flipper_params" not in loaded.policy_data
    kwargs = {k: v for k, v in old.items() if k != "policy_data"}
    assert Trajectory(**kwargs).flipper_params is None  # constructed as before, by keyword
    assert metrics.evaluate(loaded) == metrics.evaluate(traj)
    fig = plot_trajectory(loaded)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert not any(lab.startswith(("amplitude", "frequency", "bias")) for lab in labels)
    assert tuple(fig.get_size_inches()) == (14.0, 8.6)  # the figure as it was


def test_trajectory_plot_draws_each_flippers_amplitude_frequency_and_bias_as_stairs() -> None:
    traj, _ = _wrench_episode("flapping")
    fig = plot_trajectory(traj)
    by_label = {ax.get_ylabel(): ax for ax in fig.axes}
    panels = (
        ("amplitude A (deg)", 0, 180 / math.pi),
        ("frequency f (Hz)", 1, 1.0),
        (r"bias $\theta$ (deg)", 3, 180 / math.pi),
    )
    for label, col, scale in panels:
        stairs = [p for p in by_label[label].patches if isinstance(p, StepPatch)]
        assert [p.get_label() for p in stairs] == ["FR", "FL", "RL", "RR"]
        for k, patch in enumerate(stairs):
            data = patch.get_data()
            np.testing.assert_allclose(data.values, scale * traj.flipper_params[:, 4 * k + col], rtol=1e-12)
            np.testing.assert_array_equal(data.edges, traj.t)  # one stair per control period
            assert to_hex(patch.get_edgecolor()) == FLIPPER_COLOURS[k]
    assert by_label["amplitude A (deg)"].get_shared_x_axes().joined(by_label["amplitude A (deg)"], fig.axes[0])


# --- the renderer -------------------------------------------------------------------------------

POSE = [0.5, 0.3, 0.4]  # the closest zoom (1.25 m half height, 192 px/m), as in tests/test_render.py
SCALE = (R.FRAME_HEIGHT / 2) / 1.25  # px/m


def _frame_env(action: np.ndarray) -> gym.Env:
    env = gym.make(ubvms_gym.ENV_ID, render_mode="rgb_array", disturbances=[], initial_pose=POSE)
    env.reset(seed=0)
    env.step(action)
    return env


def _px(xy: np.ndarray) -> np.ndarray:
    """Row, column (float) of an earth point, m, with the target at the origin."""
    return np.array([R.FRAME_HEIGHT / 2 - xy[1] * SCALE, R.FRAME_WIDTH / 2 + xy[0] * SCALE])


def _hinge_and_rest(env: gym.Env, k: int) -> tuple[np.ndarray, float]:
    """Flipper k's hinge (earth m) and the earth angle of its blade at zero bias (aft of its axis)."""
    sim = env.unwrapped.sim
    x, y, psi = sim.state[0, :3]
    c, s = math.cos(psi), math.sin(psi)
    px, py = sim.config.flippers.positions[k]
    return np.array([x + c * px - s * py, y + s * px + c * py]), sim.config.flippers.angles[k] + psi + math.pi


def _near(frame: np.ndarray, rc: np.ndarray, colour: tuple[int, int, int], r: int = 2) -> bool:
    """Whether ``colour`` is exactly somewhere within r px of (row, col)."""
    i, j = np.round(rc).astype(int)
    return bool(np.any(np.all(frame[i - r : i + r + 1, j - r : j + r + 1] == colour, axis=2)))


def test_a_bias_change_redraws_that_flipper_and_its_gait_row_only() -> None:
    still = np.tile([-1.0, -1.0, 0.0, 0.0], 4)  # A = 0, f = 0, theta = 0: no thrust, the vehicle rests
    env = _frame_env(still)
    before = env.render()
    env.unwrapped.sim.cmd[0, 3] = 0.8  # FR's bias, rad: the blade and the bias line turn by 0.8
    after = env.render()
    hinge, rest = _hinge_and_rest(env, 0)
    for bias, frame, other in ((0.8, after, before), (0.0, before, after)):
        tip = _px(hinge + 1.15 * R.FIN_LENGTH * np.array([math.cos(rest + bias), math.sin(rest + bias)]))
        assert _near(frame, tip, rgb(FLIPPER_COLOURS[0])) and not _near(other, tip, rgb(FLIPPER_COLOURS[0]))
    changed = np.argwhere(np.any(before != after, axis=2))
    assert len(changed) > 100
    near_hinge = np.hypot(*(changed - _px(hinge)).T) <= R.FAN_RADIUS * SCALE + 3
    left, top, right, bottom = G._gait_row_box(0)
    in_row = (changed[:, 0] >= top) & (changed[:, 0] < bottom) & (changed[:, 1] >= left) & (changed[:, 1] <= right)
    assert near_hinge.any() and in_row.any()  # the flipper and its "+45.8" bias
    assert np.all(near_hinge | in_row)  # nothing else moved
    env.close()


def test_the_amplitude_fan_is_the_flippers_colour_blended_over_what_lies_below() -> None:
    still = np.tile([-1.0, -1.0, 0.0, 0.0], 4)
    env = _frame_env(still)
    below = env.render()
    env.unwrapped.sim.cmd[0, 8] = 0.5  # RL's amplitude, rad (f = 0, phi = 0: the blade stays at the bias)
    fanned = env.render()
    hinge, rest = _hinge_and_rest(env, 2)
    colour = np.array(rgb(FLIPPER_COLOURS[2]))
    for frac in (0.5, -0.5):  # inside the fan, on either side of the blade
        a = rest + frac * 0.5
        i, j = np.round(_px(hinge + 0.8 * R.FAN_RADIUS * np.array([math.cos(a), math.sin(a)]))).astype(int)
        under = below[i, j].astype(float)
        np.testing.assert_allclose(fanned[i, j], under + 0.45 * (colour - under), atol=2.0)
        assert np.abs(fanned[i, j] - under).max() > 10
    a = rest + 0.8  # outside the fan (beyond +-0.5 rad): untouched
    i, j = np.round(_px(hinge + 0.8 * R.FAN_RADIUS * np.array([math.cos(a), math.sin(a)]))).astype(int)
    assert np.array_equal(fanned[i, j], below[i, j])
    env.close()


@pytest.mark.parametrize(("action", "hz"), [(0.0, 1.0), (1.0, 2.0), (-0.5, 0.5)])
def test_the_frequency_bar_fills_in_proportion_to_the_frequency(action: float, hz: float) -> None:
    gait = np.tile([-1.0, -1.0, 0.0, 0.0], 4)
    gait[1] = action  # FR's frequency
    env = _frame_env(gait)
    assert env.unwrapped.sim.cmd[0, 1] == hz
    frame = env.render()
    _, top, _, bottom = G._gait_row_box(0)
    bar = frame[top:bottom, G._BAR_X0 : G._BAR_X0 + G._BAR_W]
    filled = np.all(bar == rgb(FLIPPER_COLOURS[0]), axis=2).any(axis=0).sum()
    assert filled == round(G._BAR_W * hz / NOMINAL_FLIPPERS.freq_max)
    env.close()
