"""The eleventh red-team round's breaks: a masked reset with a seed reseeded the sub-envs it kept, a
copied vector env's masks and outputs became writable, task info keys could take a vector env's
keys, non-finite trajectories crashed the figures inside matplotlib, and the Makefile's install
stamp was shared by interpreters; and minor ones."""

from __future__ import annotations

import copy
import dataclasses
import os
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from cli_checks import probe_task

import baselines
import ubvms_gym  # noqa: F401  (registers the ids)
from ubvms_gym.envs.sb3 import SuiteVecEnv
from ubvms_gym.eval.rollout import record_trajectory
from ubvms_gym.viz.plotting import plot_comparison, plot_trajectory

ROOT = Path(__file__).resolve().parents[1]
NOISY = [
    {"channel": "observation", "type": "white_noise", "axis": "x", "sigma": 0.05},
    {"channel": "kinematic", "type": "gauss_markov", "axis": "xy", "sigma": 0.1, "tau": 1.0, "direction": 0.5},
]
BASE = probe_task()


def _kept_sub_env(seed: int | list | None) -> np.ndarray:
    """Sub-env 1's observations over 10 steps after a masked reset of sub-env 0 with ``seed``."""
    v = gym.make_vec("UBVMS-Station-v0", num_envs=2, vectorization_mode="vector_entry_point", action_mode="wrench",
                     disturbances=NOISY)  # fmt: skip
    v.reset(seed=0)
    a = np.zeros((2, 3), np.float32)
    for _ in range(5):
        v.step(a)
    v.reset(seed=seed, options={"reset_mask": np.array([True, False])})
    return np.array([v.step(a)[0][1] for _ in range(10)])


def test_a_masked_reset_with_a_seed_seeds_only_the_sub_envs_it_resets() -> None:
    """Sub-env 1's stream was replaced mid-episode (its observations moved by up to 0.157)."""
    kept = _kept_sub_env(None)
    np.testing.assert_array_equal(_kept_sub_env(123), kept)
    np.testing.assert_array_equal(_kept_sub_env([5, None]), kept)


def test_a_masked_reset_with_a_seed_gives_the_reset_sub_env_that_seeds_episode() -> None:
    v = gym.make_vec("UBVMS-Station-v0", num_envs=2, vectorization_mode="vector_entry_point", disturbances=NOISY)
    v.reset(seed=0)
    obs, _ = v.reset(seed=7, options={"reset_mask": np.array([True, False])})
    single = gym.make("UBVMS-Station-v0", disturbances=NOISY)
    np.testing.assert_array_equal(obs[0], single.reset(seed=7)[0])  # sub-env 0 takes seed + 0


def test_a_copied_vector_env_keeps_its_masks_and_outputs_read_only() -> None:
    v = gym.make_vec("UBVMS-Station-v0", num_envs=3, vectorization_mode="vector_entry_point")
    v.reset(seed=0)
    w = copy.deepcopy(v)
    obs, _, _, _, info = w.step(np.zeros((3, 16), np.float32))
    for array in (info["_time"], obs, info["pose_error"]):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0
    assert info["_pose_error"].all()


@pytest.mark.parametrize("key", ["_time", "final_obs", "final_info", "Extra", ""])
def test_a_task_info_key_may_not_be_a_vector_envs_key(key: str) -> None:
    with pytest.raises(ValueError, match=rf"info key {key!r} must match"):
        replace(BASE, info=((key, "info_err"),))


def test_a_task_info_key_given_twice_is_refused() -> None:
    with pytest.raises(ValueError, match="info key 'extra' is given 2 times"):
        replace(BASE, info=(("extra", "info_err"), ("extra", "info_d")))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"layout": 5}, "layout must be a function of the TaskConfig"),
        ({"entry_point": "nowhere"}, "an entry point must be 'module:Class'"),
        ({"scenario_requires": ("reference",)}, r"scenario_requires \['reference'\] are not among its scenario_keys"),
    ],
)
def test_other_task_fields_are_checked_when_the_task_is_made(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        replace(BASE, **changes)


@pytest.mark.parametrize("value", [np.nan, np.inf, -1e300])
def test_a_figure_of_a_trajectory_with_values_it_cannot_draw_names_it(value: float) -> None:
    """NaN was an IndexError deep in matplotlib (plot_comparison, the track path), -1e300 a LinAlgError."""
    env = gym.make("UBVMS-Station-v0")
    tr = record_trajectory(env, baselines.make("pid", env), seed=0, max_steps=12)
    bad = dataclasses.replace(tr, pose=np.full_like(tr.pose, value))
    with pytest.raises(ValueError, match=r"^trajectory 'a': pose is not finite \(or beyond 1e100\) at sample 0"):
        plot_comparison({"a": bad, "b": tr})
    with pytest.raises(ValueError, match=r"^the trajectory: pose is not finite"):
        plot_trajectory(bad)
    assert plot_comparison({"a": tr, "b": tr}) is not None


def _make_n(*args: str, **env: str) -> str:
    # A make of our own: not the caller's venv, nor the flags of a make this test runs under (CI's).
    base = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "MAKEFLAGS", "MAKELEVEL", "MFLAGS")}
    cmd = ["make", "--no-print-directory", "-n", *args]
    out = subprocess.run(cmd, cwd=ROOT, env={**base, **env}, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_each_interpreter_has_its_own_install_stamp() -> None:
    """Every PYTHON without a folder shared ./.ubvms-gym-installed (round 11), and paths differing in
    '/' against '_' shared one stamp (round 12): the second got nothing installed."""
    pythons = ("python", "python3.12", "/tmp/a/b/bin/python", "/tmp/a_b/bin/python", "/tmp/a b/bin/python")
    stamps = [_make_n("install", f"PYTHON={p}").strip().splitlines()[-1] for p in pythons]
    assert all(re.fullmatch(r'mkdir -p "\.make/" && touch "\.make/installed-\d+"', line) for line in stamps), stamps
    fake = ROOT / ".make" / "probe-venv"  # a virtual environment elsewhere holds its own stamp
    (fake / "bin").mkdir(parents=True, exist_ok=True)
    (fake / "pyvenv.cfg").write_text("home = /usr/bin\n")
    try:
        assert f'touch "{fake}/.ubvms-gym-installed-' in _make_n("install", f"PYTHON={fake}/bin/python")
    finally:
        shutil.rmtree(fake)
    assert len(set(stamps)) == len(pythons)
    assert '"/tmp/my env/bin/python" -m ruff check .' in _make_n("lint", VIRTUAL_ENV="/tmp/my env")
    # This folder's .venv however PYTHON names it: its stamp lives in it (a recreated .venv installs
    # again), and the venv is made first if missing (``.venv/bin/python``'s rule).
    for venv in ("./.venv/bin/python", ".venv/bin/python3.11", str(ROOT / ".venv" / "bin" / "python")):
        assert 'touch ".venv/.ubvms-gym-installed-' in _make_n("install", f"PYTHON={venv}"), venv
    out = subprocess.run(["make", "--no-print-directory", "-n", "install", "PYTHON="], cwd=ROOT, capture_output=True, text=True,
                         env={k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MAKELEVEL", "MFLAGS")})  # fmt: skip
    assert out.returncode != 0 and "PYTHON is empty" in out.stderr


def test_baselines_make_names_a_gain_called_env_or_name() -> None:
    """``**{"env": 1}`` was a raw TypeError (got multiple values for argument 'env')."""
    for gain in ("env", "name"):
        with pytest.raises(ValueError, match=rf"unknown gain\(s\) \['{gain}'\] for controller 'pid'"):
            baselines.make("pid", None, **{gain: 1})


@pytest.mark.parametrize("value", [0, 1.5, True])
def test_suite_vec_env_names_its_own_envs_per_scenario(value: object) -> None:
    """0 was named as num_envs, a keyword SuiteVecEnv refuses."""
    with pytest.raises(ValueError, match=r"^SuiteVecEnv: envs_per_scenario must be an integer >= 1"):
        SuiteVecEnv(["paper_s1"], envs_per_scenario=value)


def test_the_package_outside_a_checkout_imports_from_a_deleted_folder(tmp_path: Path) -> None:
    site, gone = tmp_path / "site", tmp_path / "gone"
    shutil.copytree(ROOT / "ubvms_bench", site / "ubvms_bench")
    gone.mkdir()
    code = f"import os; os.chdir({str(gone)!r}); os.rmdir({str(gone)!r}); import ubvms_bench; print(ubvms_bench.ROOT)"
    out = subprocess.run([sys.executable, "-c", code], env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
                         capture_output=True, text=True, check=True)  # fmt: skip
    assert out.stdout.strip() == "."
