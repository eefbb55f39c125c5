"""Red team round 18's findings, each failing on ba2f03e: a partial head-room run over the committed
record, a learned model published under a baseline's name, the learning report writing into a
result folder, and an edited skip reason."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.cli_checks import exit_2
from ubvms_bench import headroom, leaderboard
from ubvms_bench.tools import learning_report, update_readme

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"


def test_a_partial_head_room_run_does_not_replace_the_committed_record(capsys: pytest.CaptureFixture[str]) -> None:
    # ba2f03e: exit 0, docs/headroom rewritten with one scenario at seed 0, then read by the learning report.
    record = (ROOT / "docs" / "headroom" / "headroom.json").read_bytes()
    argv = ["--results", str(ROOT / "results"), "--seeds", "0", "--scenarios", "test_s1_3dof", "--maxiter", "1",
            "--out", str(ROOT / "docs" / "headroom"), "--no-progress"]  # fmt: skip
    err = exit_2(headroom.main, argv, capsys)
    assert "--seeds 0, --scenarios test_s1_3dof, --maxiter 1: a partial run would replace the committed" in err
    assert (ROOT / "docs" / "headroom" / "headroom.json").read_bytes() == record


def test_a_learned_model_under_a_baselines_name_is_refused_before_scoring(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # ba2f03e: a PPO shipped as pid__s0 was ranked as `pid`, with the PPO's return.
    for suffix in (".json", ".pt"):
        shutil.copyfile(PRETRAINED / f"ppo__s0{suffix}", tmp_path / f"pid__s0{suffix}")
    argv = ["--seeds", "1", "--scenarios", "test_s1_3dof", "--models", str(tmp_path), "--entrants", "pid__s0",
            "--out", str(tmp_path / "o"), "--no-progress"]  # fmt: skip
    err = exit_2(leaderboard.main, argv, capsys)
    assert f"{tmp_path / 'pid__s0.pt'}: model name 'pid__s0' is the baseline 'pid''s" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["results.json", "LEADERBOARD.md", "headroom.json"])
def test_the_learning_report_will_not_write_into_a_result_folder(
    tmp_path: Path, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # ba2f03e: it wrote into results/, whose next full run then refused the foreign files.
    (tmp_path / name).write_text("{}")
    err = exit_2(learning_report.main, ["--out", str(tmp_path)], capsys)
    assert "a leaderboard's or the head-room study's folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_an_edited_skip_reason_is_not_published(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # ba2f03e: the board printed the made-up reason.
    res = tmp_path / "res"
    shutil.copytree(ROOT / "results", res)
    data = json.loads((res / "results.json").read_text())
    name = next(iter(data["skipped"]))
    data["skipped"][name] = "edited reason"
    (res / "results.json").write_text(json.dumps(data))
    err = exit_2(update_readme.main, ["--results", str(res)], capsys)
    assert f"skipped {name!r} for 'edited reason', but the leaderboard's reason is" in err


def test_the_learning_report_replaces_only_a_folder_of_its_own(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # ba2f03e: it wrote beside a user's notes.txt; its set now replaces the folder whole, so a foreign file is refused.
    (tmp_path / "notes.txt").write_text("mine")
    err = exit_2(learning_report.main, ["--out", str(tmp_path)], capsys)
    assert f"--out {tmp_path}: holds ['notes.txt'], which this command does not write" in err
    assert (tmp_path / "notes.txt").read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == [
        "notes.txt"
    ]
