"""The env ids an agent trains on and the models of their ``env_kwargs`` (a hyperparameter entry's,
a card's): the task's own keyword model (``ubvms_gym.tasks``), plus ``max_episode_steps``, plus a
residual's options on the residual ids. Imported by the card reader and by training alike, so
neither imports the other for them.
"""

from __future__ import annotations

from functools import cache
from typing import Annotated

from agents.residual import ResidualOptions
from ubvms_gym.tasks import TASKS
from ubvms_gym.validation import Integer, Model

STATION_ID = TASKS["station"].env_id
RESIDUAL_ID = "UBVMS-StationResidual-v0"
TRACK_ID = TASKS["track"].env_id
TRACK_RESIDUAL_ID = "UBVMS-TrackResidual-v0"
INTERVENTION_ID = TASKS["intervention"].env_id
INTERVENTION_RESIDUAL_ID = "UBVMS-InterventionResidual-v0"
#: The hyperparameter entry's env id per (task, residual).
ENV_IDS = {("station", False): STATION_ID, ("station", True): RESIDUAL_ID,
           ("track", False): TRACK_ID, ("track", True): TRACK_RESIDUAL_ID,
           ("intervention", False): INTERVENTION_ID, ("intervention", True): INTERVENTION_RESIDUAL_ID}  # fmt: skip


@cache
def env_kwargs_models() -> dict[str, type[Model]]:
    """The model of the ``env_kwargs`` of each env id of ``ENV_IDS``."""
    from pydantic import Field

    count = Annotated[Integer, Field(ge=1, description="an integer >= 1")]
    models: dict[str, type[Model]] = {}
    for (task, residual), env_id in ENV_IDS.items():
        base = TASKS[task].spec
        plain: type[Model] = type(
            f"{base.__name__}EnvKwargs",
            (base,),
            {"__annotations__": {"max_episode_steps": count | None}, "max_episode_steps": None},
        )
        models[env_id] = type(f"{base.__name__}ResidualEnvKwargs", (plain, ResidualOptions), {}) if residual else plain
    return models
