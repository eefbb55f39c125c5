"""What a task is (``Task``), its observation's columns (``ObsLayout``) and the table of tasks.

The table, ``TASKS``, is what registration, the envs, the vector envs, the SB3 adapter, rollout,
render, the leaderboard and training read. A task names the kernel stage set it runs (``stages``:
the station's, the track's reference or the intervention's arm); a new task of an existing stage
set is one file that calls ``register_task`` (``tests/test_fourth_task.py`` adds one).
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import AfterValidator, Field
from pydantic_core import PydanticCustomError

_NAME = re.compile(r"[a-z][a-z0-9_]{0,39}")
_TITLE = re.compile(r"[A-Z][A-Za-z0-9]{0,39}")
#: The keywords a task may own (``TaskConfig``'s fields beyond the shared ones).
OWN_KEYWORDS: tuple[str, ...] = ("reference", "lookahead", "manipulator")
#: The ``Simulation`` arrays a task's info may read, one row per env (``kernel.StepOutput``'s).
INFO_ARRAYS: tuple[str, ...] = ("info_err", "info_d", "info_tau", "info_f", "info_p", "info_arm", "info_com")
#: Those each stage set writes (the arm's two only with an arm).
STAGE_INFO_ARRAYS: dict[str, tuple[str, ...]] = {
    "station": INFO_ARRAYS[:5], "track": INFO_ARRAYS[:5], "intervention": INFO_ARRAYS,
}  # fmt: skip
#: The own keywords each stage set reads: the track's reference and look-ahead, the arm's schedule.
STAGE_KEYWORDS: dict[str, tuple[str, ...]] = {
    "station": (), "track": ("reference", "lookahead"), "intervention": ("manipulator",),
}  # fmt: skip
#: A task's own info key: a lower-case name (a leading ``_`` would be a vector env's mask of a key).
_INFO_KEY = re.compile(r"[a-z][a-z0-9_]{0,39}")
#: The keys a vector env adds to the info in same-step autoreset.
VECTOR_INFO_KEYS: tuple[str, ...] = ("final_obs", "final_info")
#: The info keys every task reports (the single and vector envs' ``_info``); a task's own are others.
SHARED_INFO_KEYS: tuple[str, ...] = (
    "pose_error", "disturbance", "wrench", "flipper_params", "flipper_forces", "flipper_power", "time", "diverged",
)  # fmt: skip

#: The block ``observe_phase=True`` appends to every task's observation (``TaskConfig.layout``):
#: ``phase_sin<i>``, ``phase_cos<i>`` = sin, cos of flipper i's flapping phase ``Phi_i + phi_i``
#: (carrier plus offset reached, rad) at the observation's time, flippers i = 0..3 (FR, FL, RL, RR).
PHASE_BLOCK: tuple[str, tuple[str, ...]] = (
    "flipper_phase",
    tuple(f"phase_{f}{i}" for i in range(4) for f in ("sin", "cos")),
)

#: The kernel's stage sets, in the order of its build codes (``kernel.STATION``, ``TRACK``,
#: ``INTERVENTION``): what the kernel computes beyond the vehicle, not which task runs it.
STAGE_SETS: tuple[str, ...] = ("station", "track", "intervention")


@dataclass(frozen=True)
class ObsLayout:
    """A task's observation: named blocks of named columns, in order (float32, one row per env).

    ``blocks`` is ``((block, (column, ...)), ...)``; ``slice(block)`` gives its columns,
    ``column(name)`` one column's index. The only source of column numbers.
    """

    blocks: tuple[tuple[str, tuple[str, ...]], ...]

    @property
    def names(self) -> tuple[str, ...]:
        """Every column's name, in order."""
        return tuple(name for _, names in self.blocks for name in names)

    @property
    def dim(self) -> int:
        """Number of columns."""
        return sum(len(names) for _, names in self.blocks)

    def slice(self, block: str) -> slice:
        """The columns of ``block``; KeyError naming the valid blocks otherwise."""
        start = 0
        for name, names in self.blocks:
            if name == block:
                return slice(start, start + len(names))
            start += len(names)
        raise KeyError(f"no block {block!r} in this layout; valid: {[b for b, _ in self.blocks]}")

    def start(self, block: str) -> int:
        """The first column of ``block``."""
        return int(self.slice(block).start)

    def column(self, name: str) -> int:
        """The index of the column ``name``; KeyError otherwise."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no column {name!r} in this layout") from None

    def extended(self, *blocks: tuple[str, tuple[str, ...]]) -> ObsLayout:
        """This layout with ``blocks`` appended."""
        return ObsLayout((*self.blocks, *blocks))


@dataclass(frozen=True)
class Task:
    """One task: its env ids, keyword model, kernel stage set, observation, info, suites and metrics.

    Attributes:
        name: ``TaskConfig.task`` (e.g. ``"track"``).
        title: the env id's word: ``UBVMS-<title>-v0``.
        entry_point: ``module:Class`` of its single env (gymnasium's ``register``).
        vector_entry_point: ``module:Class`` of its native vector env.
        spec: the pydantic model of its keywords (a ``spec.TaskSpec``).
        stages: the kernel stage set it runs, one of ``STAGE_SETS``.
        layout: its observation's ``ObsLayout`` for a validated ``TaskConfig``.
        keywords: its keywords beyond the station's (another task's refuse them, naming this one).
        scenario_keys: the keywords a scenario file of this task may set.
        scenario_requires: those of them it must set.
        moving_target: the target is a reference's pose (the track's), not ``target_pose``.
        info: ``(info key, Simulation array)`` pairs beyond the station's info, one row per env.
        train_suite, test_suite: its scenario suites (None: it has none).
        metrics: the name of its metric table in ``ubvms_gym.eval.metrics`` (e.g. ``"METRICS"``).
        headline: the metrics its leaderboard shows first.
    """

    name: str
    title: str
    entry_point: str
    vector_entry_point: str
    spec: type
    stages: str
    layout: Callable[[Any], ObsLayout]
    keywords: tuple[str, ...] = ()
    scenario_keys: tuple[str, ...] = ()
    scenario_requires: tuple[str, ...] = ()
    moving_target: bool = False
    info: tuple[tuple[str, str], ...] = ()
    train_suite: str | None = None
    test_suite: str | None = None
    metrics: str = "METRICS"
    headline: tuple[str, ...] = ("return", "iae", "rms_psi", "chattering", "failure")

    def __post_init__(self) -> None:
        """Each field checked when the task is made; ValueError naming the task and the field."""
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise ValueError(f"a task's name must match {_NAME.pattern} (lower case, digits, _), got {self.name!r}")
        where = f"task {self.name!r}"
        if not isinstance(self.title, str) or not _TITLE.fullmatch(self.title):
            # A hyphen would let the id spell another id (``Station-paper_s1``: a scenario's).
            raise ValueError(f"{where}: title must match {_TITLE.pattern} (letters and digits), got {self.title!r}")
        if self.title.endswith("Residual"):  # UBVMS-<task>Residual-v0 are the agents' residual ids
            raise ValueError(f"{where}: a title may not end in 'Residual' (the residual ids'), got {self.title!r}")
        if self.stages not in STAGE_SETS:
            raise ValueError(f"{where}: unknown stage set {self.stages!r}; valid: {list(STAGE_SETS)}")
        if not callable(self.layout):
            raise ValueError(
                f"{where}: layout must be a function of the TaskConfig giving an ObsLayout, got {self.layout!r}"
            )
        for entry in (self.entry_point, self.vector_entry_point):
            if not isinstance(entry, str) or entry.count(":") != 1:
                raise ValueError(f"{where}: an entry point must be 'module:Class', got {entry!r}")
        missing = [k for k in self.scenario_requires if k not in self.scenario_keys]
        if missing:
            raise ValueError(f"{where}: scenario_requires {missing} are not among its scenario_keys")
        fields = getattr(self.spec, "model_fields", None)
        if not isinstance(fields, dict):
            raise ValueError(f"{where}: spec must be a pydantic model of the keywords, got {self.spec!r}")
        for key in self.keywords:
            if key not in OWN_KEYWORDS or key not in fields:
                raise ValueError(
                    f"{where}: keyword {key!r} must be one of a task's own keywords {list(OWN_KEYWORDS)} and a "
                    "field of its spec (the others every task shares)"
                )
        # The stage set reads exactly these keywords' values (a reference, an arm), and no other.
        needed = STAGE_KEYWORDS[self.stages]
        if set(self.keywords) != set(needed):
            raise ValueError(
                f"{where}: the stage set {self.stages!r} needs the own keywords {list(needed)} (fields of its "
                f"spec), got {list(self.keywords)}"
            )
        self._check_info(where)

    def _check_info(self, where: str) -> None:
        """Each own info key is new (not one every task reports) and reads an array its stage set writes."""
        written = STAGE_INFO_ARRAYS[self.stages]
        keys = [key for key, _ in self.info]
        for key, array in self.info:
            if key in SHARED_INFO_KEYS:
                raise ValueError(f"{where}: info {key!r} is a key every task reports; give it another name")
            if not isinstance(key, str) or not _INFO_KEY.fullmatch(key) or key in VECTOR_INFO_KEYS:
                # ``_K`` is a vector env's mask of K; final_obs/final_info its same-step autoreset's.
                raise ValueError(
                    f"{where}: info key {key!r} must match {_INFO_KEY.pattern} and not be one of {list(VECTOR_INFO_KEYS)}"
                )
            if keys.count(key) > 1:
                raise ValueError(f"{where}: info key {key!r} is given {keys.count(key)} times")
            if array not in written:
                raise ValueError(
                    f"{where}: info {key!r} reads {array!r}, not one the stage set {self.stages!r} writes: "
                    f"{list(written)}"
                )

    @property
    def env_id(self) -> str:
        """Its base env id, ``UBVMS-<title>-v0``."""
        return f"UBVMS-{self.title}-v0"

    @property
    def id_prefix(self) -> str:
        """The prefix of its ids (a scenario's is ``<prefix>-<scenario>-v0``)."""
        return f"UBVMS-{self.title}"

    def metric_table(self) -> Mapping[str, tuple[Callable[..., float], str, str]]:
        """Its metrics: ``{name: (function of a Trajectory, unit, description)}``; ValueError naming
        the tables for a name that is none."""
        # Read when asked: ubvms_gym.eval imports the envs, which import this table.
        module = importlib.import_module("ubvms_gym.eval.metrics")
        table = getattr(module, self.metrics, None) if self.metrics.endswith("METRICS") else None
        if not isinstance(table, dict):
            valid = sorted(n for n in vars(module) if n.endswith("METRICS"))
            raise ValueError(
                f"task {self.name!r}: metrics {self.metrics!r} is no table of ubvms_gym.eval.metrics; valid: {valid}"
            )
        return table

    def check_layout(self, config: Any, written: ObsLayout) -> ObsLayout:
        """Its layout for ``config``, which must name the columns its stage set's kernel writes
        (``written``, the stage set's own layout), in order; ValueError otherwise (a narrower layout
        let the kernel write past the observation array, a wider one handed out columns nobody
        writes, another order names columns wrongly)."""
        layout = self.layout(config)
        if not isinstance(layout, ObsLayout) or layout.dim != written.dim:
            got = f"{layout.dim} columns" if isinstance(layout, ObsLayout) else repr(layout)
            raise ValueError(
                f"task {self.name!r}: its layout has {got}, but its stage set {self.stages!r} writes {written.dim}"
            )
        wrong = [(k, a, b) for k, (a, b) in enumerate(zip(layout.names, written.names)) if a != b]
        if wrong:
            k, a, b = wrong[0]
            raise ValueError(f"task {self.name!r}: its layout names column {k} {a!r}; its stage set writes {b!r} there")
        return layout


#: Every task by name, in registration order; ``register_task`` adds one.
TASKS: dict[str, Task] = {}
#: The task of an env, card or result set that names none (all of them did before the track task).
DEFAULT_TASK = "station"


def is_default(name: str | None) -> bool:
    """Whether ``name`` is the default task (None counts as it): its cards and result sets omit it."""
    return name is None or name == DEFAULT_TASK


def register_task(task: Task) -> Task:
    """Add ``task`` to ``TASKS`` (again with the same definition: a no-op); ValueError if another
    task holds its name or title. Registering its env ids is ``envs.registration.register_task_envs``."""
    held = TASKS.get(task.name)
    if held is not None and held != task:
        raise ValueError(f"a different task is registered as {task.name!r}")
    if any(t.title == task.title and t.name != task.name for t in TASKS.values()):
        raise ValueError(f"another task has the title {task.title!r} (its env id {task.env_id})")
    TASKS[task.name] = task
    return task


def get_task(name: str) -> Task:
    """The registered task ``name``; ValueError naming the valid ones otherwise."""
    try:
        return TASKS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown task {name!r}; valid: {list(TASKS)}") from None


def _registered(name: str) -> str:
    """``name`` if it is a registered task's (``TaskName``); else the error a ``Literal`` of the
    registered names would give (``ubvms_gym.validation`` words it as "unknown task ...; valid: [...]")."""
    if name not in TASKS:
        names = [repr(t) for t in TASKS]
        expected = ", ".join(names[:-1]) + f" or {names[-1]}" if len(names) > 1 else names[0]
        raise PydanticCustomError("literal_error", "Input should be {expected}", {"expected": expected})
    return name


#: A registered task's name, as a pydantic field (checked when validated, so a task registered
#: after import counts).
TaskName = Annotated[str, AfterValidator(_registered), Field(description="a registered task's name")]


def keyword_owner(keyword: str) -> Task | None:
    """The first registered task whose own keyword ``keyword`` is, or None (a station keyword)."""
    return next((t for t in TASKS.values() if keyword in t.keywords), None)
