"""The intervention task, ``UBVMS-Intervention-v0``: hold station while the paper's arm reaches."""

from __future__ import annotations

from typing import Any

from ubvms_gym.sim.spec import TASK_SCENARIO_KEYS, InterventionSpec
from ubvms_gym.tasks.base import ObsLayout, Task, register_task
from ubvms_gym.tasks.station import LAYOUT as STATION_LAYOUT

#: The columns after the station's: joint angles q1-q3 (rad), their rates (rad/s) and the current
#: reach's target q1-q3 (rad), arm frame.
ARM_BLOCKS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("joints", ("q1", "q2", "q3")),
    ("joint_rates", ("q1_dot", "q2_dot", "q3_dot")),
    ("joint_goal", ("q1_goal", "q2_goal", "q3_goal")),
)
LAYOUT = STATION_LAYOUT.extended(*ARM_BLOCKS)
#: First column of the joints (then their rates, then the reach's target).
O_ARM = LAYOUT.start("joints")


def layout(config: Any) -> ObsLayout:
    """The intervention observation's layout (the same for every configuration)."""
    return LAYOUT


TASK = register_task(
    Task(
        name="intervention",
        title="Intervention",
        entry_point="ubvms_gym.envs.intervention:UBVMSInterventionEnv",
        vector_entry_point="ubvms_gym.envs.vector:UBVMSInterventionVectorEnv",
        spec=InterventionSpec,
        stages="intervention",
        layout=layout,
        keywords=("manipulator",),
        scenario_keys=TASK_SCENARIO_KEYS["intervention"],
        # The arm's wrench on the vehicle (body frame; N, N, N m) and the system's centre of mass
        # (earth frame, m): ``Simulation.info_arm`` and ``info_com``.
        info=(("arm_wrench", "info_arm"), ("system_com", "info_com")),
        train_suite="intervention_train",
        test_suite="intervention_test",
        metrics="INTERVENTION_METRICS",
        headline=("return", "iae", "hold_pos", "hold_psi", "failure"),
    )
)
