"""The envs as their clients see them: an unknown keyword at every entry point, the native vector
env's Gymnasium conventions (info masks ``_key``, the autoreset modes), finite observation bounds,
and a human window that stays quiet headless.

Entry points, ids, tasks and controllers are enumerated (``gym.registry``, the task table,
``baselines.REGISTRY``, the SB3 adapters' classes), as python-control's ``kwargs_test`` enumerates
the functions that take keywords: a new one is tested without editing this file.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import baselines
import ubvms_gym
from ubvms_gym.envs import sb3
from ubvms_gym.envs.station import FLOAT32_MAX, PI32
from ubvms_gym.envs.vector import UBVMSStationVectorEnv
from ubvms_gym.sim import TaskConfig
from ubvms_gym.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
#: The tasks ubvms_gym itself registers (a test may add one of its own to the table later).
BUILTIN_TASKS = tuple(name for name, t in TASKS.items() if t.entry_point.startswith("ubvms_gym.envs."))
#: Every env id ``import ubvms_gym`` registers: each task's base id and each shipped scenario's.
ENV_IDS = tuple(TASKS[name].env_id for name in BUILTIN_TASKS) + tuple(ubvms_gym.SCENARIO_ENV_IDS.values())
BASE_IDS = tuple(TASKS[name].env_id for name in BUILTIN_TASKS)
#: The native vector env's own keywords, in the order its unknown-keyword message lists them.
VECTOR_OWN = ("num_envs", "max_episode_steps", "render_mode", "threads", "autoreset_mode")


def _task_of(env_id: str) -> str:
    """The task an id's entry point builds (its class's ``TASK``)."""
    return gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point).TASK


def _typo(key: str) -> str:
    """``key`` with its last letter doubled: ``substeps`` -> ``substepss``."""
    return key + key[-1]


def _message(call: Callable[..., Any], *args: Any, **kwargs: Any) -> str:
    """The message of the ValueError ``call(*args, **kwargs)`` raises."""
    with pytest.raises(ValueError) as info:
        call(*args, **kwargs)
    return str(info.value)


def _valid_listed(message: str) -> list[str]:
    """The list after ``valid: `` in an unknown-keyword message."""
    return ast.literal_eval(message[message.index("valid: ") + len("valid: ") :])


# ------------------------------------------------------------------------------------------------
# 1. An unknown keyword, at every entry point


def _env_entry_points() -> list[tuple[str, Callable[..., Any], tuple[str, ...], str]]:
    """(label, make(**kwargs), own keywords listed first, task) for every env entry point."""
    points: list[tuple[str, Callable[..., Any], tuple[str, ...], str]] = []
    for env_id in ENV_IDS:
        task = _task_of(env_id)
        points.append((f"make {env_id}", lambda i=env_id, **kw: gym.make(i, **kw), ("render_mode",), task))
        vec = lambda i=env_id, **kw: gym.make_vec(i, 2, vectorization_mode="vector_entry_point", **kw)  # noqa: E731
        points.append((f"make_vec {env_id}", vec, VECTOR_OWN, task))
    required = {"scenarios": ["paper_s1"]}  # the adapters' keywords without a default
    adapters = sb3._KernelVecEnv.__subclasses__()
    assert {a.__name__ for a in adapters} == {"SB3VecEnv", "SuiteVecEnv"}
    for adapter in adapters:
        own = {"SB3VecEnv": sb3.SB3_KEYWORDS, "SuiteVecEnv": sb3.SUITE_KEYWORDS}[adapter.__name__]
        params = inspect.signature(adapter).parameters
        assert {p for p, v in params.items() if v.kind is not v.VAR_KEYWORD} <= set(own), adapter
        given = {k: v for k, v in required.items() if k in params}
        tasks = BUILTIN_TASKS if "task" in params and adapter is sb3.SB3VecEnv else ("station",)
        for task in tasks:
            extra = {"task": task} if adapter is sb3.SB3VecEnv else {}
            points.append(
                (f"{adapter.__name__} {task}", lambda a=adapter, g={**given, **extra}, **kw: a(**g, **kw), own, task)
            )
    return points


ENV_ENTRY_POINTS = _env_entry_points()


@pytest.mark.parametrize(("label", "make", "own", "task"), ENV_ENTRY_POINTS, ids=[p[0] for p in ENV_ENTRY_POINTS])
def test_an_unknown_keyword_is_named_with_its_close_match_and_the_valid_ones(
    label: str, make: Callable[..., Any], own: tuple[str, ...], task: str
) -> None:
    valid = [*own, *TaskConfig.keywords(task)]
    for key in (own[-1], TaskConfig.keywords(task)[-1]):  # one of the entry point's own, one of the task's
        message = _message(make, **{_typo(key): 1})
        adapter = label.split()[0]
        prefix = f"{adapter}: " if adapter in ("SB3VecEnv", "SuiteVecEnv") else ""
        assert message.startswith(f"{prefix}unknown keyword {_typo(key)!r} of {TASKS[task].env_id}; "), message
        assert f"; did you mean {key!r}? valid: " in message
        assert _valid_listed(message) == valid
    message = _message(make, zzzz=1)  # nothing close
    assert f"unknown keyword 'zzzz' of {TASKS[task].env_id}; valid: " in message
    assert _valid_listed(message) == valid


@pytest.mark.parametrize("name", list(baselines.REGISTRY))
def test_an_unknown_gain_is_named_with_its_close_match_and_the_valid_ones(name: str) -> None:
    valid = [f.name for f in dataclasses.fields(baselines.REGISTRY[name].gains)]
    for key in valid:
        message = _message(baselines.make, name, None, **{_typo(key): 1.0})
        assert message.startswith(f"unknown gain(s) [{_typo(key)!r}] for controller {name!r}; did you mean {key!r}? ")
        assert _valid_listed(message) == valid
    message = _message(baselines.make, name, None, zzzz=1.0)
    assert message == f"unknown gain(s) ['zzzz'] for controller {name!r}; valid: {valid}"


# ------------------------------------------------------------------------------------------------
# 2. The native vector env's conventions: info masks and the autoreset modes, as SyncVectorEnv's


def _random_actions(space: gym.spaces.Box, steps: int, seed: int) -> np.ndarray:
    """Actions of 1.6 times full scale (clipped by the env): some episodes leave the 5 m bound."""
    rng = np.random.default_rng(seed)
    return (1.6 * rng.uniform(-1.0, 1.0, (steps, *space.shape))).astype(np.float32)


def _assert_same_info(native: dict[str, Any], sync: dict[str, Any], where: str) -> None:
    """The two info dicts alike, key for key: arrays of one dtype and equal values, masks equal,
    ``final_obs`` (object arrays) row for row, ``final_info`` recursively."""
    assert sorted(native) == sorted(sync), where
    for key, value in sync.items():
        got = native[key]
        if key == "final_info":
            _assert_same_info(got, value, f"{where} final_info")
        elif key == "final_obs":
            assert [o is None for o in got] == [o is None for o in value], where
            for a, b in zip(got, value):
                assert b is None or a.tobytes() == b.tobytes(), where
        else:
            assert got.dtype == value.dtype and got.tobytes() == value.tobytes(), f"{where} {key}"


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id", BASE_IDS)
def test_the_native_vector_env_returns_what_sync_vector_env_returns(env_id: str, mode: AutoresetMode) -> None:
    """Observations, rewards, flags and infos (every key's ``_key`` mask; SAME_STEP's ``final_obs``
    and ``final_info``) of 3 sub-envs over 30 steps of 7-step episodes equal Gymnasium's
    SyncVectorEnv of single envs, bit for bit."""
    n = 3
    native = gym.make_vec(env_id, n, vectorization_mode="vector_entry_point", max_episode_steps=7, autoreset_mode=mode)
    sync = gym.make_vec(
        env_id, n, vectorization_mode="sync", max_episode_steps=7, vector_kwargs={"autoreset_mode": mode}
    )
    assert native.metadata["autoreset_mode"] is mode is sync.metadata["autoreset_mode"]
    a, b = native.reset(seed=21), sync.reset(seed=21)
    assert a[0].tobytes() == b[0].tobytes()
    _assert_same_info(a[1], b[1], "reset")
    ends = 0
    for k, act in enumerate(_random_actions(native.single_action_space, 30, 5)):
        a, b = native.step(np.stack([act] * n)), sync.step(np.stack([act] * n))
        for x, y in zip(a[:4], b[:4]):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f"step {k}"
        _assert_same_info(a[4], b[4], f"step {k}")
        ends += int((a[2] | a[3]).sum())
        if mode is AutoresetMode.SAME_STEP and (a[2] | a[3]).any():
            assert a[4]["_final_obs"].tolist() == (a[2] | a[3]).tolist()
    assert ends >= 3 * n  # every sub-env ended episodes: the autoreset was exercised
    assert a[4]["_pose_error"].tolist() == [True] * n


def test_a_masked_reset_masks_the_info_of_the_sub_envs_it_reset() -> None:
    env = UBVMSStationVectorEnv(num_envs=3)
    _, info = env.reset(seed=0)
    assert info["_time"].tolist() == [True, True, True]
    mask = np.array([False, True, False])
    _, info = env.reset(options={"reset_mask": mask})
    assert all(info[f"_{k}"].tolist() == [False, True, False] for k in info if not k.startswith("_"))
    mask[0] = True  # the caller's array is not the mask handed out
    assert info["_time"].tolist() == [False, True, False]


@pytest.mark.parametrize("mode", ["Disabled", AutoresetMode.DISABLED, "same_step", 1, None])
def test_an_autoreset_mode_not_offered_is_refused_naming_the_offered_ones(mode: Any) -> None:
    why = (
        " (DISABLED: the kernel steps every sub-env each step)" if mode in ("Disabled", AutoresetMode.DISABLED) else ""
    )
    with pytest.raises(ValueError) as info:
        gym.make_vec(BASE_IDS[0], 2, vectorization_mode="vector_entry_point", autoreset_mode=mode)
    assert str(info.value).startswith(f"autoreset_mode must be one of ['NextStep', 'SameStep']{why}, got ")


def test_the_autoreset_mode_is_taken_by_its_value_too() -> None:
    env = gym.make_vec(BASE_IDS[0], 2, vectorization_mode="vector_entry_point", autoreset_mode="SameStep")
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert UBVMSStationVectorEnv(num_envs=2).metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP


# ------------------------------------------------------------------------------------------------
# 3. Finite observation bounds


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_observation_box_is_finite_with_honest_bounds_on_the_wrapped_and_validated_columns(env_id: str) -> None:
    env = gym.make(env_id)
    space, names = env.observation_space, env.unwrapped.config.layout.names
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert space.low.tolist() == (-space.high).tolist()
    track = _task_of(env_id) == "track"
    for name, high in zip(names, space.high.tolist()):
        wrapped = (
            name in ("psi", "e_psi") or track and (name == "psi_d" or name.startswith("look") and name.endswith("_psi"))
        )
        target = not track and name in ("x_d", "y_d", "psi_d")
        assert high == (PI32 if wrapped else 1e6 if target else FLOAT32_MAX), name
    assert PI32 == 3.1415927410125732 > np.pi  # float32's pi: the wrapped angles' float32 values stay within it


#: Large sensor noise on every observed channel and a target heading anywhere in +-1e6 rad: the
#: wrapped columns see angles far outside (-pi, pi] before wrapping.
NOISY: dict[str, Any] = {
    "disturbances": [
        {"channel": "observation", "type": "white_noise", "axis": axis, "sigma": 1e3} for axis in ("x", "psi", "u", "r")
    ]
    + [{"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": 3.0}],
}


@pytest.mark.parametrize("task", BUILTIN_TASKS)
def test_a_long_random_rollout_stays_inside_the_declared_box(task: str) -> None:
    """64 sub-envs, 1500 steps of over-full-scale random actions and a 3 m/s current (episodes of at
    most 60 steps, many ending at the 5 m bound), loud sensor noise: every observation inside the
    box, the wrapped columns of the measured heading reaching near +-pi."""
    kwargs = {**NOISY, **({"target_pose": [0.0, 0.0, [-1e6, 1e6]]} if task != "track" else {})}
    env = gym.make_vec(TASKS[task].env_id, 64, vectorization_mode="vector_entry_point", max_episode_steps=60, **kwargs)
    space, names = env.single_observation_space, env.unwrapped.config.layout.names
    wrapped = [k for k, h in enumerate(space.high) if h == np.float32(PI32)]
    obs, _ = env.reset(seed=3)
    largest = np.abs(obs).max(axis=0)
    terminated = 0
    for act in _random_actions(env.action_space, 1500, 8):
        obs, _, term, _, _ = env.step(act)
        assert env.observation_space.contains(obs)
        largest = np.maximum(largest, np.abs(obs).max(axis=0))
        terminated += int(term.sum())
    assert terminated > 64
    assert {names[k] for k in wrapped} >= {"psi", "e_psi"}
    noisy = [k for k in wrapped if names[k] != "psi_d"]  # the track's psi_d is the reference's alone
    assert (largest[noisy] > 3.14).all() and (largest[wrapped] <= np.float32(PI32)).all()
    assert largest[names.index("x")] > 1e3  # the noise did reach the unbounded columns


# ------------------------------------------------------------------------------------------------
# 4. A human window, headless, prints nothing


HUMAN = """
import gymnasium as gym, numpy as np, pygame, ubvms_gym
env = gym.make("UBVMS-Station-v0", render_mode="human")
env.reset(seed=0)
for _ in range(3):
    env.step(np.zeros(16, dtype=np.float32))
print("display", pygame.display.get_init(), "mixer", pygame.mixer.get_init())
env.close()
"""


@pytest.mark.parametrize("video", ["dummy", None])
def test_a_headless_human_window_prints_nothing_from_pygame_or_alsa(video: str | None) -> None:
    """``SDL_VIDEODRIVER=dummy``, or no display and no driver named: only the display is
    initialised (no audio), and stderr holds no more than ubvms_gym's own compile notices."""
    pytest.importorskip("pygame")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env.pop("PYGAME_HIDE_SUPPORT_PROMPT", None)
    if video is not None:
        env["SDL_VIDEODRIVER"] = video
    done = subprocess.run([sys.executable, "-c", HUMAN], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "display True mixer None\n"
    assert [line for line in done.stderr.splitlines() if not line.startswith("ubvms_gym: ")] == []


# ------------------------------------------------------------------------------------------------
# 5. The libraries that drive the envs


def _checked_quietly(check: Callable[[], None]) -> list[str]:
    """The warnings ``check`` raised (none is expected)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check()
    return [str(w.message) for w in caught]


def _same_rollout(a: gym.vector.VectorEnv, b: gym.vector.VectorEnv, steps: int) -> None:
    """``a`` and ``b`` give the same observations, rewards and flags, bit for bit, from seed 2."""
    oa, ob = a.reset(seed=2)[0], b.reset(seed=2)[0]
    assert oa.tobytes() == ob.tobytes()
    for act in _random_actions(a.action_space, steps, 1):
        for x, y in zip(a.step(act)[:4], b.step(act)[:4]):
            assert x.tobytes() == y.tobytes()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_id_passes_the_checkers_and_every_vectorization_mode(env_id: str) -> None:
    """Gymnasium's and SB3's ``check_env`` without a warning (no infinite bound, nothing else), and
    ``gym.make_vec`` sync and vector_entry_point alike over 12 steps (async too for the base ids:
    it forks a process per sub-env)."""
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    assert _checked_quietly(lambda: check_env(gym.make(env_id).unwrapped)) == []
    assert _checked_quietly(lambda: sb3_check_env(gym.make(env_id))) == []
    native = gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point", max_episode_steps=5)
    modes = ("sync", "async") if env_id in BASE_IDS else ("sync",)
    for mode in modes:
        other = gym.make_vec(env_id, 2, vectorization_mode=mode, max_episode_steps=5)
        try:
            _same_rollout(native, other, 12)
        finally:
            other.close()


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id", BASE_IDS)
def test_a_cleanrl_loop_with_record_episode_statistics_reports_the_summed_rewards(
    env_id: str, mode: AutoresetMode
) -> None:
    """CleanRL's loop: ``RecordEpisodeStatistics`` over the native vector env, random actions; each
    episode it reports has the return and length of the rewards summed here (the step after an
    end is, in NEXT_STEP, the reset's, not the episode's)."""
    n = 4
    envs = gym.wrappers.vector.RecordEpisodeStatistics(
        gym.make_vec(env_id, n, vectorization_mode="vector_entry_point", max_episode_steps=11, autoreset_mode=mode)
    )
    envs.reset(seed=1)
    returns, lengths = np.zeros(n), np.zeros(n, dtype=int)
    ended = np.zeros(n, dtype=bool)
    reported: list[tuple[float, int]] = []
    expected: list[tuple[float, int]] = []
    for act in _random_actions(envs.action_space, 60, 2):
        _, rewards, term, trunc, infos = envs.step(act)
        starting = ended if mode is AutoresetMode.NEXT_STEP else np.zeros(n, dtype=bool)
        returns[starting], lengths[starting] = 0.0, 0
        returns[~starting] += rewards[~starting]
        lengths[~starting] += 1
        ended = term | trunc
        if "episode" in infos:
            assert infos["_episode"].tolist() == ended.tolist()
            for i in np.flatnonzero(infos["_episode"]):
                reported.append((float(infos["episode"]["r"][i]), int(infos["episode"]["l"][i])))
                expected.append((float(returns[i]), int(lengths[i])))
        if mode is AutoresetMode.SAME_STEP:
            returns[ended], lengths[ended] = 0.0, 0
    assert len(reported) >= 4 * n and reported == expected
    assert all(r < 0.0 and 1 <= length <= 11 for r, length in reported)
