"""The ninth red-team round's breaks of the task table, the start bound and the video path.

A layout narrower than its stage set's kernel output corrupted memory (``double free or
corruption``), a wider one handed out a column nobody wrote, a title spelling a scenario's id gave
that scenario's env, a task could own a shared keyword, and bad fields failed late with raw errors.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import baselines
from ubvms_gym.envs.registration import register_task_envs
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.envs.vector import UBVMSStationVectorEnv
from ubvms_gym.eval.video import record_episode
from ubvms_gym.sim.spec import TaskSpec
from ubvms_gym.tasks import TASKS, ObsLayout, Task, register_task, station
from ubvms_gym.viz.video import save_video


class HoldEnv(UBVMSStationEnv):
    TASK = "hold"


class HoldVectorEnv(UBVMSStationVectorEnv):
    TASK = "hold"


HOLD = Task(
    name="hold",
    title="Hold",
    entry_point=f"{__name__}:HoldEnv",
    vector_entry_point=f"{__name__}:HoldVectorEnv",
    spec=TaskSpec,
    stages="station",
    layout=station.layout,
)


@pytest.fixture
def table() -> Iterator[None]:
    """Whatever a test registers is gone after it (other tests list the tasks and ids)."""
    tasks, ids = dict(TASKS), set(gym.registry)
    yield
    TASKS.clear()
    TASKS.update(tasks)
    for env_id in set(gym.registry) - ids:
        gym.registry.pop(env_id)


@pytest.mark.parametrize(
    ("layout", "columns"),
    [(ObsLayout(station.LAYOUT.blocks[:-1]), 12), (station.LAYOUT.extended(("extra", ("a",))), 16)],
)
def test_a_layout_other_than_its_stage_sets_output_is_refused_at_make(
    table: None, layout: ObsLayout, columns: int
) -> None:
    """It was a ``double free or corruption`` abort (12 columns) or a silent zero column (16)."""
    env_id = register_task_envs(register_task(replace(HOLD, layout=lambda config: layout)))
    message = f"task 'hold': its layout has {columns} columns, but its stage set 'station' writes 15"
    with pytest.raises(ValueError, match=message):
        gym.make(env_id)
    with pytest.raises(ValueError, match=message):
        gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point")


def test_a_title_that_could_spell_another_id_is_refused() -> None:
    """``Station-paper_s1`` made the id ``UBVMS-Station-paper_s1-v0``: the scenario's env."""
    for title in ("Station-paper_s1", "hold", "", "Ho ld"):
        with pytest.raises(ValueError, match=r"title must match"):
            replace(HOLD, title=title)


def test_an_id_registered_for_other_entry_points_is_refused(table: None) -> None:
    gym.register(id="UBVMS-Clash-v0", entry_point="ubvms_gym.envs.station:UBVMSStationEnv")
    task = register_task(replace(HOLD, title="Clash"))
    with pytest.raises(ValueError, match=r"its id UBVMS-Clash-v0 is registered already"):
        register_task_envs(task)


def test_entry_points_that_build_another_task_are_refused(table: None) -> None:
    task = register_task(replace(HOLD, entry_point="ubvms_gym.envs.station:UBVMSStationEnv"))
    with pytest.raises(ValueError, match=r"UBVMSStationEnv builds the task 'station' \(its TASK\)"):
        register_task_envs(task)


def test_an_unregistered_task_has_no_envs() -> None:
    with pytest.raises(ValueError, match="is not in the task table"):
        register_task_envs(HOLD)


@pytest.mark.parametrize("keyword", ["initial_pose", "bogus"])
def test_a_task_may_own_only_task_keywords_of_its_spec(keyword: str) -> None:
    """``initial_pose`` took the shared keyword from every other task's list; ``bogus`` was an
    ``AttributeError`` at make."""
    with pytest.raises(ValueError, match=rf"keyword {keyword!r} must be one of a task's own keywords"):
        replace(HOLD, keywords=(keyword,))
    with pytest.raises(ValueError, match="keyword 'reference' must be one of"):
        replace(HOLD, keywords=("reference",))  # a task keyword, but not a field of TaskSpec


@pytest.mark.parametrize("name", [5, "", "Hold", "a-b"])
def test_a_task_name_is_a_lower_case_identifier(name: object) -> None:
    with pytest.raises(ValueError, match="a task's name must match"):
        replace(HOLD, name=name)


def test_bad_info_and_metrics_are_named() -> None:
    with pytest.raises(
        ValueError, match=r"info 'foo' reads 'nonexistent', not one the stage set 'station' writes: \['info_err'"
    ):
        replace(HOLD, info=(("foo", "nonexistent"),))
    with pytest.raises(ValueError, match=r"metrics 'NOPE' is no table of ubvms_gym.eval.metrics; valid: \["):
        replace(HOLD, metrics="NOPE").metric_table()
    with pytest.raises(ValueError, match="spec must be a pydantic model"):
        replace(HOLD, spec=dict)


def test_a_valid_fourth_task_still_registers_and_runs(table: None) -> None:
    env = gym.make(register_task_envs(register_task(HOLD)))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (15,) and "dobc_antsmc" in baselines.available("hold")


def test_a_start_on_the_bound_is_refused() -> None:
    """5 m from the target: a push away terminated the first step (reward -623)."""
    with pytest.raises(ValueError, match="a start 5 m from the target, at or beyond the 5 m"):
        gym.make("UBVMS-Station-v0", initial_pose=[0, 0, 0], target_pose=[5, 0, 0], disturbances=[])
    gym.make("UBVMS-Station-v0", initial_pose=[0, 0, 0], target_pose=[4.99, 0, 0], disturbances=[])


def test_a_video_to_a_folder_is_refused_before_the_episode(tmp_path: Path) -> None:
    """``record_episode(env, policy, FOLDER)`` wrote ``FOLDER.mp4`` beside it."""
    ran = []
    with pytest.raises(ValueError, match=rf"^{tmp_path}: is a folder; give the video's file name"):
        record_episode(lambda: ran.append(1), None, tmp_path)
    assert ran == [] and not tmp_path.with_name(tmp_path.name + ".mp4").exists()
    with pytest.raises(ValueError, match="is a folder"):
        save_video([np.zeros((4, 4, 3), np.uint8)], tmp_path, fps=10)
    assert save_video([np.zeros((4, 4, 3), np.uint8)], tmp_path / "v.gif", fps=10) == tmp_path / "v.gif"
