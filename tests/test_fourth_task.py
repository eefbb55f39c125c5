"""A fourth task added from this module alone, without editing the package (the task table's proof).

``hold``: the station's stages with its own keyword model (a fixed start 0.5 m off the target, no
current by default) and its own ids, ``UBVMS-Hold-v0``. Registration, the single and vector envs,
the SB3 adapter, rollout, metrics, render, the controllers' registry and the result and card
models all take it from the table.
"""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import baselines
from ubvms_gym.envs.registration import register_task_envs
from ubvms_gym.envs.sb3 import SB3VecEnv
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.envs.vector import UBVMSStationVectorEnv
from ubvms_gym.eval.metrics import evaluate
from ubvms_gym.eval.rollout import rollout
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.spec import Pose, Specs, TaskSpec
from ubvms_gym.tasks import TASKS, Task, TaskName, register_task, station
from ubvms_gym.validation import Model, validated

START = (0.5, 0.0, 0.0)


class HoldSpec(TaskSpec):
    """The station's keywords with other defaults: a fixed start 0.5 m off, no disturbance."""

    initial_pose: Pose = START  # type: ignore[assignment]
    disturbances: Specs = ()  # type: ignore[assignment]


class HoldEnv(UBVMSStationEnv):
    TASK = "hold"


class HoldVectorEnv(UBVMSStationVectorEnv):
    TASK = "hold"


HOLD = Task(
    name="hold",
    title="Hold",
    entry_point=f"{__name__}:HoldEnv",
    vector_entry_point=f"{__name__}:HoldVectorEnv",
    spec=HoldSpec,
    stages="station",
    layout=station.layout,
    scenario_keys=(),
)


@pytest.fixture(scope="module", autouse=True)
def hold_task() -> Iterator[Task]:
    """The task registered for this module's tests, and removed after them (other tests list the
    tasks in their messages)."""
    register_task(HOLD)
    env_id = register_task_envs(HOLD)
    yield HOLD
    TASKS.pop("hold")
    gym.registry.pop(env_id)


def test_the_fourth_task_has_its_id_and_keywords() -> None:
    assert HOLD.env_id == "UBVMS-Hold-v0" and HOLD.env_id in gym.registry
    config = gym.make(HOLD.env_id).unwrapped.config
    assert config.task == "hold" and config.disturbances == () and config.pose_low[0] == START
    assert config.obs_dim == 15 and config.layout is station.LAYOUT
    with pytest.raises(
        ValueError, match=r"^reference is a keyword of UBVMS-Track-v0 \(task 'track'\), not of UBVMS-Hold-v0$"
    ):
        gym.make(HOLD.env_id, reference={"type": "circle", "radius": 1.0, "speed": 0.1})
    with pytest.raises(ValueError, match="a different task is registered as .hold."):
        register_task(Task(**{**HOLD.__dict__, "title": "Other"}))


def test_it_steps_as_the_station_task_with_the_same_keywords_bit_for_bit() -> None:
    """Its stages are the station's: the same keywords give the same episode (the stages decide
    the numbers, the task only the defaults and the ids)."""
    hold, same = gym.make(HOLD.env_id), gym.make("UBVMS-Station-v0", initial_pose=list(START), disturbances=[])
    a, b = hold.reset(seed=3)[0], same.reset(seed=3)[0]
    action = np.linspace(-0.5, 0.5, hold.action_space.shape[0], dtype=np.float32)
    for _ in range(20):
        np.testing.assert_array_equal(a, b)
        a, b = hold.step(action)[0], same.step(action)[0]
    np.testing.assert_array_equal(a, b)
    assert a[0] != START[0]  # it moved


def test_gymnasiums_checker_and_both_vector_paths_take_it() -> None:
    check_env(gym.make(HOLD.env_id).unwrapped, skip_render_check=True)
    venv = gym.make_vec(HOLD.env_id, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, HoldVectorEnv)
    obs, _ = venv.reset(seed=5)
    single = gym.make(HOLD.env_id)
    np.testing.assert_array_equal(obs[1], single.reset(seed=6)[0])
    sb3 = SB3VecEnv(2, task="hold")
    assert sb3.config.task == "hold" and sb3.reset().shape == (2, 15)


def test_rollout_metrics_render_and_the_controllers_read_it_from_the_table() -> None:
    assert baselines.available("hold") == baselines.available("station")
    venv = gym.make_vec(HOLD.env_id, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=60)
    trajs = rollout(venv, baselines.make("dobc_antsmc", venv), [0, 1])
    scores = [evaluate(t, HOLD.metric_table()) for t in trajs]
    # From a still start 0.5 m off, in calm water, the paper's DOBC closes most of the gap in 3 s.
    assert all(np.hypot(*t.pose_error[-1, :2]) < 0.25 < np.hypot(*t.pose_error[0, :2]) for t in trajs)
    assert all(s["return"] < 0 and s["failure"] == 0 for s in scores)
    env = gym.make(HOLD.env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0


def test_results_and_cards_accept_a_registered_task_only() -> None:
    class Named(Model):
        task: TaskName

    assert validated(Named, {"task": "hold"}).task == "hold"
    with pytest.raises(ValueError, match=r"unknown task 'swim'; valid: \['station', 'track', 'intervention', 'hold'\]"):
        validated(Named, {"task": "swim"})
    assert TaskConfig.build(task="hold").definition is HOLD
