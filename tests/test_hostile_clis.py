"""The red team's hostile inputs (cases numbered as in its report): the leaderboard's, the sweep's and headroom.py's command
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

import json
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import pytest
from cli_checks import exit_2, never

ROOT = Path(__file__).resolve().parents[1]

from agents import sweep  # noqa: E402
from ubvms_bench import headroom, leaderboard  # noqa: E402
from ubvms_gym.io import check_result_folder, result_set  # noqa: E402

optuna = pytest.importorskip("optuna", reason="the sweep extra is not installed: pip install -e '.[sweep]'")

PRETRAINED = ROOT / "agents" / "pretrained"
STATION = "UBVMS-Station-v0"
SCEN = "train_s1_3dof"


def _one_line(err: str) -> str:
    """The error line of ``err``, asserting there is only one (no usage text, no traceback)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def no_scoring(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(leaderboard, "score", never)


# ------------------------------------------------------------------------------------------------
# 5 and 30: --out takes only a folder of its own holding regular output files


def test_5_a_folder_under_an_output_name_is_refused_before_scoring_and_kept(
    tmp_path: Path, no_scoring: None, capsys: pytest.CaptureFixture[str]
) -> None:
    # 4403efa: the swap deleted out/LEADERBOARD.md/ and the user's file in it.
    out = tmp_path / "out"
    (out / "LEADERBOARD.md").mkdir(parents=True)
    (out / "LEADERBOARD.md" / "mine.txt").write_text("keep")
    err = exit_2(leaderboard.main, ["--entrants", "zero", "--out", str(out), "--no-progress"], capsys)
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
    err = exit_2(leaderboard.main, ["--entrants", "zero", "--out", out, "--no-progress"], capsys)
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
    err = exit_2(leaderboard.main, ["--entrants", "zero", "--seeds", seeds, "--out", str(tmp_path / "o")], capsys)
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
    err = exit_2(leaderboard.main, argv, capsys)
    assert f"error: --scenarios names [{twice!r}] more than once: each of its episodes would count twice" in err
    err = exit_2(leaderboard.main, ["--entrants", "zero", "pid", "zero", "--out", str(tmp_path / "o")], capsys)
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
    err = exit_2(leaderboard.main, ["--models", str(models), "--out", str(tmp_path / "o")], capsys)
    assert f"error: {models / name}.pt: model name {name!r}: not a safe name; use 1 to 100 letters, digits" in err


def test_31_the_shipped_model_names_are_safe() -> None:
    names = [e.name for e in leaderboard.agent_entrants(PRETRAINED)]
    assert "ppo__s0" in names and len(names) >= 12


# ------------------------------------------------------------------------------------------------
# 32 to 35: the sweep's storage, seeds, search space and study attributes


def _sqlite(path: Path, *statements: str) -> str:
    con = sqlite3.connect(path)
    for sql in statements:
        con.execute(sql)
    con.commit()
    con.close()
    return f"sqlite:///{path}"


def _tables(path: Path) -> list[str]:
    con = sqlite3.connect(path)
    try:
        return sorted(r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'"))
    finally:
        con.close()


def test_32_a_database_with_its_own_studies_table_is_refused_and_left_as_it_was(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 4403efa: Optuna added 12 tables to it, then failed with StorageInternalError.
    db = tmp_path / "other.db"
    url = _sqlite(db, "CREATE TABLE studies (id INTEGER PRIMARY KEY, name TEXT)", "INSERT INTO studies VALUES (1, 'x')")
    before = db.read_bytes()
    argv = ["--study", "s", "--storage", url, "--out", str(tmp_path / "out"), "--no-progress"]
    line = _one_line(exit_2(sweep.main, argv, capsys))
    assert line == (
        f"python -m agents.sweep: error: --storage {url}: its table(s) ['studies'] are not Optuna's (other columns): "
        "not an Optuna study database, and Optuna would write into it; give a new database file or an Optuna "
        "study database"
    )
    assert db.read_bytes() == before and _tables(db) == ["studies"]


def test_32_a_database_of_other_tables_or_a_file_that_is_no_database_is_refused(tmp_path: Path) -> None:
    db = tmp_path / "notes.db"
    url = _sqlite(db, "CREATE TABLE notes (id INTEGER PRIMARY KEY, text TEXT)")
    with pytest.raises(ValueError) as exc:
        sweep.open_storage(sweep.SweepArgs(study="s", storage=url))
    assert str(exc.value) == (
        f"--storage {url}: holds table(s) ['notes'] and no Optuna study store: Optuna would add its tables to it; "
        "give a new database file or an Optuna study database"
    )
    assert _tables(db) == ["notes"]
    text = tmp_path / "text.db"
    text.write_text("not a database, " * 100)
    with pytest.raises(ValueError) as exc:
        sweep.open_storage(sweep.SweepArgs(study="s", storage=f"sqlite:///{text}"))
    assert str(exc.value) == f"--storage sqlite:///{text}: not a database file"
    assert text.read_text() == "not a database, " * 100


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning")
def test_32_a_new_database_and_an_optuna_store_with_a_table_of_its_own_open(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'new.db'}"
    storage = sweep.open_storage(sweep.SweepArgs(study="s", storage=url))
    optuna.create_study(study_name="s", storage=storage)
    _sqlite(tmp_path / "new.db", "CREATE TABLE notes (id INTEGER PRIMARY KEY)")
    again = sweep.open_storage(sweep.SweepArgs(study="s", storage=url))
    assert [s.study_name for s in optuna.get_all_study_summaries(again)] == ["s"]


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--seeds", "-1"], "--seeds must be an integer in [0, 4294967295], got -1"),
        (["--seeds", "0", str(2**32)], "--seeds must be an integer in [0, 4294967295], got 4294967296"),
        (["--seed", "-1"], "--seed must be an integer in [0, 4294967295], got -1"),
    ],
)
def test_33_a_seed_numpy_refuses_exits_2_before_any_study_is_made(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    # 4403efa: --seeds -1 made the <study>/seeds study and failed; the corrected command was then refused.
    db = tmp_path / "db.sqlite"
    argv = ["--study", "s", "--storage", f"sqlite:///{db}", "--out", str(tmp_path / "out"), "--no-progress", *flags]
    assert _one_line(exit_2(sweep.main, argv, capsys)) == f"python -m agents.sweep: error: {message}"
    assert not db.exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "choices, where, shown",
    [("[{a: 1}]", 0, "{'a': 1}"), ("[1, .nan]", 1, "nan"), ("[[1, 2]]", 0, "[1, 2]"), ("[1, .inf]", 1, "inf")],
)
def test_34_a_categorical_choice_optuna_cannot_store_is_named_with_what_is_allowed(
    tmp_path: Path, choices: str, where: int, shown: str
) -> None:
    # 4403efa: the message held pydantic's union member names, function-before[_unwrap_numpy(), bool].
    space = tmp_path / "space.yml"
    space.write_text(f"n_epochs: {{type: categorical, choices: {choices}}}\n")
    with pytest.raises(ValueError) as exc:
        sweep.load_space(space, "ppo", STATION)
    assert str(exc.value) == (
        f"{space}: n_epochs.choices[{where}] must be a boolean, integer, finite number, string or null, got {shown}"
    )


def test_34_valid_choices_keep_their_types(tmp_path: Path) -> None:
    space = tmp_path / "space.yml"
    space.write_text("n_epochs: {type: categorical, choices: [true, 3, 0.5, x, null]}\n")
    choices = sweep.load_space(space, "ppo", STATION)["n_epochs"]["choices"]
    assert choices == [True, 3, 0.5, "x", None] and [type(c) for c in choices] == [bool, int, float, str, type(None)]


def _seeds_argv(tmp_path: Path, url: str) -> list[str]:
    return [
        "--study",
        "s",
        "--storage",
        url,
        "--residual",
        "--seeds",
        "0",
        "--out",
        str(tmp_path / "out"),
        "--no-progress",
    ]


@pytest.mark.parametrize("value", ["{not json", "[1]", "[" * 100_000], ids=["not_json", "a_list", "deep"])
def test_35_a_tampered_configuration_attribute_is_named_with_the_study_and_the_attribute(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    # 4403efa: a bare JSON error (or AttributeError, RecursionError) naming neither the study nor the attribute.
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    optuna.create_study(study_name="s", storage=url, direction="maximize").set_user_attr("configuration", value)
    line = _one_line(exit_2(sweep.main, _seeds_argv(tmp_path, url), capsys))
    assert line.startswith(
        f"python -m agents.sweep: error: study 's' in {url}: its 'configuration' attribute is not the JSON mapping "
        f"agents.sweep writes, got {value[:8]!r}"[:-1]
    )
    assert line.endswith("; the database was edited: run a new study (another --study)")
    assert not (tmp_path / "out").exists()


def test_35_a_huge_tampered_attribute_of_a_search_study_is_shown_cut(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 4403efa: the study's attribute was shown whole, however large an edit of the database made it.
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    study = optuna.create_study(study_name="s", storage=url, direction="maximize")
    study.set_user_attr("search_space", "y" * 10**6)
    study.set_user_attr("configuration", "x" * 10**6)
    argv = ["--study", "s", "--storage", url, "--out", str(tmp_path / "out"), "--no-progress", "--timeout", "1e-9"]
    line = _one_line(exit_2(sweep.main, argv, capsys))
    assert line.startswith(
        f"python -m agents.sweep: error: study 's' in {url} exists with another search space: "
        f"it has {'y' * 2000}... (cut at 2000 characters), this command gives {{"
    )
    assert line.endswith("; choose another --study name") and len(line) < 5000


def test_35_a_best_trial_without_its_entry_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    study = optuna.create_study(study_name="s", storage=url, direction="maximize")
    study.set_user_attr("configuration", json.dumps({"algo": "ppo", "env_id": "UBVMS-StationResidual-v0"}))
    study.add_trial(optuna.trial.create_trial(value=-1.0, user_attrs={"entry": "tampered"}))
    line = _one_line(exit_2(sweep.main, _seeds_argv(tmp_path, url), capsys))
    assert line == (
        f"python -m agents.sweep: error: --seeds: trial 0 of study 's' in {url} has no 'entry' attribute holding "
        "its hyperparameters; the database was edited: give --hyperparams"
    )


# ------------------------------------------------------------------------------------------------
# 36: headroom.py checks its flags, results.json, headroom.json and --out before any work

RESULTS = {
    "scenarios": [SCEN],
    "relative_score": {"reference": {SCEN: "pid"}},
    "episodes": [{"entrant": "pid", "scenario": SCEN, "seed": 2, "return": -10.0}],
}
RECORD = {
    "settings": {"block": 4, "maxiter": 1, "eps": 1e-5},
    "command": "python headroom.py",
    "episodes": [
        {"scenario": SCEN, "seed": 2, "reference": "pid", "reference_cost": 10.0, "oracle_cost": 5.0, "ceiling": 2.0}
    ],
}


@pytest.fixture
def no_oracle(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("episode_headroom", "privileged_rows", "write"):
        monkeypatch.setattr(headroom, name, never)


def _results(tmp_path: Path, data: Any) -> list[str]:
    """``--results`` and ``--out`` flags of a run folder whose results.json holds ``data`` (text as it is)."""
    (tmp_path / "results.json").write_text(data if isinstance(data, str) else json.dumps(data))
    return ["--results", str(tmp_path), "--seeds", "2", "--out", str(tmp_path / "hr"), "--no-progress"]


def _edited(data: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``data`` with the key at ``path`` (``a.b.0.c``) set to ``value`` (deleted if ...)."""
    out = json.loads(json.dumps(data))
    *head, last = [int(p) if p.isdigit() else p for p in path.split(".")]
    node = out
    for p in head:
        node = node[p]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return out


@pytest.mark.parametrize(
    "data, message",
    [
        ("{not json", "not valid JSON (line 1, column 2): Expecting property name enclosed in double quotes"),
        ("[]", "results.json must be a mapping, got list"),
        (_edited(RESULTS, "relative_score", None), "relative_score is null: that run scored no classical entrant"),
        (_edited(RESULTS, "episodes.0.return", ...), "episodes[0] is missing required key 'return'"),
        (_edited(RESULTS, "episodes.0.return", "abc"), "episodes[0].return must be a number, got 'abc'"),
        (_edited(RESULTS, "episodes.0.return", None), "episodes[0].return must be finite ('pid' is the best classical"),
        (_edited(RESULTS, "episodes.0.seed", -1), "episodes[0].seed must be an integer >= 0, got -1"),
        (_edited(RESULTS, "relative_score.reference", [SCEN]), "relative_score.reference must be a dict, got ["),
        (_edited(RESULTS, "episodes", ...), ": missing required key 'episodes'"),
        (
            _edited(RESULTS, f"relative_score.reference.{SCEN}", "a|b"),
            f"relative_score.reference[{SCEN!r}] 'a|b' is no baseline; valid: [",
        ),
        (
            _edited(RESULTS, "relative_score.reference", {"nowhere": "pid"}),
            "relative_score.reference has unknown scenario 'nowhere'",
        ),
    ],
)
def test_36_a_bad_results_json_exits_2_naming_the_file_and_the_key(
    tmp_path: Path, no_oracle: None, capsys: pytest.CaptureFixture[str], data: Any, message: str
) -> None:
    # 4403efa: a raw JSONDecodeError, TypeError or KeyError traceback.
    line = _one_line(exit_2(headroom.main, _results(tmp_path, data), capsys))
    assert line.startswith(f"headroom.py: error: {tmp_path / 'results.json'}: ") and message in line, line


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--block", "0"], "argument --block: must be an integer in [1, 20], got '0'"),
        (["--block", "21"], "argument --block: must be an integer in [1, 20], got '21'"),
        (["--maxiter", "-5"], "argument --maxiter: must be an integer in [1, 10000], got '-5'"),
        (["--seeds", "-1"], "argument --seeds: must be an integer in [0, 4294967295], got '-1'"),
    ],
)
def test_36_a_block_maxiter_or_seed_out_of_range_exits_2_naming_the_range(
    tmp_path: Path, no_oracle: None, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    # 4403efa: --block 0 or --maxiter -5 gave pydantic's ValidationError traceback.
    err = exit_2(headroom.main, [*_results(tmp_path, RESULTS), *flags], capsys)
    assert err.strip().splitlines()[-1].endswith(f"error: {message}")


@pytest.mark.parametrize(
    "flag, values", [("--seeds", ["2", "2"]), ("--scenarios", [SCEN, SCEN]), ("--starts", ["pid", "pid"])]
)
def test_36_a_seed_scenario_or_start_given_twice_exits_2(
    tmp_path: Path, no_oracle: None, capsys: pytest.CaptureFixture[str], flag: str, values: list[str]
) -> None:
    line = _one_line(exit_2(headroom.main, [*_results(tmp_path, RESULTS), flag, *values], capsys))
    shown = int(values[0]) if flag == "--seeds" else values[0]
    assert line == f"headroom.py: error: {flag} names [{shown!r}] more than once"


def test_36_an_unusable_out_exits_2_before_the_oracle_runs(
    tmp_path: Path, no_oracle: None, capsys: pytest.CaptureFixture[str]
) -> None:
    # 4403efa: --out was checked only when the set was written, after 35 s of oracle work.
    argv = _results(tmp_path, RESULTS)
    (tmp_path / "hr").write_text("a file")
    line = _one_line(exit_2(headroom.main, argv, capsys))
    assert line == f"headroom.py: error: --out {tmp_path / 'hr'}: is a file, not a folder"
    (tmp_path / "hr").unlink()
    (tmp_path / "hr").mkdir()
    (tmp_path / "hr" / "notes.txt").write_text("mine")
    line = _one_line(exit_2(headroom.main, argv, capsys))
    assert line.startswith(f"headroom.py: error: --out {tmp_path / 'hr'}: holds ['notes.txt'], which this command")


@pytest.mark.parametrize(
    "data, message",
    [
        ("{", "not valid JSON (line 1, column 2)"),
        (_edited(RECORD, "settings.block", "x"), "settings.block must be an integer, got 'x'"),
        (_edited(RECORD, "settings.maxiter", 0), "settings.maxiter must be >= 1, got 0"),
        (_edited(RECORD, "settings", ...), ": missing required key 'settings'"),
        (_edited(RECORD, "episodes", []), "episodes must be a non-empty list of episodes, got []"),
        (_edited(RECORD, "episodes.0.ceiling", ...), "episodes[0] is missing required key 'ceiling'"),
        (_edited(RECORD, "episodes.0.oracle_cost", "cheap"), "episodes[0].oracle_cost must be a number, got 'cheap'"),
        (_edited(RECORD, "privileged", {"command": "c", "episodes": [{"scenario": SCEN}]}), "privileged.episodes[0] is missing required key 'seed'"),
    ],
)  # fmt: skip
def test_36_a_tampered_headroom_json_exits_2_naming_the_key(
    tmp_path: Path, no_oracle: None, capsys: pytest.CaptureFixture[str], data: Any, message: str
) -> None:
    # 4403efa: KeyError, TypeError or pydantic tracebacks from --render-only and --privileged-only.
    out = tmp_path / "hr"
    out.mkdir()
    (out / "headroom.json").write_text(data if isinstance(data, str) else json.dumps(data))
    for argv in (["--out", str(out), "--render-only"], [*_results(tmp_path, RESULTS), "--privileged-only"]):
        line = _one_line(exit_2(headroom.main, argv, capsys))
        assert line.startswith(f"headroom.py: error: {out / 'headroom.json'}: ") and message in line, line


def test_36_the_shipped_results_and_head_room_record_pass_the_checks() -> None:
    results = headroom.read_results(ROOT / "results")
    assert results["relative_score"]["reference"] and len(results["episodes"]) > 100
    record = headroom._recorded(ROOT / "docs" / "headroom")
    assert record["settings"]["maxiter"] == 200 and "privileged" in record
