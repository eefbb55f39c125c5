"""Baselines: the paper's observer and sliding-mode laws, the controllers' predict contract, claims C1-C4."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import baselines
import ubvms_gym  # noqa: F401  (registers the env)
from baselines import controllers as ctrl_mod
from baselines import reproduce
from baselines.laws import antsmc_law, cbrt, ntsmc_law, real_power
from ubvms_gym.eval.rounding import quantise
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.flippers import pseudo_inverse, wrench_to_flipper_action_batch
from ubvms_gym.sim.params import NOMINAL_FLIPPERS

ENV_ID = "UBVMS-Station-v0"
OBLIQUE = [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.5, "direction": 0.6}]


def _rollout(env: gym.Env, ctrl: baselines.Controller, seed: int, steps: int | None = None) -> dict[str, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out: dict[str, list[Any]] = {"err": [], "act": [], "obs": [obs]}
    k = 0
    while steps is None or k < steps:
        act, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(act)
        out["err"].append(info["pose_error"])
        out["act"].append(act)
        out["obs"].append(obs)
        k += 1
        if term or trunc:
            break
    return {key: np.array(v) for key, v in out.items()}


# ----------------------------------------------------------------------------------------------
# Registry and gains


def test_registry_lists_controllers_and_rejects_unknown_names_and_gains() -> None:
    assert baselines.available() == [
        "dobc_antsmc",
        "antsmc",
        "dobc_ntsmc",
        "pid",
        "zero",
        "dobc_antsmc_bl",
        "lqr",
        "mpc",
        "dobc_mpc",
        "dobc_mpc_ripple",
        "dobc_mpc_sst",
        "dobc_arm_ff",
    ]
    assert "dobc_arm_ff" not in baselines.available("station")  # the intervention task's only
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match=r"unknown controller 'ilqr'.*dobc_antsmc.*zero"):
        baselines.make("ilqr", env)
    with pytest.raises(ValueError, match=r"unknown gain\(s\) \['kk'\].*'beta'.*'boundary_layer'"):
        baselines.make("dobc_antsmc", env, kk=1.0)
    with pytest.raises(ValueError, match=r"unknown gain\(s\) \['k'\] for controller 'zero'"):
        baselines.make("zero", env, k=1.0)
    with pytest.raises(ValueError, match="odd"):
        baselines.make("antsmc", env, p=4, q=3)
    with pytest.raises(ValueError, match="eta"):
        baselines.make("dobc_ntsmc", env, eta=-1.0)
    g = baselines.make("dobc_antsmc", env).gains
    paper = {"beta": 0.5, "p": 5, "q": 3, "k": 7.0, "eta": 0.5, "l0": 6.0, "l1": 4.0, "l2": 1.0, "boundary_layer": 0.0}
    assert {k: getattr(g, k) for k in paper} == paper


def test_config_is_found_on_single_vector_and_sb3_envs_and_wrappers() -> None:
    from stable_baselines3.common.vec_env import VecMonitor

    from ubvms_gym.envs.sb3 import SB3VecEnv

    single = gym.make(ENV_ID, action_mode="wrench", control_period=0.04, substeps=4)
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", action_mode="wrench")
    sb3 = VecMonitor(SB3VecEnv(num_envs=2, thrust_model="flapping"))
    assert baselines.make("pid", single).dt == 0.04
    assert baselines.make("pid", venv).action_mode == "wrench"
    assert baselines.make("pid", sb3).model_index == 1
    assert baselines.make("pid", TaskConfig.build()).action_mode == "flipper"
    with pytest.raises(ValueError, match="TaskConfig"):
        baselines.make("pid", object())


# ----------------------------------------------------------------------------------------------
# Laws (paper eq. 7, 10-12)


def test_fractional_powers_are_real_odd_and_even_roots() -> None:
    assert real_power(-8.0, 1, 3) == pytest.approx(-2.0, rel=1e-14)
    assert real_power(-8.0, 2, 3) == pytest.approx(4.0, rel=1e-14)  # p/q - 1 = 2/3: even, positive
    assert real_power(-8.0, 5, 3) == pytest.approx(-32.0, rel=1e-14)
    assert real_power(-32.0, 3, 5) == pytest.approx(-8.0, rel=1e-14)
    xs = np.concatenate([np.geomspace(1e-300, 1e300, 2001), [0.0, 5e-324, 1.7e308]])
    got = np.array([cbrt(x) for x in xs])
    np.testing.assert_allclose(got, np.cbrt(xs), rtol=2e-14, atol=0.0)


@pytest.mark.parametrize("law", [antsmc_law, ntsmc_law])
def test_sliding_surface_obeys_the_papers_reaching_law(law: Any) -> None:
    # Channel x1' = x2 + d, x2' = f + tau_M, constant target 0: by paper eq. 12 the law makes
    # s' = -(p / beta q) |e2 - d_hat|^(p/q - 1) (k s + eta sign s) - L (d - d_hat).
    beta, p, q, k, eta = 0.5, 5, 3, 7.0, 0.5
    rng = np.random.default_rng(3)
    h = 1e-7
    for _ in range(50):
        x1, x2, f, d, d_hat = rng.uniform(-1.5, 1.5, 5)
        if abs(-x2 - d_hat) < 0.05:
            continue
        tau_m, s = law(-x1, -x2, d_hat, 0.0, f, 0.0, beta, p, q, k, eta, 0.0)
        x1n, x2n = x1 + h * (x2 + d), x2 + h * (f + tau_m)
        _, s_new = law(-x1n, -x2n, d_hat, 0.0, f, 0.0, beta, p, q, k, eta, 0.0)
        e1, a = -x1, -x2 - d_hat
        big_l = 1.0 if law is ntsmc_law else (1 + e1**2) ** (p / q - 1) * (1 + 2 * p / q * e1 * math.atan(e1))
        want = -(p / (beta * q)) * abs(a) ** (p / q - 1) * (k * s + eta * math.copysign(1.0, s)) - big_l * (d - d_hat)
        assert (s_new - s) / h == pytest.approx(want, rel=2e-4, abs=2e-4)


def _synthetic_obs(t: float, x: float, u: float, psi: float = 0.0, r: float = 0.0) -> np.ndarray:
    obs = np.zeros(15, dtype=np.float32)
    obs[[0, 2, 3, 5]] = (x, psi, u, r)
    return obs


@pytest.mark.parametrize("kind", ["constant", "sinusoid"])
def test_observer_converges_in_finite_time_and_follows_a_slow_sinusoid(kind: str) -> None:
    # x1' = w + d sampled every 0.05 s; w (measured) = 0.2 cos(0.7 t) is known to the observer.
    ctrl = baselines.make("dobc_antsmc", TaskConfig.build(action_mode="wrench"))
    dt, ts = 0.05, np.arange(0.0, 8.0 + 1e-9, 0.05)
    if kind == "constant":  # d = 0.5 from 1 s on
        d = np.where(ts >= 1.0, 0.5, 0.0)
        x = 0.2 / 0.7 * np.sin(0.7 * ts) + 0.5 * np.maximum(ts - 1.0, 0.0)
    else:  # d = 0.5 sin(0.5 t): d'' <= 0.125, inside the observer's l2 = 1
        d = 0.5 * np.sin(0.5 * ts)
        x = 0.2 / 0.7 * np.sin(0.7 * ts) + 1.0 - np.cos(0.5 * ts)
    err = []
    for t, xk in zip(ts, x):
        ctrl.predict(_synthetic_obs(t, xk, 0.2 * math.cos(0.7 * t)))
        err.append(ctrl.d_hat[0, 0])
    err = np.abs(np.array(err) - d)
    assert dt == ctrl.dt
    if kind == "constant":
        assert err[(ts > 0.3) & (ts < 1.0)].max() < 0.01  # quiet before the onset
        converged = ts[np.flatnonzero(err >= 0.005)[-1] + 1]
        assert 1.0 < converged < 1.6  # finite time: within 0.6 s of the step, then stays
        assert err[ts > 1.6].max() < 0.005
    else:
        assert err[ts > 2.0].max() < 0.01


def test_heading_observer_sees_through_the_wrap_at_pi() -> None:
    # psi' = r + d_psi with r = 1 rad/s measured and d_psi = 0.2 rad/s: psi wraps every ~5 s.
    ctrl = baselines.make("dobc_antsmc", TaskConfig.build(action_mode="wrench"))
    for t in np.arange(0.0, 12.0, 0.05):
        psi = math.remainder(2.5 + 1.2 * t, 2 * math.pi)
        ctrl.predict(_synthetic_obs(t, 0.0, 0.0, psi=psi, r=1.0))
        if t > 2.0:
            assert abs(ctrl.d_hat[0, 2] - 0.2) < 0.01, t


# ----------------------------------------------------------------------------------------------
# Closed loop


@pytest.mark.parametrize("action_mode", ["wrench", "flipper"])
def test_dobc_antsmc_holds_x_y_psi_at_once_under_an_oblique_current(action_mode: str) -> None:
    # 0.5 m/s at 0.6 rad from x, random start pose, 20 s; judged over the last 5 s. With the paper's
    # sign(s) the flippers chatter at full scale and the direction-preserving saturation leaves the
    # heading ~0.054 rad off; the documented boundary layer removes both.
    env = gym.make(ENV_ID, action_mode=action_mode, disturbances=OBLIQUE)
    for phi, tol_xy, tol_psi in ((0.0, 0.01, 0.07), (0.03, 0.002, 0.005)):
        ctrl = baselines.make("dobc_antsmc", env, boundary_layer=phi)
        r = _rollout(env, ctrl, seed=1)
        assert len(r["err"]) == 400  # no early termination
        late = r["err"][-100:]
        assert np.hypot(late[:, 0], late[:, 1]).max() < tol_xy
        assert np.abs(late[:, 2]).max() < tol_psi
        np.testing.assert_allclose(ctrl.d_hat[0], [0.5 * math.cos(0.6), 0.5 * math.sin(0.6), 0.0], atol=0.01)


def test_pid_integral_removes_the_offset_of_a_constant_current() -> None:
    env = gym.make(ENV_ID, action_mode="wrench", disturbances=[{**OBLIQUE[0], "magnitude": 0.3}])
    r = _rollout(env, baselines.make("pid", env), seed=2)
    late = r["err"][-100:]
    assert np.hypot(late[:, 0], late[:, 1]).max() < 0.01
    assert np.abs(late[:, 2]).max() < 0.01


def test_both_action_modes_give_the_same_trajectory() -> None:
    runs = [
        _rollout(
            gym.make(ENV_ID, scenario="paper_s1", action_mode=m),
            baselines.make("dobc_antsmc", gym.make(ENV_ID, action_mode=m)),
            0,
        )
        for m in ("wrench", "flipper")
    ]
    np.testing.assert_allclose(runs[0]["err"], runs[1]["err"], atol=1e-6)


def test_zero_controller_keeps_flippers_still() -> None:
    env = gym.make(ENV_ID, action_mode="flipper")
    ctrl = baselines.make("zero", env)
    obs, _ = env.reset(seed=0)
    act, state = ctrl.predict(obs)
    still = wrench_to_flipper_action_batch(
        np.zeros((1, 3)), 0, pseudo_inverse(NOMINAL_FLIPPERS.allocation_matrix()), NOMINAL_FLIPPERS.as_array()
    )[0]
    np.testing.assert_array_equal(act, still.astype(np.float32))
    assert state is None
    _, _, _, _, info = env.step(act)
    np.testing.assert_array_equal(info["wrench"], 0.0)


# ----------------------------------------------------------------------------------------------
# Claims (SPEC 7), through baselines.reproduce


@pytest.fixture(scope="module")
def claims(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("reproduction")
    return reproduce.reproduce(out, verbose=False), out


def test_reproduction_writes_the_six_figures_and_both_claim_files(claims: tuple[dict[str, Any], Path]) -> None:
    data, out = claims
    for fname, *_ in reproduce.FIGURES:
        assert (out / fname).stat().st_size > 10_000
    assert (out / "claims.md").read_text() == reproduce.claims_markdown(data)
    assert not list(out.glob(".*")), "a temporary file of an atomic write was left behind"
    assert {"C1", "C2", "C3", "C4"} == set(data["claims"])


def test_the_committed_reproduction_is_what_this_code_writes(claims: tuple[dict[str, Any], Path]) -> None:
    """docs/reproduction/claims.json and claims.md byte for byte (``make reproduce`` writes them; the
    figures are left out: matplotlib draws them). The same on an AVX2 CPU without AVX-512 and on one
    without AVX2, emulated, since the MPC's set-up is portable (docs/leaderboard.md, "Rounding")."""
    _, out = claims
    committed = Path(__file__).resolve().parents[1] / "docs" / "reproduction"
    for name in ("claims.json", "claims.md"):
        assert (out / name).read_bytes() == (committed / name).read_bytes(), f"{committed / name}: run make reproduce"


def test_claim_c1_dobc_returns_before_the_current_stops_and_antsmc_keeps_an_offset(
    claims: tuple[dict[str, Any], Path],
) -> None:
    c1 = claims[0]["claims"]["C1"]
    # Saturation-limited: no controller can stay below ~0.31 m (SPEC 7), so the peak is near it.
    assert 0.31 <= c1["dobc_antsmc_max_dev"] < 0.36
    assert 7.0 < c1["dobc_antsmc_recovery_time"] <= 8.2
    assert c1["antsmc_recovery_time"] is None and c1["antsmc_offset_at_end"] > 0.4
    assert c1["pass"]


def test_claim_c2_antsmc_faster_and_closer_than_ntsmc_with_larger_input(claims: tuple[dict[str, Any], Path]) -> None:
    c2 = claims[0]["claims"]["C2"]
    a, n = "dobc_antsmc", "dobc_ntsmc"
    assert c2["settle_time_initial"][a] < c2["settle_time_initial"][n] < 3.6
    assert c2["recovery_time"][a] < c2["recovery_time"][n] <= 8.2
    assert c2["max_dev_disturbance"][a] < c2["max_dev_disturbance"][n]
    assert c2["peak_tau_command"][a] > 2.0 * c2["peak_tau_command"][n]
    assert c2["pass"]


def test_claim_c3_observer_converges_on_s1_and_follows_s2(claims: tuple[dict[str, Any], Path]) -> None:
    c3 = claims[0]["claims"]["C3"]
    assert c3["s1_convergence_after_onset"] <= 0.5
    assert c3["s1_max_error_after_convergence"] < 0.02
    assert c3["s2_rms_error"] < 0.015 and c3["s2_max_error"] < 0.03
    assert c3["pass"]


def test_claim_c4_dobc_cuts_the_sinusoid_deviation_and_beats_ntsmc(claims: tuple[dict[str, Any], Path]) -> None:
    c4 = claims[0]["claims"]["C4"]
    dev, iae, settle = c4["max_dev_steady"], c4["iae"], c4["settle_time_initial"]
    assert dev["dobc_antsmc"] < 0.005 < 0.3 < dev["antsmc"]
    assert iae["dobc_antsmc"] < 0.5 * iae["antsmc"]
    assert iae["dobc_antsmc"] < iae["dobc_ntsmc"]
    assert settle["dobc_antsmc"] < settle["dobc_ntsmc"]
    assert c4["pass"]


def test_reproduction_numbers_are_the_metrics_module_s(claims: tuple[dict[str, Any], Path]) -> None:
    from ubvms_gym.eval import metrics

    tr = reproduce.run_episode("paper_s1", "dobc_antsmc", "wrench")
    m = claims[0]["metrics"]["paper_s1"]["dobc_antsmc"]
    assert m == reproduce.metrics("paper_s1", tr)
    # each number quantised to 6 significant digits, then rounded to its report's decimals
    q = metrics.evaluate(tr)
    assert m["iae"] == round(quantise(metrics.iae(tr)), 4) == round(quantise(q["iae"]), 4)  # the leaderboard's IAE
    assert (
        m["recovery_after_onset"] == round(quantise(metrics.recovery_time(tr)), 3) == round(quantise(q["recovery"]), 3)
    )
    # One instant, counted from the onset or from the peak.
    assert m["recovery_time"] == pytest.approx(4.5 + m["recovery_after_onset"], abs=1e-9)
    assert m["recovery_time"] == pytest.approx(m["time_of_max_dev"] + m["recovery_after_peak"], abs=1e-9)
    # The commanded wrench is recorded before saturation: far above the realised 28.3 N.
    cmd = tr.policy_data["tau_command"]
    assert cmd.shape == (240, 3) and m["peak_tau_command"] == round(quantise(np.abs(cmd[:, 0]).max()), 2) > 100.0
    assert reproduce.TOL_POSITION is metrics.TOLERANCE


# ----------------------------------------------------------------------------------------------
# predict contract


def _vector_obs(n: int, seed: int, steps: int, **task: Any) -> list[np.ndarray]:
    """Observation batches of a vector env driven by a PID (any reasonable closed loop will do)."""
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", disturbances=OBLIQUE, **task)
    pid = baselines.make("pid", venv)
    obs, _ = venv.reset(seed=seed)
    seq = [obs]
    for _ in range(steps):
        act, _ = pid.predict(obs)
        obs, *_ = venv.step(act)
        seq.append(obs)
    return seq


@pytest.mark.parametrize("name", baselines.available("station"))
def test_batch_predict_equals_predict_on_each_row_alone(name: str) -> None:
    seq = _vector_obs(4, 5, 30)
    env = gym.make(ENV_ID)
    batch = baselines.make(name, env)
    rows = [baselines.make(name, env) for _ in range(4)]
    for obs in seq:
        act, _ = batch.predict(obs)
        assert act.shape == (4, 16) and act.dtype == np.float32
        for i, c in enumerate(rows):
            np.testing.assert_array_equal(act[i], c.predict(obs[i])[0])


def test_threaded_kernels_match_the_serial_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    seq = _vector_obs(6, 9, 20, action_mode="wrench")
    env = gym.make(ENV_ID, action_mode="wrench")
    for name in ("dobc_antsmc", "pid"):
        serial = baselines.make(name, env)
        ref = [serial.predict(o)[0] for o in seq]
        monkeypatch.setattr(ctrl_mod, "PARALLEL_FROM", 1)
        threaded = baselines.make(name, env)
        np.testing.assert_array_equal(np.array(ref), np.array([threaded.predict(o)[0] for o in seq]))
        monkeypatch.undo()


def test_episode_start_resets_only_the_rows_it_marks() -> None:
    seq = _vector_obs(3, 7, 25, action_mode="wrench")
    env = gym.make(ENV_ID, action_mode="wrench")
    batch = baselines.make("dobc_antsmc", env)
    for obs in seq[:-1]:
        batch.predict(obs)
    before = batch.d_hat
    act, state = batch.predict(seq[-1], episode_start=np.array([False, True, False]))
    # Row 1 restarted: same action and estimate as a fresh controller on that observation.
    fresh = baselines.make("dobc_antsmc", env)
    np.testing.assert_array_equal(act[1], fresh.predict(seq[-1][1])[0])
    np.testing.assert_array_equal(batch.d_hat[1], 0.0)
    # Rows 0 and 2 continued: as an uninterrupted controller.
    cont = baselines.make("dobc_antsmc", env)
    for obs in seq:
        ref, _ = cont.predict(obs)
    np.testing.assert_array_equal(act[[0, 2]], ref[[0, 2]])
    assert np.abs(before[[0, 2]]).max() > 0.1  # the rows kept had a real estimate to keep
    assert state.shape == (3, 15)


def test_returned_state_restores_the_observer_and_sb3_evaluate_policy_runs() -> None:
    from stable_baselines3.common.evaluation import evaluate_policy

    from ubvms_gym.envs.sb3 import SB3VecEnv

    seq = _vector_obs(2, 3, 20, action_mode="wrench")
    env = gym.make(ENV_ID, action_mode="wrench")
    a = baselines.make("dobc_antsmc", env)
    for obs in seq[:10]:
        _, state = a.predict(obs)
    b = baselines.make("dobc_antsmc", env)
    b.predict(seq[0])
    for obs in seq[10:]:
        act_a, _ = a.predict(obs)
        act_b, state = b.predict(obs, state=state)
        np.testing.assert_array_equal(act_a, act_b)
    venv = SB3VecEnv(num_envs=2, scenario="paper_s1", action_mode="wrench")
    mean, _ = evaluate_policy(baselines.make("dobc_antsmc", venv), venv, n_eval_episodes=2, warn=False)
    assert -4.5 < mean < -2.0  # 12 s of S1 (the zero wrench scores about -9.3)


@pytest.mark.parametrize("name", baselines.available("station"))
def test_controllers_never_read_the_true_plant(name: str) -> None:
    # The same observations give the same actions whatever plant the env simulates.
    seq = _vector_obs(2, 4, 30)
    nominal = baselines.make(name, gym.make(ENV_ID))
    perturbed_env = gym.make(ENV_ID, plant={"m1": 90.0, "d1": 45.0, "m6": 2.0, "dq1": 60.0}, plant_perturbation=0.5)
    perturbed = baselines.make(name, perturbed_env)
    for obs in seq:
        np.testing.assert_array_equal(nominal.predict(obs)[0], perturbed.predict(obs)[0])


def test_predict_rejects_bad_shapes() -> None:
    ctrl = baselines.make("dobc_antsmc", gym.make(ENV_ID))
    with pytest.raises(ValueError, match=r"shape \(15,\) or \(n, 15\)"):
        ctrl.predict(np.zeros(14))
    ctrl.predict(np.zeros((2, 15)))
    with pytest.raises(ValueError, match="state must have shape"):
        ctrl.predict(np.zeros((2, 15)), state=np.zeros((3, 15)))
