"""Seeing the arm: the intervention frame's arm and payload, and the rollout's arm records.

Every expected position is computed here from the arm's geometry by hand (the nominal ``ArmParams``:
mount (0.35, 0) m, links 0.20, 0.18, 0.10 m) and the renderer's documented view (target at the frame's
centre, 192 px/m at the closest zoom), not from the renderer's own code.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
import ubvms_gym
from ubvms_gym.eval.rollout import rollout
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.sim.manipulation import H_PICK
from ubvms_gym.sim.params import NOMINAL_PLANT
from ubvms_gym.sim.physics import body_accel
from ubvms_gym.viz import canvas as C
from ubvms_gym.viz import render as R
from ubvms_gym.viz.plotting import arm_channel_acceleration

MOUNT, L1, L2, L3 = (0.35, 0.0), 0.20, 0.18, 0.10
TARGET_Q = (1.2, -0.3, 0.9)
PAUSE, DURATION = 0.93, 1.0  # s: the pick-up at 1.93 s falls inside a 0.05 s step, at 1.95 s
REACH = {"reaches": 1, "targets": list(TARGET_Q), "duration": DURATION, "pause": PAUSE}
ZERO = np.zeros(3, dtype=np.float32)  # wrench mode: no thrust, no flapping


def _env(payload: bool, **kw):
    man = {**REACH, "payload_probability": 1.0 if payload else 0.0, "payload_mass": 1.5}
    return gym.make(ubvms_gym.INTERVENTION_ENV_ID, manipulator=man, disturbances=[], action_mode="wrench",
                    initial_pose=[0.0, 0.0, 0.4], target_pose=[0.0, 0.0, 0.0], **kw)  # fmt: skip


def _chain(q1: float, q2: float, q3: float) -> np.ndarray:
    """Mount, elbow, wrist, tip seen from above (body frame, m): elevation q2, then q2 + q3."""
    a = np.array([math.cos(q1), math.sin(q1)])
    elbow = np.array(MOUNT) + L1 * math.cos(q2) * a
    wrist = elbow + L2 * math.cos(q2 + q3) * a
    return np.array([MOUNT, elbow, wrist, wrist + L3 * math.cos(q2 + q3) * a])


def _pixel(body: np.ndarray, pose: np.ndarray) -> tuple[int, int]:
    """Row, column of a body-frame point (m) for the vehicle at ``pose``, the target at the origin."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x, y = pose[0] + c * body[0] - s * body[1], pose[1] + s * body[0] + c * body[1]
    k = (R.FRAME_HEIGHT / 2) / 1.25
    return int(math.floor(R.FRAME_HEIGHT / 2 - y * k)), int(math.floor(R.FRAME_WIDTH / 2 + x * k))


def _run_to(env, t_end: float) -> np.ndarray:
    env.reset(seed=0)
    frame = env.render()
    while env.unwrapped.sim.state[0, 10] < t_end - 1e-9:
        env.step(ZERO)
        frame = env.render()
    return frame


def test_arm_chain_is_the_hand_kinematics_stowed_mid_reach_and_reached():
    env = _env(payload=False, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    renderer = env.unwrapped._renderer
    assert np.allclose(renderer.arm_chain(0, 0.0)[:4], _chain(0.0, -math.pi / 2, math.pi / 2), atol=1e-15)
    x = 0.25  # a quarter of the way through the reach: s = 10 x^3 - 15 x^4 + 6 x^5
    s = 10 * x**3 - 15 * x**4 + 6 * x**5
    q = [a + (b - a) * s for a, b in zip((0.0, -math.pi / 2, math.pi / 2), TARGET_Q)]
    assert np.allclose(renderer.arm_chain(0, PAUSE + x * DURATION)[:4], _chain(*q), atol=1e-14)
    assert np.allclose(renderer.arm_chain(0, 5.0)[:4], _chain(*TARGET_Q), atol=1e-15)
    assert np.all(np.isnan(renderer.arm_chain(0, 5.0)[4]))  # no payload: no ring
    env.close()


def test_tip_is_drawn_at_the_projection_of_arm_tip():
    env = _env(payload=False, render_mode="rgb_array")
    for t_end, q in ((0.0, (0.0, -math.pi / 2, math.pi / 2)), (3.0, TARGET_Q)):
        frame = _run_to(env, t_end)
        pose = env.unwrapped.sim.state[0, :3].copy()
        assert math.hypot(pose[0], pose[1]) < 0.5  # the closest zoom holds
        tip = _chain(*q)[3]
        assert tuple(frame[_pixel(tip, pose)]) == C._TIP
        # The joints' dots at the mount (stowed: link 1 hangs below it) and, reached, at the elbow.
        assert tuple(frame[_pixel(_chain(*q)[1], pose)]) == C._JOINT
        assert tuple(frame[_pixel(tip + [0.06, 0.0], pose)]) != C._TIP  # 11 px on: past the 4 px dot
    env.close()


def test_stowed_and_reached_frames_differ_only_around_the_two_arms():
    env = _env(payload=False, render_mode="rgb_array")
    stowed = _run_to(env, 0.0)
    sim = env.unwrapped.sim
    pose = sim.state[0, :3].copy()
    sim.state[0, 10] = 3.0  # the same vehicle state, the arm's schedule read after its reach
    reached = env.render()
    changed = np.any(stowed != reached, axis=2)
    changed[:130, :460] = False  # the text panel (time, joints) changes too
    rows, cols = np.nonzero(changed)
    pts = np.array([_pixel(p, pose) for q in ((0.0, -math.pi / 2, math.pi / 2), TARGET_Q) for p in _chain(*q)])
    pad = 8  # px: the link's width and the joints' dots
    assert rows.min() >= pts[:, 0].min() - pad and rows.max() <= pts[:, 0].max() + pad
    assert cols.min() >= pts[:, 1].min() - pad and cols.max() <= pts[:, 1].max() + pad
    assert (
        changed[_pixel(_chain(*TARGET_Q)[3], pose)] and changed[_pixel(_chain(0, -math.pi / 2, math.pi / 2)[3], pose)]
    )
    env.close()


def test_payload_ring_before_the_grasp_and_disc_at_the_tip_after():
    env = _env(payload=True, render_mode="rgb_array")
    frame = _run_to(env, 1.0)
    sim = env.unwrapped.sim
    renderer = env.unwrapped._renderer
    assert np.allclose(renderer.arm_chain(0)[4], _chain(*TARGET_Q)[3], atol=1e-15)  # the ring: the grasp's tip
    tip = _chain(*TARGET_Q)[3]
    assert tuple(frame[_pixel(tip + [0.0, 0.035], sim.state[0, :3])]) != C._PAYLOAD  # a ring, not a disc
    frame = _run_to(env, 3.0)
    pose = sim.state[0, :3].copy()
    assert tuple(frame[_pixel(tip, pose)]) == C._TIP
    # The 0.10 m disc around the 0.02 m tip dot: 0.035 m from its centre is payload.
    for offset in ([0.035, 0.0], [0.0, 0.035], [-0.035, 0.0], [0.0, -0.035]):
        assert tuple(frame[_pixel(tip + offset, pose)]) == C._PAYLOAD
    assert np.all(np.isnan(renderer.arm_chain(0)[4]))
    env.close()


def test_vector_env_frame_equals_the_single_env_frame():
    single = _env(payload=True, render_mode="rgb_array")
    vec = gym.make_vec(ubvms_gym.INTERVENTION_ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       render_mode="rgb_array", manipulator={**REACH, "payload_probability": 1.0, "payload_mass": 1.5},
                       disturbances=[], action_mode="wrench", initial_pose=[0.0, 0.0, 0.4],
                       target_pose=[0.0, 0.0, 0.0])  # fmt: skip
    single.reset(seed=5)
    vec.reset(seed=[5, 6])
    for k in range(50):
        single.step(ZERO)
        vec.step(np.zeros((2, 3), dtype=np.float32))
        if k in (10, 49):  # before and after the grasp
            a, b = single.render(), vec.render()
            assert np.array_equal(a, b)
            assert np.any(np.all(a == C._TIP, axis=2))
    single.close()
    vec.close()


def test_station_frame_has_no_arm():
    env = gym.make(ubvms_gym.ENV_ID, render_mode="rgb_array", disturbances=[], initial_pose=[0.0, 0.0, 0.4])
    env.reset(seed=0)
    frame = env.render()
    assert not np.any(np.all(frame == C._TIP, axis=2)) and not np.any(np.all(frame == C._JOINT, axis=2))
    with pytest.raises(ValueError, match="the arm is drawn on a task with an arm only"):
        env.unwrapped._renderer.arm_chain(0)
    env.close()


def test_human_mode_shows_the_intervention_frame(monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    env = _env(payload=True, render_mode="human")
    env.reset(seed=0)
    env.step(ZERO)
    assert env.render() is None
    assert pygame.display.get_caption()[0] == ubvms_gym.INTERVENTION_ENV_ID
    env.close()


# --- the rollout's arm records ---------------------------------------------------------------


def test_rollout_records_arm_wrench_system_com_and_the_grasp_time():
    env = _env(payload=True)
    traj = rollout(env, None, [3], max_steps=60)[0]
    _, info = env.reset(seed=3)
    pick = float(env.unwrapped.sim.arm[0, H_PICK])
    assert pick == pytest.approx(PAUSE + DURATION, abs=1e-12)
    assert traj.grasp == pytest.approx(math.ceil(pick / 0.05 - 1e-9) * 0.05, abs=1e-9) == pytest.approx(1.95)
    # The same episode stepped by hand: the info arrays, bit for bit.
    wrench, com = [], [info["system_com"]]
    for _ in range(60):
        *_, info = env.step(ZERO)
        wrench.append(info["arm_wrench"])
        com.append(info["system_com"])
    assert traj.arm_wrench.shape == (60, 3) and traj.system_com.shape == (61, 2)
    assert np.array_equal(traj.arm_wrench, np.array(wrench)) and np.array_equal(traj.system_com, np.array(com))
    assert np.abs(traj.arm_wrench).max() > 0.5  # the reach acts
    env.close()


def test_vector_rollout_arm_records_equal_the_single_env_and_station_has_none():
    single = _env(payload=True)
    vec = gym.make_vec(ubvms_gym.INTERVENTION_ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       manipulator={**REACH, "payload_probability": 1.0, "payload_mass": 1.5},
                       disturbances=[], action_mode="wrench", initial_pose=[0.0, 0.0, 0.4],
                       target_pose=[0.0, 0.0, 0.0], max_episode_steps=50)  # fmt: skip
    a = rollout(single, None, [4], max_steps=50)[0]
    b = rollout(vec, None, [4, 9])[0]
    assert np.array_equal(a.arm_wrench, b.arm_wrench) and np.array_equal(a.system_com, b.system_com)
    assert a.grasp == b.grasp == pytest.approx(1.95)
    station = gym.make(ubvms_gym.ENV_ID, disturbances=[])
    s = rollout(station, None, [0], max_steps=5)[0]
    assert s.arm_wrench is None and s.system_com is None and s.grasp is None
    for env in (single, vec, station):
        env.close()


# --- the lumped disturbance: where the arm enters, checked on the recorded episode ---------------


class _PassiveObserver:
    """DOBC-ANTSMC's observer run on the observations while the vehicle gets no thrust (wrench 0)."""

    def __init__(self, env) -> None:
        self.ctrl = baselines.make("dobc_antsmc", env)

    @property
    def d_hat(self) -> np.ndarray | None:
        return self.ctrl.d_hat

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.ctrl.predict(obs, state, episode_start, deterministic)
        return np.zeros(3, dtype=np.float32), state


def _free_reach(current: list[dict]) -> Trajectory:
    """A 2 kg reach (1 s, after a 3 s pause for the observer to settle) with the vehicle free: no thrust."""
    man = {"reaches": 1, "targets": list(TARGET_Q), "duration": 1.0, "pause": 3.0, "payload_probability": 1.0,
           "payload_mass": 2.0}  # fmt: skip
    env = gym.make(ubvms_gym.INTERVENTION_ENV_ID, manipulator=man, disturbances=current, action_mode="wrench",
                   initial_pose=[0.0, 0.0, 0.0], target_pose=[0.0, 0.0, 0.0])  # fmt: skip
    tr = rollout(env, _PassiveObserver(env), [0], max_steps=120)[0]
    env.close()
    assert not np.any(tr.wrench) and tr.grasp == pytest.approx(4.0)
    return tr


def test_arm_channel_acceleration_is_what_the_nominal_model_leaves_of_the_velocity_rate():
    """The recorded wrench is the lumped disturbance of the nominal dynamics: the observed velocity's
    rate over a step, less the nominal drift (trapezoid of ``body_accel`` at the step's ends, no thrust),
    is ``M0^-1 w``; rotated by J(psi), it is ``arm_channel_acceleration``."""
    tr = _free_reach([])
    nu = tr.obs[:, 3:6].astype(np.float64)
    plant = NOMINAL_PLANT.as_array()[None]
    drift = np.array([body_accel(*n, 0.0, 0.0, 0.0, plant, 0) for n in nu])
    rate = (nu[1:] - nu[:-1]) / tr.dt - 0.5 * (drift[1:] + drift[:-1])
    m0 = np.array([NOMINAL_PLANT.m1, NOMINAL_PLANT.m2, NOMINAL_PLANT.m6])
    body = tr.arm_wrench / m0
    keep = np.abs(tr.t[:-1] - tr.grasp) > 1e-9  # the grasp's impulse is not in the step-mean wrench
    scale = np.abs(body).max(axis=0)
    assert np.all(scale > [0.05, 0.03, 0.3])  # m/s^2, rad/s^2: the reach acts on every axis
    assert np.all(np.abs(rate - body)[keep].max(axis=0) < 3e-3 * scale)  # measured 0.7-1.2e-3
    c, s = np.cos(tr.pose[:-1, 2]), np.sin(tr.pose[:-1, 2])
    earth = np.stack([c * body[:, 0] - s * body[:, 1], s * body[:, 0] + c * body[:, 1], body[:, 2]], axis=1)
    assert np.allclose(arm_channel_acceleration(tr), earth, rtol=0, atol=1e-15)


@pytest.mark.parametrize("speed", [0.0, 0.1])
def test_the_observer_channel_holds_the_current_alone_the_arm_adds_none(speed):
    """x1' = J(psi) nu + d with nu measured: the arm moves nu, not d. With the vehicle free, the arm
    changes the measured J nu by tens of mm/s; d_hat stays on the current to a few mm/s (the sampled
    observer's own error), and the kinematic residual of the samples, what any observer of them
    integrates, is d to under 1 % of the arm's effect away from the grasp's one step."""
    current = [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": speed, "direction": 0.5}]
    tr = _free_reach(current if speed else [])
    arm_v = np.cumsum(arm_channel_acceleration(tr) * tr.dt, axis=0)  # what the arm adds to J nu (m/s, rad/s)
    effect = np.abs(arm_v).max(axis=0)
    assert np.all(effect > [0.015, 0.015, 0.15])
    c, s = np.cos(tr.pose[:, 2]), np.sin(tr.pose[:, 2])
    nu = tr.obs[:, 3:6].astype(np.float64)
    w = np.stack([c * nu[:, 0] - s * nu[:, 1], s * nu[:, 0] + c * nu[:, 1], nu[:, 2]], axis=1)
    residual = (tr.pose[1:] - tr.pose[:-1]) / tr.dt - 0.5 * (w[1:] + w[:-1])  # the samples' x1' - J nu
    d_mid = 0.5 * (tr.disturbance[1:] + tr.disturbance[:-1])
    keep = np.abs(tr.t[:-1] - tr.grasp) > 1e-9
    assert np.all(np.abs(residual - d_mid)[keep].max(axis=0) < 0.01 * effect)  # measured 0.4-0.8 %
    settled = tr.t[:-1] >= 2.5  # the observer converged on the current before the reach at 3 s
    err = np.abs(tr.d_hat - tr.disturbance[:-1])[settled].max(axis=0)
    assert np.all(err < 0.2 * effect)  # measured 3-15 %: the estimate is not the arm's effect
    if speed:
        assert np.allclose(tr.disturbance[:-1][settled, :2], speed * np.array([math.cos(0.5), math.sin(0.5)]))


# --- the plots ---------------------------------------------------------------------------------


def _title(fig, start: str):
    return next(ax for ax in fig.axes if ax.get_title().startswith(start))


def test_plot_trajectory_of_an_intervention_episode_adds_the_arm_row(tmp_path):
    from ubvms_gym.viz.plotting import is_intervention, is_track, plot_trajectory

    tr = _free_reach([])
    assert is_intervention(tr) and not is_track(tr)  # 24 columns, but no reference in them
    fig = plot_trajectory(tr, tmp_path / "intervention.png")
    assert (tmp_path / "intervention.png").stat().st_size > 10_000
    ax_w = _title(fig, "the arm's wrench on the vehicle")
    for j, art in enumerate(ax_w.patches[:3]):  # the stairs hold the recorded wrench, one axis each
        assert np.array_equal(art.get_data().values, tr.arm_wrench[:, j])
    ax_a = _title(fig, "its lumped disturbance in the dynamics")
    assert np.array_equal(ax_a.patches[2].get_data().values, arm_channel_acceleration(tr)[:, 2])
    ax_q = _title(fig, "arm joints")
    assert np.allclose(ax_q.lines[1].get_ydata(), tr.obs[:, 16]) and tr.obs[-1, 16] == pytest.approx(TARGET_Q[1])
    assert "the arm adds nothing" in _title(fig, "true current d").get_title()
    assert any(np.all(np.asarray(ln.get_xdata()) == tr.grasp) for ln in ax_w.lines)  # the grasp's line


def test_plot_intervention_draws_each_entrant_and_refuses_other_tasks(tmp_path):
    from ubvms_gym.viz.plotting import plot_intervention

    tr = _free_reach([])
    fig = plot_intervention({"observer": tr}, tmp_path / "reach.png", colors={"observer": "#123456"})
    assert (tmp_path / "reach.png").stat().st_size > 10_000
    ax_e = _title(fig, "position deviation")
    assert np.allclose(ax_e.lines[0].get_ydata(), 1e3 * np.hypot(tr.pose_error[:, 0], tr.pose_error[:, 1]))
    ax_d = _title(fig, "the observer's estimate")
    assert np.allclose(ax_d.lines[0].get_ydata(), 1e3 * tr.d_hat[:, 0])
    station = rollout(gym.make(ubvms_gym.ENV_ID, disturbances=[]), None, [0], max_steps=3)[0]
    with pytest.raises(ValueError, match=r"needs UBVMS-Intervention-v0 trajectories; \['s'\] are not"):
        plot_intervention({"s": station})
    with pytest.raises(ValueError, match=r"colors has no colour for \['observer'\]"):
        plot_intervention({"observer": tr}, colors={})
    with pytest.raises(ValueError, match="needs an intervention trajectory"):
        arm_channel_acceleration(station)
