"""The red team's hostile inputs (cases numbered as in its report): the envs' and vector envs' hostile inputs, each named.

Cases 8 (the arm's physical bounds, which finish it), 9-18. Each test here fails on 4403efa (the
branch point of this fix): a set taken in hash order, a raw ``OverflowError``, ``"0.5"`` or ``1+2j``
taken as an action, ``reset(options=[])`` accepted, a ``ZeroDivisionError`` from the kernel, a
caller's write coming back from a masked reset, ``get_attr`` of sub-env 99, a suite of two tasks
that fails in ``np.concatenate``, a ``TimeLimit`` hidden by 40 wrappers, a reward of -1.6e40. Bar
those that pin behaviour kept (ordered lists, values at the bounds, integer actions).
"""

from __future__ import annotations

import math
import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import ubvms_gym
from baselines.controllers import PIDGains
from ubvms_gym.envs.sb3 import SB3VecEnv, SuiteVecEnv
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.envs.vector import UBVMSStationVectorEnv
from ubvms_gym.sim import Simulation, TaskConfig
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim import params as P
from ubvms_gym.sim.disturbances import parse_specs
from ubvms_gym.sim.task import MAX_EPISODE_STEPS

#: Pushed out of the 5 m bound by a 2 m/s current: terminates at step 51 (tests/test_env.py's case).
PUSHED_OUT: dict[str, Any] = {
    "action_mode": "wrench",
    "disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": 2.0}],
    "initial_pose": [0, 0, 0],
}
#: The largest cost per second of the default weights (wrench capacity fractions within 1).
C_MAX = 1.0 * 25 + 0.5 * math.pi**2 + 0.01 * 3 + 0.1 * 12


# ------------------------------------------------------------------------------------------------
# 9: sets for ordered fields


@pytest.mark.parametrize(
    ("task", "keywords", "message"),
    [
        ("station", {"initial_pose": {0.3, -0.2, 0.1}}, "initial_pose"),
        ("station", {"target_pose": frozenset({0.5, -0.5, 0.25})}, "target_pose"),
        ("station", {"initial_pose": iter({0.3, -0.2, 0.1})}, "initial_pose"),
        ("station", {"disturbances": frozenset(parse_specs(None))}, "disturbances"),
        ("track", {"lookahead": {20, 5, 10}}, "lookahead"),
        ("track", {"reference": {"type": "circle", "radius": 2.0, "speed": 0.2, "centre": {3.0, -1.0}}},
         "reference.centre"),
        ("track", {"reference": {"type": "waypoints", "speed": 0.2, "count": 4, "box": [{-2.0, 2.0}, [-1.0, 1.0]]}},
         r"reference.box\[0\] \(x\)"),
        ("intervention", {"manipulator": {"targets": {0.5, -0.3, 0.1}}}, "manipulator.targets"),
        ("intervention", {"manipulator": {"arm": {"lengths": {0.3, 0.1, 0.2}}}}, "arm parameter 'lengths'"),
        ("intervention", {"manipulator": {"arm": {"mount": {0.3, 0.0, -0.1}}}}, "arm parameter 'mount'"),
        ("intervention", {"manipulator": {"arm": {"stow": {0.0, -1.5, 1.5, 0.1}}}}, "arm parameter 'stow'"),
    ],
)  # fmt: skip
def test_9_a_set_for_an_ordered_field_is_refused_naming_the_field(
    task: str, keywords: dict[str, Any], message: str
) -> None:
    # 4403efa: initial_pose={0.3, -0.2, 0.1} gave (0.3, 0.1, -0.2); lookahead {20, 5, 10} (10, 20, 5).
    with pytest.raises(ValueError, match=f"^{message} must be a list \\(its entries in order\\), got a "):
        TaskConfig.build(task=task, **keywords)


def test_9_a_set_is_refused_by_gym_make_by_the_arm_and_flipper_models_and_by_a_gain() -> None:
    # 4403efa: each taken in hash order.
    with pytest.raises(ValueError, match=r"^initial_pose must be a list \(its entries in order\), got a set"):
        gym.make(ubvms_gym.ENV_ID, initial_pose={0.3, -0.2, 0.1})
    with pytest.raises(ValueError, match=r"^arm parameter 'masses' must be a list"):
        P.ArmParams.from_dict({"masses": {0.6, 0.5, 0.4}})
    with pytest.raises(ValueError, match=r"^flipper parameter 'angles' must be a list"):
        P.FlipperParams.from_dict({"angles": {0.1, 0.2, 0.3, 0.4}})
    with pytest.raises(ValueError, match=r"^flipper parameter 'positions\[0\]' must be a list"):
        P.FlipperParams.from_dict({"positions": [{0.3, -0.2}, (0.3, 0.2), (-0.3, 0.2), (-0.3, -0.2)]})
    with pytest.raises(ValueError, match=r"^gain 'kp' must be a list"):
        PIDGains.from_kwargs("pid", kp={1.0, 2.0, 3.0})


def test_9_ordered_sequences_keep_their_order() -> None:
    from collections import deque

    for pose in ([0.3, -0.2, 0.1], (0.3, -0.2, 0.1), deque([0.3, -0.2, 0.1]), np.array([0.3, -0.2, 0.1])):
        assert TaskConfig.build(initial_pose=pose).pose_low[0] == (0.3, -0.2, 0.1)
    assert TaskConfig.build(task="track", lookahead=[20, 5, 10]).lookahead == (20, 5, 10)
    arm = TaskConfig.build(task="intervention", manipulator={"arm": {"lengths": [0.3, 0.1, 0.2]}}).manipulator.arm
    assert arm.lengths == (0.3, 0.1, 0.2)


# ------------------------------------------------------------------------------------------------
# 10 (and 8): physical upper bounds of the arm's parameters


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("payload_diameter", 1e160, r"'payload_diameter' must be <= 2, got 1e\+160"),
        ("payload_diameter", 2.0001, r"'payload_diameter' must be <= 2, got 2.0001"),
        ("diameter", 3.0, r"'diameter' must be <= 2, got 3"),
        ("lengths", [0.2, 1e6, 0.1], r"'lengths\[1\]' must be <= 2, got 1000000.0"),
        ("mount", [0.35, -2.5, 0.0], r"'mount\[1\]' must be >= -2, got -2.5"),
        ("masses", [0.6, 1e300, 0.4], r"'masses\[1\]' must be <= 1000, got 1e\+300"),
        ("added_masses", [0.39, 0.35, 1001.0], r"'added_masses\[2\]' must be <= 1000, got 1001"),
        ("payload_added_mass", 1e9, r"'payload_added_mass' must be <= 1000, got 1000000000.0"),
        ("vehicle_mass", 1e5, r"'vehicle_mass' must be <= 1000, got 100000"),
        ("drag_coefficient", 11.0, r"'drag_coefficient' must be <= 10, got 11"),
        ("payload_drag_coefficient", 1e200, r"'payload_drag_coefficient' must be <= 10, got 1e\+200"),
        ("rho", 1e30, r"'rho' must be <= 2000, got 1e\+30"),
        ("stow", [0.0, -1.5, 1.5, 7.0], r"'stow\[3\]' must be <= 6.28319, got 7"),
    ],
)
def test_10_an_arm_parameter_beyond_its_physical_bound_is_named_with_the_bound(
    key: str, value: Any, message: str
) -> None:
    # 4403efa: payload_diameter=1e160 passed validation, then gym.make raised a raw OverflowError
    # (D^2); every other value here passed too.
    with pytest.raises(ValueError, match="^arm parameter " + message):
        TaskConfig.build(task="intervention", manipulator={"arm": {key: value}})


def test_10_the_drawn_payload_mass_and_the_reach_targets_are_bounded_too() -> None:
    # 4403efa: a 1e6 kg payload and a reach to 1e5 rad passed.
    with pytest.raises(
        ValueError, match=r"^manipulator.payload_mass must be within \+-1000 kg, got \[0.5, 1000000.0\]"
    ):
        TaskConfig.build(task="intervention", manipulator={"payload_mass": [0.5, 1e6]})
    with pytest.raises(ValueError, match=r"^manipulator.targets\[2\] must be within \+-6.28319 rad, got 100000.0"):
        TaskConfig.build(task="intervention", manipulator={"targets": [0.0, 0.0, 1e5]})


def test_8_a_payload_of_a_million_metres_is_refused_at_make_naming_the_key_and_the_bound() -> None:
    # 4403efa: made; render() then drew its ring (2.4 s a frame at 1e4 m, none in 90 s at 1e6 m
    # before the dashes were bounded).
    with pytest.raises(ValueError, match=r"^arm parameter 'payload_diameter' must be <= 2, got 1000000.0$"):
        gym.make(
            ubvms_gym.INTERVENTION_ENV_ID,
            render_mode="rgb_array",
            manipulator={"payload_probability": 1, "arm": {"payload_diameter": 1e6}},
        )


#: Every arm parameter at its upper bound (the mount at its lower one on z, under the hull).
_ARM_AT_BOUNDS = {
    "mount": [P.MAX_ARM_SIZE, -P.MAX_ARM_SIZE, -P.MAX_ARM_SIZE],
    "lengths": [P.MAX_ARM_SIZE] * 3,
    "masses": [P.MAX_ARM_MASS] * 3,
    "added_masses": [P.MAX_ARM_MASS] * 3,
    "diameter": P.MAX_ARM_SIZE,
    "drag_coefficient": P.MAX_DRAG_COEFFICIENT,
    "rho": P.MAX_DENSITY,
    "payload_diameter": P.MAX_ARM_SIZE,
    "payload_added_mass": P.MAX_ARM_MASS,
    "payload_drag_coefficient": P.MAX_DRAG_COEFFICIENT,
    "vehicle_mass": P.MAX_ARM_MASS,
}


def test_8_10_an_arm_at_its_bounds_steps_finite_and_renders_a_frame() -> None:
    env = gym.make(
        ubvms_gym.INTERVENTION_ENV_ID,
        render_mode="rgb_array",
        manipulator={"reaches": 2, "duration": 0.5, "pause": 0.2, "payload_probability": 1.0,
                     "payload_mass": P.MAX_ARM_MASS, "arm": _ARM_AT_BOUNDS},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs, rew, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        assert np.isfinite(obs).all() and math.isfinite(rew)
        if term or trunc:
            break
    assert env.render().shape == frame.shape
    env.close()


# ------------------------------------------------------------------------------------------------
# 11: only real numbers are actions

_NOT_REAL = [
    np.full(16, "0.5"),
    np.full(16, b"0.5"),
    np.full(16, 0.5 + 1j),
    np.full(16, np.datetime64("2026-01-01")),
    np.full(16, np.timedelta64(1, "s")),
    np.ones(16, dtype=bool),
    np.full(16, 0.5, dtype=object),
    ["0.5"] * 16,
    [None] * 16,
]


@pytest.mark.parametrize("action", _NOT_REAL, ids=lambda a: str(np.asarray(a).dtype))
def test_11_the_single_env_refuses_an_action_that_is_not_real_numbers_and_changes_nothing(action: Any) -> None:
    # 4403efa: each stepped (the strings as 0.5, complex without its imaginary part, True as 1).
    env = UBVMSStationEnv()
    env.reset(seed=0)
    state = env.sim.state.copy()
    with pytest.raises(ValueError, match=r"^action must be numbers, got dtype "):
        env.step(action)
    np.testing.assert_array_equal(env.sim.state, state)
    with pytest.raises(ValueError, match=r"^action must be an array of numbers: "):
        env.step([[0.5] * 16, [0.5]])  # ragged: numpy's own message, prefixed


@pytest.mark.parametrize("action", _NOT_REAL[:7], ids=lambda a: str(a.dtype))
def test_11_the_vector_env_sb3_and_suite_vec_envs_refuse_an_action_that_is_not_real_numbers(action: Any) -> None:
    # 4403efa: each stepped.
    actions = np.stack([action, action])
    venv = UBVMSStationVectorEnv(num_envs=2)
    venv.reset(seed=0)
    sb3 = SB3VecEnv(2)
    sb3.reset()
    suite = SuiteVecEnv(["test_s1_3dof"], envs_per_scenario=2)
    suite.reset()
    message = r"^actions must be numbers, got dtype "
    state = venv.sim.state.copy()
    with pytest.raises(ValueError, match=message):
        venv.step(actions)
    np.testing.assert_array_equal(venv.sim.state, state)
    for vec in (sb3, suite):
        with pytest.raises(ValueError, match=message):
            vec.step_async(actions)


def test_11_integer_actions_are_the_numbers_they_hold() -> None:
    envs = [UBVMSStationEnv(action_mode="wrench") for _ in range(2)]
    out = []
    for env, action in zip(envs, (np.array([1, 0, -1]), np.array([1.0, 0.0, -1.0], dtype=np.float32))):
        env.reset(seed=3)
        out.append(env.step(action)[0])
    np.testing.assert_array_equal(out[0], out[1])


# ------------------------------------------------------------------------------------------------
# 12: the single env's reset options


@pytest.mark.parametrize(("options", "kind"), [([], "list"), (0, "int"), ("", "str"), ((), "tuple")])
def test_12_the_single_env_refuses_reset_options_that_are_no_dict_as_the_vector_env_does(
    options: Any, kind: str
) -> None:
    # 4403efa: the single env took [], 0 and '' (falsy); the vector env refused them.
    env = UBVMSStationEnv()
    with pytest.raises(ValueError, match=f"^reset options must be a dict, got {kind}$"):
        env.reset(options=options)
    venv = UBVMSStationVectorEnv(num_envs=1)
    with pytest.raises(ValueError, match=f"^reset options must be a dict, got {kind}$"):
        venv.reset(options=options)


def test_12_the_single_env_takes_no_or_empty_options_and_names_a_key() -> None:
    env = UBVMSStationEnv()
    a, _ = env.reset(seed=1, options=None)
    b, _ = env.reset(seed=1, options={})
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match=re.escape("reset options are not supported, got ['reset_mask']")):
        env.reset(options={"reset_mask": np.array([True])})


# ------------------------------------------------------------------------------------------------
# 13: a step before any reset


def test_13_a_step_before_any_reset_raises_reset_needed() -> None:
    # 4403efa: ZeroDivisionError from the kernel (envs without a plant).
    env = gym.make(ubvms_gym.ENV_ID).unwrapped
    with pytest.raises(ResetNeeded, match=r"^call reset\(\) before step\(\)"):
        env.step(np.zeros(16, dtype=np.float32))
    env.reset(seed=0)
    env.step(np.zeros(16, dtype=np.float32))  # and then it steps
    for vec in (SB3VecEnv(2), SuiteVecEnv(["test_s1_3dof", "test_s2_3dof"])):
        with pytest.raises(ResetNeeded, match=r"^call reset\(\) before step\(\)"):
            vec.step(np.zeros((vec.num_envs, 16)))
        vec.reset()
        assert vec.step(np.zeros((vec.num_envs, 16)))[0].shape == (vec.num_envs, 15)
    sim = Simulation(TaskConfig.build(), 1, max_steps=None, horizon=400, parallel=False)
    with pytest.raises(RuntimeError, match=r"^call reset\(\) before step\(\)"):  # the gymnasium-free layer
        sim.step(np.zeros((1, 16)))


# ------------------------------------------------------------------------------------------------
# 14: a caller's write into a returned array


def test_14_the_vector_envs_returned_arrays_are_read_only_so_a_masked_reset_keeps_the_kernels_rows() -> None:
    # 4403efa: obs[1] = 99 went into the env's own array, and a masked reset of sub-env 0 returned
    # the 99s for sub-env 1.
    venvs = [UBVMSStationVectorEnv(num_envs=2) for _ in range(2)]
    for venv in venvs:
        venv.reset(seed=5)
        for _ in range(3):
            obs, rew, term, trunc, info = venv.step(np.full((2, 16), 0.3, dtype=np.float32))
    with pytest.raises(ValueError, match="read-only"):
        obs[1] = 99.0
    outputs = ("pose_error", "disturbance", "wrench", "flipper_forces", "flipper_power", "diverged")
    for array in (info[k] for k in outputs):
        with pytest.raises(ValueError, match="read-only"):
            array[...] = 0
    keys = (*outputs, "time", "flipper_params")  # those two are copies, writable
    assert sorted(info) == sorted((*keys, *(f"_{k}" for k in keys)))  # each with gymnasium's mask _k
    for key in keys:
        assert info[f"_{key}"].tolist() == [True, True]
        with pytest.raises(ValueError, match="read-only"):
            info[f"_{key}"][0] = False
    rew[...], term[...], trunc[...] = 7.0, True, True  # no reset returns them: a write changes nothing
    mask = {"reset_mask": np.array([True, False])}
    after = [venv.reset(options=mask)[0] for venv in venvs]
    np.testing.assert_array_equal(after[0], after[1])
    np.testing.assert_array_equal(after[0][1], obs[1])
    assert not after[0].flags.writeable
    copy = after[0].copy()
    copy[1] = 99.0  # a copy is the caller's own
    steps = [venv.step(np.zeros((2, 16))) for venv in venvs]
    for a, b in zip(steps[0][:4], steps[1][:4]):
        np.testing.assert_array_equal(a, b)


def test_14_sb3s_arrays_stay_writable_and_its_steps_equal_the_vector_envs() -> None:
    sb3, venv = SB3VecEnv(2, disturbances=[]), UBVMSStationVectorEnv(num_envs=2, disturbances=[])
    sb3.seed(4)
    first = sb3.reset()
    assert np.array_equal(first, venv.reset(seed=[4, 5])[0]) and first.flags.writeable
    actions = np.full((2, 16), 0.2, dtype=np.float32)
    for _ in range(3):
        obs, *_ = sb3.step(actions)
        assert obs.flags.writeable
        np.testing.assert_array_equal(obs, venv.step(actions)[0])


# ------------------------------------------------------------------------------------------------
# 15: get_attr's indices


@pytest.mark.parametrize("indices", [[99], 2, [-1], [True], [0.5], "0", [None]])
def test_15_get_attr_of_a_sub_env_that_does_not_exist_is_named(indices: Any) -> None:
    # 4403efa: SB3VecEnv gave a value for [99]; SuiteVecEnv a raw IndexError (or TypeError).
    for vec in (SB3VecEnv(2), SuiteVecEnv(["test_s1_3dof"], envs_per_scenario=2)):
        with pytest.raises(ValueError, match=r"^indices must be sub-env numbers, integers in \[0, 1\], got "):
            vec.get_attr("num_envs", indices=indices)
        with pytest.raises(ValueError, match=r"^indices must be sub-env numbers"):
            vec.env_is_wrapped(gym.Wrapper, indices=indices)


def test_15_get_attr_of_sub_envs_that_exist_returns_one_value_each() -> None:
    suite = SuiteVecEnv(["test_s1_3dof", "test_s2_3dof"])
    assert suite.get_attr("config", indices=[1, 0])[0].scenario == "test_s2_3dof"
    assert [c.scenario for c in suite.get_attr("config")] == ["test_s1_3dof", "test_s2_3dof"]
    assert SB3VecEnv(3).get_attr("num_envs", indices=np.int64(2)) == [3]


# ------------------------------------------------------------------------------------------------
# 16: a suite of two tasks


def test_16_a_suite_of_scenarios_of_two_tasks_is_refused_at_construction() -> None:
    # 4403efa: built; reset() then failed in np.concatenate (15 against 30 columns).
    message = (
        "SuiteVecEnv needs scenarios of one task, got 'test_s1_3dof' (station), 'track_test_circle_current' (track)"
    )
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        SuiteVecEnv(["test_s1_3dof", "track_test_circle_current"])
    suite = SuiteVecEnv(["track_test_circle_current", "track_test_lemniscate_calm"])
    assert suite.reset().shape == (2, 30)


# ------------------------------------------------------------------------------------------------
# 17: a TimeLimit under many wrappers


class _Pass(gym.Wrapper):
    """A wrapper that changes nothing."""


@pytest.mark.parametrize("depth", [40, 200])
def test_17_early_termination_is_priced_by_a_time_limit_under_any_number_of_wrappers(depth: int) -> None:
    # 4403efa: beyond about 12 wrappers (32 frames) the TimeLimit(60) was not found and the
    # termination was priced as 400 steps.
    env: gym.Env = UBVMSStationEnv(**PUSHED_OUT)
    for _ in range(depth):
        env = _Pass(env)
    env = gym.wrappers.TimeLimit(env, max_episode_steps=60)
    env.reset(seed=1)
    rewards = [env.step(np.zeros(3, dtype=np.float32))[1] for _ in range(51)]
    assert rewards[-1] == pytest.approx(-0.05 * (25 + C_MAX * (60 - 51)), rel=1e-12)
    assert env.unwrapped.sim.term[0]


# ------------------------------------------------------------------------------------------------
# 18: the single env's episode length


def test_18_a_time_limit_beyond_1e12_steps_is_refused_at_reset_naming_it_and_the_bound() -> None:
    # 4403efa: reset, and the early termination charged -1.56e40 (-inf in float32).
    env = gym.make(ubvms_gym.ENV_ID, max_episode_steps=10**40, **PUSHED_OUT)
    with pytest.raises(ValueError, match=r"^max_episode_steps must be an integer in \[1, 1e\+12\], got 10{40}$"):
        env.reset(seed=1)
    with pytest.raises(ValueError, match=r"^max_episode_steps must be an integer in \[1, 1e\+12\]"):
        UBVMSStationVectorEnv(num_envs=1, max_episode_steps=MAX_EPISODE_STEPS + 1)


def test_18_at_1e12_steps_the_early_termination_charge_stays_within_float32() -> None:
    env = gym.make(ubvms_gym.ENV_ID, max_episode_steps=MAX_EPISODE_STEPS, **PUSHED_OUT)
    env.reset(seed=1)
    rewards = [env.step(np.zeros(3, dtype=np.float32))[1] for _ in range(51)]
    assert rewards[-1] == pytest.approx(-0.05 * (25 + C_MAX * (MAX_EPISODE_STEPS - 51)), rel=1e-12)
    assert np.isfinite(np.float32(rewards[-1]))
    assert env.unwrapped.sim.cfg[K.C_HORIZON] == MAX_EPISODE_STEPS
