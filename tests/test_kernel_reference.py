"""The compiled step kernel against its plain NumPy statement, ``ubvms_gym.sim.reference`` (SPEC 1-4).

The reference uses direct ``np.sin``/``np.cos`` at every RK4 stage (the kernel advances the flapping
phases by angle addition and uses its own branch-free sine), the two thrust models written from
their formulas, the disturbance types evaluated at the stage times, the action scaling and, for
wrench actions, the allocation ``F = B^+ tau`` and the inverse thrust model. The kernel must agree
with it to 1e-12 on positions and velocities over a few control steps, for both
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
from ubvms_gym.sim import reference as R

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


def _assert_same_angles(mine: np.ndarray, ref: np.ndarray) -> None:
    np.testing.assert_allclose(np.angle(np.exp(1j * (mine - ref))), 0.0, rtol=0, atol=1e-13)


def _assert_step_matches(sim: Simulation, before: dict[str, np.ndarray], actions: np.ndarray) -> None:
    ref = R.step(before, actions, sim.config)
    ok = ~sim.term
    assert ok.all(), "no env should end in these short runs"
    cmd, params = sim.cmd.reshape(-1, 4, 4), ref["params"]
    np.testing.assert_allclose(cmd[..., [0, 1, 3]], params[..., [0, 1, 3]], rtol=0, atol=1e-14)
    _assert_same_angles(cmd[..., 2], params[..., 2])  # the phase reached (at +-pi either sign)
    np.testing.assert_allclose(sim.state[:, :6], ref["eta_nu"], rtol=0, atol=TOL)
    np.testing.assert_allclose(sim.state[:, K.S_PHASE : K.S_PHASE + 4], ref["phases"], rtol=0, atol=1e-12)
    _assert_same_angles(sim.state[:, K.S_OFFSET : K.S_OFFSET + 4], ref["offsets"])
    np.testing.assert_allclose(sim.info_f, ref["f_mean"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(sim.info_tau, ref["tau_mean"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(sim.info_p, ref["p_mean"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sim.rew, ref["reward"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.state[:, K.S_T], before["state"][:, K.S_T] + sim.config.control_period, atol=1e-12)
    kin, _ = R.disturbances(sim.state[:, K.S_T], list(sim.config.disturbances), before["dval"])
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
        ref = R.step(before, actions, sim.config)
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
        for name in ("state", "obs", "rew", "term", "trunc", "info_tau", "info_f", "info_p", "info_d", "dstate", "rng"):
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
        ref = R.step(before, actions, sim.config, specs=held)
        np.testing.assert_allclose(sim.state[:, :6], ref["eta_nu"], rtol=0, atol=TOL)


def test_step_with_the_default_infinite_duration_acts_from_its_start() -> None:
    """``duration`` defaults to inf; the per-episode draw must keep it inf (it once became NaN)."""
    dist = [{"channel": "kinematic", "type": "step", "axis": "x", "magnitude": 0.2, "start": 0.1}]
    sim = _make_sim("flipper", "fal", dist, seed=0)
    assert np.all(sim.dval[:, 0, 2] == math.inf)
    for _ in range(4):
        sim.step(np.zeros((sim.n, 16)))
    np.testing.assert_allclose(sim.info_d[:, 0], 0.2)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("build", ["serial", "parallel", "prange"])
def test_a_non_finite_action_leaves_every_build_untouched(build: str, dtype: type) -> None:
    """Every build returns False on a non-finite action (``Simulation.step`` raises on it) and steps no env."""
    n = 300
    config = TaskConfig.build(disturbances=DISTURBANCE_SETS["constant"])
    sim = Simulation(config, n, max_steps=None, horizon=400, parallel=False)
    sim._kernel = getattr(K, f"step_batch_{build}")
    sim.rng[:] = np.arange(n, dtype=np.uint64)
    sim.reset()
    before = _snapshot(sim)
    actions = np.zeros((n, 16), dtype=dtype)
    actions[n - 7, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite action"):
        sim.step(actions)
    np.testing.assert_array_equal(sim.state, before["state"])
    assert sim.status.tolist() == [0] * (n - 7) + [1] + [0] * 6
    sim.step(np.zeros((n, 16), dtype=dtype))  # finite: the build returns True, and every env steps
    assert (sim.state[:, K.S_T] > before["state"][:, K.S_T]).all()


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


def test_adaptive_build_times_each_task_apart(monkeypatch: pytest.MonkeyPatch) -> None:
    """A station batch and a track batch of one size keep separate timings (a track step costs
    more), and two reference kinds of the track do not share one either: one tuner per kind of batch."""
    monkeypatch.setattr(K, "_thread_count", lambda: 2)
    calls = []
    adaptive = K.AdaptiveStepBatch(lambda *args: calls.append(0) or True, lambda *args: calls.append(1) or True)
    n = 2 * K.MIN_CHUNK
    for kw in ({}, {"task": "track"}, {"task": "track", "reference": {"type": "line", "speed": 0.2}}, {}):
        sim = Simulation(TaskConfig.build(**kw), n, max_steps=None, horizon=400, parallel=False)
        assert adaptive(np.zeros((n, sim.config.action_dim)), sim._none, *sim._args) is True
    assert calls == [0, 0, 0, 0]  # a new tuner starts on the serial build
    assert len(adaptive._tuners) == 3
    assert [len(t.times[0]) for t in adaptive._tuners.values()] == [2, 1, 1]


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
