"""``dobc_mpc_ripple``: hand-computed optima of the ripple's phases, the env's measured ripple and mean
wrench at a constant demand, and the controller's integrated phase against ``observe_phase``.

B (X layout, thrust axes +-45 deg, lever 0.354 m) and the capacity (28.3, 28.3, 14.1) give the
capacity-weighted columns ``m_i = Fm_i B[:, i] / cap``; the ripple is ``|sum_i m_i w_i|``,
``w_i = exp(2j psi_i)``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
import ubvms_gym  # noqa: F401  (registers the envs)
from baselines.ripple import RippleMPCController, ripple_amplitude, ripple_targets
from ubvms_gym.sim.flippers import wrench_to_flipper_action_batch
from ubvms_gym.sim.params import FLAPPING, NOMINAL_FLIPPERS

FL = NOMINAL_FLIPPERS
B = np.ascontiguousarray(FL.allocation_matrix())
CAP = FL.wrench_capacity()
PLAIN = 0.25 * np.pi * np.arange(4)
FLAP = {"action_mode": "flipper", "thrust_model": "flapping", "disturbances": []}


def test_equal_thrusts_cancel_in_every_axis() -> None:
    """Four equal thrusts: w = (1, 1, -1, -1) zeroes surge (1+1-1-1), sway (1-1-1+1) and yaw (1-1+1-1),
    while the plain pattern w = (1, j, -1, -j) leaves yaw |1 - j + 1 - j| F 0.354 / (sqrt(2) 14.14) = F / (10 sqrt 2)."""
    f = 6.0
    forces = np.full((1, 4), f)
    plain = ripple_amplitude(forces, PLAIN[None], B, CAP)[0]
    assert plain == pytest.approx(abs(2 - 2j) * f * (0.5 / math.sqrt(2)) / CAP[2], rel=1e-9)
    assert plain == pytest.approx(f / (10 * math.sqrt(2)), rel=1e-3)
    best = ripple_targets(forces, PLAIN[None], B, CAP)
    assert ripple_amplitude(forces, best, B, CAP)[0] < 1e-9
    w = np.exp(2j * best[0])
    np.testing.assert_allclose(w / w[0], [1, 1, -1, -1], atol=1e-6)


def test_two_equal_thrusts_and_two_idle() -> None:
    """FR and FL at F, the rear pair idle: m_FR . m_FL = F^2/2 (1/800 - 1/800 - 0.25/200) < 0, so
    the optimum is w_FL = w_FR (ripples in phase) with |m_FR + m_FL| = F sqrt 2 / 28.28 = F / 20;
    the plain pattern (w_FL = j w_FR) gives sqrt(|m_FR|^2 + |m_FL|^2) = F sqrt(0.00375)."""
    f = 8.0
    forces = np.array([[f, f, 0.0, 0.0]])
    best = ripple_targets(forces, np.zeros((1, 4)), B, CAP)
    assert ripple_amplitude(forces, best, B, CAP)[0] == pytest.approx(f / 20.0, rel=1e-6)
    assert ripple_amplitude(forces, PLAIN[None], B, CAP)[0] == pytest.approx(f * math.sqrt(0.00375), rel=1e-6)
    d = (best[0, 1] - best[0, 0]) % math.pi
    assert min(d, math.pi - d) < 1e-6


class _ConstantDemand:
    """A fixed body wrench in place of the MPC's (the demand both gaits realise)."""

    tau = np.array([[10.0, 5.0, 2.0]])  # N, N, N m: unequal thrusts (B^+ tau)

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        if isinstance(self, RippleMPCController):
            assert self._state is not None
            self._state[start, self._ph :] = 0.0
        self.tau_applied[:] = self.tau


class _RippleConstant(_ConstantDemand, RippleMPCController):
    pass


def _wrenches(policy: str, steps: int = 60) -> np.ndarray:
    env = gym.make("UBVMS-Station-v0", **FLAP)
    ctrl = baselines.make("dobc_mpc_ripple", env)
    if policy == "ripple":
        ctrl.__class__ = _RippleConstant
    obs, _ = env.reset(seed=0)
    out = []
    for k in range(steps):
        if policy == "ripple":
            action, _ = ctrl.predict(obs, episode_start=np.array([k == 0]))
        else:  # the plain inversion of the same wrench: dobc_mpc's flipper path
            action = wrench_to_flipper_action_batch(_ConstantDemand.tau, FLAPPING, ctrl.b_pinv, ctrl.fp)[0]
            action = np.clip(action, -1, 1).astype(np.float32)
        obs, _, _, _, info = env.step(action)
        out.append(np.array(info["wrench"]))
    return np.array(out)


def _grid_optimum(forces: np.ndarray) -> float:
    """The least |M w| over a 61^3 grid of the three phase differences (the first phase fixed at 0)."""
    g = np.linspace(0.0, math.pi, 61)
    a, b, c = np.meshgrid(g, g, g, indexing="ij")
    phases = np.stack([np.zeros(a.size), a.ravel(), b.ravel(), c.ravel()], axis=1)
    w = np.exp(2j * phases)
    m = B * forces[None, :] / CAP[:, None]
    return float(np.sqrt((np.abs(w @ m.T) ** 2).sum(axis=1)).min())


@pytest.mark.parametrize("tau", [(10.0, 5.0, 2.0), (10.0, -8.0, 3.0), (0.0, 0.0, 6.0)])
def test_targets_reach_the_grid_optimum(tau: tuple[float, float, float]) -> None:
    forces = np.linalg.lstsq(B, np.array(tau), rcond=None)[0]  # B^+ tau: minimum norm
    best = ripple_targets(forces[None], np.zeros((1, 4)), B, CAP)
    assert ripple_amplitude(forces[None], best, B, CAP)[0] <= _grid_optimum(forces) + 1e-9


def test_env_ripple_is_smaller_and_the_mean_wrench_is_the_demand() -> None:
    """Over the last 20 steps (4 ripple periods of 0.25 s at 2 Hz, after the phases have moved): the
    step wrench's mean is the demand within 1e-4 of capacity per axis for both gaits, and the ratio
    of their capacity-weighted ripples (root sum over axes of each axis' std) is the ratio of the grid
    optimum's |M w| to the plain pattern's (0.72 for this demand) within 3 %."""
    ripple, plain = _wrenches("ripple")[-20:], _wrenches("plain")[-20:]
    demand = _ConstantDemand.tau[0]
    for w in (ripple, plain):
        np.testing.assert_allclose(w.mean(axis=0) / CAP, demand / CAP, atol=1e-4)
    size = [float(np.sqrt(((w / CAP).std(axis=0) ** 2).sum())) for w in (ripple, plain)]
    forces = np.linalg.lstsq(B, demand, rcond=None)[0]
    expected = _grid_optimum(forces) / ripple_amplitude(forces[None], PLAIN[None], B, CAP)[0]
    assert size[0] / size[1] == pytest.approx(expected, rel=0.03), (size, expected)
    assert expected < 0.75


def test_integrated_phase_is_the_kernels() -> None:
    """The controller's phase from its own commands equals the kernel's (observe_phase's columns)."""
    env = gym.make(
        "UBVMS-Station-train_waves_noise-v0", action_mode="flipper", thrust_model="flapping", observe_phase=True
    )
    ctrl = baselines.make("dobc_mpc_ripple", env)
    worst = 0.0
    for seed in (1, 2):
        obs, _ = env.reset(seed=seed)
        for k in range(120):
            action, _ = ctrl.predict(obs, episode_start=np.array([k == 0]))
            obs, *_ = env.step(action)
            ph = ctrl.phase[0]
            sc = np.asarray(obs[-8:], dtype=np.float64).reshape(4, 2)
            worst = max(worst, float(np.abs(sc - np.c_[np.sin(ph), np.cos(ph)]).max()))
    assert worst < 1e-6


def test_registered_and_plain_off_the_flapping_track() -> None:
    assert "dobc_mpc_ripple" in baselines.available("station")
    assert "dobc_mpc_ripple" in baselines.available("track")
    from ubvms_bench.leaderboard import baseline_entrants

    assert "dobc_mpc_ripple" in [e.name for e in baseline_entrants()]
    # Under fal (and in wrench mode) it is dobc_mpc, bit for bit.
    for kw in ({"action_mode": "flipper"}, {"action_mode": "wrench", "thrust_model": "flapping"}):
        env = gym.make("UBVMS-Station-v0", **kw)
        a, b = baselines.make("dobc_mpc", env), baselines.make("dobc_mpc_ripple", env)
        obs, _ = env.reset(seed=4)
        for _ in range(10):
            x, _ = a.predict(obs)
            y, _ = b.predict(obs)
            np.testing.assert_array_equal(x, y)
            obs, *_ = env.step(x)


@pytest.mark.parametrize("bad", [0.0, -0.1, 4.0, "big"])
def test_bad_gain_is_named(bad: object) -> None:
    with pytest.raises(ValueError, match="max_retreat"):
        baselines.make("dobc_mpc_ripple", None, max_retreat=bad)


def _phase_error(ctrl: RippleMPCController, obs: np.ndarray) -> float:
    """Largest gap between the controller's integrated phase (rows, 4) and the obs' phase columns."""
    ph = np.atleast_2d(ctrl.phase)
    sc = np.asarray(obs, dtype=np.float64).reshape(ph.shape[0], -1)[:, 15:23].reshape(-1, 4, 2)
    return float(np.abs(sc - np.stack([np.sin(ph), np.cos(ph)], -1)).max())


def test_a_residual_on_top_keeps_the_integrated_phase_the_kernels() -> None:
    """A residual changes the phases and frequencies the env receives; told them (``applied``), the
    controller's copy stays the kernel's (before it, it drifted by whole radians within 50 steps)."""
    from agents.residual import ResidualStationEnv

    env = ResidualStationEnv(expert="dobc_mpc_ripple", observe_phase=True, residual_scale=0.5, **FLAP)
    ctrl = env.expert
    assert isinstance(ctrl, RippleMPCController)
    rng = np.random.default_rng(3)
    env.reset(seed=0)
    worst = 0.0
    for _ in range(60):
        env.step(rng.uniform(-1.0, 1.0, 16).astype(np.float32))
        # The env has already asked for the next action: the copy before it is the state after the step.
        before = ctrl._before
        assert before is not None
        ph = before[:, :4] + before[:, 4:8]
        sc = np.asarray(env._obs[0, 15:23]).reshape(4, 2)
        worst = max(worst, float(np.abs(sc - np.c_[np.sin(ph[0]), np.cos(ph[0])]).max()))
    assert worst < 1e-6


def test_a_residual_policy_tells_its_ripple_expert_what_it_sent() -> None:
    """``ResidualPolicy`` (the leaderboard's path) composes and tells the expert; the env's phase
    columns then match the expert's copy after every step."""
    from agents.residual import ResidualPolicy

    class Noise:
        def __init__(self) -> None:
            self.rng = np.random.default_rng(5)

        def predict(self, x: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
            return self.rng.uniform(-1.0, 1.0, (x.shape[0], 16)).astype(np.float32), None

    env = gym.make("UBVMS-Station-train_waves_noise-v0", observe_phase=True, **FLAP)
    ctrl = baselines.make("dobc_mpc_ripple", env)
    policy = ResidualPolicy(Noise(), ctrl, 0.5, ctrl.config)
    obs, _ = env.reset(seed=1)
    worst = 0.0
    for k in range(60):
        action, _ = policy.predict(obs, episode_start=np.array([k == 0]))
        obs, *_ = env.step(action)
        worst = max(worst, _phase_error(ctrl, obs))
    assert worst < 1e-6


def test_applied_refuses_another_batch_and_is_idempotent() -> None:
    env = gym.make("UBVMS-Station-v0", observe_phase=True, **FLAP)
    ctrl = baselines.make("dobc_mpc_ripple", env)
    obs, _ = env.reset(seed=2)
    action, _ = ctrl.predict(obs)
    own = ctrl.phase.copy()
    ctrl.applied(action[None, :])  # the action it returned: the same state
    np.testing.assert_array_equal(ctrl.phase, own)
    other = np.zeros((1, 16), dtype=np.float32)
    ctrl.applied(other)
    moved = ctrl.phase.copy()
    ctrl.applied(other)  # told twice: the step is integrated once
    np.testing.assert_array_equal(ctrl.phase, moved)
    assert not np.array_equal(moved, own)
    with pytest.raises(ValueError, match=r"shape \(1, 16\)"):
        ctrl.applied(np.zeros((2, 16), dtype=np.float32))
    bad = np.zeros((1, 16), dtype=np.float32)
    bad[0, 2] = np.nan
    with pytest.raises(ValueError, match=r"finite.*row\(s\) \[0\]"):
        ctrl.applied(bad)
    np.testing.assert_array_equal(ctrl.phase, moved)  # refused before anything changed
    empty, _ = ctrl.predict(np.zeros((0, obs.shape[0]), dtype=np.float32))
    ctrl.applied(empty)  # an empty batch stepped nothing: nothing to redo


def test_the_residual_vec_env_tells_its_ripple_expert_what_the_envs_took() -> None:
    """Training's path: a batch of envs, a random residual; each row's copy stays its env's phase."""
    from agents.residual import ResidualVecEnv
    from ubvms_gym.envs.sb3 import SuiteVecEnv

    venv = SuiteVecEnv(["train_s1_3dof", "train_gm_current"], 2, observe_phase=True, **FLAP)
    env = ResidualVecEnv(venv, venv.config, "dobc_mpc_ripple", 0.5)
    ctrl = env.expert
    assert isinstance(ctrl, RippleMPCController)
    rng = np.random.default_rng(7)
    env.reset()
    worst = 0.0
    for _ in range(40):
        env.step_async(rng.uniform(-1.0, 1.0, (4, 16)).astype(np.float32))
        env.step_wait()
        before = ctrl._before
        assert before is not None
        ph = before[:, :4] + before[:, 4:8]
        sc = env._obs[:, 15:23].reshape(4, 4, 2)
        worst = max(worst, float(np.abs(sc - np.stack([np.sin(ph), np.cos(ph)], -1)).max()))
    assert worst < 1e-6
