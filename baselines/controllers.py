"""The paper's controllers and two reference baselines behind Stable-Baselines3's ``predict``.

Every controller sees only the observation (``ubvms_gym.envs.station.OBS_NAMES``), the nominal model
(``NOMINAL_PLANT``), the flippers' geometry and limits and the control period; never the env's
true plant, state, info or disturbance. Channels are the earth-frame pose (SPEC 6): ``x1 = eta``
(obs 0-2), ``x2 = J(psi) nu`` (from obs 3-5), target obs 6-8. Station task: the target is constant
(``x_d' = x_d'' = 0``). Track task (``UBVMS-Track-v0``): ``x_d'`` and ``x_d''`` are the observation's
columns 15-17 and 18-20 (earth frame), the feedforward of the paper's eq. 9-11; a controller's
``feedforward`` gain (default True) uses them, False treats the reference as if it stood still.
A channel command ``tau_M`` (m/s^2, m/s^2, rad/s^2, earth) maps to the body wrench
``tau = M J(psi)^T tau_M`` (N, N, N m).

Saturation: the commanded wrench is scaled as a whole (direction kept) until no flipper exceeds
its 10 N under the allocation ``F = B^+ tau`` (``ubvms_gym.sim.flippers.allocate``, the env's own
rule), so both action modes realise the same wrench: ``action_mode="wrench"`` sends it over
capacity (already within [-1, 1]), ``"flipper"`` through ``wrench_to_flipper_action_batch``.

Observer discretisation: paper eq. 7 is continuous; here it runs ``substeps`` explicit Euler steps
per control period between two observations, fed the measurement ``x1`` and velocity ``J nu``
linearly interpolated between the previous and the current observation (a first-order hold of
samples both already known, so causal; a zero-order hold lags by a period and biases ``d_hat`` by
about ``x2' dt / 2``). Heading errors wrap to (-pi, pi].
"""

from __future__ import annotations

import dataclasses
import difflib
from typing import Annotated, Any, ClassVar

import numpy as np
from numba import njit, prange
from pydantic import BeforeValidator, Field, model_validator
from pydantic.dataclasses import dataclass
from typing_extensions import Self

from baselines.laws import LAW_ANTSMC, LAW_NTSMC, observer_substep, smc_law
from ubvms_gym.io import short
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.flippers import allocate, pseudo_inverse, wrench_to_flipper_action_batch
from ubvms_gym.sim.params import NOMINAL_PLANT, THRUST_MODELS
from ubvms_gym.sim.physics import body_accel, body_to_earth, earth_to_body, wrap_angle
from ubvms_gym.tasks.track import O_ACC, O_RATE
from ubvms_gym.validation import (
    DATACLASS_CONFIG,
    Integer,
    Number,
    Ordered,
    StrictBool,
    is_scalar,
    numeric_array,
    reject_unknown,
    validated,
)

#: Batches at least this large use the threaded kernels.
PARALLEL_FROM = 4096

# Observer state columns: z0 (3), z1 = d_hat (3), z2 = d_hat' (3), previous x1 (3), previous J nu (3).
_Z0, _Z1, _Z2, _PX, _PW = 0, 3, 6, 9, 12
_N_OBSERVER = 15
#: Columns of the observer's state per row (the first ones of a controller's state).
N_OBSERVER = _N_OBSERVER


# ----------------------------------------------------------------------------------------------
# Gains


#: Largest gain of either law, smallest ``beta`` (the law divides by it), largest ``q`` and
#: observer ``substeps`` (they are loop counts of ``predict``). Derivation: ``SMCGains``, ``PIDGains``.
MAX_GAIN = 1e6
MIN_BETA = 1e-6
MAX_Q = 99
MAX_OBSERVER_SUBSTEPS = 10_000
#: Largest observation magnitude ``predict`` accepts: float32's, the env's observation type.
MAX_OBSERVATION = float(np.finfo(np.float32).max)

# Without a description: a wrong type reads "must be a number", a bound "must be <= 1e+06".
_Positive = Annotated[Number, Field(gt=0.0, le=MAX_GAIN)]
_NonNegative = Annotated[Number, Field(ge=0.0, le=MAX_GAIN)]
_Count = Annotated[Integer, Field(ge=1, description="a positive integer")]
_Beta = Annotated[Number, Field(ge=MIN_BETA, le=MAX_GAIN)]
_Q = Annotated[Integer, Field(ge=1, le=MAX_Q, description=f"an integer in [1, {MAX_Q}]")]
_Substeps = Annotated[
    Integer, Field(ge=1, le=MAX_OBSERVER_SUBSTEPS, description=f"an integer in [1, {MAX_OBSERVER_SUBSTEPS}]")
]


class _Gains:
    """Shared constructor: keyword gains, unknown names rejected with the valid list."""

    key_label: ClassVar[str] = "gain"

    @classmethod
    def from_kwargs(cls, controller: str, *, strict: bool = True, **kwargs: Any) -> Any:
        """The gains with ``kwargs`` overriding the defaults; ``strict=False`` parses strings
        ("7" for a float field, as from a command line). Raises ValueError naming the gain; an
        unknown one is named with the closest valid gain (``difflib``) and the valid ones, as an
        unknown env keyword is (``TaskConfig.check_keywords``)."""
        valid = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        unknown = sorted(set(kwargs) - set(valid), key=str)
        close = difflib.get_close_matches(str(unknown[0]), valid, n=1) if unknown else []
        hint = f"; did you mean {close[0]!r}?" if close else ";"
        reject_unknown(valid, kwargs, f"unknown gain(s) {{keys}} for controller {controller!r}{hint} valid: {{valid}}")
        return validated(cls, kwargs, strict=None if strict else False)


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class SMCGains(_Gains):
    """Sliding-mode and observer gains (paper section 4), the same for the three earth channels.

    Attributes:
        beta: surface weight beta > 0.
        p, q: positive odd integers with 1 < p/q < 2 (exponent p/q of the surface).
        k: linear reaching gain, 1/s (the law's ``k s``).
        eta: switching gain in channel acceleration, m/s^2 (rad/s^2 for yaw).
        l0, l1, l2: observer gains lambda_0..2 (paper eq. 7); l2 bounds the d'' it follows.
        substeps: explicit Euler observer steps per control period.
        boundary_layer: 0 keeps the paper's ``sign(s)``; phi > 0 replaces it by ``sat(s / phi)``
            (a documented deviation, off by default).
        feedforward: track task: use the reference's rate and acceleration (``e2 = x_d' - x2``,
            ``x_d''`` in eq. 11); False sets both to 0. No effect on the station task.

    Bounds, so that ``tau_M`` stays finite for every observation ``predict`` accepts (finite, within
    float32, the env's type) and ``predict`` ends: ``beta`` in [1e-6, 1e6]; ``k``, ``l0``-``l2`` in
    (0, 1e6]; ``eta``, ``boundary_layer`` in [0, 1e6]; ``q <= 99`` (so ``p < 198``; the roots loop
    ``p`` and ``2q - p`` times); ``substeps`` in [1, 10000] (``10**12`` would run ``predict`` for
    hours). Derivation (ANTSMC; NTSMC is smaller): with ``|e1|, |e2 - d_hat| <= X`` (X >= 1) and
    ``1 < p/q < 2``, ``|s| <= X^2 / beta + (1 + X^2)^2 pi/2`` and ``|L| <= (1 + X^2)(1 + 2 pi X)``,
    so ``|tau_M| <= 1e6 X (1 + X^2)(1 + 2 pi X) + 1e6 |s| + |f| + |d_hat'| + 1e6``: about 2e162 for
    X = 7e38, twice float32's largest value, where float64 ends at 1.8e308. The observer stays
    finite too: ``z2`` moves by at most ``l2 h`` per substep, ``z0``, ``z1`` by powers 2/3 and 1/2
    of their errors. ``k = 1e308`` (accepted before) made ``k s`` infinite and the action NaN.
    """

    beta: _Beta = 0.5
    p: _Count = 5
    q: _Q = 3
    k: _Positive = 7.0
    eta: _NonNegative = 0.5
    l0: _Positive = 6.0
    l1: _Positive = 4.0
    l2: _Positive = 1.0
    substeps: _Substeps = 10
    boundary_layer: _NonNegative = 0.0
    feedforward: StrictBool = True

    @model_validator(mode="after")
    def _odd_exponent(self) -> Self:
        if self.p % 2 == 0 or self.q % 2 == 0 or not 1 < self.p / self.q < 2:
            raise ValueError(f"p and q must be odd with 1 < p/q < 2 (paper eq. 10), got p={self.p}, q={self.q}")
        return self

    def as_array(self) -> np.ndarray:
        """Kernel vector (11,): beta, p, q, k, eta, l0, l1, l2, substeps, boundary_layer, feedforward."""
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)], dtype=np.float64)


#: ``dobc_antsmc_bl``'s boundary layer, chosen on the train suite by
#: ``python -m baselines.tune_boundary_layer`` (the grid, its surface and the rule are in its docstring).
TUNED_BOUNDARY_LAYER = 0.5


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class SmoothedSMCGains(SMCGains):
    """``SMCGains`` with the tuned boundary layer on by default (``dobc_antsmc_bl``).

    The paper's gains, ``sign(s)`` replaced by ``sat(s / phi)`` with ``phi = TUNED_BOUNDARY_LAYER``
    (0.5; m/s on x, y, rad/s on psi, the units of ``s``); every gain, ``boundary_layer`` included,
    still overrides and validates as in ``SMCGains``.
    """

    boundary_layer: _NonNegative = TUNED_BOUNDARY_LAYER


def _per_channel(value: Any) -> Any:
    # One number (a 0-d array too) means the same gain on the three channels (x, y, psi).
    return (value, value, value) if is_scalar(value) else value


_Channels = Annotated[
    tuple[_NonNegative, _NonNegative, _NonNegative],
    BeforeValidator(_per_channel),
    Ordered,
    Field(description=f"a number in [0, {MAX_GAIN:g}] or 3 of them (x, y, psi)"),
]


#: Tuned closed-loop bandwidths of the PID, rad/s (``python -m baselines.tune_pid``).
PID_W_XY, PID_W_PSI = 2.5, 4.0
_P = NOMINAL_PLANT


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class PIDGains(_Gains):
    """Earth-frame PID per channel (x, y, psi), in channel acceleration per unit error.

    ``a = kp e1 + ki int(e1) dt - kd J nu`` (m/s^2 or rad/s^2), ``tau = M J^T a``. The defaults
    are ``from_bandwidth(2.5, 4.0, zeta=1, tracking=0.05)``: each nominal channel's closed loop
    has a triple pole at ``-2.5`` rad/s (x, y) or ``-4`` rad/s (psi), the best mean return of the
    grid searched by ``python -m baselines.tune_pid`` (the surface is flat within ~5 % nearby).
    ``tracking``: anti-windup back-calculation time constant, s; the integrator is bled by the
    part of the command the flippers cannot give. ``feedforward`` (track task): the derivative acts
    on the velocity error ``x_d' - J nu`` and the command adds ``x_d'' + (d/m) x_d'`` (the nominal
    channel's inverse dynamics), so the error obeys the same closed loop as at a fixed target.

    Bounds: ``kp``, ``ki``, ``kd`` in [0, 1e6], ``tracking`` in (0, 1e6] and, checked when the
    controller is built, ``>= control_period / 2``. Saturated, the back-calculation is the explicit
    Euler step ``int <- (1 - dt / tracking) int + ...``, which grows without bound once
    ``dt / tracking > 2`` (``tracking = 0.02`` at dt = 0.05 reached 1e70 in 400 steps). With a
    bounded integrator and ``|e1|, |J nu| <= X``, ``|a| <= 1e6 (2 X + |int|)``: finite.
    """

    kp: _Channels = (3 * PID_W_XY**2, 3 * PID_W_XY**2, 3 * PID_W_PSI**2)
    ki: _Channels = (PID_W_XY**3, PID_W_XY**3, PID_W_PSI**3)
    kd: _Channels = (
        3 * PID_W_XY - _P.d1 / _P.m1,
        3 * PID_W_XY - _P.d2 / _P.m2,
        3 * PID_W_PSI - _P.d6 / _P.m6,
    )
    tracking: _Positive = 0.05
    feedforward: StrictBool = True

    @staticmethod
    def from_bandwidth(w_xy: float, w_psi: float, zeta: float = 1.0, tracking: float = 1.0) -> PIDGains:
        """Gains placing each nominal channel's closed-loop poles at the roots of
        ``(s + w)(s^2 + 2 zeta w s + w^2)`` (a triple pole at ``-w`` for ``zeta = 1``), w in rad/s.

        Channel model ``x'' = a - (d/m) x'``: ``kd = (1 + 2 zeta) w - d/m``, ``kp = (1 + 2 zeta) w^2``,
        ``ki = w^3``.
        """
        p = NOMINAL_PLANT
        ws = (w_xy, w_xy, w_psi)
        damp = (p.d1 / p.m1, p.d2 / p.m2, p.d6 / p.m6)
        c = 1.0 + 2.0 * zeta
        kd = tuple(max(c * w - dm, 0.0) for w, dm in zip(ws, damp))
        return PIDGains(kp=tuple(c * w * w for w in ws), ki=tuple(w**3 for w in ws), kd=kd, tracking=tracking)  # type: ignore[arg-type]

    def as_array(self) -> np.ndarray:
        """Kernel vector (11,): kp (3), ki (3), kd (3), tracking, feedforward."""
        return np.array([*self.kp, *self.ki, *self.kd, self.tracking, self.feedforward], dtype=np.float64)


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class NoGains(_Gains):
    """The zero controller has no gains."""


# ----------------------------------------------------------------------------------------------
# Batched kernels (one row per env). Rows are indexed, not viewed, as in ubvms_gym.sim.kernel.


@njit(cache=True)
def _saturate_row(i, tau_cmd, cap, b, b_pinv, f_max, forces, tau_out):
    """Realisable wrench of row i (N, N, N m): ``B F`` with ``F = B^+ tau`` scaled as a whole to f_max.

    Direction-preserving, by the env's own allocation rule (``ubvms_gym.sim.flippers.allocate``). The
    result is inside the capacity per axis, so the env's per-axis clip of a wrench action never
    acts: that clip bends a saturated oblique command toward the box corner, which cost the
    sliding-mode laws their convergence against an oblique 0.5 m/s current (README, deviations).
    """
    allocate(tau_cmd[i, 0], tau_cmd[i, 1], tau_cmd[i, 2], b_pinv, f_max, forces, i, 0)
    for j in range(3):
        acc = 0.0
        for q in range(4):
            acc += b[j, q] * forces[i, q]
        # B B^+ = I, so this is the command itself when feasible; clamp the rounding so the
        # action stays within [-1, 1] exactly.
        tau_out[i, j] = min(max(acc, -cap[j]), cap[j])


@njit(cache=True)
def _body_from_channel(psi, a0, a1, a2, plant):
    """``tau = M J(psi)^T a``: earth channel accelerations to the nominal body wrench, N, N, N m."""
    bu, bv, br = earth_to_body(psi, a0, a1, a2)
    return plant[0, 0] * bu, plant[0, 1] * bv, plant[0, 2] * br


@njit(cache=True)
def _observer_advance(i, st, x, y, psi, wx, wy, wr, h, nsub, l0, l1, l2):
    """Advance row i's observer over one control period to the new measurement (x, y, psi, J nu).

    ``nsub`` Euler substeps; the measurement is interpolated linearly from the stored previous one.
    The three channels are stepped side by side so their dependency chains overlap in the CPU.
    """
    xa, ya, pa = st[i, _PX], st[i, _PX + 1], st[i, _PX + 2]
    dx, dy, dp = x - xa, y - ya, wrap_angle(psi - pa)
    ua, va, ra = st[i, _PW], st[i, _PW + 1], st[i, _PW + 2]
    du, dv, dr = wx - ua, wy - va, wr - ra
    a0, a1, a2 = st[i, _Z0], st[i, _Z0 + 1], st[i, _Z0 + 2]
    b0, b1, b2 = st[i, _Z1], st[i, _Z1 + 1], st[i, _Z1 + 2]
    c0, c1, c2 = st[i, _Z2], st[i, _Z2 + 1], st[i, _Z2 + 2]
    inv = 1.0 / nsub
    for m in range(1, nsub + 1):
        f = m * inv
        a0, b0, c0 = observer_substep(a0, b0, c0, xa + f * dx, ua + f * du, h, l0, l1, l2, False)
        a1, b1, c1 = observer_substep(a1, b1, c1, ya + f * dy, va + f * dv, h, l0, l1, l2, False)
        a2, b2, c2 = observer_substep(a2, b2, c2, pa + f * dp, ra + f * dr, h, l0, l1, l2, True)
    st[i, _Z0], st[i, _Z0 + 1], st[i, _Z0 + 2] = a0, a1, a2
    st[i, _Z1], st[i, _Z1 + 1], st[i, _Z1 + 2] = b0, b1, b2
    st[i, _Z2], st[i, _Z2 + 1], st[i, _Z2 + 2] = c0, c1, c2


@njit(cache=True)
def observer_update(i, st, start, x, y, psi, wx, wy, wr, h, nsub, l0, l1, l2):
    """Row i's observer (columns 0-14 of ``st``) at the new measurement (x, y, psi, J nu).

    ``start``: (re)start it at the measurement with ``d_hat = d_hat' = 0``; otherwise advance it
    over one control period (``_observer_advance``). Either way the measurement is stored as the
    previous one. Shared by the sliding-mode kernel and ``baselines.mpc``.
    """
    if start:
        st[i, _Z0], st[i, _Z0 + 1], st[i, _Z0 + 2] = x, y, psi
        for j in range(_Z1, _PX):
            st[i, j] = 0.0
    else:
        _observer_advance(i, st, x, y, psi, wx, wy, wr, h, nsub, l0, l1, l2)
    st[i, _PX], st[i, _PX + 1], st[i, _PX + 2] = x, y, psi
    st[i, _PW], st[i, _PW + 1], st[i, _PW + 2] = wx, wy, wr


@njit(cache=True)
def reference_feedforward(obs, i, on):
    """Row i's reference rate and acceleration (x_d', y_d', psi_d', x_d'', y_d'', psi_d''; earth frame)
    from the track observation's columns ``O_RATE`` and ``O_ACC``; zeros when ``on`` is False (the
    station task, or the feedforward switched off)."""
    if not on:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return (
        obs[i, O_RATE], obs[i, O_RATE + 1], obs[i, O_RATE + 2],
        obs[i, O_ACC], obs[i, O_ACC + 1], obs[i, O_ACC + 2],
    )  # fmt: skip


def _dobc_impl(obs, start, st, dt, g, plant, law, use_obs, cap, b, b_pinv, f_max, forces, tau_cmd, tau_out):
    beta, p, q, k, eta = g[0], int(g[1]), int(g[2]), g[3], g[4]
    l0, l1, l2 = g[5], g[6], g[7]
    nsub = int(g[8])
    phi = g[9]
    feedforward = g[10] != 0.0 and obs.shape[1] > O_ACC
    h = dt / nsub
    for i in prange(obs.shape[0]):
        x, y, psi = obs[i, 0], obs[i, 1], obs[i, 2]
        u, v, r = obs[i, 3], obs[i, 4], obs[i, 5]
        wx, wy, wr = body_to_earth(psi, u, v, r)
        dh0 = dh1 = dh2 = 0.0
        dd0 = dd1 = dd2 = 0.0
        if use_obs:
            observer_update(i, st, start[i], x, y, psi, wx, wy, wr, h, nsub, l0, l1, l2)
            dh0, dh1, dh2 = st[i, _Z1], st[i, _Z1 + 1], st[i, _Z1 + 2]
            dd0, dd1, dd2 = st[i, _Z2], st[i, _Z2 + 1], st[i, _Z2 + 2]
        # Channel drift f = J(psi) (S(r) nu + f(nu)) from the nominal model (SPEC 6).
        fu, fv, fr = body_accel(u, v, r, 0.0, 0.0, 0.0, plant, 0)
        f0, f1, f2 = body_to_earth(psi, fu - r * v, fv + r * u, fr)
        e10 = obs[i, 6] - x
        e11 = obs[i, 7] - y
        e12 = wrap_angle(obs[i, 8] - psi)
        r0, r1, r2, c0, c1, c2 = reference_feedforward(obs, i, feedforward)
        a0, _ = smc_law(law, e10, r0 - wx, dh0, dd0, f0, c0, beta, p, q, k, eta, phi)
        a1, _ = smc_law(law, e11, r1 - wy, dh1, dd1, f1, c1, beta, p, q, k, eta, phi)
        a2, _ = smc_law(law, e12, r2 - wr, dh2, dd2, f2, c2, beta, p, q, k, eta, phi)
        tau_cmd[i, 0], tau_cmd[i, 1], tau_cmd[i, 2] = _body_from_channel(psi, a0, a1, a2, plant)
        _saturate_row(i, tau_cmd, cap, b, b_pinv, f_max, forces, tau_out)


_dobc_serial = njit(cache=True)(_dobc_impl)
_dobc_parallel = njit(cache=True, parallel=True)(_dobc_impl)


def _pid_impl(obs, start, st, dt, g, plant, cap, b, b_pinv, f_max, forces, tau_cmd, tau_out):
    tt = g[9]
    feedforward = g[10] != 0.0 and obs.shape[1] > O_ACC
    # The nominal channels' damping d/m (the PID's channel model x'' = a - (d/m) x').
    m0, m1, m2 = plant[0, 3] / plant[0, 0], plant[0, 4] / plant[0, 1], plant[0, 5] / plant[0, 2]
    for i in prange(obs.shape[0]):
        x, y, psi = obs[i, 0], obs[i, 1], obs[i, 2]
        wx, wy, wr = body_to_earth(psi, obs[i, 3], obs[i, 4], obs[i, 5])
        e0 = obs[i, 6] - x
        e1 = obs[i, 7] - y
        e2 = wrap_angle(obs[i, 8] - psi)
        if start[i]:
            st[i, 0] = st[i, 1] = st[i, 2] = 0.0
        # Integrate the current error first (backward Euler) so a step error acts at once.
        st[i, 0] += dt * e0
        st[i, 1] += dt * e1
        st[i, 2] += dt * e2
        a0 = g[0] * e0 + g[3] * st[i, 0] - g[6] * wx
        a1 = g[1] * e1 + g[4] * st[i, 1] - g[7] * wy
        a2 = g[2] * e2 + g[5] * st[i, 2] - g[8] * wr
        if feedforward:
            r0, r1, r2, c0, c1, c2 = reference_feedforward(obs, i, True)
            a0 += g[6] * r0 + c0 + m0 * r0
            a1 += g[7] * r1 + c1 + m1 * r1
            a2 += g[8] * r2 + c2 + m2 * r2
        tau_cmd[i, 0], tau_cmd[i, 1], tau_cmd[i, 2] = _body_from_channel(psi, a0, a1, a2, plant)
        _saturate_row(i, tau_cmd, cap, b, b_pinv, f_max, forces, tau_out)
        # Back-calculation anti-windup in the earth frame: what the flippers give, J M^-1 tau_sat,
        # against what was asked; the gap bleeds the integrator with time constant tt.
        su, sv, sr = body_to_earth(
            psi, tau_out[i, 0] / plant[0, 0], tau_out[i, 1] / plant[0, 1], tau_out[i, 2] / plant[0, 2]
        )
        gap0 = su - a0
        gap1 = sv - a1
        gap2 = sr - a2
        if g[3] > 0.0:
            st[i, 0] += dt * gap0 / (g[3] * tt)
        if g[4] > 0.0:
            st[i, 1] += dt * gap1 / (g[4] * tt)
        if g[5] > 0.0:
            st[i, 2] += dt * gap2 / (g[5] * tt)


_pid_serial = njit(cache=True)(_pid_impl)
_pid_parallel = njit(cache=True, parallel=True)(_pid_impl)


# ----------------------------------------------------------------------------------------------
# Controllers


def resolve_config(env: Any) -> TaskConfig:
    """The ``TaskConfig`` behind ``env``: any UBVMS env or wrapper stack around one (gymnasium's or
    SB3's, through ``.unwrapped``), a ``TaskConfig`` itself, or None for the default task."""
    if env is None:
        return TaskConfig.build()
    if isinstance(env, TaskConfig):
        return env
    cfg = getattr(getattr(env, "unwrapped", env), "config", None)
    if isinstance(cfg, TaskConfig):
        return cfg
    raise ValueError(f"cannot find a ubvms_gym TaskConfig on {type(env).__name__}; pass a UBVMS env or a TaskConfig")


@njit(cache=True)
def _within(a, bound):
    """Whether every entry of the 2-d ``a`` is within +-``bound`` (NaN is not): one pass, no temporaries."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not abs(a[i, j]) <= bound:
                return False
    return True


def checked_observation(observation: Any, dim: int) -> tuple[np.ndarray, bool]:
    """``observation`` (dim,) or (n, dim) as a contiguous float64 (n, dim), and whether it was one row;
    ValueError naming what is wrong. ``dim``: the task's observation size (15 for the station)."""
    obs = numeric_array(observation, "observation")
    if obs.ndim not in (1, 2) or obs.shape[-1] != dim:
        raise ValueError(f"observation must have shape ({dim},) or (n, {dim}), got {obs.shape}")
    obs2 = np.ascontiguousarray(obs.reshape(-1, dim), dtype=np.float64)
    if not _within(obs2, MAX_OBSERVATION):
        rows = np.flatnonzero(~(np.abs(obs2) <= MAX_OBSERVATION).all(axis=1))
        raise ValueError(
            f"observation must be finite and within float32 (|x| <= {MAX_OBSERVATION:.4g}); row(s) "
            f"{rows.tolist()[:10]} are not: {obs2[rows[0]].tolist()}"
        )
    return obs2, obs.ndim == 1


def checked_deterministic(deterministic: Any, who: str) -> bool:
    """``deterministic`` as a bool; anything but True or False (a NumPy bool too), such as ``"no"``
    or ``1``, is a ValueError naming ``who`` and the value."""
    if not isinstance(deterministic, (bool, np.bool_)):  # "no" was taken and ignored
        raise ValueError(f"{who}: deterministic must be True or False, got {short(deterministic)}")
    return bool(deterministic)


def checked_flags(episode_start: Any, n: int) -> np.ndarray | None:
    """``episode_start`` (one flag, or one per row) as a contiguous bool (n,); None if not given.
    Only booleans are flags: a string, a number or None in a list is a ValueError, not coerced."""
    if episode_start is None:
        return None
    flags = np.asarray(episode_start)
    if flags.dtype != np.bool_:
        raise ValueError(f"episode_start must be booleans (True or False, one per row), got dtype {flags.dtype}")
    flags = flags.reshape(-1)
    if flags.size not in (1, n):
        raise ValueError(f"episode_start must have shape ({n},) (one flag per row), got {np.shape(episode_start)}")
    return np.ascontiguousarray(np.broadcast_to(flags, (n,)))


@njit(cache=True)
def _row_products_kernel(x, mt, out):
    """``out[r] = x[r] mt`` for every row r: float64 sums over k in index order, one store per entry."""
    n, k = x.shape
    j = mt.shape[1]
    acc = np.empty(j)
    for r in range(n):
        acc[:] = 0.0
        for i in range(k):
            xi = np.float64(x[r, i])
            for c in range(j):  # independent sums, one per column: vectorised without reordering any
                acc[c] += xi * np.float64(mt[i, c])
        for c in range(j):
            out[r, c] = acc[c]


def row_products(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``x M^T`` row by row, (n, k) -> (n, j), for ``m`` (j, k); float32 if both are, else float64.

    The same bytes for any batch and on any CPU, unlike ``np.matmul``, whose BLAS (OpenBLAS) picks
    a kernel per CPU (SkylakeX with AVX-512, Haswell without) and rounds differently with the batch
    size and the kernel, so a float32 network's action, and the closed loop behind it, moved between
    machines (docs/leaderboard.md, "Rounding"). Here each entry is a float64 sum over k in index
    order (no BLAS, no reordering, no fused multiply-add: numba's default IEEE arithmetic), cast once
    to the output dtype. A float32 x float32 product is exact in float64, so for float32 inputs the
    only roundings are the float64 sums and the final cast.
    """
    dtype = np.float32 if x.dtype == np.float32 and m.dtype == np.float32 else np.float64
    xs = np.ascontiguousarray(x, dtype=dtype)
    if xs.ndim != 2 or m.ndim != 2 or m.shape[1] != xs.shape[1]:
        raise ValueError(f"row_products: x must be (n, k) and m (j, k), got {x.shape} and {m.shape}")
    out = np.empty((xs.shape[0], m.shape[0]), dtype=dtype)
    _row_products_kernel(xs, np.ascontiguousarray(m.T, dtype=dtype), out)
    return out


#: A wrench whose largest flipper force is within ``f_max (1 + FEASIBLE_RTOL)`` counts as realisable
#: and is left as it is (the env's allocation scales the rest as a whole): float32 actions of a
#: realisable wrench exceed ``f_max`` by a few 1e-8 relative.
FEASIBLE_RTOL = 1e-6


class WrenchSaturation:
    """The controllers' direction-preserving saturation of body wrenches (``_saturate_row``), and the
    flipper arrays it needs, from a ``TaskConfig``'s flippers."""

    def __init__(self, config: TaskConfig) -> None:
        fl = config.flippers
        self.cap = np.ascontiguousarray(fl.wrench_capacity(), dtype=np.float64)
        self.b = np.ascontiguousarray(fl.allocation_matrix(), dtype=np.float64)
        self.b_pinv = pseudo_inverse(self.b)
        self.f_max = float(fl.f_max)

    def forces(self, tau: np.ndarray) -> np.ndarray:
        """Unsaturated flipper forces ``F = B^+ tau`` (n, 4), N, of body wrenches (n, 3) (``row_products``)."""
        return row_products(np.asarray(tau, dtype=np.float64), self.b_pinv)

    def infeasible(self, tau: np.ndarray) -> np.ndarray:
        """Rows of ``tau`` (n, 3) whose flippers would exceed ``f_max (1 + FEASIBLE_RTOL)``, int (m,)."""
        return np.flatnonzero(np.abs(self.forces(tau)).max(axis=1) > self.f_max * (1.0 + FEASIBLE_RTOL))

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        """Realisable wrenches (n, 3): ``tau`` itself where feasible, else ``B F`` with F scaled to f_max."""
        out = np.array(tau, dtype=np.float64)
        rows = self.infeasible(out)
        if rows.size:
            cmd = np.ascontiguousarray(out[rows])
            sat, forces = np.zeros_like(cmd), np.zeros((rows.size, 4))
            for i in range(rows.size):
                _saturate_row(i, cmd, self.cap, self.b, self.b_pinv, self.f_max, forces, sat)
            out[rows] = sat
        return out


class Controller:
    """A classical controller with Stable-Baselines3's ``predict`` (``PolicyPredictor``).

    ``predict`` takes one observation (obs_dim,) or a batch (n, obs_dim) of its task. Internal state (observer,
    integrator) is kept per batch row; ``episode_start`` (bool, (n,)) resets the rows it marks,
    ``None`` continues, and the first call (or a change of n) starts every row. The returned
    ``state`` is a copy of that state, (n, state_dim) float64 (None for stateless controllers);
    passing it back as ``state`` restores it.

    Attributes after a call: ``tau_command`` (n, 3) the commanded body wrench before saturation,
    ``tau_applied`` (n, 3) the realisable wrench sent to the env (N, N, N m, body).
    """

    name: str = ""

    def __init__(self, config: TaskConfig, gains: Any, state_dim: int = 0) -> None:
        self.config = config
        self.state_dim = state_dim
        self.gains = gains
        self.dt = float(config.control_period)
        self.saturation = WrenchSaturation(config)
        sat = self.saturation  # the kernels take its arrays
        self.cap, self.b, self.b_pinv, self.f_max = sat.cap, sat.b, sat.b_pinv, sat.f_max
        self.fp = config.flippers.as_array()
        self.plant = NOMINAL_PLANT.as_array().reshape(1, -1)
        self.action_mode = config.action_mode
        self.model_index = THRUST_MODELS.index(config.thrust_model)
        # Only the track observation carries a reference rate and acceleration (columns O_RATE, O_ACC);
        # the intervention task's columns 15-23 are the arm's joints, never a reference.
        self.track_reference = config.definition.stages == "track"  # the observation has a reference's rates
        self._state: np.ndarray | None = None
        self.tau_command = np.zeros((0, 3))
        self.tau_applied = np.zeros((0, 3))
        self._forces = np.zeros((0, 4))

    def reset(self) -> None:
        """Forget all rows; the next ``predict`` starts every row."""
        self._state = None

    def predict(
        self,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Action(s) in [-1, 1] for ``observation`` (obs_dim,) or (n, obs_dim) (15 for the station
        task, ``TaskConfig.obs_dim`` for the track task); returns ``(action, state)``.

        ``deterministic`` is accepted for SB3 compatibility; these controllers are deterministic. It
        must be a bool (a NumPy bool too): anything else (``"no"``, ``0``) is a ValueError naming it.
        """
        checked_deterministic(deterministic, self.name or type(self).__name__)
        obs2, single = checked_observation(observation, self.config.obs_dim)
        n = obs2.shape[0]
        st = self._checked_state(state, n)  # every argument checked before anything changes
        flags = checked_flags(episode_start, n)
        if n == 0:  # an empty batch: nothing to compute (the MPC's solver needs a row to set up)
            empty = self.wrench_to_action(np.zeros((0, 3)))
            return empty, (np.zeros((0, self.state_dim)) if self.state_dim else None)
        kept = self._state
        if st is not None:
            self._state = st
        if self._state is None or self._state.shape[0] != n:
            self._state = np.zeros((n, self.state_dim))
            start = np.ones(n, dtype=np.bool_)
        else:
            start = np.zeros(n, dtype=np.bool_) if flags is None else flags
        if self.tau_command.shape[0] != n:
            self.tau_command = np.zeros((n, 3))
            self.tau_applied = np.zeros((n, 3))
            self._forces = np.zeros((n, 4))
        self._compute(obs2, start)
        action = self.wrench_to_action(self.tau_applied)
        if np.isnan(action).any():
            # Given a state: the one kept before stays; else the kept one, now spoilt, is forgotten.
            self._state = kept if st is not None else None
            rows = np.flatnonzero(np.isnan(action).any(axis=1)).tolist()
            raise ValueError(
                f"{self.name or type(self).__name__}: no finite action for row(s) {rows[:10]}: their state (observer "
                "estimates, integrals) is beyond what the law computes in float64; pass a state it returned"
            )
        out_state = self._state.copy() if self.state_dim else None
        return (action[0] if single else action), out_state

    def _checked_state(self, state: Any, n: int) -> np.ndarray | None:
        """``state`` as a float64 (n, state_dim) copy (None if not given or stateless); ValueError if bad."""
        if state is None or not self.state_dim:
            return None
        try:
            st = np.array(state, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"state must be numbers of shape ({n}, {self.state_dim}), got {short(state)}") from None
        if st.shape != (n, self.state_dim):
            raise ValueError(f"state must have shape ({n}, {self.state_dim}), got {st.shape}")
        if not np.isfinite(st).all():
            rows = np.flatnonzero(~np.isfinite(st).all(axis=1)).tolist()
            raise ValueError(f"state must be finite, got non-finite values in row(s) {rows}")
        return st

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        raise NotImplementedError

    def applied(self, action: np.ndarray) -> None:
        """Told that the env received ``action`` (n, action_dim) for the last ``predict``'s rows, not
        the action returned (a residual composed on top). Here nothing changes: the controllers'
        own states (observer, integrators and anti-windup, the MPC's last force) follow their own
        commands, as they did when the shipped residuals were trained. ``RippleMPCController``
        integrates its flipper phases (only those) from ``action`` instead, since its gait is wrong
        if they are not the kernel's. It corrects the controller's kept state, not a ``state`` that
        ``predict`` returned before."""

    def wrench_to_action(self, tau: np.ndarray) -> np.ndarray:
        """Realisable body wrenches (n, 3), N, to env actions (n, action_dim) float32 in [-1, 1]."""
        if self.action_mode == "wrench":
            return np.clip(tau / self.cap, -1.0, 1.0).astype(np.float32)
        act = wrench_to_flipper_action_batch(
            np.ascontiguousarray(tau, dtype=np.float64), self.model_index, self.b_pinv, self.fp
        )
        return np.clip(act, -1.0, 1.0).astype(np.float32)


class ObserverEstimates:
    """``d_hat`` / ``d_hat_dot`` of a controller whose state starts with the observer's columns.

    The host sets ``observer`` (bool) and keeps ``_state`` as ``Controller`` does.
    """

    observer: bool
    _state: np.ndarray | None

    def _columns(self, col: int) -> np.ndarray | None:
        if not self.observer:
            return None
        if self._state is None:
            return np.zeros((0, 3))
        return self._state[:, col : col + 3].copy()

    @property
    def d_hat(self) -> np.ndarray | None:
        """Current disturbance estimate per row, (n, 3), earth frame, m/s, m/s, rad/s; None without observer.

        None (not zeros) so that recorders and plots do not show an estimate that does not exist.
        """
        return self._columns(_Z1)

    @property
    def d_hat_dot(self) -> np.ndarray | None:
        """Current estimate of the disturbance's rate, (n, 3), m/s^2, m/s^2, rad/s^2; None without observer."""
        return self._columns(_Z2)


class SlidingModeController(ObserverEstimates, Controller):
    """ANTSMC or NTSMC per earth channel (paper eq. 10-11), with or without the observer (eq. 7).

    With the observer, ``d_hat`` / ``d_hat_dot`` (n, 3) hold the current estimate of the
    mismatched disturbance and its rate (earth frame; m/s, m/s, rad/s and per second).
    """

    def __init__(self, config: TaskConfig, gains: SMCGains, law: int, observer: bool) -> None:
        super().__init__(config, gains, _N_OBSERVER if observer else 0)
        self.law = law
        self.observer = observer
        self._g = gains.as_array()
        self._g[10] = self._g[10] if self.track_reference else 0.0  # feedforward: the track task only
        self._unused = np.zeros((0, _N_OBSERVER))

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        kernel = _dobc_parallel if obs.shape[0] >= PARALLEL_FROM else _dobc_serial
        if self.observer:
            st = self._state
        else:  # the kernel's observer columns, untouched when use_obs is False
            if self._unused.shape[0] != obs.shape[0]:
                self._unused = np.zeros((obs.shape[0], _N_OBSERVER))
            st = self._unused
        kernel(
            obs, start, st, self.dt, self._g, self.plant, self.law, self.observer, self.cap, self.b,
            self.b_pinv, self.f_max, self._forces, self.tau_command, self.tau_applied,
        )  # fmt: skip


def check_tracking(tracking: float, config: TaskConfig) -> None:
    """ValueError unless the back-calculation time constant ``tracking`` (s) is >= control_period / 2.

    Saturated, the back-calculation is the explicit Euler step ``int <- (1 - dt / tracking) int``,
    which diverges once ``dt / tracking > 2`` (``PIDGains``).
    """
    if tracking < config.control_period / 2:
        raise ValueError(
            f"gain 'tracking' must be >= control_period / 2 = {config.control_period / 2:g} s (the "
            f"anti-windup diverges beyond dt / tracking = 2), got {tracking!r}"
        )


class PIDController(Controller):
    """Earth-frame PID with back-calculation anti-windup, mapped to the body wrench ``M J^T a``.

    The dynamic-positioning industry's baseline: proportional and integral action on the earth
    pose error (the integral absorbs a steady current), derivative on the measured velocity
    ``J nu`` (no derivative kick on target changes). State: the integral of the error, (n, 3).
    """

    def __init__(self, config: TaskConfig, gains: PIDGains) -> None:
        check_tracking(gains.tracking, config)
        super().__init__(config, gains, 3)
        self._g = gains.as_array()
        self._g[10] = self._g[10] if self.track_reference else 0.0  # feedforward: the track task only

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        kernel = _pid_parallel if obs.shape[0] >= PARALLEL_FROM else _pid_serial
        kernel(
            obs, start, self._state, self.dt, self._g, self.plant, self.cap, self.b, self.b_pinv,
            self.f_max, self._forces, self.tau_command, self.tau_applied,
        )  # fmt: skip


class ZeroController(Controller):
    """All-zero wrench (flipper mode: flippers still, ``A = f = theta = 0``): the do-nothing floor."""

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        self.tau_command[:] = 0.0
        self.tau_applied[:] = 0.0


__all__ = [
    "FEASIBLE_RTOL",
    "LAW_ANTSMC",
    "LAW_NTSMC",
    "Controller",
    "N_OBSERVER",
    "NoGains",
    "ObserverEstimates",
    "PIDController",
    "PIDGains",
    "SMCGains",
    "SlidingModeController",
    "ZeroController",
    "check_tracking",
    "observer_update",
    "resolve_config",
]
