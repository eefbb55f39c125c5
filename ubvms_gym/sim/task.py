"""Task configuration: every keyword of ``UBVMS-Station-v0``, validated once.

``TaskConfig.build(**kwargs)`` checks every keyword and raises ValueError naming the bad key or
value; the single env, the vector env and the controllers read the result.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ubvms_gym.sim import scenarios
from ubvms_gym.sim.flippers import FLIPPER_ACTION_DIM
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, FlipperParams, PlantParams
from ubvms_gym.sim.spec import ACTION_MODES as ACTION_MODES  # re-exported: their home before the models
from ubvms_gym.sim.spec import DEFAULT_INITIAL_POSE as DEFAULT_INITIAL_POSE
from ubvms_gym.sim.spec import DEFAULT_TARGET_POSE as DEFAULT_TARGET_POSE
from ubvms_gym.sim.spec import RewardWeights, TaskSpec
from ubvms_gym.validation import validated

#: Reward weights: cost per second = pos |e_xy|^2 + psi e_psi^2 + effort |tau_n|^2 + rate |dtau_n|^2.
DEFAULT_REWARD_WEIGHTS: dict[str, float] = RewardWeights().model_dump()
POSITION_BOUND = 5.0  # m from the target: leaving it terminates the episode
VELOCITY_BOUND = 20.0  # m/s or rad/s: beyond it the state counts as diverged
DEFAULT_MAX_EPISODE_STEPS = 400  # 20 s at the default 0.05 s control period

Bounds3 = tuple[float, float, float]


def _bounds(pose: Sequence[Any]) -> tuple[Bounds3, Bounds3]:
    """A validated pose (each entry a number or ``(low, high)``) -> (low (3,), high (3,))."""
    pairs = [v if isinstance(v, tuple) else (v, v) for v in pose]
    return tuple(float(p[0]) for p in pairs), tuple(float(p[1]) for p in pairs)  # type: ignore[return-value]


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines an episode distribution; built and validated by ``build``.

    Frozen and made of tuples and frozen models, so configurations compare equal and hash.
    """

    action_mode: str
    thrust_model: str
    disturbances: tuple[Any, ...]  # validated specs (frozen models), defaults filled; spec["sigma"] reads
    plant: PlantParams
    plant_perturbation: float
    pose_low: tuple[Bounds3, Bounds3]  # (2, 3) as an array: rows initial pose, target pose (m, m, rad)
    pose_high: tuple[Bounds3, Bounds3]
    duration: float | None  # s; the scenario's own episode length, None = the TimeLimit's
    control_period: float  # s
    substeps: int
    reward_weights: RewardWeights  # w["pos"], w["psi"], w["effort"], w["rate"]
    scenario: str | None = None
    flippers: FlipperParams = field(default=NOMINAL_FLIPPERS)

    @classmethod
    def build(
        cls,
        action_mode: str = "flipper",
        thrust_model: str = "fal",
        disturbances: list[dict[str, Any]] | None = None,
        scenario: str | None = None,
        plant: Mapping[str, float] | None = None,
        plant_perturbation: float | None = None,
        initial_pose: Sequence[Any] | None = None,
        target_pose: Sequence[Any] | None = None,
        duration: float | None = None,
        reward_weights: Mapping[str, float] | None = None,
        control_period: float = 0.05,
        substeps: int = 5,
    ) -> TaskConfig:
        """Validate the env's keywords (``TaskSpec``); a scenario's keys are defaults that the
        keywords given here override. Raises ValueError naming the bad key or value."""
        task: dict[str, Any] = {}
        if scenario is not None:
            scenario = scenarios.canonical(scenario)
            task.update({k: v for k, v in scenarios.load(scenario).items() if k in scenarios.SCENARIO_KEYS})
        given = {
            "disturbances": disturbances,
            "plant": plant,
            "plant_perturbation": plant_perturbation,
            "initial_pose": initial_pose,
            "target_pose": target_pose,
            "duration": duration,
            "reward_weights": reward_weights,
        }
        task.update({k: v for k, v in given.items() if v is not None})
        task.update(action_mode=action_mode, thrust_model=thrust_model, control_period=control_period)
        spec: TaskSpec = validated(TaskSpec, {**task, "substeps": substeps})
        lo0, hi0 = _bounds(spec.initial_pose)
        lo1, hi1 = _bounds(spec.target_pose)
        return cls(
            action_mode=spec.action_mode,
            thrust_model=spec.thrust_model,
            disturbances=spec.disturbances,
            plant=spec.plant,
            plant_perturbation=spec.plant_perturbation,
            pose_low=(lo0, lo1),
            pose_high=(hi0, hi1),
            duration=spec.duration,
            control_period=spec.control_period,
            substeps=spec.substeps,
            reward_weights=spec.reward_weights,
            scenario=scenario,
        )

    @property
    def action_dim(self) -> int:
        return FLIPPER_ACTION_DIM if self.action_mode == "flipper" else 3

    def horizon_steps(self, max_episode_steps: int | None) -> int:
        """Episode length in control steps: the scenario's duration, else the time limit."""
        if self.duration is not None:
            n = max(1, int(round(self.duration / self.control_period)))  # validated >= one period
            return n if max_episode_steps is None else min(n, max_episode_steps)
        return DEFAULT_MAX_EPISODE_STEPS if max_episode_steps is None else int(max_episode_steps)
