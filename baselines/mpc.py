"""Constrained linear MPC on the flipper forces, with or without the paper's observer (``mpc``, ``dobc_mpc``).

Prediction model (the one ``build_qp`` condenses and the tests rebuild): ``lqr``'s linearisation at
``nu = 0`` in the body frame frozen at the current heading ``psi`` (``x_b = [J^T e, nu, J^T z]``,
9 states; ``baselines.lqr``), with the four flipper forces ``F`` (N) as input and the mismatched
disturbance as a known kinematic input::

    e_b' = nu + d_b(t),   nu' = A_nu nu + B_tau B F,   z_b' = e_b

``B`` the allocation matrix, ``d_b(t) = J(psi)^T (d_hat + d_hat' min(t, rate_horizon))`` for
``dobc_mpc`` (the finite-time observer's estimate, earth frame) and 0 for ``mpc``. Track task
(``feedforward``, default True): ``e = eta - eta_d`` moves by ``J nu + d - eta_d'``, so the plan's
disturbance also carries ``-J(psi)^T (eta_d' + eta_d'' t)`` (the reference's rate and acceleration
from the observation, extrapolated over the horizon); its steady state ``nu_s = -d_k`` is then the
motion along the reference. Sampled with a
zero-order hold at ``Ts = step * control_period``; ``d`` is held per sample at its value at the
sample's midpoint. Freezing ``psi`` over the horizon is the linearisation at the current state with
``nu = 0``; a cost whose x and y weights are equal makes the QP's Hessian independent of ``psi``,
so only its linear term changes between calls.

QP over ``horizon`` samples with ``moves`` free moves (move blocking: the first move lasts one
sample, the other ``horizon - 1`` samples are split evenly over the remaining moves)::

    min  sum_{k=0}^{N-1} |x_{k+1} - x_s,k|^2_{W_k} + Ts r |F_k - F_s,k|^2 + q_rate |F_k - F_{k-1}|^2
    s.t. |F_k,i| <= f_max,   n^T F_k = 0

``W_k = Ts Q`` (``Q``, ``r`` the ``LinearWeights``) and ``W_{N-1} = P``, the discrete Riccati
solution of the same sampled model (the unconstrained infinite-horizon cost to go); ``F_{-1}`` the
force applied last; ``n`` spans the null space of ``B``: the env realises a wrench through
``F = B^+ tau``, so only forces in the range of ``B^T`` are realised as planned. ``x_s,k =
[0, -d_k, 0]`` and ``F_s,k = B^+ B_tau^-1 A_nu d_k`` are the steady state that holds the pose
against the sample's disturbance ``d_k`` (``nu = -d_k``, ``nu' = 0``): weighting deviations from
it, not from rest, is what makes the MPC offset-free with a correct ``d_hat`` (both are 0 for
``mpc``). The first move, ``tau = B F_0``, is applied every control period
(receding horizon) through the same direction-preserving saturation as the other controllers
(which then only removes OSQP's tolerance).

Solver: the condensed QP (``4 moves`` variables) is solved exactly by its unconstrained minimiser
when that is feasible (no constraint active; checked per row); otherwise by OSQP, one solver object
per batch row, warm-started, updated with ``update(q=...)`` only. If OSQP does not report
``solved``, the row falls back to the move the previous solution planned for this period, saturated,
and ``fallbacks`` (per row) counts it; ``predict`` never raises for it.

The set-up (the zero-order hold's ``expm``, the Riccati solution, ``B``'s null space, the products
that condense the QP and ``H^-1``) and the target's per-step products are ``baselines.portable_linalg``'s
and ``row_products``': fixed-order IEEE arithmetic without BLAS or LAPACK, so the QP has the same bits
on every CPU (docs/leaderboard.md, "Rounding").
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Any, cast

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse
from numba import njit
from pydantic import Field, model_validator
from pydantic.dataclasses import dataclass
from typing_extensions import Self

from baselines import portable_math as pm
from baselines.controllers import (
    N_OBSERVER,
    Controller,
    ObserverEstimates,
    _saturate_row,
    _Substeps,
    observer_update,
    row_products,
)
from baselines.lqr import (
    LinearWeights,
    _body_error,
    _PositiveWeight,
    _Weight,
    body_state_model,
    linear_model,
    riccati,
)
from baselines.portable_linalg import expm, inv, matmul, null_space, solve, solve_discrete_are
from baselines.steady_target import SteadyTarget, steady_wrench, to_body
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.flippers import pseudo_inverse
from ubvms_gym.sim.physics import body_to_earth, earth_to_body, earth_to_body_cs, wrap_angle
from ubvms_gym.tasks.track import O_ACC, O_RATE
from ubvms_gym.validation import DATACLASS_CONFIG, Integer, Number, StrictBool

#: Largest horizon (samples) and MPC step (control periods): the QP stays small enough to build.
MAX_HORIZON = 200
MAX_STEP = 20
#: OSQP's settings: tolerances tight enough that the first move matches a reference solve to 1e-6 N.
OSQP_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": True, "max_iter": 20000, "verbose": False,
}  # fmt: skip

_Horizon = Annotated[Integer, Field(ge=1, le=MAX_HORIZON, description=f"an integer in [1, {MAX_HORIZON}]")]
_Step = Annotated[Integer, Field(ge=1, le=MAX_STEP, description=f"an integer in [1, {MAX_STEP}]")]
_Moves = Annotated[Integer, Field(ge=1, le=MAX_HORIZON, description=f"an integer in [1, {MAX_HORIZON}]")]
_NonNeg = _Weight
_Pos = _PositiveWeight
_Margin = Annotated[Number, Field(gt=0.0, le=1.0, description="a number in (0, 1]")]
_HeadingMax = Annotated[Number, Field(ge=0.0, le=math.pi, description="an angle in [0, pi] rad")]


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class MPCGains(LinearWeights):
    """``LinearWeights`` plus the QP's shape (module docstring); ``q_xy``, the integral weights,
    ``step`` and ``q_rate`` default to the winner of ``python -m baselines.tune_mpc mpc``
    (docs/baselines.md).

    Attributes:
        horizon: prediction samples N, in [1, 200].
        step: control periods per sample (``Ts = step * control_period``), in [1, 20].
        moves: free moves (move blocking), in [1, horizon].
        q_rate: weight of the change of each flipper force between samples, 1/N^2.
        integral_limit: the error integral ``z`` is clamped to +-this, m s (rad s for yaw). With
            conditional integration (``z`` pauses while the last move had an active constraint),
            the integral's anti-windup: the MPC never asks beyond the limits, so there is no
            saturation gap to back-calculate from.
    """

    q_xy: _NonNeg = 1000.0
    q_int_xy: _NonNeg = 50.0
    q_int_psi: _NonNeg = 50.0
    horizon: _Horizon = 10
    step: _Step = 4
    moves: _Moves = 3
    q_rate: _NonNeg = 0.0
    integral_limit: _Pos = 1.0

    @model_validator(mode="after")
    def _moves_within_horizon(self) -> Self:
        if self.moves > self.horizon:
            raise ValueError(f"gain 'moves' must be <= horizon = {self.horizon}, got {self.moves}")
        return self


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class DOBCMPCGains(MPCGains):
    """``MPCGains`` plus the paper's observer (``SMCGains``' ``l0``-``l2``, ``substeps``, same
    defaults and bounds) and ``rate_horizon``, s: ``d_hat'`` is extrapolated for at most this long.

    Offset-free through ``d_hat``, so the integral weights default to 0; ``q_xy``, ``q_psi``,
    ``r``, ``q_rate``, ``step`` and ``rate_horizon`` default to the winner of
    ``python -m baselines.tune_mpc dobc_mpc``.

    The steady-state target calculator (``baselines.steady_target``; off by default, so ``dobc_mpc``
    is unchanged; ``dobc_mpc_sst`` turns it on):

    Attributes:
        steady_target: regulate to the constrained steady state of the nominal plant against
            ``d_hat`` instead of to the set-point.
        target_margin: the target's forces stay within ``target_margin * f_max``, in (0, 1]; 0.9
            (chosen on the train suite, seeds 20000-20009, among 0.8-1) leaves a tenth of each
            flipper to regulate against what the nominal model gets wrong.
        target_heading_max: the largest heading offset of the target from the set-point, rad, in
            [0, pi]; 0 keeps the set-point's heading (the target may then only drift).
    """

    q_psi: _NonNeg = 300.0
    q_int_xy: _NonNeg = 0.0
    q_int_psi: _NonNeg = 0.0
    r: _Pos = 0.001
    q_rate: _NonNeg = 0.05
    l0: _Pos = 6.0
    l1: _Pos = 4.0
    l2: _Pos = 1.0
    substeps: _Substeps = 10
    rate_horizon: _NonNeg = 0.5
    steady_target: StrictBool = False
    target_margin: _Margin = 0.9
    target_heading_max: _HeadingMax = math.pi / 4


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class SteadyTargetMPCGains(DOBCMPCGains):
    """``DOBCMPCGains`` with the steady-state target calculator on (``dobc_mpc_sst``; ``steady_target``)."""

    steady_target: StrictBool = True


def move_blocks(horizon: int, moves: int) -> np.ndarray:
    """Move index of each sample, (horizon,) int: sample 0 has move 0, the rest split evenly."""
    if moves == 1:
        return np.zeros(horizon, dtype=np.int64)
    rest = np.array_split(np.arange(horizon - 1), moves - 1)
    out = np.zeros(horizon, dtype=np.int64)
    for j, part in enumerate(rest):
        out[1 + part] = j + 1
    return out


@dataclasses.dataclass(frozen=True)
class CondensedQP:
    """``min 1/2 U^T H U + g^T U`` with ``g = gx x0 + gd D + gf F_prev``, ``l <= A U <= u``.

    ``U`` (4 moves,) the moves' forces, N; ``x0`` (9,) the body state; ``D`` (3 horizon,) the body
    disturbance per sample; ``F_prev`` (4,). ``ad``, ``bd``, ``ed`` the sampled model, ``p`` the
    terminal weight, ``blocks`` the move of each sample, ``ts`` the sample time, s.

    The steady-state target's terms (used only by ``steady_target``): ``g`` gains ``gxs dx + gfs dF +
    gw w`` for a target moved by ``dx`` (9,) and ``dF`` (4,) from ``x_s,k``, ``F_s,k`` and a constant
    input ``w`` (3,, m/s^2, rad/s^2) added to ``nu'`` over the horizon.
    """

    h: np.ndarray
    gx: np.ndarray
    gd: np.ndarray
    gf: np.ndarray
    a: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    ad: np.ndarray
    bd: np.ndarray
    ed: np.ndarray
    p: np.ndarray
    blocks: np.ndarray
    ts: float
    gxs: np.ndarray
    gfs: np.ndarray
    gw: np.ndarray


def _dare(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The DARE's solution (``portable_linalg.solve_discrete_are``'s arguments): by doubling, the same bits
    on every CPU; where the doubling refuses its solution (a very cheap control, from about ``r = 1e-8``),
    SciPy's (LAPACK: its last bits depend on the CPU), which raises where it fails in turn."""
    try:
        return solve_discrete_are(a, b, q, r)
    except np.linalg.LinAlgError:
        return np.asarray(scipy.linalg.solve_discrete_are(a, b, q, r))


def _null_rows(b: np.ndarray) -> np.ndarray:
    """The null space of ``b`` (3, 4) as rows, (4 - rank, 4): ``portable_linalg.null_space``'s, or
    for a rank below 3 SciPy's (LAPACK)."""
    try:
        return null_space(b).T
    except np.linalg.LinAlgError:
        return np.asarray(scipy.linalg.null_space(b)).T


def sampled_model(
    gains: MPCGains, dt: float, b: np.ndarray, plant: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Zero-order-hold ``(Ad (9, 9), Bd (9, 4), Ed (9, 3), P (9, 9), Ts)`` of the prediction model."""
    ts = gains.step * dt
    a_nu, b_tau = linear_model(plant)
    a, bf = body_state_model(a_nu, matmul(b_tau, b))
    e = np.zeros((9, 3))
    e[0:3] = np.eye(3)
    big = np.zeros((16, 16))
    big[:9, :9], big[:9, 9:13], big[:9, 13:16] = a, bf, e
    phi = expm(big * ts)
    ad, bd, ed = phi[:9, :9], phi[:9, 9:13], phi[:9, 13:16]
    q = ts * np.diag(gains.state_weights())
    # Zero-weight integrators are unobserved on the unit circle: the Riccati equation without them.
    idx = np.r_[0:6, np.flatnonzero(gains.state_weights()[6:] > 0.0) + 6]
    p = np.zeros((9, 9))
    with riccati("dobc_mpc" if isinstance(gains, DOBCMPCGains) else "mpc", gains):
        p[np.ix_(idx, idx)] = _dare(ad[np.ix_(idx, idx)], bd[idx], q[np.ix_(idx, idx)], ts * gains.r * np.eye(4))
        if not np.isfinite(p).all():
            raise np.linalg.LinAlgError("the solution is not finite")
    return ad, bd, ed, p, ts


def build_qp(gains: MPCGains, dt: float, b: np.ndarray, f_max: float, plant: np.ndarray) -> CondensedQP:
    """The condensed QP of the module docstring for control period ``dt`` (s) and allocation ``b`` (3, 4)."""
    ad, bd, ed, p, ts = sampled_model(gains, dt, b, plant)
    n, m = gains.horizon, gains.moves
    blocks = move_blocks(n, m)
    sel = np.zeros((n, 4, 4 * m))  # F_k = sel[k] U
    for k, j in enumerate(blocks):
        sel[k, :, 4 * j : 4 * j + 4] = np.eye(4)
    phi = np.zeros((n, 9, 9))  # x_{k+1} = phi[k] x0 + gam[k] U + lam[k] D
    gam = np.zeros((n, 9, 4 * m))
    lam = np.zeros((n, 9, 3 * n))
    x_phi, x_gam, x_lam = np.eye(9), np.zeros((9, 4 * m)), np.zeros((9, 3 * n))
    for k in range(n):
        x_phi, x_gam, x_lam = matmul(ad, x_phi), matmul(ad, x_gam) + matmul(bd, sel[k]), matmul(ad, x_lam)
        x_lam[:, 3 * k : 3 * k + 3] += ed
        phi[k], gam[k], lam[k] = x_phi, x_gam, x_lam
    q = ts * np.diag(gains.state_weights())
    # The steady state that holds the pose against d_k: nu_s = -d_k, F_s = B^+ B_tau^-1 A_nu d_k.
    a_nu, b_tau = linear_model(plant)
    # A constant input w on nu' (zero-order hold): x_{k+1} gains lamw[k] w.
    big = np.zeros((12, 12))
    big[:9, :9] = body_state_model(a_nu, b_tau)[0]
    big[3:6, 9:12] = np.eye(3)
    ew = expm(big * ts)[:9, 9:12]
    x_w = np.zeros((9, 3))
    gxs, gfs, gw = np.zeros((4 * m, 9)), np.zeros((4 * m, 4)), np.zeros((4 * m, 3))
    hold = matmul(pseudo_inverse(b), solve(b_tau, a_nu))
    h = np.zeros((4 * m, 4 * m))
    gx, gd, gf = np.zeros((4 * m, 9)), np.zeros((4 * m, 3 * n)), np.zeros((4 * m, 4))
    for k in range(n):
        w = p if k == n - 1 else q
        pick = np.zeros((3, 3 * n))  # D -> d_k
        pick[:, 3 * k : 3 * k + 3] = np.eye(3)
        shift = np.zeros((9, 3 * n))  # x_{k+1} - x_s,k = phi x0 + gam U + (lam + shift) D
        shift[3:6] = pick
        gtw = matmul(gam[k].T, w)
        h += matmul(gtw, gam[k]) + matmul(ts * gains.r * sel[k].T, sel[k])
        gx += matmul(gtw, phi[k])
        gd += matmul(gtw, lam[k] + shift) - matmul(matmul(ts * gains.r * sel[k].T, hold), pick)
        diff = sel[k] - (sel[k - 1] if k else 0.0)
        h += matmul(gains.q_rate * diff.T, diff)
        x_w = matmul(ad, x_w) + ew
        gw += matmul(gtw, x_w)
        gxs -= gtw
        gfs -= ts * gains.r * sel[k].T
    gf -= gains.q_rate * sel[0].T
    null = _null_rows(b)
    a = np.vstack([np.eye(4 * m), np.kron(np.eye(m), null)])
    lower = np.r_[np.full(4 * m, -f_max), np.zeros(m * null.shape[0])]
    upper = np.r_[np.full(4 * m, f_max), np.zeros(m * null.shape[0])]
    # OSQP's form: 1/2 U^T H U + g^T U, so twice the cost.
    return CondensedQP(
        2 * h, 2 * gx, 2 * gd, 2 * gf, a, lower, upper, ad, bd, ed, p, blocks, ts, 2 * gxs, 2 * gfs, 2 * gw
    )


@njit(cache=True)
def _prepare(obs, start, st, dt, g, use_obs, col, zlim, x0, dh_b, dd_b):
    """Per row: observer and integral updates, the body state ``x0`` (n, 9) and the body-frame
    ``d_hat``, ``d_hat'`` (n, 3 each). ``g``: l0, l1, l2, substeps; state columns from ``col``:
    z (3), F_prev (4), F_next (4), whether the last move was constrained (1)."""
    nsub = int(g[3])
    h = dt / nsub
    for i in range(obs.shape[0]):
        x, y, psi = obs[i, 0], obs[i, 1], obs[i, 2]
        if start[i]:
            for j in range(col, col + 12):
                st[i, j] = 0.0
        if use_obs:
            wx, wy, wr = body_to_earth(psi, obs[i, 3], obs[i, 4], obs[i, 5])
            observer_update(i, st, start[i], x, y, psi, wx, wy, wr, h, nsub, g[0], g[1], g[2])
            dh_b[i, 0], dh_b[i, 1], dh_b[i, 2] = earth_to_body(psi, st[i, 3], st[i, 4], st[i, 5])
            dd_b[i, 0], dd_b[i, 1], dd_b[i, 2] = earth_to_body(psi, st[i, 6], st[i, 7], st[i, 8])
        # Conditional integration: while the last move had an active constraint, an axis only
        # integrates an error that shrinks its integral (no deeper windup).
        e = (x - obs[i, 6], y - obs[i, 7], wrap_angle(psi - obs[i, 8]))
        for j in range(3):
            z = st[i, col + j]
            if st[i, col + 11] == 0.0 or e[j] * z < 0.0:
                st[i, col + j] = min(max(z + dt * e[j], -zlim), zlim)
        xb = _body_error(i, obs, st, col)
        for j in range(9):
            x0[i, j] = xb[j]


def _reference_motion(obs: np.ndarray, t_mid: np.ndarray) -> np.ndarray:
    """The reference's rate at the samples' midpoints, ``J(psi)^T (eta_d' + eta_d'' t)`` (n, N, 3), body
    frame at the current heading, from the track observation (columns ``O_RATE``, ``O_ACC``)."""
    rate = obs[:, None, O_RATE : O_RATE + 3] + obs[:, None, O_ACC : O_ACC + 3] * t_mid[None, :, None]
    psi = obs[:, 2:3]
    c, s = pm.cos(psi), pm.sin(psi)  # not NumPy's: its float64 loops differ between CPUs (portable_math)
    return np.stack(earth_to_body_cs.py_func(c, s, *np.moveaxis(rate, -1, 0)), axis=-1)


@njit(cache=True)
def _apply(forces_plan, tau_cmd, cap, b, b_pinv, f_max, forces, tau_out):
    """``tau = B F`` of each row's planned first move, saturated (removes OSQP's tolerance)."""
    for i in range(forces_plan.shape[0]):
        for j in range(3):
            acc = 0.0
            for q in range(4):
                acc += b[j, q] * forces_plan[i, q]
            tau_cmd[i, j] = acc
        _saturate_row(i, tau_cmd, cap, b, b_pinv, f_max, forces, tau_out)


class MPCController(ObserverEstimates, Controller):
    """Constrained linear MPC on the flipper forces (module docstring); ``observer=True`` is ``dobc_mpc``.

    State per row: the observer's columns (``dobc_mpc`` only), then the earth error integral z (3),
    the force applied last F_prev (4), the previous plan's move for this period F_next (4) and
    whether the last move had an active constraint (1; the integral pauses then).
    Attributes: ``qp`` (``CondensedQP``), ``fallbacks`` (n,) solver failures per row since the rows
    started, ``osqp_solves`` (n,) calls that needed OSQP (the rest were unconstrained).
    """

    def __init__(self, config: TaskConfig, gains: MPCGains, observer: bool) -> None:
        self.observer = observer
        self._col = N_OBSERVER if observer else 0
        super().__init__(config, gains, self._col + 12)
        self.qp = build_qp(gains, self.dt, self.b, self.f_max, self.plant)
        self._h_inv = inv(self.qp.h)
        self._p_upper = scipy.sparse.csc_matrix(np.triu(self.qp.h))
        self._a_sparse = scipy.sparse.csc_matrix(self.qp.a)
        og_gains = cast(DOBCMPCGains, gains)  # the observer's gains exist when it does
        og = (og_gains.l0, og_gains.l1, og_gains.l2, og_gains.substeps) if observer else (1.0, 1.0, 1.0, 1)
        self._g = np.array(og, dtype=np.float64)
        n = gains.horizon
        t_mid = (np.arange(n) + 0.5) * self.qp.ts
        self._t_mid = np.minimum(t_mid, og_gains.rate_horizon) if observer else t_mid
        self._t_ref = t_mid
        # The move planned for the next control period: the first sample lasts `step` periods.
        self._next_move = int(self.qp.blocks[1]) if gains.step == 1 and n > 1 else 0
        self._solvers: list[osqp.OSQP] = []
        self.fallbacks = np.zeros(0, dtype=np.int64)
        self.osqp_solves = np.zeros(0, dtype=np.int64)
        self.target: SteadyTarget | None = None
        self.target_offset = np.zeros(0)
        if observer and og_gains.steady_target:
            self.target = SteadyTarget(
                self.plant, self.b_pinv, self.f_max, float(og_gains.target_margin), float(og_gains.target_heading_max)
            )
            a_nu, b_tau = linear_model(self.plant)
            self._a_nu, self._b_tau = a_nu, b_tau
            self._d_lin = -solve(b_tau, a_nu)  # tau = D nu, the linear model's steady wrench

    def __getstate__(self) -> dict[str, Any]:
        # OSQP's solvers hold its extension module, which no pickle takes: a copy sets up its own on
        # its next solve, from a cold start (its plans agree with the original's to the solver's
        # 1e-8 tolerance, not bit for bit).
        return {**self.__dict__, "_solvers": []}

    def _solver(self, i: int) -> osqp.OSQP:
        while len(self._solvers) <= i:
            s = osqp.OSQP()
            s.setup(self._p_upper, np.zeros(self.qp.h.shape[0]), self._a_sparse, self.qp.lower, self.qp.upper,
                    **OSQP_SETTINGS)  # fmt: skip
            self._solvers.append(s)
        return self._solvers[i]

    def _disturbance(self, obs: np.ndarray, start: np.ndarray, dh: np.ndarray, dd: np.ndarray) -> None:
        """The disturbance the plan uses, body frame, (n, 3) each, in place: the observer's (or none).

        A hook for a diagnostic that plans with other knowledge (``baselines.privileged``)."""

    def _target_terms(self, obs: np.ndarray, x0: np.ndarray, d0: np.ndarray) -> np.ndarray:
        """The QP's linear term (n, 4 moves) that moves each row's target to its constrained steady state.

        ``x0`` (n, 9): the body state (its entry 2 the wrapped heading error); ``d0`` (n, 3): the plan's
        first-sample disturbance, body frame at the current heading.
        """
        target = self.target
        assert target is not None
        n = obs.shape[0]
        psi, psi_d = obs[:, 2].astype(np.float64), obs[:, 8].astype(np.float64)
        d_e = to_body(-psi, d0)  # J(psi) d0: the plan's disturbance in the earth frame
        delta, v = target.solve_batch(d_e, psi_d, x0[:, 2])
        self.target_offset[:] = delta
        v_m = to_body(psi - psi_d - delta, v)  # J(psi)^T J(psi_s) v: the drift in the plan's frame
        nu_s = -d0 + v_m
        tau_s = steady_wrench(nu_s, self.plant)
        dx = np.zeros((n, 9))
        dx[:, 2], dx[:, 3:6] = delta, v_m
        dforce = row_products(tau_s + row_products(d0, self._d_lin), self.b_pinv)
        # The plan's model holds (nu_s, F_s) steady: nu' = A_nu nu + B_tau tau + w = 0 there.
        w = -(row_products(nu_s, self._a_nu) + row_products(tau_s, self._b_tau))
        return row_products(dx, self.qp.gxs) + row_products(dforce, self.qp.gfs) + row_products(w, self.qp.gw)

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        n = obs.shape[0]
        if self.fallbacks.shape[0] != n:
            self.fallbacks = np.zeros(n, dtype=np.int64)
            self.osqp_solves = np.zeros(n, dtype=np.int64)
            self.target_offset = np.zeros(n)
            if self.target is not None:
                self.target.resize(n)
        self.fallbacks[start] = 0
        self.osqp_solves[start] = 0
        st, c = self._state, self._col
        assert st is not None  # predict made it for these rows
        x0, dh, dd = np.zeros((n, 9)), np.zeros((n, 3)), np.zeros((n, 3))
        _prepare(obs, start, st, self.dt, self._g, self.observer, c, float(self.gains.integral_limit), x0, dh, dd)
        self._disturbance(obs, start, dh, dd)
        d = dh[:, None, :] + dd[:, None, :] * self._t_mid[None, :, None]
        if self.gains.feedforward and self.track_reference and obs.shape[1] > O_ACC:
            d -= _reference_motion(obs, self._t_ref)
        d0 = d[:, 0, :].copy()
        d = d.reshape(n, -1)
        g = row_products(x0, self.qp.gx) + row_products(d, self.qp.gd) + row_products(st[:, c + 3 : c + 7], self.qp.gf)
        if self.target is not None:
            g += self._target_terms(obs, x0, d0)
        u = -row_products(g, self._h_inv)  # unconstrained minimisers, one row each
        plan = np.empty((n, 4))
        nxt = 4 * self._next_move
        au = row_products(u, self.qp.a)
        feasible = ((au >= self.qp.lower - 1e-9) & (au <= self.qp.upper + 1e-9)).all(axis=1)
        for i in np.flatnonzero(~feasible):
            solver = self._solver(int(i))
            solver.update(q=g[i])
            res = solver.solve(raise_error=False)
            self.osqp_solves[i] += 1
            if res.info.status_val == osqp.SolverStatus.OSQP_SOLVED:
                u[i] = res.x
            else:
                self.fallbacks[i] += 1
                u[i, 0:4] = np.clip(st[i, c + 7 : c + 11], -self.f_max, self.f_max)
                u[i, nxt : nxt + 4] = u[i, 0:4]
        plan[:] = u[:, 0:4]
        st[:, c + 7 : c + 11] = u[:, nxt : nxt + 4]
        _apply(plan, self.tau_command, self.cap, self.b, self.b_pinv, self.f_max, self._forces, self.tau_applied)
        st[:, c + 3 : c + 7] = self._forces
        st[:, c + 11] = ~feasible


__all__ = [
    "DOBCMPCGains",
    "MPCController",
    "MPCGains",
    "SteadyTargetMPCGains",
    "build_qp",
    "move_blocks",
    "sampled_model",
]
