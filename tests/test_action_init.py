"""``action_init``: a plain agent's initial mean action (agents.training.init_action_mean)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from stable_baselines3 import PPO, SAC

import ubvms_gym  # noqa: F401  (registers the env)
from agents.training import Args, init_action_mean, resolve

GAIT = [1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.25, 0.0, 1.0, 1.0, 0.5, 0.0, 1.0, 1.0, 0.75, 0.0]


@pytest.mark.parametrize(("algo", "values"), [(PPO, GAIT), (SAC, [0.9 * v for v in GAIT])])
def test_the_policy_starts_at_the_given_action_whatever_the_observation(algo: type, values: list[float]) -> None:
    env = gym.make("UBVMS-Station-v0", action_mode="flipper", thrust_model="flapping")
    model = algo("MlpPolicy", env, seed=0, device="cpu", **({"learning_starts": 0} if algo is SAC else {}))
    init_action_mean(model, values)
    obs = np.random.default_rng(0).normal(0.0, 3.0, (5, 15)).astype(np.float32)
    act, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(act, np.tile(values, (5, 1)), rtol=0, atol=1e-6)
    env.close()


def _args(tmp_path: Path, algo: str, entry: dict, residual: str | None = None) -> Args:
    env_id = "UBVMS-StationResidual-v0" if residual else "UBVMS-Station-v0"
    path = tmp_path / "hp.yml"
    path.write_text(yaml.safe_dump({env_id: entry}))
    return Args(algo=algo, residual=residual, hyperparams=path, out=tmp_path, progress=False)


def test_action_init_is_checked_against_the_interface_the_algorithm_and_the_residual(tmp_path: Path) -> None:
    entry = {"n_timesteps": 10, "n_envs": 1, "env_kwargs": {"action_mode": "flipper"}, "action_init": GAIT}
    assert resolve(_args(tmp_path, "ppo", entry))["entry"]["action_init"] == GAIT
    with pytest.raises(ValueError, match="action_init: 16 values, but action_mode 'wrench' has 3 actions"):
        resolve(_args(tmp_path, "ppo", {**entry, "env_kwargs": {"action_mode": "wrench"}}))
    with pytest.raises(ValueError, match=r"SAC squashes its actions by tanh, so each value must be inside \(-1, 1\)"):
        resolve(_args(tmp_path, "sac", entry))
    with pytest.raises(ValueError, match="a residual starts at its expert"):
        resolve(_args(tmp_path, "ppo", entry, residual="dobc_mpc"))
    with pytest.raises(ValueError, match="action_init"):
        resolve(_args(tmp_path, "ppo", {**entry, "action_init": [2.0] * 16}))
