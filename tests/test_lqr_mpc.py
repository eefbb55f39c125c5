"""LQR and constrained MPC baselines against independent computations.

The models here are rebuilt from the physics (finite differences of ``body_accel`` and
``body_to_earth``), not from ``baselines.lqr`` / ``baselines.mpc``: the Riccati equation is checked
in the earth frame at several headings, the MPC's first move against a cvxpy solve of the QP as
``baselines.mpc``'s docstring states it (uncondensed: states, inputs and dynamics as constraints).
"""

from __future__ import annotations

import math

import cvxpy as cp
import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg

import baselines
import ubvms_gym  # noqa: F401  (registers the env)
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, NOMINAL_PLANT
from ubvms_gym.sim.physics import body_accel, body_to_earth, earth_to_body

ENV_ID = "UBVMS-Station-v0"
PLANT = NOMINAL_PLANT.as_array().reshape(1, -1)
B = NOMINAL_FLIPPERS.allocation_matrix()
B_PINV = np.linalg.pinv(B)
F_MAX = NOMINAL_FLIPPERS.f_max


def _earth_rhs(x: np.ndarray, tau: np.ndarray, psi0: float) -> np.ndarray:
    """Nonlinear ``d/dt [e, J nu, z]`` at heading ``psi0 + e_psi`` (no disturbance), from the physics."""
    psi = psi0 + x[2]
    nu = np.array(earth_to_body(psi, *x[3:6]))
    nu_dot = np.array(body_accel(*nu, *tau, PLANT, 0))
    # (J nu)' = J nu' + J' nu, J' = r S J: the second term is quadratic and drops at nu = 0.
    w_dot = np.array(body_to_earth(psi, *nu_dot)) + nu[2] * np.array([-x[4], x[3], 0.0])
    return np.concatenate([x[3:6], w_dot, x[0:3]])


def _jacobians(psi0: float, h: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.zeros((9, 9)), np.zeros((9, 3))
    for j in range(9):
        dx = np.zeros(9)
        dx[j] = h
        a[:, j] = (_earth_rhs(dx, np.zeros(3), psi0) - _earth_rhs(-dx, np.zeros(3), psi0)) / (2 * h)
    for j in range(3):
        du = np.zeros(3)
        du[j] = h
        b[:, j] = (_earth_rhs(np.zeros(9), du, psi0) - _earth_rhs(np.zeros(9), -du, psi0)) / (2 * h)
    return a, b


def _rotation(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    j = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return scipy.linalg.block_diag(j, j, j)


# ----------------------------------------------------------------------------------------------
# LQR


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.4, math.pi])
def test_lqr_gain_solves_the_riccati_equation_of_the_earth_frame_model(psi: float) -> None:
    ctrl = baselines.make("lqr", TaskConfig.build())
    g = ctrl.gains
    a, b = _jacobians(psi)
    # The body-frame model the controller solves is the earth model at psi = 0.
    a0, b0 = _jacobians(0.0)
    np.testing.assert_allclose(ctrl.a_body, a0, atol=1e-8)
    np.testing.assert_allclose(ctrl.b_body, b0, atol=1e-10)
    q = np.diag([g.q_xy, g.q_xy, g.q_psi, g.q_uv, g.q_uv, g.q_r, g.q_int_xy, g.q_int_xy, g.q_int_psi])
    r = g.r * B_PINV.T @ B_PINV  # r |F|^2 with F = B^+ tau
    t = _rotation(psi)
    p = t @ ctrl.p_body @ t.T
    residual = a.T @ p + p @ a - p @ b @ np.linalg.solve(r, b.T @ p) + q
    assert np.abs(residual).max() <= 1e-8 * np.abs(q).max()
    k = np.linalg.solve(r, b.T @ p)
    np.testing.assert_allclose(ctrl.gain(psi), k, rtol=1e-8, atol=1e-8 * np.abs(k).max())
    assert np.linalg.eigvals(a - b @ k).real.max() < -0.1  # Hurwitz with margin
    # Independent solve of the same problem agrees (scipy on the earth-frame matrices).
    np.testing.assert_allclose(scipy.linalg.solve_continuous_are(a, b, q, r), p, rtol=1e-6, atol=1e-6 * np.abs(p).max())


def test_lqr_wrench_is_minus_k_times_the_earth_state_when_unsaturated() -> None:
    ctrl = baselines.make("lqr", TaskConfig.build(action_mode="wrench"))
    obs = np.zeros(15)
    obs[:9] = (0.01, -0.005, 1.06, 0.004, 0.002, -0.006, 0.0, 0.004, 1.05)
    ctrl.predict(obs)
    psi = obs[2]
    e = obs[0:3] - obs[6:9]
    x = np.concatenate([e, body_to_earth(psi, *obs[3:6]), ctrl.dt * e])  # first call: z = dt e
    tau = -ctrl.gain(psi) @ x
    assert np.abs(B_PINV @ tau).max() < F_MAX  # the case is unsaturated
    np.testing.assert_allclose(ctrl.tau_applied[0], tau, rtol=1e-10, atol=1e-10)


# ----------------------------------------------------------------------------------------------
# MPC against a reference QP


def _reference_move(gains, dt, x0, d_seq, f_prev) -> np.ndarray:
    """First move of the MPC's QP (baselines.mpc docstring), solved by cvxpy (Clarabel), uncondensed."""
    ts, n, m = gains.step * dt, gains.horizon, gains.moves
    a, bt = _jacobians(0.0)
    bf = bt @ B  # input: the four forces
    big = np.zeros((16, 16))
    big[:9, :9], big[:9, 9:13], big[0:3, 13:16] = a, bf, np.eye(3)
    phi = scipy.linalg.expm(big * ts)
    ad, bd, ed = phi[:9, :9], phi[:9, 9:13], phi[:9, 13:16]
    w = np.array([gains.q_xy, gains.q_xy, gains.q_psi, gains.q_uv, gains.q_uv, gains.q_r,
                  gains.q_int_xy, gains.q_int_xy, gains.q_int_psi])  # fmt: skip
    idx = np.r_[0:6, np.flatnonzero(w[6:] > 0) + 6]
    pt = np.zeros((9, 9))
    pt[np.ix_(idx, idx)] = scipy.linalg.solve_discrete_are(
        ad[np.ix_(idx, idx)], bd[idx], ts * np.diag(w)[np.ix_(idx, idx)], ts * gains.r * np.eye(4)
    )
    blocks = (
        [0] + [1 + j for j, part in enumerate(np.array_split(np.arange(n - 1), m - 1)) for _ in part]
        if m > 1
        else [0] * n
    )
    x = cp.Variable((n + 1, 9))
    u = cp.Variable((m, 4))
    null = scipy.linalg.null_space(B).ravel()
    cons = [x[0] == x0, cp.abs(u) <= F_MAX, u @ null == 0]
    cost = 0
    for k in range(n):
        fk = u[blocks[k]]
        cons.append(x[k + 1] == ad @ x[k] + bd @ fk + ed @ d_seq[k])
        prev = f_prev if k == 0 else u[blocks[k - 1]]
        # Holding the pose against d_k: nu = -d_k and, with nu' = 0, the damping it costs.
        xs = np.concatenate([np.zeros(3), -d_seq[k], np.zeros(3)])
        fs = B_PINV @ np.linalg.solve(bt[3:6], -a[3:6, 3:6] @ xs[3:6])
        cost += ts * gains.r * cp.sum_squares(fk - fs) + gains.q_rate * cp.sum_squares(fk - prev)
        dev = x[k + 1] - xs
        cost += cp.quad_form(dev, pt) if k == n - 1 else ts * cp.sum(cp.multiply(w, cp.square(dev)))
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL, tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
    return u.value[0]


@pytest.mark.parametrize("name", ["mpc", "dobc_mpc"])
def test_mpc_first_move_equals_a_reference_qp_solve(name: str) -> None:
    # A strong oblique current from an offset start: moves both on and inside the limits.
    current = [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.25, "direction": 2.2}]
    env = gym.make(ENV_ID, disturbances=current, initial_pose=[1.5, -1.0, 1.0], target_pose=[0.0, 0.0, 0.0])
    gains = {"q_rate": 0.02} if name == "mpc" else {"q_rate": 0.02, "rate_horizon": 0.4}
    ctrl = baselines.make(name, env, **gains)
    g = ctrl.gains
    obs, _ = env.reset(seed=3)
    state, saturated, interior = None, 0, 0
    c = 15 if name == "dobc_mpc" else 0
    for k in range(160):
        f_prev = np.zeros(4) if state is None else state[0, c + 3 : c + 7]
        act, state = ctrl.predict(obs)
        if k in (0, 1, 5, 25, 40, 70, 100, 130, 159):
            psi = obs[2]
            e = obs[0:3].astype(float) - obs[6:9]
            z = state[0, c : c + 3]
            x0 = np.concatenate([earth_to_body(psi, *e), obs[3:6], earth_to_body(psi, *z)])
            if name == "dobc_mpc":
                dh, dd = ctrl.d_hat[0], ctrl.d_hat_dot[0]
                t = np.minimum((np.arange(g.horizon) + 0.5) * g.step * ctrl.dt, g.rate_horizon)
                d_seq = np.array([earth_to_body(psi, *(dh + dd * tk)) for tk in t])
            else:
                d_seq = np.zeros((g.horizon, 3))
            ref = _reference_move(g, ctrl.dt, x0, d_seq, f_prev)
            np.testing.assert_allclose(B_PINV @ ctrl.tau_applied[0], ref, atol=1e-4)
            saturated += np.abs(ref).max() > F_MAX - 1e-6
            interior += np.abs(ref).max() < F_MAX - 1e-3
        obs, *_ = env.step(act)
    assert saturated >= 2 and interior >= 2, (saturated, interior)
    assert ctrl.fallbacks.sum() == 0 and ctrl.osqp_solves.sum() > 0


# ----------------------------------------------------------------------------------------------
# Constraints over fuzzed states


def _fuzzed_obs(rng: np.random.Generator, n: int) -> np.ndarray:
    obs = np.zeros((n, 15))
    obs[:, 0:2] = rng.uniform(-6, 6, (n, 2))
    obs[:, 2] = rng.uniform(-math.pi, math.pi, n)
    obs[:, 3:5] = rng.uniform(-2.5, 2.5, (n, 2))
    obs[:, 5] = rng.uniform(-4, 4, n)
    obs[:, 6:8] = rng.uniform(-2, 2, (n, 2))
    obs[:, 8] = rng.uniform(-math.pi, math.pi, n)
    small = rng.random(n) < 0.3  # some rows near the target, where the limits are not active
    obs[small, 0:2] = obs[small, 6:8] + rng.normal(0, 0.005, (small.sum(), 2))
    obs[small, 2] = obs[small, 8] + rng.normal(0, 0.005, small.sum())
    obs[small, 3:6] *= 0.002
    return obs


@pytest.mark.parametrize("mode", ["wrench", "flipper"])
@pytest.mark.parametrize("name", ["lqr", "mpc", "dobc_mpc"])
def test_no_flipper_force_exceeds_its_limit_over_fuzzed_states(name: str, mode: str) -> None:
    ctrl = baselines.make(name, TaskConfig.build(action_mode=mode))
    rng = np.random.default_rng(13)
    peaks = []
    for _ in range(4):  # later calls carry integrals, observers and the previous forces
        act, _ = ctrl.predict(_fuzzed_obs(rng, 300))
        forces = ctrl.tau_applied @ B_PINV.T
        peaks.append(np.abs(forces).max(axis=1))
        assert np.abs(forces).max() <= F_MAX + 1e-9
        # The MPC's own plan (before the shared saturation) keeps the limits, to OSQP's tolerance;
        # the LQR's asks far beyond them and relies on the saturation.
        planned = np.abs(ctrl.tau_command @ B_PINV.T).max()
        assert planned <= F_MAX + 1e-6 if name != "lqr" else planned > 2 * F_MAX
        assert np.all(np.abs(act) <= 1.0) and np.isfinite(act).all()
        assert act.shape == (300, 3 if mode == "wrench" else 16)
    peaks = np.concatenate(peaks)
    assert (peaks > F_MAX - 1e-6).mean() > 0.3 and (peaks < F_MAX - 0.1).mean() > 0.05  # both cases met
    if name != "lqr":
        assert ctrl.fallbacks.sum() == 0


def test_solver_failure_falls_back_to_the_planned_move_and_counts_it(monkeypatch: pytest.MonkeyPatch) -> None:
    from baselines import mpc as mpc_mod

    ctrl = baselines.make("dobc_mpc", TaskConfig.build(action_mode="wrench"))
    obs = _fuzzed_obs(np.random.default_rng(5), 40)
    ctrl.predict(obs)  # a healthy call: the plan for the next period is stored
    planned = ctrl._state[:, 15 + 7 : 15 + 11].copy()
    needs_qp = ctrl.osqp_solves > 0
    assert needs_qp.sum() > 5 and ctrl.fallbacks.sum() == 0
    # One ADMM iteration, no polishing: OSQP stops at "maximum iterations reached".
    monkeypatch.setitem(mpc_mod.OSQP_SETTINGS, "max_iter", 1)
    monkeypatch.setitem(mpc_mod.OSQP_SETTINGS, "polishing", False)
    ctrl._solvers.clear()
    before = ctrl.osqp_solves.copy()
    act, _ = ctrl.predict(obs)
    np.testing.assert_array_equal(ctrl.fallbacks, ctrl.osqp_solves - before)  # every OSQP row fell back
    rows = ctrl.fallbacks > 0
    assert rows.sum() > 5
    forces = ctrl.tau_applied @ B_PINV.T
    assert np.abs(forces).max() <= F_MAX + 1e-9 and np.abs(act).max() <= 1.0
    # The fallback is the previous plan's move for this period, projected and saturated.
    want = np.clip(planned[rows], -F_MAX, F_MAX) @ B.T
    for tau, w in zip(ctrl.tau_applied[rows], want):
        peak = np.abs(B_PINV @ w).max()
        np.testing.assert_allclose(tau, w * min(1.0, F_MAX / peak), atol=1e-9)


# ----------------------------------------------------------------------------------------------
# Gains


@pytest.mark.parametrize(
    ("name", "gains", "match"),
    [
        ("mpc", {"horizon": 0}, r"'horizon'.*\[1, 200\]"),
        ("mpc", {"horizon": 4, "moves": 5}, r"'moves' must be <= horizon = 4"),
        ("mpc", {"q_xy": -1.0}, "'q_xy'"),
        ("mpc", {"r": 0.0}, "'r'"),
        ("dobc_mpc", {"step": 0}, "'step'"),
        ("dobc_mpc", {"rate_horizon": -0.1}, "'rate_horizon'"),
        ("dobc_mpc", {"substeps": 0}, "'substeps'"),
        ("lqr", {"q_uv": float("nan")}, "'q_uv'"),
        ("lqr", {"tracking": 0.01}, r"'tracking' must be >= control_period / 2"),
        ("lqr", {"horizon": 5}, r"unknown gain\(s\) \['horizon'\] for controller 'lqr'"),
    ],
)
def test_bad_gains_raise_naming_the_gain(name: str, gains: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        baselines.make(name, None, **gains)


def test_state_round_trip_restores_integral_forces_and_observer() -> None:
    env = gym.make(ENV_ID, scenario="train_saturation")
    a = baselines.make("dobc_mpc", env)
    b = baselines.make("dobc_mpc", env)
    obs, _ = env.reset(seed=1)
    for _ in range(30):
        act, state = a.predict(obs)
        obs, *_ = env.step(act)
    act_a, _ = a.predict(obs)
    act_b, _ = b.predict(obs, state=state, episode_start=np.array([False]))
    np.testing.assert_array_equal(act_a, act_b)
    assert a.d_hat.shape == (1, 3) and np.abs(a.d_hat).max() > 0.1
    assert baselines.make("mpc", env).d_hat is None


# ----------------------------------------------------------------------------------------------
# Behaviour


def _final_error(name: str, disturbances: list, **gains: float) -> float:
    """Mean position error (m) over the last 2 s of a 20 s episode from (0, 0, 0) to (1, 0.5, 0.3)."""
    env = gym.make(ENV_ID, disturbances=disturbances, initial_pose=[0.0, 0.0, 0.0], target_pose=[1.0, 0.5, 0.3])
    ctrl = baselines.make(name, env, **gains)
    obs, _ = env.reset(seed=0)
    errs = []
    for _ in range(400):
        act, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(act)
        errs.append(np.hypot(*info["pose_error"][:2]))
        assert not term
    return float(np.mean(errs[-40:]))


#: Measured mean position errors over the last 2 s (m), nominal step / with a 0.3 m/s current:
#: lqr 3.0e-8 / 3.0e-8; mpc 3.6e-4 / 8.9e-3 (its integral, weighted 50 against q_xy = 1000, is
#: still closing in at 20 s); dobc_mpc 2.0e-3 / 9.7e-4 (the observer's chatter: z2 follows sign(.)
#: with gain l2; dobc_antsmc 6.0e-4 / 7.3e-4); mpc without integral - / 0.18.
SETTLED = {"lqr": (1e-6, 1e-6), "mpc": (1e-3, 2e-2), "dobc_mpc": (4e-3, 2e-3)}
CURRENT = [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.3, "direction": 0.6}]


@pytest.mark.parametrize("name", ["lqr", "mpc", "dobc_mpc"])
def test_nominal_step_settles(name: str) -> None:
    assert _final_error(name, []) < SETTLED[name][0]


@pytest.mark.parametrize("name", ["lqr", "mpc", "dobc_mpc"])
def test_constant_current_leaves_no_offset(name: str) -> None:
    # mpc and lqr through their integral, dobc_mpc through d_hat and the steady state it implies.
    assert _final_error(name, CURRENT) < SETTLED[name][1]


def test_mpc_without_integral_keeps_the_offset() -> None:
    assert 0.15 < _final_error("mpc", CURRENT, q_int_xy=0.0, q_int_psi=0.0) < 0.2


@pytest.mark.parametrize("name", ["lqr", "mpc", "dobc_mpc"])
def test_a_rows_episode_does_not_depend_on_the_batch(name: str) -> None:
    # The QP's linear terms and unconstrained minimisers are batched matrix products: a row's
    # episode must still be the same alone or among others (the leaderboard's rows for any --seeds).
    from ubvms_gym.eval.rollout import run

    make = lambda env: baselines.make(name, env)  # noqa: E731
    together = run(make, "test_saturation", [0, 1, 2, 3], env_kwargs={"action_mode": "wrench"})
    alone = run(make, "test_saturation", [2], env_kwargs={"action_mode": "wrench"})
    np.testing.assert_array_equal(together[2].reward, alone[0].reward)
    np.testing.assert_array_equal(together[2].pose, alone[0].pose)
