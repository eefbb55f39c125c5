"""Named scenarios: YAML presets of the env's task keywords, shipped in ``ubvms_gym/sim/scenarios/``.

A scenario file holds ``description``, ``suite`` (one of ``SUITES``), ``task`` (``station``, the
default, ``track`` or ``intervention``) and any of the task keywords in ``SCENARIO_KEYS`` (a track
scenario also its ``reference``, an intervention scenario its ``manipulator``). Passing ``scenario=NAME`` to the env uses them as defaults;
keywords given explicitly to the env take precedence. The old names of ``RENAMED`` are removed in 0.3.
"""

from __future__ import annotations

import copy
import warnings
from functools import cache
from pathlib import Path
from typing import Any

from ubvms_gym.io import read_yaml
from ubvms_gym.sim.spec import SCENARIO_KEYS, SUITES, ScenarioFile
from ubvms_gym.tasks import DEFAULT_TASK, get_task, keyword_owner
from ubvms_gym.validation import validated

__all__ = ["RENAMED", "SCENARIO_DIR", "SCENARIO_KEYS", "SUITES", "available", "canonical", "load", "suite"]

SCENARIO_DIR = Path(__file__).parent / "scenarios"
#: The first names ("seed" meant the source paper, and also RNG seeds): old -> new, with a
#: DeprecationWarning; removed in 0.3.
RENAMED: dict[str, str] = {"seed_s1": "paper_s1", "seed_s2": "paper_s2", "seed": "paper"}


def canonical(name: str) -> str:
    """``name``, or its new name (with a DeprecationWarning) if it is one of ``RENAMED``."""
    if isinstance(name, str) and name in RENAMED:
        warnings.warn(
            f"{name!r} is now called {RENAMED[name]!r}; the old name will be removed", DeprecationWarning, stacklevel=3
        )
        return RENAMED[name]
    return name


def available() -> list[str]:
    """Names of the shipped scenarios, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def validate_scenario(data: Any, where: str) -> dict[str, Any]:
    """Check a scenario mapping (``ScenarioFile``; then the keys its task needs and the other tasks'
    keys it may not set; then its task keys, ``Task.scenario_keys``, as the task's model,
    ``Task.spec``, with the other keywords at their defaults); errors name ``where`` (the file),
    the key and the reason."""
    validated(ScenarioFile, data, where, what="a scenario")
    task = get_task(data.get("task", DEFAULT_TASK))
    for key in task.scenario_requires:
        if data.get(key) is None:
            raise ValueError(f"{where}: a scenario of the {task.name} task needs {key!r}")
    for key in data:
        owner = keyword_owner(key)
        if owner is not None and key not in task.scenario_keys:
            raise ValueError(
                f"{where}: a scenario of the {task.name} task takes no {key!r} (the {owner.name} task's key)"
            )
    validated(task.spec, {k: v for k, v in data.items() if k in task.scenario_keys}, where)
    return data


@cache
def _load_cached(name: str) -> dict[str, Any]:
    path = SCENARIO_DIR / f"{name}.yaml"
    return validate_scenario(read_yaml(path), str(path))


def load(name: str) -> dict[str, Any]:
    """The scenario ``name`` as a dict (a fresh copy). Unknown names raise ValueError listing the valid."""
    name = canonical(name)
    if not isinstance(name, str) or name not in available():
        raise ValueError(f"unknown scenario {name!r}; valid: {available()}")
    return copy.deepcopy(_load_cached(name))


def suite(name: str) -> list[str]:
    """Scenario names of a suite (one of ``SUITES``: ``train``, ``test``, ``paper``, ...)."""
    name = canonical(name)
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; valid: {list(SUITES)}")
    return [s for s in available() if _load_cached(s)["suite"] == name]
