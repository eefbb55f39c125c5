"""The eighth red-team round's breaks: the leaderboard counted a relabelled or duplicated model as
another training seed and ranked a card trained on the suite it was scored on; a full disk gave
tracebacks; update_readme published any leaderboard into the README; a partial run replaced the
default results folder; a sweep accepted workers with another pruner. Each test fails on the code
before the fix."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from cli_checks import exit_2, never

ROOT = Path(__file__).resolve().parents[1]

from agents import cards  # noqa: E402
from ubvms_bench import leaderboard  # noqa: E402

SCEN = "test_s1_3dof"
PRETRAINED = ROOT / "agents" / "pretrained"


def _model(folder: Path, name: str, source: str = "ppo__s0", **card: Any) -> Path:
    """``folder/name.{pt,json}``: the shipped ``source``'s weights and card, the card's keys ``card`` changed."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(PRETRAINED / f"{source}.pt", folder / f"{name}.pt")
    data = {**json.loads((PRETRAINED / f"{source}.json").read_text()), **card}
    (folder / f"{name}.json").write_text(json.dumps(data))
    return folder / f"{name}.json"


def _board(tmp_path: Path, capsys: pytest.CaptureFixture[str], *entrants: str, extra: tuple[str, ...] = ()) -> str:
    argv = ["--models", str(tmp_path / "m"), "--seeds", "2", "--scenarios", SCEN, "--out", str(tmp_path / "lb")]
    return exit_2(leaderboard.main, [*argv, "--entrants", *entrants, "pid", *extra], capsys)


# ------------------------------------------------------------------------------------------------
# S1: one model counted as several training seeds


def test_a_name_whose_seed_its_card_contradicts_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(leaderboard, "score", never)
    card = _model(tmp_path / "m", "foo__s1")  # ppo__s0's card: seed 0
    err = _board(tmp_path, capsys, "foo__s1")
    assert f"error: {card}: the name 'foo__s1' says training seed 1, but its card's seed is 0; name it foo__s0" in err
    assert not (tmp_path / "lb").exists()


def test_one_seed_under_two_spellings_is_refused_naming_both_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: foo__s1 and foo__s01 (the reviewer's copies of one model) made foo a 2-seed configuration.
    monkeypatch.setattr(leaderboard, "score", never)
    m = tmp_path / "m"
    _model(m, "foo__s1", seed=1)
    _model(m, "foo__s01", source="ppo__s1", seed=1)
    err = _board(tmp_path, capsys, "foo__s1", "foo__s01")
    assert (
        f"error: {m / 'foo__s1.pt'} and {m / 'foo__s01.pt'}: both are training seed 1 of configuration 'foo' "
        "('foo__s1', 'foo__s01'); a seed counts once: remove one" in err
    )


def test_identical_weights_under_two_seeds_are_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(leaderboard, "score", never)
    m = tmp_path / "m"
    _model(m, "foo__s1", seed=1)
    _model(m, "foo__s2", seed=2)  # the same .pt, its card relabelled
    err = _board(tmp_path, capsys, "foo__s1", "foo__s2")
    assert f"error: {m / 'foo__s1.pt'} and {m / 'foo__s2.pt'}: identical weights under training seeds 1 and 2" in err
    # Two real training runs under their own seeds pass.
    _model(m, "foo__s2", source="ppo__s2")
    found = [e for e in leaderboard.agent_entrants(m) if e.name in ("foo__s1", "foo__s2")]
    leaderboard.check_training_seeds(found)
    leaderboard.check_training_seeds(leaderboard.agent_entrants(PRETRAINED))  # the shipped agents


def _run(tmp_path: Path) -> Path:
    """A run folder holding the shipped ``ppo__s0`` as its final model (its card says seed 0)."""
    run = tmp_path / "run"
    run.mkdir()
    for suffix in (".pt", ".json", ".zip"):
        shutil.copy(PRETRAINED / f"ppo__s0{suffix}", run / f"model{suffix}")
    return run


def test_ship_refuses_a_seeded_name_its_card_contradicts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _run(tmp_path)
    with pytest.raises(ValueError, match=r"the name 'zz__s7' says training seed 7, but its card's seed is 0"):
        cards.ship(run, "zz__s7", best=False, dest=tmp_path / "dest")
    assert not (tmp_path / "dest").exists()
    monkeypatch.setattr(cards.tempfile, "mkstemp", never)  # nothing is written into agents/pretrained
    err = exit_2(cards.main, ["ship", str(run), "zz__s7"], capsys)
    assert f"error: {run / 'model.json'}: the name 'zz__s7' says training seed 7" in err
    monkeypatch.undo()
    assert cards.ship(run, "zz__s0", best=False, dest=tmp_path / "dest") == tmp_path / "dest" / "zz__s0.pt"
    assert cards.ship(run, "zz", best=False, dest=tmp_path / "dest") == tmp_path / "dest" / "zz.pt"


# ------------------------------------------------------------------------------------------------
# S2: a card trained on the suite it is scored on


def test_a_card_trained_on_a_test_suite_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    card = _model(tmp_path / "m", "bar", train_suite="test")
    with pytest.raises(ValueError, match=r"unknown train_suite 'test'; valid: \['train', 'train_wide', "):
        cards.read_card_file(card)
    monkeypatch.setattr(leaderboard, "score", never)
    err = _board(tmp_path, capsys, "bar")  # before: ranked on the test leaderboard without comment
    assert f"error: {card}: unknown train_suite 'test'" in err
    _model(tmp_path / "m", "bar", train_suite="train_wide")
    assert cards.read_card_file(card)["train_suite"] == "train_wide"


def test_an_entrant_scored_on_its_own_training_suite_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(leaderboard, "score", never)
    argv = ["--seeds", "1", "--out", str(tmp_path / "lb"), "--entrants", "ppo__s0", "pid"]
    err = exit_2(leaderboard.main, [*argv, "--suite", "train"], capsys)
    card = PRETRAINED / "ppo__s0.json"
    assert f"error: {card}: 'ppo__s0' was trained on the 'train' suite, which this leaderboard scores (" in err
    err = exit_2(leaderboard.main, [*argv, "--scenarios", SCEN, "train_saturation"], capsys)
    assert "which this leaderboard scores (train_saturation)" in err


# ------------------------------------------------------------------------------------------------
# M1: a full disk or a file size limit gave tracebacks


@contextmanager
def _file_size_limit(kib: int) -> Iterator[None]:
    """This process's file size limit (``ulimit -f``) at ``kib`` KiB for the block; Python ignores
    SIGXFSZ, so a write beyond it fails with EFBIG."""
    import resource
    import signal

    assert signal.getsignal(signal.SIGXFSZ) == signal.SIG_IGN
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (kib * 1024, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


TOO_LARGE = "write failed: File too large (beyond the file size limit, ulimit -f)"


def test_the_leaderboard_beyond_the_file_size_limit_exits_2_and_keeps_its_set(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "lb"
    argv = ["--scenarios", SCEN, "--entrants", "pid", "zero", "--out", str(out), "--no-progress"]
    assert leaderboard.main([*argv, "--seeds", "1"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with _file_size_limit(20):  # before: OSError [Errno 27] from PIL, a traceback
        err = exit_2(leaderboard.main, [*argv, "--seeds", "2"], capsys)
    assert err.startswith(f"leaderboard.py: error: {out}/") and err.count("\n") == 1, err
    assert f".png: {TOO_LARGE}; {out} keeps its previous set" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lb"]  # no staging folder left


def test_torch_beyond_the_file_size_limit_is_a_write_failure_naming_the_file(tmp_path: Path) -> None:
    import torch

    from ubvms_gym.io import WriteFailed, atomic_save, atomic_write

    path = atomic_write(tmp_path / "w.pt", b"old")
    with _file_size_limit(100), pytest.raises(WriteFailed) as exc:  # before: torch's RuntimeError "unexpected pos"
        atomic_save(path, lambda tmp: torch.save({"w": torch.zeros(100_000)}, tmp))
    assert str(exc.value) == f"{path}: {TOO_LARGE}"
    assert path.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["w.pt"]


@pytest.mark.slow
def test_train_beyond_the_file_size_limit_exits_2_naming_the_checkpoint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import train

    argv = ["--algo", "ppo", "--timesteps", "1024", "--n-envs", "1", "--eval-freq", "0", "--out", str(tmp_path)]
    with _file_size_limit(100):  # before: RuntimeError from torch.save in checkpoint._write_parts
        err = exit_2(train.main, [*argv, "--no-progress"], capsys)
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"train.py: error: {tmp_path}/") and line.endswith(f": {TOO_LARGE}"), err
    (run,) = tmp_path.iterdir()
    assert "/checkpoints.d/" in line and not [p for p in (run / "checkpoints.d").iterdir() if p.name.startswith(".tmp")]


def test_a_command_exits_2_on_a_full_disk_naming_the_file(capsys: pytest.CaptureFixture[str]) -> None:
    import errno

    from ubvms_gym.cli import exits_on_write_failure

    @exits_on_write_failure("tool.py")
    def full(path: str | None) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", path)

    @exits_on_write_failure("tool.py")
    def missing() -> None:
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", "x")

    for path, shown in (("/d/f.json", "/d/f.json"), (None, "a file")):
        err = exit_2(full, path, capsys)  # type: ignore[arg-type]
        assert err == f"tool.py: error: {shown}: write failed: No space left on device (the disk is full)\n"
    with pytest.raises(FileNotFoundError):  # not a write that found no room: as it was
        missing()


# ------------------------------------------------------------------------------------------------
# M2: a partial leaderboard published in the README, or replacing the default results folder


def _update_readme() -> Any:
    import importlib

    module = importlib.import_module("ubvms_bench.tools.update_readme")
    return module


def test_update_readme_publishes_only_the_full_leaderboard_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    tool = _update_readme()
    monkeypatch.setattr(tool, "atomic_write", never)
    out = tmp_path / "lb"  # the reviewer's run: one seed, one entrant, paper_s1
    argv = ["--scenarios", "paper_s1", "--seeds", "1", "--entrants", "pid", "--out", str(out), "--no-progress"]
    assert leaderboard.main(argv) == 0
    err = exit_2(tool.main, ["--results", str(out)], capsys)  # before: it replaced the README's test table
    assert (
        f"error: README.md: section 'leaderboard': {out / 'results.json'}: suite 'custom', but the 'leaderboard' "
        "section shows 'test': publish only the full run (make leaderboard)" in err
    )
    full = tmp_path / "full"  # the committed full run, changed one key at a time
    for change, said in [
        ({"seeds": [0]}, "seeds [0], but the 'leaderboard' section shows 0..9: publish only"),
        ({"track": {"action_mode": "flipper", "thrust_model": "flapping"}}, "track {'action_mode': 'flipper', "),
        ({"skipped": {}}, "(missing ['dobc_mpc_ripple', 'ppo_flipper_6m__s0', "),
    ]:
        shutil.copytree(ROOT / "results", full, dirs_exist_ok=True)
        data = {**json.loads((full / "results.json").read_text()), **change}
        (full / "results.json").write_text(json.dumps(data))
        assert said in exit_2(tool.main, ["--results", str(full)], capsys)
    (full / "results.json").unlink()
    assert f"{full / 'results.json'}: no such file" in exit_2(tool.main, ["--results", str(full)], capsys)
    tool.check_published(ROOT / "results", "leaderboard")  # the committed runs are the full ones
    tool.check_published(ROOT / "results_track", "track-leaderboard")
    tool.check_published(ROOT / "results_intervention", "intervention-leaderboard")


def test_a_partial_run_does_not_replace_the_default_results(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(leaderboard, "score", never)  # before: results/ was replaced by a zero-only run
    err = exit_2(leaderboard.main, ["--seeds", "1", "--entrants", "zero"], capsys)
    assert err.endswith(
        f"error: --entrants zero, --seeds 1: a partial run would replace the full leaderboard in its default folder "
        f"{ROOT / 'results'}; give another --out for it\n"
    )
    for argv, flag in [
        (["--scenarios", SCEN], f"--scenarios {SCEN}"),
        (["--suite", "paper"], "--suite paper"),
        (["--models", str(ROOT / "tests")], f"--models {ROOT / 'tests'}"),
        (["--task", "track", "--seeds", "3"], "--seeds 3"),
    ]:
        assert f"error: {flag}: a partial run would replace" in exit_2(leaderboard.main, argv, capsys)
    # The full run may still go to the default folder: no partial flag (it reaches the scoring).
    with pytest.raises(AssertionError, match="work started"):
        leaderboard.main(["--seeds", "10", "--models", str(PRETRAINED), "--no-progress"])


# ------------------------------------------------------------------------------------------------
# M3 and minor 2: the sweep's pruner, and where a trial's steps come from


def _sweep_argv(tmp_path: Path, study: str, *extra: str) -> list[str]:
    """A search worker of ``study`` on the shipped residual PPO files, in ``tmp_path``, that trains nothing
    (its timeout passes before its first trial)."""
    return [
        "--study", study, "--storage", f"sqlite:///{tmp_path / 'db.sqlite'}", "--algo", "ppo", "--residual",
        "--eval-freq", "384", "--out", str(tmp_path / "out"), "--no-progress", "--timeout", "1e-9", *extra,
    ]  # fmt: skip


def test_a_sweep_worker_with_another_pruner_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("optuna")
    from agents import sweep

    assert sweep.main(_sweep_argv(tmp_path, "s")) == 0  # made with the default median pruner
    for pruner in ("none", "halving"):  # before: accepted, its trials pruned by another rule
        err = exit_2(sweep.main, _sweep_argv(tmp_path, "s", "--pruner", pruner), capsys)
        assert "study 's' in sqlite:///" in err and "exists with another configuration" in err
        assert f'"pruner":"{pruner}"' in err.split(", this command gives ", 1)[1]
    assert sweep.main(_sweep_argv(tmp_path, "s", "--pruner", "median")) == 0  # the same pruner: found again
    assert sweep.main(_sweep_argv(tmp_path, "n", "--pruner", "none")) == 0
    err = exit_2(sweep.main, _sweep_argv(tmp_path, "n"), capsys)
    assert '"pruner":"none"' in err.split("it has ", 1)[1].split(", this command gives ", 1)[0]
    assert sweep.main(_sweep_argv(tmp_path, "n", "--pruner", "none")) == 0


def test_the_sweep_names_timesteps_as_the_source_of_a_trials_steps(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("optuna")
    from agents import sweep

    argv = _sweep_argv(tmp_path, "e")
    argv[argv.index("--eval-freq") + 1] = "6144"
    err = exit_2(sweep.main, [*argv, "--timesteps", "3072"], capsys)  # before: "(.../agents/hyperparams/ppo.yml)"
    assert "error: --eval-freq 6144 exceeds the 3072 steps of a trial (--timesteps): no score" in err
    argv[argv.index("--eval-freq") + 1] = "100000000"
    err = exit_2(sweep.main, argv, capsys)
    hp = ROOT / "agents" / "hyperparams" / "ppo.yml"
    assert f"steps of a trial (n_timesteps of {hp}): no score" in err
