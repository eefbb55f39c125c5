"""RecurrentPPO (sb3-contrib) beside the feed-forward algorithms: an LSTM policy rebuilt from its
card, acting in NumPy as torch's ``nn.LSTM`` does, carrying SB3's recurrent state protocol, and
refused where its memory would be dropped (a residual, plain-agent memory)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import agents
from agents import training
from agents.algos import ALGOS, lstm_shape
from agents.cards import ModelCard
from agents.forward import NumpyActor
from agents.weights import build_policy, check_weights, save_weights
from ubvms_gym.validation import validated

ROOT = Path(__file__).resolve().parents[1]
CARD = {
    "algo": "recurrent_ppo",
    "env_kwargs": {"action_mode": "wrench"},
    "policy_kwargs": {"net_arch": [16, 8], "lstm_hidden_size": 12, "n_lstm_layers": 2},
}


def _saved(tmp_path: Path, card: dict, written: dict | None = None) -> Path:
    """``m.pt`` holding a random policy built from ``card``, beside the card ``written`` (else ``card``);
    the action head scaled up from SB3's initial gain of 0.01, so the actions move."""
    torch.manual_seed(0)
    policy = build_policy(card)
    with torch.no_grad():
        policy.action_net.weight.mul_(100.0)
    save_weights(policy, tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(written or card))
    return tmp_path / "m.pt"


def _torch_lstm_actions(state: dict, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """The deterministic actions (T, n, 3) of a policy ``state`` over ``obs`` (T, n, 15), computed
    with torch's own ``nn.LSTM`` and ``Linear`` layers, independently of SB3 and of ``NumpyActor``."""
    layers = lstm_shape("recurrent_ppo", state)
    assert layers is not None
    lstm = torch.nn.LSTM(15, layers[0], num_layers=layers[1])
    lstm.load_state_dict({k.removeprefix("lstm_actor."): v for k, v in state.items() if k.startswith("lstm_actor.")})
    h = torch.zeros(layers[1], obs.shape[1], layers[0])
    c = torch.zeros_like(h)
    out = []
    with torch.no_grad():
        for t in range(obs.shape[0]):
            keep = torch.as_tensor(~starts[t], dtype=torch.float32)[None, :, None]
            y, (h, c) = lstm(torch.as_tensor(obs[t])[None], (h * keep, c * keep))
            x = y[0]
            for k in (0, 2):  # net_arch [16, 8]: Linear, Tanh, Linear, Tanh
                x = torch.tanh(
                    x @ state[f"mlp_extractor.policy_net.{k}.weight"].T + state[f"mlp_extractor.policy_net.{k}.bias"]
                )
            out.append(torch.clamp(x @ state["action_net.weight"].T + state["action_net.bias"], -1, 1).numpy())
    return np.stack(out)


def test_the_numpy_lstm_is_torchs_over_an_episode_with_restarts(tmp_path: Path) -> None:
    """Two LSTM layers of 12 units, 5 rows over 40 steps, rows restarted at steps 0, 13 and 29:
    ``load_policy``'s actions are torch's to float32 rounding, and SB3's own recurrent predict agrees."""
    path = _saved(tmp_path, CARD)
    policy = agents.load_policy(path)
    state = torch.load(path, weights_only=True)["policy"]
    rng = np.random.default_rng(3)
    obs = rng.normal(0.0, 1.5, size=(40, 5, 15)).astype(np.float32)
    starts = np.zeros((40, 5), dtype=bool)
    starts[0] = True
    starts[13, [1, 4]] = starts[29, 0] = True
    want = _torch_lstm_actions(state, obs, starts)
    sb3 = build_policy(CARD)
    sb3.load_state_dict(state)
    mine, sb3_state, lstm_state = [], None, None
    sb3_actions = []
    for t in range(40):
        action, lstm_state = policy.predict(obs[t], lstm_state, starts[t])
        mine.append(action)
        a, sb3_state = sb3.predict(obs[t], sb3_state, starts[t], deterministic=True)
        sb3_actions.append(a)
    assert lstm_state[0].shape == (2, 5, 12) and lstm_state[1].dtype == np.float32
    np.testing.assert_allclose(np.stack(mine), want, rtol=0, atol=3e-6)
    np.testing.assert_allclose(np.stack(sb3_actions), want, rtol=0, atol=3e-6)
    assert np.abs(want[1:] - want[:-1]).max() > 0.05  # the actions move: the comparison is not of constants


def test_a_recurrent_rows_actions_do_not_depend_on_its_batch_and_a_restart_forgets(tmp_path: Path) -> None:
    policy = agents.load_policy(_saved(tmp_path, CARD))
    obs = np.random.default_rng(4).normal(0.0, 1.0, size=(10, 6, 15)).astype(np.float32)
    batch, alone = [], []
    state_b = state_a = None
    for t in range(10):
        a, state_b = policy.predict(obs[t], state_b, np.full(6, t == 0))
        batch.append(a)
        b, state_a = policy.predict(obs[t, 4:5], state_a, np.full(1, t == 0))
        alone.append(b)
    np.testing.assert_array_equal(np.stack(alone)[:, 0], np.stack(batch)[:, 4])
    fresh, _ = policy.predict(obs[9], None)  # None: zeros, an episode's first step
    restarted, _ = policy.predict(obs[9], state_b, np.ones(6, dtype=bool))
    np.testing.assert_array_equal(fresh, restarted)
    assert not np.array_equal(fresh, batch[9])  # the state carried nine steps changes the action


@pytest.mark.parametrize(
    "state,pattern",
    [
        ((np.zeros((2, 3, 12), np.float32),) * 2, r"state must be the LSTM state predict returned, \(h, c\) of float arrays \(2, 6, 12\) finite in float32, or None; got tuple of float32\(2, 3, 12\)"),
        ((np.full((2, 6, 12), np.nan, np.float32),) * 2, r"finite in float32"),
        ((np.full((2, 6, 12), 1e300),) * 2, r"finite in float32, or None; got tuple of float64"),  # inf in float32
        ("h", r"got str"),
        ((np.zeros((2, 6, 12), complex),) * 2, r"got tuple of complex128\(2, 6, 12\)"),
        ((np.zeros((2, 6, 12), bool),) * 2, r"got tuple of bool\(2, 6, 12\)"),
        ((np.zeros((2, 6, 12), object),) * 2, r"got tuple of object\(2, 6, 12\)"),
    ],
)  # fmt: skip
def test_a_wrong_state_is_refused_naming_the_shape(tmp_path: Path, state: object, pattern: str) -> None:
    policy = agents.load_policy(_saved(tmp_path, CARD))
    with pytest.raises(ValueError, match=pattern):
        policy.predict(np.zeros((6, 15), np.float32), state)


@pytest.mark.parametrize(
    "written,pattern",
    [
        ({**CARD, "policy_kwargs": {"net_arch": [16, 8], "lstm_hidden_size": 64, "n_lstm_layers": 2}},
         r"lstm_hidden_size and n_lstm_layers give an LSTM of 64 units in 2 layer\(s\), the weights have 12 in 2"),
        ({**CARD, "policy_kwargs": {"net_arch": [16, 8]}}, r"an LSTM of 256 units in 1 layer\(s\), the weights have 12 in 2"),
        ({**CARD, "algo": "ppo", "policy_kwargs": {"net_arch": [16, 8]}}, r"algo is 'ppo' but the weights are of a recurrent_ppo policy"),
    ],
)  # fmt: skip
def test_a_card_that_contradicts_lstm_weights_is_refused_before_building(
    tmp_path: Path, written: dict, pattern: str
) -> None:
    path = _saved(tmp_path, CARD, written)
    with pytest.raises(ValueError, match=pattern):
        agents.load_policy(path)
    state = torch.load(path, weights_only=True)["policy"]
    huge = {**CARD, "policy_kwargs": {"net_arch": [16, 8], "lstm_hidden_size": 1024, "n_lstm_layers": 4}}
    with pytest.raises(ValueError, match=r"1024 units in 4 layer"):
        check_weights(huge, state, "card")  # no network of that size is built to find out


def test_feed_forward_weights_under_a_recurrent_card_are_named() -> None:
    ppo = build_policy({"algo": "ppo", "env_kwargs": {"action_mode": "wrench"}}).state_dict()
    with pytest.raises(ValueError, match=r"algo is 'recurrent_ppo' but the weights are of a ppo policy"):
        check_weights({**CARD, "policy_kwargs": {"net_arch": [64, 64]}}, ppo, "card")
    with pytest.raises(TypeError, match=r"needs its state"):
        NumpyActor(build_policy(CARD).state_dict(), "recurrent_ppo")(np.zeros((1, 15), np.float32))


@pytest.mark.parametrize(
    "extra,pattern",
    [
        ({"expert": "dobc_mpc", "residual_scale": 0.1}, r"algo 'recurrent_ppo' is recurrent: a residual \(expert 'dobc_mpc'\)"),
        ({"memory": {"integral": True}}, r"algo 'recurrent_ppo' is recurrent \(its LSTM is its memory\): leave memory out"),
        ({"policy_kwargs": {"lstm_hidden_size": 0}}, r"lstm_hidden_size"),
    ],
)  # fmt: skip
def test_cards_refuse_what_would_drop_the_lstm_state(extra: dict, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        validated(ModelCard, {**CARD, **extra}, "card")
    with pytest.raises(
        ValueError, match=r"policy_kwargs\.lstm_hidden_size is a setting of recurrent_ppo, not one of ppo's"
    ):
        validated(ModelCard, {**CARD, "algo": "ppo"}, "card")


def test_the_shipped_file_and_search_space_are_valid() -> None:
    from agents import sweep

    entry = training.load_hyperparams(training.HYPERPARAMS / "recurrent_ppo.yml", "UBVMS-Station-v0")
    kw = training.sb3_kwargs("recurrent_ppo", entry, Path("recurrent_ppo.yml"))
    assert kw["policy_kwargs"]["lstm_hidden_size"] == 64 and ALGOS["recurrent_ppo"].sb3_policy == entry["policy"]
    space = sweep.load_space(training.HYPERPARAMS / "search" / "recurrent_ppo.yml", "recurrent_ppo", "UBVMS-Station-v0")
    assert space["policy_kwargs.lstm_hidden_size"]["choices"] == [32, 64, 128]
    with pytest.raises(
        ValueError, match=r"policy 'MlpPolicy' is not recurrent_ppo's; recurrent_ppo trains 'MlpLstmPolicy'"
    ):
        training.sb3_kwargs("recurrent_ppo", {**entry, "policy": "MlpPolicy"}, Path("h.yml"))
    with pytest.raises(ValueError, match=r"policy 'MlpLstmPolicy' is not ppo's; ppo trains 'MlpPolicy'"):
        training.sb3_kwargs("ppo", {**entry, "policy_kwargs": {}}, Path("h.yml"))


def _train(tmp_path: Path, *args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "train.py", "--out", str(tmp_path / "runs"), "--no-progress", "--eval-freq", "0", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env={**os.environ, **(env or {})})


def test_train_refuses_a_recurrent_residual_naming_the_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.cli_checks import exit_2
    from ubvms_bench import train

    with pytest.raises(
        ValueError, match=r"no entry for env id 'UBVMS-StationResidual-v0'"
    ):  # the shipped file has none
        training.load_hyperparams(training.HYPERPARAMS / "recurrent_ppo.yml", "UBVMS-StationResidual-v0")
    path = tmp_path / "h.yml"
    entry = yaml.safe_load((training.HYPERPARAMS / "recurrent_ppo.yml").read_text())["UBVMS-Station-v0"]
    path.write_text(yaml.safe_dump({"UBVMS-StationResidual-v0": entry}))
    argv = [
        "--algo",
        "recurrent_ppo",
        "--residual",
        "dobc_mpc",
        "--hyperparams",
        str(path),
        "--out",
        str(tmp_path / "runs"),
    ]
    err = exit_2(train.main, argv, capsys)
    assert "algo 'recurrent_ppo' is recurrent: a residual (expert 'dobc_mpc')" in err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


@pytest.mark.slow
def test_a_trained_recurrent_agent_resumes_loads_and_scores(tmp_path: Path) -> None:
    """Two rollouts of a small LSTM, killed after its first checkpoint and resumed: the card names
    the algorithm and the LSTM, ``load_policy`` rebuilds it, and the leaderboard's batched episodes
    equal one-seed ones (each row's LSTM state is its own)."""
    from agents import checkpoint
    from ubvms_bench import leaderboard

    entry = yaml.safe_load((training.HYPERPARAMS / "recurrent_ppo.yml").read_text())["UBVMS-Station-v0"]
    entry.update(n_steps=32, batch_size=64, n_epochs=1, n_envs=1, n_timesteps=384)
    entry["policy_kwargs"] = {"net_arch": [16], "lstm_hidden_size": 8}
    path = tmp_path / "h.yml"
    path.write_text(yaml.safe_dump({"UBVMS-Station-v0": entry}))
    args = ("--algo", "recurrent_ppo", "--hyperparams", str(path), "--checkpoint-freq", "192")
    res = _train(tmp_path, *args, env={checkpoint.KILL_ENV: "link:1"})
    assert res.returncode == -9, res.stderr[-2000:]
    (run,) = (tmp_path / "runs").iterdir()
    res = subprocess.run([sys.executable, "train.py", "--resume", str(run), "--no-progress"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0 and "at step 192" in res.stderr, res.stderr[-2000:]
    card = json.loads((run / "model.json").read_text())
    assert card["algo"] == "recurrent_ppo" and card["policy_kwargs"]["lstm_hidden_size"] == 8
    assert card["timesteps"] == 384
    models = tmp_path / "models"
    models.mkdir()
    for suffix in (".json", ".pt"):
        (models / f"rppo{suffix}").write_bytes((run / f"model{suffix}").read_bytes())
    (entrant,) = leaderboard.select(leaderboard.agent_entrants(models), ["rppo"])
    together, _ = leaderboard.score([entrant], ["test_s1_3dof"], [0, 1, 2], progress=False)
    alone, _ = leaderboard.score([entrant], ["test_s1_3dof"], [2], progress=False)
    assert together[2] == alone[0] and np.isfinite(together[0]["return"])


def test_the_learning_report_says_what_a_recurrent_policy_remembers() -> None:
    from ubvms_bench.tools.learning_report import observation_of

    assert observation_of(CARD) == "plain + an LSTM of 12 units in 2 layer(s)"
    assert (
        observation_of({**CARD, "policy_kwargs": {}}) == "plain + an LSTM of 256 units in 1 layer(s)"
    )  # sb3-contrib's defaults
    assert observation_of({"algo": "ppo", "memory": {"integral": True}}) == "plain + error integral"
