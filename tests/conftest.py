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
    return "UBVMS-Track-v0" if task_of(card) == "track" else "UBVMS-Station-v0"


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
