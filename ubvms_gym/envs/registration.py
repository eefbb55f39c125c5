"""The env ids ``import ubvms_gym`` registers: ``UBVMS-Station-v0`` and one per shipped scenario.

A scenario's id is ``UBVMS-Station-<scenario>-v0`` (e.g. ``UBVMS-Station-paper_s1-v0``): the
Station task with ``kwargs={"scenario": name}``, so ``gym.make(scenario_env_id(name))`` gives the
same episodes as ``gym.make(ENV_ID, scenario=name)``. The name is kept verbatim (not CamelCased)
so that it reads back without a table and greps alike in ids, ``scenario=``, suites and results.
Each id has the vector entry point too, and its ``max_episode_steps`` is the scenario's
``duration`` in control steps at the default control period (else the default 400 = 20 s).
"""

from __future__ import annotations

import yaml
from gymnasium.envs.registration import register, registry

from ubvms_gym.sim import scenarios
from ubvms_gym.sim.task import DEFAULT_MAX_EPISODE_STEPS, TaskConfig

ENV_ID = "UBVMS-Station-v0"
ENTRY_POINT = "ubvms_gym.envs.station:UBVMSStationEnv"
VECTOR_ENTRY_POINT = "ubvms_gym.envs.vector:UBVMSStationVectorEnv"
# libyaml reads the 14 files in about 3 ms where the pure-Python loader takes about 20 ms.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def scenario_env_id(name: str) -> str:
    """The registered env id of the shipped scenario ``name``: ``UBVMS-Station-<name>-v0``."""
    return f"UBVMS-Station-{name}-v0"


def _max_episode_steps(name: str) -> int:
    """Control steps of scenario ``name``'s episode at the default control period.

    Only the ``duration`` key is read here, to keep ``import ubvms_gym`` cheap; the whole file is
    validated (naming the file) when an env is made from it.
    """
    data = yaml.load((scenarios.SCENARIO_DIR / f"{name}.yaml").read_text(), Loader=_LOADER)
    duration = data.get("duration") if isinstance(data, dict) else None
    if duration is None:
        return DEFAULT_MAX_EPISODE_STEPS
    return TaskConfig.build(duration=duration, disturbances=[]).horizon_steps(None)


def _register(env_id: str, max_episode_steps: int, **kwargs: str) -> None:
    if env_id not in registry:  # re-importing must not re-register (gymnasium would warn)
        register(
            id=env_id,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            max_episode_steps=max_episode_steps,
            kwargs=kwargs,
        )


def register_envs() -> dict[str, str]:
    """Register ``ENV_ID`` and every shipped scenario's id (once each); return {scenario: env id}."""
    _register(ENV_ID, DEFAULT_MAX_EPISODE_STEPS)
    ids = {name: scenario_env_id(name) for name in scenarios.available()}
    for name, env_id in ids.items():
        if env_id not in registry:
            _register(env_id, _max_episode_steps(name), scenario=name)
    return ids
