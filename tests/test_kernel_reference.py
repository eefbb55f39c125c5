"""The compiled step kernel against a plain NumPy reference of the same equations (SPEC sections 1-4).

The reference below lives only here: direct ``np.sin``/``np.cos`` at every RK4 stage (the kernel
advances the flapping phases by angle addition and uses its own branch-free sine), the two thrust
models written from their formulas, the disturbance types evaluated at the stage times, the action
scaling and, for wrench actions, the allocation ``F = B^+ tau`` and the inverse thrust model. The
kernel must agree with it to 1e-12 on positions and velocities over a few control steps, for both
action modes, both thrust models, constant / sinusoid / step / impulse kinematic and matched
disturbances, perturbed plants and quadratic damping, and for its serial, threaded and ``prange``
builds alike (which must agree with each other exactly).
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ubvms_gym  # noqa: F401  (registers the env)
from ubvms_gym.sim import Simulation, TaskConfig
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.params import NOMINAL_FLIPPERS

TOL = 1e-12
DATA = Path(__file__).with_name("data")
N_ENVS = 37  # more than one lane block, and not a multiple of the vector width
MODES = [("flipper", "fal"), ("flipper", "flapping"), ("wrench", "fal"), ("wrench", "flapping")]

DISTURBANCE_SETS: dict[str, list[dict[str, Any]]] = {
    "none": [],
    "constant": [
        {"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": [0.05, 0.3], "direction": [-3.0, 3.0]},
        {"channel": "kinematic", "type": "constant", "axis": "psi", "magnitude": 0.04},
        {"channel": "matched", "type": "constant", "axis": "uv", "magnitude": [-4.0, 4.0], "direction": [-3.0, 3.0]},
        {"channel": "matched", "type": "constant", "axis": "r", "magnitude": -0.7},
    ],
    "sinusoid": [
        {"channel": "kinematic", "type": "sinusoid", "axis": "x", "amplitude": [0.1, 0.4], "frequency": [0.2, 3.0],
         "phase": [-3.0, 3.0]},
        {"channel": "kinematic", "type": "sinusoid", "axis": "xy", "amplitude": 0.2, "frequency": 7.0,
         "direction": [-3.0, 3.0]},
        {"channel": "matched", "type": "sinusoid", "axis": "v", "amplitude": [1.0, 5.0], "frequency": [0.5, 4.0]},
        {"channel": "matched", "type": "sinusoid", "axis": "r", "amplitude": 0.8, "frequency": 1.3, "phase": 1.0},
    ],
    # Step and impulse edges fall inside the run's control steps (and between its RK4 stages).
    "step": [
        {"channel": "kinematic", "type": "step", "axis": "y", "magnitude": [-0.3, 0.3], "start": [0.0, 0.15],
         "duration": [0.01, 0.1]},
        {"channel": "kinematic", "type": "step", "axis": "psi", "magnitude": 0.1, "start": 0.07},
        {"channel": "matched", "type": "step", "axis": "u", "magnitude": [-6.0, 6.0], "start": [0.0, 0.2]},
        {"channel": "matched", "type": "impulse", "axis": "uv", "magnitude": 0.3, "start": [0.0, 0.2],
         "duration": [0.004, 0.03], "direction": [-3.0, 3.0]},
        {"channel": "kinematic", "type": "impulse", "axis": "x", "magnitude": 0.01, "start": [0.0, 0.2],
         "duration": 0.02},
    ],
}  # fmt: skip


# ----------------------------------------------------------------------------------------------
# The reference (NumPy, one vector entry per env).


def _fal(e: np.ndarray, alpha: float, delta: float) -> np.ndarray:
    """Han's fal: |e|^alpha sign(e) beyond delta, e / delta^(1 - alpha) inside."""
    return np.where(np.abs(e) > delta, np.sign(e) * np.abs(e) ** alpha, e / delta ** (1.0 - alpha))


def _fal_inverse(y: np.ndarray, alpha: float, delta: float) -> np.ndarray:
    return np.where(np.abs(y) > delta**alpha, np.sign(y) * np.abs(y) ** (1.0 / alpha), y * delta ** (1.0 - alpha))


def ref_flipper_params(actions: np.ndarray, mode: str, model: str) -> np.ndarray:
    """Actions (n, 16) or (n, 3) to physical flipper parameters (n, 4, [A, f, phi, theta])."""
    fl = NOMINAL_FLIPPERS
    a = np.clip(actions, -1.0, 1.0)
    n = a.shape[0]
    out = np.zeros((n, 4, 4))
    if mode == "flipper":
        a = a.reshape(n, 4, 4)
        out[..., 0] = fl.amp_max * 0.5 * (a[..., 0] + 1.0)
        out[..., 1] = fl.freq_max * 0.5 * (a[..., 1] + 1.0)
        out[..., 2] = math.pi * a[..., 2]
        out[..., 3] = fl.bias_max * a[..., 3]
        return out
    tau = a * fl.wrench_capacity()
    forces = tau @ np.linalg.pinv(fl.allocation_matrix()).T  # F = B^+ tau, (n, 4)
    peak = np.abs(forces).max(axis=1, keepdims=True)
    forces = np.where(peak > fl.f_max, forces * fl.f_max / np.maximum(peak, 1e-300), forces)
    forces = np.clip(forces, -fl.f_max, fl.f_max)
    if model == "fal":
        out[..., 3] = np.clip(_fal_inverse(forces / fl.k_f, fl.alpha, fl.delta), -fl.bias_max, fl.bias_max)
    else:
        out[..., 0] = fl.amp_max * np.sqrt(np.abs(forces) / fl.f_max)
        out[..., 1] = fl.freq_max
        out[..., 2] = 0.25 * math.pi * np.arange(4)
        out[..., 3] = np.where(forces >= 0.0, fl.bias_max, -fl.bias_max)
    return out


def ref_thrust(model: str, params: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Thrust (n, 4), N, at flapping angle ``angle = Phi + phi`` (n, 4), straight from the formulas."""
    fl = NOMINAL_FLIPPERS
    amp, freq, bias = params[..., 0], params[..., 1], params[..., 3]
    if model == "fal":
        sigma = amp * np.sin(angle) + bias
        return np.clip(fl.k_f * _fal(sigma, fl.alpha, fl.delta), -fl.f_max, fl.f_max)
    rate = (2.0 * math.pi * freq * amp * np.cos(angle)) / (2.0 * math.pi * fl.freq_max * fl.amp_max)
    f = 2.0 * fl.f_max * rate**2 * np.sin(bias) / math.sin(fl.bias_max)
    return np.clip(f, -2.0 * fl.f_max, 2.0 * fl.f_max)


def ref_disturbances(t: np.ndarray, specs: list[dict[str, Any]], dval: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kinematic d (n, 3; earth) and matched wrench (n, 3; body) at times t (n,), deterministic types."""
    n = t.shape[0]
    kin = np.zeros((n, 3))
    mat = np.zeros((n, 3))
    for k, spec in enumerate(specs):
        v0, v1, v2, direction = dval[:, k, 0], dval[:, k, 1], dval[:, k, 2], dval[:, k, 3]
        typ = spec["type"]
        if typ == "constant":
            val = v0
        elif typ == "step":
            val = np.where((t >= v1) & (t < v1 + v2), v0, 0.0)
        elif typ == "sinusoid":
            val = v0 * np.sin(2.0 * math.pi * v1 * t + v2)
        elif typ == "impulse":
            val = np.where((t >= v1) & (t < v1 + v2), v0 / v2, 0.0)
        else:
            raise AssertionError(f"the reference covers deterministic types only, not {typ!r}")
        if spec["channel"] == "observation":
            continue
        target = kin if spec["channel"] == "kinematic" else mat
        axis = spec["axis"]
        if axis in ("xy", "uv"):
            target[:, 0] += val * np.cos(direction)
            target[:, 1] += val * np.sin(direction)
        else:
            target[:, {"x": 0, "y": 1, "psi": 2, "u": 0, "v": 1, "r": 2}[axis]] += val
    return kin, mat


def ref_step(
    before: dict[str, np.ndarray], actions: np.ndarray, config: TaskConfig, specs: list[dict[str, Any]] | None = None
) -> dict[str, np.ndarray]:
    """One control step of every env from the kernel arrays ``before`` (copies taken before it)."""
    fl = NOMINAL_FLIPPERS
    b = fl.allocation_matrix()
    specs = list(config.disturbances) if specs is None else specs
    dt = config.control_period
    nsub = config.substeps
    h = dt / nsub
    params = ref_flipper_params(actions, config.action_mode, config.thrust_model)
    state = before["state"]
    plant = before["plant"]
    m1, m2, m6, d1, d2, d6, q1, q2, q6 = plant.T
    angle0 = state[:, K.S_PHASE : K.S_PHASE + 4] + params[..., 2]
    omega = 2.0 * math.pi * params[..., 1]

    def wrench(tau_in_step: float, t_abs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = ref_thrust(config.thrust_model, params, angle0 + omega * tau_in_step)
        kin, mat = ref_disturbances(t_abs, specs, before["dval"])
        return f @ b.T + mat, kin, f

    def deriv(s: np.ndarray, tau: np.ndarray, kin: np.ndarray) -> np.ndarray:
        x, y, psi, u, v, r = s.T
        du = (m2 * v * r - (d1 + q1 * np.abs(u)) * u + tau[:, 0]) / m1
        dv = (-m1 * u * r - (d2 + q2 * np.abs(v)) * v + tau[:, 1]) / m2
        dr = ((m1 - m2) * u * v - (d6 + q6 * np.abs(r)) * r + tau[:, 2]) / m6
        dx = np.cos(psi) * u - np.sin(psi) * v + kin[:, 0]
        dy = np.sin(psi) * u + np.cos(psi) * v + kin[:, 1]
        return np.stack([dx, dy, r + kin[:, 2], du, dv, dr], axis=1)

    s = state[:, :6].copy()
    t = state[:, K.S_T].copy()  # the substeps' clock, advanced by h as the kernel's is
    f_mean = np.zeros((state.shape[0], 4))
    for k in range(nsub):
        tau0, kin0, f0 = wrench(k * h, t)
        taum, kinm, fm = wrench(k * h + 0.5 * h, t + 0.5 * h)
        tau1, kin1, f1 = wrench(k * h + h, t + h)
        k1 = deriv(s, tau0, kin0)
        k2 = deriv(s + 0.5 * h * k1, taum, kinm)
        k3 = deriv(s + 0.5 * h * k2, taum, kinm)
        k4 = deriv(s + h * k3, tau1, kin1)
        s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        f_mean += (f0 + 4.0 * fm + f1) / (6.0 * nsub)  # Simpson's rule over the substep
        t = t + h
    s[:, 2] = np.remainder(s[:, 2] + math.pi, 2.0 * math.pi) - math.pi  # psi wrapped
    s[:, 2] = np.where(s[:, 2] == -math.pi, math.pi, s[:, 2])
    phases = np.remainder(state[:, K.S_PHASE : K.S_PHASE + 4] + omega * dt, 2.0 * math.pi)
    tau_mean = f_mean @ b.T
    tau_n = tau_mean / fl.wrench_capacity()
    w = config.reward_weights
    err = before["target"][:, :2] - s[:, :2]
    e_psi = np.remainder(before["target"][:, 2] - s[:, 2] + math.pi, 2.0 * math.pi) - math.pi
    cost = (
        w["pos"] * np.minimum((err**2).sum(axis=1), 25.0)
        + w["psi"] * e_psi**2
        + w["effort"] * (tau_n**2).sum(axis=1)
        + w["rate"] * ((tau_n - state[:, K.S_PREV : K.S_PREV + 3]) ** 2).sum(axis=1)
    )
    return {
        "eta_nu": s,
        "phases": phases,
        "f_mean": f_mean,
        "tau_mean": tau_mean,
        "reward": -cost * dt,
        "params": params,
    }


# ----------------------------------------------------------------------------------------------
# Helpers.


def _snapshot(sim: Simulation) -> dict[str, np.ndarray]:
    return {name: getattr(sim, name).copy() for name in ("state", "plant", "dval", "target", "cmd")}


def _make_sim(
    action_mode: str, thrust_model: str, disturbances: list[dict[str, Any]], seed: int, **kw: Any
) -> Simulation:
    config = TaskConfig.build(
        action_mode=action_mode,
        thrust_model=thrust_model,
        disturbances=disturbances,
        initial_pose=[[-0.5, 0.5], [-0.5, 0.5], [-3.1, 3.1]],
        target_pose=[[-0.3, 0.3], [-0.3, 0.3], [-1.0, 1.0]],
        **kw,
    )
    sim = Simulation(config, N_ENVS, max_steps=None, horizon=400, parallel=False)
    sim.rng[:] = np.random.default_rng(seed).integers(0, 2**63, N_ENVS, dtype=np.uint64)
    sim.reset()
    return sim


def _random_actions(rng: np.random.Generator, sim: Simulation) -> np.ndarray:
    # Beyond [-1, 1] on purpose: the kernel clips, and so does the reference.
    return rng.uniform(-1.2, 1.2, (sim.n, sim.config.action_dim))


def _assert_step_matches(sim: Simulation, before: dict[str, np.ndarray], actions: np.ndarray) -> None:
    ref = ref_step(before, actions, sim.config)
    ok = ~sim.term
    assert ok.all(), "no env should end in these short runs"
    np.testing.assert_allclose(sim.cmd.reshape(-1, 4, 4), ref["params"], rtol=0, atol=1e-14)
    np.testing.assert_allclose(sim.state[:, :6], ref["eta_nu"], rtol=0, atol=TOL)
    np.testing.assert_allclose(sim.state[:, K.S_PHASE : K.S_PHASE + 4], ref["phases"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.info_f, ref["f_mean"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(sim.info_tau, ref["tau_mean"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(sim.rew, ref["reward"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.state[:, K.S_T], before["state"][:, K.S_T] + sim.config.control_period, atol=1e-12)
    kin, _ = ref_disturbances(sim.state[:, K.S_T], list(sim.config.disturbances), before["dval"])
    np.testing.assert_allclose(sim.info_d, kin, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------------------------
# Tests.


@pytest.mark.parametrize("disturbances", sorted(DISTURBANCE_SETS))
@pytest.mark.parametrize("action_mode,thrust_model", MODES)
def test_kernel_matches_numpy_reference(action_mode: str, thrust_model: str, disturbances: str) -> None:
    sim = _make_sim(action_mode, thrust_model, DISTURBANCE_SETS[disturbances], seed=3, plant_perturbation=0.3)
    rng = np.random.default_rng(11)
    for _ in range(5):
        before = _snapshot(sim)
        actions = _random_actions(rng, sim)
        sim.step(actions)
        _assert_step_matches(sim, before, actions)
    assert np.abs(sim.state[:, 3:6]).max() > 1e-3  # the vehicles really move


@pytest.mark.parametrize("thrust_model", ["fal", "flapping"])
def test_kernel_matches_reference_with_quadratic_damping_and_fine_substeps(thrust_model: str) -> None:
    sim = _make_sim(
        "flipper", thrust_model, DISTURBANCE_SETS["sinusoid"], seed=5, plant={"dq1": 60.0, "dq2": 120.0, "dq6": 6.0},
        substeps=9,
    )  # fmt: skip
    rng = np.random.default_rng(2)
    for _ in range(4):
        before = _snapshot(sim)
        actions = _random_actions(rng, sim)
        sim.step(actions)
        _assert_step_matches(sim, before, actions)


def test_kernel_matches_reference_when_spinning_fast() -> None:
    """Large yaw rates: big RK4 stage offsets of psi exercise the kernel's sine over several turns."""
    sim = _make_sim(
        "flipper", "fal", [{"channel": "kinematic", "type": "constant", "axis": "psi", "magnitude": 15.0}], seed=9
    )
    sim.state[:, 5] = np.linspace(-4.0, 4.0, sim.n)
    rng = np.random.default_rng(4)
    for _ in range(3):
        before = _snapshot(sim)
        actions = _random_actions(rng, sim)
        sim.step(actions)
        _assert_step_matches(sim, before, actions)


def test_observation_and_resets_follow_the_state() -> None:
    offset = [{"channel": "observation", "type": "constant", "axis": "y", "magnitude": 0.25}]
    sim = _make_sim("flipper", "fal", DISTURBANCE_SETS["constant"] + offset, seed=1)
    rng = np.random.default_rng(0)
    for step in range(4):
        mask = np.zeros(sim.n, dtype=np.bool_)
        mask[step::5] = True  # some envs reset mid-run, inside the lane blocks
        before = _snapshot(sim)
        actions = _random_actions(rng, sim)
        sim.step(actions, mask)
        stepped = ~mask
        ref = ref_step(before, actions, sim.config)
        np.testing.assert_allclose(sim.state[stepped, :6], ref["eta_nu"][stepped], rtol=0, atol=TOL)
        assert np.all(sim.state[mask, 3:] == 0.0) and np.all(sim.rew[mask] == 0.0)
        measured = sim.state[:, :6].copy()
        measured[:, 1] += 0.25
        np.testing.assert_allclose(sim.obs[:, :6], measured, rtol=1e-6, atol=1e-6)
        c, s = np.cos(measured[:, 2]), np.sin(measured[:, 2])
        ex, ey = sim.target[:, 0] - measured[:, 0], sim.target[:, 1] - measured[:, 1]
        np.testing.assert_allclose(sim.obs[:, 9], c * ex + s * ey, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(sim.obs[:, 10], -s * ex + c * ey, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("action_mode,thrust_model", MODES)
def test_serial_adaptive_and_prange_builds_agree_exactly(action_mode: str, thrust_model: str) -> None:
    n = 700  # several threaded chunks
    config = TaskConfig.build(action_mode=action_mode, thrust_model=thrust_model, disturbances=DISTURBANCE_SETS["step"])
    sims = []
    for kernel in (K.step_batch_serial, K.step_batch_parallel, K.step_batch_prange):
        sim = Simulation(config, n, max_steps=6, horizon=6, parallel=False)
        sim._kernel = kernel
        sim.rng[:] = np.arange(n, dtype=np.uint64) * 7919
        sim.reset()
        sims.append(sim)
    rng = np.random.default_rng(8)
    for _ in range(24):  # the adaptive build runs both of its builds in that many calls
        actions = rng.uniform(-1, 1, (n, config.action_dim))
        done = sims[0].term | sims[0].trunc
        for sim in sims:
            sim.step(actions, done)
    for sim in sims[1:]:
        for name in ("state", "obs", "rew", "term", "trunc", "info_tau", "info_f", "info_d", "dstate", "rng"):
            np.testing.assert_array_equal(getattr(sim, name), getattr(sims[0], name), err_msg=name)


def test_vector_env_matches_reference() -> None:
    """Through ``gym.make_vec`` with the threaded kernel."""
    dist = DISTURBANCE_SETS["sinusoid"]
    env = gym.make_vec(
        "UBVMS-Station-v0", num_envs=300, vectorization_mode="vector_entry_point", disturbances=dist, threads=True
    )
    env.reset(seed=4)
    sim = env.unwrapped.sim
    assert sim._kernel is K.step_batch_parallel
    rng = np.random.default_rng(6)
    for _ in range(3):
        before = _snapshot(sim)
        actions = rng.uniform(-1, 1, (300, 16)).astype(np.float32)
        env.step(actions)
        _assert_step_matches(sim, before, actions.astype(np.float64))
    env.close()


def test_gauss_markov_and_white_noise_are_held_over_the_step_at_their_drawn_values() -> None:
    """Random types: the drawn process value (``dstate``) is what the kernel integrates."""
    dist = [
        {"channel": "kinematic", "type": "gauss_markov", "axis": "xy", "mean": [0.0, 0.25], "sigma": 0.05, "tau": [5.0, 20.0],
         "direction": [-3.0, 3.0]},
        {"channel": "matched", "type": "white_noise", "axis": "u", "sigma": 2.0},
    ]  # fmt: skip
    sim = _make_sim("flipper", "fal", dist, seed=7)
    rng = np.random.default_rng(1)
    for _ in range(3):
        before = _snapshot(sim)
        actions = _random_actions(rng, sim)
        sim.step(actions)
        # The process value drawn for this step, held as a constant of the same size.
        before["dval"] = before["dval"].copy()
        before["dval"][:, :, 0] = sim.dstate
        held = [{**spec, "type": "constant"} for spec in dist]
        ref = ref_step(before, actions, sim.config, specs=held)
        np.testing.assert_allclose(sim.state[:, :6], ref["eta_nu"], rtol=0, atol=TOL)


def test_step_with_the_default_infinite_duration_acts_from_its_start() -> None:
    """``duration`` defaults to inf; the per-episode draw must keep it inf (it once became NaN)."""
    dist = [{"channel": "kinematic", "type": "step", "axis": "x", "magnitude": 0.2, "start": 0.1}]
    sim = _make_sim("flipper", "fal", dist, seed=0)
    assert np.all(sim.dval[:, 0, 2] == math.inf)
    for _ in range(4):
        sim.step(np.zeros((sim.n, 16)))
    np.testing.assert_allclose(sim.info_d[:, 0], 0.2)


@pytest.mark.parametrize("build", ["serial", "parallel", "prange"])
def test_a_non_finite_action_leaves_every_build_untouched(build: str) -> None:
    n = 300
    config = TaskConfig.build(disturbances=DISTURBANCE_SETS["constant"])
    sim = Simulation(config, n, max_steps=None, horizon=400, parallel=False)
    sim._kernel = getattr(K, f"step_batch_{build}")
    sim.rng[:] = np.arange(n, dtype=np.uint64)
    sim.reset()
    before = _snapshot(sim)
    actions = np.zeros((n, 16))
    actions[n - 7, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite action"):
        sim.step(actions)
    np.testing.assert_array_equal(sim.state, before["state"])
    assert sim.status.tolist() == [0] * (n - 7) + [1] + [0] * 6


def test_kernel_sine_matches_numpy_to_an_ulp() -> None:
    """``physics.sincos`` (no libm, vectorisable) against ``np.sin``/``np.cos`` over its domain."""
    from numba import njit

    from ubvms_gym.sim.physics import sincos

    @njit
    def both(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.empty_like(x)
        c = np.empty_like(x)
        for i in range(x.shape[0]):
            s[i], c[i] = sincos(x[i])
        return s, c

    rng = np.random.default_rng(0)
    for bound in (1e-3, 4.0, 40.0, 1e5):
        x = rng.uniform(-bound, bound, 200_000)
        s, c = both(x)
        assert np.abs(s - np.sin(x)).max() <= 2.3e-16
        assert np.abs(c - np.cos(x)).max() <= 2.3e-16
    s, c = both(np.array([np.nan, np.inf, -np.inf]))
    assert np.isnan(s).all() and np.isnan(c).all()


def test_adaptive_build_follows_the_faster_of_its_two_builds() -> None:
    """The tuner's logic with made-up timings (no clock): it probes, switches and backs off."""
    tuner = K._Tuner()
    speeds = {0: 1.0, 1: 0.5}  # the threaded build (1) is twice as fast

    def run(calls: int) -> list[int]:
        picks = []
        for _ in range(calls):
            which = tuner.pick()
            tuner.record(which, speeds[which])
            picks.append(which)
        return picks

    run(40)
    assert tuner.current == 1
    speeds[1] = 10.0  # the machine got busy: spinning threads, ten times slower
    run(200)
    assert tuner.current == 0
    picks = run(3000)
    assert tuner.interval == K._Tuner.MAX_INTERVAL
    assert sum(picks) <= 8  # a losing build is probed rarely, one call per probe


def _golden_module() -> Any:
    """``tests/data/make_golden_rollouts.py``, loaded by path (``tests`` is not a package)."""
    spec = importlib.util.spec_from_file_location("make_golden_rollouts", DATA / "make_golden_rollouts.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _first_difference(arr: np.ndarray, env0: list) -> str:
    """Where sub-env 0 of a replayed array first differs from its stored values."""
    mine = arr[:, 0].astype(np.float64)
    ref = np.asarray(env0, dtype=np.float64)
    for k in range(ref.shape[0]):
        if not np.array_equal(mine[k], ref[k], equal_nan=True):
            return f"sub-env 0 first differs at step {k}: {mine[k].tolist()} != stored {ref[k].tolist()}"
    return "sub-env 0 is equal; another sub-env differs"


def test_kernel_matches_golden_rollouts() -> None:
    """Bit for bit the rollouts of the kernel before issue 11 (``tests/data/golden_rollouts.json``)."""
    golden = _golden_module()
    stored = json.loads((DATA / "golden_rollouts.json").read_text())
    replayed = set()
    mismatches = []
    for case, kwargs in golden.CASES.items():
        for key, arr in golden.rollout(kwargs).items():
            name = f"{case}/{key}"
            replayed.add(name)
            if golden.digest(arr) != stored[name]["sha256"]:
                mismatches.append(f"{name}: {_first_difference(arr, stored[name]['env0'])}")
    assert replayed == set(stored), f"stored arrays not replayed: {sorted(set(stored) - replayed)}"
    assert not mismatches, "rollouts differ from the golden ones:\n" + "\n".join(mismatches)
