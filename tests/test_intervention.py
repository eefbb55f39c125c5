"""UBVMS-Intervention-v0: the arm inside the kernel, each check against an
independent computation (the station env, solve_ivp of ``arm.accel_with_arm``, the vacuum's fixed
centre of mass, single envs, a grasp by an explicit momentum balance)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ubvms_gym  # noqa: F401  (registers the env ids)
from ubvms_gym.sim import Simulation, TaskConfig
from ubvms_gym.sim import kernel as K
from ubvms_gym.sim.arm import accel_with_arm, arm_momentum
from ubvms_gym.sim.manipulation import B_DUR, B_Q, B_START, BLOCK, H_PICK, H_PMASS, N_HEADER, joint_series, row_size
from ubvms_gym.sim.params import NOMINAL_ARM

ENV_ID = "UBVMS-Intervention-v0"
REACHES = {"reaches": 3, "duration": [1.0, 1.5], "pause": [0.5, 1.0]}


def _run(sim: Simulation, steps: int) -> np.ndarray:
    """Step env 0 with the flippers still (wrench mode, zero wrench); its pose and velocity (steps + 1, 6)."""
    rows = [sim.state[0, :6].copy()]
    still = np.zeros((1, sim.config.action_dim))
    for _ in range(steps):
        sim.step(still)
        assert not sim.info_tau.any() and not sim.info_f.any()  # the flippers really are still
        rows.append(sim.state[0, :6].copy())
    return np.array(rows)


def _grasp(nu: np.ndarray, q: np.ndarray, qd: np.ndarray, m0: np.ndarray, before, after) -> np.ndarray:
    """nu after the grasp by the momentum balance, with dM of the held arm built column by column
    from ``arm_momentum`` (linear in nu)."""
    dm = np.column_stack([arm_momentum(e, q, np.zeros(4), after) - arm_momentum(np.zeros(3), q, np.zeros(4), after)
                          for e in np.eye(3)])  # fmt: skip
    g = arm_momentum(np.zeros(3), q, qd, after)
    return np.linalg.solve(m0 + dm, m0 @ nu + arm_momentum(nu, q, qd, before) - g)


def _reference(sim: Simulation, y0: np.ndarray, steps: int, grasp: bool = True) -> np.ndarray:
    """The same episode by solve_ivp (DOP853, rtol 1e-12) of ``accel_with_arm`` on the drawn
    schedule, one control period at a time (the joints' kinks fall inside periods), with the grasp
    at the first step boundary at or after the pick-up time."""
    cfg, plant, row = sim.config, sim.true_plant(0), sim.arm[0].copy()
    arm, dt = cfg.manipulator.arm, cfg.control_period
    m0 = np.diag(plant.as_array()[:3])

    def rhs(t: float, y: np.ndarray, held) -> list[float]:
        j = joint_series(row, arm, np.array([t]))[0]
        acc, _ = accel_with_arm(y[3:], np.zeros(3), np.r_[j[0:3], 0.0], np.r_[j[3:6], 0.0], np.r_[j[6:9], 0.0],
                                plant, held)  # fmt: skip
        c, s = np.cos(y[2]), np.sin(y[2])
        return [c * y[3] - s * y[4], s * y[3] + c * y[4], y[5], *acc]

    pick = row[H_PICK]
    pick_step = int(np.ceil(pick / dt - 1e-9)) if np.isfinite(pick) and grasp else -1
    y, held, out = y0.copy(), arm, [y0.copy()]
    for k in range(steps):
        if k == pick_step:
            j = joint_series(row, arm, np.array([k * dt]))[0]
            after = arm.replace(payload_mass=float(row[H_PMASS]))
            y[3:] = _grasp(y[3:], np.r_[j[0:3], 0.0], np.r_[j[3:6], 0.0], m0, arm, after)
            held = after
        y = solve_ivp(rhs, (k * dt, (k + 1) * dt), y, method="DOP853", rtol=1e-12, atol=1e-13, args=(held,)).y[:, -1]
        out.append(y.copy())
    return np.array(out)


def _sim(substeps: int, **manipulator) -> Simulation:
    cfg = TaskConfig.build(task="intervention", manipulator={**REACHES, **manipulator}, disturbances=[],
                           action_mode="wrench", initial_pose=[0.1, -0.2, 0.3], substeps=substeps)  # fmt: skip
    sim = Simulation(cfg, 1, None, 400, False)
    sim.rng[0] = 7
    sim.reset()
    return sim


def test_stowed_and_still_arm_equals_the_station_env_bit_for_bit() -> None:
    # No reach drawn: the arm's terms are exactly 0 (arm.py pins it), and no uniform is drawn, so
    # the default Gauss-Markov current's step draws come from the same stream as the station's.
    kw = {"action_mode": "flipper", "plant_perturbation": 0.2}
    station = gym.make("UBVMS-Station-v0", **kw)
    arm = gym.make(ENV_ID, manipulator={"reaches": 0, "payload_probability": 1.0}, **kw)
    for seed in (3, 11):
        o_s, i_s = station.reset(seed=seed)
        o_a, i_a = arm.reset(seed=seed)
        assert o_a.shape == (24,) and o_s.tobytes() == o_a[:15].tobytes()
        actions = np.random.default_rng(seed).uniform(-1, 1, (120, 16)).astype(np.float32)
        for a in actions:
            o_s, r_s, t_s, tr_s, i_s = station.step(a)
            o_a, r_a, t_a, tr_a, i_a = arm.step(a)
            assert o_s.tobytes() == o_a[:15].tobytes() and r_s == r_a and (t_s, tr_s) == (t_a, tr_a)
            for key in i_s:
                assert np.asarray(i_s[key]).tobytes() == np.asarray(i_a[key]).tobytes(), key
            assert not i_a["arm_wrench"].any()
            np.testing.assert_array_equal(o_a[15:], np.float32([0.0, -np.pi / 2, np.pi / 2, 0, 0, 0,
                                                               0.0, -np.pi / 2, np.pi / 2]))  # fmt: skip


@pytest.mark.parametrize("payload", [0.0, 1.0])
def test_kernel_rollout_equals_solve_ivp_of_the_same_schedule(payload: float) -> None:
    # 8 s: three reaches of 1-1.5 s with pauses, a 2 kg payload grasped at the end of one of them.
    steps = 160
    errs = {}
    for substeps in (10, 20):
        sim = _sim(substeps, payload_probability=payload, payload_mass=2.0)
        got = _run(sim, steps)
        want = _reference(sim, got[0], steps)
        errs[substeps] = np.abs(got - want).max(axis=0)
    excursion = np.abs(want - want[0]).max(axis=0)  # about 1.5 cm, 1.6 cm, 0.063 rad; 1.9 cm/s, 1.5 cm/s, 0.13 rad/s
    # Measured at 20 substeps (h = 2.5 ms): 1.3e-8 m, 2.4e-8 m, 2.2e-7 rad, 2.6e-8 m/s, 1.5e-8 m/s,
    # 1.6e-7 rad/s, 3e-7 to 2e-6 of the excursion; halving h shrinks it 5-8x (RK4's order 4 meets
    # the minimum-jerk profile's jump in jerk at each reach's ends).
    assert np.all(errs[20] < 1e-5 * excursion), errs[20] / excursion
    assert np.all(errs[10] > 4.0 * errs[20]), errs[10] / errs[20]
    assert np.isfinite(sim.arm[0, H_PICK]) == bool(payload)
    if payload:  # the payload matters: the reference without it is off by 900-9000 times the error
        off = np.abs(got - _reference(sim, got[0], steps, grasp=False)).max(axis=0)
        assert np.all(off > 100.0 * errs[20]), off / errs[20]


def test_grasp_conserves_the_systems_momentum() -> None:
    # The kernel's grasp against the momentum balance written with arm_momentum and numpy's solve,
    # at random velocities and poses, the joints at rest and moving.
    rng = np.random.default_rng(4)
    arm = NOMINAL_ARM
    m0 = np.array([30.0, 50.0, 4.0])
    for _ in range(20):
        nu = rng.uniform(-0.3, 0.3, 3)
        q = np.r_[rng.uniform(-1.2, 1.2), rng.uniform(-0.6, 0.4), rng.uniform(0.0, 1.2), 0.0]
        qd = np.r_[rng.uniform(-1, 1, 3), 0.0] * rng.integers(0, 2)
        mass = rng.uniform(0.5, 2.0)
        after = arm.replace(payload_mass=mass)
        want = _grasp(nu, q, qd, np.diag(m0), arm, after)
        got = K.grasp(*nu, *m0, (*q[:3], *qd[:3], 0.0, 0.0, 0.0), mass + arm.payload_added_mass, arm.as_array())
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
        # and the momentum about the body origin is the same before and after
        before_p = np.diag(m0) @ nu + arm_momentum(nu, q, qd, arm)
        after_p = np.diag(m0) @ np.array(got) + arm_momentum(np.array(got), q, qd, after)
        np.testing.assert_allclose(after_p, before_p, rtol=1e-12, atol=1e-14)


def test_schedule_is_drawn_within_its_ranges_and_chained() -> None:
    man = {"reaches": 5, "targets": [[-1.0, 1.0], -0.2, [0.1, 0.9]], "duration": [1.0, 2.0], "pause": [0.5, 3.0]}
    cfg = TaskConfig.build(task="intervention", manipulator=man, disturbances=[])
    sim = Simulation(cfg, 64, None, 400, False)
    sim.rng[:] = np.arange(64, dtype=np.uint64) * 7919
    sim.reset()
    assert sim.arm.shape == (64, row_size(5))
    blocks = sim.arm[:, N_HEADER:].reshape(64, 5, BLOCK)
    start, dur, q = blocks[:, :, B_START], blocks[:, :, B_DUR], blocks[:, :, B_Q : B_Q + 3]
    assert np.all((dur >= 1.0) & (dur < 2.0))
    gaps = start - np.c_[np.zeros(64), (start + dur)[:, :-1]]  # the pauses
    assert np.all((gaps >= 0.5 - 1e-12) & (gaps < 3.0 + 1e-12))
    assert np.all((q[:, :, 0] >= -1.0) & (q[:, :, 0] < 1.0)) and np.all(q[:, :, 1] == -0.2)
    assert np.all((q[:, :, 2] >= 0.1) & (q[:, :, 2] < 0.9))
    # The joints at reach k's start are reach k-1's target, at rest; just past its end its own, at rest.
    arm = cfg.manipulator.arm
    for i in (0, 17):
        for k in range(1, 5):
            j0, j1 = joint_series(sim.arm[i], arm, np.array([start[i, k], start[i, k] + dur[i, k] + 1e-9]))
            np.testing.assert_array_equal(j0[:3], q[i, k - 1])
            np.testing.assert_array_equal(j1[:3], q[i, k])
            assert not j0[3:6].any() and not j1[3:6].any()


def test_vacuum_centre_of_mass_stays_fixed_through_the_kernel() -> None:
    # No added mass, damping, drag or current, m1 = m2 = the system's dry mass, flippers still:
    # nothing acts on the system from outside, so its centre of mass cannot move.
    plant = {"m1": 45.0, "m2": 45.0, "m6": 3.0, "d1": 0.0, "d2": 0.0, "d6": 0.0, "dq1": 0.0, "dq2": 0.0, "dq6": 0.0}
    arm = {"added_masses": [0.0, 0.0, 0.0], "drag_coefficient": 0.0}
    drift = {}
    for substeps in (20, 40):
        cfg = TaskConfig.build(task="intervention", plant=plant, disturbances=[], action_mode="wrench",
                               substeps=substeps, manipulator={**REACHES, "reaches": 4, "arm": arm})  # fmt: skip
        sim = Simulation(cfg, 1, None, 400, False)
        sim.rng[0] = 5
        sim.reset()
        com0 = sim.info_com[0].copy()
        coms, pos = [], []
        for _ in range(200):  # 10 s
            sim.step(np.zeros((1, 3)))
            coms.append(sim.info_com[0].copy())
            pos.append(sim.state[0, :2].copy())
        drift[substeps] = np.abs(np.array(coms) - com0).max()
        excursion = np.abs(np.array(pos) - pos[0]).max()
    # The vehicle moves 5.8 mm against the arm; the centre of mass of vehicle and arm moves by RK4's
    # error only (measured 5.0e-7 m at h = 2.5 ms, 4.6e-8 m at 1.25 ms, 1.8e-8 m at 0.625 ms).
    assert excursion > 5e-3, excursion
    assert drift[20] < 2e-4 * excursion, (drift, excursion)
    assert drift[40] < drift[20] / 4.0, drift


def test_vector_env_sub_envs_equal_single_envs() -> None:
    n = 4
    man = {"reaches": 6, "duration": [0.5, 1.0], "pause": [0.2, 0.6], "payload_probability": 0.7}
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", manipulator=man,
                        max_episode_steps=60)  # fmt: skip
    obs_v, info_v = venv.reset(seed=20)
    actions = np.random.default_rng(2).uniform(-1, 1, (90, n, 16)).astype(np.float32)
    vec = [(obs_v, None, info_v)]
    for a in actions:
        o, r, _, _, info = venv.step(a)
        vec.append((o, r, info))
    for i in range(n):
        env = gym.make(ENV_ID, manipulator=man, max_episode_steps=60)
        obs, info = env.reset(seed=20 + i)
        np.testing.assert_array_equal(obs, vec[0][0][i])
        done = False
        for k, a in enumerate(actions):
            if done:  # the vector env's next step resets this sub-env (autoreset NEXT_STEP)
                break
            obs, rew, term, trunc, info = env.step(a[i])
            o_v, r_v, info_v = vec[k + 1]
            np.testing.assert_array_equal(obs, o_v[i])
            assert rew == r_v[i]
            np.testing.assert_array_equal(info["arm_wrench"], info_v["arm_wrench"][i])
            np.testing.assert_array_equal(info["system_com"], info_v["system_com"][i])
            done = term or trunc


def test_arm_moves_the_vehicle_and_reports_its_wrench() -> None:
    env = gym.make(ENV_ID, manipulator={"reaches": 2, "duration": 1.0, "pause": 0.5}, disturbances=[],
                   action_mode="wrench")  # fmt: skip
    env.reset(seed=1)
    wrenches = [env.step(np.zeros(3, dtype=np.float32))[4]["arm_wrench"] for _ in range(60)]
    peak = np.abs(wrenches).max(axis=0)
    # A 1 s reach pulls a few newtons (docs/manipulator.md's table): clearly there, clearly bounded.
    assert np.all(peak > 0.05) and np.all(peak < 20.0), peak
    assert not np.any(wrenches[:9]), "the first pause (0.5 s = 10 steps) leaves the arm still"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"manipulator": {"reaches": 40}}, "manipulator.reaches must be an integer in [0, 32], got 40"),
        ({"manipulator": {"reaches": 1.5}}, "manipulator.reaches"),
        ({"manipulator": {"duration": [2.0, 1.0]}}, "manipulator.duration range needs low <= high"),
        ({"manipulator": {"pause": 0.05}}, "manipulator.pause must be at least 0.1 s"),
        ({"manipulator": {"speed": 1}}, "manipulator has unknown key(s) ['speed']"),
        ({"manipulator": {"targets": [0.0, 0.0]}}, "manipulator.targets must be [q1, q2, q3] (rad)"),
        ({"manipulator": {"payload_probability": 1.5}}, "manipulator.payload_probability must be a probability"),
        ({"manipulator": {"payload_mass": -1.0}}, "manipulator.payload_mass"),
        ({"manipulator": {"arm": {"payload_mass": 1.0}}}, "arm.payload_mass must be 0"),
        ({"manipulator": {"pause": 0.3}, "control_period": 0.4, "substeps": 40},
         "manipulator.pause must be at least one control period (0.4 s)"),
        ({"reference": {"type": "circle", "radius": 1.0, "speed": 0.1}}, "reference is a keyword of UBVMS-Track-v0"),
    ],
)  # fmt: skip
def test_validation_names_the_key(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError) as exc:
        gym.make(ENV_ID, **kwargs)
    assert message in str(exc.value)


def test_manipulator_is_not_a_station_or_track_keyword() -> None:
    for env_id in ("UBVMS-Station-v0", "UBVMS-Track-v0"):
        with pytest.raises(ValueError, match="manipulator is a keyword of UBVMS-Intervention-v0"):
            gym.make(env_id, manipulator={})


def test_threaded_build_equals_the_serial_one() -> None:
    # threads=True: the adaptive build, which runs the prange build at its first call and in its probes.
    man = {"reaches": 5, "duration": [0.5, 1.0], "pause": [0.2, 0.6], "payload_probability": 0.5}
    out = []
    for threads in (False, True):
        venv = gym.make_vec(ENV_ID, num_envs=300, vectorization_mode="vector_entry_point", manipulator=man,
                            threads=threads, max_episode_steps=50)  # fmt: skip
        venv.reset(seed=3)
        actions = np.random.default_rng(0).uniform(-1, 1, (70, 300, 16)).astype(np.float32)
        out.append([venv.step(a) for a in actions])
    for (o0, r0, _, _, i0), (o1, r1, _, _, i1) in zip(*out):
        assert o0.tobytes() == o1.tobytes() and r0.tobytes() == r1.tobytes()
        assert i0["arm_wrench"].tobytes() == i1["arm_wrench"].tobytes()


def test_gymnasium_env_checker_passes() -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, manipulator={"reaches": 2, "payload_probability": 1.0}).unwrapped
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (24,)
