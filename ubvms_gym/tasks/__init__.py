"""The task table: one ``Task`` per task (``station``, ``track``, ``intervention``), in ``TASKS``.

Each built-in task is one module here; importing this package registers them. See
``ubvms_gym.tasks.base`` for what a task declares, and docs/tasks.md for adding one.
"""

# isort: off
# In this order, the order of TASKS (and of every list of tasks the project prints).
from ubvms_gym.tasks import station, track, intervention  # each registers its task

# isort: on
from ubvms_gym.tasks.base import (
    DEFAULT_TASK,
    PHASE_BLOCK,
    STAGE_SETS,
    TASKS,
    ObsLayout,
    Task,
    TaskName,
    get_task,
    is_default,
    keyword_owner,
    register_task,
)

#: The layout each kernel stage set writes: its built-in task's (a task of that stage set must match it).
STAGE_LAYOUTS = {t.stages: t.layout for t in (station.TASK, track.TASK, intervention.TASK)}

__all__ = [
    "DEFAULT_TASK",
    "PHASE_BLOCK",
    "STAGE_LAYOUTS",
    "STAGE_SETS",
    "TASKS",
    "ObsLayout",
    "Task",
    "TaskName",
    "get_task",
    "is_default",
    "keyword_owner",
    "register_task",
]
