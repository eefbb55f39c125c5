"""Task configuration: every keyword of ``UBVMS-Station-v0``, ``UBVMS-Track-v0`` and
``UBVMS-Intervention-v0``, validated once.

``TaskConfig.build(**kwargs)`` checks every keyword and raises ValueError naming the bad key or
value; the single env, the vector env and the controllers read the result.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ubvms_gym.io import a_or_an
from ubvms_gym.sim import scenarios
from ubvms_gym.sim.flippers import FLIPPER_ACTION_DIM
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, FlipperParams, PlantParams
from ubvms_gym.sim.spec import ACTION_MODES as ACTION_MODES  # re-exported: their home before the models
from ubvms_gym.sim.spec import DEFAULT_INITIAL_POSE as DEFAULT_INITIAL_POSE
from ubvms_gym.sim.spec import DEFAULT_TARGET_POSE as DEFAULT_TARGET_POSE
from ubvms_gym.sim.spec import TASK_SCENARIO_KEYS, TASKS, InterventionSpec, RewardWeights, TaskSpec, TrackSpec
from ubvms_gym.validation import validated

#: Reward weights: cost per second = pos |e_xy|^2 + psi e_psi^2 + effort |tau_n|^2 + rate |dtau_n|^2.
DEFAULT_REWARD_WEIGHTS: dict[str, float] = RewardWeights().model_dump()
POSITION_BOUND = 5.0  # m from the target: leaving it terminates the episode
VELOCITY_BOUND = 20.0  # m/s or rad/s: beyond it the state counts as diverged
DEFAULT_MAX_EPISODE_STEPS = 400  # 20 s at the default 0.05 s control period
#: Longest episode in steps: a duration of 1e6 s at the shortest control period (1e-6 s). It keeps
#: the early-termination charge within float32 (a TimeLimit of 1e40 steps charged -1.56e40).
MAX_EPISODE_STEPS = 10**12
#: Observation size of the station task; the track task's is ``TaskConfig.obs_dim``.
STATION_OBS_DIM = 15
#: Columns the intervention task adds: q1-q3 (rad), q1'-q3' (rad/s), the reach target q1-q3 (rad).
INTERVENTION_EXTRA = 9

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
    task: str = "station"  # one of spec.TASKS: "station", "track" or "intervention"
    reference: Any = None  # track: the validated reference (a frozen ``paths`` model); station: None
    lookahead: tuple[int, ...] = ()  # track: steps ahead the observation shows the reference
    manipulator: Any = None  # intervention: the validated ``manipulation.ManipulatorSpec``; else None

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
        task: str = "station",
        reference: Mapping[str, Any] | None = None,
        lookahead: Sequence[int] | None = None,
        manipulator: Mapping[str, Any] | None = None,
    ) -> TaskConfig:
        """Validate the env's keywords (``TaskSpec``, or ``TrackSpec`` for ``task="track"``); a
        scenario's keys are defaults that the keywords given here override. Raises ValueError
        naming the bad key or value."""
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; valid: {list(TASKS)}")
        if task == "station" and (reference is not None or lookahead is not None):
            name = "reference" if reference is not None else "lookahead"
            raise ValueError(f"{name} is a keyword of UBVMS-Track-v0 (task 'track'), not of UBVMS-Station-v0")
        if task != "intervention" and manipulator is not None:
            raise ValueError(
                f"manipulator is a keyword of UBVMS-Intervention-v0 (task 'intervention'), not of {task!r}"
            )
        if task == "intervention" and (reference is not None or lookahead is not None):
            name = "reference" if reference is not None else "lookahead"
            raise ValueError(f"{name} is a keyword of UBVMS-Track-v0 (task 'track'), not of UBVMS-Intervention-v0")
        spec_task: dict[str, Any] = {}
        if scenario is not None:
            scenario = scenarios.canonical(scenario)
            data = scenarios.load(scenario)
            if data.get("task", "station") != task:
                found = a_or_an(data.get("task", "station"))
                raise ValueError(f"scenario {scenario!r} is {found} scenario, not {a_or_an(task)} one")
            spec_task.update({k: v for k, v in data.items() if k in TASK_SCENARIO_KEYS[task]})
        given = {
            "disturbances": disturbances,
            "plant": plant,
            "plant_perturbation": plant_perturbation,
            "initial_pose": initial_pose,
            "target_pose": target_pose,
            "duration": duration,
            "reward_weights": reward_weights,
            "reference": reference,
            "lookahead": lookahead,
            "manipulator": manipulator,
        }
        spec_task.update({k: v for k, v in given.items() if v is not None})
        spec_task.update(action_mode=action_mode, thrust_model=thrust_model, control_period=control_period)
        model = {"station": TaskSpec, "track": TrackSpec, "intervention": InterventionSpec}[task]
        spec = validated(model, {**spec_task, "substeps": substeps})
        lo0, hi0 = _bounds(spec.initial_pose)
        lo1, hi1 = _bounds(spec.target_pose) if task != "track" else ((0.0,) * 3, (0.0,) * 3)
        track = {"reference": spec.reference, "lookahead": spec.lookahead} if task == "track" else {}
        if task == "intervention":
            track = {"manipulator": spec.manipulator}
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
            task=task,
            **track,
        )

    @property
    def action_dim(self) -> int:
        return FLIPPER_ACTION_DIM if self.action_mode == "flipper" else 3

    @property
    def obs_dim(self) -> int:
        """Observation size: 15 for the station task; the track task adds the reference's rate and
        acceleration (6) and 3 per look-ahead step; the intervention task the joints q1-q3, their
        rates and the current reach target (9)."""
        if self.task == "intervention":
            return STATION_OBS_DIM + INTERVENTION_EXTRA
        return STATION_OBS_DIM if self.task == "station" else STATION_OBS_DIM + 6 + 3 * len(self.lookahead)

    def horizon_steps(self, max_episode_steps: int | None) -> int:
        """Episode length in control steps: the scenario's duration, else the time limit; a time
        limit beyond ``MAX_EPISODE_STEPS`` raises ValueError naming it and the bound."""
        if max_episode_steps is not None and not 1 <= max_episode_steps <= MAX_EPISODE_STEPS:
            raise ValueError(
                f"max_episode_steps must be an integer in [1, {MAX_EPISODE_STEPS:.0e}], got {max_episode_steps!r}"
            )
        if self.duration is not None:
            n = max(1, int(round(self.duration / self.control_period)))  # validated >= one period
            return n if max_episode_steps is None else min(n, max_episode_steps)
        return DEFAULT_MAX_EPISODE_STEPS if max_episode_steps is None else int(max_episode_steps)
