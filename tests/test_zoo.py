"""RL Zoo takes every id that trains: each has an entry in agents/hyperparams/{ppo,sac}.yml (the
project's own check of it passes), and ``rl_zoo3.train`` then ``rl_zoo3.enjoy`` run on a plain and a
residual id (the ``zoo`` extra, which ``make install`` installs)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agents import training

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("algo", ["ppo", "sac"])
@pytest.mark.parametrize("env_id", sorted(set(training.ENV_IDS.values())))
def test_every_training_id_has_a_zoo_entry_the_project_accepts(algo: str, env_id: str) -> None:
    entry = training.load_hyperparams(training.HYPERPARAMS / f"{algo}.yml", env_id)
    residual = "Residual" in env_id
    assert entry["n_timesteps"] > 0 and ("expert" in entry["env_kwargs"]) == residual


def _zoo(module: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", f"rl_zoo3.{module}", *args], cwd=ROOT, capture_output=True, text=True, timeout=600
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env_id", "package"), [("UBVMS-Track-v0", "ubvms_gym"), ("UBVMS-InterventionResidual-v0", "agents")]
)
def test_rl_zoo_trains_and_enjoys_an_id(tmp_path: Path, env_id: str, package: str) -> None:
    common = ["--algo", "ppo", "--env", env_id, "--gym-packages", package, "-f", str(tmp_path)]
    small = ["--hyperparams", "n_envs:1", "n_steps:128", "batch_size:64"]
    conf = ["--conf-file", str(training.HYPERPARAMS / "ppo.yml")]
    out = _zoo("train", *common, *conf, "-n", "256", "--eval-freq", "-1", "--seed", "0", *small)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "ppo" / f"{env_id}_1" / f"{env_id}.zip").is_file()
    out = _zoo("enjoy", *common, "-n", "60", "--no-render", "--exp-id", "1")
    assert out.returncode == 0, out.stderr[-2000:]
