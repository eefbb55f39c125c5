"""The intervention task scored end to end: its scenarios and suites, the
``manipulator`` scenario key, the hold metrics, ``leaderboard.py --task intervention`` and a residual
trained on ``intervention_train``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import check_task_residual, scored_episode, train_task_residual

import baselines
import ubvms_gym  # noqa: F401  (registers the env ids)
from ubvms_bench import leaderboard
from ubvms_gym.eval import metrics as M
from ubvms_gym.eval.rollout import run
from ubvms_gym.eval.rounding import quantise
from ubvms_gym.sim import scenarios
from ubvms_gym.sim.scenarios import validate_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_intervention_suites_hold_six_scenarios_each_with_the_test_conditions_apart() -> None:
    train, test = scenarios.suite("intervention_train"), scenarios.suite("intervention_test")
    for split, names in (("train", train), ("test", test)):
        assert len(names) == 6 and all(n.startswith(f"intervention_{split}_") for n in names)
        assert all(scenarios.load(n)["task"] == "intervention" for n in names)
    assert not set(train) & set(test)
    for name in test:
        twin = scenarios.load(name.replace("_test_", "_train_"))
        mine = scenarios.load(name)
        assert mine["manipulator"] != twin["manipulator"], name  # the test schedule is not the train one
    kinds = {n.split("_", 2)[2] for n in test}
    assert kinds == {"calm", "current", "payload", "mismatch", "saturation", "waves_noise"}
    assert scenarios.load("intervention_test_calm")["disturbances"] == []


def test_a_scenario_sets_the_schedule_and_an_explicit_keyword_wins() -> None:
    env = gym.make("UBVMS-Intervention-intervention_test_saturation-v0")
    m = env.unwrapped.config.manipulator
    assert (m.duration, m.payload_mass, m.payload_probability, m.reaches) == (1.0, 2.0, 1.0, 5)
    mismatch = gym.make("UBVMS-Intervention-v0", scenario="intervention_test_mismatch").unwrapped.config
    assert mismatch.manipulator.arm.masses == (0.78, 0.65, 0.52) and mismatch.plant_perturbation == 0.25
    given = gym.make("UBVMS-Intervention-v0", scenario="intervention_test_saturation", manipulator={"reaches": 0})
    assert given.unwrapped.config.manipulator.reaches == 0
    assert given.unwrapped.config.manipulator.payload_probability == 0.0  # the whole keyword, not merged
    obs, _ = env.reset(seed=0)
    assert obs.shape == (24,)
    with pytest.raises(ValueError, match="is an intervention scenario, not a station one"):
        gym.make("UBVMS-Station-v0", scenario="intervention_test_calm")


@pytest.mark.parametrize(
    "data,message",
    [
        ({"manipulator": {"reaches": 2}}, "a scenario of the station task takes no 'manipulator'"),
        (
            {"task": "track", "reference": {"type": "line", "speed": 0.1}, "manipulator": {"reaches": 2}},
            "a scenario of the track task takes no 'manipulator'",
        ),
        ({"task": "intervention", "manipulator": {"pause": 0.05}}, "manipulator.pause must be at least 0.1 s"),
        ({"task": "intervention", "manipulator": {"reach": 3}}, "manipulator has unknown key(s) ['reach']"),
        (
            {"task": "intervention", "manipulator": {"arm": {"payload_mass": 1.0}}},
            "arm.payload_mass must be 0: the task draws the payload",
        ),
        (
            {"task": "intervention", "reference": {"type": "line", "speed": 0.1}},
            "a scenario of the intervention task takes no 'reference'",
        ),
    ],
)
def test_scenario_files_validate_the_manipulator_key(data: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError) as err:
        validate_scenario({"description": "x", "suite": "intervention_test", **data}, "my.yaml")
    assert message in str(err.value) and "my.yaml" in str(err.value)


def test_hold_metrics_are_the_errors_from_five_seconds_on() -> None:
    (tr,) = run(lambda env: baselines.make("dobc_arm_ff", env), "intervention_test_payload", [1])
    late = tr.t >= 5.0
    assert late.sum() == 301  # t = 5.00 ... 20.00 s at 0.05 s
    e = tr.pose_error[late]
    assert M.hold_position(tr) == pytest.approx(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)), rel=1e-12)
    assert M.hold_heading(tr) == pytest.approx(np.sqrt(np.mean(e[:, 2] ** 2)), rel=1e-12)
    assert M.hold_position(tr) < M.rms_position(tr)  # the approach from the drawn start is left out
    assert set(M.INTERVENTION_METRICS) == {*M.METRICS, "hold_pos", "hold_psi"} - {"recovery"}


@pytest.mark.slow
def test_leaderboard_task_intervention_scores_its_suite_and_keeps_dobc_arm_ff_to_it(tmp_path: Path) -> None:
    entrants = ["zero", "dobc_antsmc", "dobc_arm_ff"]
    data, row, tr = scored_episode(tmp_path, "intervention", "intervention_test_payload", entrants, "dobc_arm_ff", 1)
    out = tmp_path / "lb"
    assert data["suite"] == "custom" and set(data["aggregate"]["dobc_arm_ff"]) == set(M.INTERVENTION_METRICS)
    assert row["hold_pos"] == quantise(M.hold_position(tr))  # the episode's metric as recorded: 6 digits
    assert row["return"] == quantise(M.episode_return(tr))
    assert "task `intervention` (UBVMS-Intervention-v0)" in (out / "LEADERBOARD.md").read_text()
    assert sorted(p.name for p in out.glob("bar_*.png")) == [
        f"bar_{m}.png" for m in sorted(leaderboard.INTERVENTION_HEADLINE)
    ]
    assert leaderboard.Interface(task="intervention").out == ROOT / "results_intervention"
    # dobc_arm_ff is no entrant of another task; a station scenario is refused on this one.
    assert "dobc_arm_ff" not in [e.name for e in leaderboard.baseline_entrants(task="station")]
    for argv, message in [
        (["--entrants", "dobc_arm_ff"], "unknown entrant(s) ['dobc_arm_ff']"),
        (["--task", "intervention", "--scenarios", "test_gm_current"], "is a station scenario; the leaderboard runs the intervention task"),
    ]:  # fmt: skip
        res = subprocess.run([sys.executable, "leaderboard.py", *argv, "--out", str(tmp_path / "x")], cwd=ROOT,
                             capture_output=True, text=True, timeout=300)  # fmt: skip
        assert res.returncode == 2 and message in res.stderr, res.stderr


@pytest.mark.slow
def test_a_residual_trained_on_the_intervention_task_is_carded_loaded_and_refused_elsewhere(tmp_path: Path) -> None:
    run_dir = train_task_residual(tmp_path, "UBVMS-InterventionResidual-v0", "intervention_train", "dobc_arm_ff", 0.1)
    card = json.loads((run_dir / "model.json").read_text())
    assert card["task"] == "intervention" and card["env_id"] == "UBVMS-InterventionResidual-v0"
    assert card["train_suite"] == "intervention_train" and card["expert"] == "dobc_arm_ff"
    check_task_residual(run_dir, "intervention", "UBVMS-Intervention-v0")
    kept, skipped = leaderboard.on_track(leaderboard.agent_entrants(run_dir), leaderboard.Interface(task="track"))
    assert not kept and "trained on the intervention task" in skipped[run_dir.name]
    cmd = [sys.executable, "train.py", "--algo", "ppo", "--residual", "dobc_arm_ff", "--suite", "intervention_test",
           "--out", str(tmp_path / "x")]  # fmt: skip
    bad = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "intervention_test" in bad.stderr
