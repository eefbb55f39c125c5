"""The arm (``ubvms_gym.sim.arm``, ``ArmParams``) against independent computations: a Lagrangian
derivation in earth coordinates written here with sympy (the links as strip-theory rods built from
rotation matrices, their kinetic energy integrated along each rod), solve_ivp integrations of the
conservation laws, finite differences of the momentum and of the kinematics, and hand values."""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from ubvms_gym.sim import arm, physics
from ubvms_gym.sim.params import ARM_FIELDS, NOMINAL_ARM, NOMINAL_PLANT, ArmParams, PlantParams

ARM_KEYS = ("xm", "ym", "zm", "L1", "L2", "L3", "mk1", "mk2", "mk3", "ma1", "ma2", "ma3", "mp", "q1s", "q2s", "q3s")
COORDS = ("X", "Y", "Psi")


def _rz(a: Any) -> Any:
    return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])


def _ry(b: Any) -> Any:
    return sp.Matrix([[sp.cos(b), 0, sp.sin(b)], [0, 1, 0], [-sp.sin(b), 0, sp.cos(b)]])


@cache
def _model() -> dict[str, Any]:
    """The system in the earth coordinates ``xi = (X, Y, Psi)`` with the joints as given functions
    of time. Each link is a rod of dry mass ``mk`` and cross-flow added mass ``ma`` spread evenly on
    its length: ``T = int (mk/L |V|^2 + ma/L |V - (e.V) e|^2) / 2 ds``; the payload a point at the
    tip; the hull ``1/2 nu^T diag(m1, m2, m6) nu`` minus the stowed arm's energy (the nominal
    vehicle holds the arm at stow). Returns lambdified functions of ``(xi, xi', q, q', q'', params)``."""
    xi = sp.symbols("X Y Psi")
    xid = sp.symbols("Xd Yd Psid")
    q = sp.symbols("q1:4")
    qd = sp.symbols("qd1:4")
    qdd = sp.symbols("qdd1:4")
    m1, m2, m6 = sp.symbols("m1 m2 m6")
    par = dict(zip(ARM_KEYS, sp.symbols(" ".join(ARM_KEYS))))
    coords, rates = (*xi, *q), (*xid, *qd)
    ex = sp.Matrix([1, 0, 0])
    rot = _rz(xi[2])
    origin = sp.Matrix([xi[0], xi[1], 0])

    def velocity(point: Any) -> Any:
        return point.jacobian(coords) * sp.Matrix(rates)

    def rods(qv: Any) -> list[tuple[Any, Any, Any]]:
        """(base, unit axis, length) of each link, earth frame; q4 (roll about link 3) moves nothing."""
        frame1 = _rz(qv[0]) * _ry(-qv[1])
        frame2 = frame1 * _ry(-qv[2])
        e1, e2 = rot * frame1 * ex, rot * frame2 * ex
        b1 = origin + rot * sp.Matrix([par["xm"], par["ym"], par["zm"]])
        b2 = b1 + par["L1"] * e1
        b3 = b2 + par["L2"] * e2
        return [(b1, e1, par["L1"]), (b2, e2, par["L2"]), (b3, e2, par["L3"])]

    def arm_energy(qv: Any, mp: Any) -> Any:
        t = 0
        for (base, e, length), mk, ma in zip(rods(qv), ("mk1", "mk2", "mk3"), ("ma1", "ma2", "ma3")):
            v0, v1 = velocity(base), velocity(e)  # V(s) = v0 + s v1 along the rod
            sq = length * v0.dot(v0) + length**2 * v0.dot(v1) + length**3 / 3 * v1.dot(v1)
            ea, eb = e.dot(v0), e.dot(v1)
            along = length * ea**2 + length**2 * ea * eb + length**3 / 3 * eb**2
            t += par[mk] / length * sq / 2 + par[ma] / length * (sq - along) / 2
        base, e, length = rods(qv)[2]
        vt = velocity(base + length * e)
        return t + mp * vt.dot(vt) / 2

    c, s = sp.cos(xi[2]), sp.sin(xi[2])
    u, v, r = c * xid[0] + s * xid[1], -s * xid[0] + c * xid[1], xid[2]
    stow = {q[0]: par["q1s"], q[1]: par["q2s"], q[2]: par["q3s"], qd[0]: 0, qd[1]: 0, qd[2]: 0}
    t_arm = arm_energy(q, par["mp"])
    t_stow = arm_energy(q, 0).subs(stow, simultaneous=True)
    t_total = (m1 * u**2 + m2 * v**2 + m6 * r**2) / 2 + t_arm - t_stow
    p = sp.Matrix([t_total.diff(a) for a in xid])
    mass = p.jacobian(xid)
    rest = p.jacobian(xi) * sp.Matrix(xid) + p.jacobian(q) * sp.Matrix(qd) + p.jacobian(qd) * sp.Matrix(qdd)
    rest -= sp.Matrix([t_total.diff(a) for a in xi])
    args = (xi, xid, q, qd, qdd, (m1, m2, m6), tuple(par.values()))
    # The drag's points: each link's mid-point and the tip, with the axis and d(point)/d(xi).
    pts = [(b + ln / 2 * e, e) for b, e, ln in rods(q)] + [(rods(q)[2][0] + par["L3"] * rods(q)[2][1], ex)]
    geo = [(velocity(pt), e, pt.jacobian(xi)) for pt, e in pts]
    return {
        "mass": sp.lambdify(args, mass, "numpy", cse=True),
        "rest": sp.lambdify(args, rest, "numpy", cse=True),
        "p": sp.lambdify(args, p, "numpy", cse=True),
        "geo": sp.lambdify(args, geo, "numpy", cse=True),
        "pos": sp.lambdify(args, [pt for pt, _ in pts], "numpy", cse=True),
    }


def _params(plant: PlantParams, a: ArmParams) -> tuple[tuple[float, ...], tuple[float, ...]]:
    inertia = a.payload_mass + a.payload_added_mass if a.payload_mass > 0.0 else 0.0
    values = (*a.mount, *a.lengths, *a.masses, *a.added_masses, inertia, *a.stow[:3])
    return (plant.m1, plant.m2, plant.m6), values


def _drag(model: dict[str, Any], args: tuple[Any, ...], a: ArmParams) -> np.ndarray:
    """Generalised drag force on xi (N, N, N m): the links' cross flow at their mid-points and the
    payload's, from this file's model's velocities."""
    geo = model["geo"](*args)
    factors = [0.5 * a.rho * a.drag_coefficient * a.diameter * ln for ln in a.lengths]
    held = a.payload_mass > 0.0
    factors.append(0.5 * a.rho * a.payload_drag_coefficient * math.pi * a.payload_diameter**2 / 4 if held else 0.0)
    q = np.zeros(3)
    for k, (vel, e, jac) in enumerate(geo):
        vel, e, jac = np.ravel(vel).astype(float), np.ravel(e).astype(float), np.asarray(jac, dtype=float)
        vn = vel if k == 3 else vel - vel.dot(e) * e
        q += jac.T @ (-factors[k] * np.linalg.norm(vn) * vn)
    return q


def _lagrange_accel(plant: PlantParams, a: ArmParams, eta, nu, tau, q, qd, qdd) -> np.ndarray:
    """nu' from this file's Euler-Lagrange equations in earth coordinates."""
    model = _model()
    mp, ap = _params(plant, a)
    psi = eta[2]
    c, s = math.cos(psi), math.sin(psi)
    xid = (c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2])
    args = (tuple(eta), xid, tuple(q[:3]), tuple(qd[:3]), tuple(qdd[:3]), mp, ap)
    stow_args = (tuple(eta), xid, tuple(a.stow[:3]), (0.0,) * 3, (0.0,) * 3, mp, ap)
    u, v, r = nu
    damp = np.array([
        (plant.d1 + plant.dq1 * abs(u)) * u, (plant.d2 + plant.dq2 * abs(v)) * v, (plant.d6 + plant.dq6 * abs(r)) * r
    ])  # fmt: skip
    body = np.asarray(tau) - damp
    force = np.array([c * body[0] - s * body[1], s * body[0] + c * body[1], body[2]])
    stowed = a.replace(payload_mass=0.0)
    force += _drag(model, args, a) - _drag(model, stow_args, stowed)
    xidd = np.linalg.solve(np.asarray(model["mass"](*args), dtype=float),
                           force - np.ravel(model["rest"](*args)).astype(float))  # fmt: skip
    # nu = J^T xi', so nu' = J^T xi'' + r (v, -u, 0).
    return np.array([c * xidd[0] + s * xidd[1] + r * v, -s * xidd[0] + c * xidd[1] - r * u, xidd[2]])


def _random_state(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    eta = rng.uniform(-1.0, 1.0, 3)
    nu = rng.normal(0.0, [0.3, 0.2, 0.4])
    tau = rng.normal(0.0, [8.0, 8.0, 3.0])
    q = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.0), rng.uniform(-1.0, 2.0), rng.uniform(-3, 3)])
    return eta, nu, tau, q, rng.normal(0.0, 1.0, 4), rng.normal(0.0, 3.0, 4)


PAYLOAD_ARM = NOMINAL_ARM.replace(payload_mass=1.5)
DAMPED_PLANT = NOMINAL_PLANT.replace(dq1=60.0, dq2=120.0, dq6=6.0)


@pytest.mark.slow
@pytest.mark.parametrize(("plant", "a"), [(NOMINAL_PLANT, NOMINAL_ARM), (DAMPED_PLANT, PAYLOAD_ARM)])
def test_dynamics_equal_an_independent_lagrangian(plant: PlantParams, a: ArmParams) -> None:
    rng = np.random.default_rng(18)
    for _ in range(12):
        eta, nu, tau, q, qd, qdd = _random_state(rng)
        got, _ = arm.accel_with_arm(nu, tau, q, qd, qdd, plant, a)
        want = _lagrange_accel(plant, a, eta, nu, tau, q, qd, qdd)
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-12)


def test_stowed_and_still_is_the_vehicle_alone_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    zero = np.zeros(4)
    for plant in (NOMINAL_PLANT, DAMPED_PLANT, PlantParams(m1=50.0, m2=90.0, m6=7.0, d1=11.0)):
        for a in (NOMINAL_ARM, ArmParams(masses=(1.0, 0.8, 0.3), mount=(0.3, 0.05, -0.1))):
            for _ in range(50):
                nu, tau = rng.normal(0.0, 0.5, 3), rng.normal(0.0, 10.0, 3)
                got, wrench = arm.accel_with_arm(nu, tau, np.array(a.stow), zero, zero, plant, a)
                want = np.array(physics.body_accel(*nu, *tau, plant.as_array()[None, :], 0))
                assert got.tobytes() == want.tobytes()
                assert not wrench.any()
    # Held still anywhere else, or moving through stow, the arm does act.
    _, w = arm.accel_with_arm([0.2, 0.0, 0.1], [0.0] * 3, [0.5, -1.0, 1.0, 0.0], zero, zero)
    assert np.abs(w).min() > 1e-4
    _, w = arm.accel_with_arm([0.0] * 3, [0.0] * 3, NOMINAL_ARM.stow, [0.0, 1.0, 0.0, 0.0], zero)
    assert np.abs(w).max() > 1e-3


def _joint_path(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two reaches and back over 10 s: every joint moves, with a pause between (min-jerk)."""
    start, reach = np.array(NOMINAL_ARM.stow[:3]), np.array([1.1, -0.3, 0.9])
    out = np.zeros((3, 3))
    for j in range(3):
        if t < 5.0:
            out[j] = arm.min_jerk(start[j], reach[j], 3.5 + 0.5 * j, t)
        else:
            out[j] = arm.min_jerk(reach[j], start[j] - 0.4 * (j == 0), 3.0, t - 5.5)
    return out[:, 0], out[:, 1], out[:, 2]


def _integrate(plant: PlantParams, a: ArmParams, nu0, tau=(0.0, 0.0, 0.0), t_end=10.0):
    """solve_ivp (DOP853, rtol 1e-12) of ``eta' = J nu`` and ``nu'`` from ``arm_accel_terms``."""
    pv = plant.as_array()
    scal = arm.arm_scalars(a)

    def rhs(t: float, y: np.ndarray) -> list[float]:
        q, qd, qdd = _joint_path(t)
        du, dv, dr, *_ = arm.arm_accel_terms(*y[3:], *tau, *q, *qd, *qdd, *pv, *scal)
        return [*physics.body_to_earth(y[2], *y[3:]), du, dv, dr]

    sol = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0, 0.0, *nu0], method="DOP853", rtol=1e-12, atol=1e-13,
                    dense_output=True, max_step=0.05)  # fmt: skip
    assert sol.success
    return sol


def _earth_momentum(plant: PlantParams, a: ArmParams, y: np.ndarray, t: float) -> np.ndarray:
    """This file's ``dT/dxi'``: the linear momentum (earth) and the angular momentum about the earth
    origin (N s, N s, N m s)."""
    q, qd, _ = _joint_path(t)
    mp, ap = _params(plant, a)
    c, s = math.cos(y[2]), math.sin(y[2])
    xid = (c * y[3] - s * y[4], s * y[3] + c * y[4], y[5])
    px, py, h = np.ravel(_model()["p"](tuple(y[:3]), xid, tuple(q), tuple(qd), (0.0,) * 3, mp, ap)).astype(float)
    return np.array([px, py, h + y[0] * py - y[1] * px])  # p_Psi is about the body origin


VACUUM_PLANT = PlantParams(m1=45.0, m2=45.0, m6=4.0, d1=0.0, d2=0.0, d6=0.0)
VACUUM_ARM = ArmParams(added_masses=(0.0, 0.0, 0.0), drag_coefficient=0.0, payload_mass=1.0,
                       payload_added_mass=0.0, payload_drag_coefficient=0.0, vehicle_mass=45.0)  # fmt: skip


def _com(a: ArmParams, y: np.ndarray, t: float) -> np.ndarray:
    """The system's centre of mass from this file's positions: the hull's dry mass sits where the
    stowed system's centre is the body origin."""
    q, _, _ = _joint_path(t)
    mp, ap = _params(VACUUM_PLANT, a)
    pos = [np.ravel(p).astype(float)[:2] for p in _model()["pos"](tuple(y[:3]), (0.0,) * 3, tuple(q), (0.0,) * 3,
                                                                  (0.0,) * 3, mp, ap)]  # fmt: skip
    stow = [np.ravel(p).astype(float)[:2] for p in _model()["pos"](tuple(y[:3]), (0.0,) * 3, a.stow[:3], (0.0,) * 3,
                                                                   (0.0,) * 3, mp, ap)]  # fmt: skip
    dry = sum(m * (p - ps) for m, p, ps in zip(a.masses, pos, stow))
    return y[:2] + (dry + a.payload_mass * (pos[3] - y[:2])) / (a.vehicle_mass + a.payload_mass)


@pytest.mark.parametrize("nu0", [(0.0, 0.0, 0.0), (0.05, -0.03, 0.2)])
def test_vacuum_centre_of_mass_and_angular_momentum(nu0: tuple[float, float, float]) -> None:
    sol = _integrate(VACUUM_PLANT, VACUUM_ARM, nu0)
    times = np.linspace(0.0, 10.0, 41)
    ys = sol.sol(times).T
    com = np.array([_com(VACUUM_ARM, y, t) for y, t in zip(ys, times)])
    mom = np.array([_earth_momentum(VACUUM_PLANT, VACUUM_ARM, y, t) for y, t in zip(ys, times)])
    # The centre moves at the constant P / m (zero from rest); its angular momentum is constant.
    m_total = VACUUM_ARM.vehicle_mass + VACUUM_ARM.payload_mass
    drift = com - com[0] - np.outer(times, mom[0, :2] / m_total)
    excursion = np.abs(ys[:, :2] - ys[0, :2] - np.outer(times, mom[0, :2] / m_total)).max()
    assert excursion > 5e-3  # the arm does move the vehicle (about a centimetre)
    assert np.abs(drift).max() <= 1e-9 * excursion
    h_com = mom[:, 2] - (com[:, 0] * mom[:, 1] - com[:, 1] * mom[:, 0])
    # Relative to the angular momentum the arm trades with the hull (m6 |r|, zero total from rest).
    scale = max(abs(h_com[0]), VACUUM_PLANT.m6 * np.abs(ys[:, 5]).max())
    assert scale > 0.1
    np.testing.assert_allclose(h_com, h_com[0], rtol=0, atol=1e-9 * scale)
    # And the compiled system_com is the same centre.
    av = VACUUM_ARM.as_array()[None, :]
    for y, t, want in zip(ys, times, com):
        q, _, _ = _joint_path(t)
        np.testing.assert_allclose(arm.system_com(*y[:3], *q, av, 0), want, rtol=0, atol=1e-13)


def test_generalised_momentum_is_conserved_with_added_mass() -> None:
    plant = NOMINAL_PLANT.replace(d1=0.0, d2=0.0, d6=0.0)
    a = NOMINAL_ARM.replace(drag_coefficient=0.0, payload_mass=2.0, payload_drag_coefficient=0.0)
    sol = _integrate(plant, a, (0.1, -0.05, 0.3))
    times = np.linspace(0.0, 10.0, 41)
    mom = np.array([_earth_momentum(plant, a, y, t) for y, t in zip(sol.sol(times).T, times)])
    np.testing.assert_allclose(mom, np.broadcast_to(mom[0], mom.shape), rtol=0, atol=1e-9 * np.abs(mom[0]).max())
    assert np.ptp(sol.sol(times)[5]) > 1e-2  # the yaw rate does change while the momentum stays


def test_wrench_is_minus_the_rate_of_the_arms_momentum() -> None:
    """``E(w) = -d/dt E(pi - M0 nu)`` (drag off): the arm's momentum from this file's energy, its
    rate by a 5-point central difference along a damped, driven trajectory."""
    plant = NOMINAL_PLANT
    a = NOMINAL_ARM.replace(drag_coefficient=0.0, payload_mass=0.8, payload_drag_coefficient=0.0)
    tau = (3.0, -2.0, 0.5)
    sol = _integrate(plant, a, (0.1, 0.05, -0.2), tau=tau)
    m0 = np.array([plant.m1, plant.m2, plant.m6])

    def arm_momentum(t: float) -> np.ndarray:
        y = sol.sol(t)
        c, s = math.cos(y[2]), math.sin(y[2])
        own = m0 * y[3:]  # the nominal vehicle's momentum, to earth about the origin
        ex, ey = c * own[0] - s * own[1], s * own[0] + c * own[1]
        return _earth_momentum(plant, a, y, t) - np.array([ex, ey, own[2] + y[0] * ey - y[1] * ex])

    h = 1e-3
    for t in (1.0, 2.2, 3.1, 6.0, 7.3):
        rate = 8 * (arm_momentum(t + h) - arm_momentum(t - h)) - (arm_momentum(t + 2 * h) - arm_momentum(t - 2 * h))
        rate /= 12 * h
        y = sol.sol(t)
        q, qd, qdd = _joint_path(t)
        _, w = arm.accel_with_arm(y[3:], tau, [*q, 0.0], [*qd, 0.0], [*qdd, 0.0], plant, a)
        c, s = math.cos(y[2]), math.sin(y[2])
        wx, wy = c * w[0] - s * w[1], s * w[0] + c * w[1]
        earth = np.array([wx, wy, w[2] + y[0] * wy - y[1] * wx])
        assert np.abs(earth).max() > 0.05
        np.testing.assert_allclose(-rate, earth, rtol=0, atol=1e-6 * np.abs(earth).max())


def test_drag_by_hand() -> None:
    """Arm still, yawed to port (all links along y), surge only: each link's full cross flow ``u``
    minus the stowed arm's (link 1 hangs down across the flow; links 2-3 lie along it)."""
    u = 0.4
    a = NOMINAL_ARM.replace(payload_mass=1.0)
    scal = arm.arm_scalars(a)
    out = arm.arm_terms(u, 0.0, 0.0, math.pi / 2, 0.0, 0.0, *np.zeros(6), *scal)
    k = [0.5 * 1000.0 * 1.1 * 0.05 * ln for ln in (0.20, 0.18, 0.10)]
    kp = 0.5 * 1000.0 * 0.47 * math.pi * 0.1**2 / 4
    reach = [0.10, 0.29, 0.43, 0.48]  # the centres' and tip's y (m)
    x_drag = -(k[1] + k[2] + kp) * u * u  # link 1 cancels against its stowed self
    n_drag = sum(kj * yj for kj, yj in zip(k, reach)) * u * u + kp * reach[3] * u * u
    np.testing.assert_allclose(out[12:15], [x_drag, 0.0, n_drag], rtol=1e-12, atol=1e-15)


def test_points_against_rotation_matrices_and_finite_differences() -> None:
    rng = np.random.default_rng(5)
    a = NOMINAL_ARM
    for _ in range(5):
        q0, qd, qdd = rng.uniform(-2, 2, 4), rng.normal(0, 1, 4), rng.normal(0, 1, 4)

        def path(t: float, q0: np.ndarray = q0, qd: np.ndarray = qd, qdd: np.ndarray = qdd) -> np.ndarray:
            return q0 + qd * t + 0.5 * qdd * t * t

        def fk(qv: np.ndarray) -> np.ndarray:
            mp, ap = _params(NOMINAL_PLANT, a)
            return np.array([np.ravel(p).astype(float) for p in _model()["pos"]((0.0,) * 3, (0.0,) * 3, tuple(qv[:3]),
                                                                                 (0.0,) * 3, (0.0,) * 3, mp, ap)])  # fmt: skip

        got = arm.arm_points(q0, qd, qdd, a)
        np.testing.assert_allclose(got[:, [0, 1, 6]], fk(q0), rtol=0, atol=1e-14)
        h = 1e-3
        p = [fk(path(k * h)) for k in (-2, -1, 0, 1, 2)]
        rate = (8 * (p[3] - p[1]) - (p[4] - p[0])) / (12 * h)
        accel = (-(p[4] + p[0]) + 16 * (p[3] + p[1]) - 30 * p[2]) / (12 * h * h)
        np.testing.assert_allclose(got[:, [2, 3, 7]], rate, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got[:, [4, 5, 8]], accel, rtol=0, atol=1e-6)


def test_min_jerk_hand_values() -> None:
    qa, qb, dur = -0.4, 1.2, 2.0
    dq = qb - qa
    assert arm.min_jerk(qa, qb, dur, 0.0) == (qa, 0.0, 0.0)
    assert arm.min_jerk(qa, qb, dur, dur) == (qb, 0.0, 0.0)
    assert arm.min_jerk(qa, qb, dur, -1.0) == (qa, 0.0, 0.0)
    assert arm.min_jerk(qa, qb, dur, 7.0) == (qb, 0.0, 0.0)
    np.testing.assert_allclose(arm.min_jerk(qa, qb, dur, 1.0), [0.4, 15 / 8 * dq / dur, 0.0], rtol=0, atol=1e-15)
    # t = T/4: s = 106/1024, s' = 270/256, s'' = 60 (1/4)(3/4)(1/2) = 5.625.
    np.testing.assert_allclose(arm.min_jerk(qa, qb, dur, 0.5), [qa + dq * 106 / 1024, dq * 270 / 256 / dur,
                                                                 dq * 5.625 / dur**2], rtol=1e-15)  # fmt: skip
    # Rate and acceleration are the profile's derivatives (central differences).
    t, h = np.linspace(0.1, 1.9, 7), 1e-4
    f = arm.min_jerk_series(qa, qb, dur, t)
    fp, fm = arm.min_jerk_series(qa, qb, dur, t + h), arm.min_jerk_series(qa, qb, dur, t - h)
    np.testing.assert_allclose(f[:, 1], (fp[:, 0] - fm[:, 0]) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(f[:, 2], (fp[:, 1] - fm[:, 1]) / (2 * h), rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match=r"duration must be > 0 \(s\), got 0.0"):
        arm.min_jerk_series(qa, qb, 0.0, t)


def test_arm_params() -> None:
    v = NOMINAL_ARM.as_array()
    assert v.shape == (len(ARM_FIELDS),) == (arm.N_ARM,)
    assert v[arm.A_MP] == 0.0 and v[arm.A_KDP] == 0.0  # no payload held
    held = NOMINAL_ARM.replace(payload_mass=2.0).as_array()
    assert held[arm.A_MP] == pytest.approx(2.0 + 500.0 * math.pi * 1e-3 / 6, rel=1e-15)
    assert held[arm.A_KDP] == pytest.approx(0.5 * 1000 * 0.47 * math.pi * 0.01 / 4, rel=1e-15)
    assert v[arm.A_KD1] == pytest.approx(0.5 * 1000 * 1.1 * 0.05 * 0.2, rel=1e-15)
    # The added masses are SPEC 8's rho pi (d/2)^2 L at rho = 1000, to two decimals.
    np.testing.assert_allclose(NOMINAL_ARM.added_masses, [1000 * math.pi * 0.025**2 * ln for ln in (0.2, 0.18, 0.1)],
                               atol=5e-3)  # fmt: skip
    with pytest.raises(ValueError, match=r"arm parameter 'lengths\[1\]' must be > 0, got -1"):
        ArmParams.from_dict({"lengths": (0.2, -1, 0.1)})
    with pytest.raises(ValueError, match=r"unknown arm parameter\(s\) \['reach'\]"):
        ArmParams.from_dict({"reach": 1.0})
    with pytest.raises(ValueError, match=r"q must hold the 4 joints \(q1, q2, q3, q4\), got shape \(3,\)"):
        arm.accel_with_arm([0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 4, [0.0] * 4)
    with pytest.raises(TypeError, match="plant must be PlantParams and arm ArmParams, got ArmParams and ArmParams"):
        arm.accel_with_arm([0.0] * 3, [0.0] * 3, [0.0] * 4, [0.0] * 4, [0.0] * 4, NOMINAL_ARM)  # type: ignore[arg-type]


def test_joint_part_rate_terms_are_the_rate_of_the_momentum_terms() -> None:
    """The split's joint part (``arm_joint_terms``): the rate of the momentum at ``nu' = 0``,
    ``K nu + k``, equals a 5-point difference in time of ``M_arm(q) nu + g(q, q')`` along a joint
    path with ``q''`` held (so ``K`` is ``M_arm``'s rate, symmetric); the drag geometry is the
    links' centres and rates of ``arm_points`` and their unit axes; and ``arm_nu_terms`` on it gives
    ``arm_terms``'s momentum bit for bit. ``M_arm`` and ``g`` themselves are checked through
    ``arm_accel_terms`` against the Lagrangian above."""
    rng = np.random.default_rng(11)
    a = NOMINAL_ARM.replace(payload_mass=1.5)
    r = a.as_array()
    geo = (r[arm.A_MX], r[arm.A_MY], *a.lengths, *a.masses, *a.added_masses, r[arm.A_MP])
    for _ in range(6):
        q0, qd, qdd, nu = rng.uniform(-2, 2, 3), rng.normal(0, 1, 3), rng.normal(0, 2, 3), rng.normal(0, 0.5, 3)

        def terms(t: float, q0: np.ndarray = q0, qd: np.ndarray = qd, qdd: np.ndarray = qdd) -> np.ndarray:
            return np.array(arm.arm_joint_terms(*(q0 + qd * t + 0.5 * qdd * t * t), *(qd + qdd * t), *qdd, *geo))

        def momentum(j: np.ndarray, nu: np.ndarray = nu) -> np.ndarray:
            m = j[arm.J_M : arm.J_M + 6]
            full = np.array([[m[0], m[1], m[2]], [m[1], m[3], m[4]], [m[2], m[4], m[5]]])
            return full @ nu + j[arm.J_G : arm.J_G + 3]

        h = 1e-4
        p = [momentum(terms(k * h)) for k in (-2, -1, 0, 1, 2)]
        rate = (8 * (p[3] - p[1]) - (p[4] - p[0])) / (12 * h)
        j = terms(0.0)
        got = j[arm.J_K : arm.J_K + 9].reshape(3, 3) @ nu + j[arm.J_K0 : arm.J_K0 + 3]
        assert np.abs(rate).max() > 0.1
        np.testing.assert_allclose(got, rate, rtol=0, atol=1e-8 * np.abs(rate).max())
        k = j[arm.J_K : arm.J_K + 9].reshape(3, 3)
        np.testing.assert_allclose(k, k.T, rtol=0, atol=1e-12 * np.abs(k).max())
        points = arm.arm_points(np.r_[q0, 0.0], np.r_[qd, 0.0], np.r_[qdd, 0.0], a)
        for link in range(3):
            g = j[arm.J_LINK + 8 * link : arm.J_LINK + 8 * link + 8]
            np.testing.assert_allclose(g[:5], points[link, [0, 1, 2, 3, 7]], rtol=0, atol=1e-15)
            assert abs(np.linalg.norm(g[5:]) - 1.0) < 1e-15
        np.testing.assert_allclose(j[arm.J_TIP : arm.J_TIP + 5], points[arm.TIP, [0, 1, 2, 3, 7]], rtol=0, atol=1e-15)
        # arm_terms is this joint part and the nu part composed: its dpi is dM nu + g.
        out = arm.arm_terms(*nu, *q0, *qd, *qdd, *arm.arm_scalars(a))
        stow = np.array(arm.arm_joint_terms(*a.stow[:3], *np.zeros(6), *geo[:-1], 0.0))
        dm = j[:6] - stow[:6]
        full = np.array([[dm[0], dm[1], dm[2]], [dm[1], dm[3], dm[4]], [dm[2], dm[4], dm[5]]])
        np.testing.assert_allclose(out[:6], dm, rtol=0, atol=0)
        np.testing.assert_allclose(out[6:9], full @ nu + j[arm.J_G : arm.J_G + 3], rtol=1e-13, atol=1e-15)
