"""Issue 30 (the third red-team round): the envs' and vector envs' hostile inputs, each named.

Cases 8 (the arm's physical bounds, which finish it), 9 and 10. Each test here fails on 4403efa (the
branch point of this fix): a set taken in hash order, a raw ``OverflowError``, ``"0.5"`` or ``1+2j``
taken as an action, ``reset(options=[])`` accepted, a ``ZeroDivisionError`` from the kernel, a
caller's write coming back from a masked reset, ``get_attr`` of sub-env 99, a suite of two tasks
that fails in ``np.concatenate``, a ``TimeLimit`` hidden by 40 wrappers, a reward of -1.6e40. Bar
those that pin behaviour kept (ordered lists, values at the bounds, integer actions).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ubvms_gym
from baselines.controllers import PIDGains
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim import params as P
from ubvms_gym.sim.disturbances import parse_specs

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
