"""Metrics on hand-computable trajectories, the runner's determinism, scenarios and the leaderboard CLI."""

from __future__ import annotations

import csv
import dataclasses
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
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.sim import scenarios

ROOT = Path(__file__).resolve().parents[1]


def _traj(err_x: list[float], wrench: list[list[float]] | None = None, dt: float = 0.5, **extra: object) -> Trajectory:
    T = len(err_x) - 1
    e = np.zeros((T + 1, 3))
    e[:, 0] = err_x
    w = np.zeros((T, 3)) if wrench is None else np.array(wrench, dtype=float)
    return Trajectory(
        t=np.arange(T + 1) * dt,
        pose=-e,
        target=np.zeros(3),
        pose_error=e,
        disturbance=np.zeros((T + 1, 3)),
        obs=np.zeros((T + 1, 15)),
        wrench=w,
        flipper_forces=np.ones((T, 4)),
        action=np.zeros((T, 3)),
        reward=-np.arange(T, dtype=float),
        dt=dt,
        **extra,
    )


def test_metrics_on_a_hand_computed_trajectory() -> None:
    tr = _traj([1.0, 0.5, -0.2, 0.1, 0.0], wrench=[[1, 0, 0], [3, 0, 0], [3, -2, 0], [0, 0, 1]])
    assert metrics.episode_return(tr) == -(0 + 1 + 2 + 3)
    assert math.isclose(metrics.iae(tr), (0.5 + 0.2 + 0.1 + 0.0) * 0.5)
    assert math.isclose(metrics.rms_position(tr), math.sqrt((0.25 + 0.04 + 0.01) / 4))
    assert metrics.rms_heading(tr) == 0.0
    assert math.isclose(metrics.control_energy(tr), 4 * 4 * 0.5)  # 4 steps x 4 flippers x 1 N^2 x dt
    # |dtau|_1: 2 + 2 + (3 + 2 + 1) = 10 over 4 steps x 0.5 s
    assert math.isclose(metrics.chattering(tr), 10 / 2.0)
    assert metrics.failed(tr) == 0.0 and metrics.failed(dataclasses.replace(tr, terminated=True)) == 1.0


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
        np.testing.assert_array_equal(x.obs, y.obs)
    np.testing.assert_array_equal(a[1].obs, single.obs)
    np.testing.assert_array_equal(a[1].reward, single.reward)
    # and equal to a plain gym.make rollout with that seed
    env = gym.make("UBVMS-Station-v0", scenario="test_waves_noise", **kw)
    obs, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs, single.obs[0])
    for k in range(20):
        obs, r, *_ = env.step(np.zeros(3, dtype=np.float32))
        assert r == single.reward[k]
    assert len(single.reward) == 400 and single.t[-1] == pytest.approx(20.0)


def test_runner_reports_onset_of_step_scenarios() -> None:
    tr = run(_zero_policy, "test_s1_3dof", [0], env_kwargs={"action_mode": "wrench"})[0]
    assert tr.onset == 4.5 and tr.offset == 8.5 and len(tr.reward) == 240


def test_suites_are_disjoint_and_cover_the_six_scenario_kinds() -> None:
    train, test = set(scenarios.suite("train")), set(scenarios.suite("test"))
    assert not train & test and len(train) == len(test) == 6
    for kind in ("s1_3dof", "s2_3dof", "gm_current", "waves_noise", "model_mismatch", "saturation"):
        assert f"train_{kind}" in train and f"test_{kind}" in test
    # Training draws a random mismatch; the test's is structured (heavier, less damped than nominal).
    assert scenarios.load("train_model_mismatch")["plant_perturbation"] == 0.25
    assert scenarios.load("test_model_mismatch")["plant"] == {
        "m1": 96.0,
        "m2": 120.0,
        "m6": 8.0,
        "d1": 12.5,
        "d2": 15.0,
        "d6": 2.0,
    }


def test_unknown_scenario_or_entrant_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown scenario 'x'; valid: .*test_gm_current"):
        scenarios.load("x")
    with pytest.raises(ValueError, match="unknown suite"):
        scenarios.suite("dev")
    from ubvms_bench import leaderboard

    with pytest.raises(ValueError, match=r"unknown entrant\(s\) \['nobody'\]; valid: .*dobc_antsmc"):
        leaderboard.select(leaderboard.baseline_entrants(), ["nobody"])


def test_scenario_file_with_unknown_key_or_missing_field_is_rejected_with_file_and_key(tmp_path: Path) -> None:
    bad = {"description": "x", "suite": "test", "disturbance": []}
    with pytest.raises(ValueError, match=r"bad.yaml: unknown key\(s\) \['disturbance'\]"):
        scenarios.validate_scenario(bad, str(tmp_path / "bad.yaml"))
    with pytest.raises(ValueError, match="missing required key 'suite'"):
        scenarios.validate_scenario({"description": "x"}, "f.yaml")


@pytest.mark.slow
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
    assert len(rows) == 4 and set(rows[0]) == {"entrant", "scenario", "seed", *metrics.METRICS, "relative_score"}
    data = json.loads((out / "results.json").read_text())
    assert data["ranking"][0] == "dobc_antsmc" and data["aggregate"]["zero"]["return"]["n"] == 2
    assert "| 1 | `dobc_antsmc` |" in (out / "LEADERBOARD.md").read_text()


def test_runner_records_the_observer_estimate_only_for_controllers_that_have_one() -> None:
    import baselines

    with_obs = run(lambda env: baselines.make("dobc_antsmc", env), "test_gm_current", [0])[0]
    without = run(lambda env: baselines.make("antsmc", env), "test_gm_current", [0])[0]
    assert with_obs.d_hat.shape == (400, 3) and without.d_hat is None and "d_hat" not in without.policy_data
    # the estimate follows the true current once the observer has converged (after 2 s)
    err = np.abs(with_obs.d_hat[40:, :2] - with_obs.disturbance[40:-1, :2]).max()
    assert err < 0.02


def test_iae_is_the_right_endpoint_sum_and_a_window_restricts_its_samples() -> None:
    tr = _traj([1.0, 0.5, -0.2, 0.1, 0.4])  # t = 0, 0.5, 1.0, 1.5, 2.0
    assert math.isclose(metrics.iae(tr), (0.5 + 0.2 + 0.1 + 0.4) * 0.5)  # e_0 (the task's) not charged
    assert math.isclose(metrics.iae(tr, 1.0, 2.0), (0.2 + 0.1) * 0.5)  # samples 1.0 <= t < 2.0
    assert math.isclose(metrics.iae(tr, start=1.5), (0.1 + 0.4) * 0.5)
    assert math.isclose(metrics.iae(tr, end=1.0) + metrics.iae(tr, start=1.0), metrics.iae(tr))  # splits exactly
    assert math.isclose(metrics.rms_position(tr, 1.0, 2.0), math.sqrt((0.04 + 0.01) / 2))
    np.testing.assert_array_equal(metrics.window(tr), [False, True, True, True, True])
    assert metrics.iae(tr, 5.0) == 0.0 and math.isnan(metrics.rms_position(tr, 5.0))


def test_settling_recovery_from_onset_and_recovery_after_peak_are_one_instant() -> None:
    # onset 1.0 s (k = 2), offset 4.0 s; the peak 0.3 m at t = 2.0 s; in the band from t = 3.0 s on.
    err = [0.9, 0.0, 0.01, 0.2, 0.3, 0.1, 0.04, 0.02, 0.01, 0.2]
    tr = _traj(err, onset=1.0, offset=4.0)
    assert metrics.settling_time(tr, 0.05, 0.0, 1.0) == 0.5  # from k = 1 (e_0 is not a metric sample)
    assert metrics.recovery_time(tr) == 3.0 - 1.0
    assert metrics.time_of_peak(tr, 1.0, 4.0) == 2.0
    assert metrics.recovery_after_peak(tr) == 3.0 - 2.0
    assert metrics.recovery_after_peak(_traj([0.0] * 6, onset=1.0, offset=None)) == 0.0  # never left the band
    assert metrics.recovery_after_peak(_traj(err, onset=1.0, offset=None)) == math.inf  # out at the end
    assert math.isnan(metrics.recovery_after_peak(_traj(err)))
    assert metrics.settling_time(tr, 0.05) == math.inf  # the last sample (0.2 m) is out of the band


def test_observer_metrics_compare_d_hat_with_d_at_the_start_of_each_step() -> None:
    tr = _traj([0.0] * 5, policy_data={"d_hat": np.array([[0.0, 0, 0], [0.3, 0, 0], [0.52, 0, 0], [0.49, 0, 0]])})
    tr.disturbance[:, 0] = [0.0, 0.5, 0.5, 0.5, 0.5]
    t, err = metrics.observer_error(tr)
    np.testing.assert_allclose(t, [0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(err, [0.0, -0.2, 0.02, -0.01])
    assert metrics.observer_settling_time(tr, 0.025, 0.5) == 1.0
    assert math.isclose(metrics.observer_rms_error(tr, 1.0), math.sqrt((0.02**2 + 0.01**2) / 2))
    assert math.isclose(metrics.observer_max_error(tr, 0.5), 0.2)
    with pytest.raises(ValueError, match="has no d_hat"):
        metrics.observer_error(_traj([0.0] * 3))


def test_plot_summary_is_the_metrics_module() -> None:
    from ubvms_gym.viz.plotting import summary

    tr = _traj([1.0, 0.5, -0.2, 0.1, 0.4], onset=0.5)
    tr.pose_error[:, 2] = [0.5, 0.1, 0.0, -0.1, 0.0]
    m = summary(tr)
    assert m["rms_exy"] == metrics.rms_position(tr)
    assert math.isclose(m["rms_exy"], math.sqrt((0.25 + 0.04 + 0.01 + 0.16) / 4))  # k >= 1, not the reset's 1 m
    assert m["iae"] == metrics.iae(tr) and m["max_exy"] == 0.5 and m["final_exy"] == 0.4
    assert math.isclose(m["rms_epsi_deg"], math.degrees(math.sqrt(0.02 / 4)))


def test_trajectory_keeps_the_old_dict_access_with_a_warning() -> None:
    tr = _traj([1.0, 0.5, 0.2], policy_data={"d_hat": np.ones((2, 3))}, seed=3)
    with pytest.warns(DeprecationWarning, match="no longer a dict"):
        assert tr["t"] is tr.t
    with pytest.warns(DeprecationWarning):
        assert tr["d_hat"] is tr.d_hat and tr["seed"] == 3 and "d_hat" in tr and "nothing" not in tr
    with pytest.warns(DeprecationWarning):
        tr["d_hat"] = np.zeros((2, 3))
        tr["terminated"] = True
    assert np.all(tr.d_hat == 0.0) and tr.terminated
    with pytest.warns(DeprecationWarning), pytest.raises(KeyError):
        tr["nothing"]
    with pytest.warns(DeprecationWarning):
        old = {k: tr[k] for k in tr.keys()}
    with pytest.warns(DeprecationWarning, match="dicts are deprecated"):
        assert metrics.evaluate(old) == metrics.evaluate(tr)  # an old dict still scores
    with pytest.raises(ValueError, match=r"missing key\(s\) \['pose'"):
        Trajectory.from_dict({k: v for k, v in old.items() if k != "pose"})


class _Recorder:
    """A zero-wrench policy with a per-row step counter, ``count`` (n, 1), and a missing ``d_hat``."""

    d_hat = None

    def __init__(self) -> None:
        self.count = np.zeros((1, 1))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        n = 1 if np.ndim(obs) == 1 else len(obs)
        self.count = (0 if episode_start is not None and np.all(episode_start) else self.count) + np.ones((n, 1))
        return np.zeros((n, 3) if np.ndim(obs) == 2 else 3), state


def test_rollout_of_a_wrapped_single_env_calls_back_each_step_and_equals_the_batch() -> None:
    from ubvms_gym.eval.rollout import rollout

    env = gym.wrappers.RecordEpisodeStatistics(
        gym.make("UBVMS-Station-v0", scenario="test_s1_3dof", action_mode="wrench")
    )
    calls: list[tuple[int, float]] = []
    single = rollout(
        env,
        _Recorder(),
        [3, 5],
        record=("d_hat", "count"),
        on_step=lambda k, obs, info: calls.append((k, info["time"])),
    )
    assert [k for k, _ in calls] == list(range(241)) * 2 and calls[240][1] == pytest.approx(12.0)
    venv = gym.make_vec(
        "UBVMS-Station-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        scenario="test_s1_3dof",
        action_mode="wrench",
    )
    batch = rollout(venv, _Recorder(), [3, 5], record=("d_hat", "count"))
    for s, b in zip(single, batch):
        assert s.seed == b.seed and s.scenario == b.scenario == "test_s1_3dof" and s.entrant == "_Recorder"
        for key in ("t", "obs", "pose", "pose_error", "disturbance", "wrench", "flipper_forces", "action", "reward"):
            np.testing.assert_array_equal(getattr(s, key), getattr(b, key))
        assert s.d_hat is None and set(s.policy_data) == {"count"}
        np.testing.assert_array_equal(s.policy_data["count"][:, 0], np.arange(1, 241))
    with pytest.raises(ValueError, match="seeds has 3 entries for a vector env of 2"):
        rollout(venv, None, [0, 1, 2])


def test_rollout_rejects_a_policy_attribute_that_is_only_sometimes_there() -> None:
    from ubvms_gym.eval.rollout import rollout

    class Flaky(_Recorder):
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.d_hat = None if self.count[0, 0] >= 2 else np.zeros(3)
            return super().predict(obs, state, episode_start, deterministic)

    with pytest.raises(ValueError, match=r"policy attribute\(s\) \['d_hat'\] were None at some steps only"):
        rollout(gym.make("UBVMS-Station-v0", action_mode="wrench"), Flaky(), [0], max_steps=5)
