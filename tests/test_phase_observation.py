"""``observe_phase=True``: the observation ends with sin, cos of each flipper's flapping phase.

The expected phases are computed here by hand from the documented law (docs/env.md, "The phase is
continuous"): the carrier ``Phi = 2 pi f t`` at the commanded frequency from 0 at reset, the offset
``phi`` the commanded one from the first step on, moved toward a new command by at most
``2 pi (freq_max - f) dt`` forward (``f`` the commanded frequency) per step.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ubvms_gym  # noqa: F401  (registers the envs)
from ubvms_gym.envs.sb3 import SB3VecEnv
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.params import NOMINAL_FLIPPERS
from ubvms_gym.tasks import PHASE_BLOCK

FL = NOMINAL_FLIPPERS
DT = 0.05
FLAP = {"action_mode": "flipper", "thrust_model": "flapping", "disturbances": []}


def _action(freq: float, offsets: list[float]) -> np.ndarray:
    """A flipper action of half amplitude, frequency ``freq`` Hz, offsets ``offsets`` (rad), bias 0.5."""
    a = np.zeros(16, dtype=np.float32)
    a[0::4] = 0.0
    a[1::4] = 2.0 * freq / FL.freq_max - 1.0
    a[2::4] = np.array(offsets) / math.pi
    a[3::4] = 0.5
    return a


def _phase_columns(obs: np.ndarray) -> np.ndarray:
    return np.asarray(obs[-8:], dtype=np.float64).reshape(4, 2)


def test_layout_and_bounds() -> None:
    off = TaskConfig.build()
    on = TaskConfig.build(observe_phase=True)
    assert off.layout.names == TaskConfig.build(observe_phase=False).layout.names
    assert on.layout.names == (*off.layout.names, *PHASE_BLOCK[1])
    assert PHASE_BLOCK[1][:2] == ("phase_sin0", "phase_cos0")
    env = gym.make("UBVMS-Station-v0", observe_phase=True)
    space = env.observation_space
    assert space.shape == (23,)
    np.testing.assert_array_equal(space.low[-8:], -1.0)
    np.testing.assert_array_equal(space.high[-8:], 1.0)
    plain = gym.make("UBVMS-Station-v0").observation_space
    np.testing.assert_array_equal(space.low[:15], plain.low)
    assert plain.shape == (15,)


def test_constant_gait_equals_hand_integrated_phase() -> None:
    """A constant gait from reset: Phi_i + phi_i = 2 pi f k dt + phi_i after step k (phi_i from step 1)."""
    freq, offsets = 1.3, [0.1, -1.2, 2.2, 0.7]
    env = gym.make("UBVMS-Station-v0", observe_phase=True, **FLAP)
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(_phase_columns(obs), [[0.0, 1.0]] * 4)  # at reset: Phi = phi = 0
    a = _action(freq, offsets)
    f_cmd = FL.freq_max * (float(a[1]) + 1.0) / 2.0  # the env's scaling of the float32 action
    phi = [math.pi * float(x) for x in a[2::4]]
    for k in range(1, 41):
        obs, *_ = env.step(a)
        ph = [2.0 * math.pi * f_cmd * k * DT + p for p in phi]
        expected = np.array([[math.sin(x), math.cos(x)] for x in ph])
        np.testing.assert_allclose(_phase_columns(obs), expected, atol=2e-6)


def test_offset_moves_at_the_bounded_rate() -> None:
    """A commanded offset 0.5 rad ahead at f = 1 Hz is reached in two steps: 2 pi (2 - 1) 0.05 = 0.314 rad, then the rest."""
    env = gym.make("UBVMS-Station-v0", observe_phase=True, **FLAP)
    env.reset(seed=0)
    env.step(_action(1.0, [0.0] * 4))  # k = 1: Phi = 2 pi 0.05
    jump = 0.5
    expected_offsets = [math.pi * 0.05 * 2.0, jump]  # the forward bound, then the remainder
    for k, off in zip((2, 3), expected_offsets):
        obs, *_ = env.step(_action(1.0, [jump] * 4))
        ph = 2.0 * math.pi * 1.0 * k * DT + off
        np.testing.assert_allclose(_phase_columns(obs), [[math.sin(ph), math.cos(ph)]] * 4, atol=2e-6)
    # info reports the offset reached: the same phase the observation shows
    assert env.unwrapped._info()["flipper_params"][2] == pytest.approx(jump, abs=1e-6)


def test_wrench_mode_fal_holds_zero_phase() -> None:
    """Under ``fal`` the wrench-mode inversion sets f = 0 and phi = 0: the columns stay (0, 1)."""
    env = gym.make("UBVMS-Station-v0", observe_phase=True, action_mode="wrench")
    env.reset(seed=1)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.3, -0.2, 0.1], dtype=np.float32))
        np.testing.assert_array_equal(_phase_columns(obs), [[0.0, 1.0]] * 4)


@pytest.mark.parametrize("env_id", ["UBVMS-Station-v0", "UBVMS-Track-v0", "UBVMS-Intervention-v0"])
def test_single_env_equals_vector_row(env_id: str) -> None:
    kw = {"action_mode": "flipper", "thrust_model": "flapping", "observe_phase": True}
    n = 3
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    env = gym.make(env_id, **kw)
    rng = np.random.default_rng(5)
    acts = rng.uniform(-1, 1, (30, n, 16)).astype(np.float32)
    vobs, _ = venv.reset(seed=10)
    obs, _ = env.reset(seed=11)  # sub-env 1 is seeded seed + 1
    np.testing.assert_array_equal(vobs[1], obs)
    for a in acts:
        vobs, *_ = venv.step(a)
        obs, *_ = env.step(a[1])
        np.testing.assert_array_equal(vobs[1], obs)
    assert vobs.shape == (n, env.observation_space.shape[0])
    task = env.unwrapped.config.task
    assert SB3VecEnv(2, task=task, **kw).observation_space.shape == env.observation_space.shape


def test_sb3_and_residual_carry_the_columns() -> None:
    import agents  # noqa: F401  (registers the residual ids)

    sb3 = SB3VecEnv(2, observe_phase=True, **FLAP)
    assert sb3.reset().shape == (2, 23)
    res = gym.make("UBVMS-StationResidual-v0", expert="dobc_mpc", observe_phase=True, **FLAP)
    base = gym.make("UBVMS-Station-v0", observe_phase=True, **FLAP)
    assert res.observation_space.shape[0] == 23 + 16 + 3
    robs, _ = res.reset(seed=2)
    bobs, _ = base.reset(seed=2)
    np.testing.assert_array_equal(robs[:23], bobs)


@pytest.mark.parametrize("bad", ["yes", 1, 0.0, None, [True]])
def test_ill_typed_value_is_refused_naming_the_key(bad: object) -> None:
    with pytest.raises(ValueError, match="observe_phase"):
        gym.make("UBVMS-Station-v0", observe_phase=bad)
    with pytest.raises(ValueError, match="observe_phase"):
        gym.make_vec("UBVMS-Track-v0", num_envs=2, vectorization_mode="vector_entry_point", observe_phase=bad)
    with pytest.raises(ValueError, match="observe_phase"):
        SB3VecEnv(2, observe_phase=bad)


def test_unknown_spelling_is_refused_with_a_hint() -> None:
    with pytest.raises(ValueError, match="did you mean 'observe_phase'"):
        gym.make("UBVMS-Station-v0", observe_phases=True)


def test_numpy_bool_is_taken() -> None:
    assert TaskConfig.build(observe_phase=np.bool_(True)).obs_dim == 23


@pytest.mark.parametrize("env_id", ["UBVMS-Station-v0", "UBVMS-Track-v0", "UBVMS-Intervention-v0"])
def test_check_env_with_the_option(env_id: str) -> None:
    check_env(gym.make(env_id, observe_phase=True, thrust_model="flapping").unwrapped, skip_render_check=True)
