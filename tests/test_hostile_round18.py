"""Red team round 17's findings, each failing on 0597cd7: a shipped agent hidden from the board as
"skipped", algorithm-only policy keywords on another algorithm's card, and the learning report's
swapped boards and damaged head-room costs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import agents
from tests.cli_checks import exit_2
from ubvms_bench.tools import learning_report, update_readme

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"


def test_a_shipped_agent_listed_as_skipped_with_a_made_up_reason_is_not_published(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 0597cd7: its seed's episodes dropped, it listed as "trained on the intervention task", the
    # board rebuilt from the rest: published, with the configuration's worst seed hidden.
    res = tmp_path / "res"
    shutil.copytree(ROOT / "results", res)
    data = json.loads((res / "results.json").read_text())
    data["episodes"] = [r for r in data["episodes"] if r["entrant"] != "ppo_memory__s0"]
    data["skipped"]["ppo_memory__s0"] = (
        "trained on the intervention task; this leaderboard runs the station task (--task)"
    )
    (res / "results.json").write_text(json.dumps(data))
    err = exit_2(update_readme.main, ["--results", str(res)], capsys)
    assert "scored there, not skipped: ['ppo_memory__s0']" in err and "publish only the full run" in err
    update_readme.check_published(ROOT / "results", "leaderboard")  # the committed run's skipped list is the rule's


@pytest.mark.parametrize(
    "name,key,value,pattern",
    [
        ("sac__s0", "n_quantiles", 25, r"policy_kwargs\.n_quantiles is a setting of tqc, not one of sac's"),
        ("ppo__s0", "n_critics", 2, r"policy_kwargs\.n_critics is a setting of sac and tqc, not one of ppo's"),
        ("ppo__s0", "n_quantiles", 25, r"policy_kwargs\.n_quantiles is a setting of tqc, not one of ppo's"),
    ],
)
def test_another_algorithms_policy_keyword_on_a_card_is_refused_naming_it(
    tmp_path: Path, name: str, key: str, value: int, pattern: str
) -> None:
    # 0597cd7: TypeError from SB3's policy constructor, in load_policy and the leaderboard.
    card = json.loads((PRETRAINED / f"{name}.json").read_text())
    card["policy_kwargs"] = {**card.get("policy_kwargs", {}), key: value}
    (tmp_path / "m.json").write_text(json.dumps(card))
    shutil.copyfile(PRETRAINED / f"{name}.pt", tmp_path / "m.pt")
    with pytest.raises(ValueError, match=rf"m\.json: {pattern}"):
        agents.load_policy(tmp_path / "m.pt")


def test_the_learning_report_refuses_a_board_of_another_track_or_task(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 0597cd7: the two boards swapped (or the track task's) were published under each other's titles.
    out = tmp_path / "o"
    swapped = ["--results", str(ROOT / "results_flipper_flapping"), "--flipper-results", str(ROOT / "results")]
    err = exit_2(learning_report.main, [*swapped, "--out", str(out)], capsys)
    assert "a run of task 'station', track {'action_mode': 'flipper', 'thrust_model': 'flapping'}, not the station, default track" in err  # fmt: skip
    err = exit_2(learning_report.main, ["--results", str(ROOT / "results_track"), "--out", str(out)], capsys)
    assert "a run of task 'track', track None, not the station, default track" in err
    assert not out.exists()


@pytest.mark.parametrize("cost", [0.0, -1.0, float("nan")])
def test_a_head_room_cost_that_is_not_positive_and_finite_is_named(
    tmp_path: Path, cost: float, capsys: pytest.CaptureFixture[str]
) -> None:
    # 0597cd7: 0 was a ZeroDivisionError traceback; NaN and -1 were published as ratios.
    head = json.loads((ROOT / "docs" / "headroom" / "headroom.json").read_text())
    head["episodes"][0]["oracle_cost"] = cost
    (tmp_path / "h.json").write_text(json.dumps(head))
    err = exit_2(learning_report.main, ["--headroom", str(tmp_path / "h.json"), "--out", str(tmp_path / "o")], capsys)
    first = head["episodes"][0]
    assert (
        f"head-room episode {first['scenario']} seed {first['seed']}: a cost {cost!r} is not positive and finite" in err
    )
    assert not (tmp_path / "o").exists()
