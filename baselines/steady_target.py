"""Constrained steady-state target of ``dobc_mpc_sst``: the reachable steady state nearest the set-point.

Against a uniform current ``d`` (earth frame, the observer's ``d_hat``) a steady state of the nominal
plant at heading ``psi_s`` moves through the water at ``nu_s = -J(psi_s)^T d + v`` (``v`` the drift
over ground, body frame at ``psi_s``: 0 holds the pose) and needs the body wrench of
``body_accel(nu_s, tau_s) = 0``::

    tau_s(nu) = D nu + C(nu) nu,   C(nu) nu = [-m2 v r, m1 u r, (m2 - m1) u v]

(N, N, N m; the last entry is the Munk moment, which the MPC's model, linear at ``nu = 0``, drops),
realised by the forces ``F_s = B^+ tau_s`` (N), which must satisfy ``|F_s,i| <= margin f_max``. The
position is free (a uniform current does not depend on it); the heading and the drift are the
target's only choices. Position comes first: a drift grows the position error without bound, a
heading offset costs a bounded amount, so the target is (nearly lexicographically)::

    min_{delta, v}  W_DRIFT |v|^2 + W_HEADING delta^2
    s.t.  |B^+ tau_s(-J(psi_d + delta)^T d + v)|_i <= margin f_max,   |delta| <= heading_max

``delta = psi_s - psi_d`` (rad), ``v`` in m/s (rad/s for yaw). When the set-point holds (``delta = 0,
v = 0`` feasible) it is the target, exactly, without a solve. Otherwise the QP linearises ``tau_s``
(in ``nu``) and ``J^T d`` (in ``psi``) at the current target estimate and is solved by OSQP,
up to ``ITERATIONS`` times (a sequential QP; each step's heading change within ``TRUST``; a step that
does not solve after the first keeps the last solved iterate), starting from
the vehicle's own heading: the target is the reachable steady state nearest the set-point on the
vehicle's side of any band of headings that cannot hold the pose (the oblique ones), not one beyond
it, which the vehicle could only reach by drifting through the band. A row whose QP does not solve
keeps the set-point (its ``failures`` counts it).
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse

from baselines import portable_math as pm
from baselines.controllers import row_products
from baselines.portable_linalg import matmul
from ubvms_gym.sim.physics import body_accel_terms

#: Weights of the drift (1/(m/s)^2, 1/(rad/s)^2 for yaw) and of the heading offset (1/rad^2): a drift of
#: 1 cm/s costs as much as a 1 rad heading offset, so the drift is removed first wherever it can be.
W_DRIFT = 1e4
W_HEADING = 1.0
#: Sequential-QP iterations and the heading step each may take, rad (the linearisation's trust region).
ITERATIONS = 3
TRUST = 0.3
#: A step this small (rad, m/s) ends the iterations.
CONVERGED = 1e-7
OSQP_TARGET: dict[str, object] = {
    "eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 4000, "verbose": False,
}  # fmt: skip


def steady_wrench(nu: np.ndarray, plant: np.ndarray) -> np.ndarray:
    """``tau_s(nu) = -M body_accel(nu, 0)``, the nominal body wrench that holds ``nu`` steady (N, N, N m).

    ``nu`` (..., 3), m/s, m/s, rad/s; the result has its shape (``body_accel_terms``' Python form, elementwise, as ``body_accel`` reads ``plant``).
    """
    nu = np.asarray(nu, dtype=np.float64)
    m1, m2, m6, d1, d2, d6, dq1, dq2, dq6 = (float(x) for x in plant[0, :9])
    acc = body_accel_terms.py_func(
        nu[..., 0], nu[..., 1], nu[..., 2], 0.0, 0.0, 0.0, m1, m2, 1 / m1, 1 / m2, 1 / m6, d1, d2, d6, dq1, dq2, dq6
    )
    return -plant[0, 0:3] * np.stack(np.broadcast_arrays(*acc), axis=-1)


def wrench_jacobian(nu: np.ndarray, plant: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """``d tau_s / d nu`` (3, 3) at ``nu`` (3,), central differences (exact but for rounding: ``tau_s`` is quadratic)."""
    step = h * np.eye(3)
    taus = steady_wrench(np.concatenate([nu + step, nu - step]), plant)
    return (taus[:3] - taus[3:]).T / (2 * h)


def to_body(psi: np.ndarray | float, vec: np.ndarray) -> np.ndarray:
    """``J(psi)^T vec``: earth-frame vectors (..., 3) in the body frame at headings ``psi`` (rad, (...))."""
    c, s = pm.cos(psi), pm.sin(psi)  # not NumPy's: its float64 loops differ between CPUs (portable_math)
    return np.stack([c * vec[..., 0] + s * vec[..., 1], -s * vec[..., 0] + c * vec[..., 1], vec[..., 2]], axis=-1)


def forces_of(tau: np.ndarray, b_pinv: np.ndarray) -> np.ndarray:
    """``B^+ tau``: the forces (..., 4), N, of wrenches ``tau`` (..., 3), by ``row_products`` (no BLAS)."""
    tau = np.asarray(tau, dtype=np.float64)
    return row_products(tau.reshape(-1, 3), b_pinv).reshape(*tau.shape[:-1], b_pinv.shape[0])


def target_forces(delta: float, v: np.ndarray, d: np.ndarray, psi_d: float, plant: np.ndarray,
                  b_pinv: np.ndarray) -> np.ndarray:  # fmt: skip
    """``F_s`` (4,) of the steady state at heading ``psi_d + delta`` with drift ``v`` (module docstring), N."""
    return forces_of(steady_wrench(-to_body(psi_d + delta, d) + v, plant), b_pinv)


class SteadyTarget:
    """The module's target calculator for one controller's batch; one OSQP object per row, warm-started.

    ``failures`` (n,) counts the QP solves that did not report solved, per row since ``resize``.
    """

    def __init__(self, plant: np.ndarray, b_pinv: np.ndarray, f_max: float, margin: float, heading_max: float) -> None:
        self.plant, self.b_pinv = plant, b_pinv
        self.limit = margin * f_max
        self.heading_max = heading_max
        self._p = scipy.sparse.csc_matrix(2.0 * np.diag([W_HEADING, W_DRIFT, W_DRIFT, W_DRIFT]))
        # A = [G (4 x 4, dense); e_delta]: a fixed pattern, so later calls only update its values.
        pattern = np.vstack([np.ones((4, 4)), [1.0, 0.0, 0.0, 0.0]])
        self._a = scipy.sparse.csc_matrix(pattern)
        self._solvers: list[osqp.OSQP] = []
        self.failures = np.zeros(0, dtype=np.int64)

    def __getstate__(self) -> dict[str, object]:
        # As ``MPCController``: OSQP's objects do not pickle; a copy sets up its own.
        return {**self.__dict__, "_solvers": []}

    def resize(self, n: int) -> None:
        """Zero ``failures`` for a batch of ``n`` rows."""
        self.failures = np.zeros(n, dtype=np.int64)

    def _solver(self, i: int) -> osqp.OSQP:
        while len(self._solvers) <= i:
            s = osqp.OSQP()
            s.setup(self._p, np.zeros(4), self._a, -np.ones(5), np.ones(5), **OSQP_TARGET)
            self._solvers.append(s)
        return self._solvers[i]

    def holds(self, d: np.ndarray, psi_d: np.ndarray | float) -> np.ndarray:
        """Whether each set-point is a reachable steady state against its current: ``d`` (n, 3) earth
        frame, ``psi_d`` (n,) rad; bool (n,)."""
        forces = forces_of(steady_wrench(-to_body(psi_d, d), self.plant), self.b_pinv)
        return np.asarray(np.abs(forces).max(axis=-1) <= self.limit)

    def solve_batch(self, d: np.ndarray, psi_d: np.ndarray, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``solve`` of every row: ``(delta (n,), v (n, 3))``; the QP runs only where the set-point does not hold."""
        delta, v = np.zeros(d.shape[0]), np.zeros((d.shape[0], 3))
        for i in np.flatnonzero(~self.holds(d, psi_d)):
            delta[i], v[i] = self.solve(int(i), d[i], float(psi_d[i]), float(offset[i]))
        return delta, v

    def solve(self, i: int, d: np.ndarray, psi_d: float, offset: float) -> tuple[float, np.ndarray]:
        """Row ``i``'s target ``(delta, v)`` against ``d`` (earth, (3,)) for the set-point heading ``psi_d``.

        ``offset``: the vehicle's heading minus ``psi_d`` (rad, wrapped), where the sequential QP starts.
        """
        if self.holds(d, psi_d):  # a 0-d bool array
            return 0.0, np.zeros(3)
        delta, v = min(max(offset, -self.heading_max), self.heading_max), np.zeros(3)
        solver = self._solver(i)
        q, ax, lower, upper = np.zeros(4), np.ones(17), np.zeros(5), np.zeros(5)
        for k in range(ITERATIONS):
            d_b = to_body(psi_d + delta, d)
            nu0 = -d_b + v
            f0 = forces_of(steady_wrench(nu0, self.plant), self.b_pinv)
            # d nu / d delta = -d(J^T d)/d psi = -(d_b,y, -d_b,x, 0); d nu / d v = I.
            dnu = np.column_stack([[-d_b[1], d_b[0], 0.0], np.eye(3)])
            g = matmul(matmul(self.b_pinv, wrench_jacobian(nu0, self.plant)), dnu)
            lo = max(-TRUST, -self.heading_max - delta)
            hi = min(TRUST, self.heading_max - delta)
            q[0], q[1:] = 2.0 * W_HEADING * delta, 2.0 * W_DRIFT * v
            ax[0:4], ax[5:] = g[:, 0], g[:, 1:].flatten(order="F")  # the pattern's values, column by column
            lower[:4], lower[4] = -self.limit - f0, lo
            upper[:4], upper[4] = self.limit - f0, hi
            solver.update(q=q, Ax=ax, l=lower, u=upper)
            res = solver.solve(raise_error=False)
            if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
                if k == 0:
                    self.failures[i] += 1
                    return 0.0, np.zeros(3)
                break  # a later step (near convergence, tiny): keep the last solved iterate
            delta, v = delta + float(res.x[0]), v + res.x[1:4]
            if np.abs(res.x).max() < CONVERGED:
                break
        return delta, v


__all__ = ["ITERATIONS", "TRUST", "W_DRIFT", "W_HEADING", "SteadyTarget", "steady_wrench", "target_forces"]
