"""The compiled step kernel against its plain NumPy statement, ``ubvms_gym.sim.numpy_step`` (SPEC 1-4).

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
import math
import os
import platform
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ubvms_gym  # noqa: F401  (registers the env)
from ubvms_gym.sim import Simulation, TaskConfig
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim import numpy_step as R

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


GOLDEN = _golden_module()


@pytest.fixture(scope="module")
def stored() -> dict[str, np.ndarray]:
    """The golden rollouts (``tests/data/golden_rollouts.npz``), written by the generic build."""
    arrays, meta = GOLDEN.load(GOLDEN.OUT)
    assert meta["cpu_name"] == "generic" and meta["cpu_features"] == "", meta
    return arrays


def _portable() -> bool:
    """Whether this process runs the bit-exact mode (``UBVMS_GYM_PORTABLE=1``)."""
    from numba.core import config

    from ubvms_gym import _portable as portable

    return os.environ.get(portable.PORTABLE_VAR) == "1" and config.CPU_NAME == portable.target()


def _bit_differences(mine: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> list[str]:
    """The arrays of ``ref`` whose bytes ``mine`` does not repeat."""
    return [name for name in sorted(ref) if name not in mine or mine[name].tobytes() != ref[name].tobytes()]


def test_kernel_matches_golden_rollouts(stored: dict[str, np.ndarray]) -> None:
    """This host's build replays the stored rollouts of the generic build within the contract's
    tolerance (docs/env.md, "Numerical contract"); under ``UBVMS_GYM_PORTABLE=1`` bit for bit."""
    mine = GOLDEN.rollouts()
    assert set(mine) == set(stored), f"not replayed: {sorted(set(stored) - set(mine))}"
    assert len(stored) == 70 and stored["threaded_300/obs"].shape == (121, 4, 15)
    if _portable():
        assert not _bit_differences(mine, stored)
    bad = GOLDEN.outside_tolerance(mine, stored)
    assert not bad, "rollouts outside the tolerance of the golden ones:\n" + "\n".join(bad)


def test_the_tolerance_catches_a_value_just_beyond_it(stored: dict[str, np.ndarray]) -> None:
    """``outside_tolerance`` on the stored arrays: a float64 value moved by 0.9 of its allowance
    passes, by 1.1 fails, named with its place; a float32 one spacing off passes, three fail; a
    flipped flag, a NaN for a number, a missing or reshaped array fail."""
    assert GOLDEN.outside_tolerance(stored, stored) == []
    name, k = "wrench_fal/wrench", (60, 3, 1)
    value = stored[name][k]
    assert value == -17.32286936052141  # a real value (the sway force), not a zero
    step = GOLDEN.ATOL + GOLDEN.RTOL * abs(value)
    for factor, caught in ((0.9, False), (-0.9, False), (1.1, True), (-1.1, True)):
        moved = {**stored, name: stored[name].copy()}
        moved[name][k] += factor * step
        assert moved[name][k] != value
        bad = GOLDEN.outside_tolerance(moved, stored)
        assert bad == ([f"{name}: 1 values, first at (step, sub-env, ...) {k}: {moved[name][k]} != stored {value}"]
                       if caught else []), factor  # fmt: skip
    obs = stored["all_types/obs"]
    for ulps, caught in ((1, False), (3, True)):
        moved = {**stored, "all_types/obs": obs.copy()}
        moved["all_types/obs"][5, 2, 0] = obs[5, 2, 0] + ulps * np.spacing(obs[5, 2, 0])
        assert bool(GOLDEN.outside_tolerance(moved, stored)) is caught
    flag = {**stored, "scenario_saturation_short/trunc": ~stored["scenario_saturation_short/trunc"]}
    nan = {**stored, "default_flipper/rew": stored["default_flipper/rew"].copy()}
    nan["default_flipper/rew"][7, 0] = np.nan
    gone = {k: v for k, v in stored.items() if k != "threaded_300/time"}
    shaped = {**stored, "threaded_300/time": stored["threaded_300/time"][:-1]}
    assert GOLDEN.outside_tolerance(flag, stored)[0].startswith("scenario_saturation_short/trunc: 480 values")
    assert GOLDEN.outside_tolerance(nan, stored)[0].startswith("default_flipper/rew: 1 values, first at")
    assert GOLDEN.outside_tolerance(gone, stored) == ["threaded_300/time: missing"]
    assert GOLDEN.outside_tolerance(shaped, stored) == ["threaded_300/time: float64(119, 4) != stored float64(120, 4)"]


def _host_has(*features: str) -> bool:
    """Whether this CPU has all of these LLVM features (``"avx2"``, ``"fma"``, ...)."""
    import llvmlite.binding as ll

    have = ll.get_host_cpu_features()
    return platform.machine() in ("x86_64", "AMD64") and all(have.get(f, False) for f in features)


#: What each emulated CPU needs of the host (a feature can be switched off, not added).
CPU_NEEDS = {"generic": (), "avx2_fma": ("avx2", "fma"), "avx_no_fma": ("avx", "fma")}


@pytest.mark.slow
@pytest.mark.parametrize("cpu", sorted(CPU_NEEDS))
def test_golden_rollouts_hold_on_another_cpu(cpu: str, stored: dict[str, np.ndarray], tmp_path: Path) -> None:
    """The golden rollouts in a fresh interpreter as on another CPU (``CPUS[cpu]``: numba's target,
    glibc's math routines, NumPy's loops, OpenBLAS's kernels), numba's cache empty: within the
    tolerance."""
    if not _host_has(*CPU_NEEDS[cpu]):
        pytest.skip(f"this CPU lacks {CPU_NEEDS[cpu]}: it cannot stand in for {cpu}")
    mine, meta = GOLDEN.rollouts_in_subprocess(GOLDEN.cpu_environment(cpu, str(tmp_path / "cache")))
    assert meta["cpu_name"] == GOLDEN.CPUS[cpu]["NUMBA_CPU_NAME"]
    assert cpu == "generic" or "OPENBLAS_CORETYPE" in meta["emulated"]
    bad = GOLDEN.outside_tolerance(mine, stored)
    assert not bad, f"rollouts as on {cpu} outside the tolerance:\n" + "\n".join(bad)
    if cpu == "avx_no_fma":  # measured: 4 values of the flapping case, by up to 1.1e-16
        assert _bit_differences(mine, stored), "glibc's SSE2 math routines changed no bit: the emulation did not take"


@pytest.mark.slow
def test_portable_mode_repeats_the_golden_rollouts_bit_for_bit_beside_a_host_build(
    stored: dict[str, np.ndarray], tmp_path: Path
) -> None:
    """``UBVMS_GYM_PORTABLE=1`` in a fresh interpreter, as on another FMA CPU (NumPy without its
    AVX-512 loops, OpenBLAS's Sandy Bridge kernels), with a cache that holds this host's build of
    the same functions: it files its own build beside it (numba keys a cached build by CPU name
    and features) and repeats the stored rollouts of the generic build bit for bit."""
    from ubvms_gym import _portable as portable

    if not _host_has("fma"):
        pytest.skip("glibc's math routines on a CPU without FMA differ from the golden file's in the last bits")
    cache = tmp_path / "cache"
    _, meta = GOLDEN.rollouts_in_subprocess(GOLDEN.cpu_environment({}, str(cache)), steps=1)
    assert meta["cpu_name"] == "host"
    host_files = {p: p.read_bytes() for p in cache.rglob("*.nbc")}
    other_cpu = {"UBVMS_GYM_PORTABLE": "1", "OPENBLAS_CORETYPE": "Sandybridge",
                 "NPY_DISABLE_CPU_FEATURES": GOLDEN.CPUS["avx2_fma"]["NPY_DISABLE_CPU_FEATURES"]}  # fmt: skip
    mine, meta = GOLDEN.rollouts_in_subprocess(GOLDEN.cpu_environment(other_cpu, str(cache)))
    assert (meta["cpu_name"], meta["cpu_features"]) == (portable.target(), "")
    assert meta["cpu_name"] == ("x86-64-v3" if _host_has("avx2", "fma") else "generic")
    assert _bit_differences(mine, stored) == []
    assert all(p.read_bytes() == data for p, data in host_files.items()), "the host's build was overwritten"
    own = [p.name.rsplit(".", 2)[0] for p in set(cache.rglob("*.nbc")) - set(host_files)]  # "module.func-line.py311"
    assert any("step_batch_serial_build" in p.name for p in host_files), "the host's kernel build was not cached"
    assert Counter(p.name.rsplit(".", 2)[0] for p in host_files) <= Counter(own), "a host entry was reused"


def test_portable_mode_refuses_to_start_once_numba_compiles_for_this_cpu(monkeypatch: pytest.MonkeyPatch) -> None:
    """In this process numba has compiled for the host: ``apply`` raises and changes no variable;
    off (the variable unset or not ``1``) it does nothing."""
    from numba import njit
    from numba.core import config

    from ubvms_gym import _portable

    if config.CPU_NAME is not None:
        pytest.skip(f"this process compiles for NUMBA_CPU_NAME={config.CPU_NAME}")
    assert njit(lambda: 1)() == 1  # numba has made its code generator for this CPU
    monkeypatch.delenv("NUMBA_CPU_NAME", raising=False)
    for value in (None, "0", "yes"):
        if value is None:
            monkeypatch.delenv(_portable.PORTABLE_VAR, raising=False)
        else:
            monkeypatch.setenv(_portable.PORTABLE_VAR, value)
        assert _portable.apply() is False
    monkeypatch.setenv(_portable.PORTABLE_VAR, "1")
    before = dict(os.environ)
    with pytest.raises(RuntimeError, match="UBVMS_GYM_PORTABLE=1 came too late"):
        _portable.apply()
    assert dict(os.environ) == before and config.CPU_NAME is None


#: task -> (env id, keywords): every task with its costliest paths (wrench allocation, flapping, a
#: perturbed plant, random disturbances; the track's reference; the arm's reaches and payloads).
TASKS: dict[str, tuple[str, dict[str, Any]]] = {
    "station": ("UBVMS-Station-v0", {"action_mode": "wrench", "thrust_model": "flapping", "plant_perturbation": 0.3,
                                     "disturbances": DISTURBANCE_SETS["sinusoid"][:2] + DISTURBANCE_SETS["step"][:2]}),
    "track": ("UBVMS-Track-v0", {"plant_perturbation": 0.2}),
    "intervention": ("UBVMS-Intervention-v0", {"manipulator": {"reaches": 5, "duration": [0.5, 1.0],
                                                               "pause": [0.2, 0.6], "payload_probability": 0.5}}),
}  # fmt: skip


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_build_gives_the_same_bits_in_one_run(task: str) -> None:
    """Computed side by side in this run: the vector env's serial, ``prange`` and adaptive builds
    (300 envs: several lane blocks and threaded slices) and single ``gym.make`` envs (the serial
    entry point) give the same observations, rewards, flags and infos, bit for bit, every step.
    (``test_serial_adaptive_and_prange_builds_agree_exactly`` does the kernel alone, station task.)"""
    env_id, kwargs = TASKS[task]
    n, steps, seed, singles = 300, 40, 12, (0, 1, 150, 299)
    adaptive = K.AdaptiveStepBatch(K.step_batch_serial, K.step_batch_prange)  # a tuner of its own
    builds = {"serial": K.step_batch_serial, "prange": K.step_batch_prange, "adaptive": adaptive}
    venvs = {}
    for name, build in builds.items():
        venvs[name] = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
        venvs[name].unwrapped.sim._kernel = build
    envs = [gym.make(env_id, **kwargs) for _ in singles]
    first = {name: venv.reset(seed=seed) for name, venv in venvs.items()}
    alone = [env.reset(seed=seed + i) for env, i in zip(envs, singles)]
    actions = np.random.default_rng(4).uniform(-1.2, 1.2, (steps, n, venvs["serial"].single_action_space.shape[0]))
    for k, act in enumerate(actions.astype(np.float32)):
        out = {name: venv.step(act) for name, venv in venvs.items()}
        ref = out["serial"]
        assert not (ref[2] | ref[3]).any(), "no episode ends in this window"
        for name in ("prange", "adaptive"):
            for a, b in zip(out[name][:4], ref[:4]):
                assert a.tobytes() == b.tobytes(), f"{name}, step {k}"
            assert out[name][4].keys() == ref[4].keys()
            for key in ref[4]:
                assert np.asarray(out[name][4][key]).tobytes() == np.asarray(ref[4][key]).tobytes(), f"{name} {key}"
        for env, i in zip(envs, singles):
            obs, rew, term, trunc, info = env.step(act[i])
            assert obs.tobytes() == ref[0][i].tobytes() and (rew, term, trunc) == (ref[1][i], False, False), k
            for key, value in info.items():
                assert np.asarray(value).tobytes() == np.asarray(ref[4][key][i]).tobytes(), f"single {key}, step {k}"
    assert all(first[name][0].tobytes() == first["serial"][0].tobytes() for name in builds)
    assert all(obs.tobytes() == first["serial"][0][i].tobytes() for (obs, _), i in zip(alone, singles))
    (tuner,) = adaptive._tuners.values()
    assert tuner.times[0] and tuner.times[1], "the adaptive build ran both of its builds"
    assert envs[0].unwrapped.sim._entry is not None  # the single env took the serial entry point


#: The allocation matrices the envs use: the default flippers, and one of another geometry.
def _allocation_matrices() -> list[np.ndarray]:
    from ubvms_gym.sim.flippers import pseudo_inverse  # noqa: F401  (the module under test)

    mats = [np.ascontiguousarray(TaskConfig.build(action_mode="wrench").flippers.allocation_matrix())]
    rng = np.random.default_rng(0)
    return mats + [rng.normal(size=(3, 4)) * rng.uniform(0.1, 10.0) for _ in range(200)]


def test_pseudo_inverse_is_the_moore_penrose_inverse() -> None:
    """The env's matrix in closed form; against ``np.linalg.pinv`` (to 1e-13 relative) and ``B B^+ = I``, ``B^+ B`` symmetric, on the
    env's allocation matrix and 200 random full-rank ones; a rank-deficient matrix falls back to
    ``np.linalg.pinv``."""
    from ubvms_gym.sim.flippers import pseudo_inverse

    mats = _allocation_matrices()
    b = mats[0]  # orthogonal rows: B^+ = B^T diag(1 / |row|^2), entries sqrt(2)/4 and sqrt(2)/2
    np.testing.assert_allclose(pseudo_inverse(b), b.T / (b**2).sum(axis=1), rtol=4e-16, atol=0)
    np.testing.assert_allclose(np.abs(pseudo_inverse(b)), [[2**0.5 / 4] * 2 + [2**-0.5]] * 4, rtol=4e-16)
    for b in mats:
        p = pseudo_inverse(b)
        assert p.shape == (4, 3) and p.dtype == np.float64 and p.flags.c_contiguous
        scale = np.abs(np.linalg.pinv(b)).max()
        np.testing.assert_allclose(p, np.linalg.pinv(b), rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(b @ p, np.eye(3), rtol=0, atol=1e-13 * np.linalg.cond(b))
        np.testing.assert_allclose(p @ b, (p @ b).T, rtol=0, atol=1e-13 * np.linalg.cond(b))
    low = np.array([[1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, 8.0], [0.0, 1.0, 0.0, 1.0]])
    np.testing.assert_array_equal(pseudo_inverse(low), np.linalg.pinv(low))


def test_pseudo_inverse_does_not_follow_the_blas_kernel() -> None:
    """The same bits of ``B^+`` with OpenBLAS's Haswell, Sandy Bridge and Prescott kernels (each
    a fresh interpreter), where ``np.linalg.pinv``'s differ in the last bits (measured with
    OpenBLAS 0.3.31: up to 1.8e-15 on every one of 200 random matrices and on the env's own)."""
    blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]["name"]
    if "openblas" not in blas:
        pytest.skip(f"NumPy's BLAS is {blas}, not OpenBLAS")
    code = (
        "import sys, numpy as np; sys.path.insert(0, sys.argv[1]); import ubvms_gym.sim.flippers as fl; "
        "from ubvms_gym.sim import TaskConfig; rng = np.random.default_rng(0); "
        "mats = [TaskConfig.build(action_mode='wrench').flippers.allocation_matrix()] + "
        "[rng.normal(size=(3, 4)) for _ in range(200)]; "
        "sys.stdout.write(np.stack([fl.pseudo_inverse(np.ascontiguousarray(b)) for b in mats]).tobytes().hex())"
    )
    root = str(DATA.parents[1])
    out = set()
    for core in ("Haswell", "Sandybridge", "Prescott"):
        env = {**os.environ, "OPENBLAS_CORETYPE": core}
        res = subprocess.run([sys.executable, "-c", code, root], env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        out.add(res.stdout)
    assert len(out) == 1 and len(next(iter(out))) == 2 * 8 * 12 * 201
