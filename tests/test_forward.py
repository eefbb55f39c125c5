"""The NumPy forward pass of shipped policies: SB3's deterministic action, the same in any batch."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import shipped_env_id, shipped_obs_kwargs, shipped_one_seed_each

from agents import load_policy
from agents.forward import NumpyActor
from agents.weights import build_policy

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"
SHIPPED = shipped_one_seed_each(PRETRAINED)


def _inner(policy: object) -> object:
    if hasattr(policy, "state"):  # a MemoryPolicy: its LearnedPolicy's network
        policy = policy.inner
    return policy.inner if hasattr(policy, "inner") else policy.model  # LearnedPolicy / ResidualPolicy


@pytest.mark.parametrize("name", SHIPPED)
def test_the_numpy_actor_is_sb3s_deterministic_action(name: str) -> None:
    inner = _inner(load_policy(PRETRAINED / f"{name}.pt"))
    obs = np.random.default_rng(0).normal(0.0, 2.0, size=(500, inner.actor.obs_dim)).astype(np.float32)
    x = inner.norm(obs) if inner.norm is not None else obs
    if inner.actor.recurrent:  # an episode's first step: the LSTM's zero state (SB3's, for episode_start)
        sb3, _ = inner.model.predict(x, None, np.ones(500, dtype=bool), deterministic=True)
        np.testing.assert_allclose(inner.actor.step(x, inner.actor.zero_state(500))[0], sb3, rtol=0, atol=5e-5)
        return
    sb3, _ = inner.model.predict(x, deterministic=True)  # torch, batched
    np.testing.assert_allclose(inner.actor(x), sb3, rtol=0, atol=5e-5)


@pytest.mark.parametrize(
    "algo,activation", [("ppo", "elu"), ("ppo", "leaky_relu"), ("sac", "tanh"), ("sac", None), ("tqc", None)]
)
def test_every_card_activation_matches_torch(algo: str, activation: str | None) -> None:
    card = {"algo": algo, "env_kwargs": {"action_mode": "wrench"}, "policy_kwargs": {"net_arch": [16, 8]}}
    if activation:
        card["policy_kwargs"]["activation_fn"] = activation
    torch.manual_seed(1)
    policy = build_policy(card)  # random weights: large enough that every branch of the activation acts
    with torch.no_grad():
        for p in policy.parameters():
            p.mul_(3.0)
    actor = NumpyActor(policy.state_dict(), algo, activation)
    x = np.random.default_rng(1).normal(0.0, 1.0, size=(200, 15)).astype(np.float32)
    sb3, _ = policy.predict(x, deterministic=True)
    np.testing.assert_allclose(actor(x), sb3, rtol=0, atol=2e-5)


@pytest.mark.parametrize("name", SHIPPED)
def test_a_rows_action_does_not_depend_on_its_batch(name: str) -> None:
    policy = load_policy(PRETRAINED / f"{name}.pt")
    # the env the card names, with its observation's keywords (15; the track's 30; 23 with the fin phase)
    env = gym.make(shipped_env_id(PRETRAINED, name), **shipped_obs_kwargs(PRETRAINED, name))
    obs_dim = env.observation_space.shape[0]
    obs = np.random.default_rng(2).normal(0.0, 1.0, size=(64, obs_dim)).astype(np.float32)
    batch, _ = policy.predict(obs, episode_start=np.ones(64, dtype=bool))
    for i in (0, 17, 63):
        single = load_policy(PRETRAINED / f"{name}.pt")  # a fresh expert state for the residuals
        alone, _ = single.predict(obs[i : i + 1], episode_start=np.ones(1, dtype=bool))
        np.testing.assert_array_equal(alone[0], batch[i])


def test_a_learned_entrants_episode_is_the_same_alone_or_with_other_seeds() -> None:
    from ubvms_bench import leaderboard

    (entrant,) = leaderboard.select(leaderboard.agent_entrants(PRETRAINED), ["sac_residual__s0"])
    together, _ = leaderboard.score([entrant], ["test_waves_noise"], [0, 1, 2], progress=False)
    alone, _ = leaderboard.score([entrant], ["test_waves_noise"], [1], progress=False)
    assert together[1]["seed"] == alone[0]["seed"] == 1
    assert together[1] == alone[0]  # every metric, exactly
