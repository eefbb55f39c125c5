"""Task configuration: every keyword of ``UBVMS-Station-v0``, ``UBVMS-Track-v0`` and
``UBVMS-Intervention-v0``, validated once.

``TaskConfig.build(**kwargs)`` checks every keyword and raises ValueError naming the bad key or
value; the single env, the vector env and the controllers read the result.
"""

from __future__ import annotations

import difflib
import functools
import inspect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ubvms_gym.io import a_or_an, short
from ubvms_gym.sim import scenarios
from ubvms_gym.sim.flippers import FLIPPER_ACTION_DIM
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, FlipperParams, PlantParams
from ubvms_gym.sim.spec import ACTION_MODES as ACTION_MODES  # re-exported: their home before the models
from ubvms_gym.sim.spec import DEFAULT_INITIAL_POSE as DEFAULT_INITIAL_POSE
from ubvms_gym.sim.spec import DEFAULT_TARGET_POSE as DEFAULT_TARGET_POSE
from ubvms_gym.sim.spec import RewardWeights
from ubvms_gym.tasks import PHASE_BLOCK, STAGE_LAYOUTS, ObsLayout, Task, get_task, keyword_owner
from ubvms_gym.tasks import intervention as intervention_task
from ubvms_gym.tasks import station as station_task
from ubvms_gym.validation import validated

#: Reward weights: cost per second = pos |e_xy|^2 + psi e_psi^2 + effort |tau_n|^2 + rate |dtau_n|^2.
DEFAULT_REWARD_WEIGHTS: dict[str, float] = RewardWeights().model_dump()
POSITION_BOUND = 5.0  # m from the target: leaving it terminates the episode
VELOCITY_BOUND = 20.0  # m/s or rad/s: beyond it the state counts as diverged
DEFAULT_MAX_EPISODE_STEPS = 400  # 20 s at the default 0.05 s control period
#: Longest episode in steps: a duration of 1e6 s at the shortest control period (1e-6 s). It keeps
#: the early-termination charge within float32 (a TimeLimit of 1e40 steps charged -1.56e40).
MAX_EPISODE_STEPS = 10**12
#: Observation size of the station task; the others' is ``TaskConfig.obs_dim`` (``layout``).
STATION_OBS_DIM = station_task.LAYOUT.dim
#: Columns the intervention task adds: q1-q3 (rad), q1'-q3' (rad/s), the reach target q1-q3 (rad).
INTERVENTION_EXTRA = intervention_task.LAYOUT.dim - STATION_OBS_DIM

Bounds3 = tuple[float, float, float]


class UnknownKeywordError(ValueError):
    """An env keyword no task has: a ValueError, as every bad input is. (Not also the TypeError
    Python raised for it before: gymnasium's ``make`` appends every keyword given to a TypeError's
    message.)"""


def _own_keywords_only(task: str, **own: Any) -> Task:
    """The registered task ``task``, after checking that no keyword given (not None) of ``own``
    belongs to another task; ValueError naming the keyword and the task it belongs to."""
    definition = get_task(task)
    for key, value in own.items():
        if value is not None and key not in definition.keywords:
            owner = keyword_owner(key)
            where = f"{owner.env_id} (task {owner.name!r})" if owner is not None else "no task"
            raise ValueError(f"{key} is a keyword of {where}, not of {definition.env_id}")
    return definition


def _bounds(pose: Sequence[Any]) -> tuple[Bounds3, Bounds3]:
    """A validated pose (each entry a number or ``(low, high)``) -> (low (3,), high (3,))."""
    pairs = [v if isinstance(v, tuple) else (v, v) for v in pose]
    return tuple(float(p[0]) for p in pairs), tuple(float(p[1]) for p in pairs)  # type: ignore[return-value]


def _check_start_within_bound(
    definition: Task, start: tuple[Bounds3, Bounds3], target: tuple[Bounds3, Bounds3]
) -> None:
    """ValueError if the pose ranges allow a start farther than ``POSITION_BOUND`` from the target
    (or, for a moving target, an offset farther from the reference): such an episode would end at
    its first step."""
    (lo0, hi0), (lo1, hi1) = start, target
    far = math.hypot(*(max(abs(hi0[k] - lo1[k]), abs(lo0[k] - hi1[k])) for k in (0, 1)))
    if far >= POSITION_BOUND:  # on the bound: the first step's motion may already leave it
        keys = (
            "initial_pose (the offset from the reference) allows"
            if definition.moving_target
            else "initial_pose and target_pose allow"
        )
        raise ValueError(
            f"{keys} a start {far:.4g} m from the target, at or beyond the {POSITION_BOUND:g} m at which "
            "an episode terminates (it would end at its first step)"
        )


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
    task: str = "station"  # a name in ubvms_gym.tasks.TASKS: "station", "track", "intervention", ...
    reference: Any = None  # track: the validated reference (a frozen ``paths`` model); station: None
    lookahead: tuple[int, ...] = ()  # track: steps ahead the observation shows the reference
    manipulator: Any = None  # intervention: the validated ``manipulation.ManipulatorSpec``; else None
    observe_phase: bool = False  # every task: the observation ends with the flippers' phase (``PHASE_BLOCK``)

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
        observe_phase: bool = False,
    ) -> TaskConfig:
        """Validate the env's keywords (``TaskSpec``, or ``TrackSpec`` for ``task="track"``); a
        scenario's keys are defaults that the keywords given here override. Raises ValueError
        naming the bad key or value."""
        definition = _own_keywords_only(task, reference=reference, lookahead=lookahead, manipulator=manipulator)
        spec_task: dict[str, Any] = {}
        if scenario is not None:
            scenario = scenarios.canonical(scenario)
            data = scenarios.load(scenario)
            if data.get("task", "station") != task:
                found = a_or_an(data.get("task", "station"))
                raise ValueError(f"scenario {scenario!r} is {found} scenario, not {a_or_an(task)} one")
            spec_task.update({k: v for k, v in data.items() if k in definition.scenario_keys})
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
        spec = validated(definition.spec, {**spec_task, "substeps": substeps, "observe_phase": observe_phase})
        lo0, hi0 = _bounds(spec.initial_pose)
        # A moving target is the reference's pose, which the kernel adds to a zero target row.
        lo1, hi1 = _bounds(spec.target_pose) if not definition.moving_target else ((0.0,) * 3, (0.0,) * 3)
        _check_start_within_bound(definition, (lo0, hi0), (lo1, hi1))
        own = {k: getattr(spec, k) for k in definition.keywords}
        config = cls(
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
            observe_phase=spec.observe_phase,
            **own,
        )
        _ = config.layout  # checked now, before any array is sized by it
        return config

    @property
    def action_dim(self) -> int:
        return FLIPPER_ACTION_DIM if self.action_mode == "flipper" else 3

    @property
    def definition(self) -> Task:
        """The task's entry in the task table (``ubvms_gym.tasks.TASKS``)."""
        return get_task(self.task)

    @functools.cached_property
    def layout(self) -> ObsLayout:
        """The observation's columns (``ubvms_gym.tasks.ObsLayout``), as many as the task's stage
        set writes (ValueError otherwise: ``Task.check_layout``), then with ``observe_phase`` the
        flippers' phase block (``tasks.PHASE_BLOCK``, 8 columns), whatever the task."""
        definition = self.definition
        layout = definition.check_layout(self, STAGE_LAYOUTS[definition.stages](self))
        return layout.extended(PHASE_BLOCK) if self.observe_phase else layout

    @property
    def obs_dim(self) -> int:
        """Observation size: 15 for the station task; the track task adds the reference's rate and
        acceleration (6) and 3 per look-ahead step; the intervention task the joints q1-q3, their
        rates and the current reach target (9); ``observe_phase`` 8 more, last; see ``layout``."""
        return self.layout.dim

    @classmethod
    def keywords(cls, task: str = "station") -> tuple[str, ...]:
        """The env keywords of ``task`` (``build``'s, less ``task``): the ones every task takes, then
        its own (``Task.keywords``)."""
        definition = get_task(task)
        names = [p for p in inspect.signature(cls.build).parameters if p not in ("cls", "task")]
        if definition.moving_target:  # the reference sets the target
            names.remove("target_pose")
        return tuple(p for p in names if keyword_owner(p) is None or p in definition.keywords)

    @classmethod
    def check_keywords(
        cls, task: str, given: Mapping[str, Any], own: Sequence[str] = (), env_id: str | None = None
    ) -> None:
        """ValueError naming the first keyword of ``given`` that is no keyword of any task, a close
        match and the valid ones, ``own`` (the caller's, e.g. ``num_envs``) first, and the env id
        (``env_id``, else the task's); one of another task is left to ``build``, which names its task."""
        every = inspect.signature(cls.build).parameters
        for key in given:
            if key not in every or key == "task":
                valid = [*own, *cls.keywords(task)]
                close = difflib.get_close_matches(str(key), valid, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ";"
                where = env_id or get_task(task).env_id
                raise UnknownKeywordError(f"unknown keyword {short(key)} of {where}{hint} valid: {valid}")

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
