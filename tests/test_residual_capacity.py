"""The residual's composition ``allocate`` keeps a saturated wrench's direction.

Hand-computed references: with this vehicle's X layout of four flippers, ``F = B^+ (a * cap)`` is
``f_max (a_u + a_v + a_r, a_u - a_v - a_r, a_u + a_v - a_r, a_u - a_v + a_r)`` for a wrench
action ``a`` (fraction of capacity per axis), so ``a`` is realisable iff the largest of these is at
most ``f_max`` (10 N), and scaling F as a whole scales ``a`` by ``f_max / peak``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import agents
import baselines
from agents import training
from agents.residual import ResidualStationEnv, WrenchSaturation, augment, compose, resolve_compose
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.sim import TaskConfig

ROOT = Path(__file__).resolve().parents[1]
#: The residual PPO shipped before the residual options (card without residual_compose or history): the old-card fixture.
LEGACY = ROOT / "tests" / "data" / "legacy"
WRENCH = TaskConfig.build(action_mode="wrench")
SAT = WrenchSaturation(WRENCH)


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    """Angle between two wrenches (N, N, N m), rad, by the half-angle formula (exact near 0)."""
    a, b = u / np.linalg.norm(u), v / np.linalg.norm(v)
    return 2.0 * float(np.arctan2(np.linalg.norm(a - b), np.linalg.norm(a + b)))


def test_the_hand_computed_layout_matches_the_env_allocation() -> None:
    assert SAT.f_max == 10.0
    a = np.array([[0.3, -0.2, 0.1]])
    np.testing.assert_allclose(SAT.forces(a * SAT.cap), [[2.0, 4.0, 0.0, 6.0]], atol=1e-12)


def test_allocate_keeps_the_direction_of_a_saturated_oblique_command_where_clip_bends_it() -> None:
    # A saturated expert (peak 10 N exactly; float32-exact values) and a residual pushing surge
    # and yaw further: the sum (1.125, 0.25, 0.625) is beyond capacity and beyond 1 in surge.
    expert = np.array([[0.625, 0.25, 0.125]], dtype=np.float32)
    residual = np.array([[1.0, 0.0, 1.0]])
    commanded = np.array([1.125, 0.25, 0.625]) * SAT.cap
    # Allocate: F = 10 (2.0, 0.25, 0.75, 1.5), peak 20, so the action halves.
    sent = compose(expert, residual, 0.5, "allocate", SAT)
    assert sent.dtype == np.float64
    np.testing.assert_allclose(sent, [[0.5625, 0.125, 0.3125]], rtol=0, atol=1e-12)
    # Clip: (1.0, 0.25, 0.625), F = 10 (1.875, 0.125, 0.625, 1.375), which the env scales by 10 / 18.75.
    clipped = compose(expert, residual, 0.5)
    np.testing.assert_array_equal(clipped, [[1.0, 0.25, 0.625]])
    realised = {}
    for name, action in (("allocate", sent[0]), ("clip", clipped[0].astype(np.float64))):
        env = UBVMSStationEnv(action_mode="wrench")
        env.reset(seed=0)
        _, _, _, _, info = env.step(action)
        assert np.abs(info["flipper_forces"]).max() <= SAT.f_max + 1e-9
        realised[name] = info["wrench"]
    np.testing.assert_allclose(realised["allocate"], 0.5 * commanded, rtol=0, atol=1e-12)
    assert _angle(realised["allocate"], commanded) <= 1e-12
    np.testing.assert_allclose(realised["clip"], np.array([1.0, 0.25, 0.625]) * SAT.cap / 1.875, atol=1e-12)
    # arccos of the normalised dot product of (1.125, 0.25, 0.625) cap and (1.0, 0.25, 0.625) cap
    assert _angle(realised["clip"], commanded) == pytest.approx(0.0389051265, abs=1e-9)
    # The sent action is itself realisable: the env's allocation does not change it.
    assert np.abs(SAT.forces(sent * SAT.cap)).max() <= SAT.f_max + 1e-9


def test_allocate_saturates_random_sums_along_their_own_direction() -> None:
    rng = np.random.default_rng(0)
    expert = rng.uniform(-0.4, 0.4, (500, 3)).astype(np.float32)
    residual = rng.uniform(-1.5, 1.5, (500, 3))
    sent = compose(expert, residual, 0.8, "allocate", SAT)
    commanded = (expert + 0.8 * np.clip(residual, -1, 1)) * SAT.cap
    peak = np.abs(SAT.forces(commanded)).max(axis=1)
    assert (peak > SAT.f_max).mean() > 0.5  # most rows need the saturation
    assert np.abs(SAT.forces(sent * SAT.cap)).max() <= SAT.f_max + 1e-9
    factor = np.minimum(1.0, SAT.f_max / peak)  # the hand rule: the whole vector scaled
    np.testing.assert_allclose(sent * SAT.cap, commanded * factor[:, None], rtol=0, atol=1e-12)
    assert np.abs(sent).max() <= 1.0


def _expert_actions(scenario: str, steps: int = 120) -> np.ndarray:
    """The DOBC's wrench actions over a rollout of four seeds of ``scenario``, (4 steps, 3) float32."""
    venv = gym.make_vec(
        "UBVMS-Station-v0", num_envs=4, vectorization_mode="vector_entry_point", action_mode="wrench", scenario=scenario
    )
    expert = baselines.make("dobc_antsmc", venv)
    obs, _ = venv.reset(seed=list(range(4)))
    out = []
    for k in range(steps):
        a, _ = expert.predict(obs, episode_start=np.full(4, k == 0))
        out.append(a)
        obs, *_ = venv.step(a)
    return np.concatenate(out)


def test_a_zero_residual_gives_the_expert_action_exactly_in_both_compositions() -> None:
    acts = _expert_actions("test_saturation")
    peak = np.abs(SAT.forces(acts.astype(np.float64) * SAT.cap)).max(axis=1)
    assert (peak >= SAT.f_max * (1 - 1e-6)).sum() > 50  # the expert saturates: the case that matters
    zero = np.zeros_like(acts)
    np.testing.assert_array_equal(compose(acts, zero, 0.3), acts)
    np.testing.assert_array_equal(compose(acts, zero, 0.3, "allocate", SAT), acts)


def _reference_clip_actions(
    policy: object, obs_seq: list[np.ndarray], starts: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """The composition of the old cards (``"clip"``), written out: ``clip(a_e + 0.3 clip(r), -1, 1)`` float32, and the sums."""
    expert = baselines.make("dobc_antsmc", WRENCH)
    out, sums = [], []
    for obs, start in zip(obs_seq, starts):
        a_e, _ = expert.predict(obs, episode_start=start)
        x = augment(obs, a_e, expert)
        assert x.shape == (obs.shape[0], 21)
        r, _ = policy.model.predict(x, deterministic=True)  # type: ignore[attr-defined]
        sums.append(a_e + 0.3 * np.clip(r, -1.0, 1.0))
        out.append(np.clip(sums[-1], -1.0, 1.0).astype(np.float32))
    return np.concatenate(out), np.concatenate(sums)


def test_the_old_residual_card_composes_as_before_bit_for_bit() -> None:
    card = json.loads((LEGACY / "ppo_residual.json").read_text())
    assert "residual_compose" not in card and "history" not in card  # an old card
    policy = agents.load_policy(LEGACY / "ppo_residual.pt")
    assert policy.composer.how == "clip" and policy.composer.layout.size == 21
    venv = gym.make_vec(
        "UBVMS-Station-v0", num_envs=6, vectorization_mode="vector_entry_point", action_mode="wrench",
        scenario="test_saturation",
    )  # fmt: skip
    obs, _ = venv.reset(seed=list(range(6)))
    obs_seq, starts, got = [], [], []
    for k in range(60):
        start = np.full(6, k == 0)
        a, _ = policy.predict(obs, episode_start=start)
        obs_seq.append(obs.copy())
        starts.append(start)
        got.append(a)
        obs, *_ = venv.step(a)
    want, sums = _reference_clip_actions(policy, obs_seq, starts)
    np.testing.assert_array_equal(np.concatenate(got), want)
    assert want.dtype == np.float32
    assert (np.abs(sums) > 1.0).any(axis=1).sum() >= 5  # the batch holds sums that the clip bends


def test_allocate_is_refused_in_flipper_mode_everywhere_with_the_key(tmp_path: Path, train_residual: Callable) -> None:
    assert resolve_compose(None, "wrench") == "allocate" and resolve_compose(None, "flipper") == "clip"
    with pytest.raises(ValueError, match="residual_compose 'allocate' needs action_mode 'wrench', got 'flipper'"):
        ResidualStationEnv(action_mode="flipper", residual_compose="allocate")
    with pytest.raises(ValueError, match="residual_compose"):
        ResidualStationEnv(action_mode="wrench", residual_compose="bend")
    card = json.loads((LEGACY / "ppo_residual.json").read_text())
    card["residual_compose"] = "allocate"
    card["env_kwargs"] = {"action_mode": "flipper"}
    path = tmp_path / "m.json"
    path.write_text(json.dumps(card))
    with pytest.raises(
        ValueError, match=r"m\.json: .*residual_compose 'allocate' needs env_kwargs.action_mode 'wrench', got 'flipper'"
    ):
        agents.load_policy(path)
    res = train_residual(action_mode="flipper", residual_compose="allocate")
    assert res.returncode == 2, res.stderr[-2000:]
    assert "hp.yml: UBVMS-StationResidual-v0: env_kwargs: residual_compose 'allocate' needs" in res.stderr
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").iterdir())


def test_a_plain_card_may_not_carry_residual_options(tmp_path: Path) -> None:
    from agents.cards import read_card_file

    path = tmp_path / "p.json"
    path.write_text(json.dumps({"algo": "ppo", "residual_compose": "clip"}))
    with pytest.raises(ValueError, match=r"p\.json: .*residual_compose belongs to a residual card"):
        read_card_file(path)


def test_a_run_resumed_from_before_the_option_keeps_composing_by_clip(tmp_path: Path) -> None:
    cfg = training.resolve(training.Args(algo="ppo", residual="dobc_antsmc", out=tmp_path))
    cfg["residual"] = {"expert": "dobc_antsmc", "residual_scale": 0.3, "iae_weight": 0.0}  # before the residual options
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    _, got, _ = training._resumed(training.Args(resume=tmp_path))
    assert got["residual"] == {"expert": "dobc_antsmc", "residual_scale": 0.3, "iae_weight": 0.0,
                               "residual_compose": "clip", "observer_rate": False, "history": 0}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("given,want", [(None, "allocate"), ("clip", "clip")])
def test_train_writes_the_composition_to_the_card_and_load_policy_composes_by_it(
    tmp_path: Path, train_residual: Callable, given: str | None, want: str
) -> None:
    res = train_residual(**({"residual_compose": given} if given else {}))
    assert res.returncode == 0, res.stderr[-3000:]
    (run,) = (tmp_path / "runs").iterdir()
    card = json.loads((run / "model.json").read_text())
    assert (card["residual_compose"], card["observer_rate"], card["history"]) == (want, False, 0)
    assert yaml.safe_load((run / "config.yaml").read_text())["residual"]["residual_compose"] == want
    policy = agents.load_policy(run / "model.pt")
    assert policy.composer.how == want
    # One oblique, saturated step, composed by hand from the policy's own residual.
    obs = np.zeros((1, 15), dtype=np.float32)
    obs[0, 6:8] = [4.0, 3.0]  # target 5 m away, obliquely: the expert saturates
    obs[0, 9:11] = [4.0, 3.0]
    act, _ = policy.predict(obs, episode_start=np.array([True]))
    expert = baselines.make("dobc_antsmc", WRENCH)
    a_e, _ = expert.predict(obs, episode_start=np.array([True]))
    r, _ = policy.model.predict(augment(obs, a_e, expert), deterministic=True)
    np.testing.assert_array_equal(act, compose(a_e, r, 0.3, want, SAT))
