"""Named scenarios: YAML presets of the env's task keywords, shipped in ``ubvms_gym/sim/scenarios/``.

A scenario file holds ``description``, ``suite`` (``train``, ``test`` or ``paper``) and any of the
task keywords in ``SCENARIO_KEYS``. Passing ``scenario=NAME`` to the env uses them as defaults;
keywords given explicitly to the env take precedence.
"""

from __future__ import annotations

import warnings
from functools import cache
from pathlib import Path
from typing import Any

import yaml

SCENARIO_DIR = Path(__file__).parent / "scenarios"
#: Task keywords a scenario may set (the env's keyword arguments of the same names).
SCENARIO_KEYS: tuple[str, ...] = (
    "disturbances",
    "initial_pose",
    "target_pose",
    "duration",
    "plant",
    "plant_perturbation",
)
SUITES: tuple[str, ...] = ("train", "test", "paper")
_META_KEYS = ("description", "suite")
#: Names before 0.2 ("seed" meant the source paper, and also RNG seeds): old -> new, with a warning.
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
    """Check a scenario mapping; errors name ``where`` (the file), the key and the reason."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: a scenario must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(SCENARIO_KEYS) - set(_META_KEYS), key=str)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {sorted(SCENARIO_KEYS + _META_KEYS)}")
    for key in _META_KEYS:
        if key not in data:
            raise ValueError(f"{where}: missing required key {key!r}")
    if data["suite"] not in SUITES:
        raise ValueError(f"{where}: suite {data['suite']!r} is not one of {list(SUITES)}")
    if not isinstance(data["description"], str):
        raise ValueError(f"{where}: description must be a string")
    # The task keywords are checked here too, so that their errors name the file.
    from ubvms_gym.sim import TaskConfig  # deferred: core imports this module

    try:
        TaskConfig.build(**{k: data[k] for k in SCENARIO_KEYS if k in data})
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from exc
    return data


@cache
def _load_cached(name: str) -> dict[str, Any]:
    path = SCENARIO_DIR / f"{name}.yaml"
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from exc
    return validate_scenario(data, str(path))


def load(name: str) -> dict[str, Any]:
    """The scenario ``name`` as a dict (a fresh copy). Unknown names raise ValueError listing the valid."""
    name = canonical(name)
    if not isinstance(name, str) or name not in available():
        raise ValueError(f"unknown scenario {name!r}; valid: {available()}")
    return yaml.safe_load(yaml.safe_dump(_load_cached(name)))


def suite(name: str) -> list[str]:
    """Scenario names of a suite (``train``, ``test`` or ``paper``)."""
    name = canonical(name)
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; valid: {list(SUITES)}")
    return [s for s in available() if _load_cached(s)["suite"] == name]
