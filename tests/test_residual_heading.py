"""A residual that turns the expert's target heading (``residual_on="heading"``).

The policy's 1-dim action ``a`` turns the expert's target heading by ``residual_scale * clip(a)``
rad; the expert's action goes to the env unchanged. Independent checks: the plain expert on the
station env (zero offset, bit for bit) and on a station env whose ``target_pose`` heading is turned
(a constant offset, poses bit for bit).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import agents
import baselines
import ubvms_gym  # noqa: F401  (registers the env ids)
from agents.cards import ModelCard, read_card_file, residual_options
from agents.residual import ResidualPolicy, ResidualStationEnv, ResidualVecEnv, turn_heading
from agents.weights import build_policy, card_spaces, save_weights
from ubvms_gym.envs.sb3 import SuiteVecEnv
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.validation import validated

ROOT = Path(__file__).resolve().parents[1]
#: A strong steady current (train_saturation's kind) and a short episode: 60 steps of 0.05 s.
TASK = {"action_mode": "wrench", "scenario": "train_saturation", "duration": 3.0}
STEPS = 60


def _expert_episode(env: UBVMSStationEnv, expert: Any, seed: int) -> dict[str, np.ndarray]:
    """The plain expert on ``env``: observations (T + 1, 15), actions and d_hat (T, .), rewards (T,)."""
    obs, _ = env.reset(seed=seed)
    out: dict[str, list] = {"obs": [obs], "act": [], "d_hat": [], "rew": []}
    for t in range(STEPS):
        act, _ = expert.predict(obs[None, :], episode_start=np.array([t == 0]))
        out["act"].append(act[0])
        out["d_hat"].append(expert.d_hat[0].copy())
        obs, rew, *_ = env.step(act[0])
        out["obs"].append(obs)
        out["rew"].append(rew)
    return {k: np.array(v) for k, v in out.items()}


def _heading_episode(env: ResidualStationEnv, a: float, seed: int) -> dict[str, np.ndarray]:
    """The heading residual env with the constant policy output ``a``."""
    x, _ = env.reset(seed=seed)
    out: dict[str, list] = {"x": [x], "rew": [], "sent": [], "offset": []}
    for _ in range(STEPS):
        x, rew, _, _, info = env.step(np.array([a], dtype=np.float32))
        out["x"].append(x)
        out["rew"].append(rew)
        out["sent"].append(info["expert_action"])
        out["offset"].append(info["heading_offset"])
    return {k: np.array(v) for k, v in out.items()}


def test_turn_heading_shifts_the_target_and_the_wrapped_error_only() -> None:
    obs = np.zeros((3, 15), dtype=np.float32)
    obs[:, 8] = [0.5, 3.0, -1.0]
    obs[:, 11] = [0.25, 3.0, -3.0]
    obs[:, 9:11] = 7.0
    out = turn_heading(obs, np.array([0.25, 0.5, 0.0]))
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out[:, 8], np.float32([0.75, 3.5, -1.0]))
    # 3.0 + 0.5 wraps to 3.5 - 2 pi; a zero offset leaves the row as it was.
    np.testing.assert_allclose(out[:, 11], np.float32([0.5, 3.5 - 2 * np.pi, -3.0]), rtol=1e-7)
    np.testing.assert_array_equal(np.delete(out, [8, 11], axis=1), np.delete(obs, [8, 11], axis=1))


def test_a_zero_output_is_the_expert_bit_for_bit_with_the_observation_of_the_last_step() -> None:
    plain_env = UBVMSStationEnv(**TASK)
    plain = _expert_episode(plain_env, baselines.make("dobc_mpc", plain_env), seed=3)
    env = gym.make("UBVMS-StationResidual-v0", expert="dobc_mpc", residual_on="heading", residual_scale=0.8, **TASK)
    assert env.action_space.shape == (1,) and env.observation_space.shape == (21,)
    got = _heading_episode(env, 0.0, seed=3)
    np.testing.assert_array_equal(got["x"][:, :15], plain["obs"])
    np.testing.assert_array_equal(got["rew"], plain["rew"])
    np.testing.assert_array_equal(got["sent"], plain["act"])
    # The expert-action slot holds the action sent at the previous step, d_hat the estimate after
    # the expert's last call; both zero at the episode start.
    np.testing.assert_array_equal(got["x"][0, 15:21], 0.0)
    np.testing.assert_array_equal(got["x"][1:, 15:18], plain["act"])
    np.testing.assert_array_equal(got["x"][1:, 18:21], plain["d_hat"].astype(np.float32))
    assert np.abs(plain["d_hat"][-1, :2]).max() > 0.3  # the observer has found the current


def test_a_constant_output_is_the_expert_on_a_target_turned_by_scale_times_a() -> None:
    a, scale, psi_t = 0.5, 0.8, 0.25
    turned_env = UBVMSStationEnv(**TASK, target_pose=[0.0, 0.0, psi_t + scale * a])
    turned = _expert_episode(turned_env, baselines.make("dobc_mpc", turned_env), seed=5)
    env = ResidualStationEnv("dobc_mpc", scale, residual_on="heading", target_pose=[0.0, 0.0, psi_t], **TASK)
    got = _heading_episode(env, a, seed=5)
    np.testing.assert_array_equal(got["offset"], scale * a)
    np.testing.assert_array_equal(got["x"][:, 0:6], turned["obs"][:, 0:6])  # pose and velocity
    np.testing.assert_array_equal(got["sent"], turned["act"])
    np.testing.assert_array_equal(got["x"][:, 8], np.float32(psi_t))  # the policy sees the true target
    # Scored against the true target: the vehicle heads 0.4 rad off it, at the heading-error cost.
    assert not np.array_equal(got["rew"], turned["rew"])
    assert np.sum(got["rew"]) < np.sum(turned["rew"])
    assert abs(got["x"][-1, 11] - (-scale * a)) < 0.1  # it holds the turned heading


def _policy_output(x: np.ndarray) -> np.ndarray:
    """A fixed policy of the observation (n, 21) -> (n, 1), depending on every part of it."""
    w = np.linspace(-0.3, 0.3, x.shape[1])
    return np.tanh(x.astype(np.float64) @ w + 0.2)[:, None].astype(np.float32)


def test_the_vec_env_agrees_with_the_single_env_and_restarts_after_an_episode() -> None:
    names, steps = ["train_saturation", "train_gm_current"], 45  # episodes of 40 steps: one restart
    venv = SuiteVecEnv(names, 1, fixed_seed=11, action_mode="wrench", duration=2.0)
    env = ResidualVecEnv(venv, venv.config, "dobc_mpc", 0.8, residual_on="heading")
    assert env.action_space.shape == (1,)
    xs, dones, terms = [env.reset()], [], {}
    for t in range(steps):
        env.step_async(_policy_output(xs[-1]))
        x, _, done, infos = env.step_wait()
        xs.append(x)
        dones.append(done)
        for i in np.flatnonzero(done):
            terms[(t, i)] = infos[i]["terminal_observation"]
    assert [t for t, d in enumerate(dones) if d.any()] == [39]
    for i, name in enumerate(names):
        single = ResidualStationEnv(
            "dobc_mpc", 0.8, residual_on="heading", action_mode="wrench", scenario=name, duration=2.0
        )
        x, _ = single.reset(seed=11 + i)
        np.testing.assert_array_equal(x, xs[0][i])
        for t in range(40):
            x, _, term, trunc, _ = single.step(_policy_output(x[None, :])[0])
            want = terms[(t, i)] if t == 39 else xs[t + 1][i]
            np.testing.assert_array_equal(x, want)
        assert term or trunc
        np.testing.assert_array_equal(xs[40][i, 15:21], 0.0)  # a new episode: no previous action, no estimate
        assert np.abs(terms[(39, i)][15:21]).max() > 0


def test_a_zero_output_on_the_vec_env_is_the_batched_expert_bit_for_bit() -> None:
    names = ["train_saturation", "train_waves_noise"]
    plain_venv = SuiteVecEnv(names, 2, fixed_seed=4, action_mode="wrench", duration=1.0)
    expert = baselines.make("dobc_mpc", plain_venv.config)
    venv = SuiteVecEnv(names, 2, fixed_seed=4, action_mode="wrench", duration=1.0)
    env = ResidualVecEnv(venv, venv.config, "dobc_mpc", 0.8, residual_on="heading")
    obs, x = plain_venv.reset(), env.reset()
    start = np.ones(4, dtype=bool)
    for _ in range(25):  # episodes of 20 steps: the restart is covered
        act, _ = expert.predict(obs, episode_start=start)
        plain_venv.step_async(act)
        obs, rew, start, _ = plain_venv.step_wait()
        env.step_async(np.zeros((4, 1), dtype=np.float32))
        x, rew_h, done, _ = env.step_wait()
        np.testing.assert_array_equal(x[:, :15], obs)
        np.testing.assert_array_equal(rew_h, rew)
        np.testing.assert_array_equal(done, start)
        np.testing.assert_array_equal(x[~done, 15:18], act[~done])


def test_bad_values_are_refused_naming_the_key() -> None:
    with pytest.raises(ValueError, match="residual_on"):
        ResidualStationEnv(residual_on="wrench", action_mode="wrench")
    with pytest.raises(ValueError, match="residual_compose 'allocate' does not apply with residual_on 'heading'"):
        ResidualStationEnv(residual_on="heading", residual_compose="allocate", action_mode="wrench")
    with pytest.raises(ValueError, match="residual_scale"):
        ResidualStationEnv(residual_on="heading", residual_scale=3.0, action_mode="wrench")
    card = {**_card(), "residual_compose": "clip"}
    with pytest.raises(ValueError, match="residual_compose 'clip' does not apply with residual_on 'heading'"):
        validated(ModelCard, card, "m.json", what="a model card")


def _card(**options: Any) -> dict[str, Any]:
    return {"algo": "ppo", "env_kwargs": {"action_mode": "wrench"}, "expert": "dobc_antsmc", "residual_scale": 0.5,
            "policy_kwargs": {"net_arch": [8]}, "residual_on": "heading", **options}  # fmt: skip


def test_old_cards_load_as_action_and_a_heading_card_has_one_action(tmp_path: Path) -> None:
    shipped = read_card_file(ROOT / "agents" / "pretrained" / "ppo_residual_mpc__s0.json")
    assert "residual_on" not in shipped and residual_options(shipped)["residual_on"] == "action"
    old = agents.load_policy(ROOT / "agents" / "pretrained" / "ppo_residual_mpc__s0.pt")
    assert old.composer.on == "action" and old.composer.policy_dim == 3
    assert card_spaces(_card()) == (21, 1)
    assert card_spaces(_card(observer_rate=True, history=1)) == (21 + 3 + 18, 1)
    save_weights(build_policy(_card()), tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps({**_card(), "residual_on": None}))
    with pytest.raises(
        ValueError, match=r"m\.json: env_kwargs.action_mode 'wrench' means 3 actions, the weights give 1"
    ):
        agents.load_policy(tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(_card()))
    policy = agents.load_policy(tmp_path / "m.pt")
    assert policy.composer.on == "heading" and policy.composer.how is None
    act, _ = policy.predict(np.zeros(15, dtype=np.float32))
    assert act.shape == (3,)


@pytest.mark.slow
def test_train_writes_a_heading_card_that_loads_and_predicts_as_the_vec_env(
    tmp_path: Path, train_residual: Callable
) -> None:
    res = train_residual(residual_on="heading", residual_scale=0.5, iae_weight=0.0)
    assert res.returncode == 0, res.stderr[-3000:]
    (run,) = (tmp_path / "runs").iterdir()
    card = json.loads((run / "model.json").read_text())
    assert (card["residual_on"], card["residual_compose"], card["residual_scale"]) == ("heading", None, 0.5)
    assert len(card["obs_norm"]["mean"]) == 21
    policy = agents.load_policy(run / "model.pt")
    assert isinstance(policy, ResidualPolicy) and policy.composer.on == "heading"
    names = ["train_saturation", "train_s1_3dof"]
    venv = SuiteVecEnv(names, 1, fixed_seed=7, action_mode="wrench", duration=1.0)
    env = ResidualVecEnv(venv, venv.config, "dobc_antsmc", 0.5, residual_on="heading")
    x, start, offsets = env.reset(), np.ones(2, dtype=bool), []
    for _ in range(15):
        sent, _ = policy.predict(x[:, :15], episode_start=start)
        a, _ = policy.model.predict(x)  # the model's own (normalised) action on the vec env's observation
        env.step_async(a)
        offsets.append(env.composer.offset.copy())
        x, _, start, _ = env.step_wait()
        np.testing.assert_array_equal(x[:, 15:18], sent)  # the action the vec env sent
    assert np.ptp(offsets) > 0  # the trained policy moves the heading
    # A residual_compose in the file is refused with the file and key, before any run folder.
    res = train_residual(residual_on="heading", residual_compose="clip")
    assert res.returncode != 0 and "residual_compose 'clip' does not apply with residual_on 'heading'" in res.stderr
    assert len(list((tmp_path / "runs").iterdir())) == 1


def test_the_markdown_card_states_the_heading_mode_and_the_unit_of_its_scale() -> None:
    from agents.cards import card_markdown

    results = {"aggregate": {}, "ranking": [], "suite": "test", "seeds": [0, 9]}
    card = {**_card(), "env_id": "UBVMS-StationResidual-v0", "timesteps": 384, "wall_time_s": 6.0, "seed": 0,
            "command": "python train.py"}  # fmt: skip
    line = card_markdown("x", card, results).splitlines()[2]
    assert line == "- algorithm: PPO, residual on `dobc_antsmc` (scale 0.5 rad); residual_on 'heading'"
    with pytest.raises(ValueError, match="residual_on belongs to a residual card"):
        validated(ModelCard, {"algo": "ppo", "residual_on": "heading"}, "m.json", what="a model card")


def test_a_card_is_read_once_into_one_object_that_the_loaders_take_as_they_take_its_dict() -> None:
    from agents.card_fields import Card, as_card, card_config, task_of
    from agents.cards import load_card
    from agents.weights import check_weights, read_weights

    path = ROOT / "agents" / "pretrained" / "ppo_residual_mpc__s0.json"
    card, raw = load_card(path), read_card_file(path)
    assert isinstance(card, Card) and isinstance(card.model, ModelCard) and isinstance(raw, dict)
    assert card == raw and card["algo"] == raw["algo"] and dict(card) == raw and {**card} == raw
    assert as_card(card) is card and as_card(raw) == card and as_card(raw).model is None
    assert card.config is card_config(card) and card.config == card_config(raw)  # built once, the same as a dict's
    assert card.task == task_of(raw) == "station" and card.residual == residual_options(raw)
    assert card_spaces(card) == card_spaces(raw)
    check_weights(card, read_weights(path.with_suffix(".pt")), str(path))
    policy = ResidualPolicy.from_card(object(), baselines.make(card["expert"], card.config), card)
    assert policy.composer.on == "action" and policy.scale == float(raw["residual_scale"])
