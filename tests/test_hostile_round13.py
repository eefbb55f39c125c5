"""The thirteenth red-team round's breaks: a results.json whose statistics (or episodes) were forged,
with a board made to match, was published; the residual ids' vector entry point refused its own
keywords; the README tool could stop between two files' writes; a NumPy step limit; and the
Makefile's stamp outliving a recreated venv (tests/test_hostile_round11.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from cli_checks import exit_2, write_run

import agents  # noqa: F401  (registers the residual ids)
from ubvms_bench import leaderboard
from ubvms_bench.tools import update_readme

ROOT = Path(__file__).resolve().parents[1]


def _forged(tmp_path: Path, change: Any) -> Path:
    """A copy of results/ whose results.json ``change`` edited, its LEADERBOARD.md rebuilt to match
    (the leaderboard's own ``markdown``), as a forger who knows the tools would."""
    res = tmp_path / "res"
    shutil.copytree(ROOT / "results", res)
    data = json.loads((res / "results.json").read_text())
    change(data)
    write_run(res, data)
    return res


def test_forged_statistics_with_a_matching_board_are_not_published(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``zero`` ranked first at 10 with an IQM of 9.99 was published."""

    def forge(data: dict) -> None:
        data["aggregate"]["zero"]["return"]["mean"] = 10.0
        data["relative_score"]["entrants"]["zero"]["iqm"] = 9.99

    res = _forged(tmp_path, forge)
    err = exit_2(update_readme.main, ["--results", str(res)], capsys)
    assert f"{res / 'results.json'}: the aggregate of 'zero' is not its episodes'" in err


def test_dropped_episodes_with_matching_statistics_are_not_published(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Dropping sac's worst episodes moved it from 13th to 3rd."""

    def drop(data: dict) -> None:
        data["episodes"] = [r for r in data["episodes"] if not (r["entrant"].startswith("sac__") and r["return"] < -8)]
        rows = [{k: v for k, v in r.items() if k != "relative_score"} for r in data["episodes"]]
        data["aggregate"] = json.loads(json.dumps(leaderboard.aggregate(rows, leaderboard.Interface().metrics())))

    res = _forged(tmp_path, drop)
    err = exit_2(update_readme.main, ["--results", str(res)], capsys)
    assert "has" in err and "episodes, not each of the 6 scenarios x 10 seeds once: publish only a full run" in err


def test_the_residual_vector_entry_point_takes_its_own_keywords() -> None:
    """``expert="lqr"`` was 'unknown keyword 'expert' ...; did you mean 'expert'?'."""
    v = gym.make_vec("UBVMS-StationResidual-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     expert="lqr", residual_scale=0.5, render_mode="rgb_array", max_episode_steps=np.uint8(3))  # fmt: skip
    v.reset(seed=0)
    for _ in range(3):
        *_, trunc, _ = v.step(np.zeros(v.action_space.shape, np.float32))
    assert trunc.all() and v.envs[0].get_wrapper_attr("expert_name") == "lqr"


def test_update_readme_writes_every_file_before_it_prints(monkeypatch: pytest.MonkeyPatch) -> None:
    """``| head -1`` broke the pipe after README.md was written and before docs/leaderboard.md was."""
    events: list[str] = []
    monkeypatch.setattr(update_readme, "atomic_write", lambda path, text: events.append(f"write {Path(path).name}"))
    monkeypatch.setattr("builtins.print", lambda *a, **k: events.append("print"))
    real = update_readme.sections

    def changed(*args: Any, **kwargs: Any) -> list:
        return [
            (rel, name, src, (lambda b=body: b() + "\nchanged\n")) for rel, name, src, body in real(*args, **kwargs)
        ]

    monkeypatch.setattr(update_readme, "sections", changed)
    update_readme.main([])
    writes = [e for e in events if e.startswith("write")]
    assert len(writes) >= 2 and events.index("print") > max(events.index(w) for w in writes)
