"""The twelfth red-team round's breaks: the README tool published a board with forged cells and a
spread table from an unchecked results.json, an MPC controller (and a residual env on one) could not
be copied once it had acted, the residual ids' vector entry point had no size bound and misnamed
its keywords, a task could take the residual ids' names, and figures took a broken time axis."""

from __future__ import annotations

import copy
import dataclasses
import json
import pickle
import re
import shutil
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from cli_checks import exit_2

import agents  # noqa: F401  (registers the residual ids)
import baselines
from ubvms_bench.tools import update_readme
from ubvms_gym.eval.rollout import record_trajectory
from ubvms_gym.sim.spec import TaskSpec
from ubvms_gym.tasks import Task, station
from ubvms_gym.viz.plotting import plot_trajectory

ROOT = Path(__file__).resolve().parents[1]


def _results_copy(tmp_path: Path) -> Path:
    out = tmp_path / "res"
    shutil.copytree(ROOT / "results", out)
    return out


@pytest.mark.parametrize("forge", ["cell", "row"])
def test_a_board_with_a_forged_cell_or_row_is_not_published(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], forge: str
) -> None:
    """Only each row's name and return were compared: a forged rms_pos or relative score, or a row
    added after the last, was published."""
    res = _results_copy(tmp_path)
    board = res / "LEADERBOARD.md"
    text = board.read_text()
    lines = text.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("| 1 | "))
    if forge == "cell":
        cells = lines[k].split(" | ")
        cells[3] = "0.001 ± 0"  # rms_pos... whichever column: any cell but name and return
        lines[k] = " | ".join(cells)
    else:
        last = max(i for i, line in enumerate(lines) if re.match(r"^\| \d+ \| `", line))
        lines.insert(last + 1, "| 99 | `my_agent` | -0.01 ± 0 | 1 | 2 |")
    board.write_text("\n".join(lines) + "\n")
    err = exit_2(update_readme.main, ["--results", str(res)], capsys)
    assert (
        f"{board}: line {k + 1 if forge == 'cell' else last + 2} has " in err
        and "publish the board its run wrote" in err
    )


def test_the_spread_section_is_published_only_from_the_checked_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A one-episode results.json emptied the table, a list crashed it (TypeError)."""
    x = tmp_path / "x"
    x.mkdir()
    (x / "results.json").write_text(json.dumps({"episodes": [{"entrant": "pid"}]}))
    assert "section 'scenario-spread'" in exit_2(update_readme.main, ["--results", str(x)], capsys)
    (x / "results.json").write_text("[1, 2]")
    assert "not a leaderboard's results.json" in exit_2(update_readme.main, ["--results", str(x)], capsys)


@pytest.mark.parametrize("name", ["mpc", "dobc_mpc"])
def test_an_mpc_controller_that_has_acted_copies_and_plans_alike(name: str) -> None:
    """``TypeError: cannot pickle 'module' object`` (OSQP's solvers)."""
    env = gym.make("UBVMS-Station-v0", action_mode="wrench", scenario="test_gm_current")
    ctrl = baselines.make(name, env)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        action, _ = ctrl.predict(obs)
        obs = env.step(action)[0]
    for twin in (copy.deepcopy(ctrl), pickle.loads(pickle.dumps(ctrl))):
        # A copy sets up its solvers anew (a cold start): the same plan to the solver's tolerance.
        np.testing.assert_allclose(twin.predict(obs)[0], copy.deepcopy(ctrl).predict(obs)[0], atol=1e-6)


def test_a_residual_env_on_dobc_mpc_copies_mid_episode() -> None:
    env = gym.make("UBVMS-StationResidual-v0", action_mode="wrench", expert="dobc_mpc")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(3, np.float32))
    twin = copy.deepcopy(env)
    a = [env.step(np.zeros(3, np.float32))[0] for _ in range(5)]
    b = [twin.step(np.zeros(3, np.float32))[0] for _ in range(5)]
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_the_residual_vector_entry_point_is_bounded_and_names_its_keywords() -> None:
    make = "UBVMS-StationResidual-v0"
    with pytest.raises(ValueError, match=r"num_envs must be an integer in \[1, 10000\], got 10000000"):
        gym.make_vec(make, num_envs=10**7, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="max_episode_steps must be an integer >= 1 or None, got True"):
        gym.make_vec(make, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=True)
    with pytest.raises(
        ValueError, match="autoreset_mode: UBVMS-StationResidual-v0's vector env is Gymnasium's SyncVectorEnv"
    ):
        gym.make_vec(make, num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="SameStep")
    with pytest.raises(ValueError, match=r"did you mean 'num_envs'\? valid: \['num_envs', 'max_episode_steps'"):
        gym.make_vec(make, num_envs=2, vectorization_mode="vector_entry_point", num_env=3)


def test_a_task_title_may_not_take_the_residual_ids() -> None:
    with pytest.raises(ValueError, match="a title may not end in 'Residual'"):
        Task(name="hold", title="StationResidual", entry_point="m:A", vector_entry_point="m:B", spec=TaskSpec,
             stages="station", layout=station.layout)  # fmt: skip


@pytest.mark.parametrize("t", ["zeros", "short"])
def test_a_figure_of_a_broken_time_axis_names_it(t: str) -> None:
    """A constant time axis was a ZeroDivisionError, a short one matplotlib's shape error."""
    env = gym.make("UBVMS-Station-v0")
    tr = record_trajectory(env, baselines.make("pid", env), seed=0, max_steps=12)
    bad = dataclasses.replace(tr, t=np.zeros_like(tr.t) if t == "zeros" else tr.t[:5])
    with pytest.raises(ValueError, match="^the trajectory: t must be increasing times, one per pose sample"):
        plot_trajectory(bad)
    assert replace(tr).t is tr.t
