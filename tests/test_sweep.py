"""Sweeps and multi-seed training on Optuna, many workers on one study database.

Real processes against real databases (SQLite, and a PostgreSQL 15 server started here): workers
share the requested number of tiny trials, none runs twice, a SIGKILLed worker's trial becomes FAIL
after the heartbeat's grace period and a restarted worker finishes the study. Bad inputs are named.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from agents import training

optuna = pytest.importorskip("optuna", reason="the sweep extra is not installed: pip install -e '.[sweep]'")

ROOT = Path(__file__).resolve().parents[1]

from agents import sweep  # noqa: E402

PG_BIN = Path("/usr/lib/postgresql/15/bin")
#: A tiny residual PPO entry: 6 sub-envs (one per train scenario) x 64 steps a rollout, short episodes.
TINY = {
    "n_timesteps": 768,
    "n_envs": 1,
    "normalize": True,
    "env_kwargs": {"action_mode": "wrench", "max_episode_steps": 40},
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 2,
    "policy_kwargs": {"net_arch": [16, 16]},
}
SPACE = {
    "learning_rate": {"type": "float", "low": 1.0e-5, "high": 1.0e-3, "log": True},
    "gamma": {"type": "float", "low": 0.9, "high": 0.999},
    "env_kwargs.residual_scale": {"type": "float", "low": 0.1, "high": 0.5},
}


def _files(tmp_path: Path, space: dict[str, Any] | None = None) -> tuple[Path, Path]:
    hp, sp = tmp_path / "tiny.yml", tmp_path / "space.yml"
    hp.write_text(yaml.safe_dump({"UBVMS-StationResidual-v0": TINY}))
    sp.write_text(yaml.safe_dump(SPACE if space is None else space))
    return hp, sp


#: Seconds without a heartbeat (every 1 s) before a trial counts as dead. 3 s was too short on a
#: loaded machine (two full suites at once): a live worker's trial went stale and the study broke.
GRACE = "8"


def _cmd(tmp_path: Path, storage: str, study: str, *extra: str, files: bool = True) -> list[str]:
    hp, sp = _files(tmp_path)
    return [
        sys.executable, "-m", "agents.sweep", "--study", study, "--storage", storage, "--algo", "ppo", "--residual",
        *(["--hyperparams", str(hp), "--space", str(sp)] if files else []), "--eval-freq", "384",
        "--out", str(tmp_path / "out"), "--heartbeat-interval", "1", "--grace-period", GRACE, "--no-progress", *extra,
    ]  # fmt: skip


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT)


def _wait(proc: subprocess.Popen, log: Path, timeout: float = 300) -> None:
    assert proc.wait(timeout=timeout) == 0, log.read_text()[-3000:]


def _trials(storage: str, study: str) -> list[Any]:
    return optuna.load_study(study_name=study, storage=storage).get_trials()


def _kill_mid_trial_then_finish(tmp_path: Path, storage: str, n: int = 4) -> None:
    """Two workers; one SIGKILLed while its trial runs; a restarted worker and the other finish the study."""
    cmd = _cmd(tmp_path, storage, "s", "--trials", str(n))
    victim, other = _start(cmd, tmp_path / "w1.log"), _start(cmd, tmp_path / "w2.log")
    killed = None
    deadline = time.monotonic() + 240
    while killed is None and time.monotonic() < deadline:
        time.sleep(0.2)
        try:
            running = [t for t in _trials(storage, "s") if t.state.name == "RUNNING"]
        except KeyError:  # the study is not created yet
            continue
        mine = [t for t in running if t.user_attrs.get("host", "").endswith(f":{victim.pid}")]
        if mine:
            victim.send_signal(signal.SIGKILL)
            victim.wait()
            killed = mine[0].number
    assert killed is not None, "the first worker never ran a trial"
    restarted = _start(cmd, tmp_path / "w3.log")
    _wait(other, tmp_path / "w2.log")
    _wait(restarted, tmp_path / "w3.log")

    trials = {t.number: t for t in _trials(storage, "s")}
    assert trials[killed].state.name == "FAIL"
    ran = [t for t in trials.values() if t.state.name in ("COMPLETE", "PRUNED")]
    assert len(ran) == n, [(t.number, t.state.name) for t in trials.values()]
    # No trial number or parameter set ran twice: one run folder per trial, distinct parameters.
    assert len({t.user_attrs["run_dir"] for t in ran}) == n
    assert all(Path(t.user_attrs["run_dir"]).name == f"trial_{t.number}" for t in ran)
    assert len({json.dumps(t.params, sort_keys=True) for t in ran}) == n
    # Any other failed trial is one a worker refused (the study had its trials), and says so.
    assert all(
        "not run" in t.user_attrs.get("note", "")
        for t in trials.values()
        if t.state.name == "FAIL" and t.number != killed
    )
    assert {t.user_attrs["host"].rsplit(":", 1)[1] for t in ran} <= {str(other.pid), str(restarted.pid)}
    # The trials' scores are their runs' last evaluations (SB3's evaluations.npz, train.py's layout).
    import numpy as np

    for t in ran:
        if t.state.name == "COMPLETE":
            ev = np.load(Path(t.user_attrs["run_dir"]) / "eval" / "evaluations.npz")
            assert t.value == pytest.approx(float(ev["results"][-1].mean()))
            assert list(t.intermediate_values) == [int(s) for s in ev["timesteps"]]
            assert (Path(t.user_attrs["run_dir"]) / "tb").is_dir()


@pytest.mark.slow
def test_sqlite_workers_share_the_study_survive_a_kill_and_train_the_seeds(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'sweeps.db'}"
    _kill_mid_trial_then_finish(tmp_path, storage)

    # The results: best.yml is a file train.py reads; the summary has every trial.

    study = optuna.load_study(study_name="s", storage=storage)
    folder = tmp_path / "out" / "s"
    best = training.load_hyperparams(folder / "best.yml", "UBVMS-StationResidual-v0")
    assert best["learning_rate"] == study.best_trial.params["learning_rate"]
    assert best["env_kwargs"]["residual_scale"] == study.best_trial.params["env_kwargs.residual_scale"]
    rows = (folder / "summary.csv").read_text().splitlines()
    assert len(rows) == 1 + len(study.trials) and rows[0].startswith("number,state,score,duration_s,host,")
    assert (folder / "history.png").stat().st_size > 0
    assert (folder / "importance.png").stat().st_size > 0

    # Seeds mode: two workers train the best configuration once per seed, as queued trials.
    cmd = _cmd(tmp_path, storage, "s", "--seeds", "0", "1", "2", "--timesteps", "384", files=False)
    a, b = _start(cmd, tmp_path / "s1.log"), _start(cmd, tmp_path / "s2.log")
    _wait(a, tmp_path / "s1.log")
    _wait(b, tmp_path / "s2.log")
    done = [t for t in _trials(storage, "s/seeds") if t.state.name == "COMPLETE"]
    assert sorted(t.params["seed"] for t in done) == [0, 1, 2]
    for t in done:
        config = yaml.safe_load((Path(t.user_attrs["run_dir"]) / "config.yaml").read_text())
        assert (
            config["args"]["seed"] == t.params["seed"]
            and Path(t.user_attrs["run_dir"]).name == f"seed_{t.params['seed']}"
        )
        assert config["entry"]["learning_rate"] == study.best_trial.params["learning_rate"]
    assert (folder / "seeds" / "summary.md").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def postgres() -> Iterator[str]:
    """A PostgreSQL 15 server on a free port and a temporary data folder; its URL. Stopped afterwards."""
    if not (PG_BIN / "initdb").exists():
        pytest.skip(f"PostgreSQL 15 is not installed ({PG_BIN}/initdb missing; apt-get install postgresql-15)")
    # PostgreSQL refuses to run as root: as root, run it as the postgres user on a folder it owns.
    as_user = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
    home = Path(tempfile.mkdtemp(prefix="ubvms-pg-"))
    if as_user:
        shutil.chown(home, "postgres", "postgres")
    data, port = home / "data", _free_port()
    run = lambda *cmd: subprocess.run([*as_user, *cmd], check=True, capture_output=True, text=True)  # noqa: E731
    run(str(PG_BIN / "initdb"), "-D", str(data), "-U", "postgres", "--auth=trust")
    opts = f"-p {port} -k {home} -c listen_addresses=127.0.0.1"
    run(str(PG_BIN / "pg_ctl"), "-D", str(data), "-o", opts, "-l", str(home / "log"), "-w", "start")
    try:
        run(str(PG_BIN / "createdb"), "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "optuna")
        yield f"postgresql+psycopg2://postgres@127.0.0.1:{port}/optuna"
    finally:
        subprocess.run([*as_user, str(PG_BIN / "pg_ctl"), "-D", str(data), "-m", "immediate", "-w", "stop"])
        shutil.rmtree(home, ignore_errors=True)


@pytest.mark.slow
def test_postgresql_workers_share_the_study_and_survive_a_kill(tmp_path: Path, postgres: str) -> None:
    _kill_mid_trial_then_finish(tmp_path, postgres)


# ------------------------------------------------------------------------------------------------
# Bad input: named, exit 2, before any training


def _main_error(capsys: pytest.CaptureFixture, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        sweep.main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def _argv(tmp_path: Path, space: dict[str, Any] | None = None, storage: str | None = None) -> list[str]:
    hp, sp = _files(tmp_path, space)
    return [
        "--study", "bad", "--storage", storage or f"sqlite:///{tmp_path / 'db.sqlite'}", "--algo", "ppo",
        "--residual", "--hyperparams", str(hp), "--space", str(sp), "--eval-freq", "384", "--out",
        str(tmp_path / "out"), "--no-progress",
    ]  # fmt: skip


def test_an_unreachable_storage_is_named(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    url = f"postgresql://someone:secret@127.0.0.1:{_free_port()}/nowhere"
    err = _main_error(capsys, _argv(tmp_path, storage=url))
    assert "error: --storage postgresql://someone:***@127.0.0.1:" in err and "cannot open the study database" in err
    assert "secret" not in err and not (tmp_path / "out").exists()
    err = _main_error(capsys, _argv(tmp_path, storage="not a url"))
    assert "--storage 'not a url': not an SQLAlchemy database URL" in err


@pytest.mark.parametrize(
    "space, pattern",
    [
        ({"learning_rat": {"type": "float", "low": 0.1, "high": 0.2}}, r"unknown ppo hyperparameter\(s\) \['learning_rat'\]"),
        ({"env_kwargs.colour": {"type": "float", "low": 0.1, "high": 0.2}}, r"\['env_kwargs\.colour'\]"),
        ({"buffer_size": {"type": "int", "low": 1, "high": 9}}, r"unknown ppo hyperparameter\(s\) \['buffer_size'\]"),
        ({"learning_rate": {"type": "float", "low": 0.01, "high": 0.001}}, r"learning_rate empty range: low 0\.01 >= high 0\.001"),
        ({"n_epochs": {"type": "int", "low": 5, "high": 5}}, r"n_epochs empty range: low 5 >= high 5"),
        ({"gamma": {"type": "float", "low": 0.0, "high": 0.9, "log": True}}, r"gamma log: true needs low > 0"),
        ({"gamma": {"type": "normal", "low": 0.9, "high": 0.99}}, r"gamma has unknown type 'normal'; valid: \['float', 'int', 'categorical'\]"),
        ({"gamma": {"type": "float", "low": "0.9", "high": 0.99}}, r"gamma\.low must be a number, got '0\.9'"),
        ({"n_epochs": {"type": "categorical", "choices": []}}, r"n_epochs\.choices must be a non-empty list"),
        ({"batch_size": {"type": "categorical", "choices": [64, "big"]}}, r"batch_size = 'big': ppo hyperparameter 'batch_size' must be of type"),
    ],
)  # fmt: skip
def test_a_bad_search_space_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture, space: dict[str, Any], pattern: str
) -> None:
    import re

    err = _main_error(capsys, _argv(tmp_path, space))
    assert re.search(r"agents\.sweep: error: .*space\.yml: .*" + pattern, err), err
    assert not (tmp_path / "out").exists() and not (tmp_path / "db.sqlite").exists()


def test_a_study_with_another_search_space_is_named(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # A worker whose timeout has passed before its first trial creates the study and trains nothing.
    assert sweep.main([*_argv(tmp_path), "--timeout", "1e-9"]) == 0
    other = {**SPACE, "gamma": {"type": "float", "low": 0.8, "high": 0.999}}
    err = _main_error(capsys, _argv(tmp_path, other))
    assert "study 'bad' in sqlite:///" in err and "exists with another search space" in err
    has, gives = err.split("it has ", 1)[1].split(", this command gives ", 1)
    assert '"gamma":{"high":0.999,"log":false,"low":0.9,"type":"float"}' in has  # the study's own
    assert '"gamma":{"high":0.999,"log":false,"low":0.8,"type":"float"}' in gives  # this command's
    assert not list((tmp_path / "out" / "bad").glob("trial_*"))


def test_out_of_range_flags_exit_2(capsys: pytest.CaptureFixture) -> None:
    for argv, text in [
        (["--study", "x", "--trials", "0"], "--trials must be >= 1, got 0"),
        (["--study", "x", "--seeds", "1", "1"], "--seeds has a seed twice: [1, 1]"),
        (["--study", "x", "--heartbeat-interval", "5", "--grace-period", "5"], "--grace-period must exceed"),
        (["--study", "x", "--residual", "nope"], "--residual 'nope': unknown baseline"),
        (["--study", "x", "--seeds", "0", "--trials", "3"], "--seeds trains one configuration; drop --trials"),
    ]:
        assert text in _main_error(capsys, argv)


# ------------------------------------------------------------------------------------------------
# Results from a study's trials


def _study_with(trials: list[tuple[str, float | None, dict[str, float]]]) -> Any:
    from optuna.distributions import FloatDistribution

    study = optuna.create_study(study_name="r", storage="sqlite:///:memory:", direction="maximize")
    dist = {"gamma": FloatDistribution(0.9, 0.999), "learning_rate": FloatDistribution(1e-5, 1e-3, log=True)}
    for state, value, params in trials:
        entry = sweep.apply({**TINY, "gamma": 0.99}, params)
        study.add_trial(optuna.trial.create_trial(
            state=getattr(optuna.trial.TrialState, state), value=value, params=params,
            distributions={k: dist[k] for k in params},
            user_attrs={"entry": entry, "host": "m1:42", "run_dir": f"/elsewhere/trial_{len(study.trials)}"},
        ))  # fmt: skip
    return study


def test_results_of_a_study_one_complete_trial_says_why_no_importance(tmp_path: Path) -> None:

    study = _study_with([("COMPLETE", -2.5, {"gamma": 0.95, "learning_rate": 3e-4}), ("FAIL", None, {})])
    sweep.write_results(study, tmp_path, "UBVMS-StationResidual-v0", importance=True)
    best = training.load_hyperparams(tmp_path / "best.yml", "UBVMS-StationResidual-v0")
    assert best == {**TINY, "gamma": 0.95, "learning_rate": 3e-4}
    text = (tmp_path / "summary.md").read_text()
    assert "Trials: 1 complete, 1 fail." in text and "Best: trial 0, mean return -2.5000" in text
    assert "Parameter importance needs >= 2 complete trials (has 1): no importance.png." in text
    assert (tmp_path / "history.png").exists() and not (tmp_path / "importance.png").exists()
    rows = (tmp_path / "summary.csv").read_text().splitlines()
    assert rows == [
        "number,state,score,duration_s,host,gamma,learning_rate,run_dir,note",
        "0,COMPLETE,-2.5,0,m1:42,0.95,0.0003,/elsewhere/trial_0,",  # create_trial: start = end
        "1,FAIL,,0,m1:42,,,/elsewhere/trial_1,",
    ]


def test_results_of_a_study_rank_by_score_and_draw_the_importance(tmp_path: Path) -> None:
    study = _study_with([
        ("COMPLETE", -3.0, {"gamma": 0.91, "learning_rate": 1e-4}),
        ("COMPLETE", -1.0, {"gamma": 0.99, "learning_rate": 5e-4}),
        ("PRUNED", None, {"gamma": 0.95, "learning_rate": 2e-5}),
        ("COMPLETE", -2.0, {"gamma": 0.97, "learning_rate": 1e-5}),
    ])  # fmt: skip
    sweep.write_results(study, tmp_path, "UBVMS-StationResidual-v0", importance=True)
    best = yaml.safe_load((tmp_path / "best.yml").read_text())["UBVMS-StationResidual-v0"]
    assert (best["gamma"], best["learning_rate"]) == (0.99, 5e-4)
    assert "Best: trial 1, mean return -1.0000" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "importance.png").stat().st_size > 0


def test_a_pruned_trial_stops_at_the_evaluation_that_pruned_it(tmp_path: Path) -> None:
    """The pruner's verdict after the first evaluation ends training there; the run folder is complete."""

    class PruneAll(optuna.pruners.BasePruner):
        def prune(self, study: Any, trial: Any) -> bool:
            return True

    study = optuna.create_study(storage="sqlite:///:memory:", direction="maximize", pruner=PruneAll())
    trial = study.ask()
    args = sweep.SweepArgs(study="p", algo="ppo", residual="dobc_antsmc", eval_freq=384, progress=False)
    entry = {**TINY, "n_timesteps": 1536}  # 4 rollouts of 384 steps, evaluated after the first
    with pytest.raises(optuna.TrialPruned, match="pruned at step 384"):
        sweep.run_trial(trial, args, entry, tmp_path, "trial_0", seed=0)
    run = Path(trial.user_attrs["run_dir"])
    card = json.loads((run / "model.json").read_text())
    # SB3 evaluates inside the rollout collection, so the stop comes before that rollout's update.
    assert card["timesteps"] == 384 and card["updates"] == 0
    assert list(study.trials[0].intermediate_values) == [384]
    assert trial.user_attrs["note"] == "pruned at step 384"


@pytest.mark.slow
def test_a_sweep_on_train_wide_trains_there_and_records_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    db = f"sqlite:///{tmp_path / 'db.sqlite'}"
    args = [*_argv(tmp_path, storage=db)[:-1], "--trials", "1", "--pruner", "none", "--no-progress"]
    assert sweep.main([*args, "--suite", "train_wide"]) == 0
    study = optuna.load_study(study_name="bad", storage=db)
    assert json.loads(study.user_attrs["configuration"])["suite"] == "train_wide"
    (trial,) = [t for t in study.get_trials() if t.state.name == "COMPLETE"]
    card = json.loads((Path(trial.user_attrs["run_dir"]) / "model.json").read_text())
    assert card["train_suite"] == "train_wide"
    summary = (tmp_path / "out" / "bad" / "summary.md").read_text()
    assert "on the train_wide suite's evaluation episodes" in summary
    assert "train it with train.py --suite train_wide" in (tmp_path / "out" / "bad" / "best.yml").read_text()
    # The same study on the train suite is another configuration; a train-suite study records no
    # suite, as studies made before --suite did, so they are found again.
    err = _main_error(capsys, args)
    assert "exists with another configuration" in err
    assert sweep.main([*args[:1], "train_study", *args[2:], "--timeout", "1e-9"]) == 0
    made = optuna.load_study(study_name="train_study", storage=db)
    assert "suite" not in json.loads(made.user_attrs["configuration"])
