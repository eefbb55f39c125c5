"""Reliability guarantees: each test fails if the guarantee it names breaks.

1. Property-based (hypothesis): over action modes, thrust models, random disturbance specs (every
   channel, axis and type, values up to the schema's bounds), plant overrides, plant perturbation and
   action sequences with extreme, out-of-range and non-finite values, observations and rewards stay
   finite, a diverging state is flagged and ends the episode, and every invalid input raises
   ValueError naming the offending key or value.
2. Determinism: a seed gives bit-identical rollouts in a fresh process, in the vector env, in SB3
   ``SubprocVecEnv`` workers and after a cloudpickle round trip mid-episode.
3. Atomic writes: a failing save leaves neither a partial file nor a temporary file, and an existing
   file is replaced only on success (``ubvms_gym.io``, the leaderboard, train.py checkpoints).
4. Long-run stability: one million vector-env steps under the strongest disturbances of the suites.
5. Configuration files: scenario, disturbance and hyperparameter YAML with an unknown key, a wrong
   type or a missing field are rejected naming the file, the key and the reason.
"""

from __future__ import annotations

import functools
import gc
import json
import math
import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import ubvms_gym  # noqa: F401  (registers the env)
from agents import training
from ubvms_gym import io as uio
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.sim import DEFAULT_MAX_EPISODE_STEPS, DEFAULT_REWARD_WEIGHTS, VELOCITY_BOUND, scenarios
from ubvms_gym.sim import disturbances as D
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.params import PLANT_FIELDS

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "UBVMS-Station-v0"
M = D.MAX_ABS_VALUE
PROPERTY = settings(deadline=None, max_examples=400, suppress_health_check=[HealthCheck.too_slow])
FAST = settings(deadline=None, max_examples=500, suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------------------------------------------------------
# Strategies: valid configurations built from the schema in ubvms_gym/disturbances.py.


def _floats(lo: float, hi: float, **kw: Any) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, **kw)


def _number_or_range(num: st.SearchStrategy[float]) -> st.SearchStrategy[Any]:
    return st.one_of(num, st.tuples(num, num).map(sorted))


def _field_values(name: str, dtype: str) -> st.SearchStrategy[Any]:
    """Valid values of a spec field, out to the schema's bounds (+-MAX_ABS_VALUE)."""
    if name in ("sigma", "frequency"):
        num = _floats(0.0, M)
    elif name == "tau":
        num = _floats(0.0, M, exclude_min=True)
    elif name == "duration" and dtype == "impulse":
        num = _floats(D.MIN_IMPULSE_DURATION, M)
    elif name == "duration":  # a step: any positive length, inf included
        num = st.one_of(_floats(0.0, M, exclude_min=True), st.just(math.inf))
    else:
        num = _floats(-M, M)
    return _number_or_range(num)


@st.composite
def disturbance_specs(draw: st.DrawFn) -> dict[str, Any]:
    channel = draw(st.sampled_from(sorted(D.CHANNELS)))
    dtype = draw(st.sampled_from(sorted(D.TYPES)))
    axis = draw(st.sampled_from(sorted(D.AXES[channel])))
    spec: dict[str, Any] = {"channel": channel, "type": dtype, "axis": axis}
    for name, default in D.FIELDS[dtype].items():
        if default is None or draw(st.booleans()):
            spec[name] = draw(_field_values(name, dtype))
    if axis in D.DIRECTED_AXES:
        spec["direction"] = draw(_field_values("direction", dtype))
    return spec


@st.composite
def plant_overrides(draw: st.DrawFn) -> dict[str, float]:
    out = {}
    for name in draw(st.lists(st.sampled_from(PLANT_FIELDS), unique=True, max_size=4)):
        lo = 1e-300 if name.startswith("m") else 0.0  # masses > 0, damping >= 0
        out[name] = draw(st.one_of(_floats(lo, 1e300), _floats(lo, 200.0)))
    return out


@st.composite
def configs(draw: st.DrawFn) -> dict[str, Any]:
    kw: dict[str, Any] = {
        "action_mode": draw(st.sampled_from(["flipper", "wrench"])),
        "thrust_model": draw(st.sampled_from(["fal", "flapping"])),
        "disturbances": draw(st.lists(disturbance_specs(), max_size=4)),
    }
    if draw(st.booleans()):
        kw["plant"] = draw(plant_overrides())
    if draw(st.booleans()):
        kw["plant_perturbation"] = draw(_floats(0.0, 0.99))
    if draw(st.booleans()):
        # x and y within +-3.5 m: every start within the 5 m bound (a farther one is refused), psi free.
        xy = [draw(_number_or_range(_floats(-3.5, 3.5))) for _ in range(2)]
        kw["initial_pose"] = [*xy, draw(_number_or_range(_floats(-M, M)))]
    return kw


def _actions(adim: int, max_steps: int = 40) -> st.SearchStrategy[np.ndarray]:
    """Action sequences: in range, out of range (clipped) and extreme (up to 1e300)."""
    elements = st.one_of(_floats(-1.0, 1.0), _floats(-3.0, 3.0), _floats(-1e300, 1e300))
    return st.integers(1, max_steps).flatmap(lambda n: arrays(np.float64, (n, adim), elements=elements))


def _adim(kw: dict[str, Any]) -> int:
    return 16 if kw["action_mode"] == "flipper" else 3


def _assert_state_sane(sim: Any, i: int = 0) -> None:
    """No unflagged divergence: the kept state is finite and inside the velocity bound."""
    pose = sim.state[i, K.S_ETA : K.S_ETA + 3]
    nu = sim.state[i, K.S_NU : K.S_NU + 3]
    assert np.isfinite(pose).all() and np.isfinite(nu).all(), sim.state[i]
    assert np.abs(nu).max() <= VELOCITY_BOUND, sim.state[i]


# ------------------------------------------------------------------------------------------------
# 1. Properties of the env over configurations and action sequences.


@PROPERTY
@given(data=st.data(), kw=configs(), seed=st.integers(0, 2**32 - 1))
def test_observations_and_rewards_stay_finite_and_divergence_is_flagged_and_terminal(
    data: st.DataObject, kw: dict, seed: int
) -> None:
    env = gym.make(ENV_ID, **kw)
    sim = env.unwrapped.sim
    obs, info = env.reset(seed=seed)
    assert np.isfinite(obs).all() and obs.dtype == np.float32
    for a in data.draw(_actions(_adim(kw)), label="actions"):
        obs, rew, term, trunc, info = env.step(a)
        assert np.isfinite(obs).all(), (obs, sim.state[0])
        assert math.isfinite(rew), rew
        _assert_state_sane(sim)
        if info["diverged"]:
            assert term, "a diverged state must end the episode"
        if term or trunc:
            obs, info = env.reset()
            assert np.isfinite(obs).all() and not info["diverged"]


@PROPERTY
@given(
    data=st.data(),
    mode=st.sampled_from(["flipper", "wrench"]),
    model=st.sampled_from(["fal", "flapping"]),
    axis=st.sampled_from(sorted(D.AXES["matched"])),
    magnitude=_floats(2e5, M),
    sign=st.sampled_from([-1.0, 1.0]),
    direction=_floats(-math.pi, math.pi),
    pert=_floats(0.0, 0.5),
    seed=st.integers(0, 2**32 - 1),
)
def test_a_diverging_state_is_flagged_ends_the_episode_and_keeps_the_last_finite_state(
    data: st.DataObject,
    mode: str,
    model: str,
    axis: str,
    magnitude: float,
    sign: float,
    direction: float,
    pert: float,
    seed: int,
) -> None:
    # A matched wrench of >= 2e5 N (N m) drives any speed beyond 20 m/s (rad/s) within one step.
    spec = {"channel": "matched", "type": "constant", "axis": axis, "magnitude": sign * magnitude}
    if axis in D.DIRECTED_AXES:
        spec["direction"] = direction
    kw = {"action_mode": mode, "thrust_model": model, "disturbances": [spec], "plant_perturbation": pert}
    env = gym.make(ENV_ID, **kw)
    sim = env.unwrapped.sim
    env.reset(seed=seed)
    before = sim.state[0, :6].copy()
    action = data.draw(_actions(_adim(kw), max_steps=1), label="action")[0]
    obs, rew, term, trunc, info = env.step(action)
    assert info["diverged"] and term and not trunc
    assert np.isfinite(obs).all() and math.isfinite(rew)
    np.testing.assert_array_equal(sim.state[0, :6], before)  # the last finite state is kept
    w = DEFAULT_REWARD_WEIGHTS
    c_max = w["pos"] * 25.0 + w["psi"] * math.pi**2 + 3.0 * w["effort"] + 12.0 * w["rate"]
    assert rew <= -c_max * 0.05 * (DEFAULT_MAX_EPISODE_STEPS - 1)  # ending early never pays
    # The vector env flags it alike and starts a new episode on the next step.
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", **kw)
    venv.reset(seed=seed)
    vobs, vrew, vterm, _, vinfo = venv.step(np.tile(action, (3, 1)))
    assert vinfo["diverged"].all() and vterm.all() and np.isfinite(vobs).all() and np.isfinite(vrew).all()
    vobs, vrew, vterm, vtrunc, vinfo = venv.step(np.tile(action, (3, 1)))
    assert not vinfo["diverged"].any() and not (vterm | vtrunc).any() and (vrew == 0).all()


@PROPERTY
@given(
    data=st.data(), kw=configs(), seed=st.integers(0, 2**32 - 1), bad=st.sampled_from([math.nan, math.inf, -math.inf])
)
def test_non_finite_action_raises_value_error_and_leaves_the_env_untouched(
    data: st.DataObject, kw: dict, seed: int, bad: float
) -> None:
    adim = _adim(kw)
    env, twin = gym.make(ENV_ID, **kw), gym.make(ENV_ID, **kw)
    env.reset(seed=seed)
    twin.reset(seed=seed)
    prefix = data.draw(_actions(adim, max_steps=5), label="prefix")
    for a in prefix:
        env.step(a)
        twin.step(a)
    state = env.unwrapped.sim.state.copy()
    action = data.draw(_actions(adim, max_steps=1), label="action")[0]
    action[data.draw(st.integers(0, adim - 1), label="index")] = bad
    with pytest.raises(ValueError, match="non-finite action"):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.sim.state, state)
    ok = np.nan_to_num(action, nan=0.0, posinf=1.0, neginf=-1.0)
    for a, b in zip(env.step(ok), twin.step(ok)):  # continues exactly like an env that never saw it
        if isinstance(a, dict):
            assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
        else:
            np.testing.assert_array_equal(a, b)


def test_non_finite_action_in_the_vector_env_names_the_sub_env_and_steps_none() -> None:
    venv = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", action_mode="wrench")
    venv.reset(seed=0)
    state = venv.unwrapped.sim.state.copy()
    actions = np.zeros((4, 3))
    actions[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"non-finite action for env\(s\) \[2\]"):
        venv.step(actions)
    np.testing.assert_array_equal(venv.unwrapped.sim.state, state)


# Invalid configurations: (keyword arguments, substrings the error must contain).

_NOT_A_NUMBER = st.sampled_from(["1", None, True, {}, [], [1.0, 2.0, 3.0], "nan", math.nan])
_TEXT = st.text(min_size=1, max_size=12)


def _bad_field_value(name: str, dtype: str) -> st.SearchStrategy[Any]:
    """Values a spec field must reject: not numbers, NaN, beyond the bounds, reversed ranges."""
    options = [_NOT_A_NUMBER, _floats(-1e308, -M * 1.000001)]
    if not (name == "duration" and dtype == "step"):  # a step may last any time, up to inf
        options += [_floats(M * 1.000001, 1e308), st.sampled_from([math.inf, -math.inf])]
    options.append(
        _floats(-M, M).flatmap(lambda lo: _floats(lo, M).filter(lambda hi: hi > lo).map(lambda hi: [hi, lo]))
    )
    if name in ("sigma", "frequency"):
        options.append(_floats(-M, -1e-300))
    if name in ("tau", "duration"):
        options.append(_floats(-M, 0.0))
    if name == "duration" and dtype == "impulse":
        options.append(_floats(0.0, D.MIN_IMPULSE_DURATION, exclude_max=True))
    return st.one_of(options)


@st.composite
def bad_disturbances(draw: st.DrawFn) -> tuple[Any, list[str]]:
    specs = draw(st.lists(disturbance_specs(), min_size=1, max_size=3))
    i = draw(st.integers(0, len(specs) - 1))
    spec = specs[i]
    where = f"disturbances[{i}]"
    kind = draw(
        st.sampled_from(["channel", "type", "axis", "missing", "unknown_key", "value", "not_a_dict", "not_a_list"])
    )
    if kind in ("channel", "type", "axis"):
        valid = {"channel": D.CHANNELS, "type": D.TYPES, "axis": D.AXES[spec["channel"]]}[kind]
        if draw(st.booleans()):
            del spec[kind]
        else:
            spec[kind] = draw(st.one_of(_TEXT.filter(lambda s: s not in valid), st.sampled_from([5, None, ["x"]])))
        return specs, [where, kind]
    if kind == "missing":
        required = [n for n, d in D.FIELDS[spec["type"]].items() if d is None]
        required += ["direction"] if spec["axis"] in D.DIRECTED_AXES else []
        name = draw(st.sampled_from(required))
        del spec[name]
        return specs, [where, repr(name)]
    if kind == "unknown_key":
        allowed = {"type", *D._Spec.model_fields, *D.FIELDS[spec["type"]]}  # p (activation) is common to every type
        key = draw(_TEXT.filter(lambda s: s not in allowed))
        spec[key] = 1.0
        return specs, [where, repr(key)]
    if kind == "value":
        names = list(D.FIELDS[spec["type"]]) + (["direction"] if spec["axis"] in D.DIRECTED_AXES else [])
        name = draw(st.sampled_from(names))
        spec[name] = draw(_bad_field_value(name, spec["type"]))
        return specs, [f"{where}.{name}"]
    if kind == "not_a_dict":
        specs[i] = draw(st.sampled_from([5, "constant", None, ["channel", "kinematic"]]))
        return specs, [where]
    return draw(st.sampled_from(["kinematic", 5, {"channel": "kinematic"}])), ["disturbances", "list"]


@st.composite
def bad_configs(draw: st.DrawFn) -> tuple[dict[str, Any], list[str]]:
    key = draw(st.sampled_from([
        "action_mode", "thrust_model", "plant", "plant_perturbation", "initial_pose", "target_pose", "duration",
        "control_period", "substeps", "reward_weights", "scenario", "render_mode", "disturbances",
    ]))  # fmt: skip
    if key in ("action_mode", "thrust_model", "scenario", "render_mode"):
        valid = {
            "action_mode": ["flipper", "wrench"],
            "thrust_model": ["fal", "flapping"],
            "scenario": scenarios.available(),
            "render_mode": ["rgb_array", "human"],
        }[key]
        return {key: draw(st.one_of(_TEXT.filter(lambda s: s not in valid), st.sampled_from([5, ["wrench"]])))}, [key]
    if key == "plant":
        kind = draw(st.sampled_from(["unknown", "value", "type"]))
        if kind == "unknown":
            name = draw(_TEXT.filter(lambda s: s not in PLANT_FIELDS))
            return {key: {name: 1.0}}, [repr(name)]
        if kind == "type":
            return {key: draw(st.sampled_from([5, "m1", [1.0]]))}, ["plant"]
        name = draw(st.sampled_from(PLANT_FIELDS))
        bad = st.sampled_from(["60", None, True, math.nan, math.inf, -math.inf])
        bad = st.one_of(bad, _floats(-1e300, 0.0) if name.startswith("m") else _floats(-1e300, -1e-300))
        return {key: {name: draw(bad)}}, [repr(name)]
    if key == "plant_perturbation":
        bad = st.one_of(_floats(1.0, 1e300), _floats(-1e300, -1e-300), st.sampled_from([math.nan, "0.1", True, [0.1]]))
        return {key: draw(bad)}, [key]
    if key in ("initial_pose", "target_pose"):
        bad = st.one_of(
            st.lists(_floats(-1, 1), max_size=5).filter(lambda v: len(v) != 3),
            st.sampled_from(
                [
                    "origin",
                    0.0,
                    {"x": 0},
                    [0, 0, math.nan],
                    [0, math.inf, 0],
                    [0, 0, "1"],
                    [0, [1, 0], 0],
                    [0, [0, 1, 2], 0],
                ]
            ),
            st.tuples(_floats(M * 1.000001, 1e300), st.just(0.0), st.just(0.0)).map(list),
        )
        return {key: draw(bad)}, [key]
    if key == "duration":
        bad = st.one_of(
            _floats(-1e300, 0.0), _floats(M * 1.000001, 1e308), st.sampled_from([math.nan, math.inf, "12", True])
        )
        return {key: draw(bad)}, [key]
    if key == "control_period":
        bad = st.one_of(
            _floats(-1.0, 1e-6, exclude_max=True),
            _floats(1.0, 1e300, exclude_min=True),
            st.sampled_from([math.nan, "0.05", None, True]),
        )
        return {key: draw(bad)}, [key]
    if key == "substeps":
        bad = st.one_of(st.integers(-10, 0), st.integers(10_001, 10**30), st.sampled_from([2.5, "5", None, True]))
        return {key: draw(bad)}, [key]
    if key == "reward_weights":
        kind = draw(st.sampled_from(["unknown", "value", "type"]))
        if kind == "type":
            return {key: draw(st.sampled_from([5, "pos", [1.0, 2.0], [("pos", 1.0)]]))}, [key]
        if kind == "unknown":
            name = draw(_TEXT.filter(lambda s: s not in DEFAULT_REWARD_WEIGHTS))
            return {key: {name: 1.0}}, [repr(name)]
        name = draw(st.sampled_from(sorted(DEFAULT_REWARD_WEIGHTS)))
        bad = st.one_of(
            _floats(-1e300, -1e-300),
            _floats(M * 1.000001, 1e308),
            st.sampled_from([math.nan, math.inf, "1", None, True]),
        )
        return {key: {name: draw(bad)}}, [repr(name)]
    specs, needles = draw(bad_disturbances())
    return {"disturbances": specs}, needles


@FAST
@given(case=bad_configs(), mode=st.sampled_from(["flipper", "wrench"]))
def test_every_invalid_configuration_value_raises_value_error_naming_it(
    case: tuple[dict, list[str]], mode: str
) -> None:
    kwargs, needles = case
    kwargs.setdefault("action_mode", mode)
    # gym.make handles render_mode itself first (its "*_list" wrappers, warnings), so that one
    # goes to the env class directly.
    make = UBVMSStationEnv if "render_mode" in kwargs else functools.partial(gym.make, ENV_ID)
    with pytest.raises(ValueError) as exc:
        make(**kwargs)
    for needle in needles:
        assert needle in str(exc.value), (needle, str(exc.value))


@FAST
@given(kw=configs())
def test_valid_configurations_are_accepted_by_the_single_and_the_vector_env(kw: dict) -> None:
    gym.make(ENV_ID, **kw)
    gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", **kw)


def test_unknown_keyword_and_bad_vector_env_arguments_are_named() -> None:
    # An unknown keyword is a ValueError naming it and a close match (it was Python's TypeError).
    with pytest.raises(
        ValueError, match="unknown keyword 'actoin_mode' of UBVMS-Station-v0; did you mean 'action_mode'"
    ):
        gym.make(ENV_ID, actoin_mode="wrench")
    for bad in (0, -3, 2.5, "400", True):
        with pytest.raises(ValueError, match="max_episode_steps"):
            gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=bad)
    for bad in (0, 2.5, "2"):
        with pytest.raises(ValueError, match="num_envs"):
            gym.make_vec(ENV_ID, num_envs=bad, vectorization_mode="vector_entry_point")


# ------------------------------------------------------------------------------------------------
# 2. Determinism across processes, the vector env, SB3 subprocess workers and pickling.

#: Stochastic disturbances, perturbed plants and episodes that end (by time, position or both)
#: inside the rollout, so stream continuation across resets is exercised too.
DET_KWARGS: dict[str, Any] = {
    "action_mode": "flipper",
    "thrust_model": "flapping",
    "plant_perturbation": 0.2,
    "duration": 2.0,
    "disturbances": [
        {
            "channel": "kinematic",
            "type": "gauss_markov",
            "axis": "xy",
            "direction": [-3.1, 3.1],
            "mean": [0.5, 3.0],
            "sigma": 0.3,
            "tau": 2.0,
        },
        {
            "channel": "matched",
            "type": "sinusoid",
            "axis": "uv",
            "direction": [-3.1, 3.1],
            "amplitude": [1.0, 5.0],
            "frequency": 0.3,
        },
        {"channel": "observation", "type": "white_noise", "axis": "psi", "sigma": 0.01},
    ],
}

#: Executed in-process and in fresh interpreters, so both run the very same code.
ROLLOUT_SRC = textwrap.dedent(
    '''
    import hashlib

    import gymnasium as gym
    import numpy as np

    import ubvms_gym  # noqa: F401


    def rollout_actions(seed, steps, n, adim):
        return np.random.default_rng(seed).uniform(-1.5, 1.5, (steps, n, adim))


    def record(obs, rew, term, trunc, diverged):
        return (np.asarray(obs, np.float32).copy(), np.float64(rew), bool(term), bool(trunc), bool(diverged))


    def single_rollout(kwargs, seed, actions):
        """gym.make env reset with seed; after an episode ends, the next step resets it (no seed)."""
        env = gym.make("UBVMS-Station-v0", **kwargs)
        obs, info = env.reset(seed=seed)
        out, done = [record(obs, 0.0, False, False, info["diverged"])], False
        for a in actions:
            if done:
                obs, info = env.reset()
                rew, term, trunc = 0.0, False, False
            else:
                obs, rew, term, trunc, info = env.step(a)
            done = term or trunc
            out.append(record(obs, rew, term, trunc, info["diverged"]))
        return out


    def vector_rollout(kwargs, seed, actions):
        """Per sub-env records of the native vector env (autoreset NEXT_STEP) seeded with seed."""
        n = actions.shape[1]
        venv = gym.make_vec("UBVMS-Station-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
        obs, info = venv.reset(seed=seed)
        out = [[record(obs[i], 0.0, False, False, info["diverged"][i])] for i in range(n)]
        for a in actions:
            obs, rew, term, trunc, info = venv.step(a)
            for i in range(n):
                out[i].append(record(obs[i], rew[i], term[i], trunc[i], info["diverged"][i]))
        return out


    def digest(records):
        h = hashlib.sha256()
        for obs, rew, term, trunc, diverged in records:
            h.update(obs.tobytes())
            h.update(rew.tobytes())
            h.update(bytes([term, trunc, diverged]))
        return h.hexdigest()
    '''
)
R: dict[str, Any] = {}
exec(compile(ROLLOUT_SRC, "<rollout>", "exec"), R)


def _stack(records: list[tuple]) -> list[np.ndarray]:
    return [np.array([r[k] for r in records]) for k in range(5)]


def test_same_seed_gives_bit_identical_rollouts_in_a_fresh_process() -> None:
    seed, steps, n = 123, 150, 3
    actions = R["rollout_actions"](seed, steps, n, 16)
    single = R["digest"](R["single_rollout"](DET_KWARGS, seed, actions[:, 0]))
    vector = [R["digest"](r) for r in R["vector_rollout"](DET_KWARGS, seed, actions)]
    script = ROLLOUT_SRC + textwrap.dedent(
        f"""
        import json, sys
        kw = json.loads(sys.argv[1])
        actions = rollout_actions({seed}, {steps}, {n}, 16)
        print(json.dumps({{"single": digest(single_rollout(kw, {seed}, actions[:, 0])),
                           "vector": [digest(r) for r in vector_rollout(kw, {seed}, actions)]}}))
        """
    )
    env = {**os.environ, "PYTHONHASHSEED": "4242"}  # a different hash seed than the test process
    res = subprocess.run(
        [sys.executable, "-c", script, json.dumps(DET_KWARGS)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=env,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    fresh = json.loads(res.stdout.strip().splitlines()[-1])
    assert fresh["single"] == single
    assert fresh["vector"] == vector
    assert vector[0] == single  # sub-env 0 seeded with seed is the single env seeded with seed


def test_vector_sub_envs_equal_single_envs_across_autoresets() -> None:
    seed, steps, n = 7, 160, 4
    actions = R["rollout_actions"](seed, steps, n, 16)
    vector = R["vector_rollout"](DET_KWARGS, seed, actions)
    ends = 0
    for i in range(n):
        single = R["single_rollout"](DET_KWARGS, seed + i, actions[:, i])
        for got, want in zip(_stack(vector[i]), _stack(single)):
            np.testing.assert_array_equal(got, want)
        ends += sum(r[2] or r[3] for r in single)
    assert ends >= n  # several episodes per sub-env: the streams continue identically after resets


def test_threaded_and_serial_vector_kernels_give_bit_identical_rollouts() -> None:
    seed, steps, n = 3, 120, 300  # >= 256 envs: the default picks the threaded kernel
    actions = R["rollout_actions"](seed, steps, n, 16)
    threaded = R["vector_rollout"]({**DET_KWARGS, "threads": True}, seed, actions)
    serial = R["vector_rollout"]({**DET_KWARGS, "threads": False}, seed, actions)
    for i in range(0, n, 7):
        for got, want in zip(_stack(threaded[i]), _stack(serial[i])):
            np.testing.assert_array_equal(got, want)


@pytest.mark.slow
def test_sb3_subproc_vec_env_workers_match_in_process_rollouts() -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    seed, steps, n = 21, 120, 2
    actions = R["rollout_actions"](seed, steps, n, 16)
    # "module:id" makes each fresh worker import ubvms_gym (and so register the env) itself.
    fns = [functools.partial(gym.make, "ubvms_gym:UBVMS-Station-v0", **DET_KWARGS) for _ in range(n)]
    venv = SubprocVecEnv(fns)
    try:
        venv.seed(seed)
        got_obs, got_rew, got_done, got_term_obs = [venv.reset()], [], [], []
        for a in actions:
            obs, rew, done, infos = venv.step(a)
            got_obs.append(obs)
            got_rew.append(rew)
            got_done.append(done)
            got_term_obs.append([info.get("terminal_observation", np.full(15, np.nan, np.float32)) for info in infos])
    finally:
        venv.close()
    envs = [gym.make(ENV_ID, **DET_KWARGS) for _ in range(n)]
    ref_obs = [np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])]
    ref_rew, ref_done, ref_term_obs = [], [], []
    for a in actions:
        step_obs, step_rew, step_done, step_term = [], [], [], []
        for i, e in enumerate(envs):
            obs, rew, term, trunc, _ = e.step(a[i])
            last = np.full(15, np.nan, np.float32)
            if term or trunc:  # SB3 resets in the same step and returns the last obs in the info
                last, (obs, _) = obs, e.reset()
            step_obs.append(obs)
            step_rew.append(rew)
            step_done.append(term or trunc)
            step_term.append(last)
        ref_obs.append(np.stack(step_obs))
        ref_rew.append(step_rew)
        ref_done.append(step_done)
        ref_term_obs.append(step_term)
    np.testing.assert_array_equal(np.array(got_obs), np.array(ref_obs))
    np.testing.assert_array_equal(np.array(got_rew, dtype=np.float64), np.array(ref_rew))
    np.testing.assert_array_equal(np.array(got_done), np.array(ref_done))
    np.testing.assert_array_equal(np.array(got_term_obs), np.array(ref_term_obs))
    assert np.array(ref_done).sum() >= n


@pytest.mark.parametrize("action_mode", ["flipper", "wrench"])
def test_env_pickled_mid_episode_continues_identically(action_mode: str) -> None:
    kw = {**DET_KWARGS, "action_mode": action_mode}
    adim = 16 if action_mode == "flipper" else 3
    env = gym.make(ENV_ID, **kw)
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(7):
        env.step(rng.uniform(-1, 1, adim))
    copy = cloudpickle.loads(cloudpickle.dumps(env))
    actions = rng.uniform(-1.5, 1.5, (120, adim))

    def run(e: gym.Env) -> list[Any]:  # original first, then the copy: they share no state
        out = []
        for a in actions:
            obs, rew, term, trunc, info = e.step(a)
            out.append((obs, rew, term, trunc, info["diverged"], info["wrench"]))
            if term or trunc:
                out.append(e.reset()[0])  # the episode stream continues identically too
        return out

    a, b = run(env), run(copy)
    assert len(a) == len(b) and len(a) > len(actions)
    for x, y in zip(a, b):
        for u, v in zip(x if isinstance(x, tuple) else (x,), y if isinstance(y, tuple) else (y,)):
            np.testing.assert_array_equal(u, v)


def test_vector_env_pickles_and_continues_identically() -> None:
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", **DET_KWARGS)
    venv.reset(seed=9)
    rng = np.random.default_rng(9)
    for _ in range(5):
        venv.step(rng.uniform(-1, 1, (3, 16)))
    copy = cloudpickle.loads(cloudpickle.dumps(venv))
    actions = rng.uniform(-1.5, 1.5, (80, 3, 16))
    a = [venv.step(x)[:4] for x in actions]
    b = [copy.step(x)[:4] for x in actions]
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)


# ------------------------------------------------------------------------------------------------
# 3. Atomic writes.


def _partial_then_fail(tmp: str) -> None:
    Path(tmp).write_bytes(b"half a fi")
    raise OSError("disk full")


def _temp_files(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(".")]


def test_failed_atomic_save_leaves_no_partial_file_and_no_temp_file(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "results.json"
    with pytest.raises(OSError, match="disk full"):
        uio.atomic_save(target, _partial_then_fail)
    assert not target.exists() and list(target.parent.iterdir()) == []
    with pytest.raises(TypeError):
        uio.atomic_write(target, 12345)  # not str/bytes: fails inside the save
    assert list(target.parent.iterdir()) == []


def test_existing_file_is_replaced_only_when_the_save_succeeds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "LEADERBOARD.md"
    uio.atomic_write(target, "old")
    with pytest.raises(OSError, match="disk full"):
        uio.atomic_save(target, _partial_then_fail)
    assert target.read_text() == "old" and _temp_files(tmp_path) == []

    def crash_on_rename(src: str, dst: str) -> None:  # the save finished, the rename did not happen
        raise OSError("power cut")

    monkeypatch.setattr(uio.os, "replace", crash_on_rename)
    with pytest.raises(OSError, match="power cut"):
        uio.atomic_write(target, "new")
    monkeypatch.undo()
    assert target.read_text() == "old" and _temp_files(tmp_path) == []
    assert uio.atomic_write(target, b"new") == target
    assert target.read_text() == "new" and _temp_files(tmp_path) == []


class _ZeroPolicy:
    def __init__(self, venv: Any) -> None:
        self.shape = (venv.num_envs, venv.config.action_dim)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple:
        return np.zeros(self.shape, dtype=np.float32), state


def test_leaderboard_writes_every_output_atomically_and_a_failed_plot_keeps_the_old_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from ubvms_bench import leaderboard

    entrants = [leaderboard.Entrant(name, _ZeroPolicy, {"action_mode": "wrench"}) for name in ("zero_a", "zero_b")]
    monkeypatch.setattr(leaderboard, "baseline_entrants", lambda task=None: entrants)
    monkeypatch.setattr(leaderboard, "agent_entrants", lambda models, allow_pickle=False: [])
    written: list[Path] = []

    def recording(fn: Any) -> Any:
        def wrapper(path: Any, payload: Any) -> Path:
            out = fn(path, payload)
            written.append(Path(path))
            return out

        return wrapper

    monkeypatch.setattr(leaderboard, "atomic_write", recording(uio.atomic_write))
    monkeypatch.setattr(leaderboard, "atomic_save", recording(uio.atomic_save))
    out = tmp_path / "lb"
    argv = ["--scenarios", "paper_s1", "--seeds", "2", "--out", str(out), "--no-progress"]
    assert leaderboard.main(argv) == 0
    files = sorted(out.iterdir())
    assert {"LEADERBOARD.md", "results.csv", "results.json", "bar_return.png"} <= {p.name for p in files}
    # every output goes through ubvms_gym.io.atomic_write/atomic_save, into one staging folder beside out
    assert {p.name for p in files} == {p.name for p in written}, "every output must go through atomic_write/atomic_save"
    assert len({p.parent for p in written}) == 1 and written[0].parent.parent == out.parent
    assert written[0].parent.name.startswith(".lb.new-") and not written[0].parent.exists()
    before = {p.name: p.read_bytes() for p in files}

    def failing_savefig(self: Figure, fname: Any, *args: Any, **kwargs: Any) -> None:
        Path(fname).write_bytes(b"\x89PNG partial")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", failing_savefig)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:  # one line naming the file, no traceback (ubvms_gym.cli)
        leaderboard.main(argv)
    assert exc.value.code == 2
    assert re.search(rf"error: {re.escape(str(out))}/bar_\w+\.png: write failed: disk full; ", capsys.readouterr().err)
    assert _temp_files(out) == [] and sorted(tmp_path.iterdir()) == [out]  # no staging folder left
    for name, data in before.items():
        if name.endswith(".png"):
            assert (out / name).read_bytes() == data, name  # the failed plot left the old one intact
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # and the whole old set


def test_failed_checkpoint_save_keeps_the_previous_complete_checkpoint(tmp_path: Path) -> None:
    # A checkpoint is a folder: a real model, as its parts are the model's state_dicts.
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    model.num_timesteps = 100
    training.save_checkpoint(tmp_path, model, venv=object())
    ck = tmp_path / "checkpoints"
    saved = (ck / "last.zip").read_bytes()
    assert ck.resolve().name == "000000000100" and saved[:2] == b"PK"
    model.num_timesteps = 200
    model.save = _partial_then_fail  # type: ignore[method-assign]
    with pytest.raises(OSError, match="disk full"):
        training.save_checkpoint(tmp_path, model, venv=object())
    assert (ck / "last.zip").read_bytes() == saved
    progress = {"num_timesteps": 100, "updates": 0, "wall_time_s": 0.0, "parts": {"policy.pt": 100}}
    assert json.loads((ck / "progress.json").read_text()) == progress
    assert _temp_files(ck) == [] and _temp_files(tmp_path / "checkpoints.d") == []


# ------------------------------------------------------------------------------------------------
# 4. Long-run stability.


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@pytest.mark.slow
def test_one_million_steps_under_the_strongest_disturbances_stay_finite_flagged_and_flat_in_memory() -> None:
    # The saturation suite's 0.65 m/s current on top of the waves-and-noise suite's Gauss-Markov
    # current, matched wave wrench and sensor noise on every measured quantity, with the
    # train model-mismatch scenario's 25% plant perturbation; random actions beyond the action bounds.
    strongest = scenarios.load("test_saturation")["disturbances"] + scenarios.load("test_waves_noise")["disturbances"]
    pert = scenarios.load("train_model_mismatch")["plant_perturbation"]
    n, steps, warmup = 500, 1000, 50
    venvs = [
        gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", action_mode=mode, thrust_model=model,
                     disturbances=strongest, plant_perturbation=pert)
        for mode, model in (("flipper", "flapping"), ("wrench", "fal"))
    ]  # fmt: skip
    rng = np.random.default_rng(0)
    stats = {"steps": 0, "episodes": 0, "diverged": 0}

    def step_all() -> None:
        for venv in venvs:
            adim = venv.single_action_space.shape[0]
            obs, rew, term, trunc, info = venv.step(rng.uniform(-1.5, 1.5, (n, adim)))
            state = venv.unwrapped.sim.state
            nu = state[:, K.S_NU : K.S_NU + 3]
            assert np.isfinite(obs).all() and np.isfinite(rew).all()
            assert np.isfinite(state[:, :6]).all() and (np.abs(nu) <= VELOCITY_BOUND).all(), "unflagged divergence"
            assert not (info["diverged"] & ~term).any(), "a diverged state must end the episode"
            stats["episodes"] += int((term | trunc).sum())
            stats["diverged"] += int(info["diverged"].sum())

    for seed, venv in enumerate(venvs):
        venv.reset(seed=seed * n)
    for _ in range(warmup):
        step_all()
    gc.collect()
    rss0, t0 = _rss_mb(), time.perf_counter()
    for _ in range(steps):
        step_all()
        stats["steps"] += n * len(venvs)
    elapsed = time.perf_counter() - t0
    gc.collect()
    growth = _rss_mb() - rss0
    print(f"\nlong run: {stats}, {elapsed:.1f} s, RSS {rss0:.0f} MB -> growth {growth:+.1f} MB")
    assert stats["steps"] == 1_000_000
    assert stats["episodes"] > 1000  # many autoresets happened along the way
    assert growth < 50.0, f"memory grew by {growth:.1f} MB over 1e6 steps"


# ------------------------------------------------------------------------------------------------
# 5. Configuration files: errors name the file, the key and the reason.

_SCENARIO_OK = {
    "description": "x",
    "suite": "test",
    "duration": 5.0,
    "disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": 0.2}],
}


@pytest.mark.parametrize(
    "change,pattern",
    [
        ({"disturbance": []}, r"unknown key\(s\) \['disturbance'\]"),
        ({"action_mode": "wrench"}, r"unknown key\(s\) \['action_mode'\]"),
        ({"suite": "dev"}, r"suite 'dev' is not one of"),
        ({"description": 3}, r"description must be a string"),
        ({"description": None}, r"description must be a string"),
        ({"duration": "long"}, r"duration must be a number"),
        ({"duration": -1.0}, r"duration must be a number"),
        ({"plant_perturbation": "x"}, r"plant_perturbation must be a number"),
        ({"plant": [60.0]}, r"plant must be a dict"),
        ({"plant": {"mass": 3.0}}, r"unknown plant parameter\(s\) \['mass'\]"),
        ({"initial_pose": "here"}, r"initial_pose must be \[x, y, psi\]"),
        ({"target_pose": [0, 0]}, r"target_pose must be \[x, y, psi\]"),
        ({"disturbances": 5}, r"disturbances must be a list"),
        (
            {"disturbances": [{"channel": "current", "type": "constant", "axis": "x", "magnitude": 1}]},
            r"disturbances\[0\] has unknown channel 'current'",
        ),
        (
            {"disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x"}]},
            r"disturbances\[0\].*missing required field 'magnitude'",
        ),
        (
            {"disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": "big"}]},
            r"disturbances\[0\]\.magnitude must be a number",
        ),
    ],
)
def test_scenario_yaml_with_unknown_key_wrong_type_or_bad_value_names_file_key_and_reason(
    change: dict, pattern: str
) -> None:
    where = "/data/scenarios/bad_scenario.yaml"
    with pytest.raises(ValueError, match=r"^/data/scenarios/bad_scenario\.yaml: " + pattern):
        scenarios.validate_scenario({**_SCENARIO_OK, **change}, where)


@pytest.mark.parametrize("missing", ["description", "suite"])
def test_scenario_yaml_missing_required_key_names_file_and_key(missing: str) -> None:
    data = {k: v for k, v in _SCENARIO_OK.items() if k != missing}
    with pytest.raises(ValueError, match=rf"^f\.yaml: missing required key '{missing}'"):
        scenarios.validate_scenario(data, "f.yaml")


@pytest.fixture
def scenario_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Any:
    """Scenarios loaded by name from a temporary folder instead of the package's."""
    monkeypatch.setattr(scenarios, "SCENARIO_DIR", tmp_path)
    scenarios._load_cached.cache_clear()
    yield tmp_path
    scenarios._load_cached.cache_clear()


@pytest.mark.parametrize(
    "text,pattern",
    [
        (
            "description: x\nsuite: test\ndisturbances:\n- {channel: current, type: constant, axis: x, magnitude: 1}\n",
            r"disturbances\[0\] has unknown channel 'current'",
        ),
        (
            "description: x\nsuite: test\ndisturbances:\n- {channel: kinematic, type: sinusoid, axis: x, amplitude: 1}\n",
            r"missing required field 'frequency'",
        ),
        ("description: x\nsuite: test\nplant_perturbation: 2\n", r"plant_perturbation must be a number in \[0, 1\)"),
        ("description: x\nsuite: test\ndisturbances: [\n", r"not valid YAML"),
        ("- just\n- a list\n", r"a scenario must be a mapping"),
    ],
)
def test_scenario_loaded_by_name_through_gym_make_reports_the_file(scenario_dir: Path, text: str, pattern: str) -> None:
    path = scenario_dir / "broken.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match="^" + re.escape(str(path)) + ": .*" + pattern):
        gym.make(ENV_ID, scenario="broken")


def test_valid_scenario_loaded_by_name_from_a_folder_still_works(scenario_dir: Path) -> None:
    (scenario_dir / "mine.yaml").write_text(yaml.safe_dump(_SCENARIO_OK))
    env = gym.make(ENV_ID, scenario="mine")
    _, info = env.reset(seed=0)
    assert info["disturbance"][0] == 0.2 and env.unwrapped.config.duration == 5.0


@pytest.mark.parametrize(
    "text,pattern",
    [
        (
            "- {channel: kinematic, type: constant, axis: x, magnitude: 1, decay: 2}\n",
            r"disturbances\[0\].*unknown key\(s\) \['decay'\]",
        ),
        (
            "- {channel: kinematic, type: constant, axis: x, magnitude: fast}\n",
            r"disturbances\[0\]\.magnitude must be a number",
        ),
        (
            "- {channel: kinematic, type: gauss_markov, axis: x, sigma: 1}\n",
            r"disturbances\[0\].*missing required field 'tau'",
        ),
        ("- {type: constant, axis: x, magnitude: 1}\n", r"disturbances\[0\] is missing required key 'channel'"),
        (
            "- {channel: matched, type: constant, axis: uv, magnitude: 1}\n",
            r"disturbances\[0\] with axis 'uv' is missing required field 'direction'",
        ),
        (
            "- {channel: kinematic, type: constant, axis: x, magnitude: 1.0e+9}\n",
            r"disturbances\[0\]\.magnitude must be within",
        ),
        ("{channel: kinematic}\n", r"disturbances must be a list"),
        ("", r"empty file"),
        ("- [unclosed\n", r"not valid YAML"),
    ],
)
def test_disturbance_yaml_errors_name_the_file_key_and_reason(tmp_path: Path, text: str, pattern: str) -> None:
    path = tmp_path / "gusts.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match="^" + re.escape(str(path)) + ": " + pattern):
        D.load_yaml(path)


_HP_OK: dict[str, Any] = {
    "n_timesteps": 1000,
    "n_envs": 1,
    "normalize": True,
    "policy": "MlpPolicy",
    "env_kwargs": {"action_mode": "wrench"},
    "learning_rate": 0.0003,
    "policy_kwargs": {"net_arch": [16, 16], "activation_fn": "tanh"},
}


def _hp_file(tmp_path: Path, entry: Any, env_id: str = "UBVMS-Station-v0") -> Path:
    path = tmp_path / "hp.yml"
    path.write_text(yaml.safe_dump({env_id: entry}))
    return path


def _without(key: str) -> dict[str, Any]:
    return {k: v for k, v in _HP_OK.items() if k != key}


@pytest.mark.parametrize(
    "entry,algo,pattern",
    [
        (_without("n_timesteps"), "ppo", r"missing required key 'n_timesteps'"),
        (_without("n_envs"), "sac", r"missing required key 'n_envs'"),
        ({**_HP_OK, "n_envs": "two"}, "ppo", r"n_envs must be an integer"),
        ({**_HP_OK, "n_timesteps": 1.5e6}, "ppo", r"n_timesteps must be an integer"),
        ({**_HP_OK, "n_timesteps": 0}, "ppo", r"n_timesteps must be an integer >= 1"),
        ({**_HP_OK, "normalize": "yes"}, "ppo", r"normalize must be true, false or a mapping"),
        (
            {**_HP_OK, "normalize": {"norm_obs": True, "norm_rew": True}},
            "ppo",
            r"normalize must be true, false or a mapping",
        ),
        ({**_HP_OK, "policy": 3}, "ppo", r"policy must be a policy name"),
        ({**_HP_OK, "env_kwargs": ["wrench"]}, "ppo", r"env_kwargs must be a mapping"),
        ({**_HP_OK, "env_kwargs": {"actoin_mode": "wrench"}}, "ppo", r"env_kwargs: unknown key\(s\) \['actoin_mode'\]"),
        ({**_HP_OK, "env_kwargs": {"action_mode": "torque"}}, "sac", r"env_kwargs: unknown action_mode 'torque'"),
        ({**_HP_OK, "env_kwargs": {"scenario": "paper_s1"}}, "sac", r"env_kwargs: unknown key\(s\) \['scenario'\]"),
        ([1, 2], "ppo", r"entry must be a mapping"),
        ({**_HP_OK, "learning_rat": 0.001}, "ppo", r"unknown ppo hyperparameter\(s\) \['learning_rat'\]"),
        ({**_HP_OK, "clip_range": 0.2}, "sac", r"unknown sac hyperparameter\(s\) \['clip_range'\]"),
        ({**_HP_OK, "learning_rate": "fast"}, "ppo", r"hyperparameter 'learning_rate' must be of type"),
        (
            {**_HP_OK, "learning_rate": "3e-4"},
            "sac",
            r"hyperparameter 'learning_rate' must be of type",
        ),  # YAML 1.1: a string
        ({**_HP_OK, "batch_size": 64.5}, "ppo", r"hyperparameter 'batch_size' must be of type"),
        ({**_HP_OK, "use_sde": "no"}, "sac", r"hyperparameter 'use_sde' must be of type"),
        ({**_HP_OK, "policy_kwargs": [64, 64]}, "ppo", r"hyperparameter 'policy_kwargs' must be of type"),
        (
            {**_HP_OK, "policy_kwargs": {"activation_fn": "sigmoid"}},
            "ppo",
            r"policy_kwargs\.activation_fn 'sigmoid' not one of",
        ),
        ({**_HP_OK, "seed": 3}, "ppo", r"\['seed'\] are set by train\.py"),
        ({**_HP_OK, "device": "cuda"}, "sac", r"\['device'\] are set by train\.py"),
    ],
)
def test_hyperparameter_yaml_errors_name_the_file_key_and_reason(
    tmp_path: Path, entry: Any, algo: str, pattern: str
) -> None:
    path = _hp_file(tmp_path, entry)
    with pytest.raises(ValueError, match="^" + re.escape(str(path)) + ": .*" + pattern):
        training.sb3_kwargs(algo, training.load_hyperparams(path, "UBVMS-Station-v0"), path)


def test_hyperparameter_yaml_missing_env_id_or_malformed_names_the_file(tmp_path: Path) -> None:
    path = _hp_file(tmp_path, _HP_OK)
    with pytest.raises(ValueError, match=r"hp\.yml: no entry for env id 'UBVMS-StationResidual-v0'"):
        training.load_hyperparams(path, "UBVMS-StationResidual-v0")
    path.write_text("UBVMS-Station-v0: {n_timesteps: [\n")
    with pytest.raises(ValueError, match=r"hp\.yml: not valid YAML"):
        training.load_hyperparams(path, "UBVMS-Station-v0")
    residual = {**_HP_OK, "env_kwargs": {"action_mode": "wrench", "expert": "dobc_antsmc", "residual_scale": "big"}}
    path = _hp_file(tmp_path, residual, "UBVMS-StationResidual-v0")
    with pytest.raises(
        ValueError, match=r"hp\.yml: UBVMS-StationResidual-v0: env_kwargs: residual_scale must be a number"
    ):
        training.load_hyperparams(path, "UBVMS-StationResidual-v0")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_shipped_hyperparameter_files_pass_their_own_validation(algo: str) -> None:
    path = ROOT / "agents" / "hyperparams" / f"{algo}.yml"
    for env_id in (training.STATION_ID, training.RESIDUAL_ID):
        training.sb3_kwargs(algo, training.load_hyperparams(path, env_id), path)


def test_shipped_scenarios_pass_their_own_validation() -> None:
    scenarios._load_cached.cache_clear()
    for name in scenarios.available():
        scenarios.validate_scenario(scenarios.load(name), name)
