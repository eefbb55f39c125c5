"""Issue 30 (the third red-team round): the leaderboard's, the sweep's and headroom.py's command
lines, each bad input refused, named, before any work.

Cases 5, 28 to 36. Each test here fails on 4403efa (the branch point of this fix): a user's folder
deleted by the swap, an ``OverflowError`` traceback, episodes counted twice, a ``--out`` that fails
after scoring, a model name that splits a table row or lands as a spreadsheet formula, Optuna's
tables written into another database, a study made for a seed NumPy refuses, pydantic's internal
names or a bare JSON error in a message, headroom.py's tracebacks and its ``--out`` checked after
the oracle's work. Bar those that pin behaviour kept (a killed run's leftovers, an Optuna store with
a table of its own, valid choices, the shipped results and head-room record).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import leaderboard  # noqa: E402
from ubvms_gym.io import check_result_folder, result_set  # noqa: E402

PRETRAINED = ROOT / "agents" / "pretrained"
STATION = "UBVMS-Station-v0"
SCEN = "train_s1_3dof"


def _never(*args: Any, **kwargs: Any) -> None:
    raise AssertionError("work started although an input is bad")


def _exit_2(main: Any, argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """``main(argv)``'s stderr, asserting it exits 2 without a traceback."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert "Traceback" not in err
    return err


def _one_line(err: str) -> str:
    """The error line of ``err``, asserting there is only one (no usage text, no traceback)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def no_scoring(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(leaderboard, "score", _never)


# ------------------------------------------------------------------------------------------------
# 5 and 30: --out takes only a folder of its own holding regular output files


def test_5_a_folder_under_an_output_name_is_refused_before_scoring_and_kept(
    tmp_path: Path, no_scoring: None, capsys: pytest.CaptureFixture[str]
) -> None:
    # 4403efa: the swap deleted out/LEADERBOARD.md/ and the user's file in it.
    out = tmp_path / "out"
    (out / "LEADERBOARD.md").mkdir(parents=True)
    (out / "LEADERBOARD.md" / "mine.txt").write_text("keep")
    err = _exit_2(leaderboard.main, ["--entrants", "zero", "--out", str(out), "--no-progress"], capsys)
    assert (
        f"error: --out {out}: holds ['LEADERBOARD.md'] under the names of its outputs, but not as regular files "
        "(a folder, a link or a device); a new result set replaces the whole folder and would delete them: move them"
    ) in err
    assert (out / "LEADERBOARD.md" / "mine.txt").read_text() == "keep"


def test_5_a_link_under_an_output_name_is_refused_and_its_target_kept(tmp_path: Path) -> None:
    out, mine = tmp_path / "out", tmp_path / "mine.csv"
    out.mkdir()
    mine.write_text("keep")
    (out / "results.csv").symlink_to(mine)
    with pytest.raises(
        ValueError, match=r"holds \['results\.csv'\] under the names of its outputs, but not as regular"
    ):
        check_result_folder(out, leaderboard.OUTPUTS)
    assert mine.read_text() == "keep" and (out / "results.csv").is_symlink()


def test_5_a_folder_made_during_the_run_is_refused_at_the_swap_and_kept(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=r"holds \['bar_iae\.png'\] under the names of its outputs"):
        with result_set(out, leaderboard.OUTPUTS) as stage:
            (stage / "LEADERBOARD.md").write_text("new")
            (out / "bar_iae.png").mkdir(parents=True)
            (out / "bar_iae.png" / "mine.txt").write_text("keep")
    assert (out / "bar_iae.png" / "mine.txt").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # the staging folder removed


def test_5_a_killed_runs_leftovers_are_still_taken_and_a_full_probe_folder_is_not(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / ".write-probe-abc").mkdir(parents=True)  # a probe killed between mkdtemp and rmdir
    (out / ".LEADERBOARD.md.x1y2.md").write_text("half")  # an atomic write killed before its rename
    (out / "results.csv").write_text("old")
    assert check_result_folder(out, leaderboard.OUTPUTS) == out
    (out / ".write-probe-abc" / "mine.txt").write_text("keep")
    with pytest.raises(ValueError, match=r"holds \['\.write-probe-abc'\] under the names of its outputs"):
        check_result_folder(out, leaderboard.OUTPUTS)


@pytest.mark.parametrize("out", ["", ".", "..", "sub/..", "/"])
def test_30_an_out_naming_the_current_folder_a_parent_or_the_root_exits_2_before_scoring(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, no_scoring: None, capsys: pytest.CaptureFixture[str], out: str
) -> None:
    # 4403efa: --out '' or . in an empty folder passed the check, then failed after scoring on the staging folder.
    empty = tmp_path / "a" / "b"
    empty.mkdir(parents=True)
    monkeypatch.chdir(empty)
    err = _exit_2(leaderboard.main, ["--entrants", "zero", "--out", out, "--no-progress"], capsys)
    assert f"error: --out {Path(out)}: names no folder of its own ('', '.', '..' or the root); give the result " in err
    assert list(empty.iterdir()) == [] and sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b"]


def test_30_a_link_to_the_root_is_refused_too(tmp_path: Path) -> None:
    (tmp_path / "out").symlink_to("/")
    with pytest.raises(ValueError, match="names no folder of its own"):
        check_result_folder(tmp_path / "out", leaderboard.OUTPUTS)


# ------------------------------------------------------------------------------------------------
# 28, 29 and 31: the leaderboard's --seeds, --scenarios and model names


@pytest.mark.parametrize(
    "seeds", [str(10**20), "1001", "0", "-1", "2.5", "9" * 5000], ids=["1e20", "1001", "0", "-1", "2.5", "5000_digits"]
)
def test_28_seeds_out_of_range_exit_2_naming_the_range(
    tmp_path: Path, no_scoring: None, capsys: pytest.CaptureFixture[str], seeds: str
) -> None:
    # 4403efa: --seeds 10**20 gave an OverflowError traceback (list(range(10**20))).
    err = _exit_2(leaderboard.main, ["--entrants", "zero", "--seeds", seeds, "--out", str(tmp_path / "o")], capsys)
    line = err.strip().splitlines()[-1]
    if len(seeds) < 60:
        assert line.endswith(f"error: argument --seeds: must be an integer in [1, 1000], got {seeds!r}")
    else:  # a long value is cut in the message
        assert "error: argument --seeds: must be an integer in [1, 1000], got '9999" in line and len(line) < 200
    assert not (tmp_path / "o").exists()


class _Scored(Exception):
    """Raised in place of scoring: the command got that far."""


def test_28_the_largest_seeds_count_is_taken(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def scored(entrants: Any, scen: list[str], seeds: list[int], **kwargs: Any) -> None:
        raise _Scored(len(seeds))

    monkeypatch.setattr(leaderboard, "score", scored)
    with pytest.raises(_Scored) as exc:
        leaderboard.main(["--entrants", "zero", "--seeds", "1000", "--out", str(tmp_path / "o"), "--no-progress"])
    assert exc.value.args == (1000,)


@pytest.mark.filterwarnings("ignore:'seed_s1' is now called 'paper_s1':DeprecationWarning")
@pytest.mark.parametrize(
    "names, twice", [(["test_s1_3dof", "test_s2_6dof", "test_s1_3dof"], "test_s1_3dof"), (["paper_s1", "seed_s1"], "paper_s1")]
)  # fmt: skip
def test_29_a_scenario_named_twice_exits_2_before_scoring(
    tmp_path: Path, no_scoring: None, capsys: pytest.CaptureFixture[str], names: list[str], twice: str
) -> None:
    # 4403efa: --scenarios test_s1_3dof test_s1_3dof counted every episode twice.
    argv = ["--entrants", "zero", "--scenarios", *names, "--out", str(tmp_path / "o")]
    err = _exit_2(leaderboard.main, argv, capsys)
    assert f"error: --scenarios names [{twice!r}] more than once: each of its episodes would count twice" in err
    err = _exit_2(leaderboard.main, ["--entrants", "zero", "pid", "zero", "--out", str(tmp_path / "o")], capsys)
    assert "error: entrant(s) ['zero'] named more than once" in err


@pytest.mark.parametrize("name", ["a|b", "=HYPERLINK(1)", "+1", "x y"])
def test_31_a_model_name_that_would_break_the_table_or_the_csv_exits_2_before_scoring(
    tmp_path: Path, no_scoring: None, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    # 4403efa: a|b split a LEADERBOARD.md row and =HYPERLINK(1) landed unescaped in results.csv.
    models = tmp_path / "models"
    models.mkdir()
    for suffix in (".pt", ".json"):
        shutil.copyfile(PRETRAINED / f"ppo__s0{suffix}", models / f"{name}{suffix}")
    err = _exit_2(leaderboard.main, ["--models", str(models), "--out", str(tmp_path / "o")], capsys)
    assert f"error: {models / name}.pt: model name {name!r}: not a safe name; use 1 to 100 letters, digits" in err


def test_31_the_shipped_model_names_are_safe() -> None:
    names = [e.name for e in leaderboard.agent_entrants(PRETRAINED)]
    assert "ppo__s0" in names and len(names) >= 12
