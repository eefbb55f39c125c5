"""A residual on each flipper's amplitude and bias only (``residual_on="amplitude_bias"``): the
frequency and phase columns the env receives are the expert's, so ``dobc_mpc_ripple``'s timed gait
stays its own. Independent checks: hand-composed actions and the env's ``observe_phase`` columns."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import agents
from agents.residual import AMPLITUDE_BIAS_COLUMNS, ResidualPolicy, ResidualStationEnv, ResidualVecEnv
from agents.weights import build_policy, card_spaces, save_weights
from ubvms_gym.envs.sb3 import SuiteVecEnv

FLAP = {"action_mode": "flipper", "thrust_model": "flapping", "observe_phase": True}
KEPT = np.array([4 * i + k for i in range(4) for k in (1, 2)])  # frequency and phase


def test_the_columns_are_each_flippers_amplitude_and_bias() -> None:
    assert AMPLITUDE_BIAS_COLUMNS.tolist() == [0, 3, 4, 7, 8, 11, 12, 15]


def test_the_residual_moves_amplitudes_and_biases_by_scale_times_it_and_nothing_else() -> None:
    env = ResidualStationEnv(expert="dobc_mpc_ripple", residual_on="amplitude_bias", residual_scale=0.2, **FLAP)
    assert env.action_space.shape == (8,)
    assert env.observation_space.shape == (23 + 16 + 3,)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        r = rng.uniform(-1.5, 1.5, 8).astype(np.float32)  # beyond [-1, 1]: clipped first
        _, _, _, _, info = env.step(r)
        expert = info["expert_action"]
        want = expert.astype(np.float64).copy()
        r64 = np.clip(r.astype(np.float64), -1, 1)
        want[AMPLITUDE_BIAS_COLUMNS] = np.clip(want[AMPLITUDE_BIAS_COLUMNS] + 0.2 * r64, -1, 1)
        got = env.composer.action(expert[None, :], r[None, :].astype(np.float64))[0]
        np.testing.assert_array_equal(got, want.astype(np.float32))
        np.testing.assert_array_equal(got[KEPT], expert[KEPT])


def test_a_zero_residual_is_the_expert_and_the_ripple_phase_copy_stays_the_kernels() -> None:
    """With a random amplitude/bias residual the expert's phase copy still matches the env's columns
    (the env's phase follows frequency and phase only), and a zero residual sends the expert's action."""
    env = ResidualStationEnv(expert="dobc_mpc_ripple", residual_on="amplitude_bias", residual_scale=0.3, **FLAP)
    env.reset(seed=1)
    rng = np.random.default_rng(2)
    worst = 0.0
    for k in range(50):
        r = np.zeros(8, np.float32) if k % 5 == 0 else rng.uniform(-1, 1, 8).astype(np.float32)
        _, _, _, _, info = env.step(r)
        before = env.expert._before
        assert before is not None
        ph = before[0, :4] + before[0, 4:8]
        sc = env._obs[0, 15:23].reshape(4, 2)
        worst = max(worst, float(np.abs(sc - np.c_[np.sin(ph), np.cos(ph)]).max()))
    assert worst < 1e-6
    expert = info["expert_action"]
    np.testing.assert_array_equal(env.composer.action(expert[None, :], np.zeros((1, 8)))[0], expert)


def test_it_needs_flipper_mode_and_a_card_states_it(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"residual_on 'amplitude_bias' needs action_mode 'flipper', got 'wrench'"):
        ResidualStationEnv(residual_on="amplitude_bias", action_mode="wrench")
    card = _card()
    assert card_spaces(card) == (23 + 16 + 3, 8)
    save_weights(build_policy(card), tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(card))
    policy = agents.load_policy(tmp_path / "m.pt")
    assert isinstance(policy, ResidualPolicy) and policy.composer.on == "amplitude_bias"
    act, _ = policy.predict(np.zeros(23, dtype=np.float32))
    assert act.shape == (16,)
    (tmp_path / "m.json").write_text(json.dumps({**card, "residual_on": None}))  # the weights give 8 actions
    with pytest.raises(ValueError, match=r"env_kwargs.action_mode 'flipper' means 16 actions, the weights give 8"):
        agents.load_policy(tmp_path / "m.pt")


def _card(**options: Any) -> dict[str, Any]:
    return {"algo": "ppo", "env_kwargs": dict(FLAP), "expert": "dobc_mpc_ripple", "residual_scale": 0.1,
            "policy_kwargs": {"net_arch": [8]}, "residual_on": "amplitude_bias", **options}  # fmt: skip


def test_the_vec_env_and_the_policy_send_the_same_actions() -> None:
    """The vec env (training's path) and ``ResidualPolicy`` (the leaderboard's) compose alike."""
    names = ["train_gm_current", "train_s1_3dof"]
    venv = SuiteVecEnv(names, 1, fixed_seed=5, duration=1.0, **FLAP)
    env = ResidualVecEnv(venv, venv.config, "dobc_mpc_ripple", 0.3, residual_on="amplitude_bias")
    assert env.action_space.shape == (8,)

    class Fixed:
        def predict(self, x: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
            return np.tanh(x[:, :8]).astype(np.float32), None

    import baselines

    policy = ResidualPolicy(Fixed(), baselines.make("dobc_mpc_ripple", venv.config), 0.3, venv.config,
                            residual_compose=None, residual_on="amplitude_bias")  # fmt: skip
    x, start = env.reset(), np.ones(2, dtype=bool)
    for _ in range(12):
        sent, _ = policy.predict(x[:, :23], episode_start=start)
        a, _ = Fixed().predict(x)
        env.step_async(a)
        assert env._sent is not None
        np.testing.assert_array_equal(env._sent, sent)  # the vec env sends what the policy returns
        x, _, start, _ = env.step_wait()
    assert sent.shape == (2, 16)


@pytest.mark.slow
def test_train_writes_an_amplitude_bias_card_that_loads(tmp_path: Path, train_residual: Callable) -> None:
    res = train_residual(residual_on="amplitude_bias", **FLAP)  # on the fixture's dobc_antsmc
    assert res.returncode == 0, res.stderr[-3000:]
    (run,) = (tmp_path / "runs").iterdir()
    card = json.loads((run / "model.json").read_text())
    assert (card["residual_on"], card["residual_compose"]) == ("amplitude_bias", "clip")
    policy = agents.load_policy(run / "model.pt")
    assert policy.composer.policy_dim == 8


def test_wrench_mode_is_refused_by_the_card_the_file_and_a_sweep_space_naming_them(tmp_path: Path) -> None:
    """Before, a card with the pair validated (and shipped), a hyperparameter file was refused only
    once its envs were built and without its name, and a sweep space passed a value its trials refused."""
    import yaml

    from agents import sweep, training
    from agents.cards import ModelCard
    from ubvms_gym.validation import validated

    with pytest.raises(ValueError, match=r"amplitude_bias' needs env_kwargs.action_mode 'flipper', got 'wrench'"):
        validated(ModelCard, _card(env_kwargs={"action_mode": "wrench"}), "m.json", what="a model card")
    entry = {"n_timesteps": 384, "policy": "MlpPolicy", "n_envs": 1,
             "env_kwargs": {"action_mode": "wrench", "expert": "dobc_mpc", "residual_on": "amplitude_bias"}}  # fmt: skip
    hp = tmp_path / "hp.yml"
    hp.write_text(yaml.safe_dump({"UBVMS-StationResidual-v0": entry}))
    with pytest.raises(ValueError, match=r"hp\.yml.*env_kwargs: residual_on 'amplitude_bias' needs action_mode"):
        training.check_entry(entry, "UBVMS-StationResidual-v0", str(hp))
    base = {**entry, "env_kwargs": {"action_mode": "wrench", "expert": "dobc_mpc"}}
    space = {"env_kwargs.residual_on": {"type": "categorical", "choices": ["action", "amplitude_bias"]}}
    with pytest.raises(ValueError, match=r"space\.yml: env_kwargs\.residual_on = 'amplitude_bias'.*needs action_mode"):
        sweep.check_space(space, base, "ppo", "UBVMS-StationResidual-v0", Path("space.yml"))


def test_the_markdown_card_states_the_mode_and_the_unit_of_its_scale() -> None:
    from agents.cards import card_markdown

    results = {"aggregate": {}, "ranking": [], "suite": "test", "seeds": [0, 9]}
    card = {**_card(), "env_id": "UBVMS-StationResidual-v0", "timesteps": 384, "wall_time_s": 6.0, "seed": 0,
            "command": "python train.py"}  # fmt: skip
    line = card_markdown("x", card, results).splitlines()[2]
    assert line == (
        "- algorithm: PPO, residual on `dobc_mpc_ripple` (scale 0.1 action units, on each flipper's amplitude "
        "and bias only); residual_on 'amplitude_bias'"
    )
