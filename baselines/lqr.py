"""LQR with integral action on the nominal model linearised at the target (``baselines.make("lqr")``).

Model (the one ``linear_model`` builds and the tests check): the nominal plant (``NOMINAL_PLANT``)
linearised at ``nu = 0`` and zero wrench, in the earth frame at heading ``psi``::

    e' = J(psi) nu,   (J nu)' = J(psi) (A_nu nu + B_tau tau),   z' = e

with ``e = eta - eta_d`` (m, m, rad; heading error wrapped), ``z`` its integral (m s, m s, rad s),
``A_nu = d body_accel / d nu`` and ``B_tau = d body_accel / d tau`` at ``nu = tau = 0`` (Coriolis is
quadratic in ``nu`` and drops out). The earth-frame damping ``J M^-1 D J^T`` depends on ``psi``; the
heading is handled exactly, not per channel: with ``T(psi) = blockdiag(J, J, J)`` the earth model
at ``psi`` is ``T`` times the body one (``x_b = T^T x = [J^T e, nu, J^T z]``, constant matrices),
and a cost whose x and y weights are equal is invariant under ``T``. So the Riccati solution at
``psi`` is ``T P_b T^T`` and the gain ``K(psi) = K_b T(psi)^T``: one ``solve_continuous_are`` at
build time gives the LQR of every heading.

Cost ``int x^T Q x + r |B^+ tau|^2 dt``: the state weights of ``LinearWeights`` and ``r`` on the sum
of squared flipper forces ``F = B^+ tau`` (the env's allocation), the same effort as ``baselines.mpc``.
The wrench ``tau = -K(psi) x`` goes through the direction-preserving saturation of the other
controllers; the integrator has back-calculation anti-windup as the PID's.

Track task (``feedforward``, default True): the velocity state is the error ``nu - nu_d`` to the
reference's body velocity ``nu_d = J(psi)^T eta_d'`` and the wrench adds the nominal inverse dynamics
``tau_ff = M (nu_d' - body_accel(nu_d, 0))``, ``nu_d' = J^T eta_d'' + r (v_d, -u_d, 0)`` (the rotating
frame's term), with ``eta_d'``, ``eta_d''`` from the observation (earth frame).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

import numpy as np
import scipy.linalg
from numba import njit, prange
from pydantic import Field
from pydantic.dataclasses import dataclass

from baselines.controllers import (
    MAX_GAIN,
    PARALLEL_FROM,
    Controller,
    _Gains,
    _saturate_row,
    check_tracking,
    reference_feedforward,
)
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.params import NOMINAL_PLANT
from ubvms_gym.sim.physics import body_accel, body_to_earth, earth_to_body, wrap_angle
from ubvms_gym.tasks.track import O_ACC
from ubvms_gym.validation import DATACLASS_CONFIG, Number, StrictBool

_Weight = Annotated[Number, Field(ge=0.0, le=MAX_GAIN)]
_PositiveWeight = Annotated[Number, Field(gt=0.0, le=MAX_GAIN)]
_Tracking = Annotated[Number, Field(gt=0.0, le=MAX_GAIN)]


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class LinearWeights(_Gains):
    """State and effort weights shared by ``lqr`` and ``mpc`` (x and y share one weight, so the
    cost does not depend on the heading).

    Attributes:
        q_xy: position error weight, 1/(m^2 s).
        q_psi: heading error weight, 1/(rad^2 s).
        q_uv: surge and sway velocity weight, 1/((m/s)^2 s).
        q_r: yaw rate weight, 1/((rad/s)^2 s).
        q_int_xy: weight of the position error's integral, 1/(m^2 s^3); 0 drops the integral action.
        q_int_psi: weight of the heading error's integral, 1/(rad^2 s^3).
        r: weight of the summed squared flipper forces ``|F|^2``, 1/(N^2 s); > 0.
        feedforward: track task: use the reference's rate and acceleration (``lqr``: module
            docstring; ``mpc``: ``baselines.mpc``); False treats the reference as standing still.

    Every weight within [0, 1e6] (``r`` > 0, so the problem stays strictly convex).
    """

    q_xy: _Weight = 100.0
    q_psi: _Weight = 100.0
    q_uv: _Weight = 10.0
    q_r: _Weight = 1.0
    q_int_xy: _Weight = 150.0
    q_int_psi: _Weight = 150.0
    r: _PositiveWeight = 0.005
    feedforward: StrictBool = True

    def state_weights(self) -> np.ndarray:
        """Diagonal of Q, (9,), over ``x = [e (3), J nu (3), z (3)]`` (or its body form)."""
        return np.array(
            [self.q_xy, self.q_xy, self.q_psi, self.q_uv, self.q_uv, self.q_r, self.q_int_xy, self.q_int_xy,
             self.q_int_psi],
            dtype=np.float64,
        )  # fmt: skip


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class LQRGains(LinearWeights):
    """``LinearWeights`` plus ``tracking``, the anti-windup back-calculation time constant, s.

    The defaults (``LinearWeights``') won ``python -m baselines.tune_mpc lqr`` on the ``train_*``
    scenarios (docs/baselines.md). ``tracking`` >= ``control_period / 2`` (checked when the
    controller is built), for the reason ``PIDGains`` gives.
    """

    tracking: _Tracking = 0.05


@contextmanager
def riccati(controller: str, gains: LinearWeights) -> Iterator[None]:
    """Turn SciPy's failure of a Riccati solve (or a non-finite gain) inside the block into a ValueError
    naming ``controller``, the effort weight ``r`` and its value: the weights against ``r`` are then
    beyond what float64 can solve (``lqr``'s continuous-time solve at ``r=1e-18``; the MPCs' discrete-time
    one, which still solves ``r=1e-30``, at ``r=1e-300``), so ``r`` must be larger."""
    try:
        yield
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            f"{controller}: r={gains.r:g} gives no finite Riccati solution against the state weights (up to "
            f"{max(gains.state_weights()):g}): {str(exc).rstrip('.')}; use a larger r (the default is {type(gains)().r:g})"
        ) from None


def linear_model(plant: np.ndarray | None = None, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """``(A_nu, B_tau)``, each (3, 3): the Jacobians of ``body_accel`` at ``nu = tau = 0``.

    Central differences of step ``h``: exact up to rounding for the nominal (linear-damping) plant;
    with quadratic damping ``dq`` they err by ``dq h``. ``plant``: a (1, 9) ``PlantParams`` array
    (default ``NOMINAL_PLANT``). Units: 1/s and 1/kg (1/(kg m^2) for yaw).
    """
    pl = NOMINAL_PLANT.as_array().reshape(1, -1) if plant is None else plant
    a = np.zeros((3, 3))
    b = np.zeros((3, 3))
    for j in range(3):
        dv = np.zeros(6)
        dv[j] = h
        a[:, j] = (np.array(body_accel(*dv, pl, 0)) - np.array(body_accel(*(-dv), pl, 0))) / (2 * h)
        dv = np.zeros(6)
        dv[3 + j] = h
        b[:, j] = (np.array(body_accel(*dv, pl, 0)) - np.array(body_accel(*(-dv), pl, 0))) / (2 * h)
    return a, b


def body_state_model(a_nu: np.ndarray, b_in: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(A, B)`` of ``x_b = [J^T e, nu, J^T z]`` (9 states) for the input whose
    ``nu' = A_nu nu + b_in u`` (``b_in`` (3, m)): ``e_b' = nu``, ``z_b' = e_b``; shapes (9, 9), (9, m)."""
    a = np.zeros((9, 9))
    a[0:3, 3:6] = np.eye(3)
    a[3:6, 3:6] = a_nu
    a[6:9, 0:3] = np.eye(3)
    b = np.zeros((9, b_in.shape[1]))
    b[3:6] = b_in
    return a, b


def effort_weight(b: np.ndarray) -> np.ndarray:
    """``(B^+)^T B^+`` (3, 3): ``tau^T W tau = |B^+ tau|^2``, the squared flipper forces of a wrench."""
    bp = np.linalg.pinv(b)
    return bp.T @ bp


def rotation(psi: float) -> np.ndarray:
    """``T(psi) = blockdiag(J, J, J)`` (9, 9), J the planar rotation of heading ``psi`` (rad)."""
    c, s = np.cos(psi), np.sin(psi)
    j = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return scipy.linalg.block_diag(j, j, j)


@njit(cache=True)
def _body_error(i, obs, st, col):
    """Row i's ``[J^T e, nu, J^T z]`` (9-tuple) with ``e = eta - eta_d`` and z in ``st[i, col:col+3]``."""
    psi = obs[i, 2]
    ex, ey, ep = earth_to_body(psi, obs[i, 0] - obs[i, 6], obs[i, 1] - obs[i, 7], wrap_angle(psi - obs[i, 8]))
    zx, zy, zp = earth_to_body(psi, st[i, col], st[i, col + 1], st[i, col + 2])
    return ex, ey, ep, obs[i, 3], obs[i, 4], obs[i, 5], zx, zy, zp


@njit(cache=True)
def reference_body(obs, i, on, plant):
    """Row i's reference body velocity ``nu_d = J^T eta_d'`` (3) and the nominal wrench that moves the
    vehicle along it, ``M (nu_d' - body_accel(nu_d, 0))`` (3; N, N, N m): a 6-tuple, zeros when off."""
    r0, r1, r2, c0, c1, c2 = reference_feedforward(obs, i, on)
    if not on:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    psi, r = obs[i, 2], obs[i, 5]
    ud, vd, rd = earth_to_body(psi, r0, r1, r2)
    au, av, ar = earth_to_body(psi, c0, c1, c2)
    au, av = au + r * vd, av - r * ud
    fu, fv, fr = body_accel(ud, vd, rd, 0.0, 0.0, 0.0, plant, 0)
    return ud, vd, rd, plant[0, 0] * (au - fu), plant[0, 1] * (av - fv), plant[0, 2] * (ar - fr)


def _lqr_impl(obs, start, st, dt, k, kz_inv, tt, cap, b, b_pinv, f_max, forces, tau_cmd, tau_out, ff, plant):
    feedforward = ff and obs.shape[1] > O_ACC
    for i in prange(obs.shape[0]):
        psi = obs[i, 2]
        if start[i]:
            st[i, 0] = st[i, 1] = st[i, 2] = 0.0
        # Integrate the current error first (backward Euler), as the PID does.
        st[i, 0] += dt * (obs[i, 0] - obs[i, 6])
        st[i, 1] += dt * (obs[i, 1] - obs[i, 7])
        st[i, 2] += dt * wrap_angle(psi - obs[i, 8])
        xb = _body_error(i, obs, st, 0)
        ud, vd, rd, t0, t1, t2 = reference_body(obs, i, feedforward, plant)
        nud = (ud, vd, rd)
        tff = (t0, t1, t2)
        for j in range(3):
            acc = tff[j]
            for m in range(9):
                acc -= k[j, m] * (xb[m] - nud[m - 3] if 3 <= m < 6 else xb[m])
            tau_cmd[i, j] = acc
        _saturate_row(i, tau_cmd, cap, b, b_pinv, f_max, forces, tau_out)
        # Back-calculation: move the body integral so that its share of the command, -K_z z_b,
        # follows the saturation gap with time constant tt; then rotate the step to the earth frame.
        g0 = tau_out[i, 0] - tau_cmd[i, 0]
        g1 = tau_out[i, 1] - tau_cmd[i, 1]
        g2 = tau_out[i, 2] - tau_cmd[i, 2]
        d0 = (kz_inv[0, 0] * g0 + kz_inv[0, 1] * g1 + kz_inv[0, 2] * g2) * dt / tt
        d1 = (kz_inv[1, 0] * g0 + kz_inv[1, 1] * g1 + kz_inv[1, 2] * g2) * dt / tt
        d2 = (kz_inv[2, 0] * g0 + kz_inv[2, 1] * g1 + kz_inv[2, 2] * g2) * dt / tt
        e0, e1, e2 = body_to_earth(psi, d0, d1, d2)
        st[i, 0] += e0
        st[i, 1] += e1
        st[i, 2] += e2


_lqr_serial = njit(cache=True)(_lqr_impl)
_lqr_parallel = njit(cache=True, parallel=True)(_lqr_impl)


class LQRController(Controller):
    """Continuous-time LQR with integral action on the body wrench (module docstring).

    Attributes: ``k_body`` (3, 9) the gain on ``x_b = [J^T e, nu, J^T z]``; ``p_body`` (9, 9) the
    Riccati solution; ``a_body``, ``b_body``, ``q``, ``r_tau`` the problem it solves. State per row:
    the earth-frame integral ``z`` (m s, m s, rad s).
    """

    def __init__(self, config: TaskConfig, gains: LQRGains) -> None:
        check_tracking(gains.tracking, config)
        super().__init__(config, gains, 3)
        a_nu, b_tau = linear_model(self.plant)
        self.a_body, self.b_body = body_state_model(a_nu, b_tau)
        self.q = np.diag(gains.state_weights())
        self.r_tau = gains.r * effort_weight(self.b)
        keep = np.flatnonzero(gains.state_weights()[6:] > 0.0) + 6
        # A zero integral weight leaves that integrator uncontrolled-but-unobserved in the cost
        # (eigenvalue 0 on the imaginary axis): solve without those states, gain 0 on them.
        idx = np.r_[0:6, keep]
        with riccati("lqr", gains):
            p = scipy.linalg.solve_continuous_are(
                self.a_body[np.ix_(idx, idx)], self.b_body[idx], self.q[np.ix_(idx, idx)], self.r_tau
            )
            self.p_body = np.zeros((9, 9))
            self.p_body[np.ix_(idx, idx)] = p
            self.k_body = np.linalg.solve(self.r_tau, self.b_body.T @ self.p_body)
            if not np.isfinite(self.k_body).all():
                raise np.linalg.LinAlgError("the gain is not finite")
        self._kz_inv = np.ascontiguousarray(np.linalg.pinv(-self.k_body[:, 6:9]))

    def gain(self, psi: float) -> np.ndarray:
        """Earth-frame gain ``K(psi) = K_b T(psi)^T`` (3, 9) on ``x = [e, J nu, z]`` at heading ``psi`` (rad)."""
        return self.k_body @ rotation(psi).T

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        kernel = _lqr_parallel if obs.shape[0] >= PARALLEL_FROM else _lqr_serial
        kernel(
            obs, start, self._state, self.dt, self.k_body, self._kz_inv, float(self.gains.tracking), self.cap,
            self.b, self.b_pinv, self.f_max, self._forces, self.tau_command, self.tau_applied,
            bool(self.gains.feedforward) and self.track_reference, self.plant,
        )  # fmt: skip


__all__ = [
    "LQRController",
    "LQRGains",
    "LinearWeights",
    "body_state_model",
    "effort_weight",
    "linear_model",
    "riccati",
    "rotation",
]
