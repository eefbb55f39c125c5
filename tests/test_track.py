"""``UBVMS-Track-v0``: the reference inside the kernel, the observation, the keywords, and the
feedforward of the controllers.

The references themselves are checked against finite differences, SciPy and closed forms in
``tests/test_paths.py``; here the env's wiring is held to independent computations: a circle's
closed form with the drawn parameters, a rotation written out in NumPy for the look-ahead, the
reward recomputed from the info, and the controllers' tracking errors with and without feedforward.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import baselines
import ubvms_gym
from ubvms_gym.envs.track import track_obs_names
from ubvms_gym.sim import Simulation, TaskConfig, paths
from ubvms_gym.sim import kernel as K

CIRCLE_RANGES = {"type": "circle", "radius": [1.0, 3.0], "speed": [0.1, 0.3], "phase": [-3.0, 3.0],
                 "centre": [[-1.0, 1.0], [-1.0, 1.0]]}  # fmt: skip
REFERENCES: dict[str, dict[str, Any]] = {
    "line": {"type": "line", "speed": 0.2, "course": [-3.0, 3.0]},
    "circle": CIRCLE_RANGES,
    "lemniscate": {"type": "lemniscate", "size": [1.0, 2.0], "speed": 0.25, "heading": "fixed", "psi": [-1.0, 1.0]},
    "waypoints": {"type": "waypoints", "count": 5, "box": [[-2.0, 2.0], [-1.5, 1.0]], "speed": 0.3},
}


def _wrap(a: np.ndarray | float) -> np.ndarray:
    return np.angle(np.exp(1j * np.asarray(a)))


def _run(env: gym.Env, steps: int, seed: int, action: np.ndarray | None = None) -> list[tuple[np.ndarray, dict]]:
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32) if action is None else action
        obs, _, term, trunc, info = env.step(a)
        out.append((obs, info))
        if term or trunc:
            break
    return out


# ----------------------------------------------------------------------------------------------
# The reference inside the kernel.


def test_circle_target_rate_and_acceleration_equal_the_closed_form_of_the_drawn_circle() -> None:
    env = gym.make("UBVMS-Track-v0", reference=CIRCLE_RANGES, disturbances=[])
    for seed in range(3):
        rows = _run(env, 40, seed)
        row = env.unwrapped.sim.ref[0]
        cx, cy, radius, w, phase = (row[paths.N_HEADER + j] for j in range(5))
        assert 1.0 <= radius <= 3.0 and 0.1 <= w * radius <= 0.3 and -3.0 <= phase <= 3.0
        for obs, info in rows:
            t = info["time"]
            th = w * t + phase
            x, y = cx + radius * math.cos(th), cy + radius * math.sin(th)
            np.testing.assert_allclose(obs[6:8], [x, y], rtol=0, atol=1e-6)
            assert abs(_wrap(obs[8] - (th + math.pi / 2))) < 1e-6  # heading along the path (counter-clockwise)
            v = w * radius
            np.testing.assert_allclose(obs[15:18], [-v * math.sin(th), v * math.cos(th), w], rtol=0, atol=1e-6)
            np.testing.assert_allclose(
                obs[18:21], [-v * w * math.cos(th), -v * w * math.sin(th), 0.0], rtol=0, atol=1e-6
            )
            # The info's pose error is to the same moving target (the true pose; no sensor noise here).
            np.testing.assert_allclose(info["pose_error"][:2], [x - obs[0], y - obs[1]], rtol=0, atol=1e-5)


@pytest.mark.parametrize("kind", sorted(REFERENCES))
def test_lookahead_is_the_reference_ahead_rotated_into_the_body_frame(kind: str) -> None:
    lookahead = (1, 7, 30)
    env = gym.make("UBVMS-Track-v0", reference=REFERENCES[kind], lookahead=list(lookahead), disturbances=[])
    cfg = env.unwrapped.config
    assert env.observation_space.shape == (21 + 3 * len(lookahead),) == (cfg.obs_dim,)
    assert len(track_obs_names(cfg)) == cfg.obs_dim
    rows = _run(env, 25, seed=4)
    sim = env.unwrapped.sim
    codes = sim.rcodes
    for obs, info in rows:
        t = info["time"]
        times = np.array([t, *(t + k * cfg.control_period for k in lookahead)])
        terms = paths.reference_series(codes[0], codes[1], sim.ref, 0, times)
        np.testing.assert_allclose(obs[6:8], terms[0, :2], rtol=0, atol=1e-6)
        np.testing.assert_allclose(obs[15:21], terms[0, 3:9], rtol=0, atol=1e-6)
        x, y, psi = (float(v) for v in obs[:3])
        c, s = math.cos(psi), math.sin(psi)
        for j in range(len(lookahead)):
            dx, dy = terms[j + 1, 0] - x, terms[j + 1, 1] - y
            np.testing.assert_allclose(obs[21 + 3 * j : 23 + 3 * j], [c * dx + s * dy, -s * dx + c * dy], atol=2e-5)
            assert abs(_wrap(obs[23 + 3 * j] - (terms[j + 1, 2] - psi))) < 2e-5


def test_start_pose_is_the_drawn_offset_from_the_reference_start() -> None:
    offset = [[-0.3, 0.3], [-0.2, 0.2], [-0.1, 0.1]]
    env = gym.make("UBVMS-Track-v0", reference=REFERENCES["circle"], initial_pose=offset, disturbances=[])
    seen = []
    for seed in range(30):
        obs, info = env.reset(seed=seed)
        assert info["time"] == 0.0
        rel = np.array([obs[0] - obs[6], obs[1] - obs[7], _wrap(obs[2] - obs[8])])
        assert np.all(np.abs(rel) <= np.array([0.3, 0.2, 0.1]) + 1e-6)
        np.testing.assert_allclose(obs[9:12], [0, 0, 0], atol=0.5)  # the body-frame error is as small
        seen.append(rel)
    assert np.ptp(np.array(seen), axis=0).min() > 0.1  # drawn, not fixed


def test_reward_is_the_station_cost_on_the_error_to_the_moving_target() -> None:
    env = gym.make("UBVMS-Track-v0", disturbances=[], action_mode="wrench")
    cfg = env.unwrapped.config
    w = cfg.reward_weights
    obs, _ = env.reset(seed=2)
    prev = np.zeros(3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, reward, *_, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        e = info["pose_error"]
        tau_n = info["wrench"] / cfg.flippers.wrench_capacity()
        cost = w["pos"] * (e[0] ** 2 + e[1] ** 2) + w["psi"] * e[2] ** 2
        cost += w["effort"] * np.sum(tau_n**2) + w["rate"] * np.sum((tau_n - prev) ** 2)
        assert reward == pytest.approx(-cost * cfg.control_period, rel=1e-12, abs=1e-15)
        prev = tau_n


@pytest.mark.parametrize("kind", sorted(REFERENCES))
def test_vector_env_sub_envs_equal_single_envs(kind: str) -> None:
    n = 5
    venv = gym.make_vec("UBVMS-Track-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        reference=REFERENCES[kind])  # fmt: skip
    obs_v, _ = venv.reset(seed=10)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (30, n, 16)).astype(np.float32)
    vec = [obs_v]
    for a in actions:
        vec.append(venv.step(a)[0])
    for i in range(n):
        env = gym.make("UBVMS-Track-v0", reference=REFERENCES[kind])
        obs, _ = env.reset(seed=10 + i)
        np.testing.assert_array_equal(obs, vec[0][i])
        for k, a in enumerate(actions):
            obs = env.step(a[i])[0]
            np.testing.assert_array_equal(obs, vec[k + 1][i])


def test_track_env_pickled_mid_episode_continues_identically() -> None:
    import cloudpickle

    env = gym.make("UBVMS-Track-v0", reference=REFERENCES["waypoints"], max_episode_steps=60)
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(7):
        env.step(rng.uniform(-1, 1, 16))
    copy = cloudpickle.loads(cloudpickle.dumps(env))
    actions = rng.uniform(-1, 1, (150, 16))

    def run(e: gym.Env) -> list[np.ndarray]:  # the original first, then the copy: they share no state
        out = []
        for a in actions:
            obs, rew, term, trunc, _ = e.step(a)
            out += [obs, np.array([rew])]
            if term or trunc:
                out.append(e.reset()[0])  # a new reference is drawn from the same stream
        return out

    a, b = run(env), run(copy)
    assert len(a) == len(b) > 2 * len(actions)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_station_streams_do_not_change_with_the_track_task() -> None:
    # The reference is drawn after every other draw of a reset: the same seed gives the track task
    # the station's plant and disturbance draws.
    specs = [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": [0.1, 0.3], "direction": [-3, 3]}]
    sims = {}
    for task in ("station", "track"):
        cfg = TaskConfig.build(task=task, disturbances=specs, plant_perturbation=0.2)
        sim = Simulation(cfg, 4, None, 400, False)
        sim.rng[:] = np.arange(4, dtype=np.uint64) * 977
        sim.reset()
        sims[task] = sim
    np.testing.assert_array_equal(sims["station"].plant, sims["track"].plant)
    np.testing.assert_array_equal(sims["station"].dval, sims["track"].dval)


# ----------------------------------------------------------------------------------------------
# Keywords.


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"target_pose": [1.0, 0.0, 0.0]}, "target_pose is not a keyword of UBVMS-Track-v0"),
        ({"reference": {"type": "spiral", "speed": 1.0}}, "reference has unknown type 'spiral'"),
        ({"reference": {"type": "circle", "radius": 0.0, "speed": 1.0}}, "reference.radius must be > 0 (m), got 0.0"),
        ({"lookahead": [0]}, "lookahead[0] must be an integer in [1, 10000] (steps), got 0"),
        ({"lookahead": list(range(1, 10))}, "lookahead must be a list of at most 8 step counts"),
        ({"task": "station"}, "task is set by the env id"),
        ({"scenario": "test_s1_3dof"}, "scenario 'test_s1_3dof' is a station scenario, not a track one"),
    ],
)
def test_track_keywords_are_validated(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError) as err:
        gym.make("UBVMS-Track-v0", **kwargs)
    assert message in str(err.value)


@pytest.mark.parametrize(
    "data,message",
    [
        ({"task": "track"}, "a scenario of the track task needs 'reference'"),
        ({"reference": {"type": "line", "speed": 0.1}}, "a scenario of the station task takes no 'reference'"),
        ({"task": "track", "reference": {"type": "line", "speed": -1.0}}, "reference.speed must be > 0 (m/s)"),
    ],
)
def test_scenario_files_name_a_missing_or_misplaced_reference(data: dict[str, Any], message: str) -> None:
    from ubvms_gym.sim.scenarios import validate_scenario

    with pytest.raises(ValueError) as err:
        validate_scenario({"description": "x", "suite": "track_test", **data}, "my.yaml")
    assert message in str(err.value) and "my.yaml" in str(err.value)


@pytest.mark.parametrize("key", ["reference", "lookahead"])
def test_station_env_refuses_the_track_keywords(key: str) -> None:
    value = {"type": "circle", "radius": 1.0, "speed": 0.1} if key == "reference" else [5]
    with pytest.raises(ValueError, match=f"{key} is a keyword of UBVMS-Track-v0"):
        gym.make(ubvms_gym.ENV_ID, **{key: value})


def test_default_reference_is_the_two_metre_circle_at_0_2_m_per_s() -> None:
    env = gym.make(ubvms_gym.TRACK_ENV_ID, disturbances=[])
    obs, _ = env.reset(seed=0)
    assert env.unwrapped.config.reference.model_dump()["radius"] == 2.0
    assert math.hypot(obs[15], obs[16]) == pytest.approx(0.2, rel=1e-6)
    assert math.hypot(obs[6], obs[7]) == pytest.approx(2.0, rel=1e-6)
    assert env.observation_space.shape == (30,)


# ----------------------------------------------------------------------------------------------
# Controllers: the feedforward of the paper's eq. 9-11.


def _steady_rms(name: str, feedforward: bool | None, steps: int = 1200, **task: Any) -> tuple[float, float]:
    """RMS and largest position error (m) over the second half of an episode of ``name``."""
    env = gym.make("UBVMS-Track-v0", initial_pose=[0.0, 0.0, 0.0], max_episode_steps=steps, **task)
    gains = {} if feedforward is None else {"feedforward": feedforward}
    ctrl = baselines.make(name, env, **gains)
    obs, _ = env.reset(seed=1)
    err = []
    for _ in range(steps):
        action, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(action)
        err.append(math.hypot(*info["pose_error"][:2]))
        assert not term
    tail = np.array(err[steps // 2 :])
    return float(np.sqrt(np.mean(tail**2))), float(tail.max())


def test_dobc_tracks_the_two_metre_circle_within_a_centimetre_and_worse_without_feedforward() -> None:
    # Nominal plant, no disturbance, the paper's flipper actions and fal thrust model, 60 s (most of a lap).
    with_ff, _ = _steady_rms("dobc_antsmc", True, disturbances=[])
    without, _ = _steady_rms("dobc_antsmc", False, disturbances=[])
    # Measured: 0.71 mm with the feedforward, 12.1 cm without (the surface then drives toward a
    # standing target, so the vehicle lags the moving one).
    assert with_ff < 0.01
    assert without > 10.0 * with_ff


@pytest.mark.parametrize("name", ["pid", "lqr", "mpc"])
def test_feedforward_shrinks_the_other_baselines_tracking_error(name: str) -> None:
    # Measured (m): pid 3.0e-5 against 9.6e-3, lqr 6.8e-9 against 1.8e-2, mpc 1.7e-4 against 5.1e-2.
    with_ff, _ = _steady_rms(name, True, steps=800, disturbances=[], action_mode="wrench")
    without, _ = _steady_rms(name, False, steps=800, disturbances=[], action_mode="wrench")
    assert with_ff < 0.2 * without


def test_feedforward_gain_changes_nothing_on_the_station_task() -> None:
    env = gym.make(ubvms_gym.ENV_ID, scenario="test_s1_3dof")
    obs, _ = env.reset(seed=3)
    for name in ("dobc_antsmc", "pid", "lqr", "mpc"):
        a_on, _ = baselines.make(name, env).predict(obs)
        a_off, _ = baselines.make(name, env, feedforward=False).predict(obs)
        np.testing.assert_array_equal(a_on, a_off)


def test_dobc_tracks_better_than_antsmc_under_a_0_3_m_per_s_current() -> None:
    current = [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.3, "direction": [-3.1, 3.1]}]
    # Measured: 1.2 mm against 23 cm (the ANTSMC alone has no estimate of the current to cancel).
    dobc, _ = _steady_rms("dobc_antsmc", None, steps=800, disturbances=current)
    antsmc, _ = _steady_rms("antsmc", None, steps=800, disturbances=current)
    assert dobc < 0.5 * antsmc


def test_controllers_refuse_an_observation_of_the_other_task() -> None:
    env = gym.make("UBVMS-Track-v0")
    ctrl = baselines.make("dobc_antsmc", env)
    with pytest.raises(ValueError, match=r"observation must have shape \(30,\)"):
        ctrl.predict(np.zeros(K.OBS_DIM, dtype=np.float32))


# ----------------------------------------------------------------------------------------------
# Reliability: finite outputs for every valid reference.

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_BIG = 1e6


def _value(lo: float, hi: float) -> st.SearchStrategy:
    """A number in [lo, hi] or a [low, high] range inside it, at the extremes as often as not."""
    num = st.one_of(st.sampled_from([lo, hi]), st.floats(lo, hi, allow_nan=False))
    return st.one_of(num, st.tuples(num, num).map(sorted).filter(lambda p: p[0] < p[1]).map(list))


@st.composite
def _references(draw: st.DrawFn) -> dict[str, Any]:
    kind = draw(st.sampled_from(["line", "circle", "lemniscate", "waypoints"]))
    spec: dict[str, Any] = {"type": kind, "speed": draw(_value(paths.MIN_SPEED, _BIG))}
    if draw(st.booleans()):
        spec.update(heading="fixed", psi=draw(_value(-_BIG, _BIG)))
    if kind == "line":
        spec.update(start=[draw(_value(-_BIG, _BIG)), draw(_value(-_BIG, _BIG))], course=draw(_value(-_BIG, _BIG)))
    elif kind in ("circle", "lemniscate"):
        spec.update(centre=[draw(_value(-_BIG, _BIG)), draw(_value(-_BIG, _BIG))], phase=draw(_value(-_BIG, _BIG)))
        spec["radius" if kind == "circle" else "size"] = draw(_value(paths.MIN_SIZE, _BIG))
    else:
        sides = [
            draw(st.sampled_from([1.001 * paths.MIN_BOX, 1.0, 2 * _BIG])) for _ in range(2)
        ]  # 1.001: the sum rounds
        lows = [draw(st.sampled_from([-_BIG, -0.05, 0.0])) for _ in range(2)]
        spec.update(count=draw(st.integers(paths.K_MIN, paths.K_MAX)),
                    box=[[lo, min(lo + w, _BIG)] for lo, w in zip(lows, sides)], phase=draw(_value(-_BIG, _BIG)))  # fmt: skip
    return spec


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(reference=_references(), mode=st.sampled_from(["flipper", "wrench"]), seed=st.integers(0, 2**16))
def test_observations_and_rewards_stay_finite_for_every_valid_reference(reference: dict, mode: str, seed: int) -> None:
    env = gym.make("UBVMS-Track-v0", reference=reference, action_mode=mode, lookahead=[1, 400], disturbances=[])
    obs, _ = env.reset(seed=seed)
    assert np.all(np.isfinite(obs)), (reference, obs)
    rng = np.random.default_rng(seed)
    for _ in range(25):
        obs, reward, term, trunc, info = env.step(rng.uniform(-1e3, 1e3, env.action_space.shape).astype(np.float32))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward), (reference, obs, reward)
        assert np.all(np.isfinite(info["pose_error"]))
        if term or trunc:
            break
