"""The models of the env's keywords and of a scenario file (pydantic; see ``ubvms_gym.validation``).

``TaskSpec`` holds every keyword of ``UBVMS-Station-v0`` but ``scenario`` (which ``TaskConfig.build``
resolves first), ``TrackSpec`` those of ``UBVMS-Track-v0``; ``ScenarioFile`` the keys of a scenario
YAML. Both ``task.py`` and ``scenarios.py`` import this module, neither imports the other's models.
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field, field_validator, model_validator
from typing_extensions import Self

from ubvms_gym.sim.disturbances import MAX_ABS_VALUE, Specs, Value, parse_specs
from ubvms_gym.sim.manipulation import ManipulatorSpec
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, NOMINAL_PLANT, THRUST_MODELS, PlantParams
from ubvms_gym.sim.paths import ReferenceSpec, parse_reference
from ubvms_gym.validation import Integer, Model, Number, Ordered, StrictBool

ACTION_MODES: tuple[str, ...] = ("flipper", "wrench")
#: Their codes in the kernel (``cfg[C_MODE]``).
FLIPPER, WRENCH = (ACTION_MODES.index(m) for m in ("flipper", "wrench"))
#: The tasks: ``station`` (``UBVMS-Station-v0``, a fixed target), ``track`` (``UBVMS-Track-v0``) and
#: ``intervention`` (``UBVMS-Intervention-v0``: station keeping while the arm reaches).
TASKS: tuple[str, ...] = ("station", "track", "intervention")
SUITES: tuple[str, ...] = (
    "train", "test", "paper", "train_wide", "track_train", "track_test", "intervention_train", "intervention_test",
)  # fmt: skip
MAX_SUBSTEPS = 10_000
MIN_CONTROL_PERIOD = 1e-6  # s
DEFAULT_INITIAL_POSE: tuple[tuple[float, float] | float, ...] = ((-0.7, 0.7), (-0.7, 0.7), (-0.5, 0.5))
DEFAULT_TARGET_POSE: tuple[tuple[float, float] | float, ...] = (0.0, 0.0, 0.0)
#: The track task's default reference: the 2 m circle at 0.2 m/s, heading along the path.
DEFAULT_REFERENCE: dict[str, object] = {"type": "circle", "radius": 2.0, "speed": 0.2}
#: The track task's default start: offset (x, y m, psi rad, earth frame) from the reference's pose at t = 0.
DEFAULT_TRACK_OFFSET: tuple[tuple[float, float] | float, ...] = ((-0.2, 0.2), (-0.2, 0.2), (-0.2, 0.2))
#: Look-ahead of the track observation: the reference this many control steps ahead.
DEFAULT_LOOKAHEAD: tuple[int, ...] = (5, 10, 20)
MAX_LOOKAHEAD, MAX_LOOKAHEAD_STEPS = 8, 10_000

#: ``[x, y, psi]`` (m, m, rad), each a number or ``[low, high]`` drawn per episode.
Pose = Annotated[
    tuple[Value, Value, Value],
    Ordered,
    Field(
        description="[x, y, psi] (m, m, rad), each a number or [low, high]",
        json_schema_extra={"labels": ["x", "y", "psi"]},
    ),
]
# MAX_ABS_VALUE (1e6) also bounds poses (m, rad), duration (s) and reward weights: it keeps every
# observation within float32 and every reward finite.
_Weight = Annotated[Number, Field(ge=0.0, le=MAX_ABS_VALUE, description=f"a number in [0, {MAX_ABS_VALUE:g}]")]


class RewardWeights(Model):
    """Cost per second = pos |e_xy|^2 + psi e_psi^2 + effort |tau_n|^2 + rate |dtau_n|^2."""

    pos: _Weight = 1.0
    psi: _Weight = 0.5
    effort: _Weight = 0.01
    rate: _Weight = 0.1
    unknown_keys: ClassVar[str] = "unknown reward weight {names}; valid: {valid}"
    key_label: ClassVar[str] = "reward weight"


class ScenarioKeys(Model):
    """The task keywords a scenario file may set (``None``: not set)."""

    disturbances: Annotated[Specs, Field(description="a list of disturbance specs (dicts)")] | None = None
    initial_pose: Pose | None = None
    target_pose: Pose | None = None
    duration: (
        Annotated[Number, Field(gt=0.0, le=MAX_ABS_VALUE, description=f"a number of seconds in (0, {MAX_ABS_VALUE:g}]")]
        | None
    ) = None
    plant: Annotated[PlantParams, Field(description="a dict of parameter overrides")] | None = None
    plant_perturbation: Annotated[Number, Field(ge=0.0, lt=1.0, description="a number in [0, 1)")] | None = None


class ScenarioFile(ScenarioKeys):
    """A scenario YAML: ``description``, ``suite``, ``task`` and any of the task keywords (a track
    scenario also its ``reference``, an intervention scenario its ``manipulator``)."""

    description: str
    suite: str
    task: Literal[TASKS] = "station"  # type: ignore[valid-type]
    reference: ReferenceSpec | None = None
    manipulator: Annotated[ManipulatorSpec, Field(description="a dict of the arm task's keys")] | None = None
    # Which of a task's own keys a scenario of it needs or may not set: ``scenarios.validate_scenario``
    # (from the task table, which imports this module).

    @field_validator("suite")
    @classmethod
    def _known_suite(cls, value: str) -> str:
        if value not in SUITES:
            raise ValueError(f"{value!r} is not one of {list(SUITES)}")
        return value


class TaskSpec(ScenarioKeys):
    """Every keyword of ``UBVMS-Station-v0`` but ``scenario``, validated, defaults filled."""

    action_mode: Literal[ACTION_MODES] = "flipper"  # type: ignore[valid-type]
    thrust_model: Literal[THRUST_MODELS] = "fal"  # type: ignore[valid-type]
    # None (the default): a current of random direction and speed up to about 0.3 m/s.
    disturbances: Annotated[Specs, Field(description="a list of disturbance specs (dicts)")] = Field(
        default_factory=lambda: parse_specs(None)
    )
    initial_pose: Pose = DEFAULT_INITIAL_POSE  # type: ignore[assignment]
    target_pose: Pose = DEFAULT_TARGET_POSE  # type: ignore[assignment]
    plant: Annotated[PlantParams, Field(description="a dict of parameter overrides")] = NOMINAL_PLANT
    plant_perturbation: Annotated[Number, Field(ge=0.0, lt=1.0, description="a number in [0, 1)")] = 0.0
    reward_weights: Annotated[
        RewardWeights, Field(description="a dict of weights ['pos', 'psi', 'effort', 'rate']")
    ] = RewardWeights()
    control_period: Annotated[
        Number, Field(ge=MIN_CONTROL_PERIOD, le=1.0, description=f"in [{MIN_CONTROL_PERIOD:g}, 1] s")
    ] = 0.05
    substeps: Annotated[Integer, Field(ge=1, le=MAX_SUBSTEPS, description=f"an integer in [1, {MAX_SUBSTEPS}]")] = 5
    #: Append the flippers' flapping phase, sin and cos of ``Phi_i + phi_i`` (8 columns, ``tasks.PHASE_BLOCK``).
    observe_phase: Annotated[StrictBool, Field(description="true or false")] = False

    @model_validator(mode="after")
    def _periods(self) -> Self:
        if self.duration is not None and self.duration < self.control_period:
            raise ValueError(
                f"duration must be at least one control period ({self.control_period} s), got {self.duration!r}"
            )
        # Resolve the flapping: at least 20 RK4 substeps per period at the highest frequency.
        h_max = 1.0 / (20.0 * NOMINAL_FLIPPERS.freq_max)
        if self.control_period / self.substeps > h_max + 1e-12:
            raise ValueError(
                f"substeps={self.substeps} does not resolve the flapping: control_period/substeps must be "
                f"<= 1/(20 freq_max) = {h_max:.4g} s"
            )
        return self


_LookaheadStep = Annotated[
    Integer, Field(ge=1, le=MAX_LOOKAHEAD_STEPS, description=f"an integer in [1, {MAX_LOOKAHEAD_STEPS}] (steps)")
]


class TrackSpec(TaskSpec):
    """Every keyword of ``UBVMS-Track-v0`` but ``scenario``: the station's, with ``target_pose``
    replaced by ``reference`` (``ubvms_gym.sim.paths``) and ``initial_pose`` an offset from the
    reference's pose at t = 0 (earth frame), plus ``lookahead`` (steps ahead the observation shows)."""

    reference: ReferenceSpec = Field(default_factory=lambda: parse_reference(DEFAULT_REFERENCE))
    initial_pose: Pose = DEFAULT_TRACK_OFFSET  # type: ignore[assignment]
    lookahead: Annotated[
        tuple[_LookaheadStep, ...],
        Ordered,
        Field(max_length=MAX_LOOKAHEAD, description=f"a list of at most {MAX_LOOKAHEAD} step counts"),
    ] = DEFAULT_LOOKAHEAD

    @model_validator(mode="before")
    @classmethod
    def _no_target(cls, data: object) -> object:
        if isinstance(data, dict) and data.get("target_pose") is not None:
            raise ValueError("target_pose is not a keyword of UBVMS-Track-v0: the reference sets the target")
        return data


class InterventionSpec(TaskSpec):
    """Every keyword of ``UBVMS-Intervention-v0`` but ``scenario``: the station's plus ``manipulator``
    (``ubvms_gym.sim.manipulation``), whose reach and pause can each not be shorter than a control
    period (the kernel sees at most one reach start per step)."""

    manipulator: Annotated[ManipulatorSpec, Field(description="a dict of the arm task's keys")] = ManipulatorSpec()

    @model_validator(mode="after")
    def _one_start_per_step(self) -> Self:
        m = self.manipulator
        for name in ("duration", "pause"):
            value = getattr(m, name)
            low = value[0] if isinstance(value, tuple) else value
            if low < self.control_period:
                raise ValueError(
                    f"manipulator.{name} must be at least one control period ({self.control_period} s), got {value!r}"
                )
        return self


#: Scenario keys, in the order of ``ScenarioKeys``.
SCENARIO_KEYS: tuple[str, ...] = tuple(ScenarioKeys.model_fields)
#: The task keywords a scenario of each task may set: ``SCENARIO_KEYS`` and the task's own key.
TASK_SCENARIO_KEYS: dict[str, tuple[str, ...]] = {
    "station": SCENARIO_KEYS,
    "track": (*SCENARIO_KEYS, "reference"),
    "intervention": (*SCENARIO_KEYS, "manipulator"),
}
#: The model of each task's keywords.
TASK_SPECS: dict[str, type[TaskSpec]] = {"station": TaskSpec, "track": TrackSpec, "intervention": InterventionSpec}
