"""What the full default run of a leaderboard holds: the rule a ``results.json`` is checked against
before the shipped model cards (``agents.cards.write_cards``) or the learning report are written
from it. The leaderboard (``ubvms_bench.leaderboard``) reads its default seeds here too."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import baselines
from ubvms_gym.io import short
from ubvms_gym.sim import scenarios
from ubvms_gym.tasks import TASKS

#: ``--seeds``' default: the published leaderboards' evaluation seeds 0..9 (``make leaderboard``).
DEFAULT_SEEDS = 10
#: Each task's test suite (the leaderboard's default ``--suite``).
DEFAULT_SUITES = {name: t.test_suite for name, t in TASKS.items() if t.test_suite is not None}
PRETRAINED = Path(__file__).resolve().parent / "pretrained"


def run_gaps(data: dict[str, Any], models: Path | None = None) -> list[str]:
    """What makes ``data`` (a run's results.json) less than the full default run of its board, as
    texts ([] for the full run): a suite other than its task's test suite, other scenarios than that
    suite's, seeds other than 0..``DEFAULT_SEEDS - 1``, or entrants (scored or skipped) other than
    every baseline of the task and every card in ``models`` (default agents/pretrained)."""
    task = data.get("task") or "station"
    suite = DEFAULT_SUITES.get(task)
    gaps = []
    if data.get("suite") != suite:
        gaps.append(f"suite {short(data.get('suite'))}, not the {task} task's {suite!r}")
    if suite is not None and data.get("scenarios") != scenarios.suite(suite):
        gaps.append(f"scenarios {short(data.get('scenarios'))}, not the {suite!r} suite's")
    if data.get("seeds") != list(range(DEFAULT_SEEDS)):
        gaps.append(f"seeds {short(data.get('seeds'))}, not 0..{DEFAULT_SEEDS - 1}")
    episodes = [r for r in data.get("episodes") or () if isinstance(r, dict)]
    held = {str(r.get("entrant")) for r in episodes} | set(data.get("skipped") or {})
    folder = PRETRAINED if models is None else models
    want = set(baselines.available(task)) | {c.stem for c in folder.glob("*.json")}
    if want - held:
        gaps.append(f"entrants missing {short(sorted(want - held))}")
    if held - want:
        gaps.append(f"entrants {short(sorted(held - want))}, neither a baseline of the task nor a card of {folder}")
    return gaps
