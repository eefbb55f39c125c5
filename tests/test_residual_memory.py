"""The residual's observation with the observer's rate and a history.

Layout (``agents.residual``): ``[obs (15), expert action (A), d_hat (3), d_hat_dot (3),
(obs_{t-j} (15), sent action_{t-j} (A)) for j = 1..k]``; slots older than the episode hold its
first observation and a zero action.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import agents
from agents.residual import ObsLayout, ResidualPolicy, ResidualStationEnv, ResidualVecEnv
from agents.weights import build_policy, card_spaces, save_weights
from ubvms_gym.envs.sb3 import SuiteVecEnv
from ubvms_gym.sim import TaskConfig

ROOT = Path(__file__).resolve().parents[1]
WRENCH = TaskConfig.build(action_mode="wrench")


def _obs(t: int, row: int) -> np.ndarray:
    """A hand-built observation of step t, row ``row``: entry j is ``100 t + 10 row + j``."""
    return 100.0 * t + 10.0 * row + np.arange(15.0)


class _Expert:
    """A stand-in expert: action ``0.01 (t + 1) (1, 2, 3)`` per row (row-scaled), estimates of step t."""

    config = WRENCH

    def __init__(self) -> None:
        self.t = -1

    def predict(self, obs: np.ndarray, episode_start: Any = None, **_: Any) -> tuple[np.ndarray, None]:
        self.t += 1
        n = obs.shape[0]
        self.d_hat = np.full((n, 3), 0.5 * self.t) + np.arange(n)[:, None]
        self.d_hat_dot = np.full((n, 3), -0.25 * self.t) + np.arange(n)[:, None]
        return (0.01 * (self.t + 1) * np.array([1.0, 2.0, 3.0]) * (1 + np.arange(n))[:, None]).astype(np.float32), None


class _Recorder:
    """A stand-in residual model: records each input and outputs the residual ``(0.1, -0.1, 0.2)``."""

    def __init__(self) -> None:
        self.inputs: list[np.ndarray] = []

    def predict(self, x: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        self.inputs.append(x.copy())
        return np.tile(np.array([0.1, -0.1, 0.2], dtype=np.float32), (x.shape[0], 1)), None


def test_the_layout_holds_each_value_at_its_offset_and_restarts_per_row() -> None:
    model, expert = _Recorder(), _Expert()
    policy = ResidualPolicy(model, expert, 0.5, WRENCH, "clip", observer_rate=True, history=2)
    assert policy.composer.layout.size == 15 + 3 + 3 + 3 + 2 * 18 == 60
    sent = []
    for t in range(4):
        obs = np.stack([_obs(t, 0), _obs(t, 1)]).astype(np.float32)
        start = np.array([t == 0, t in (0, 3)])  # row 1 starts a new episode at t = 3
        a, _ = policy.predict(obs, episode_start=start)
        sent.append(a)
    # The sent action, by hand: expert + 0.5 residual (all within [-1, 1], so no clip).
    for t in range(4):
        for row in range(2):
            want = 0.01 * (t + 1) * np.array([1.0, 2.0, 3.0]) * (1 + row) + 0.5 * np.array([0.1, -0.1, 0.2])
            np.testing.assert_allclose(sent[t][row], want, rtol=1e-6)
    x = model.inputs
    for t in range(4):
        for row in range(2):
            v = x[t][row]
            np.testing.assert_array_equal(v[0:15], _obs(t, row))
            np.testing.assert_allclose(v[15:18], 0.01 * (t + 1) * np.array([1.0, 2.0, 3.0]) * (1 + row), rtol=1e-7)
            np.testing.assert_array_equal(v[18:21], np.full(3, 0.5 * t + row))
            np.testing.assert_array_equal(v[21:24], np.full(3, -0.25 * t + row))
            episode_first = 3 if (row == 1 and t == 3) else 0
            for j, (lo, hi) in enumerate(((24, 42), (42, 60)), start=1):
                past = t - j
                if past >= episode_first:
                    np.testing.assert_array_equal(v[lo : lo + 15], _obs(past, row))
                    np.testing.assert_array_equal(v[lo + 15 : hi], sent[past][row])
                else:  # older than the episode: its first observation and a zero action
                    np.testing.assert_array_equal(v[lo : lo + 15], _obs(episode_first, row))
                    np.testing.assert_array_equal(v[lo + 15 : hi], np.zeros(3))


def test_the_default_layout_is_the_old_one_and_a_new_batch_size_restarts_every_row() -> None:
    model = _Recorder()
    policy = ResidualPolicy(model, _Expert(), 0.5, WRENCH)
    policy.predict(np.stack([_obs(0, 0)]).astype(np.float32))
    assert model.inputs[0].shape == (1, 21) and ObsLayout(3).size == 21
    model2 = _Recorder()
    policy = ResidualPolicy(model2, _Expert(), 0.5, WRENCH, history=1)
    policy.predict(_obs(0, 0).astype(np.float32))
    policy.predict(_obs(1, 0).astype(np.float32))  # None: the same episode goes on
    np.testing.assert_array_equal(model2.inputs[1][0, 21:36], _obs(0, 0))
    policy.predict(np.stack([_obs(2, 0), _obs(2, 1)]).astype(np.float32))  # two rows now: both start
    np.testing.assert_array_equal(model2.inputs[2][:, 21:36], np.stack([_obs(2, 0), _obs(2, 1)]))
    np.testing.assert_array_equal(model2.inputs[2][:, 36:39], np.zeros((2, 3)))


def test_the_residual_env_observes_the_real_expert_its_rate_and_the_sent_actions() -> None:
    env = ResidualStationEnv(action_mode="wrench", scenario="train_gm_current", observer_rate=True, history=2)
    assert env.observation_space.shape == (60,)
    x0, _ = env.reset(seed=2)
    np.testing.assert_array_equal(x0[24:39], x0[0:15])
    np.testing.assert_array_equal(x0[42:57], x0[0:15])
    np.testing.assert_array_equal(x0[39:42], 0.0)
    x1, *_ = env.step(np.zeros(3, dtype=np.float32))  # zero residual: the expert's action is sent
    np.testing.assert_array_equal(x1[21:24], env.expert.d_hat_dot[0].astype(np.float32))
    assert np.abs(x1[21:24]).max() > 0  # the observer has moved
    np.testing.assert_array_equal(x1[24:39], x0[0:15])
    np.testing.assert_array_equal(x1[39:42], x0[15:18])
    np.testing.assert_array_equal(x1[42:57], x0[0:15])
    x2, *_ = env.step(np.ones(3, dtype=np.float32))
    np.testing.assert_array_equal(x2[42:60], x1[24:42])  # the slots shift by one
    np.testing.assert_array_equal(x2[24:39], x1[0:15])


def test_the_vec_env_terminal_observation_keeps_the_history_and_the_next_episode_restarts() -> None:
    venv = SuiteVecEnv(["train_s1_3dof", "train_gm_current"], 1, max_episode_steps=3, action_mode="wrench")
    env = ResidualVecEnv(venv, venv.config, observer_rate=True, history=2)
    xs = [env.reset()]
    for _ in range(3):
        env.step_async(np.zeros((2, 3), dtype=np.float32))
        x, _, done, infos = env.step_wait()
        xs.append(x)
    assert done.all()
    for i in range(2):
        term = infos[i]["terminal_observation"]
        assert term.shape == (60,)
        np.testing.assert_array_equal(term[24:42], xs[2][i, 0:18])  # step 2's observation and sent action
        np.testing.assert_array_equal(term[42:60], xs[1][i, 0:18])
        new = xs[3][i]
        np.testing.assert_array_equal(new[24:39], new[0:15])
        np.testing.assert_array_equal(new[39:42], 0.0)
        np.testing.assert_array_equal(new[18:24], 0.0)  # the observer restarted with the episode


def _card(**options: Any) -> dict[str, Any]:
    return {"algo": "ppo", "env_kwargs": {"action_mode": "wrench"}, "expert": "dobc_antsmc", "residual_scale": 0.3,
            "policy_kwargs": {"net_arch": [8]}, **options}  # fmt: skip


def test_the_card_round_trip_fixes_the_observation_size(tmp_path: Path) -> None:
    shipped = json.loads((ROOT / "tests" / "data" / "legacy" / "ppo_residual.json").read_text())  # an old card
    assert card_spaces(shipped) == (21, 3)
    assert card_spaces(_card(observer_rate=True, history=2)) == (60, 3)
    assert card_spaces(_card(history=3, env_kwargs={"action_mode": "flipper"})) == (15 + 16 + 3 + 3 * 31, 16)
    card = _card(residual_compose="allocate", observer_rate=True, history=2)
    save_weights(build_policy(card), tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(card))
    policy = agents.load_policy(tmp_path / "m.pt")
    assert policy.composer.layout == ObsLayout(3, True, 2) and policy.composer.how == "allocate"
    act, _ = policy.predict(np.zeros(15, dtype=np.float32))
    assert act.shape == (3,)
    # The same weights under a card that claims the old layout: refused, naming what fixes the size.
    (tmp_path / "m.json").write_text(json.dumps(_card(history=1)))
    with pytest.raises(
        ValueError, match=r"m\.json: expert 'dobc_antsmc' with history 1 means 39 observations, the weights take 60"
    ):
        agents.load_policy(tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(_card(history=33)))
    with pytest.raises(ValueError, match=r"m\.json: history"):
        agents.load_policy(tmp_path / "m.pt")


@pytest.mark.slow
def test_train_with_a_history_of_two_writes_the_layout_and_loads_it(tmp_path: Path, train_residual: Callable) -> None:
    res = train_residual(history=2, observer_rate=True)
    assert res.returncode == 0, res.stderr[-3000:]
    (run,) = (tmp_path / "runs").iterdir()
    card = json.loads((run / "model.json").read_text())
    assert (card["history"], card["observer_rate"], card["residual_compose"]) == (2, True, "allocate")
    assert len(card["obs_norm"]["mean"]) == 60
    policy = agents.load_policy(run / "model.pt")
    assert policy.composer.layout == ObsLayout(3, True, 2)
    env = ResidualStationEnv(action_mode="wrench", scenario="test_gm_current")
    obs, _ = env.env.reset(seed=0)
    for k in range(5):
        act, _ = policy.predict(obs, episode_start=np.array([k == 0]))
        assert act.shape == (3,) and np.isfinite(act).all() and np.abs(act).max() <= 1.0
        obs, *_ = env.env.step(act)


def test_the_markdown_card_states_the_options_of_a_new_card_only() -> None:
    from agents.cards import card_markdown

    results = {"aggregate": {}, "ranking": [], "suite": "test", "seeds": [0, 9]}
    base = {**_card(), "env_id": "UBVMS-StationResidual-v0", "timesteps": 384, "wall_time_s": 6.0, "seed": 0,
            "command": "python train.py"}  # fmt: skip
    old = card_markdown("x", base, results).splitlines()[2]
    assert old == "- algorithm: PPO, residual on `dobc_antsmc` (scale 0.3)"
    new = card_markdown("x", {**base, "residual_compose": "allocate", "observer_rate": True, "history": 2}, results)
    assert new.splitlines()[2] == (
        "- algorithm: PPO, residual on `dobc_antsmc` (scale 0.3); residual_compose 'allocate', observer_rate True, history 2"
    )
