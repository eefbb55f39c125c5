"""train.py --snapshot-freq and ubvms-snapshots: the policies a run passes through, scored three ways."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from conftest import ROOT, TINY_RESIDUAL

import agents
import agents.training as agents_training
from agents.cards import read_card_file
from agents.training import SNAPSHOTS, check_saved, set_aside_snapshots, snapshot_path
from agents.weights import read_weights
from ubvms_bench.tools import snapshots as tool
from ubvms_gym.io import KILL_AFTER_ENV, read_yaml

FREQ = 500
#: One rollout of TINY_RESIDUAL: 64 steps in each of the six train scenarios' sub-envs.
ROLLOUT = 6 * 64


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny residual PPO run of 4 rollouts with a snapshot every ``FREQ`` steps."""
    where = tmp_path_factory.mktemp("snap")
    hp = where / "hp.yml"
    hp.write_text(yaml.safe_dump({"UBVMS-StationResidual-v0": {**TINY_RESIDUAL, "n_timesteps": 4 * ROLLOUT}}))
    cmd = [sys.executable, "train.py", "--algo", "ppo", "--residual", "--hyperparams", str(hp), "--eval-freq", "0",
           "--out", str(where / "runs"), "--no-progress", "--snapshot-freq", str(FREQ)]  # fmt: skip
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    (found,) = (where / "runs").iterdir()
    return found


def test_snapshots_are_the_initial_policy_one_per_freq_steps_and_the_final_one(run_dir: Path) -> None:
    # Rollout starts at 0, 384, 768, 1152: a snapshot at 0, at 768 (the first 500 or more after 0), none at
    # 1152 (384 after 768), and the final policy at 1536.
    assert [step for step, _ in tool.snapshots(run_dir / SNAPSHOTS)] == [0, 2 * ROLLOUT, 4 * ROLLOUT]
    first, final = read_weights(snapshot_path(run_dir, 0)), read_weights(snapshot_path(run_dir, 4 * ROLLOUT))
    assert not first["action_net.weight"].any() and not first["action_net.bias"].any()  # the zeroed residual head
    model = read_weights(run_dir / "model.pt")
    assert final.keys() == model.keys() and all(torch.equal(final[k], model[k]) for k in model)
    card = read_card_file(snapshot_path(run_dir, 2 * ROLLOUT).with_suffix(".json"))
    assert card["timesteps"] == 2 * ROLLOUT and card["selected"] == f"snapshot at step {2 * ROLLOUT} of {4 * ROLLOUT}"
    assert card["updates"] == 2  # two rollouts trained, one epoch of one batch each


def test_the_saved_config_of_a_snapshot_run_is_accepted_by_resume(run_dir: Path) -> None:
    cfg = check_saved(read_yaml(run_dir / "config.yaml"), run_dir / "config.yaml")
    assert cfg["args"]["snapshot_freq"] == FREQ


def test_a_zeroed_head_keeps_the_noise_and_acts_as_the_expert(run_dir: Path, tmp_path: Path) -> None:
    pt = snapshot_path(run_dir, 4 * ROLLOUT)
    zero = tool.zero_head(pt, "ppo", tmp_path)
    assert tool.log_std(zero) == tool.log_std(pt)
    obs = np.random.default_rng(0).normal(size=(5, agents.load_policy(pt).composer.obs_dim)).astype(np.float32)
    mine, expert = agents.load_policy(zero), agents.load_policy(snapshot_path(run_dir, 0))
    assert np.array_equal(mine.predict(obs)[0], expert.predict(obs)[0])  # a zero residual: the expert's action
    assert not np.array_equal(agents.load_policy(pt).predict(obs)[0], expert.predict(obs)[0])  # it learned something


@pytest.mark.slow
def test_the_curve_starts_at_the_expert_and_its_noise(run_dir: Path, tmp_path: Path) -> None:
    rows = list(tool.curve(run_dir / SNAPSHOTS, [20_000, 20_001]))
    by = {(r["step"], r["scenario"]): r for r in rows}
    names = [r["scenario"] for r in rows if r["step"] == -1]
    assert len(names) == 6
    for name in names:
        # The zero residual at step 0 is the expert alone (the ResidualPolicy composes nothing), and its
        # sampled actions are the zeroed head's: the same draws, the same noise.
        assert by[(0, name)]["deterministic"] == by[(-1, name)]["deterministic"]
        assert by[(0, name)]["sampled"] == by[(0, name)]["expert_with_noise"]
        assert by[(0, name)]["sampled"] != by[(0, name)]["deterministic"]  # the noise (log std 0) changes the return
    means = tool.suite_means(rows)
    assert set(means) == {-1, 0, 2 * ROLLOUT, 4 * ROLLOUT} and set(means[0]) == set(tool.MODES)
    assert means[-1] == {"deterministic": pytest.approx(np.mean([by[(-1, n)]["deterministic"] for n in names]))}


def test_the_tool_names_a_run_without_snapshots_and_a_bad_seed_count(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for argv, said in (
        ([str(tmp_path)], f"no snapshots in {tmp_path / 'snapshots'} (train with --snapshot-freq N"),
        ([str(tmp_path / "nowhere")], f"{tmp_path / 'nowhere'}: no such folder"),
        ([str(run_dir), "--seeds", "0"], "--seeds"),
    ):
        with pytest.raises(SystemExit) as stop:
            tool.main([*argv, "--no-progress"])
        assert stop.value.code == 2 and said in capsys.readouterr().err


def test_train_py_refuses_a_snapshot_freq_below_one() -> None:
    done = subprocess.run([sys.executable, "train.py", "--snapshot-freq", "0"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2 and "--snapshot-freq must be positive, got 0" in done.stderr


def _train(where: Path, *flags: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    hp = where / "hp.yml"
    hp.write_text(yaml.safe_dump({"UBVMS-StationResidual-v0": {**TINY_RESIDUAL, "n_timesteps": 8 * ROLLOUT}}))
    cmd = [sys.executable, "train.py", "--algo", "ppo", "--residual", "--hyperparams", str(hp), "--eval-freq", "0",
           "--out", str(where / "runs"), "--no-progress", *flags]  # fmt: skip
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240, env={**os.environ, **(env or {})})


def test_a_resumed_run_sets_aside_the_killed_runs_later_snapshots_and_keeps_the_spacing(tmp_path: Path) -> None:
    # Checkpoints every 1000 steps fall at 1152 and 2304; killed while writing the second, the run keeps the
    # checkpoint of 1152 but has made the snapshot of 1536, which the resumed run does not repeat bit for bit.
    killed = _train(tmp_path, "--snapshot-freq", str(FREQ), "--checkpoint-freq", "1000",
                    env={KILL_AFTER_ENV: "policy.pt:2"})  # fmt: skip
    assert killed.returncode == -9, killed.stderr
    (run,) = (tmp_path / "runs").iterdir()
    assert agents_training.snapshot_steps(run) == [0, 2 * ROLLOUT, 4 * ROLLOUT]
    resumed = subprocess.run([sys.executable, "train.py", "--resume", str(run), "--no-progress"], cwd=ROOT,
                             capture_output=True, text=True, timeout=240)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert f"snapshots of steps [{4 * ROLLOUT}] were made after the checkpoint of step {3 * ROLLOUT}" in resumed.stderr
    assert sorted(p.name for p in (run / SNAPSHOTS / "abandoned").iterdir()) == [
        "step_000001536.json",
        "step_000001536.pt",
    ]
    # The spacing of an uninterrupted run (no snapshot at the resume step): 768 + 768 = 1536, 2304, 3072.
    assert agents_training.snapshot_steps(run) == [0, 2 * ROLLOUT, 4 * ROLLOUT, 6 * ROLLOUT, 8 * ROLLOUT]


def test_set_aside_returns_the_last_snapshot_kept(tmp_path: Path) -> None:
    (tmp_path / SNAPSHOTS).mkdir()
    for n in (0, 768, 1536):
        for suffix in (".pt", ".json"):
            snapshot_path(tmp_path, n).with_suffix(suffix).write_text("x")
    assert set_aside_snapshots(tmp_path, 2000) == 1536 and not (tmp_path / SNAPSHOTS / "abandoned").exists()
    assert set_aside_snapshots(tmp_path, 1152) == 768
    assert agents_training.snapshot_steps(tmp_path) == [0, 768]


def test_the_tool_refuses_snapshots_of_two_runs_and_an_output_in_the_way(run_dir: Path, tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    folder = tmp_path / SNAPSHOTS
    shutil.copytree(run_dir / SNAPSHOTS, folder)
    card = json.loads((folder / "step_000001536.json").read_text())
    (folder / "step_000001536.json").write_text(json.dumps({**card, "expert": "pid"}))
    (folder / "step_x.pt").write_text("not a snapshot")
    with pytest.raises(SystemExit):
        tool.main([str(folder), "--no-progress"])  # the snapshots folder itself is taken too
    err = capsys.readouterr().err
    assert "left out ['step_x.pt']" in err
    assert f"{folder / 'step_000001536.json'}: ['expert'] differ from" in err
    (folder / "curve" / "curve.csv").mkdir(parents=True)
    with pytest.raises(SystemExit):
        tool.main([str(run_dir), "--out", str(folder / "curve"), "--no-progress"])
    assert "under the names of its outputs, but not as regular files" in capsys.readouterr().err
