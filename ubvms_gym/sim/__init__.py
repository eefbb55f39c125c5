"""The simulation: parameters, physics, flippers, disturbances, the batched kernel and the task.

Pure of any env or evaluation code; ``ubvms_gym.envs`` are shells around ``Simulation``.
"""

from ubvms_gym.sim.simulation import Simulation, seed_stream
from ubvms_gym.sim.task import (
    ACTION_MODES,
    DEFAULT_INITIAL_POSE,
    DEFAULT_MAX_EPISODE_STEPS,
    DEFAULT_REWARD_WEIGHTS,
    DEFAULT_TARGET_POSE,
    POSITION_BOUND,
    VELOCITY_BOUND,
    TaskConfig,
)

__all__ = [
    "ACTION_MODES",
    "DEFAULT_INITIAL_POSE",
    "DEFAULT_MAX_EPISODE_STEPS",
    "DEFAULT_REWARD_WEIGHTS",
    "DEFAULT_TARGET_POSE",
    "POSITION_BOUND",
    "VELOCITY_BOUND",
    "Simulation",
    "TaskConfig",
    "seed_stream",
]
