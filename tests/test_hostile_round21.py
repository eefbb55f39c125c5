"""Regression tests of the breaks found at e3b9ee6 (RecurrentPPO's first commit): each fails there."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import agents
import ubvms_gym  # noqa: F401  (registers the env)
from agents import convert, training
from agents.weights import build_policy, save_weights

ROOT = Path(__file__).resolve().parents[1]
RECURRENT = {
    "algo": "recurrent_ppo",
    "env_kwargs": {"action_mode": "wrench"},
    "policy_kwargs": {"net_arch": [8], "lstm_hidden_size": 16},
}


@pytest.mark.parametrize(
    "algo,policy_kwargs",
    [("recurrent_ppo", {"net_arch": [8], "lstm_hidden_size": 16}), ("tqc", {"net_arch": [8], "n_quantiles": 5})],
)
def test_convert_keeps_the_lstm_and_quantile_sizes_of_the_zip(tmp_path: Path, algo: str, policy_kwargs: dict) -> None:
    # e3b9ee6: the card was rebuilt from net_arch, log_std_init and n_critics only, so a zip of a
    # 16-unit LSTM (or of 5 quantiles) was refused against the defaults, 256 units (25 quantiles).
    from agents.algos import ALGOS

    env = gym.make("UBVMS-Station-v0", action_mode="wrench")
    model = ALGOS[algo].cls()(ALGOS[algo].sb3_policy, env, policy_kwargs=dict(policy_kwargs), seed=0, device="cpu")
    model.save(tmp_path / "m.zip")
    (tmp_path / "m.json").write_text(json.dumps({"algo": algo, "env_kwargs": {"action_mode": "wrench"}}))
    assert convert.convert(tmp_path / "m.zip") == tmp_path / "m.pt"
    card = json.loads((tmp_path / "m.json").read_text())
    assert {k: card["policy_kwargs"][k] for k in policy_kwargs} == policy_kwargs
    policy = agents.load_policy(tmp_path / "m.pt")
    obs = np.random.default_rng(0).normal(size=(4, 15)).astype(np.float32)
    mine, _ = policy.predict(obs, None, np.ones(4, dtype=bool))
    theirs, _ = model.predict(obs, None, np.ones(4, dtype=bool), deterministic=True) if algo == "recurrent_ppo" else model.predict(obs, deterministic=True)  # fmt: skip
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=3e-6)


def test_a_recurrent_rollout_whose_lstm_states_would_fill_memory_is_refused_naming_the_keys(tmp_path: Path) -> None:
    # e3b9ee6: n_steps 20000 x 8 envs x 6 scenarios with 4 layers of 1024 units passed the rollout
    # cap (960k steps); sb3-contrib's buffer would have held 63 GB of LSTM states.
    entry = {"n_timesteps": 100, "n_envs": 8, "env_kwargs": {"action_mode": "wrench"}, "policy": "MlpLstmPolicy",
             "n_steps": 20000, "policy_kwargs": {"lstm_hidden_size": 1024, "n_lstm_layers": 4}}  # fmt: skip
    with pytest.raises(ValueError, match=r"lstm_hidden_size 1024 and n_lstm_layers 4 ask for a rollout whose LSTM states take 62\.9 GB \(960000 env steps x 4 layers x 1024 units x 16 B\), more than 2"):  # fmt: skip
        training.sb3_kwargs("recurrent_ppo", entry, tmp_path / "h.yml")
    entry["policy_kwargs"] = {"lstm_hidden_size": 64}  # the shipped size: 61 MB
    training.sb3_kwargs("recurrent_ppo", entry, tmp_path / "h.yml")
    with pytest.raises(
        ValueError, match=r"x --n-envs/n_envs with policy_kwargs\.lstm_hidden_size 256 and n_lstm_layers 1 .* 2\.05 GB"
    ):
        training.check_rollout(50_000, 10, "n_steps (h.yml) x --n-envs/n_envs", "recurrent_ppo", {})


def test_a_recurrent_state_given_as_float64_comes_back_float32(tmp_path: Path) -> None:
    # e3b9ee6: a float64 state came back float64 (the docstring says float32), a complex one lost its
    # imaginary part with a ComplexWarning, a bool one was read as 0 and 1.
    torch.manual_seed(0)
    save_weights(build_policy(RECURRENT), tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(RECURRENT))
    policy = agents.load_policy(tmp_path / "m.pt")
    obs = np.ones((1, 15), np.float32)
    a32, s32 = policy.predict(obs, (np.full((1, 1, 16), 0.25, np.float32),) * 2)
    a64, s64 = policy.predict(obs, (np.full((1, 1, 16), 0.25),) * 2)
    assert s64[0].dtype == s64[1].dtype == np.float32
    np.testing.assert_array_equal(a64, a32)
    np.testing.assert_array_equal(s64[1], s32[1])
    with pytest.raises(ValueError, match=r"got tuple of complex128"):
        policy.predict(obs, (np.full((1, 1, 16), 0.25 + 1j),) * 2)


def test_a_recurrent_card_names_its_algorithm_as_its_library_does_and_its_memory() -> None:
    # e3b9ee6: the markdown card said "algorithm: RECURRENT_PPO", the table key upper-cased, and
    # stated neither the LSTM nor (on a plain card) the memory.
    from agents.cards import card_markdown

    results = {"aggregate": {}, "ranking": [], "suite": "test", "seeds": [0, 9]}
    card = {
        **RECURRENT,
        "env_id": "UBVMS-Station-v0",
        "timesteps": 1000,
        "wall_time_s": 60.0,
        "seed": 0,
        "command": "c",
    }
    lines = card_markdown("rppo__s0", card, results).splitlines()
    assert lines[2] == "- algorithm: RecurrentPPO; an LSTM of 16 units in 1 layer(s)"
    plain = {**card, "algo": "ppo", "policy_kwargs": {}, "memory": {"history": 2, "integral": True}}
    assert (
        card_markdown("m__s0", plain, results).splitlines()[2]
        == "- algorithm: PPO; memory {'history': 2, 'integral': True}"
    )
    tqc = {**plain, "algo": "tqc", "memory": {"history": 0, "integral": False}}
    assert card_markdown("t__s0", tqc, results).splitlines()[2] == "- algorithm: TQC"
