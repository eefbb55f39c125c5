"""The env ids ``import ubvms_gym`` registers: ``UBVMS-Station-v0``, ``UBVMS-Track-v0``,
``UBVMS-Intervention-v0`` and one per shipped scenario.

A scenario's id is ``UBVMS-Station-<scenario>-v0`` (e.g. ``UBVMS-Station-paper_s1-v0``), or
``UBVMS-Track-<scenario>-v0`` for a track scenario: the task with ``kwargs={"scenario": name}``, so ``gym.make(scenario_env_id(name))`` gives the
same episodes as ``gym.make(ENV_ID, scenario=name)``. The name is kept verbatim (not CamelCased)
so that it reads back without a table and greps alike in ids, ``scenario=``, suites and results.
Each id has the vector entry point too, and its ``max_episode_steps`` is the scenario's
``duration`` in control steps at the default control period (else the default 400 = 20 s).
"""

from __future__ import annotations

from gymnasium.envs.registration import load_env_creator, register, registry

from ubvms_gym.io import read_yaml
from ubvms_gym.sim import scenarios
from ubvms_gym.sim.task import DEFAULT_MAX_EPISODE_STEPS, TaskConfig
from ubvms_gym.tasks import TASKS, Task, get_task

ENV_ID = TASKS["station"].env_id
ENTRY_POINT = TASKS["station"].entry_point
VECTOR_ENTRY_POINT = TASKS["station"].vector_entry_point
TRACK_ENV_ID = TASKS["track"].env_id
INTERVENTION_ENV_ID = TASKS["intervention"].env_id


def _header(name: str) -> dict:
    """The scenario file's mapping, read without validation (``import ubvms_gym`` stays cheap; the
    whole file is validated, naming it, when an env is made from it)."""
    data = read_yaml(scenarios.SCENARIO_DIR / f"{name}.yaml")  # libyaml's parser: about 1 ms a file
    return data if isinstance(data, dict) else {}


def scenario_env_id(name: str) -> str:
    """The registered env id of the shipped scenario ``name``: ``UBVMS-Station-<name>-v0``, or
    ``UBVMS-Track-<name>-v0`` for a track scenario."""
    task = _header(name).get("task", "station") if name in scenarios.available() else "station"
    return f"{TASKS.get(task, TASKS['station']).id_prefix}-{name}-v0"


def base_env_id(task: str) -> str:
    """The env id of a task (``TaskConfig.task``): ``UBVMS-Station-v0``, ``UBVMS-Track-v0``,
    ``UBVMS-Intervention-v0``, or a registered task's (``ubvms_gym.tasks.TASKS``)."""
    return get_task(task).env_id


def task_env_id(scenario: str | None) -> str:
    """The base env id of the shipped scenario's task (``base_env_id``; the station's for None, no
    scenario); use it with ``scenario=``, as ``ubvms_gym.eval.rollout.run`` does."""
    return base_env_id("station" if scenario is None else scenarios.load(scenario).get("task", "station"))


def _max_episode_steps(name: str) -> int:
    """Control steps of scenario ``name``'s episode at the default control period."""
    duration = _header(name).get("duration")
    if duration is None:
        return DEFAULT_MAX_EPISODE_STEPS
    return TaskConfig.build(duration=duration, disturbances=[]).horizon_steps(None)


def _register(env_id: str, max_episode_steps: int, task: str = "station", **kwargs: str) -> None:
    if env_id not in registry:  # re-importing must not re-register (gymnasium would warn)
        definition = get_task(task)
        register(
            id=env_id,
            entry_point=definition.entry_point,
            vector_entry_point=definition.vector_entry_point,
            max_episode_steps=max_episode_steps,
            kwargs=kwargs,
        )


def register_task_envs(task: Task, check: bool = True) -> str:
    """Register the base env id of a task of the task table (once); return it. ``register_envs``
    does it for every task registered by then; a task added later calls it itself.

    ValueError if ``task`` is not the table's task of its name, if its id is registered for other
    entry points, or (``check``) if its entry points' classes build another task (their ``TASK``)."""
    if TASKS.get(task.name) is not task:
        raise ValueError(f"task {task.name!r} is not in the task table: register_task it first")
    held = registry.get(task.env_id)
    if held is not None and (held.entry_point, held.vector_entry_point) != (task.entry_point, task.vector_entry_point):
        raise ValueError(f"task {task.name!r}: its id {task.env_id} is registered already, for {held.entry_point}")
    if check:
        for entry in (task.entry_point, task.vector_entry_point):
            built = getattr(load_env_creator(entry), "TASK", None)
            if built != task.name:
                raise ValueError(f"task {task.name!r}: {entry} builds the task {built!r} (its TASK)")
    _register(task.env_id, DEFAULT_MAX_EPISODE_STEPS, task=task.name)
    return task.env_id


def register_envs() -> dict[str, str]:
    """Register every task's base id (``ENV_ID``, ``TRACK_ENV_ID``, ``INTERVENTION_ENV_ID``, ...) and
    every shipped scenario's id (once each); return {scenario: env id}."""
    for task in TASKS.values():
        register_task_envs(task, check=False)  # the built-in classes, not imported at import ubvms_gym
    ids = {name: scenario_env_id(name) for name in scenarios.available()}
    for name, env_id in ids.items():
        if env_id not in registry:
            _register(env_id, _max_episode_steps(name), _header(name).get("task", "station"), scenario=name)
    return ids
