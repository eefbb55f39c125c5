"""Task configuration: every keyword of ``UBVMS-Station-v0``, validated once.

``TaskConfig.build(**kwargs)`` checks every keyword and raises ValueError naming the bad key or
value; the single env, the vector env and the controllers read the result.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ubvms_gym.sim import scenarios
from ubvms_gym.sim.disturbances import MAX_ABS_VALUE, validate_specs
from ubvms_gym.sim.flippers import FLIPPER_ACTION_DIM
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, THRUST_MODELS, FlipperParams, PlantParams

ACTION_MODES: tuple[str, ...] = ("flipper", "wrench")
#: Reward weights: cost per second = pos |e_xy|^2 + psi e_psi^2 + effort |tau_n|^2 + rate |dtau_n|^2.
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {"pos": 1.0, "psi": 0.5, "effort": 0.01, "rate": 0.1}
DEFAULT_INITIAL_POSE: tuple[Any, ...] = ([-0.7, 0.7], [-0.7, 0.7], [-0.5, 0.5])
DEFAULT_TARGET_POSE: tuple[Any, ...] = (0.0, 0.0, 0.0)
POSITION_BOUND = 5.0  # m from the target: leaving it terminates the episode
VELOCITY_BOUND = 20.0  # m/s or rad/s: beyond it the state counts as diverged
DEFAULT_MAX_EPISODE_STEPS = 400  # 20 s at the default 0.05 s control period
# MAX_ABS_VALUE (1e6) also bounds poses (m, rad), duration (s) and reward weights: it keeps every
# observation within float32 and every reward finite.
MAX_SUBSTEPS = 10_000
MIN_CONTROL_PERIOD = 1e-6  # s


def _pose(value: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``[x, y, psi]`` with each entry a number or ``[low, high]`` -> (low (3,), high (3,))."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) != 3:
        raise ValueError(f"{name} must be [x, y, psi] (m, m, rad), each a number or [low, high]; got {value!r}")
    lo, hi = np.empty(3), np.empty(3)
    for j, (comp, v) in enumerate(zip(("x", "y", "psi"), value)):
        if isinstance(v, (Sequence, np.ndarray)) and not isinstance(v, str):
            if len(v) != 2:
                raise ValueError(f"{name}[{j}] ({comp}) as a range must be [low, high], got {v!r}")
            a, b = v
        else:
            a = b = v
        for end in (a, b):
            if (
                isinstance(end, bool)
                or not isinstance(end, (int, float, np.integer, np.floating))
                or not math.isfinite(end)
            ):
                raise ValueError(f"{name}[{j}] ({comp}) must be finite numbers, got {v!r}")
            if abs(end) > MAX_ABS_VALUE:
                raise ValueError(f"{name}[{j}] ({comp}) must be within +-{MAX_ABS_VALUE:g}, got {v!r}")
        if a > b:
            raise ValueError(f"{name}[{j}] ({comp}) range needs low <= high, got {v!r}")
        lo[j], hi[j] = float(a), float(b)
    return lo, hi


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines an episode distribution; built and validated by ``build``."""

    action_mode: str
    thrust_model: str
    disturbances: tuple[dict[str, Any], ...]
    plant: PlantParams
    plant_perturbation: float
    pose_low: np.ndarray  # (2, 3): rows initial pose, target pose
    pose_high: np.ndarray
    duration: float | None  # s; the scenario's own episode length, None = the TimeLimit's
    control_period: float
    substeps: int
    reward_weights: dict[str, float]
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
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; valid: {list(ACTION_MODES)}")
        if thrust_model not in THRUST_MODELS:
            raise ValueError(f"unknown thrust_model {thrust_model!r}; valid: {list(THRUST_MODELS)}")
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
        }
        task.update({k: v for k, v in given.items() if v is not None})
        specs = validate_specs(task.get("disturbances"))
        if task.get("plant") is not None and not isinstance(task["plant"], Mapping):
            raise ValueError(f"plant must be a dict of parameter overrides, got {task['plant']!r}")
        plant_params = PlantParams.from_dict(task.get("plant"))
        pert = task.get("plant_perturbation", 0.0)
        if isinstance(pert, bool) or not isinstance(pert, (int, float)) or not 0.0 <= pert < 1.0:
            raise ValueError(f"plant_perturbation must be a number in [0, 1), got {pert!r}")
        lo0, hi0 = _pose(task.get("initial_pose", DEFAULT_INITIAL_POSE), "initial_pose")
        lo1, hi1 = _pose(task.get("target_pose", DEFAULT_TARGET_POSE), "target_pose")
        dur = task.get("duration")
        if dur is not None and (
            isinstance(dur, bool) or not isinstance(dur, (int, float)) or not 0 < dur <= MAX_ABS_VALUE
        ):
            raise ValueError(f"duration must be a number of seconds in (0, {MAX_ABS_VALUE:g}], got {dur!r}")
        if (
            isinstance(control_period, bool)
            or not isinstance(control_period, (int, float))
            or not MIN_CONTROL_PERIOD <= control_period <= 1
        ):
            raise ValueError(f"control_period must be in [{MIN_CONTROL_PERIOD:g}, 1] s, got {control_period!r}")
        if (
            isinstance(substeps, bool)
            or not isinstance(substeps, (int, np.integer))
            or not 1 <= substeps <= MAX_SUBSTEPS
        ):
            raise ValueError(f"substeps must be an integer in [1, {MAX_SUBSTEPS}], got {substeps!r}")
        if dur is not None and dur < control_period:
            raise ValueError(f"duration must be at least one control period ({control_period} s), got {dur!r}")
        fl = NOMINAL_FLIPPERS
        # Resolve the flapping: at least 20 RK4 substeps per period at the highest frequency.
        if control_period / substeps > 1.0 / (20.0 * fl.freq_max) + 1e-12:
            raise ValueError(
                f"substeps={substeps} does not resolve the flapping: control_period/substeps must be "
                f"<= 1/(20 freq_max) = {1.0 / (20.0 * fl.freq_max):.4g} s"
            )
        weights = dict(DEFAULT_REWARD_WEIGHTS)
        if reward_weights is not None and not isinstance(reward_weights, Mapping):
            raise ValueError(
                f"reward_weights must be a dict of weights {list(DEFAULT_REWARD_WEIGHTS)}, got {reward_weights!r}"
            )
        for k, v in dict(reward_weights or {}).items():
            if k not in DEFAULT_REWARD_WEIGHTS:
                raise ValueError(f"unknown reward weight {k!r}; valid: {list(DEFAULT_REWARD_WEIGHTS)}")
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not (math.isfinite(v) and 0 <= v <= MAX_ABS_VALUE)
            ):
                raise ValueError(f"reward weight {k!r} must be a number in [0, {MAX_ABS_VALUE:g}], got {v!r}")
            weights[k] = float(v)
        return cls(
            action_mode=action_mode,
            thrust_model=thrust_model,
            disturbances=tuple(specs),
            plant=plant_params,
            plant_perturbation=float(pert),
            pose_low=np.stack([lo0, lo1]),
            pose_high=np.stack([hi0, hi1]),
            duration=None if dur is None else float(dur),
            control_period=float(control_period),
            substeps=int(substeps),
            reward_weights=weights,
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
