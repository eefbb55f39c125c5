"""Metrics on hand-computable trajectories, the runner's determinism, scenarios and the leaderboard CLI."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from ubvms_gym.eval import metrics
from ubvms_gym.eval.rollout import run
from ubvms_gym.sim import scenarios

ROOT = Path(__file__).resolve().parents[1]


def _traj(err_x: list[float], wrench: list[list[float]] | None = None, dt: float = 0.5, **extra: object) -> dict:
    T = len(err_x) - 1
    e = np.zeros((T + 1, 3))
    e[:, 0] = err_x
    w = np.zeros((T, 3)) if wrench is None else np.array(wrench, dtype=float)
    return {
        "t": np.arange(T + 1) * dt,
        "pose_error": e,
        "wrench": w,
        "flipper_forces": np.ones((T, 4)),
        "reward": -np.arange(T, dtype=float),
        "dt": dt,
        "terminated": False,
        **extra,
    }


def test_metrics_on_a_hand_computed_trajectory() -> None:
    tr = _traj([1.0, 0.5, -0.2, 0.1, 0.0], wrench=[[1, 0, 0], [3, 0, 0], [3, -2, 0], [0, 0, 1]])
    assert metrics.episode_return(tr) == -(0 + 1 + 2 + 3)
    assert math.isclose(metrics.iae(tr), (0.5 + 0.2 + 0.1 + 0.0) * 0.5)
    assert math.isclose(metrics.rms_position(tr), math.sqrt((0.25 + 0.04 + 0.01) / 4))
    assert metrics.rms_heading(tr) == 0.0
    assert math.isclose(metrics.control_energy(tr), 4 * 4 * 0.5)  # 4 steps x 4 flippers x 1 N^2 x dt
    # |dtau|_1: 2 + 2 + (3 + 2 + 1) = 10 over 4 steps x 0.5 s
    assert math.isclose(metrics.chattering(tr), 10 / 2.0)
    assert metrics.failed(tr) == 0.0 and metrics.failed({**tr, "terminated": True}) == 1.0


def test_max_deviation_and_recovery_time_after_onset() -> None:
    err = [0.0, 0.0, 0.2, 0.3, 0.04, 0.02, 0.01, 0.2]  # onset at t = 1.0 s (k = 2), offset 3.5 s
    tr = _traj(err, onset=1.0, offset=3.5)
    assert math.isclose(metrics.max_deviation(tr), 0.3)
    assert math.isclose(metrics.max_deviation(_traj([0.9] * 10 + [0.1, 0.2] * 6)), 0.2)  # from 5 s without onset
    assert math.isclose(metrics.recovery_time(tr), 2.0 - 1.0)  # in band from k = 4 (t = 2.0)
    assert metrics.recovery_time(_traj(err, onset=1.0, offset=None)) == math.inf  # out of band at the end
    assert metrics.recovery_time(_traj([0.0] * 5, onset=0.5, offset=None)) == 0.0
    assert math.isnan(metrics.recovery_time(_traj(err)))


def _zero_policy(env: object) -> object:
    class Zero:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((obs.shape[0], 3)), state

    return Zero()


def test_runner_is_deterministic_and_batch_equals_single_env() -> None:
    kw = {"action_mode": "wrench"}
    a = run(_zero_policy, "test_waves_noise", [3, 4, 5], env_kwargs=kw)
    b = run(_zero_policy, "test_waves_noise", [3, 4, 5], env_kwargs=kw)
    single = run(_zero_policy, "test_waves_noise", [4], env_kwargs=kw)[0]
    for x, y in zip(a, b):
        assert metrics.evaluate(x) == metrics.evaluate(y)
        np.testing.assert_array_equal(x["obs"], y["obs"])
    np.testing.assert_array_equal(a[1]["obs"], single["obs"])
    np.testing.assert_array_equal(a[1]["reward"], single["reward"])
    # and equal to a plain gym.make rollout with that seed
    env = gym.make("UBVMS-Station-v0", scenario="test_waves_noise", **kw)
    obs, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs, single["obs"][0])
    for k in range(20):
        obs, r, *_ = env.step(np.zeros(3, dtype=np.float32))
        assert r == single["reward"][k]
    assert len(single["reward"]) == 400 and single["t"][-1] == pytest.approx(20.0)


def test_runner_reports_onset_of_step_scenarios() -> None:
    tr = run(_zero_policy, "test_s1_3dof", [0], env_kwargs={"action_mode": "wrench"})[0]
    assert tr["onset"] == 4.5 and tr["offset"] == 8.5 and len(tr["reward"]) == 240


def test_suites_are_disjoint_and_cover_the_issue_scenarios() -> None:
    train, test = set(scenarios.suite("train")), set(scenarios.suite("test"))
    assert not train & test and len(train) == len(test) == 6
    for kind in ("s1_3dof", "s2_3dof", "gm_current", "waves_noise", "model_mismatch", "saturation"):
        assert f"train_{kind}" in train and f"test_{kind}" in test
    assert scenarios.load("test_model_mismatch")["plant_perturbation"] == 0.25


def test_unknown_scenario_or_entrant_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown scenario 'x'; valid: .*test_gm_current"):
        scenarios.load("x")
    with pytest.raises(ValueError, match="unknown suite"):
        scenarios.suite("dev")
    sys.path.insert(0, str(ROOT))
    import leaderboard

    with pytest.raises(ValueError, match=r"unknown entrant\(s\) \['nobody'\]; valid: .*dobc_antsmc"):
        leaderboard.select(leaderboard.baseline_entrants(), ["nobody"])


def test_scenario_file_with_unknown_key_or_missing_field_is_rejected_with_file_and_key(tmp_path: Path) -> None:
    bad = {"description": "x", "suite": "test", "disturbance": []}
    with pytest.raises(ValueError, match=r"bad.yaml: unknown key\(s\) \['disturbance'\]"):
        scenarios.validate_scenario(bad, str(tmp_path / "bad.yaml"))
    with pytest.raises(ValueError, match="missing required key 'suite'"):
        scenarios.validate_scenario({"description": "x"}, "f.yaml")


def test_leaderboard_cli_smoke_writes_all_files(tmp_path: Path) -> None:
    out = tmp_path / "lb"
    cmd = [sys.executable, str(ROOT / "leaderboard.py"), "--scenarios", "test_s1_3dof", "--seeds", "2",
           "--out", str(out), "--entrants", "zero", "dobc_antsmc", "--no-progress"]  # fmt: skip
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    for name in ("LEADERBOARD.md", "results.csv", "results.json", "bar_return.png", "bar_iae.png"):
        assert (out / name).stat().st_size > 0, name
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 and set(rows[0]) == {"entrant", "scenario", "seed", *metrics.METRICS}
    data = json.loads((out / "results.json").read_text())
    assert data["ranking"][0] == "dobc_antsmc" and data["aggregate"]["zero"]["return"]["n"] == 2
    assert "| 1 | `dobc_antsmc` |" in (out / "LEADERBOARD.md").read_text()


def test_runner_records_the_observer_estimate_only_for_controllers_that_have_one() -> None:
    import baselines

    with_obs = run(lambda env: baselines.make("dobc_antsmc", env), "test_gm_current", [0])[0]
    without = run(lambda env: baselines.make("antsmc", env), "test_gm_current", [0])[0]
    assert with_obs["d_hat"].shape == (400, 3) and "d_hat" not in without
    # the estimate follows the true current once the observer has converged (after 2 s)
    err = np.abs(with_obs["d_hat"][40:, :2] - with_obs["disturbance"][40:-1, :2]).max()
    assert err < 0.02
