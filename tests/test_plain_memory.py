"""A plain agent's memory (``agents.memory``): the error integral and the history, checked against
sums and records kept by hand, the same in training (``MemoryVecEnv``) and in ``load_policy``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import agents
from agents.memory import INTEGRAL_CLIP, MemoryOptions, MemoryState, MemoryVecEnv, memory_dim
from ubvms_gym.envs.sb3 import SB3VecEnv
from ubvms_gym.sim import TaskConfig

ROOT = Path(__file__).resolve().parents[1]
CONFIG = TaskConfig.build(action_mode="wrench")
ERR = slice(9, 12)  # the station observation's body-frame error block (docs/env.md)


def _episode(steps: int, seed: int = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Observations and random actions of one station episode (single env)."""
    env = gym.make("UBVMS-Station-v0", action_mode="wrench", scenario="train_gm_current")
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    seen, sent = [obs], []
    for _ in range(steps):
        a = rng.uniform(-1.2, 1.2, 3).astype(np.float32)  # beyond the box too: the history holds the clipped one
        obs, *_ = env.step(a)
        seen.append(obs)
        sent.append(a)
    return seen, sent


def test_the_integral_and_history_are_the_hand_kept_sums_and_records() -> None:
    opts = MemoryOptions(history=3, integral=True)
    state = MemoryState(opts, CONFIG)
    seen, sent = _episode(12)
    dt = CONFIG.control_period
    for t, obs in enumerate(seen):
        row = state.observe(obs[None, :], np.array([t == 0]))[0]
        assert row.shape == (memory_dim(opts, 15, 3),) == (15 + 3 + 3 * 18,)
        np.testing.assert_allclose(row[:15], obs)
        want = dt * np.sum([o[ERR].astype(np.float64) for o in seen[: t + 1]], axis=0)
        np.testing.assert_allclose(row[15:18], want, rtol=1e-6, atol=1e-7)
        for j in range(1, 4):
            slot = row[18 + 18 * (j - 1) : 18 + 18 * j]
            past = max(t - j, 0)  # before the start: the first observation and a zero action
            np.testing.assert_allclose(slot[:15], seen[past], rtol=1e-6)
            np.testing.assert_allclose(slot[15:], np.clip(sent[t - j], -1, 1) if t - j >= 0 else 0.0, rtol=1e-6)
        if t < len(sent):
            state.push(sent[t][None, :])


def test_an_episode_start_restarts_only_its_rows_and_the_integral_is_clipped() -> None:
    state = MemoryState(MemoryOptions(integral=True), CONFIG)
    obs = np.zeros((2, 15))
    obs[:, 9] = 1e6  # an error of 1e6 m: the integral stops at the clip
    first = state.observe(obs, np.array([True, True]))
    np.testing.assert_allclose(first[:, 15], INTEGRAL_CLIP)
    obs[:, 9] = 2.0
    again = state.observe(obs, np.array([True, False]))
    np.testing.assert_allclose(again[:, 15], [2.0 * CONFIG.control_period, INTEGRAL_CLIP])


def test_the_terminal_observation_carries_the_memory_to_the_episodes_last_step() -> None:
    opts = MemoryOptions(history=1, integral=True)
    base = SB3VecEnv(num_envs=1, action_mode="wrench", scenario="train_gm_current", duration=0.5)  # 10 steps
    venv = MemoryVecEnv(base, base.config, opts)
    venv.seed(3)
    obs = venv.reset()
    total = obs[0, 15:18].astype(np.float64)  # dt e_0 after the reset
    a = np.full((1, 3), 0.3, dtype=np.float32)
    for _ in range(10):
        obs, _, done, infos = venv.step(a)
        if done[0]:
            term = infos[0]["terminal_observation"]
            total = total + CONFIG.control_period * term[ERR]
            np.testing.assert_allclose(term[15:18], total, rtol=1e-5, atol=1e-7)
            np.testing.assert_allclose(term[33:36], a[0])  # the last action sent
            np.testing.assert_allclose(obs[0, 15:18], CONFIG.control_period * obs[0, ERR], rtol=1e-5)  # restarted
            break
        total = total + CONFIG.control_period * obs[0, ERR]
    else:
        pytest.fail("the episode did not end in 10 steps")


def test_a_trained_memory_agent_sees_in_load_policy_what_it_saw_in_training(tmp_path: Path) -> None:
    entry = {"n_timesteps": 300, "n_envs": 1, "normalize": True, "env_kwargs": {"action_mode": "wrench"},
             "n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [16]},
             "memory": {"history": 2, "integral": True}}  # fmt: skip
    (tmp_path / "h.yml").write_text(yaml.safe_dump({"UBVMS-Station-v0": entry}))
    cmd = [sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "--hyperparams", str(tmp_path / "h.yml"),
           "--eval-freq", "0", "--out", str(tmp_path / "runs"), "--no-progress"]  # fmt: skip
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    (run,) = (tmp_path / "runs").iterdir()
    card = json.loads((run / "model.json").read_text())
    assert card["memory"] == {"history": 2, "integral": True} and len(card["obs_norm"]["mean"]) == 15 + 3 + 2 * 18
    policy = agents.load_policy(run / "model.pt")
    twin = agents.load_policy(run / "model.pt")  # its inner policy on the memory the training wrapper builds
    base = SB3VecEnv(num_envs=2, action_mode="wrench", scenario="train_s1_3dof")
    venv = MemoryVecEnv(base, base.config, MemoryOptions(history=2, integral=True))
    venv.seed(5)
    aug = venv.reset()
    raw = aug[:, :15]
    start = np.ones(2, dtype=bool)
    for _ in range(25):
        act, _ = policy.predict(raw, episode_start=start)
        inner, _ = twin.inner.predict(aug)
        np.testing.assert_array_equal(act, inner)
        aug, _, done, _ = venv.step(act)
        raw = aug[:, :15]
        start = done
    with pytest.raises(ValueError, match=r"observation must have shape \(15,\) or \(n, 15\), got \(1, 54\)"):
        policy.predict(np.zeros((1, 54), dtype=np.float32))


@pytest.mark.parametrize(
    "card,pattern",
    [
        ({"memory": {"history": 33}}, r"memory\.history.*an integer in \[0, 32\]"),
        ({"memory": {"integral": "yes"}}, r"memory\.integral"),
        ({"memory": {"window": 2}}, r"memory.*window"),
        ({"memory": {"history": 1}, "expert": "dobc_mpc", "residual_scale": 0.1}, r"memory belongs to a plain card"),
    ],
)
def test_a_bad_memory_field_is_refused_naming_the_key(tmp_path: Path, card: dict, pattern: str) -> None:
    from agents.cards import read_card_file

    (tmp_path / "m.json").write_text(json.dumps({"algo": "ppo", "env_kwargs": {"action_mode": "wrench"}, **card}))
    with pytest.raises(ValueError, match=pattern):
        read_card_file(tmp_path / "m.json")


def test_a_card_whose_memory_contradicts_its_weights_names_the_memory(tmp_path: Path) -> None:
    from agents.weights import build_policy, save_weights

    card = {"algo": "ppo", "env_kwargs": {"action_mode": "wrench"}, "policy_kwargs": {"net_arch": [8]}}
    save_weights(build_policy(card), tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps({**card, "memory": {"integral": True}}))
    with pytest.raises(ValueError, match=r"m\.json: the station task with memory \{'integral': True\} means 18 observations, the weights take 15"):  # fmt: skip
        agents.load_policy(tmp_path / "m.pt")


def test_memory_on_a_residual_entry_is_refused_naming_the_file(tmp_path: Path) -> None:
    from agents import training

    entry = {"n_timesteps": 100, "n_envs": 1, "env_kwargs": {"action_mode": "wrench"}, "memory": {"history": 1}}
    (tmp_path / "h.yml").write_text(yaml.safe_dump({"UBVMS-StationResidual-v0": entry}))
    args = training.Args(algo="ppo", residual="dobc_mpc", hyperparams=tmp_path / "h.yml")
    with pytest.raises(ValueError, match=r"h\.yml: UBVMS-StationResidual-v0: memory is a plain agent's"):
        training.resolve(args)
