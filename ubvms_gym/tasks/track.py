"""The track task, ``UBVMS-Track-v0``: follow a moving reference pose (``ubvms_gym.sim.paths``)."""

from __future__ import annotations

from typing import Any

from ubvms_gym.sim.spec import TASK_SCENARIO_KEYS, TrackSpec
from ubvms_gym.tasks.base import ObsLayout, Task, register_task
from ubvms_gym.tasks.station import LAYOUT as STATION_LAYOUT

#: The columns after the station's: the reference's rate (m/s, m/s, rad/s) and acceleration
#: (m/s^2, m/s^2, rad/s^2), earth frame; then 3 per look-ahead step (``layout``).
REFERENCE_BLOCKS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("reference_rate", ("x_d_dot", "y_d_dot", "psi_d_dot")),
    ("reference_acc", ("x_d_ddot", "y_d_ddot", "psi_d_ddot")),
)
#: The layout without look-ahead: where the blocks of every track observation start.
BASE_LAYOUT = STATION_LAYOUT.extended(*REFERENCE_BLOCKS)
#: First columns of the reference's rate, its acceleration and the look-ahead block (the kernel's
#: and the controllers' names for them).
O_RATE, O_ACC = BASE_LAYOUT.start("reference_rate"), BASE_LAYOUT.start("reference_acc")
O_LOOK = BASE_LAYOUT.dim


def layout_for(lookahead: tuple[int, ...]) -> ObsLayout:
    """The track observation for these look-ahead steps: ``BASE_LAYOUT`` then the block
    ``lookahead`` of ``look<k>_x``, ``look<k>_y`` (body frame, m) and ``look<k>_psi`` (rad) per step k."""
    look = tuple(f"look{k}_{c}" for k in lookahead for c in ("x", "y", "psi"))
    return BASE_LAYOUT.extended(("lookahead", look))


def layout(config: Any) -> ObsLayout:
    """The track observation's layout for a validated ``TaskConfig`` (its ``lookahead``)."""
    return layout_for(tuple(config.lookahead))


TASK = register_task(
    Task(
        name="track",
        title="Track",
        entry_point="ubvms_gym.envs.track:UBVMSTrackEnv",
        vector_entry_point="ubvms_gym.envs.vector:UBVMSTrackVectorEnv",
        spec=TrackSpec,
        stages="track",
        layout=layout,
        keywords=("reference", "lookahead"),
        scenario_keys=TASK_SCENARIO_KEYS["track"],
        scenario_requires=("reference",),
        moving_target=True,
        train_suite="track_train",
        test_suite="track_test",
        metrics="TRACK_METRICS",
        headline=("return", "iae", "rms_cross", "rms_along", "failure"),
    )
)
