"""The vector env's outputs without copies: each step's kernel writes into new arrays
(``Simulation.step(fresh=True)``), which the env hands out as they are.

Two things must hold: every element of a new array is written by the kernel (else an output would
be whatever memory ``np.empty`` returned), and a step never changes the arrays an earlier step
handed out.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ubvms_gym  # noqa: F401  (registers the env ids)
from ubvms_gym.sim import Simulation

#: One env id per task, with keywords that exercise it (the arm moving, with a payload).
TASKS: dict[str, dict[str, Any]] = {
    "UBVMS-Station-v0": {},
    "UBVMS-Track-v0": {"reference": {"type": "lemniscate", "size": [1.0, 2.0], "speed": 0.2}},
    "UBVMS-Intervention-v0": {"manipulator": {"reaches": 2, "payload_probability": 1.0}},
}


def _sentinel(a: np.ndarray) -> np.ndarray:
    """An array like ``a`` full of a value no step writes: NaN, True, or an unused status code."""
    if a.dtype == np.bool_:
        return np.ones_like(a)
    if a.dtype.kind in "iu":
        return np.full_like(a, 7)
    return np.full_like(a, np.nan)


def _run(env_id: str, kwargs: dict[str, Any], allocate: Any, monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Everything 8 sub-envs return over 60 steps: two short episodes (autoreset), a masked reset,
    actions of full scale (some envs leave the position bound early)."""
    monkeypatch.setattr(Simulation, "_allocate", staticmethod(allocate))
    env = gym.make_vec(env_id, num_envs=8, vectorization_mode="vector_entry_point", max_episode_steps=25, **kwargs)
    rng = np.random.default_rng(3)
    returned = [env.reset(seed=11)]
    for k in range(60):
        if k == 40:
            mask = np.zeros(8, dtype=np.bool_)
            mask[[1, 6]] = True
            returned.append(env.reset(options={"reset_mask": mask}))
        actions = rng.choice([-1.0, 1.0], size=env.action_space.shape) * rng.uniform(0.5, 1.0, env.action_space.shape)
        returned.append(env.step(actions.astype(np.float32)))
    return returned


def _flatten(returned: list[Any]) -> list[np.ndarray]:
    """The arrays of reset/step returns in order, an info dict's by sorted key."""
    arrays = []
    for item in returned:
        for part in item:
            if isinstance(part, dict):
                arrays.extend(part[k] for k in sorted(part))
            else:
                arrays.append(part)
    return arrays


@pytest.mark.parametrize("env_id", list(TASKS))
def test_every_output_element_is_written_by_the_kernel(env_id: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """New arrays full of sentinels and new arrays of zeros give the same outputs, bit for bit."""
    with_sentinels = _flatten(_run(env_id, TASKS[env_id], _sentinel, monkeypatch))
    with_zeros = _flatten(_run(env_id, TASKS[env_id], np.zeros_like, monkeypatch))
    assert len(with_sentinels) == len(with_zeros) > 60 * 9
    for k, (a, b) in enumerate(zip(with_sentinels, with_zeros)):
        assert a.dtype == b.dtype and a.shape == b.shape, k
        np.testing.assert_array_equal(a, b, err_msg=f"output {k}")
        if a.dtype.kind == "f":
            assert np.isfinite(a).all(), f"output {k} has an unwritten element"


@pytest.mark.parametrize("env_id", list(TASKS))
def test_a_step_leaves_earlier_outputs_alone(env_id: str) -> None:
    """The arrays of step k (and of a reset) keep their values through later steps and resets."""
    env = gym.make_vec(
        env_id, num_envs=4, vectorization_mode="vector_entry_point", max_episode_steps=5, **TASKS[env_id]
    )
    rng = np.random.default_rng(0)
    held, copies = [], []
    out = env.reset(seed=0)
    for k in range(12):
        held.append(out)
        copies.append([p.copy() for p in _flatten([out])])
        if k == 6:
            out = env.reset(options={"reset_mask": np.array([True, False, True, False])})
        else:
            out = env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
    changed = 0
    for step_out, saved in zip(held, copies):
        for a, b in zip(_flatten([step_out]), saved):
            np.testing.assert_array_equal(a, b)
        changed += sum(not np.array_equal(a, b) for a, b in zip(_flatten([step_out]), _flatten([out])))
    assert changed > 0  # the outputs do move on: the held ones are not the current ones by accident
