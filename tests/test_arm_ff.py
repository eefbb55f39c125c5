"""``dobc_arm_ff``: its feedforward against ``arm.accel_with_arm`` and a hand
case, its joint-acceleration estimate against the exact minimum-jerk profile, and its station
keeping under reaches against ``dobc_antsmc`` on the same episodes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import baselines
import ubvms_gym  # noqa: F401  (registers the env ids)
from baselines.arm_ff import N_STATE, arm_feedforward, joint_accel_estimate
from ubvms_gym.sim.arm import accel_with_arm, arm_scalars, min_jerk_series
from ubvms_gym.sim.params import NOMINAL_ARM, NOMINAL_PLANT
from ubvms_gym.sim.physics import body_accel

ENV_ID = "UBVMS-Intervention-v0"
PLANT = NOMINAL_PLANT.as_array()[None, :]
ARM = np.array(arm_scalars(NOMINAL_ARM))
STOW = np.array(NOMINAL_ARM.stow[:3])


def _ff(nu, tau_c, q, qd, qdd) -> np.ndarray:
    return np.array(arm_feedforward(*nu, *tau_c, *q, *qd, *qdd, PLANT, ARM))


def test_feedforward_makes_the_nominal_vehicle_move_as_without_the_arm() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        nu = rng.normal(0.0, [0.3, 0.3, 0.5])
        tau_c = rng.normal(0.0, [10.0, 10.0, 3.0])
        q = STOW + rng.uniform(-1.0, 1.0, 3)
        qd, qdd = rng.normal(0.0, 1.0, 3), rng.normal(0.0, 4.0, 3)
        ff = _ff(nu, tau_c, q, qd, qdd)
        acc, w = accel_with_arm(nu, tau_c + ff, np.r_[q, 0.0], np.r_[qd, 0.0], np.r_[qdd, 0.0])
        alone = np.array(body_accel(*nu, *tau_c, PLANT, 0))
        np.testing.assert_allclose(acc, alone, rtol=0, atol=1e-12 * (1 + np.abs(alone).max()))
        np.testing.assert_allclose(w, -ff, rtol=0, atol=1e-12 * (1 + np.abs(ff).max()))
        assert np.abs(ff).max() > 0.1  # a real reaction was cancelled
    # Stowed and still: nothing to cancel, exactly.
    assert _ff([0.2, -0.1, 0.3], [5.0, 1.0, -2.0], STOW, np.zeros(3), np.zeros(3)) == pytest.approx([0, 0, 0], abs=0)


def test_feedforward_of_a_yaw_acceleration_at_stow_by_hand() -> None:
    # Vehicle at rest, arm stowed (link 1 hanging straight down, links 2-3 level ahead of the mount),
    # only q1'' = alpha. Links 2 and 3 swing about the mount: their centres at reach rho = L2/2 and
    # L2 + L3/2 accelerate sideways at rho alpha, with dry plus added mass (across their axes), and
    # spin at alpha with (m + m_a) L^2 / 12. Link 1 (vertical, at the mount's axis) does not move.
    # The vehicle must supply that momentum's rate: (0, sum m* rho alpha, sum m* (x_m + rho) rho alpha
    # + m* L^2/12 alpha), m* = m + m_a.
    alpha = 2.5
    a = NOMINAL_ARM
    xm, (_, l2, l3) = a.mount[0], a.lengths
    links = [(a.masses[1] + a.added_masses[1], l2 / 2, l2), (a.masses[2] + a.added_masses[2], l2 + l3 / 2, l3)]
    y = sum(m * rho * alpha for m, rho, _ in links)
    n = sum(m * ((xm + rho) * rho + L**2 / 12) * alpha for m, rho, L in links)
    ff = _ff(np.zeros(3), np.zeros(3), STOW, np.zeros(3), [alpha, 0.0, 0.0])
    np.testing.assert_allclose(ff, [0.0, y, n], rtol=1e-13, atol=1e-14)
    assert y == pytest.approx(2.5 * (0.85 * 0.09 + 0.6 * 0.23))  # 0.53625 N


@pytest.mark.parametrize(("duration", "max_error", "smooth_error"), [(1.0, 0.25, 0.11), (3.0, 0.09, 0.017)])
def test_joint_acceleration_estimate_on_a_minimum_jerk_reach(
    duration: float, max_error: float, smooth_error: float
) -> None:
    # The rates sampled at the control period; the estimate is for the centre of the coming period.
    dt = 0.05
    t = np.arange(0.0, 2.5 + duration, dt)
    sampled = min_jerk_series(0.0, 1.0, duration, t - 0.5)
    exact = min_jerk_series(0.0, 1.0, duration, t - 0.5 + dt / 2)[:, 2]
    st = np.zeros((1, N_STATE))
    est = np.array([joint_accel_estimate(st, 0, k == 0, sampled[k, 1], 0.0, 0.0, dt)[0] for k in range(t.size)])
    peak = np.abs(exact).max()
    err = np.abs(est - exact)
    backward = np.abs(np.r_[0.0, np.diff(sampled[:, 1]) / dt] - exact)  # the plain difference, for scale
    # Measured: 0.24 (1 s) and 0.084 (3 s) of the peak, at the reach's ends where the jerk jumps;
    # the plain difference's is 0.38 and 0.16.
    assert err.max() < max_error * peak and err.max() < 0.7 * backward.max()
    # Inside the reach, three periods from its ends, the profile is smooth and the linear
    # extrapolation second-order accurate (its error about snap dt^2, 360 / T^4 dt^2 at the start):
    # measured 0.098 (1 s) and 0.015 (3 s) of the peak; the plain difference's 0.26 and 0.11.
    inside = (t - 0.5 > 3 * dt) & (t - 0.5 < duration - 3 * dt)
    assert err[inside].max() < smooth_error * peak and err[inside].max() < 0.4 * backward[inside].max()
    # Still before and after the reach: exactly 0.
    assert not est[(t < 0.5) | (t - 0.5 > duration + 2 * dt)].any()


def _intervention_obs(n: int, steps: int, seed: int = 4, **task) -> list[np.ndarray]:
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **task)
    obs, _ = venv.reset(seed=seed)
    seq = [obs]
    pid = baselines.make("pid", venv)
    for _ in range(steps):
        obs, *_ = venv.step(pid.predict(obs)[0])
        seq.append(obs)
    assert np.abs(np.array(seq)[:, :, 18:21]).max() > 0.1  # the arm moved
    return seq


FAST = {"manipulator": {"reaches": 4, "duration": 1.0, "pause": [0.3, 0.6]}}


def test_scale_zero_is_dobc_antsmc_and_the_gains_and_task_are_checked() -> None:
    env = gym.make(ENV_ID, **FAST)
    seq = _intervention_obs(3, 40, **FAST)
    plain, off, on = (baselines.make(n, env, **g) for n, g in [("dobc_antsmc", {}), ("dobc_arm_ff", {"arm_scale": 0}),
                                                                ("dobc_arm_ff", {})])  # fmt: skip
    differ = 0
    for obs in seq:
        ref = plain.predict(obs)[0]
        np.testing.assert_array_equal(off.predict(obs)[0], ref)
        differ += not np.array_equal(on.predict(obs)[0], ref)
    assert differ > 20
    np.testing.assert_array_equal(on.d_hat, plain.d_hat)  # the same observer
    assert on.predict(seq[-1])[1].shape == (3, N_STATE)
    with pytest.raises(ValueError, match=r"'dobc_arm_ff' needs the intervention task.*got the station task"):
        baselines.make("dobc_arm_ff", gym.make("UBVMS-Station-v0"))
    with pytest.raises(ValueError, match=r"dobc_arm_ff.*track task"):
        baselines.make("dobc_arm_ff", gym.make("UBVMS-Track-v0"))
    with pytest.raises(ValueError, match="arm_scale"):
        baselines.make("dobc_arm_ff", env, arm_scale=2.5)


def test_batch_equals_rows_and_the_true_plant_arm_and_payload_are_never_read() -> None:
    seq = _intervention_obs(4, 30, **FAST)
    env = gym.make(ENV_ID, **FAST)
    other = gym.make(
        ENV_ID,
        plant={"m1": 90.0, "m6": 2.0},
        plant_perturbation=0.5,
        manipulator={**FAST["manipulator"], "payload_probability": 1.0, "arm": {"masses": [1.0, 1.0, 1.0]}},
    )
    batch = baselines.make("dobc_arm_ff", env)
    rows = [baselines.make("dobc_arm_ff", env) for _ in range(4)]
    elsewhere = baselines.make("dobc_arm_ff", other)
    for obs in seq:
        act, _ = batch.predict(obs)
        np.testing.assert_array_equal(act, elsewhere.predict(obs)[0])
        for i, c in enumerate(rows):
            np.testing.assert_array_equal(act[i], c.predict(obs[i])[0])


@pytest.mark.parametrize("name", ["dobc_antsmc", "pid", "lqr", "mpc"])
def test_reference_feedforward_gain_reads_no_arm_column(name: str) -> None:
    # The intervention observation's columns 15-23 are joints, not the track's reference rate and
    # acceleration: the 'feedforward' gain must not read them (it did, and cost dobc_antsmc 3x its
    # position error under reaches).
    seq = _intervention_obs(2, 25, **FAST)
    env = gym.make(ENV_ID, **FAST)
    on, off = baselines.make(name, env, feedforward=True), baselines.make(name, env, feedforward=False)
    for obs in seq:
        np.testing.assert_array_equal(on.predict(obs)[0], off.predict(obs)[0])


def _hold(name: str, manipulator: dict) -> tuple[float, float]:
    """RMS position (m) and heading (rad) error of 16 episodes of 20 s holding the origin from the
    origin: nominal plant, no current, no payload."""
    venv = gym.make_vec(ENV_ID, num_envs=16, vectorization_mode="vector_entry_point", disturbances=[],
                        plant_perturbation=0.0, initial_pose=[0, 0, 0], target_pose=[0, 0, 0],
                        manipulator=manipulator)  # fmt: skip
    ctrl = baselines.make(name, venv)
    obs, _ = venv.reset(seed=0)
    pos, psi = [], []
    for _ in range(400):
        obs, *_ = venv.step(ctrl.predict(obs)[0])
        pos.append(np.hypot(obs[:, 0], obs[:, 1]))
        psi.append(obs[:, 2])
    return float(np.sqrt(np.mean(np.square(pos)))), float(np.sqrt(np.mean(np.square(psi))))


def test_feedforward_holds_station_better_under_reaches() -> None:
    # Measured (16 episodes, the default 4 reaches of 1-3 s): heading 4.10 -> 0.71 mrad RMS, position
    # 0.617 -> 0.603 mm. The arm's yaw moment (up to ~8 N m) exceeds what the switching gain rejects
    # in yaw (eta m6 = 2.5 N m), while in surge and sway the chattering of sign(s) sets the error.
    p0, h0 = _hold("dobc_antsmc", {})
    p1, h1 = _hold("dobc_arm_ff", {})
    assert h1 < 0.25 * h0 and h0 > 2e-3
    assert p1 < p0
