"""The station task, ``UBVMS-Station-v0``: hold the vehicle on a target pose against currents."""

from __future__ import annotations

from typing import Any

from ubvms_gym.sim.spec import TASK_SCENARIO_KEYS, TaskSpec
from ubvms_gym.tasks.base import ObsLayout, Task, register_task

#: The station observation (the first 15 columns of every task's): pose (earth frame; m, m, rad),
#: body velocity (m/s, m/s, rad/s), target pose, body-frame pose error (m, m, rad) and the
#: previous step's normalised wrench.
LAYOUT = ObsLayout(
    (
        ("pose", ("x", "y", "psi")),
        ("velocity", ("u", "v", "r")),
        ("target", ("x_d", "y_d", "psi_d")),
        ("error", ("e_u", "e_v", "e_psi")),
        ("previous_wrench", ("tau_u_prev", "tau_v_prev", "tau_r_prev")),
    )
)
#: The station observation's size (every task's observation starts with these columns).
OBS_DIM = LAYOUT.dim


def layout(config: Any) -> ObsLayout:
    """The station observation's layout (the same for every configuration)."""
    return LAYOUT


TASK = register_task(
    Task(
        name="station",
        title="Station",
        entry_point="ubvms_gym.envs.station:UBVMSStationEnv",
        vector_entry_point="ubvms_gym.envs.vector:UBVMSStationVectorEnv",
        spec=TaskSpec,
        stages="station",
        layout=layout,
        scenario_keys=TASK_SCENARIO_KEYS["station"],
        train_suite="train",
        test_suite="test",
        metrics="METRICS",
        headline=("return", "iae", "rms_psi", "chattering", "failure"),
    )
)
