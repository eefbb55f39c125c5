"""The seventh red-team round's serious break: headroom.py took results.json's best classical cost on
trust, though it replays that controller itself (a duplicated row with return -1000 gave a ceiling IQM
of 322; a positive return, a ceiling of 0). Each test fails on the code before the fix."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest
from cli_checks import exit_2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import headroom  # noqa: E402

SCEN = "test_s1_3dof"


def _results(*episodes: dict) -> dict:
    return {"scenarios": [SCEN], "relative_score": {"reference": {SCEN: "pid"}}, "episodes": list(episodes)}


def _episode(ret: float, seed: int = 0) -> dict:
    return {"entrant": "pid", "scenario": SCEN, "seed": seed, "return": ret}


def test_a_repeated_episode_is_refused_naming_both_rows(tmp_path: Path) -> None:
    (tmp_path / "results.json").write_text(json.dumps(_results(_episode(-3.2), _episode(-1000.0))))
    want = f"{tmp_path / 'results.json'}: episodes[1] repeats episodes[0] ('pid' on {SCEN}, seed 0)"
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        headroom.read_results(tmp_path)
    # Another seed is another episode.
    (tmp_path / "results.json").write_text(json.dumps(_results(_episode(-3.2), _episode(-3.1, seed=1))))
    assert len(headroom.read_results(tmp_path)["episodes"]) == 2


def test_a_positive_return_of_the_reference_is_refused(tmp_path: Path) -> None:
    (tmp_path / "results.json").write_text(json.dumps(_results(_episode(5.0))))
    with pytest.raises(ValueError, match=r"episodes\[0\]\.return must be <= 0 \(a return is minus a cost"):
        headroom.read_results(tmp_path)
    (tmp_path / "results.json").write_text(json.dumps(_results(_episode(0.0))))
    assert headroom.read_results(tmp_path)["episodes"][0]["return"] == 0.0


def test_a_cost_its_replay_contradicts_exits_2_naming_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The oracle's first start is the reference's own actions: its replayed cost must be results.json's."""
    from baselines.oracle import OracleResult

    def optimise(scenario: str, seed: int, starts: list, settings: object) -> OracleResult:
        return OracleResult(3.27191, None, [3.27191] * len(starts), [], 0, 0, True)  # what pid costs here

    monkeypatch.setattr(headroom, "optimise", optimise)
    monkeypatch.setattr(headroom, "controller_actions", lambda *a: None)
    row = headroom.episode_headroom(SCEN, 0, "pid", 3.27191, ["pid"], headroom.OracleSettings())
    assert row["reference_cost"] == row["oracle_cost"] == 3.27191  # the same episode: accepted
    with pytest.raises(headroom.ReplayMismatch, match=r"costs 3\.27191 replayed here but 1000\.0 in results\.json"):
        headroom.episode_headroom(SCEN, 0, "pid", 1000.0, ["pid"], headroom.OracleSettings())
    # Through the command line: exit 2, one line naming the file, nothing written.
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "results.json").write_text(json.dumps(_results(_episode(-1000.0))))
    argv = ["--results", str(tmp_path / "res"), "--seeds", "0", "--scenarios", SCEN, "--maxiter", "1"]
    err = exit_2(headroom.main, [*argv, "--out", str(tmp_path / "hr"), "--no-progress"], capsys)
    assert err.strip().startswith(f"headroom.py: error: {tmp_path / 'res' / 'results.json'}: 'pid' on {SCEN}")
    assert not (tmp_path / "hr").exists()
