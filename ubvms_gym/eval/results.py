"""A leaderboard run's ``results.json`` as its readers check it: ``read_results(folder, reader)``.

Each reader (``headroom.py``, ``python -m agents.cards write``) has a model of the keys it reads
(``models``); the other keys, which the leaderboard adds, are allowed. Errors name the file and the
key (``ubvms_gym.validation.validated``).
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Annotated, Any

from ubvms_gym.io import read_json
from ubvms_gym.validation import validated

#: The readers of ``results.json`` that ``models`` has a model for.
READERS = ("headroom", "cards")


@cache
def models() -> dict[str, type]:
    """The model of ``results.json`` of each of ``READERS``: ``headroom`` (each episode's entrant,
    scenario, seed and return, the best classical entrant per scenario, the track and task) and
    ``cards`` (the suite, seeds, ranking, each entrant's aggregate statistics, the relative scores,
    the track and task)."""
    from pydantic import ConfigDict, Field

    from ubvms_gym.tasks import DEFAULT_TASK, TaskName
    from ubvms_gym.validation import AnyFloat, Integer, Model, Number

    class Open(Model):
        model_config = ConfigDict(extra="allow", frozen=True)

    Seed = Annotated[Integer, Field(ge=0, description="an integer >= 0")]

    class Episode(Open):
        entrant: str
        scenario: str
        seed: Seed
        return_: AnyFloat | None = Field(alias="return")

    class RelativeScore(Open):
        reference: dict[str, str]

    class HeadroomResults(Open):
        scenarios: list[str]
        relative_score: RelativeScore | None
        episodes: list[Episode]
        track: dict[str, str] | None = None
        task: TaskName = DEFAULT_TASK

    class Stat(Open):
        mean: AnyFloat | None  # null: a non-finite mean (strict JSON)
        std: AnyFloat | None
        n: Annotated[Integer, Field(ge=0, description="an integer >= 0")]

    class Entrant(Open):
        iqm: Number
        ci: tuple[Number, Number]
        p_improvement: Number
        training_seeds: Seed

    class CardRelativeScore(Open):
        reference: dict[str, str] = {}
        entrants: dict[str, Entrant] = {}

    class CardResults(Open):
        suite: str
        seeds: Annotated[list[Seed], Field(min_length=1, description="a non-empty list of seeds")]
        ranking: list[str]
        aggregate: dict[str, dict[str, Stat]]
        relative_score: CardRelativeScore | None = None
        track: dict[str, str] | None = None
        task: TaskName = DEFAULT_TASK

    return {"headroom": HeadroomResults, "cards": CardResults}


def read_results(folder: Path, reader: str) -> dict[str, Any]:
    """``folder``'s ``results.json``, checked against the model of ``reader`` (one of ``READERS``);
    ValueError naming the file and the key."""
    path = Path(folder) / "results.json"
    data = read_json(path, "a leaderboard run's results")
    validated(models()[reader], data, str(path), what="results.json")
    return data
