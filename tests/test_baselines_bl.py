"""``dobc_antsmc_bl``: the paper's DOBC with its tuned boundary layer, and the tuning script."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
import ubvms_gym  # noqa: F401  (registers the env)
from baselines import tune_boundary_layer as tune
from baselines.controllers import TUNED_BOUNDARY_LAYER
from ubvms_gym.eval.metrics import episode_return
from ubvms_gym.eval.rollout import run


def test_smoothed_entry_is_the_paper_law_with_the_tuned_layer_and_still_overrides_and_validates() -> None:
    env = gym.make("UBVMS-Station-v0")
    paper_gains = baselines.make("dobc_antsmc", env).gains
    g = baselines.make("dobc_antsmc_bl", env).gains
    assert g.boundary_layer == TUNED_BOUNDARY_LAYER == 0.5
    # every other gain is the paper's
    assert {k: v for k, v in vars(g).items() if k != "boundary_layer"} == {
        k: v for k, v in vars(paper_gains).items() if k != "boundary_layer"
    }
    assert baselines.make("dobc_antsmc_bl", env, boundary_layer=0.03, k=5.0).gains.boundary_layer == 0.03
    assert baselines.make("dobc_antsmc", env).gains.boundary_layer == 0.0  # the paper's law is untouched
    with pytest.raises(ValueError, match="gain 'boundary_layer' must be >= 0, got -1"):
        baselines.make("dobc_antsmc_bl", env, boundary_layer=-1)
    with pytest.raises(ValueError, match=r"unknown gain\(s\) \['phi'\] for controller 'dobc_antsmc_bl'"):
        baselines.make("dobc_antsmc_bl", env, phi=0.5)


def test_smoothed_entry_acts_exactly_as_dobc_antsmc_with_that_boundary_layer() -> None:
    a = run(lambda env: baselines.make("dobc_antsmc_bl", env), "test_s1_3dof", [0, 1], record=())
    b = run(lambda env: baselines.make("dobc_antsmc", env, boundary_layer=0.5), "test_s1_3dof", [0, 1], record=())
    c = run(lambda env: baselines.make("dobc_antsmc", env), "test_s1_3dof", [0, 1], record=())
    for x, y, z in zip(a, b, c):
        np.testing.assert_array_equal(x.wrench, y.wrench)
        assert episode_return(x) == episode_return(y) != episode_return(z)


def test_registry_labels_and_colours_are_distinct() -> None:
    labels = [e.label for e in baselines.REGISTRY.values()]
    colours = [e.colour for e in baselines.REGISTRY.values()]
    assert len(set(labels)) == len(labels) and len(set(colours)) == len(colours)


def test_choice_is_the_smallest_layer_within_the_tolerance_of_the_best() -> None:
    rows = [
        {"phi": 0.0, "mean_return": -2.0},
        {"phi": 0.1, "mean_return": -1.02},  # 2 % short of the best
        {"phi": 0.5, "mean_return": -1.004},  # 0.4 % short: within 0.5 %
        {"phi": 2.0, "mean_return": -1.001},
        {"phi": math.inf, "mean_return": -1.0},  # the eta = 0 limit: a reference, never chosen
    ]
    assert tune.choose(rows) == 0.5
    assert tune.choose(rows, tolerance=0.03) == 0.1
    assert tune.choose(rows[:-1], tolerance=0.0) == 2.0  # the argmax when the limit is not in the rows
    with pytest.raises(ValueError, match="no finite boundary layer within"):
        tune.choose([{"phi": math.inf, "mean_return": -1.0}, {"phi": 0.0, "mean_return": -2.0}])


def test_tuning_refuses_the_test_suite_and_reports_the_surface_on_train() -> None:
    with pytest.raises(ValueError, match="suite 'test' is held apart"):
        tune.surface([0.5], 1, suite="test")
    rows = tune.surface([0.0, 0.5], 2)
    assert [r["phi"] for r in rows] == [0.0, 0.5, math.inf]
    assert sorted(rows[0]["per_scenario"]) == sorted(f"train_{k}" for k in (
        "s1_3dof", "s2_3dof", "gm_current", "waves_noise", "model_mismatch", "saturation"))  # fmt: skip
    # the surface's mean is the mean of the episodes, recomputed here through the one rollout
    ref = [episode_return(t) for s in rows[1]["per_scenario"] for t in run(
        lambda env: baselines.make("dobc_antsmc_bl", env), s, [0, 1], record=())]  # fmt: skip
    assert rows[1]["mean_return"] == pytest.approx(float(np.mean(ref)), rel=1e-12)
    assert rows[1]["mean_return"] > rows[0]["mean_return"]  # smoothing pays on train (the script's finding)


def test_tuning_cli_rejects_bad_arguments_with_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    for argv, msg in ((["--episodes", "0"], "--episodes must be >= 1"), (["--grid", "-0.1"], "--grid values")):
        with pytest.raises(SystemExit) as exc:
            tune.main(argv)
        assert exc.value.code == 2 and msg in capsys.readouterr().err
