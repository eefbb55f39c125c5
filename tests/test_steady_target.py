"""``dobc_mpc_sst``'s steady-state target against hand computations, a brute force and SciPy.

The steady wrench is written out here from the nominal parameters (``tau_s = D nu + C(nu) nu``,
``C(nu) nu = [-m2 v r, m1 u r, (m2 - m1) u v]``), not taken from ``baselines.steady_target``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import scipy.optimize

import baselines
import ubvms_gym  # noqa: F401  (registers the env)
from baselines.steady_target import W_DRIFT, W_HEADING, SteadyTarget
from ubvms_gym.eval.rollout import run
from ubvms_gym.sim.params import NOMINAL_FLIPPERS, NOMINAL_PLANT

PLANT = NOMINAL_PLANT.as_array().reshape(1, -1)
M1, M2, M6, D1, D2, D6 = (float(PLANT[0, k]) for k in range(6))
B = NOMINAL_FLIPPERS.allocation_matrix()
B_PINV = np.linalg.pinv(B)
F_MAX = NOMINAL_FLIPPERS.f_max


def _tau(nu: np.ndarray) -> np.ndarray:
    """The nominal steady wrench of body velocity ``nu``, by hand (N, N, N m)."""
    u, v, r = nu
    return np.array([D1 * u - M2 * v * r, D2 * v + M1 * u * r, D6 * r + (M2 - M1) * u * v])


def _forces(delta: float, drift: np.ndarray, d: np.ndarray, psi_d: float) -> np.ndarray:
    """``B^+ tau_s`` at heading ``psi_d + delta`` and drift ``drift`` (body frame) against ``d`` (earth)."""
    psi = psi_d + delta
    c, s = math.cos(psi), math.sin(psi)
    d_b = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    return B_PINV @ _tau(-d_b + drift)


def _target() -> SteadyTarget:
    t = SteadyTarget(PLANT, B_PINV, F_MAX, 1.0, math.pi / 4)
    t.resize(1)
    return t


def test_current_beyond_capacity_along_the_surge_axis() -> None:
    # 1.5 m/s from ahead (earth -x at psi_d = 0): holding takes D1 * 1.5 = 37.5 N of surge, the four
    # flippers give 4 * 10 cos 45 deg = 28.28 N. Turning only loses surge capacity (the body axis is
    # the best heading) and no yaw moment arises (v = 0), so the target keeps the heading and drifts
    # at 28.28 / D1 - 1.5 m/s, every flipper at 10 N.
    d = np.array([-1.5, 0.0, 0.0])
    delta, drift = _target().solve(0, d, 0.0, 0.0)
    u_max = 4 * F_MAX * math.cos(math.pi / 4) / D1
    assert abs(delta) < 1e-6
    np.testing.assert_allclose(drift, [u_max - 1.5, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(_forces(delta, drift, d, 0.0), np.full(4, F_MAX), atol=1e-5)


@pytest.mark.parametrize("direction", [0.0, 0.7, 2.0, -2.6])
def test_reachable_set_point_is_the_target(direction: float) -> None:
    d = 0.3 * np.array([math.cos(direction), math.sin(direction), 0.0])
    assert np.abs(_forces(0.0, np.zeros(3), d, 0.4)).max() < F_MAX  # reachable, by hand
    delta, drift = _target().solve(0, d, 0.4, 0.2)
    assert delta == 0.0 and not drift.any()


def test_oblique_current_turns_the_heading_just_enough() -> None:
    # 0.65 m/s at 40 deg to the surge axis: the Munk moment (M2 - M1) u v makes the pose unholdable
    # at the set-point (peak force > 10 N); turning toward the surge axis makes it holdable.
    d = 0.65 * np.array([math.cos(math.radians(220)), math.sin(math.radians(220)), 0.0])
    assert np.abs(_forces(0.0, np.zeros(3), d, 0.0)).max() > F_MAX
    delta, drift = _target().solve(0, d, 0.0, 0.0)
    # Brute force: the smallest heading offset (either side) at which the pose holds without drift.
    grid = np.linspace(-math.pi / 4, math.pi / 4, 200001)
    ok = np.array([np.abs(_forces(g, np.zeros(3), d, 0.0)).max() <= F_MAX for g in grid])
    best = grid[ok][np.argmin(np.abs(grid[ok]))]
    assert abs(delta - best) < 1e-3
    assert np.abs(drift).max() < 1e-4
    # SciPy on the exact (not linearised) problem, from the set-point.
    res = scipy.optimize.minimize(
        lambda y: W_HEADING * y[0] ** 2 + W_DRIFT * (y[1:] @ y[1:]),
        np.zeros(4),
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda y: F_MAX - np.abs(_forces(y[0], y[1:], d, 0.0))}],
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert res.success
    assert abs(delta - res.x[0]) < 1e-3
    assert W_HEADING * delta**2 + W_DRIFT * drift @ drift <= res.fun * (1 + 1e-3) + 1e-9


def test_the_plan_holds_the_target_steady() -> None:
    # With the state at the target, the last force at its F_s and a steady current, the condensed
    # QP's unconstrained minimiser is F_s on every move: (x_s, F_s) is a steady state of the plan.
    ctrl = baselines.make("dobc_mpc_sst", gym.make("UBVMS-Station-v0"))
    qp = ctrl.qp
    d0 = np.array([-0.3, 0.2, 0.0])  # body frame, m/s: a reachable current
    nu_s = -d0
    tau_s = _tau(nu_s)
    f_s = B_PINV @ tau_s
    m = qp.h.shape[0] // 4
    x0 = np.r_[0.0, 0.0, 0.0, nu_s, 0.0, 0.0, 0.0]
    dx = np.zeros(9)
    dforce = B_PINV @ (tau_s - np.array([D1, D2, D6]) * nu_s)  # beyond the linear model's hold force
    w = -np.array([0.0, 0.0, (M2 - M1) * nu_s[0] * nu_s[1] / M6])  # the Munk moment's acceleration
    g = qp.gx @ x0 + qp.gd @ np.tile(d0, len(qp.blocks)) + qp.gf @ f_s + qp.gxs @ dx + qp.gfs @ dforce + qp.gw @ w
    np.testing.assert_allclose(-np.linalg.solve(qp.h, g), np.tile(f_s, m), atol=1e-8)


def test_registered_and_default_off() -> None:
    env = gym.make("UBVMS-Station-v0")
    assert "dobc_mpc_sst" in baselines.available("station")
    assert baselines.make("dobc_mpc", env).target is None
    assert baselines.make("dobc_mpc", env, steady_target=True).target is not None


@pytest.mark.parametrize(
    ("name", "key", "value"),
    [
        ("dobc_mpc_sst", "target_margin", 1.5),
        ("dobc_mpc_sst", "target_margin", 0.0),
        ("dobc_mpc_sst", "target_heading_max", -0.1),
        ("dobc_mpc_sst", "target_heading_max", 4.0),
        ("dobc_mpc_sst", "steady_target", "yes"),
        ("dobc_mpc", "target_margin", float("nan")),
        ("mpc", "steady_target", True),
    ],
)
def test_bad_keywords_name_the_key(name: str, key: str, value: object) -> None:
    with pytest.raises(ValueError, match=key):
        baselines.make(name, gym.make("UBVMS-Station-v0"), **{key: value})


def test_strong_oblique_current_closed_loop() -> None:
    # dobc_mpc's defect: under a 0.62 m/s oblique current with 20 % mismatch (train-style seed),
    # dobc_mpc holds the heading back against the current and loses the position (return -22.1).
    task = {
        "plant_perturbation": 0.2,
        "disturbances": [
            {
                "channel": "kinematic",
                "type": "constant",
                "axis": "xy",
                "magnitude": 0.62,
                "direction": [-math.pi, math.pi],
            }
        ],
    }
    ret = {
        name: run(lambda v, name=name: baselines.make(name, v), "train_saturation", [20001], task)[0].reward.sum()
        for name in ("dobc_mpc", "dobc_mpc_sst")
    }
    assert ret["dobc_mpc_sst"] > ret["dobc_mpc"] + 5.0


@pytest.mark.parametrize("offset", [-0.5, -0.3, 0.0, 0.5])
def test_target_stays_on_the_vehicles_side(offset: float) -> None:
    # The same oblique current from several headings: the target is the nearest holdable heading on
    # the vehicle's side of the unholdable band, and its forces sit on the limit (brute force).
    d = 0.65 * np.array([math.cos(math.radians(220)), math.sin(math.radians(220)), 0.0])
    target = _target()
    delta, drift = target.solve(0, d, 0.0, offset)
    assert target.failures[0] == 0
    grid = np.linspace(-math.pi / 4, math.pi / 4, 20001)
    ok = np.array([np.abs(_forces(g, np.zeros(3), d, 0.0)).max() <= F_MAX for g in grid])
    side = grid[ok & (np.sign(grid) == np.sign(delta))]
    assert abs(delta - side[np.argmin(np.abs(side))]) < 1e-3
    assert np.sign(delta) == (np.sign(offset) if offset else np.sign(delta))
    assert abs(np.abs(_forces(delta, drift, d, 0.0)).max() - F_MAX) < 1e-3


def test_controller_keeps_a_reachable_set_point() -> None:
    # Closed loop under a 0.3 m/s current (holdable at every heading within 0.9 f_max, by hand):
    # every decision's target heading is the set-point's.
    d = 0.3 * np.array([math.cos(0.9), math.sin(0.9), 0.0])
    assert max(np.abs(_forces(g, np.zeros(3), d, 0.0)).max() for g in np.linspace(-math.pi, math.pi, 721)) < 0.9 * F_MAX
    task = {
        "disturbances": [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.3, "direction": 0.9}]
    }
    traj = run(
        lambda v: baselines.make("dobc_mpc_sst", v), "train_saturation", [20000], task, record=("target_offset",)
    )[0]
    assert not traj.policy_data["target_offset"].any()
