"""Scoring and learning on ``UBVMS-Track-v0``: the tracking metrics by hand, the leaderboard's
``--task track``, and a residual agent trained, carded and loaded on the track task."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import check_task_residual, scored_episode, train_task_residual

import baselines
from ubvms_bench import leaderboard
from ubvms_gym.eval import metrics as M
from ubvms_gym.eval.rollout import run
from ubvms_gym.eval.rounding import quantise
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.sim import scenarios

ROOT = Path(__file__).resolve().parents[1]


def _trajectory(err: np.ndarray, rate: np.ndarray, dt: float = 0.1) -> Trajectory:
    """A hand-made track trajectory: pose errors (T+1, 2) and reference rates (T+1, 2)."""
    n = len(err)
    obs = np.zeros((n, 30))
    obs[:, 15:17] = rate
    pose_error = np.zeros((n, 3))
    pose_error[:, :2] = err
    zeros = np.zeros((n - 1, 3))
    return Trajectory(
        t=np.arange(n) * dt, pose=np.zeros((n, 3)), target=np.zeros(3), pose_error=pose_error,
        disturbance=np.zeros((n, 3)), obs=obs, wrench=zeros, flipper_forces=np.zeros((n - 1, 4)),
        action=zeros, reward=np.zeros(n - 1), dt=dt,
    )  # fmt: skip


def test_along_and_cross_track_errors_by_hand() -> None:
    # Reference moving along +x, then along +y: the error (0.3, -0.4) is 0.3 ahead and 0.4 to the
    # right of travel first (cross -0.4), then 0.4 behind (along -0.4) and 0.3 to the right.
    err = np.array([[9.0, 9.0], [0.3, -0.4], [0.3, -0.4]])
    rate = np.array([[1.0, 0.0], [0.2, 0.0], [0.0, 0.5]])
    tr = _trajectory(err, rate)
    assert M.rms_along_track(tr) == pytest.approx(math.sqrt((0.3**2 + 0.4**2) / 2), rel=1e-12)
    assert M.rms_cross_track(tr) == pytest.approx(math.sqrt((0.4**2 + 0.3**2) / 2), rel=1e-12)
    along, cross = M.along_cross_track(tr)
    np.testing.assert_allclose(along[1:], [0.3, -0.4], atol=1e-15)
    np.testing.assert_allclose(cross[1:], [-0.4, -0.3], atol=1e-15)
    # The two components carry the whole error: along^2 + cross^2 = |e|^2.
    np.testing.assert_allclose(along**2 + cross**2, np.sum(err**2, axis=1), rtol=1e-12)
    assert M.max_tracking_error(tr, start=0.0) == pytest.approx(0.5)


def test_tracking_metrics_refuse_a_station_trajectory() -> None:
    (tr,) = run(lambda env: baselines.make("pid", env), "test_gm_current", [0])
    with pytest.raises(ValueError, match="need a UBVMS-Track-v0 trajectory"):
        M.rms_cross_track(tr)


def test_track_metrics_of_a_rollout_split_the_position_error() -> None:
    (tr,) = run(lambda env: baselines.make("dobc_antsmc", env), "track_test_circle_current", [2])
    along, cross = M.along_cross_track(tr)
    np.testing.assert_allclose(np.hypot(along, cross), M.position_error(tr), rtol=1e-9, atol=1e-12)
    # The mean squares add up: rms_pos^2 = rms_along^2 + rms_cross^2.
    assert M.rms_position(tr) ** 2 == pytest.approx(M.rms_along_track(tr) ** 2 + M.rms_cross_track(tr) ** 2, rel=1e-9)
    assert M.rms_cross_track(tr) > 0 and M.rms_along_track(tr) > 0


def test_leaderboard_task_track_scores_the_track_suite_and_refuses_a_station_scenario(tmp_path: Path) -> None:
    entrants = ["zero", "dobc_antsmc", "pid"]
    data, row, tr = scored_episode(tmp_path, "track", "track_test_circle_current", entrants, "pid", 1)
    out = tmp_path / "lb"
    assert set(data["aggregate"]["pid"]) == set(M.TRACK_METRICS)
    assert row["rms_cross"] == quantise(M.rms_cross_track(tr))  # the episode's metric as recorded: 6 digits
    assert row["iae"] == quantise(M.iae(tr))
    assert "task `track`" in (out / "LEADERBOARD.md").read_text()
    res = subprocess.run(
        [sys.executable, "leaderboard.py", "--task", "track", "--scenarios", "test_gm_current", "--out",
         str(tmp_path / "x")], cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 2 and "is a station scenario; the leaderboard runs the track task" in res.stderr


def test_track_suites_hold_the_track_scenarios_of_their_split() -> None:
    for split in ("train", "test"):
        names = scenarios.suite(f"track_{split}")
        assert len(names) == 6 and all(n.startswith(f"track_{split}_") for n in names)
        assert all(scenarios.load(n)["task"] == "track" for n in names)
    assert not set(scenarios.suite("track_train")) & set(scenarios.suite("track_test"))


@pytest.mark.slow
def test_a_residual_trained_on_the_track_task_is_carded_loaded_and_refused_elsewhere(tmp_path: Path) -> None:
    run_dir = train_task_residual(tmp_path, "UBVMS-TrackResidual-v0", "track_train", "dobc_antsmc", 0.3)
    card = json.loads((run_dir / "model.json").read_text())
    assert card["task"] == "track" and card["env_id"] == "UBVMS-TrackResidual-v0"
    assert card["train_suite"] == "track_train"
    check_task_residual(run_dir, "track", "UBVMS-Track-v0")
    entrants = leaderboard.agent_entrants(run_dir)
    kept, skipped = leaderboard.on_track(entrants, leaderboard.Interface())
    assert not kept and "trained on the track task" in skipped[run_dir.name]
    kept, skipped = leaderboard.on_track(entrants, leaderboard.Interface(task="track"))
    assert [e.name for e in kept] == [run_dir.name] and not skipped


def test_a_track_agents_card_is_written_from_the_track_tasks_results(tmp_path: Path) -> None:
    from agents import cards

    dest = tmp_path / "pretrained"
    dest.mkdir()
    base = {"algo": "ppo", "seed": 0, "timesteps": 10, "wall_time_s": 6.0, "command": "python train.py --algo ppo",
            "env_kwargs": {"action_mode": "wrench"}}  # fmt: skip
    (dest / "tracker__s0.json").write_text(json.dumps({**base, "task": "track", "env_id": "UBVMS-Track-v0"}))
    (dest / "keeper__s0.json").write_text(json.dumps({**base, "env_id": "UBVMS-Station-v0"}))
    stat = {"mean": -1.0, "std": 0.1, "n": 3, "n_total": 3}
    for folder, name, extra in (("results", "keeper", {}), ("results_track", "tracker", {"task": "track"})):
        (tmp_path / folder).mkdir()
        results = {"suite": "s", "seeds": [0], "ranking": [name], "aggregate": {name: {m: stat for m in cards.CARD_METRICS}},
                   **extra}  # fmt: skip
        (tmp_path / folder / "results.json").write_text(json.dumps(results))
    folders = [tmp_path / "results", tmp_path / "results_track"]
    written = {p.stem: p.read_text() for p in cards.write_cards(folders, dest=dest)}
    assert "Rank 1 of 1." in written["tracker__s0"] and "Rank 1 of 1." in written["keeper__s0"]
    with pytest.raises(
        ValueError, match="tracker__s0.json: its agent is scored on the default track of the track task"
    ):
        cards.write_cards(folders[:1], dest=dest)
