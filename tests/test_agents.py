"""train.py smoke runs, residual composition, load_policy round trip, crash-safe resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import agents
import baselines
from agents import training
from agents.residual import ResidualStationEnv
from agents.weights import save_weights

ROOT = Path(__file__).resolve().parents[1]

TINY = {
    "UBVMS-Station-v0": {"n_timesteps": 600, "n_envs": 1, "normalize": True, "env_kwargs": {"action_mode": "wrench"}},
    "UBVMS-StationResidual-v0": {
        "n_timesteps": 600,
        "n_envs": 1,
        "normalize": True,
        "env_kwargs": {"action_mode": "wrench", "expert": "dobc_antsmc", "residual_scale": 0.3},
    },
}
ALGO_KW = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [16, 16]}},
    "sac": {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "policy_kwargs": {"net_arch": [16, 16]}},
    "tqc": {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000,
            "policy_kwargs": {"net_arch": [16, 16], "n_quantiles": 5}},
}  # fmt: skip


def _tiny_yaml(tmp_path: Path, algo: str) -> Path:
    data = {k: {**v, **ALGO_KW[algo]} for k, v in TINY.items()}
    path = tmp_path / f"{algo}.yml"
    path.write_text(yaml.safe_dump(data))
    return path


def _train(tmp_path: Path, *args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(ROOT / "train.py"), "--out", str(tmp_path / "runs"), "--no-progress", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def _run_dir(tmp_path: Path) -> Path:
    (run,) = (tmp_path / "runs").iterdir()
    return run


@pytest.mark.slow
@pytest.mark.parametrize(
    "algo,residual",
    [("ppo", False), ("sac", False), ("sac", True), ("tqc", False)],  # a residual is algorithm-agnostic
)
def test_train_smoke_run_writes_model_card_config_and_command(tmp_path: Path, algo: str, residual: bool) -> None:
    extra = ["--residual"] if residual else []
    res = _train(
        tmp_path, "--algo", algo, "--hyperparams", str(_tiny_yaml(tmp_path, algo)), "--eval-freq", "300", *extra
    )
    assert res.returncode == 0, res.stderr[-3000:]
    run = _run_dir(tmp_path)
    for name in ("model.zip", "model.json", "config.yaml", "command.txt", "checkpoints/last.zip"):
        assert (run / name).stat().st_size > 0, name
    card = json.loads((run / "model.json").read_text())
    assert card["algo"] == algo and card["timesteps"] >= 600 and card["expert"] == ("dobc_antsmc" if residual else None)
    assert "train.py" in (run / "command.txt").read_text()
    assert (run / "eval" / "evaluations.npz").exists()
    policy = agents.load_policy(run / "model.zip")
    obs, _ = gym.make("UBVMS-Station-v0", action_mode="wrench").reset(seed=0)
    act, _ = policy.predict(obs)
    assert act.shape == (3,) and np.all(np.abs(act) <= 1)


def _zero_residual_model(tmp_path: Path) -> Path:
    from stable_baselines3 import SAC

    env = ResidualStationEnv(action_mode="wrench")
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    training.zero_init_actor(model)
    path = tmp_path / "res.zip"
    model.save(path)
    save_weights(model.policy, path.with_suffix(".pt"))
    card = {"algo": "sac", "env_kwargs": {"action_mode": "wrench"}, "expert": "dobc_antsmc", "residual_scale": 0.3,
            "policy_kwargs": {"net_arch": [8]}}  # fmt: skip
    path.with_suffix(".json").write_text(json.dumps(card))
    return path


def test_zero_residual_reproduces_the_expert_actions_exactly(tmp_path: Path) -> None:
    policy = agents.load_policy(_zero_residual_model(tmp_path))
    env = gym.make("UBVMS-Station-v0", action_mode="wrench", scenario="test_waves_noise")
    expert = baselines.make("dobc_antsmc", env)
    obs, _ = env.reset(seed=3)
    start = True
    for _ in range(80):
        a_pol, _ = policy.predict(obs, episode_start=np.array([start]))
        a_exp, _ = expert.predict(obs, episode_start=np.array([start]))
        np.testing.assert_array_equal(a_pol, a_exp)
        start = False
        obs, *_ = env.step(a_exp)


@pytest.mark.parametrize(
    "residual_id,env_id,scenario,obs_dim",
    [
        ("UBVMS-StationResidual-v0", "UBVMS-Station-v0", "test_gm_current", 15),
        ("UBVMS-TrackResidual-v0", "UBVMS-Track-v0", "track_test_circle_current", 30),
    ],
)
def test_residual_env_with_zero_residual_steps_like_the_expert(
    residual_id: str, env_id: str, scenario: str, obs_dim: int
) -> None:
    env = gym.make(residual_id, action_mode="wrench", scenario=scenario)
    base = gym.make(env_id, action_mode="wrench", scenario=scenario)
    expert = baselines.make("dobc_antsmc", base)
    aug, _ = env.reset(seed=1)
    obs, _ = base.reset(seed=1)
    assert aug.shape == (obs_dim + 6,)
    np.testing.assert_array_equal(aug[:obs_dim], obs)
    for k in range(30):
        a, _ = expert.predict(obs, episode_start=np.array([k == 0]))
        np.testing.assert_array_equal(aug[obs_dim : obs_dim + 3], a)
        aug, r1, *_ = env.step(np.zeros(3, dtype=np.float32))
        obs, r2, *_ = base.step(a)
        assert r1 == r2


def test_resume_rejects_flags_it_would_ignore_and_load_policy_rejects_another_action_mode(tmp_path: Path) -> None:
    res = _train(tmp_path, "--resume", str(tmp_path), "--timesteps", "10")
    assert res.returncode == 2 and "drop --timesteps" in res.stderr
    env = gym.make("UBVMS-Station-v0", action_mode="flipper")
    with pytest.raises(ValueError, match="trained with action_mode='wrench', the env has action_mode='flipper'"):
        agents.load_policy(ROOT / "tests" / "data" / "legacy" / "ppo_residual.pt", env)


def test_load_policy_round_trip_gives_the_same_actions(tmp_path: Path) -> None:
    res = _train(
        tmp_path, "--algo", "ppo", "--hyperparams", str(_tiny_yaml(tmp_path, "ppo")), "--eval-freq", "0", "--residual"
    )
    assert res.returncode == 0, res.stderr[-3000:]
    run = _run_dir(tmp_path)
    a, b = agents.load_policy(run / "model.zip"), agents.load_policy(run / "model.zip")
    venv = gym.make_vec("UBVMS-Station-v0", num_envs=4, vectorization_mode="vector_entry_point", action_mode="wrench")
    obs, _ = venv.reset(seed=0)
    start = np.ones(4, dtype=bool)
    for _ in range(20):
        xa, _ = a.predict(obs, episode_start=start)
        xb, _ = b.predict(obs, episode_start=start)
        np.testing.assert_array_equal(xa, xb)
        start[:] = False
        obs, *_ = venv.step(xa)
    assert not np.allclose(xa, 0.0)


@pytest.mark.slow
def test_sigkill_then_resume_continues_the_step_count_from_the_last_checkpoint(tmp_path: Path) -> None:
    yml = _tiny_yaml(tmp_path, "ppo")
    data = yaml.safe_load(yml.read_text())
    data["UBVMS-Station-v0"].update(n_timesteps=60000, n_steps=256, batch_size=256)
    yml.write_text(yaml.safe_dump(data))
    cmd = [sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "--hyperparams", str(yml), "--out", str(tmp_path / "runs"),
           "--no-progress", "--eval-freq", "0", "--checkpoint-freq", "3000"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 180
    progress = None
    while time.time() < deadline:
        runs = list((tmp_path / "runs").glob("*/checkpoints/progress.json")) if (tmp_path / "runs").exists() else []
        if runs and json.loads(runs[0].read_text())["num_timesteps"] >= 6000:
            progress = runs[0]
            break
        time.sleep(0.05)
    assert progress is not None, "no checkpoint appeared"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    killed_at = json.loads(progress.read_text())["num_timesteps"]
    assert killed_at < 60000
    run = progress.parents[1]
    assert not (run / "model.zip").exists()
    res = subprocess.run([sys.executable, str(ROOT / "train.py"), "--resume", str(run), "--no-progress"], cwd=ROOT,
                         capture_output=True, text=True, timeout=240)  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    resumed_at = int(res.stderr.split("at step ")[1].split()[0])
    assert resumed_at >= killed_at  # only the steps since the last checkpoint are lost
    card = json.loads((run / "model.json").read_text())
    assert card["timesteps"] >= 60000
    assert not list(run.glob("checkpoints/.*"))  # no temporary files left behind


def test_ship_and_model_card_read_the_run_and_the_generated_leaderboard(tmp_path: Path) -> None:
    from agents import cards

    model = _zero_residual_model(tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    card = {"algo": "sac", "env_id": "UBVMS-StationResidual-v0", "env_kwargs": {"action_mode": "wrench"}, "expert": "dobc_antsmc",
            "residual_scale": 0.3, "seed": 4, "timesteps": 1234, "wall_time_s": 90.0, "command": "python train.py --algo sac",
            "policy_kwargs": {"net_arch": [8]}}  # fmt: skip
    (run / "model.zip").write_bytes(model.read_bytes())
    (run / "model.pt").write_bytes(model.with_suffix(".pt").read_bytes())
    (run / "model.json").write_text(json.dumps(card))
    dest = tmp_path / "pretrained"
    cards.ship(run, "mine", best=False, dest=dest)
    assert agents.load_policy(dest / "mine.zip") is not None
    stat = {"mean": -1.5, "std": 0.2, "n": 3, "n_total": 3}
    results = {"suite": "test", "seeds": [0, 1, 2], "ranking": ["mine", "dobc_antsmc"],
               "aggregate": {n: {m: stat for m in cards.CARD_METRICS} for n in ("mine", "dobc_antsmc")}}  # fmt: skip
    (tmp_path / "results.json").write_text(json.dumps(results))
    (md,) = cards.write_cards(tmp_path, dest=dest)
    text = md.read_text()
    assert "Rank 1 of 2." in text and "timesteps: 1,234" in text and "1.5 min" in text and "seed 4" in text
    assert "| `mine` | -1.5 ± 0.2 |" in text and "python train.py --algo sac" in text
    with pytest.raises(ValueError, match="no best_model.zip"):
        cards.ship(run, "x", best=True, dest=dest)


def test_each_card_is_written_from_the_results_of_its_own_track(tmp_path: Path) -> None:
    from agents import cards

    dest = tmp_path / "pretrained"
    dest.mkdir()
    base = {"algo": "ppo", "env_id": "UBVMS-Station-v0", "seed": 0, "timesteps": 10, "wall_time_s": 6.0,
            "command": "python train.py --algo ppo"}  # fmt: skip
    (dest / "wrench__s0.json").write_text(json.dumps({**base, "env_kwargs": {"action_mode": "wrench"}}))
    flapping = {"action_mode": "flipper", "thrust_model": "flapping"}
    (dest / "gait__s0.json").write_text(json.dumps({**base, "env_kwargs": flapping}))
    stat = {"mean": -1.0, "std": 0.1, "n": 3, "n_total": 3}
    for folder, name, track in (("results", "wrench", None), ("results_flipper_flapping", "gait", flapping)):
        (tmp_path / folder).mkdir()
        results = {"suite": "test", "seeds": [0], "ranking": [name],
                   "aggregate": {name: {m: stat for m in cards.CARD_METRICS}}, **({"track": track} if track else {})}  # fmt: skip
        (tmp_path / folder / "results.json").write_text(json.dumps(results))
    folders = [tmp_path / "results", tmp_path / "results_flipper_flapping"]
    written = {p.stem: p.read_text() for p in cards.write_cards(folders, dest=dest)}
    assert "Rank 1 of 1." in written["gait__s0"] and "Rank 1 of 1." in written["wrench__s0"]
    with pytest.raises(ValueError, match="gait__s0.json: its agent is scored on the track"):
        cards.write_cards(folders[:1], dest=dest)
    with pytest.raises(ValueError, match="no results.json in .*nowhere.*: run leaderboard.py for that track first"):
        cards.write_cards([*folders, tmp_path / "nowhere"], dest=dest)


def test_a_seeded_models_card_shows_its_configurations_row_and_relative_score() -> None:
    from agents.cards import card_markdown

    card = {
        "algo": "ppo",
        "env_id": "UBVMS-Station-v0",
        "seed": 2,
        "timesteps": 10,
        "wall_time_s": 60.0,
        "command": "c",
    }
    stat = {"mean": -2.0, "std": 0.1, "n": 3, "n_total": 3}
    other = {"mean": -3.0, "std": 0.1, "n": 3, "n_total": 3}
    results = {
        "suite": "test", "seeds": [0, 1, 2], "ranking": ["mpc", "ppo", "dobc_antsmc"],
        "aggregate": {"ppo": dict.fromkeys(cards_metrics(), stat), "mpc": dict.fromkeys(cards_metrics(), other),
                      "dobc_antsmc": dict.fromkeys(cards_metrics(), other)},
        "relative_score": {"reference": {"a": "mpc"},
                           "entrants": {"ppo": {"iqm": 0.95, "ci": [0.9, 1.01], "p_improvement": 0.4, "training_seeds": 3}}},
    }  # fmt: skip
    text = card_markdown("ppo__s2", card, results)
    assert "Training seed 2 of configuration `ppo`" in text and "Rank 2 of 3." in text
    assert "Relative score IQM 0.950 [0.900, 1.010], P(improvement) 0.40" in text and "(3 training seed(s))" in text
    rows = [line.split(" |")[0] for line in text.splitlines() if line.startswith("| `")]
    assert rows == ["| `ppo`", "| `mpc`", "| `dobc_antsmc`"]


def cards_metrics() -> tuple[str, ...]:
    from agents.cards import CARD_METRICS

    return CARD_METRICS


def test_a_model_renamed_to_its_seed_0_still_loads_by_its_old_name_with_a_warning(tmp_path: Path) -> None:
    path = _zero_residual_model(tmp_path)
    for suffix in (".zip", ".pt", ".json"):
        path.with_suffix(suffix).rename(tmp_path / f"res__s0{suffix}")
    obs = np.zeros((2, 15), dtype=np.float32)
    with pytest.warns(
        DeprecationWarning,
        match=r"res.pt is gone: configuration 'res' ships training seeds res__sK; loading res__s0.pt",
    ):
        old = agents.load_policy(tmp_path / "res.pt")
    new = agents.load_policy(tmp_path / "res__s0.pt")
    np.testing.assert_array_equal(old.predict(obs)[0], new.predict(obs)[0])
    with pytest.raises(ValueError, match="no model card"):
        agents.load_policy(tmp_path / "other.pt")


def test_a_runs_recorded_command_is_what_a_user_types_at_the_root() -> None:
    from agents.commands import ROOT, command_line

    assert (
        command_line([str(ROOT / "train.py"), "--algo", "ppo", "--seed", "1"]) == "python train.py --algo ppo --seed 1"
    )
    assert command_line([str(ROOT / "agents" / "sweep.py"), "--study", "a b"]) == "python -m agents.sweep --study 'a b'"
    assert command_line(["/elsewhere/x.py", "--y"]) == "python /elsewhere/x.py --y"
    # Path flags typed in a sub-directory are recorded as seen from the root (absolute outside it).
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT / "agents")
        cmd = command_line(
            [str(ROOT / "train.py"), "--hyperparams", "hyperparams/sac.yml", "--out=../runs", "--seed", "2"]
        )
        assert cmd == "python train.py --hyperparams agents/hyperparams/sac.yml --out=runs --seed 2"
        mp.chdir("/tmp")
        assert (
            command_line([str(ROOT / "train.py"), "--resume", "r"])
            == f"python train.py --resume {Path('/tmp/r').resolve()}"
        )
        assert command_line([str(ROOT / "train.py"), "--out", "r"], paths=False) == "python train.py --out r"
    from agents.cards import typed_command  # what `cards ship` writes from an older card's command

    old = f"/opt/py/bin/python3.11 {ROOT}/agents/sweep.py --study s --seeds 0 1"
    assert typed_command(old) == "python -m agents.sweep --study s --seeds 0 1"
    assert typed_command("python -m agents.sweep --study s") == "python -m agents.sweep --study s"


@pytest.mark.slow
def test_a_run_on_the_wide_train_distribution_records_it_and_evaluates_six_episodes(tmp_path: Path) -> None:
    from agents.training import suite_factor

    assert suite_factor("train") == 1 and suite_factor("train_wide") == 6  # the same totals either way
    res = _train(tmp_path, "--algo", "ppo", "--hyperparams", str(_tiny_yaml(tmp_path, "ppo")), "--eval-freq", "300",
                 "--suite", "train_wide")  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    run = _run_dir(tmp_path)
    assert json.loads((run / "model.json").read_text())["train_suite"] == "train_wide"
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["args"]["suite"] == "train_wide" and config["n_envs"] == 6  # the file's n_envs 1, x6
    evals = np.load(run / "eval" / "evaluations.npz")
    assert evals["results"].shape[1] == 12  # SB3's 2 x six sub-envs of the one scenario
    bad = _train(tmp_path, "--algo", "ppo", "--suite", "test")
    assert bad.returncode == 2 and "--suite" in bad.stderr and "test" in bad.stderr
