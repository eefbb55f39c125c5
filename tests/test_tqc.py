"""TQC (sb3-contrib) beside PPO and SAC: one table (``agents.algos``), cards that say its critic's
shape, and hyperparameter files checked per algorithm."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents import training
from agents.algos import ALGOS, critic_count, critic_outputs, get_algo
from agents.weights import build_policy, check_weights, save_weights

CARD = {
    "algo": "tqc",
    "env_kwargs": {"action_mode": "wrench"},
    "policy_kwargs": {"net_arch": [16, 8], "n_quantiles": 5},
}


def _saved(tmp_path: Path, card: dict, written: dict | None = None) -> Path:
    """``m.pt`` holding the weights of a policy built from ``card``, beside the card ``written`` (else ``card``)."""
    torch.manual_seed(0)
    save_weights(build_policy(card), tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(written or card))
    return tmp_path / "m.pt"


def test_a_tqc_policys_layout_is_the_tables() -> None:
    state = build_policy(CARD).state_dict()
    assert critic_count("tqc", state) == 2 and critic_outputs("tqc", state) == 5
    sac = build_policy({**CARD, "algo": "sac", "policy_kwargs": {"net_arch": [16, 8]}}).state_dict()
    assert critic_count("sac", sac) == 2 and critic_outputs("sac", sac) == 1
    assert critic_outputs("ppo", {}) is None and critic_count("ppo", {}) == 0
    assert get_algo("tqc").cls().__name__ == "TQC" and ALGOS["tqc"].off_policy and ALGOS["tqc"].squash
    with pytest.raises(ValueError, match=r"unknown algo 'a2c'; valid: \['ppo', 'sac', 'tqc', 'recurrent_ppo'\]"):
        get_algo("a2c")


def test_a_tqc_agent_loads_and_acts_as_its_torch_policy(tmp_path: Path) -> None:
    path = _saved(tmp_path, CARD)
    policy = agents.load_policy(path)
    torch_policy = build_policy(CARD)
    torch_policy.load_state_dict(torch.load(path, weights_only=True)["policy"])
    obs = np.random.default_rng(0).normal(0.0, 1.0, size=(32, 15)).astype(np.float32)
    mine, _ = policy.predict(obs, deterministic=True)
    sb3, _ = torch_policy.predict(obs, deterministic=True)
    np.testing.assert_allclose(mine, sb3, rtol=0, atol=2e-5)
    assert np.all(np.abs(mine) < 1)  # tanh-squashed


@pytest.mark.parametrize(
    "written,pattern",
    [
        ({**CARD, "policy_kwargs": {"net_arch": [16, 8], "n_quantiles": 7}}, r"policy_kwargs\.n_quantiles is 7 outputs per critic, the weights have 5"),
        ({**CARD, "policy_kwargs": {"net_arch": [16, 8]}}, r"policy_kwargs\.n_quantiles is 25 outputs per critic, the weights have 5"),
        ({**CARD, "algo": "sac", "policy_kwargs": {"net_arch": [16, 8]}}, r"a SAC critic has 1 outputs per critic, the weights have 5"),
        ({**CARD, "policy_kwargs": {"net_arch": [16, 8], "n_quantiles": 5, "n_critics": 3}}, r"n_critics is 3, the weights have 2 critics"),
        ({**CARD, "algo": "ppo", "policy_kwargs": {"net_arch": [16, 8]}}, r"algo is 'ppo' but the weights are of a sac or tqc policy"),
    ],
)  # fmt: skip
def test_a_card_that_contradicts_tqc_weights_is_refused_naming_the_key(
    tmp_path: Path, written: dict, pattern: str
) -> None:
    path = _saved(tmp_path, CARD, written)
    with pytest.raises(ValueError, match=pattern):
        agents.load_policy(path)


def test_the_weights_check_runs_before_any_network_is_built() -> None:
    state = build_policy(CARD).state_dict()
    with pytest.raises(ValueError, match=r"n_quantiles is 100 outputs"):
        check_weights({**CARD, "policy_kwargs": {"net_arch": [16, 8], "n_quantiles": 100}}, state, "card")


@pytest.mark.parametrize(
    "algo,kw,pattern",
    [
        ("sac", {"policy_kwargs": {"n_quantiles": 5}}, r"policy_kwargs\.n_quantiles is a setting of tqc, not one of sac's"),
        ("ppo", {"policy_kwargs": {"n_critics": 2}}, r"policy_kwargs\.n_critics is a setting of sac and tqc, not one of ppo's"),
        ("sac", {"top_quantiles_to_drop_per_net": 2}, r"unknown sac hyperparameter\(s\) \['top_quantiles_to_drop_per_net'\]"),
        ("tqc", {"top_quantiles_to_drop_per_net": -1}, r"'top_quantiles_to_drop_per_net' must be a number in \[0, 1000\], got -1"),
        ("tqc", {"policy_kwargs": {"n_quantiles": 0}}, r"policy_kwargs.*n_quantiles"),
        ("tqc", {"ent_coef": "auto_0.1", "target_entropy": "nope"}, r"'target_entropy' must be"),
    ],
)  # fmt: skip
def test_hyperparameters_are_checked_per_algorithm(tmp_path: Path, algo: str, kw: dict, pattern: str) -> None:
    entry = {"n_timesteps": 100, "n_envs": 1, "env_kwargs": {"action_mode": "wrench"}, **kw}
    with pytest.raises(ValueError, match=pattern):
        training.sb3_kwargs(algo, entry, tmp_path / "h.yml")


def test_the_shipped_tqc_file_is_valid_for_every_id_and_starts_with_a_checked_action_init() -> None:
    from agents.env_kwargs import ENV_IDS

    for env_id in set(ENV_IDS.values()):
        entry = training.load_hyperparams(training.HYPERPARAMS / "tqc.yml", env_id)
        kw = training.sb3_kwargs("tqc", entry, Path("tqc.yml"))
        assert kw["policy_kwargs"]["n_quantiles"] == 25
    with pytest.raises(ValueError, match=r"TQC squashes its actions by tanh"):
        training.check_action_init(Path("h.yml"), "UBVMS-Station-v0", {"action_init": [1.0, 0.0, 0.0],
                                   "env_kwargs": {"action_mode": "wrench"}}, "tqc", residual=False)  # fmt: skip
