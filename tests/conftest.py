"""Shared helpers of the residual tests: a tiny residual PPO run of train.py."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def shipped_env_id(folder: Path, name: str) -> str:
    """The base env id of the task the shipped model ``name``'s card was trained on."""
    import json

    from agents.cards import task_of

    card = json.loads((folder / f"{name}.json").read_text())
    return {"track": "UBVMS-Track-v0", "intervention": "UBVMS-Intervention-v0"}.get(task_of(card), "UBVMS-Station-v0")


def shipped_obs_kwargs(folder: Path, name: str) -> dict:
    """The env keywords of the shipped model ``name``'s card that shape its observation (the fin
    phase, the track's look-ahead): its env's observation is the one the model reads."""
    import json

    card = json.loads((folder / f"{name}.json").read_text())
    return {k: v for k, v in card.get("env_kwargs", {}).items() if k in ("observe_phase", "lookahead")}


def shipped_one_seed_each(folder: Path) -> tuple[str, ...]:
    """The lowest training seed's model name of each configuration shipped in ``folder`` (sorted):
    tests of every shipped configuration, new ones included, without a hand-kept list."""
    from agents.cards import configuration

    first: dict[str, tuple[int, str]] = {}
    for path in folder.glob("*.pt"):
        conf, seed = configuration(path.stem)
        first[conf] = min(first.get(conf, (seed or 0, path.stem)), (seed or 0, path.stem))
    names = tuple(sorted(name for _, name in first.values()))
    assert names, f"no shipped model in {folder}"
    return names


#: A tiny residual PPO entry (one sub-env per train scenario, one epoch a rollout).
TINY_RESIDUAL = {
    "n_timesteps": 384, "n_envs": 1, "normalize": True, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
    "policy_kwargs": {"net_arch": [16, 16]}, "env_kwargs": {"action_mode": "wrench", "expert": "dobc_antsmc"},
}  # fmt: skip


@pytest.fixture
def train_residual(tmp_path: Path) -> Callable[..., subprocess.CompletedProcess]:
    """``train_residual(**env_kwargs)``: train.py on ``TINY_RESIDUAL`` with these extra ``env_kwargs``,
    into ``tmp_path/runs``."""

    def run(**env_kwargs: object) -> subprocess.CompletedProcess:
        entry = {**TINY_RESIDUAL, "env_kwargs": {**TINY_RESIDUAL["env_kwargs"], **env_kwargs}}
        hp = tmp_path / "hp.yml"
        hp.write_text(yaml.safe_dump({"UBVMS-StationResidual-v0": entry}))
        cmd = [sys.executable, str(ROOT / "train.py"), "--out", str(tmp_path / "runs"), "--no-progress", "--algo",
               "ppo", "--residual", "--hyperparams", str(hp), "--eval-freq", "0"]  # fmt: skip
        return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240)

    return run


def train_task_residual(tmp_path: Path, residual_env_id: str, suite: str, expert: str, scale: float) -> Path:
    """train.py: a tiny residual PPO (600 steps) on ``expert`` for ``residual_env_id`` on ``suite``;
    returns the run folder (its ``model.pt`` and card ``model.json``)."""
    entry = {**TINY_RESIDUAL, "n_timesteps": 600, "env_kwargs": {"action_mode": "wrench", "expert": expert,
                                                                 "residual_scale": scale}}  # fmt: skip
    hp = tmp_path / "ppo.yml"
    hp.write_text(yaml.safe_dump({residual_env_id: entry}))
    cmd = [sys.executable, "train.py", "--algo", "ppo", "--residual", expert, "--suite", suite,
           "--hyperparams", str(hp), "--eval-freq", "0", "--out", str(tmp_path / "runs"), "--no-progress"]  # fmt: skip
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    (run_dir,) = (tmp_path / "runs").iterdir()
    return run_dir


def check_task_residual(run_dir: Path, task: str, env_id: str) -> None:
    """The run's model acts within [-1, 1] on ``env_id`` (wrench mode) and the station env refuses it."""
    import gymnasium as gym
    import numpy as np

    import agents

    policy = agents.load_policy(run_dir / "model.pt", gym.make(env_id, action_mode="wrench"))
    obs, _ = gym.make(env_id, action_mode="wrench").reset(seed=0)
    act, _ = policy.predict(obs)
    assert act.shape == (3,) and np.all(np.abs(act) <= 1)
    with pytest.raises(ValueError, match=f"trained on the {task} task, the env is the station task"):
        agents.load_policy(run_dir / "model.pt", gym.make("UBVMS-Station-v0", action_mode="wrench"))


def scored_episode(tmp_path: Path, task: str, scenario: str, entrants: list[str], name: str, seed: int) -> tuple:
    """``leaderboard.main`` on one scenario, seeds 0..seed, into ``tmp_path/lb``; returns its
    results.json, the row of baseline ``name`` at ``seed`` and the same episode by ``rollout.run``."""
    import json

    import baselines
    from ubvms_bench import leaderboard
    from ubvms_gym.eval.rollout import run

    out = tmp_path / "lb"
    argv = ["--task", task, "--scenarios", scenario, "--seeds", str(seed + 1), "--entrants", *entrants,
            "--out", str(out), "--no-progress", "--models", str(tmp_path)]  # fmt: skip
    assert leaderboard.main(argv) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["task"] == task and data["scenarios"] == [scenario]
    (row,) = [r for r in data["episodes"] if r["entrant"] == name and r["seed"] == seed]
    (tr,) = run(lambda env: baselines.make(name, env), scenario, [seed])
    return data, row, tr
