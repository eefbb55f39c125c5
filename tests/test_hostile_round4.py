"""The fourth red-team round (findings numbered as in its report), each pinned by a test that fails on
5b5899f, the code it probed (bar the one that keeps the shipped hyperparameter files valid).

Serious: every file reader blocked forever on a named pipe (1). Moderate: a DEFLATE ``.pt`` inflating
to gigabytes before its refusal (2), ``--threads 100000`` (3), two ``--resume`` of one run (4), a
card writer's ``KeyError`` on a bad ``results.json`` (5), headroom.py offering a start it cannot run
(6), an in-memory sweep storage (7), a PPO rollout of 33.5 GiB (8). Minor: Riccati failures naming no
gain (9), NaN actions from an out-of-range state (10), and the small command lines and adapters (12).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from cli_checks import exit_2, never

ROOT = Path(__file__).resolve().parents[1]

import agents  # noqa: E402
import baselines  # noqa: E402
from agents import cards, checkpoint, training  # noqa: E402
from agents.algos import ALGOS  # noqa: E402
from agents.weights import load_torch  # noqa: E402
from ubvms_bench import headroom, leaderboard, train  # noqa: E402
from ubvms_gym import io  # noqa: E402
from ubvms_gym.sim import disturbances as D  # noqa: E402

PRETRAINED = ROOT / "agents" / "pretrained"
STATION = "UBVMS-Station-v0"
SCEN = "train_s1_3dof"
FIFO = r"cannot read: a named pipe \(FIFO\), not a regular file"


@pytest.fixture
def no_hang() -> Iterator[None]:
    """Fail a call that blocks for 20 s (a reader waiting on a named pipe) instead of hanging the suite."""

    def alarm(signum: int, frame: Any) -> None:
        raise TimeoutError("blocked for 20 s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, 20.0)
    yield
    signal.setitimer(signal.ITIMER_REAL, 0.0)
    signal.signal(signal.SIGALRM, old)


# ------------------------------------------------------------------------------------------------
# 1: a named pipe is refused by every reader, without blocking


def _pipe(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _model_beside(folder: Path, pipe: str) -> Path:
    """``folder/m.pt`` and ``m.json`` (the shipped ``ppo__s0``'s), the one named ``pipe`` a FIFO instead."""
    for suffix in (".pt", ".json"):
        if pipe != f"m{suffix}":
            shutil.copyfile(PRETRAINED / f"ppo__s0{suffix}", folder / f"m{suffix}")
    _pipe(folder / pipe)
    return folder / "m.pt"


def _headroom_results(folder: Path) -> Any:
    _pipe(folder / "results.json")
    return headroom.read_results(folder)


#: Each reader: (the pipe's name in the folder, its call on the folder).
PIPE_READERS: dict[str, tuple[str, Callable[[Path], Any]]] = {
    "load_policy's card": ("m.json", lambda d: agents.load_policy(_model_beside(d, "m.json"))),
    "load_policy's weights": ("m.pt", lambda d: agents.load_policy(_model_beside(d, "m.pt"))),
    "read_yaml": ("x.yaml", lambda d: io.read_yaml(_pipe(d / "x.yaml"))),
    "read_json": ("x.json", lambda d: io.read_json(_pipe(d / "x.json"))),
    "disturbances.load_yaml": ("d.yaml", lambda d: D.load_yaml(_pipe(d / "d.yaml"))),
    "hyperparameters": ("hp.yml", lambda d: training.load_hyperparams(_pipe(d / "hp.yml"), STATION)),
    "headroom's results.json": ("results.json", _headroom_results),
    "a checkpoint's policy.pt": ("policy.pt", lambda d: load_torch(_pipe(d / "policy.pt"))),
}


@pytest.mark.parametrize("reader", list(PIPE_READERS))
def test_1_a_named_pipe_is_refused_by_every_reader_naming_it_without_blocking(
    tmp_path: Path, no_hang: None, reader: str
) -> None:
    # 5b5899f: each blocked forever in open() (timeout 20 s: exit 124).
    name, read = PIPE_READERS[reader]
    with pytest.raises(ValueError, match=rf"^{re.escape(str(tmp_path / name))}: {FIFO}$"):
        read(tmp_path)


def test_1_cards_ship_names_a_named_pipe_for_a_model_file(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(PRETRAINED / "ppo__s0.json", run / "model.json")
    shutil.copyfile(PRETRAINED / "ppo__s0.zip", run / "model.zip")
    _pipe(run / "model.pt")  # 5b5899f: shutil's SpecialFileError, a traceback
    with pytest.raises(ValueError, match=rf"^{re.escape(str(run / 'model.pt'))}: {FIFO}$"):
        cards.ship(run, "x", best=False, dest=tmp_path / "pretrained")
    assert not (tmp_path / "pretrained").exists()


def test_1_a_device_is_refused_and_a_folder_keeps_its_message(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"^/dev/null: cannot read: a character device, not a regular file$"):
        io.read_json("/dev/null")
    with pytest.raises(ValueError, match=rf"^{re.escape(str(tmp_path))}: cannot read: Is a directory$"):
        io.read_yaml(tmp_path)


def test_1_the_command_lines_exit_2_on_a_named_pipe(
    tmp_path: Path, no_hang: None, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    hp = _pipe(tmp_path / "hp.yml")
    err = exit_2(train.main, ["--hyperparams", str(hp), "--out", str(tmp_path / "runs"), "--no-progress"], capsys)
    assert re.search(f"{re.escape(str(hp))}: {FIFO}", err) and not (tmp_path / "runs").exists()
    run = tmp_path / "run"
    run.mkdir()
    _pipe(run / "config.yaml")
    assert re.search(
        f"{re.escape(str(run / 'config.yaml'))}: {FIFO}", exit_2(train.main, ["--resume", str(run)], capsys)
    )
    models = tmp_path / "models"
    models.mkdir()
    _model_beside(models, "m.json")
    monkeypatch.setattr(leaderboard, "score", never)
    err = exit_2(leaderboard.main, ["--models", str(models), "--out", str(tmp_path / "lb"), "--no-progress"], capsys)
    assert re.search(f"{re.escape(str(models / 'm.json'))}: {FIFO}", err)
    results = tmp_path / "results"
    results.mkdir()
    _pipe(results / "results.json")
    monkeypatch.setattr(headroom, "episode_headroom", never)
    err = exit_2(headroom.main, ["--results", str(results), "--out", str(tmp_path / "hr"), "--no-progress"], capsys)
    assert re.search(f"{re.escape(str(results / 'results.json'))}: {FIFO}", err)


def test_1_the_sweep_exits_2_on_a_named_pipe_space_before_any_study(
    tmp_path: Path, no_hang: None, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("optuna", reason="the sweep extra is not installed")
    from agents import sweep

    space, db = _pipe(tmp_path / "space.yml"), tmp_path / "s.db"
    argv = ["--study", "v", "--space", str(space), "--storage", f"sqlite:///{db}", "--out", str(tmp_path / "o"),
            "--no-progress"]  # fmt: skip
    assert re.search(f"{re.escape(str(space))}: {FIFO}", exit_2(sweep.main, argv, capsys))
    assert not db.exists()


# ------------------------------------------------------------------------------------------------
# 2: a zip member that inflates beyond the bound is refused before torch reads it


def _deflated(src: Path, dest: Path) -> Path:
    """``src`` (a zip: a torch ``.pt``, an ``.npz``) with every member rewritten by DEFLATE into ``dest``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info.filename))
    return dest


def test_2_a_deflate_bomb_pt_is_refused_before_torch_inflates_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import torch

    data = torch.load(PRETRAINED / "ppo__s0.pt", weights_only=True)
    data["policy"]["zz"] = torch.zeros(3_000_000)  # 12 MB inflated, 12 kB deflated
    torch.save(data, tmp_path / "raw.pt")
    bomb = _deflated(tmp_path / "raw.pt", tmp_path / "m.pt")
    shutil.copyfile(PRETRAINED / "ppo__s0.json", tmp_path / "m.json")
    assert bomb.stat().st_size < 200_000
    monkeypatch.setattr(io, "MAX_ARCHIVE_BYTES", 4 * 2**20)  # a bound below the bomb, as 256 MiB is below 5.7 GB
    monkeypatch.setattr(torch, "load", never)  # 5b5899f: torch.load inflated every member first
    with pytest.raises(
        ValueError, match=rf"^{re.escape(str(bomb))}: its zip members inflate to \d+ bytes, more than 4194304 "
    ):
        agents.load_policy(bomb)
    shutil.copyfile(bomb, tmp_path / "policy.pt")  # a checkpoint's policy.pt: the same reader, the same bound
    with pytest.raises(ValueError, match=rf"^{re.escape(str(tmp_path / 'policy.pt'))}: its zip members inflate"):
        checkpoint.restore(tmp_path, None, None, None)


def test_2_a_replay_buffer_inflating_beyond_the_runs_buffer_is_refused_unread(tmp_path: Path) -> None:
    np.savez(tmp_path / "raw.npz", observations=np.zeros((2_000_000, 1, 3), np.float32), num_timesteps=5)
    bomb = _deflated(tmp_path / "raw.npz", tmp_path / "replay_buffer.npz")
    assert bomb.stat().st_size < 200_000
    buf = SimpleNamespace(observations=np.zeros((4, 1, 3), np.float32), buffer_size=4)
    with pytest.raises(ValueError, match=rf"^{re.escape(str(bomb))}: its zip members inflate to 24000\d+ bytes"):
        checkpoint._restore_buffer(bomb, buf)
    assert checkpoint._npz_steps(bomb) == 5  # the step count alone is read (and bounded) as before


# ------------------------------------------------------------------------------------------------
# 3: --threads is bounded


def test_3_threads_beyond_the_bound_exit_2_naming_the_flag_before_any_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 5b5899f: "can't start new thread", then a segfault, and a run folder left behind.
    err = exit_2(train.parse_args, ["--threads", "100000"], capsys)
    assert err.strip() == f"train.py: error: --threads must be at most {training.MAX_THREADS}, got 100000"
    with pytest.raises(ValueError, match=r"^--threads must be an integer in \[1, 256\], got 100000$"):
        training.train(training.Args(threads=100_000, out=tmp_path / "runs"))
    assert not (tmp_path / "runs").exists()
    assert train.parse_args(["--threads", str(training.MAX_THREADS)]).threads == training.MAX_THREADS


def test_3_the_sweeps_threads_are_bounded_too(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("optuna", reason="the sweep extra is not installed")
    from agents import sweep

    err = exit_2(sweep.parse_args, ["--study", "s", "--threads", "100000"], capsys)
    assert "error: --threads must be an integer in [1, 256], got 100000" in err


# ------------------------------------------------------------------------------------------------
# 4: one process at a time trains in a run folder


def test_4_a_second_resume_of_a_run_in_use_exits_2_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # 5b5899f: both ran; one died in save_checkpoint (the other's prune deleted its temporary folder).
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("args: {algo: ppo}\n")
    held = training.RunLock()
    held.acquire(run)  # the first resume, still running
    monkeypatch.setattr(training, "_resumed", never)
    err = exit_2(train.main, ["--resume", str(run)], capsys)
    assert err.strip() == (
        f"train.py: error: --resume {run}: run folder is in use by another process (it holds .lock); "
        "wait for that run to end"
    )
    held.release()
    monkeypatch.undo()
    assert "in use" not in exit_2(train.main, ["--resume", str(run)], capsys)  # now its config is read (and refused)
    assert sorted(p.name for p in run.iterdir()) == [".lock", "config.yaml"]


def test_4_a_new_run_folder_is_locked_before_it_is_published(tmp_path: Path) -> None:
    lock = training.RunLock()
    run = training._new_run_dir(training.Args(out=tmp_path), {"command": "python train.py"}, "r", lock)
    with pytest.raises(ValueError, match=rf"^{re.escape(str(run))}: run folder is in use by another process"):
        training.RunLock().acquire(run)
    lock.release()
    again = training.RunLock()
    again.acquire(run)
    again.release()


# ------------------------------------------------------------------------------------------------
# 5: the card writer checks results.json as headroom.py does


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{}", "missing required key 'aggregate'"),  # 5b5899f: KeyError: 'aggregate'
        ("[]", "results.json must be a mapping, got list"),  # an AttributeError
        ('{"suite": "t", "seeds": [0], "ranking": [], "aggregate": {"pid": {"return": {"mean": 1, "std": 0, "n": 1}}}}',
         "aggregate['pid'] has no ['iae', 'rms_pos', 'rms_psi', 'chattering', 'failure']"),  # a KeyError: 'iae'
    ],
    ids=["empty_mapping", "list", "missing_metrics"],
)  # fmt: skip
def test_5_cards_write_names_the_key_of_a_bad_results_json(tmp_path: Path, text: str, message: str) -> None:
    dest = tmp_path / "pretrained"
    dest.mkdir()
    shutil.copyfile(PRETRAINED / "ppo__s0.json", dest / "ppo__s0.json")
    (tmp_path / "results.json").write_text(text)
    with pytest.raises(ValueError, match=rf"^{re.escape(str(tmp_path / 'results.json'))}: ") as exc:
        cards.write_cards([tmp_path], dest=dest)
    assert message in str(exc.value)
    assert not (dest / "ppo__s0.md").exists()


def test_5_cards_write_exits_2_naming_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "results.json").write_text("{}")
    err = exit_2(cards.main, ["write", "--results", str(tmp_path)], capsys)
    assert f"{tmp_path / 'results.json'}: missing required key 'suite'" in err


# ------------------------------------------------------------------------------------------------
# 6: headroom.py lists and takes only the starts the oracle's task runs


def test_6_a_start_of_another_task_exits_2_and_is_not_listed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    results = {"scenarios": [SCEN], "relative_score": {"reference": {SCEN: "pid"}},
               "episodes": [{"entrant": "pid", "scenario": SCEN, "seed": 2, "return": -10.0}]}  # fmt: skip
    (tmp_path / "results.json").write_text(json.dumps(results))
    for name in ("episode_headroom", "privileged_rows", "write"):
        monkeypatch.setattr(headroom, name, never)
    argv = ["--results", str(tmp_path), "--seeds", "2", "--out", str(tmp_path / "hr"), "--no-progress", "--starts"]
    for start in ("dobc_arm_ff", "nope"):  # 5b5899f: dobc_arm_ff passed, then "needs the intervention task"
        err = exit_2(headroom.main, [*argv, start], capsys)
        assert f"--starts [{start!r}]: unknown baseline(s); valid: {baselines.available('station')}" in err
        assert "dobc_arm_ff'" not in err.split("valid:")[1]


# ------------------------------------------------------------------------------------------------
# 7: an in-memory sweep storage is refused


@pytest.mark.parametrize("url", ["sqlite://", "sqlite:///:memory:", "sqlite:///file:s?mode=memory&uri=true"])
def test_7_an_in_memory_storage_exits_2_naming_the_flag(url: str, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("optuna", reason="the sweep extra is not installed")
    from agents import sweep

    # 5b5899f: accepted; Optuna's heartbeat thread died on "no such table" and the sweep exited 0.
    err = exit_2(sweep.parse_args, ["--study", "s", "--storage", url], capsys)
    assert f"error: --storage {url!r}: an in-memory SQLite database" in err
    assert sweep.parse_args(["--study", "s", "--storage", "sqlite:///runs/s.db"]).storage == "sqlite:///runs/s.db"


# ------------------------------------------------------------------------------------------------
# 8: a PPO rollout is bounded


def test_8_a_rollout_beyond_the_bound_is_refused_naming_both_keys(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 5b5899f: n_envs 100 with n_steps 1e6 asked for 33.5 GiB (600 sub-envs x 1e6 steps).
    hp = tmp_path / "hp.yml"
    hp.write_text(f"{STATION}:\n  n_timesteps: 128\n  n_envs: 100\n  n_steps: 1000000\n")
    err = exit_2(train.main, ["--algo", "ppo", "--hyperparams", str(hp), "--out", str(tmp_path / "runs")], capsys)
    assert (
        f"{hp}: n_steps x n_envs ask for a PPO rollout of 600000000 env steps (1000000 steps x 600 sub-envs), "
        f"more than {training.MAX_ROLLOUT_STEPS}"
    ) in err
    assert not (tmp_path / "runs").exists()
    err = exit_2(train.main, ["--algo", "ppo", "--n-envs", "1000", "--out", str(tmp_path / "runs")], capsys)
    assert "x --n-envs/n_envs ask for a PPO rollout of 3072000 env steps (512 steps x 6000 sub-envs)" in err


def test_8_every_shipped_hyperparameter_entry_keeps_its_rollout_within_the_bound() -> None:
    import yaml

    files = sorted(training.HYPERPARAMS.glob("*.yml"))
    assert files
    for path in files:
        algo = next(a for a in sorted(ALGOS, key=len, reverse=True) if path.stem.startswith(a))
        for env_id, entry in yaml.safe_load(path.read_text()).items():
            checked = training.check_entry(entry, env_id, f"{path}: {env_id}")
            training.sb3_kwargs(algo, checked, path)  # raises beyond the bound


# ------------------------------------------------------------------------------------------------
# 9 and 10: the baselines name a gain without a solution and a state without a finite action


@pytest.mark.parametrize(("name", "r"), [("lqr", 1e-18), ("mpc", 1e-300), ("dobc_mpc", 1e-300)])
def test_9_a_gain_without_a_riccati_solution_is_named_with_its_value(name: str, r: float) -> None:
    # 5b5899f: SciPy's "Failed to find a finite solution", naming no gain.
    with pytest.raises(ValueError, match=rf"^{name}: r={r:g} gives no finite Riccati solution .*use a larger r"):
        baselines.make(name, None, r=r)


@pytest.mark.parametrize("name", ["dobc_antsmc", "dobc_ntsmc", "dobc_antsmc_bl"])
def test_10_a_state_without_a_finite_action_is_refused_naming_the_controller(name: str) -> None:
    ctrl = baselines.make(name, gym.make(STATION, action_mode="wrench"))
    obs = np.zeros(15, dtype=np.float32)
    good, state = ctrl.predict(obs)
    with pytest.raises(ValueError, match=rf"^{name}: no finite action for row\(s\) \[0\]"):
        ctrl.predict(obs, state=np.full_like(state, 1e200))  # 5b5899f: NaN actions, no error
    again, _ = ctrl.predict(obs, state=state)
    assert np.isfinite(again).all()


# ------------------------------------------------------------------------------------------------
# 12: the small command lines and the SB3 adapter's seed


def test_12_the_demo_refuses_an_unknown_flag_and_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    from ubvms_gym import demo

    err = exit_2(demo.main, ["--bogus-flag"], capsys)  # 5b5899f: ignored, the demo ran
    assert "unrecognized arguments: --bogus-flag" in err
    with pytest.raises(SystemExit) as exc:
        demo.main(["--help"])
    assert exc.value.code == 0 and "usage: python -m ubvms_gym.demo" in capsys.readouterr().out


def test_12_leaderboard_models_that_is_a_file_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = PRETRAINED / "ppo__s0.pt"
    err = exit_2(leaderboard.main, ["--models", str(path), "--out", str(tmp_path / "o")], capsys)
    assert f"--models {path}: is a file, not a folder" in err  # 5b5899f: "no such folder"


@pytest.mark.parametrize("argv", [["--out", ""], ["--out="], ["--hyperparams", ""]])
def test_12_train_refuses_an_empty_path(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    flag = argv[0].rstrip("=")
    err = exit_2(train.parse_args, argv, capsys)  # 5b5899f: '' was the current folder
    assert (
        err.strip()
        == f"train.py: error: {flag} '': names no file or folder (it would mean the current folder); give a path"
    )


@pytest.mark.parametrize("seed", [1.5, -1, "7", [1, 2], True])
def test_12_sb3_vec_env_seed_refuses_what_is_no_seed_at_once(seed: Any) -> None:
    from ubvms_gym.envs.sb3 import SB3VecEnv

    venv = SB3VecEnv(2)
    with pytest.raises(ValueError, match=rf"^seed must be an integer >= 0 or None, got {re.escape(repr(seed))}$"):
        venv.seed(seed)  # 5b5899f: taken, failing (or not) at the next reset
    assert venv.seed(np.int64(3)) == [3, 4]


def test_12_a_number_yaml_reads_as_a_string_gets_a_hint(tmp_path: Path) -> None:
    hp = tmp_path / "hp.yml"
    hp.write_text(f"{STATION}:\n  n_timesteps: 600\n  n_envs: 1\n  learning_rate: 1e-5\n")
    entry = training.load_hyperparams(hp, STATION)
    with pytest.raises(
        ValueError, match=r"got '1e-5' \(a string: YAML 1\.1 reads 1e-5 as one; write 1\.0e-5 for a number\)$"
    ):
        training.sb3_kwargs("ppo", entry, hp)
    hp.write_text(f"{STATION}:\n  n_timesteps: 600\n  n_envs: 1\n  learning_rate: 1.0e-5\n")
    assert training.sb3_kwargs("ppo", training.load_hyperparams(hp, STATION), hp)["learning_rate"] == 1e-5
