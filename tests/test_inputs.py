"""Every bad input named: the env's, the files' and the baselines' inputs (regressions).

Each test here failed on a2c976b (the commit these faults were found on); the comment above each says
how.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import baselines
from baselines.controllers import MAX_GAIN, MAX_OBSERVATION, MIN_BETA
from ubvms_gym.envs.sb3 import SB3VecEnv, SuiteVecEnv
from ubvms_gym.envs.vector import UBVMSStationVectorEnv
from ubvms_gym.sim import TaskConfig, scenarios
from ubvms_gym.sim import disturbances as D
from ubvms_gym.sim import kernel as K

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "UBVMS-Station-v0"
_CONSTANT_X = {"channel": "kinematic", "type": "constant", "axis": "x"}


# ------------------------------------------------------------------------------------------------
# Numbers from NumPy, and what is not a number


def test_zero_d_numpy_arrays_are_the_numbers_they_hold() -> None:
    # a2c976b: TypeError "len() of unsized object" for each of these.
    cfg = TaskConfig.build(
        initial_pose=[np.array(0.5), 0, np.array(-0.25)],
        disturbances=[{**_CONSTANT_X, "magnitude": np.array(0.3)}],
        substeps=np.array(7),
    )
    assert cfg.pose_low[0] == (0.5, 0.0, -0.25) and cfg.substeps == 7 and type(cfg.substeps) is int
    assert cfg.disturbances[0]["magnitude"] == 0.3
    assert baselines.make("pid", None, kp=np.array(2.0)).gains.kp == (2.0, 2.0, 2.0)
    # A 0-d array is one number: where three are needed it is rejected, naming the key.
    with pytest.raises(ValueError, match=r"^initial_pose must be \[x, y, psi\] .*got array\(0\.5\)$"):
        TaskConfig.build(initial_pose=np.array(0.5))
    with pytest.raises(ValueError, match=r"^initial_pose\[1\] \(y\) must be a number or a \[low, high\] pair"):
        TaskConfig.build(initial_pose=[0, np.array([0.1, 0.2, 0.3]), 0])
    with pytest.raises(ValueError, match=r"^substeps must be an integer in \[1, 10000\], got True$"):
        TaskConfig.build(substeps=np.array(True))


@pytest.mark.parametrize("key", ["initial_pose", "target_pose"])
def test_bytes_in_a_pose_are_rejected_naming_the_key(key: str) -> None:
    # a2c976b: [b'ab', 0, 0] was accepted as x in [97, 98] m.
    with pytest.raises(ValueError, match=rf"^{key}\[0\] \(x\) must be a number or a \[low, high\] pair, got b'ab'$"):
        TaskConfig.build(**{key: [b"ab", 0, 0]})
    with pytest.raises(ValueError, match=rf"^{key}\[2\] \(psi\)\[0\] must be a number, got b'a'$"):
        TaskConfig.build(**{key: [0, 0, [np.bytes_(b"a"), 1]]})


def test_numpy_numbers_are_gains() -> None:
    # a2c976b: kp=np.float32(1) raised TypeError "object of type 'numpy.float32' has no len()";
    # a list of them "gain 'kp[0]' must be a finite number, got np.float32(1.0)".
    env = gym.make(ENV_ID, action_mode="wrench")
    pid = baselines.make("pid", env, kp=np.float32(1), ki=[np.float32(0.5), np.float64(0.5), 0.5])
    assert pid.gains.kp == (1.0, 1.0, 1.0) and pid.gains.ki == (0.5, 0.5, 0.5)
    smc = baselines.make("dobc_antsmc", env, p=np.int64(7), q=np.int32(5), k=np.float16(2.0))
    assert (smc.gains.p, smc.gains.q, smc.gains.k) == (7, 5, 2.0) and type(smc.gains.p) is int
    obs, _ = env.reset(seed=0)
    for ctrl in (pid, smc):
        action, _ = ctrl.predict(obs)
        assert action.shape == (3,) and np.isfinite(action).all() and np.abs(action).max() > 0.0


# ------------------------------------------------------------------------------------------------
# Files


_BAD_FILES = [
    (b"- {channel: kinematic, type: constant, axis: x, magnitude: 1}\n# caf\xe9\n", r"not UTF-8 text: byte 0xe9"),
    (b"[" * 50_000 + b"]" * 50_000, r"not valid YAML: nested too deeply to parse"),
    (b"x:\n" + b"".join(b"  " * i + b"- \n" for i in range(1, 200)), r"not valid YAML: nested too deeply"),
]
_BAD_FILE_IDS = ["latin-1", "nested-flow", "nested-block"]


@pytest.fixture
def scenario_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """Scenarios loaded by name from a temporary folder instead of the package's."""
    monkeypatch.setattr(scenarios, "SCENARIO_DIR", tmp_path)
    scenarios._load_cached.cache_clear()
    yield tmp_path
    scenarios._load_cached.cache_clear()


@pytest.mark.parametrize("kind", ["disturbances", "scenario"])
@pytest.mark.parametrize("content,pattern", _BAD_FILES, ids=_BAD_FILE_IDS)
def test_non_utf8_or_deeply_nested_yaml_names_the_file(
    scenario_dir: Path, kind: str, content: bytes, pattern: str
) -> None:
    # a2c976b: UnicodeDecodeError and RecursionError, naming no file.
    path = scenario_dir / "broken.yaml"
    path.write_bytes(content)
    with pytest.raises(ValueError, match="^" + re.escape(str(path)) + ": " + pattern):
        D.load_yaml(path) if kind == "disturbances" else gym.make(ENV_ID, scenario="broken")


# ------------------------------------------------------------------------------------------------
# Gains


def test_reproduce_gain_that_is_no_number_exits_2_naming_gain_and_value(tmp_path: Path) -> None:
    # a2c976b: a ValueError traceback "could not convert string to float: 'abc'", exit 1.
    out = tmp_path / "out"
    res = subprocess.run(
        [sys.executable, "-m", "baselines.reproduce", "--out", str(out), "--gain", "k=abc",
         "--gain", "substeps=1000000000000", "--quiet"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert "error: gain 'k' must be a number, got 'abc'" in res.stderr
    assert "gain 'substeps' must be an integer in [1, 10000], got '1000000000000'" in res.stderr
    assert "Traceback" not in res.stderr and not out.exists()


@pytest.mark.parametrize(
    "name,gains,message",
    [
        ("dobc_antsmc", {"substeps": 10**12}, "gain 'substeps' must be an integer in [1, 10000], got 1000000000000"),
        ("dobc_antsmc", {"k": 1e308}, "gain 'k' must be <= 1e+06, got 1e+308"),
        ("antsmc", {"eta": 2e6}, "gain 'eta' must be <= 1e+06, got 2000000.0"),
        ("dobc_ntsmc", {"beta": 1e-300}, "gain 'beta' must be >= 1e-06, got 1e-300"),
        ("dobc_antsmc", {"l2": 1e7}, "gain 'l2' must be <= 1e+06, got 10000000.0"),
        ("dobc_antsmc", {"p": 151, "q": 101}, "gain 'q' must be an integer in [1, 99], got 101"),
        ("dobc_antsmc", {"boundary_layer": 1e300}, "gain 'boundary_layer' must be <= 1e+06, got 1e+300"),
        ("pid", {"kp": [1.0, 1e308, 1.0]}, "gain 'kp[1]' must be <= 1e+06, got 1e+308"),
        ("pid", {"kd": [1.0, 2.0, 1e9]}, "gain 'kd[2]' must be <= 1e+06, got 1000000000.0"),
        (
            "pid",
            {"ki": [1.0, 2.0]},
            "gain 'ki' must be a number in [0, 1e+06] or 3 of them (x, y, psi), got [1.0, 2.0]",
        ),
        (
            "pid",
            {"tracking": 0.02},
            "gain 'tracking' must be >= control_period / 2 = 0.025 s (the anti-windup diverges beyond "
            "dt / tracking = 2), got 0.02",
        ),
    ],
)
def test_gains_beyond_the_bounds_that_keep_the_law_finite_are_named(name: str, gains: dict, message: str) -> None:
    # a2c976b: all accepted; substeps=10**12 hung predict, k=1e308 gave NaN actions, tracking=0.02
    # let the integrator grow to 1e70 in 400 steps.
    with pytest.raises(ValueError) as info:
        baselines.make(name, TaskConfig.build(), **gains)
    assert str(info.value) == message


def _extreme_observations(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 15) observations of magnitude 1e-3 to float32's largest, log-uniform, random signs."""
    mag = 10.0 ** rng.uniform(-3.0, 38.6, size=(n, K.OBS_DIM))
    return np.clip(mag * rng.choice([-1.0, 1.0], size=(n, K.OBS_DIM)), -MAX_OBSERVATION, MAX_OBSERVATION)


_CORNERS = [
    {"beta": MIN_BETA, "k": MAX_GAIN, "eta": MAX_GAIN, "l0": MAX_GAIN, "l1": MAX_GAIN, "l2": MAX_GAIN, "p": 197, "q": 99},
    {"beta": MAX_GAIN, "k": MAX_GAIN, "eta": MAX_GAIN, "l0": 1e-300, "l1": MAX_GAIN, "l2": 1e-300, "boundary_layer": 1e-300},
    {"beta": MIN_BETA, "k": 1e-300, "eta": 0.0, "l0": MAX_GAIN, "l1": 1e-300, "l2": MAX_GAIN, "boundary_layer": MAX_GAIN},
    {"beta": MIN_BETA, "k": MAX_GAIN, "l0": MAX_GAIN, "l1": MAX_GAIN, "l2": MAX_GAIN, "substeps": 1, "p": 101, "q": 99},
]  # fmt: skip


@pytest.mark.parametrize("action_mode", ["wrench", "flipper"])
def test_gains_at_their_bounds_keep_actions_finite_for_any_float32_observation(action_mode: str) -> None:
    # a2c976b: k=1e308 alone made every action NaN (and was accepted).
    rng = np.random.default_rng(12)
    cfg = TaskConfig.build(action_mode=action_mode)
    for name in ("dobc_antsmc", "antsmc", "dobc_ntsmc"):
        for gains in _CORNERS:
            ctrl = baselines.make(name, cfg, **gains)
            for _ in range(100):  # the observer state carries over from step to step
                action, state = ctrl.predict(_extreme_observations(rng, 16))
                assert np.isfinite(action).all() and np.isfinite(ctrl.tau_command).all(), (name, gains)
                assert state is None or np.isfinite(state).all()
    for tracking in (cfg.control_period / 2, MAX_GAIN):
        ctrl = baselines.make("pid", cfg, kp=MAX_GAIN, ki=MAX_GAIN, kd=MAX_GAIN, tracking=tracking)
        for _ in range(400):
            action, state = ctrl.predict(_extreme_observations(rng, 16))
            assert np.isfinite(action).all() and np.isfinite(state).all()


def test_pid_at_the_smallest_tracking_keeps_its_integrator_bounded_when_saturated() -> None:
    # The bound tracking >= control_period / 2, measured: 3 m and 3 rad off, the flippers saturate.
    env = gym.make(ENV_ID, action_mode="wrench", initial_pose=[3.0, 3.0, 3.0], disturbances=[])
    ctrl = baselines.make("pid", env, tracking=0.025)
    obs, _ = env.reset(seed=0)
    largest = 0.0
    for _ in range(300):
        action, state = ctrl.predict(obs)
        largest = max(largest, float(np.abs(state).max()))
        obs, _, terminated, truncated, _ = env.step(action)
        assert not (terminated or truncated)
    assert 3.0 < largest < 20.0  # 7.3 measured; tracking = 0.02 (no longer accepted) reached 1e70


# ------------------------------------------------------------------------------------------------
# predict as a hostile caller calls it


def test_predict_rejects_non_finite_non_numeric_and_misshapen_input_and_changes_nothing() -> None:
    # a2c976b: NaN or inf observations gave NaN actions; strings an IndexError; a wrong
    # episode_start was ignored on the first call; the first call with 0 rows an AttributeError.
    ctrl = baselines.make("dobc_antsmc", TaskConfig.build(action_mode="wrench"))
    assert ctrl.predict(np.zeros((0, 15)))[0].shape == (0, 3)
    obs = np.zeros((2, 15))
    _, state = ctrl.predict(obs)
    for bad in (np.nan, np.inf, -1e39):
        obs_bad = obs.copy()
        obs_bad[1, 4] = bad
        with pytest.raises(
            ValueError, match=r"^observation must be finite and within float32 .* row\(s\) \[1\] are not"
        ):
            ctrl.predict(obs_bad)
    with pytest.raises(ValueError, match=r"^observation must be numbers, got dtype <U3$"):
        ctrl.predict(np.array(["abc"] * 15))
    with pytest.raises(ValueError, match=r"^episode_start must have shape \(2,\) \(one flag per row\), got \(3,\)$"):
        ctrl.predict(obs, episode_start=[True, False, True])
    with pytest.raises(ValueError, match=r"^state must be finite, got non-finite values in row\(s\) \[0, 1\]$"):
        ctrl.predict(obs, state=np.full((2, 15), np.nan))
    # The failed calls changed nothing: the next step equals that of a controller that saw none.
    twin = baselines.make("dobc_antsmc", TaskConfig.build(action_mode="wrench"))
    twin.predict(np.zeros((0, 15)))
    twin.predict(obs)
    obs[:, 0] = 0.1
    np.testing.assert_array_equal(ctrl.predict(obs)[1], twin.predict(obs)[1])
    assert state is not None and state.shape == (2, 15)


def test_make_with_something_that_is_not_a_ubvms_env_or_a_name_names_it() -> None:
    # The env: held already on a2c976b, kept as a regression; a list as the name was a TypeError.
    for env in ("UBVMS-Station-v0", 3, gym.make("CartPole-v1")):
        with pytest.raises(ValueError, match=r"cannot find a ubvms_gym TaskConfig on \w+; pass a UBVMS env"):
            baselines.make("pid", env)
    with pytest.raises(ValueError, match=r"^unknown controller \['pid'\]; valid: \['dobc_antsmc'"):
        baselines.make(["pid"])  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------------
# The vector envs


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"num_envs": 2_000_000}, "num_envs must be an integer in [1, 1000000], got 2000000"),
        ({"max_episode_steps": 10**13}, "max_episode_steps must be an integer in [1, 1e+12], got 10000000000000"),
        ({"threads": "yes"}, "threads must be True, False or None (adaptive), got 'yes'"),
        ({"threads": 1}, "threads must be True, False or None (adaptive), got 1"),
    ],
)
def test_vector_env_arguments_beyond_their_bounds_are_named(kwargs: dict, message: str) -> None:
    # a2c976b: all accepted (2e6 sub-envs allocated ~500 MB; 1e8 were killed by the OOM killer).
    with pytest.raises(ValueError) as info:
        UBVMSStationVectorEnv(**{"num_envs": 2, **kwargs})
    assert str(info.value) == message
    assert UBVMSStationVectorEnv(num_envs=np.int64(2), threads=np.bool_(False)).num_envs == 2


def test_vector_env_reset_options_are_checked_and_a_masked_reset_leaves_the_others_alone() -> None:
    # a2c976b: seeds < 0 raised gymnasium's Error (not a ValueError), options=[...] a TypeError, reset_mask=[1, 0] or [nan, 0] were taken as bools,
    # a masked reset stepped the other sub-envs once with zero action, and a masked first reset
    # or a step before reset ran envs without a plant (ZeroDivisionError).
    venv = UBVMSStationVectorEnv(num_envs=2)
    with pytest.raises(ResetNeeded, match="call reset"):
        venv.step(np.zeros((2, 16)))
    with pytest.raises(ValueError, match="^the first reset must start every sub-env"):
        venv.reset(options={"reset_mask": np.array([True, False])})
    for seed, message in [(-1, "seed must be"), ([1, -3], r"seed\[1\] must be"), ([True, 1], r"seed\[0\] must be")]:
        with pytest.raises(ValueError, match="^" + message + " an integer >= 0 or None, got"):
            venv.reset(seed=seed)  # a2c976b: gymnasium's Error, or True taken as seed 1
    venv.reset(seed=[np.int64(3), None])  # a2c976b: gymnasium's Error for a NumPy integer
    venv.reset(seed=0)
    for options, message in [
        (["reset_mask"], "reset options must be a dict, got list"),
        ({"reset_mask": [1, 0]}, r"reset_mask must be a bool array of shape \(2,\), got int64 of shape \(2,\)"),
        ({"reset_mask": [np.nan, 0.0]}, r"reset_mask must be a bool array of shape \(2,\), got float64"),
        ({"reset_mask": [True]}, r"reset_mask must be a bool array of shape \(2,\), got bool of shape \(1,\)"),
        ({"mask": [True, False]}, r"unknown reset option\(s\) \['mask'\]; valid: \['reset_mask'\]"),
    ]:
        with pytest.raises(ValueError, match="^" + message):
            venv.reset(options=options)
    for _ in range(3):
        obs, *_, info = venv.step(np.zeros((2, 16)))
    obs, info = venv.reset(options={"reset_mask": np.array([True, False])})
    assert info["time"].tolist() == [0.0, pytest.approx(0.15)]
    np.testing.assert_array_equal(venv.sim.obs[1], obs[1])
    obs2, *_ = venv.step(np.zeros((2, 16)))
    assert venv.sim.state[:, K.S_T].tolist() == [pytest.approx(0.05), pytest.approx(0.2)]


def test_sb3_vec_env_resets_finished_sub_envs_without_stepping_the_others() -> None:
    # a2c976b: when one sub-env ended, the same-step reset stepped every other one a second time,
    # with zero action and an unreported reward.
    venv = SB3VecEnv(3, action_mode="wrench", disturbances=[])
    venv.reset()
    for _ in range(4):
        venv.step_async(np.zeros((3, 3)))
        venv.step_wait()
    venv.sim.state[1, K.S_ETA] = 100.0  # far beyond the 5 m bound: sub-env 1 terminates next step
    venv.step_async(np.zeros((3, 3)))
    _, _, dones, infos = venv.step_wait()
    assert dones.tolist() == [False, True, False] and "terminal_observation" in infos[1]
    assert venv.sim.state[:, K.S_T].tolist() == [pytest.approx(0.25), 0.0, pytest.approx(0.25)]


def test_sb3_step_async_takes_only_num_envs_by_action_dim() -> None:
    # a2c976b: any array of num_envs * action_dim elements was reshaped, so (3, 2) for 2 envs of
    # dim 3 (or a transposed (16, 2)) scrambled the actions silently.
    venv = SB3VecEnv(2, action_mode="wrench")
    venv.reset()
    for shape in [(3, 2), (6,), (1, 2, 3)]:
        with pytest.raises(
            ValueError, match=re.escape(f"actions must have shape (2, 3) (num_envs, action_dim), got {shape}")
        ):
            venv.step_async(np.zeros(shape))
    actions = np.array([[0.1, 0.2, 0.3], [-0.4, -0.5, -0.6]], dtype=np.float32)
    venv.step_async(actions)
    np.testing.assert_array_equal(venv._actions, actions)
    suite = SuiteVecEnv(["paper_s1", "paper_s2"])
    suite.reset()
    for shape in [(3, 16), (1, 16), (32,)]:
        with pytest.raises(
            ValueError, match=re.escape(f"actions must have shape (2, 16) (num_envs, action_dim), got {shape}")
        ):
            suite.step_async(np.zeros(shape))
    with pytest.raises(ValueError, match="^scenarios must be a list of scenario names, got the string 'paper_s1'$"):
        SuiteVecEnv("paper_s1")
