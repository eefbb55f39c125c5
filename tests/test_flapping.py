"""The ``flapping`` thrust law and the flipper power model against independent computations.

Every expected value comes from ``scipy.integrate.quad`` of the law as the docs state it
(docs/env.md, "The flapping model"), with its constants recomputed here from ``f_max``, ``amp_max``,
``freq_max``, ``bias_max`` and ``r_cp``; the env's numbers come from its ``info`` after real steps:

* thrust ``F = k_T sigma'^2 sin(theta)``, ``sigma' = 2 pi f A cos(2 pi f t + phi)``,
  ``k_T = 2 f_max / ((2 pi freq_max amp_max)^2 sin(bias_max))``;
* power ``P = k_P |sigma'|^3``, ``k_P = k_T r_cp``, cycle mean ``k_P (2 pi f A)^3 4 / (3 pi)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import quad

import ubvms_gym  # noqa: F401  (registers the env)
from ubvms_gym.eval import metrics
from ubvms_gym.eval.rollout import record_trajectory, rollout
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, FlipperParams
from ubvms_gym.sim.physics import abs_cos3_integral

FL = NOMINAL_FLIPPERS
DT = 0.05  # the env's default control period, s
K_T = 2.0 * FL.f_max / ((2.0 * math.pi * FL.freq_max * FL.amp_max) ** 2 * math.sin(FL.bias_max))
K_P = K_T * FL.r_cp


def _rate(amp: float, freq: float, phase: float, t: float) -> float:
    """sigma'(t), rad/s, of sigma = A sin(2 pi f t + phi) + theta."""
    return 2.0 * math.pi * freq * amp * math.cos(2.0 * math.pi * freq * t + phase)


def _thrust_law(t: float, amp: float, freq: float, phase: float, bias: float) -> float:
    return K_T * _rate(amp, freq, phase, t) ** 2 * math.sin(bias)


def _thrust_ripple(t: float, amp: float, freq: float, phase: float, bias: float) -> float:
    """The law times cos(2 (2 pi f t + phi)): its cycle integral gives the 2f Fourier coefficient."""
    return _thrust_law(t, amp, freq, phase, bias) * math.cos(4.0 * math.pi * freq * t + 2.0 * phase)


def _power_law(t: float, amp: float, freq: float, phase: float) -> float:
    return K_P * abs(_rate(amp, freq, phase, t)) ** 3


def _kinks(freq: float, phase: float, t0: float, t1: float) -> list[float]:
    """Times in (t0, t1) where cos(2 pi f t + phi) = 0: |cos|^3 has a kink there, so quad is told."""
    if freq == 0.0:
        return []
    k = np.arange(-50, 400)
    t = ((k + 0.5) * math.pi - phase) / (2.0 * math.pi * freq)
    return [float(x) for x in t if t0 < x < t1]


def _quad(fn: Callable[..., float], args: tuple, t0: float, t1: float, points: list[float] | None = None) -> float:
    """``int_{t0}^{t1} fn(t, *args) dt``, told the kinks in ``points``."""
    return quad(fn, t0, t1, args=args, points=points or None, limit=400, epsabs=1e-13, epsrel=1e-12)[0]


def _action(params: list[tuple[float, float, float, float]]) -> np.ndarray:
    """Flipper-mode action (16,) for physical (A rad, f Hz, phi rad, theta rad) per flipper (the
    env's scaling inverted by hand: A = amp_max (a + 1) / 2, f = freq_max (a + 1) / 2, phi = pi a,
    theta = bias_max a)."""
    out = []
    for amp, freq, phase, bias in params:
        out += [2.0 * amp / FL.amp_max - 1.0, 2.0 * freq / FL.freq_max - 1.0, phase / math.pi, bias / FL.bias_max]
    return np.array(out)


def _steps(thrust_model: str, params: list[tuple[float, float, float, float]], n: int) -> tuple[np.ndarray, np.ndarray]:
    """(flipper_forces, flipper_power), each (n, 4), of n steps holding ``params`` from a reset."""
    env = gym.make("UBVMS-Station-v0", thrust_model=thrust_model)
    env.reset(seed=3)
    action = _action(params)
    forces, power = [], []
    for _ in range(n):
        _, _, term, trunc, info = env.step(action)
        assert not (term or trunc)
        forces.append(info["flipper_forces"])
        power.append(info["flipper_power"])
    env.close()
    return np.array(forces), np.array(power)


# Four flippers at a time: (A, f, phi, theta), with f giving a whole number of 0.05 s steps per cycle.
CYCLE_CASES = [
    (FL.amp_max, FL.freq_max, 0.0, FL.bias_max),  # the corner that defines k_T: a mean of f_max
    (0.3, 1.0, 0.4, 0.6),
    (0.45, 0.5, -2.0, -0.8),
    (0.1, 1.25, 3.0, 0.25),
]


def test_cycle_mean_thrust_and_ripple_against_quad_of_the_law() -> None:
    n = 80  # whole cycles of every case: 8, 4, 2 and 5 periods
    forces, _ = _steps("flapping", CYCLE_CASES, n)
    for i, case in enumerate(CYCLE_CASES):
        period = 1.0 / case[1]
        mean = _quad(_thrust_law, case, 0.0, period) / period
        # The ripple: F = mean (1 + cos(2 (2 pi f t + phi))), so its 2f Fourier amplitude equals the mean.
        ripple = 2.0 * _quad(_thrust_ripple, case, 0.0, period) / period
        assert mean == pytest.approx(ripple, rel=1e-9)
        assert forces[:, i].mean() == pytest.approx(mean, rel=1e-12, abs=1e-12)
        # Step by step: each step's mean thrust is the law's mean over that step (Simpson over the
        # RK4 substeps in the kernel), so the 2f ripple shows in the step means as the law says.
        want = [_quad(_thrust_law, case, k * DT, (k + 1) * DT) / DT for k in range(n)]
        np.testing.assert_allclose(forces[:, i], want, rtol=0, atol=5e-5)  # N; Simpson's error at 2 Hz: 1.3e-5
        half = 0.5 * (max(want) - min(want))
        assert 0.5 * (forces[:, i].max() - forces[:, i].min()) == pytest.approx(half, rel=1e-4)
    assert forces[:, 0].mean() == pytest.approx(FL.f_max, rel=1e-12)


def test_step_mean_power_against_quad_over_steps_that_are_not_whole_cycles() -> None:
    # 2 pi f dt is no multiple of pi here, so each step covers a different part of the cycle.
    cases = [(0.4, 1.3, 0.7, 0.5), (FL.amp_max, 1.9, -2.9, -1.0), (0.2, 0.37, 1.1, 0.0), (0.05, 0.83, 3.1, 0.9)]
    n = 23
    _, power = _steps("flapping", cases, n)
    for i, (amp, freq, phase, _) in enumerate(cases):
        for k in range(n):
            t0, t1 = k * DT, (k + 1) * DT
            want = _quad(_power_law, (amp, freq, phase), t0, t1, _kinks(freq, phase, t0, t1)) / DT
            assert power[k, i] == pytest.approx(want, rel=1e-10, abs=1e-12), (i, k)
    assert (power >= 0.0).all()


def test_cycle_mean_power_is_the_closed_form_with_4_over_3_pi() -> None:
    n = 80
    _, power = _steps("flapping", CYCLE_CASES, n)
    for i, (amp, freq, _, _) in enumerate(CYCLE_CASES):
        closed = K_P * (2.0 * math.pi * freq * amp) ** 3 * 4.0 / (3.0 * math.pi)
        assert power[:, i].mean() == pytest.approx(closed, rel=1e-12)
    # The nominal corner: about 10 W per flipper at full amplitude and frequency.
    assert power[:, 0].mean() == pytest.approx(9.9559, rel=1e-4)


def test_power_is_the_same_kinematics_under_fal_and_zero_at_zero_amplitude() -> None:
    _, flap = _steps("flapping", CYCLE_CASES, 9)
    _, fal = _steps("fal", CYCLE_CASES, 9)
    np.testing.assert_array_equal(fal, flap)  # the power depends on the flapping, not the thrust law
    still = [(0.0, 2.0, 0.3, 0.5), (0.0, 0.0, 0.0, -1.0), (0.3, 0.0, 1.0, 0.2), (0.0, 1.0, -1.0, 0.0)]
    _, fal_still = _steps("fal", still, 5)
    assert (fal_still == 0.0).all()


def test_wrench_mode_under_fal_never_flaps() -> None:
    # The paper's static map: the inversion sets A = 0 and f = 0, the bias alone makes the thrust.
    env = gym.make("UBVMS-Station-v0", action_mode="wrench", thrust_model="fal")
    rng = np.random.default_rng(0)
    traj = record_trajectory(env, lambda obs: rng.uniform(-1, 1, 3), seed=1, max_steps=30)
    assert np.abs(traj.flipper_forces).max() > 1.0
    assert (traj.flipper_power == 0.0).all()
    assert metrics.flapping_energy(traj) == 0.0


def test_flapping_energy_of_a_rollout_is_the_integral_of_the_power_law() -> None:
    params = [(0.4, 1.3, 0.7, 0.5), (0.25, 0.6, -1.0, -0.3), (FL.amp_max, 2.0, 2.0, 0.9), (0.1, 1.7, 0.0, 0.1)]
    env = gym.make("UBVMS-Station-v0", thrust_model="flapping")
    steps = 17
    traj = record_trajectory(env, lambda obs: _action(params), seed=5, max_steps=steps)
    assert traj.flipper_power.shape == (steps, 4)
    # The rollout casts actions to the action space's float32: the flippers got these parameters.
    a = traj.action[0].reshape(4, 4)
    params = [(FL.amp_max * (x[0] + 1) / 2, FL.freq_max * (x[1] + 1) / 2, math.pi * x[2], 0.0) for x in a]
    end = steps * DT
    want = sum(_quad(_power_law, (a, f, p), 0.0, end, _kinks(f, p, 0.0, end)) for a, f, p, _ in params)
    assert metrics.flapping_energy(traj) == pytest.approx(want, rel=1e-10)
    assert metrics.flapping_energy(traj) == pytest.approx(float((traj.flipper_power * DT).sum()), rel=1e-14)
    assert metrics.evaluate(traj)["flapping_energy"] == metrics.flapping_energy(traj)


def test_flapping_energy_on_a_hand_computed_trajectory_and_an_old_one() -> None:
    T, dt = 4, 0.5
    fields = dict(
        t=np.arange(T + 1) * dt, pose=np.zeros((T + 1, 3)), target=np.zeros(3), pose_error=np.zeros((T + 1, 3)),
        disturbance=np.zeros((T + 1, 3)), obs=np.zeros((T + 1, 15)), wrench=np.zeros((T, 3)),
        flipper_forces=np.ones((T, 4)), action=np.zeros((T, 3)), reward=np.zeros(T), dt=dt,
    )  # fmt: skip
    power = np.array([[1.0, 2.0, 0.0, 0.0], [0.0, 0.0, 3.0, 0.0], [0.5, 0.5, 0.5, 0.5], [0.0, 0.0, 0.0, 4.0]])
    tr = Trajectory(**fields, flipper_power=power)
    assert metrics.flapping_energy(tr) == pytest.approx((3.0 + 3.0 + 2.0 + 4.0) * 0.5)
    old = Trajectory.from_dict(fields)  # a trajectory dict from before the power existed
    assert old.flipper_power is None
    assert math.isnan(metrics.flapping_energy(old))  # unknown, not zero
    with pytest.warns(DeprecationWarning):
        assert math.isnan(metrics.flapping_energy(fields))
    assert metrics.control_energy(old) == metrics.control_energy(tr)


def test_vector_env_reports_the_single_envs_power() -> None:
    params = [(0.4, 1.3, 0.7, 0.5), (0.25, 0.6, -1.0, -0.3), (FL.amp_max, 2.0, 2.0, 0.9), (0.1, 1.7, 0.0, 0.1)]
    act = _action(params)
    venv = gym.make_vec(
        "UBVMS-Station-v0", num_envs=3, vectorization_mode="vector_entry_point", thrust_model="flapping"
    )
    batch = rollout(venv, lambda obs: np.tile(act, (len(obs), 1)), seeds=[0, 1, 2], max_steps=6)
    venv.close()
    single = record_trajectory(
        gym.make("UBVMS-Station-v0", thrust_model="flapping"), lambda obs: act, seed=1, max_steps=6
    )
    assert batch[1].flipper_power.shape == (6, 4)
    np.testing.assert_array_equal(batch[1].flipper_power, single.flipper_power)
    assert (batch[0].flipper_power > 0.0).all()


def test_abs_cos3_integral_against_quad() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        x0 = rng.uniform(-10.0, 10.0)
        x1 = x0 + rng.choice([rng.uniform(0.0, 1e-3), rng.uniform(0.0, 0.7), rng.uniform(0.0, 20.0)])
        kinks = [(k + 0.5) * math.pi for k in range(-10, 12) if x0 < (k + 0.5) * math.pi < x1]
        want = _quad(lambda x: abs(math.cos(x)) ** 3, (), x0, x1, kinks)
        assert abs_cos3_integral(x0, x1) == pytest.approx(want, rel=1e-11, abs=2e-15)


def test_power_constants_follow_the_documented_formulas() -> None:
    assert FL.thrust_coefficient == pytest.approx(K_T, rel=1e-15)
    assert FL.power_coefficient == pytest.approx(K_T * 0.15, rel=1e-15)
    custom = FlipperParams.from_dict({"r_cp": 0.1, "f_max": 8.0})
    assert custom.power_coefficient == pytest.approx(8.0 / 10.0 * K_T * 0.1, rel=1e-14)
    assert custom.as_array()[:9].tolist() == FlipperParams(f_max=8.0).as_array()[:9].tolist()  # the old layout kept


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"r_cp": -0.1}, "flipper parameter 'r_cp' must be > 0, got -0.1"),
        ({"r_cp": 0.0}, "flipper parameter 'r_cp' must be > 0, got 0.0"),
        ({"r_cp": "0.15"}, "flipper parameter 'r_cp' must be a number, got '0.15'"),
        ({"r_cp": math.nan}, "flipper parameter 'r_cp'"),
        ({"r_cop": 0.15}, "unknown flipper parameter(s) ['r_cop']"),
        ({"bias_max": 3.2}, "flipper parameter 'bias_max' must be < 1.5708, got 3.2"),
    ],
)
def test_bad_power_parameters_name_the_key(overrides: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        FlipperParams.from_dict(overrides)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_pickled_or_copied_env_reports_its_own_info(how: str) -> None:
    # The single env keeps views of its info rows; a copy must view its own arrays, not stale ones.
    import copy

    import cloudpickle

    env = gym.make("UBVMS-Station-v0", thrust_model="flapping")
    env.reset(seed=2)
    env.step(_action(CYCLE_CASES))
    twin = cloudpickle.loads(cloudpickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    slow = [(0.1, 0.5, 0.0, 0.2)] * 4
    *_, mine = env.step(_action(CYCLE_CASES))
    *_, theirs = twin.step(_action(slow))
    sim = twin.unwrapped.sim
    for key, array in (("flipper_power", sim.info_p), ("flipper_forces", sim.info_f), ("pose_error", sim.info_err)):
        np.testing.assert_array_equal(theirs[key], array[0])
    np.testing.assert_array_equal(mine["flipper_power"], env.unwrapped.sim.info_p[0])  # untouched by the twin
    assert np.abs(theirs["flipper_power"] - mine["flipper_power"]).max() > 1.0  # and the two differ


@pytest.mark.parametrize(
    ("freq", "prev", "commanded", "reached", "f_eff"),
    [
        (1.0, 0.0, 0.1 * math.pi, 0.1 * math.pi, 2.0),  # ahead, within what freq_max allows
        (1.0, 0.0, 0.3 * math.pi, 0.1 * math.pi, 2.0),  # ahead, capped at f_eff = freq_max
        (1.0, 0.0, -0.05 * math.pi, -0.05 * math.pi, 0.5),  # behind, the fin slows
        (1.0, 0.0, -0.5 * math.pi, -0.1 * math.pi, 0.0),  # behind, capped at f_eff = 0: held still
        (1.0, 0.9 * math.pi, -0.95 * math.pi, math.pi, 2.0),  # the shorter way round is ahead, past pi
        (2.0, 0.25 * math.pi, 0.5 * math.pi, 0.25 * math.pi, 2.0),  # at freq_max nothing ahead is reachable
        (2.0, 0.25 * math.pi, 0.25 * math.pi, 0.25 * math.pi, 2.0),  # held
    ],
)
def test_phase_step_moves_the_offset_only_as_fast_as_the_fin_can_flap(
    freq: float, prev: float, commanded: float, reached: float, f_eff: float
) -> None:
    """Hand values at dt = 0.05 s, freq_max = 2 Hz: a step moves the offset by d within
    [-2 pi f dt, 2 pi (freq_max - f) dt] (= [-0.1 pi, 0.1 pi] at f = 1 Hz), f_eff = f + d / (2 pi dt)."""
    from ubvms_gym.sim.physics import phase_step

    got = phase_step(prev, commanded, freq, FL.freq_max, DT)
    assert got == pytest.approx((reached, f_eff), abs=1e-12)


def test_a_phase_reset_every_step_no_longer_keeps_the_thrust_on_its_crest() -> None:
    """The loophole of an added-anew phase, closed: the phase is continuous (docs/env.md "The phase
    is continuous"). A policy that commands, every step, the offset that would centre the step on the
    crest of cos^2 gets it on the episode's first step only (the gait starts where it is commanded):
    g (1/2 + sin(a) / (2 a)) = 19.35 N with g = 2 f_max = 20 N at full A, f and bias and the step's
    advance a = 2 pi f dt = 0.2 pi. From then on each command lies a behind the offset reached, so
    the fin can only hold still (f_eff = 0): no thrust, no power. A fixed phase keeps its ripple's
    mean of g / 2 = 10 N for k_P (2 pi f A)^3 4 / (3 pi) W."""
    from ubvms_gym.sim import kernel as K

    env = gym.make_vec("UBVMS-Station-v0", num_envs=1, vectorization_mode="vector_entry_point",
                       thrust_model="flapping", disturbances=[], max_episode_steps=40)  # fmt: skip
    sim, adv = env.unwrapped.sim, 2 * math.pi * 2.0 * 0.05
    crest = 20.0 * (0.5 + math.sin(adv) / (2 * adv))
    peak = NOMINAL_FLIPPERS.power_coefficient * (2 * math.pi * 2.0 * math.radians(30.0)) ** 3
    for jump in (False, True):
        env.reset(seed=0)
        thrust, power = [], []
        for _ in range(20):
            a = np.zeros((1, 16))
            a[0, 0::4] = a[0, 1::4] = a[0, 3::4] = 1.0  # full amplitude, frequency and bias
            if jump:  # the offset that would put this step's middle on the crest, as an action in [-1, 1]
                a[0, 2::4] = np.angle(np.exp(1j * (-adv / 2 - sim.state[0, K.S_PHASE : K.S_PHASE + 4]))) / math.pi
            _, _, _, _, info = env.step(a)
            thrust.append(info["flipper_forces"][0, 0])
            power.append(info["flipper_power"][0, 0])
        if jump:
            assert thrust[0] == pytest.approx(crest, rel=1e-3)
            np.testing.assert_allclose(thrust[1:], 0.0, atol=1e-9)
            np.testing.assert_allclose(power[1:], 0.0, atol=1e-9)
        else:
            assert np.mean(thrust) == pytest.approx(10.0, rel=1e-3) and min(thrust) < 1.0 < 17.0 < max(thrust)
            assert np.mean(power) == pytest.approx(4 / (3 * math.pi) * peak, rel=1e-9)
    env.close()


def test_the_flapping_phase_never_jumps_nor_runs_backward_or_too_fast() -> None:
    """Under random flipper actions, each flipper's phase Phi + phi (carrier plus offset reached)
    advances every step by 2 pi f_eff dt with 0 <= f_eff <= freq_max, and the offset reached is the
    one ``info["flipper_params"]`` reports."""
    from ubvms_gym.sim import kernel as K

    env = gym.make_vec("UBVMS-Station-v0", num_envs=8, vectorization_mode="vector_entry_point",
                       thrust_model="flapping", disturbances=[])  # fmt: skip
    sim = env.unwrapped.sim
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    total = None
    advances = []
    for _ in range(60):
        *_, info = env.step(rng.uniform(-1.0, 1.0, (8, 16)))
        now = sim.state[:, K.S_PHASE : K.S_PHASE + 4] + sim.state[:, K.S_OFFSET : K.S_OFFSET + 4]
        np.testing.assert_array_equal(info["flipper_params"][:, 2::4], sim.state[:, K.S_OFFSET : K.S_OFFSET + 4])
        if total is not None:
            advances.append(np.remainder(now - total + 1e-12, 2 * math.pi) - 1e-12)
        total = now
    advances = np.array(advances)
    assert advances.min() >= -1e-9 and advances.max() <= 2 * math.pi * FL.freq_max * DT + 1e-9
    assert (advances < 1e-9).mean() > 0.05 and (advances > 2 * math.pi * FL.freq_max * DT - 1e-9).mean() > 0.05
    env.close()
