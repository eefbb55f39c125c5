"""Evaluation: the one rollout (``rollout``, ``run``, ``record_trajectory``), the ``Trajectory`` it records, and ``metrics``.

Draws nothing (no matplotlib, no Pillow); the pictures are in ``ubvms_gym.viz``.
"""

from ubvms_gym.eval.rollout import record_trajectory, rollout, run
from ubvms_gym.eval.trajectory import Trajectory

__all__ = ["Trajectory", "record_trajectory", "rollout", "run"]
