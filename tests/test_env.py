"""UBVMS-Station-v0 and the scenario ids: API conformance, determinism, physics against solve_ivp, bad input."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from scipy.integrate import solve_ivp
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ubvms_gym  # registers the envs
from ubvms_gym.envs.registration import task_env_id
from ubvms_gym.envs.station import UBVMSStationEnv
from ubvms_gym.sim import Simulation, TaskConfig, scenarios
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, NOMINAL_PLANT

MODES = [("flipper", "fal"), ("flipper", "flapping"), ("wrench", "fal"), ("wrench", "flapping")]


@pytest.mark.parametrize("action_mode,thrust_model", MODES)
def test_gymnasium_and_sb3_env_checkers_pass(action_mode: str, thrust_model: str) -> None:
    env = gym.make("UBVMS-Station-v0", action_mode=action_mode, thrust_model=thrust_model)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(gym.make("UBVMS-Station-v0", action_mode=action_mode, thrust_model=thrust_model), warn=True)
    assert env.action_space.shape == ((16,) if action_mode == "flipper" else (3,))
    assert env.observation_space.shape == (15,)


def _rollout(env: gym.Env, seed: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out, rews = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        out.append(obs)
        rews.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rews)


def test_same_seed_gives_identical_rollouts_and_other_seed_differs() -> None:
    a = _rollout(gym.make("UBVMS-Station-v0"), 7, 100)
    b = _rollout(gym.make("UBVMS-Station-v0"), 7, 100)
    c = _rollout(gym.make("UBVMS-Station-v0"), 8, 100)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0][0], c[0][0])


def test_vector_env_matches_single_envs_step_by_step() -> None:
    n, seed = 4, 11
    kwargs = {"action_mode": "wrench", "plant_perturbation": 0.2}
    venv = gym.make_vec("UBVMS-Station-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    envs = [gym.make("UBVMS-Station-v0", **kwargs) for _ in range(n)]
    vobs, _ = venv.reset(seed=seed)
    sobs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])
    np.testing.assert_array_equal(vobs, sobs)
    rng = np.random.default_rng(0)
    for _ in range(60):
        act = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(act)
        for i, e in enumerate(envs):
            o, r, term, trunc, info = e.step(act[i])
            np.testing.assert_array_equal(vobs[i], o)
            assert vrew[i] == r and vterm[i] == term and vtrunc[i] == trunc
            np.testing.assert_array_equal(vinfo["wrench"][i], info["wrench"])
            np.testing.assert_array_equal(venv.unwrapped.sim.state[i], e.unwrapped.sim.state[0])


@pytest.mark.parametrize("build", ["step_batch_serial", "step_batch_prange"])
def test_vector_env_reads_float32_actions_in_place_and_steps_as_with_their_float64_values(build: str) -> None:
    """A C-contiguous float32 batch (the action space's dtype) goes to the kernel as it is, which
    widens each value; its float64 copy and a strided float32 view of it give the same steps, bit
    for bit, in the serial and the threaded build (300 envs: the threaded build runs 4 slices).
    Other float32 batches (strided, read-only, big-endian) are copied into the env's buffer."""
    n = 300
    venvs = [gym.make_vec("UBVMS-Track-v0", num_envs=n, vectorization_mode="vector_entry_point") for _ in range(3)]
    for venv in venvs:
        venv.unwrapped.sim._kernel = getattr(K, build)
        venv.reset(seed=5)
    read_only = np.zeros((n, 16), dtype=np.float32)
    read_only.flags.writeable = False
    env = venvs[0].unwrapped
    for other in (read_only, np.zeros((n, 16), dtype=">f4"), np.zeros((n, 32), dtype=np.float32)[:, ::2]):
        assert env._kernel_actions(other) is env._actions
    rng = np.random.default_rng(2)
    for k in range(25):
        wide = rng.uniform(-1.3, 1.3, (n, 32)).astype(np.float32)  # beyond [-1, 1] too: clipped alike
        act = np.ascontiguousarray(wide[:, ::2])
        inputs = (act, act.astype(np.float64), wide[:, ::2])
        assert env._kernel_actions(act) is act
        steps = [venv.step(a) for venv, a in zip(venvs, inputs)]
        for other in steps[1:]:
            for a, b in zip(steps[0][:4], other[:4]):
                np.testing.assert_array_equal(a, b, err_msg=f"step {k}")
            for key in steps[0][4]:
                np.testing.assert_array_equal(steps[0][4][key], other[4][key], err_msg=f"step {k}: {key}")


def test_vector_env_autoresets_next_step_after_truncation() -> None:
    venv = gym.make_vec("UBVMS-Station-v0", num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=5)
    venv.reset(seed=0)
    zeros = np.zeros((2, 16), dtype=np.float32)
    for _ in range(4):
        _, _, _, trunc, _ = venv.step(zeros)
        assert not trunc.any()
    _, _, _, trunc, info = venv.step(zeros)
    assert trunc.all() and np.allclose(info["time"], 0.25)
    _, rew, term, trunc, info = venv.step(zeros)  # the reset step
    assert np.all(rew == 0.0) and not term.any() and not trunc.any() and np.all(info["time"] == 0.0)


ALL_IDS = [ubvms_gym.ENV_ID, ubvms_gym.TRACK_ENV_ID, *ubvms_gym.SCENARIO_ENV_IDS.values()]


def _episode(env: gym.Env, seed: int, vector: bool = False) -> list[tuple]:
    """One whole episode under seeded random actions: (obs, reward, terminated, truncated) per step."""
    obs, _ = env.reset(seed=seed)
    space = env.single_action_space if vector else env.action_space
    space.seed(seed)
    out = [(obs[0] if vector else obs, 0.0, False, False)]
    while True:
        act = space.sample()
        step = env.step(np.stack([act, act]) if vector else act)
        o, r, term, trunc = (x[0] for x in step[:4]) if vector else step[:4]
        out.append((o, float(r), bool(term), bool(trunc)))
        if term or trunc:
            return out


def _assert_same_episode(a: list[tuple], b: list[tuple]) -> None:
    assert len(a) == len(b)
    for (oa, ra, ta, ua), (ob, rb, tb, ub) in zip(a, b):
        np.testing.assert_array_equal(oa, ob)
        assert (ra, ta, ua) == (rb, tb, ub)


def test_every_shipped_scenario_is_a_registered_id_with_its_duration_as_time_limit() -> None:
    assert sorted(ubvms_gym.SCENARIO_ENV_IDS) == scenarios.available() and len(scenarios.available()) == 39
    assert ubvms_gym.SCENARIO_ENV_IDS["paper_s1"] == "UBVMS-Station-paper_s1-v0"
    assert ubvms_gym.SCENARIO_ENV_IDS["track_test_circle_current"] == "UBVMS-Track-track_test_circle_current-v0"
    assert sum(scenarios.load(n).get("task") == "track" for n in scenarios.available()) == 12
    assert sum(scenarios.load(n).get("task") == "intervention" for n in scenarios.available()) == 12
    for name, env_id in ubvms_gym.SCENARIO_ENV_IDS.items():
        spec = gym.spec(env_id)
        duration = scenarios.load(name).get("duration")
        assert spec.max_episode_steps == (400 if duration is None else round(duration / 0.05)), name
        assert spec.kwargs == {"scenario": name}
        assert spec.vector_entry_point == gym.spec(task_env_id(name)).vector_entry_point
        assert spec.entry_point == gym.spec(task_env_id(name)).entry_point
    assert gym.spec("UBVMS-Station-paper_s1-v0").max_episode_steps == 240  # 12 s at 0.05 s


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_every_registered_id_passes_check_env_and_repeats_with_the_same_seed(env_id: str) -> None:
    gym_check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    a, b = _episode(gym.make(env_id), 3), _episode(gym.make(env_id), 3)
    _assert_same_episode(a, b)
    assert len(a) - 1 <= gym.spec(env_id).max_episode_steps


@pytest.mark.parametrize("name", sorted(ubvms_gym.SCENARIO_ENV_IDS))
def test_scenario_id_gives_the_same_episode_as_scenario_keyword_and_as_its_vector_env(name: str) -> None:
    env_id = ubvms_gym.SCENARIO_ENV_IDS[name]
    by_id = _episode(gym.make(env_id), 5)
    _assert_same_episode(by_id, _episode(gym.make(task_env_id(name), scenario=name), 5))
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.unwrapped.max_episode_steps == gym.spec(env_id).max_episode_steps
    _assert_same_episode(by_id, _episode(venv, 5, vector=True))


# An idle vehicle (zero wrench: no effort or rate cost, psi stays 0) in a 2 m/s current along x.
PUSHED_OUT = {
    "action_mode": "wrench",
    "disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": 2.0}],
    "initial_pose": [0, 0, 0],
}
# The largest cost per second at the default weights: 5 m capped position error, pi heading error,
# |tau_n|^2 <= 3 and |tau_n - tau_n_prev|^2 <= 12 (each of 3 axes within [-1, 1]).
C_MAX = 1.0 * 25 + 0.5 * math.pi**2 + 0.01 * 3 + 0.1 * 12


@pytest.mark.parametrize("limit", [60, 400, 1000, None])
def test_early_termination_is_charged_for_exactly_the_steps_left_under_the_time_limit(limit: int | None) -> None:
    """A 2 m/s current pushes the idle vehicle past 5 m at step k = 51; that step's reward is
    -dt (25 + c_max (N - k)), with N the TimeLimit (400 without one: ``max_episode_steps=-1``);
    the position cost of that step is the capped 25 m^2."""
    env = gym.make(ubvms_gym.ENV_ID, max_episode_steps=-1 if limit is None else limit, **PUSHED_OUT)
    n = 400 if limit is None else limit
    for _ in range(2):  # a second episode of the same env is priced alike
        env.reset(seed=0)
        k = 0
        while True:
            _, r, term, trunc, _ = env.step(np.zeros(3, dtype=np.float32))
            k += 1
            if term or trunc:
                break
        assert term and not trunc and k == 51
        assert r == pytest.approx(-0.05 * (25 + C_MAX * (n - k)), rel=1e-12)


def test_a_hand_wrapped_time_limit_and_a_shorter_duration_set_the_price_too() -> None:
    cases = [
        (gym.wrappers.TimeLimit(UBVMSStationEnv(**PUSHED_OUT), max_episode_steps=90), 90),
        (gym.make(ubvms_gym.ENV_ID, max_episode_steps=300, duration=4.0, **PUSHED_OUT), 80),  # 4 s = 80 steps
        (gym.make(ubvms_gym.ENV_ID, max_episode_steps=70, duration=4.0, **PUSHED_OUT), 70),
    ]
    for env, n in cases:
        env.reset(seed=1)
        rewards = [env.step(np.zeros(3, dtype=np.float32))[1] for _ in range(51)]
        assert rewards[-1] == pytest.approx(-0.05 * (25 + C_MAX * (n - 51)), rel=1e-12), n


def _sim(action_mode: str = "flipper", thrust_model: str = "fal", **task: object) -> Simulation:
    cfg = TaskConfig.build(action_mode=action_mode, thrust_model=thrust_model, **task)
    sim = Simulation(cfg, 1, max_steps=None, horizon=400, parallel=False)
    sim.rng[0] = 1
    sim.reset()
    return sim


def test_vehicle_at_rest_without_input_or_disturbance_stays_at_rest() -> None:
    sim = _sim("wrench", disturbances=[], initial_pose=[0.3, -0.2, 0.4], target_pose=[0.3, -0.2, 0.4])
    for _ in range(100):
        sim.step(np.zeros((1, 3)))
    np.testing.assert_array_equal(sim.state[0, :6], [0.3, -0.2, 0.4, 0.0, 0.0, 0.0])
    assert sim.rew[0] == 0.0


def test_constant_current_drifts_vehicle_at_exactly_the_current() -> None:
    c = {"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.25, "direction": 2.0}
    sim = _sim("wrench", disturbances=[c], initial_pose=[0.0, 0.0, 0.0])
    steps = 40
    for _ in range(steps):
        sim.step(np.zeros((1, 3)))
    t = steps * 0.05
    np.testing.assert_allclose(
        sim.state[0, :2], [0.25 * t * math.cos(2.0), 0.25 * t * math.sin(2.0)], rtol=0, atol=1e-13
    )
    np.testing.assert_array_equal(sim.state[0, 3:6], 0.0)  # the body does not move through the water
    np.testing.assert_allclose(sim.info_d[0, :2], [0.25 * math.cos(2.0), 0.25 * math.sin(2.0)], atol=1e-15)


def test_allocation_round_trip_inside_capacity() -> None:
    b = NOMINAL_FLIPPERS.allocation_matrix()
    b_pinv = np.linalg.pinv(b)
    rng = np.random.default_rng(3)
    for _ in range(50):
        tau = rng.uniform(-0.2, 0.2, 3) * NOMINAL_FLIPPERS.wrench_capacity()
        np.testing.assert_allclose(b @ (b_pinv @ tau), tau, atol=1e-12)
    np.testing.assert_allclose(
        NOMINAL_FLIPPERS.wrench_capacity(), [40 / math.sqrt(2), 40 / math.sqrt(2), 40 * 0.5 / math.sqrt(2)]
    )


@pytest.mark.parametrize("action_mode", ["flipper", "wrench"])
def test_wrench_action_is_realised_exactly_by_the_fal_flippers(action_mode: str) -> None:
    tau_n = np.array([0.3, -0.2, 0.25])
    sim = _sim("wrench", disturbances=[])
    sim.step(tau_n[None, :])
    np.testing.assert_allclose(sim.info_tau[0], tau_n * NOMINAL_FLIPPERS.wrench_capacity(), rtol=1e-12)


def _fal_thrust(sigma: float) -> float:
    fl = NOMINAL_FLIPPERS
    if abs(sigma) > fl.delta:
        g = math.copysign(abs(sigma) ** fl.alpha, sigma)
    else:
        g = sigma / fl.delta ** (1 - fl.alpha)
    return float(np.clip(fl.k_f * g, -fl.f_max, fl.f_max))


@pytest.mark.parametrize("substeps,tol", [(5, 1e-5), (20, 5e-7)])
def test_kernel_matches_solve_ivp_on_disturbed_actuated_trajectory(substeps: int, tol: float) -> None:
    """Flapping fal flippers, a sinusoidal current and a matched wrench, against a tight solve_ivp.

    fal's slope jumps at |sigma| = delta, which costs RK4 its fourth order at each crossing: the
    error after 3 s is ~6e-6 at the default 5 substeps and falls with finer substeps.
    """
    dist = [
        {"channel": "kinematic", "type": "sinusoid", "axis": "x", "amplitude": 0.2, "frequency": 0.3, "phase": 0.5},
        {"channel": "kinematic", "type": "constant", "axis": "psi", "magnitude": 0.05},
        {"channel": "matched", "type": "constant", "axis": "v", "magnitude": 3.0},
    ]
    sim = _sim("flipper", "fal", disturbances=dist, initial_pose=[0.1, -0.2, 0.3], substeps=substeps)
    a = np.array([[0.4, 0.5, 0.0, 0.6, -0.2, 0.1, 0.5, -0.3, 0.9, -0.4, -0.5, 0.2, 0.0, 0.3, 0.2, 0.7]])
    amp = NOMINAL_FLIPPERS.amp_max * 0.5 * (a[0, 0::4] + 1)
    freq = NOMINAL_FLIPPERS.freq_max * 0.5 * (a[0, 1::4] + 1)
    phi = math.pi * a[0, 2::4]
    bias = NOMINAL_FLIPPERS.bias_max * a[0, 3::4]
    b = NOMINAL_FLIPPERS.allocation_matrix()
    p = NOMINAL_PLANT

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        x, y, psi, u, v, r = s
        f = np.array([_fal_thrust(amp[i] * math.sin(2 * math.pi * freq[i] * t + phi[i]) + bias[i]) for i in range(4)])
        tu, tv, tr = b @ f + np.array([0.0, 3.0, 0.0])
        du = (p.m2 * v * r - p.d1 * u + tu) / p.m1
        dv = (-p.m1 * u * r - p.d2 * v + tv) / p.m2
        dr = ((p.m1 - p.m2) * u * v - p.d6 * r + tr) / p.m6
        dx = u * math.cos(psi) - v * math.sin(psi) + 0.2 * math.sin(2 * math.pi * 0.3 * t + 0.5)
        dy = u * math.sin(psi) + v * math.cos(psi)
        return np.array([dx, dy, r + 0.05, du, dv, dr])

    steps = 60
    for _ in range(steps):
        sim.step(a)
    ref = solve_ivp(rhs, (0.0, steps * 0.05), [0.1, -0.2, 0.3, 0, 0, 0], rtol=1e-11, atol=1e-12, max_step=0.002)
    x_ref = ref.y[:, -1]
    x_ref[2] = math.remainder(x_ref[2], 2 * math.pi)
    assert np.abs(sim.state[0, :6] - x_ref).max() < tol
    assert np.abs(x_ref[3:]).max() > 0.05  # the trajectory really is actuated


def test_flapping_model_mean_thrust_matches_its_inversion() -> None:
    """Wrench through the flapping model: cycle-mean thrust equals the requested wrench."""
    tau_n = np.array([0.4, 0.1, -0.2])
    sim = _sim("wrench", "flapping", disturbances=[], substeps=10)
    forces = []
    for _ in range(20):  # 1 s = 2 flapping periods at 2 Hz
        sim.step(tau_n[None, :])
        forces.append(sim.info_tau[0].copy())
    np.testing.assert_allclose(
        np.mean(forces, axis=0), tau_n * NOMINAL_FLIPPERS.wrench_capacity(), rtol=1e-6, atol=1e-9
    )


def test_diverging_plant_is_flagged_terminated_and_finite() -> None:
    env = gym.make("UBVMS-Station-v0", action_mode="wrench", plant={"m1": 1e-4, "m2": 1e-4}, disturbances=[])
    env.reset(seed=0)
    obs, rew, term, trunc, info = env.step(np.ones(3, dtype=np.float32))
    assert term and info["diverged"]
    assert np.isfinite(obs).all() and math.isfinite(rew) and rew < -100


def test_leaving_the_bound_terminates_with_the_remaining_episode_priced() -> None:
    current = {"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": 2.0}
    env = gym.make("UBVMS-Station-v0", action_mode="wrench", disturbances=[current], initial_pose=[0, 0, 0])
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
        total, steps = total + r, steps + 1
        if term or trunc:
            break
    assert term and not info["diverged"] and steps == 51  # 5 m at 2 m/s: 2.55 s
    assert total < -(25 + 0.5 * math.pi**2) * 0.05 * (400 - 51)


def test_scenario_paper_s1_ends_after_12_s_and_applies_the_step_current() -> None:
    env = gym.make("UBVMS-Station-v0", scenario="paper_s1", action_mode="wrench")
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs[:9], [0, 0, 0, 0, 0, 0, 1, 0, 0])
    times, d = [], []
    while True:
        _, _, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
        times.append(info["time"])
        d.append(info["disturbance"][0])
        if term or trunc:
            break
    assert trunc and math.isclose(times[-1], 12.0)
    d = np.array(d)
    t = np.array(times)
    assert np.all(d[(t >= 4.5) & (t < 8.5 - 1e-9)] == 0.5) and np.all(d[(t < 4.5) | (t >= 8.5)] == 0.0)


def test_default_task_has_a_random_current_and_empty_list_means_none() -> None:
    speeds = []
    for seed in range(20):
        _, info = gym.make("UBVMS-Station-v0").reset(seed=seed)
        speeds.append(np.hypot(*info["disturbance"][:2]))
    assert 0.0 < max(speeds) < 0.4 and np.std(speeds) > 0.01
    _, info = gym.make("UBVMS-Station-v0", disturbances=[]).reset(seed=0)
    assert np.all(info["disturbance"] == 0.0)


def test_range_fields_are_drawn_per_episode_within_bounds() -> None:
    spec = {"channel": "kinematic", "type": "constant", "axis": "y", "magnitude": [0.1, 0.2]}
    env = gym.make("UBVMS-Station-v0", disturbances=[spec])
    values = {round(float(env.reset(seed=s)[1]["disturbance"][1]), 12) for s in range(10)}
    assert len(values) == 10 and all(0.1 <= v <= 0.2 for v in values)


def test_observation_noise_changes_observations_but_not_the_state() -> None:
    noise = {"channel": "observation", "type": "white_noise", "axis": "x", "sigma": 0.1}
    env = gym.make("UBVMS-Station-v0", disturbances=[noise], initial_pose=[0, 0, 0])
    obs, _ = env.reset(seed=1)
    assert obs[0] != 0.0 and env.unwrapped.sim.state[0, 0] == 0.0


def test_plant_perturbation_scales_masses_and_damping_within_bounds() -> None:
    env = gym.make("UBVMS-Station-v0", plant_perturbation=0.25)
    env.reset(seed=0)
    true = env.unwrapped.sim.true_plant()
    for name in ("m1", "m2", "m6", "d1", "d2", "d6"):
        ratio = getattr(true, name) / getattr(NOMINAL_PLANT, name)
        assert 0.75 <= ratio <= 1.25 and ratio != 1.0


def test_non_finite_action_raises_value_error() -> None:
    env = gym.make("UBVMS-Station-v0", action_mode="wrench")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite action"):
        env.step(np.array([np.nan, 0.0, 0.0], dtype=np.float32))


def test_wrong_shaped_actions_raise_value_error_naming_the_shape() -> None:
    env = gym.make("UBVMS-Station-v0", action_mode="wrench")
    env.reset(seed=0)
    for bad in (0.5, [0.1], np.zeros(16)):
        with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
            env.unwrapped.step(bad)
    venv = gym.make_vec("UBVMS-Station-v0", num_envs=2, vectorization_mode="vector_entry_point", action_mode="wrench")
    venv.reset(seed=(1, 2))
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 3\)"):
        venv.step(np.zeros(3))
    with pytest.raises(ValueError, match="seed must be an int"):
        venv.reset(seed="one")


def test_out_of_range_actions_are_clipped() -> None:
    a = _sim("wrench", disturbances=[])
    b = _sim("wrench", disturbances=[])
    a.step(np.array([[5.0, -7.0, 3.0]]))
    b.step(np.array([[1.0, -1.0, 1.0]]))
    np.testing.assert_array_equal(a.state, b.state)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"action_mode": "torque"}, "action_mode 'torque'.*valid"),
        ({"thrust_model": "jet"}, "thrust_model 'jet'.*valid"),
        ({"plant": {"m1": -3.0}}, "'m1' must be > 0"),
        ({"plant": {"mass": 3.0}}, r"unknown plant parameter\(s\) \['mass'\]"),
        ({"plant_perturbation": 1.5}, "plant_perturbation"),
        ({"initial_pose": [0, 0]}, "initial_pose"),
        ({"target_pose": [0, [1, 0], 0]}, r"target_pose\[1\] \(y\) range needs low <= high"),
        ({"scenario": "nope"}, "unknown scenario 'nope'; valid"),
        ({"disturbances": [{"channel": "current", "type": "constant", "axis": "x"}]}, "unknown channel 'current'"),
        ({"disturbances": [{"channel": "kinematic", "type": "gust", "axis": "x"}]}, "unknown type 'gust'"),
        (
            {"disturbances": [{"channel": "kinematic", "type": "constant", "axis": "u", "magnitude": 1}]},
            "unknown axis 'u'",
        ),
        (
            {"disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": 1, "decay": 2}]},
            r"unknown key\(s\) \['decay'\]",
        ),
        (
            {"disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x"}]},
            "missing required field 'magnitude'",
        ),
        (
            {"disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": "big"}]},
            "magnitude must be a number",
        ),
        (
            {
                "disturbances": [
                    {"channel": "kinematic", "type": "sinusoid", "axis": "x", "amplitude": 1, "frequency": -1}
                ]
            },
            "frequency must be >= 0",
        ),
        (
            {"disturbances": [{"channel": "kinematic", "type": "gauss_markov", "axis": "xy", "sigma": 1, "tau": 5}]},
            "missing required field 'direction'",
        ),
        ({"disturbances": {"channel": "kinematic"}}, "must be a list"),
        ({"reward_weights": {"speed": 1.0}}, "unknown reward weight 'speed'"),
        ({"substeps": 1}, "does not resolve the flapping"),
    ],
)
def test_invalid_configuration_raises_value_error_naming_it(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("UBVMS-Station-v0", **kwargs)


def test_sb3_vec_env_adapter_resets_in_the_same_step() -> None:
    from ubvms_gym.envs.sb3 import SB3VecEnv

    venv = SB3VecEnv(num_envs=3, max_episode_steps=4, action_mode="wrench")
    venv.seed(5)
    obs = venv.reset()
    ref = np.stack([gym.make("UBVMS-Station-v0", action_mode="wrench").reset(seed=5 + i)[0] for i in range(3)])
    np.testing.assert_array_equal(obs, ref)
    for _ in range(4):
        obs, rew, done, infos = venv.step(np.zeros((3, 3), dtype=np.float32))
    assert done.all() and all(info["TimeLimit.truncated"] for info in infos)
    assert all("terminal_observation" in info for info in infos)
    assert np.all(venv.sim.state[:, 10] == 0.0)  # already reset


def test_the_serial_builds_entry_point_gives_the_dispatchers_results_and_still_flags_bad_actions() -> None:
    from ubvms_gym.sim import Simulation, TaskConfig
    from ubvms_gym.sim import kernel as K

    cfg = TaskConfig.build(plant_perturbation=0.2)
    sims = [Simulation(cfg, 1, None, 400, False) for _ in range(2)]
    calls = []
    # The second always goes through numba's dispatcher (a wrapper is not the serial build itself).
    sims[1]._kernel = lambda *args: calls.append(1) or K.step_batch_serial(*args)
    for sim in sims:
        sim.rng[:] = 99
        sim.reset()
    actions = np.random.default_rng(3).uniform(-1, 1, (50, 1, 16))
    fast = np.zeros((1, 16))  # reused every step, as the env's own actions array is
    for a in actions:
        fast[:] = a
        sims[0].step(fast)
        sims[1].step(a.copy())
    assert sims[0]._entry is not None and sims[0]._fast_actions is fast  # the entry point was taken
    assert len(calls) == 51 and sims[1]._entry is None  # the reset and every step: the dispatcher
    for name in ("state", "obs", "rew", "info_tau", "cmd", "plant"):
        np.testing.assert_array_equal(getattr(sims[0], name), getattr(sims[1], name))
    fast[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite action"):
        sims[0].step(fast)  # through the entry point, a bad action is still flagged and refused
