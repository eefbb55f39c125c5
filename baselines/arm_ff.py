"""``dobc_arm_ff``: the paper's DOBC-ANTSMC plus the nominal arm's computed reaction.

The intervention task (``UBVMS-Intervention-v0``) moves the arm through minimum-jerk reaches; its
reaction ``w`` enters the vehicle as ``M0 nu' + C(nu) nu + D(nu) nu = tau + w`` (docs/manipulator.md).
The paper's observer (eq. 7) estimates the mismatched disturbance in ``x1' = x2 + d`` only, so to
DOBC-ANTSMC the arm is an unmodelled matched disturbance that the switching gain must ride out.
This controller adds the inverse dynamics of the nominal arm in the ``tau`` channel:

    tau = tau_c + tau_ff,   tau_ff = dM(q) nu0'(tau_c) - df(nu, q, q', q''),

where ``tau_c`` is DOBC-ANTSMC's realisable wrench (N, N, N m, body frame), ``nu0'(tau_c)`` the
nominal vehicle's acceleration under it alone (``physics.body_accel``), and ``dM`` and ``df`` the
arm's terms (``ubvms_gym.sim.arm.arm_terms``, the nominal ``ArmParams``, no payload). With the
nominal arm and plant, ``(M0 + dM) nu' = f0(tau_c + tau_ff) + df`` then gives ``nu' = nu0'(tau_c)``:
the vehicle responds as if the arm were absent, and ``arm.accel_with_arm``'s wrench at
``tau_c + tau_ff`` is exactly ``-tau_ff``. The sum is saturated as a whole like every command.

What it sees: the observation only, with the body velocity ``nu`` (columns 3-5), the joints q1-q3
and their rates (15-20). The joint accelerations are not observed. They are estimated causally
from the observed rates, one control period ``dt`` apart: ``d_k = (q'_k - q'_{k-1}) / dt`` is the mean
acceleration over the last period (centred at ``t_k - dt/2``), and the linear extrapolation
``a = 2 d_k - d_{k-1}`` is the one at the centre of the coming period ``t_k + dt/2``, over which the
wrench is held. The joints are advanced to that instant too (``q + q' dt/2 + a dt^2/8``,
``q' + a dt/2``); ``nu`` is taken as observed. The first step of an episode has no difference (a = 0),
the second one difference (a = d). The reach target (columns 21-23) is not needed: the rates
already carry the profile. The payload a grasp adds is not known to the controller (the nominal arm
has none), nor is the episode's arm or plant.

State per row: the observer's 15 columns (``controllers.N_OBSERVER``), then the previous rates (3),
the previous difference (3) and the number of rates seen (0, 1 or 2).
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from numba import njit
from pydantic import Field
from pydantic.dataclasses import dataclass

from baselines.controllers import N_OBSERVER, SlidingModeController, SMCGains
from baselines.laws import LAW_ANTSMC
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.arm import arm_scalars, arm_terms
from ubvms_gym.sim.params import NOMINAL_ARM
from ubvms_gym.sim.physics import body_accel
from ubvms_gym.tasks.intervention import O_ARM
from ubvms_gym.validation import DATACLASS_CONFIG, Number

# State columns after the observer's: previous q' (3), previous difference (3), rates seen (1).
_PQD, _PD, _SEEN = N_OBSERVER, N_OBSERVER + 3, N_OBSERVER + 6
N_STATE = N_OBSERVER + 7
#: Observation columns: joint angles q1-q3 (rad), their rates (rad/s).
_Q, _QD = O_ARM, O_ARM + 3
#: Largest ``arm_scale``: twice the nominal arm's reaction.
MAX_ARM_SCALE = 2.0


@dataclass(frozen=True, config=DATACLASS_CONFIG)
class ArmFFGains(SMCGains):
    """``SMCGains`` (the paper's defaults) and the feedforward's weight.

    Attributes:
        arm_scale: multiplies ``tau_ff``, in [0, 2]; 1 (default) is the nominal arm's inverse
            dynamics, 0 gives DOBC-ANTSMC's wrench bit for bit.
    """

    arm_scale: Annotated[Number, Field(ge=0.0, le=MAX_ARM_SCALE)] = 1.0

    def as_array(self) -> np.ndarray:
        """Kernel vector (11,) of ``SMCGains.as_array`` (``arm_scale`` is not a kernel gain)."""
        return SMCGains.as_array(self)[:11]


@njit(cache=True)
def joint_accel_estimate(st, i, start, qd1, qd2, qd3, dt):
    """Row i's joint accelerations at the centre of the coming control period (rad/s^2), from the
    observed rates (rad/s) one period ``dt`` (s) apart; updates the row's history in ``st``."""
    if start:
        st[i, _SEEN] = 0.0
    seen = st[i, _SEEN]
    d1 = d2 = d3 = 0.0
    a1 = a2 = a3 = 0.0
    if seen >= 1.0:
        d1, d2, d3 = (qd1 - st[i, _PQD]) / dt, (qd2 - st[i, _PQD + 1]) / dt, (qd3 - st[i, _PQD + 2]) / dt
        a1, a2, a3 = d1, d2, d3
        if seen >= 2.0:
            a1, a2, a3 = 2.0 * d1 - st[i, _PD], 2.0 * d2 - st[i, _PD + 1], 2.0 * d3 - st[i, _PD + 2]
    st[i, _PQD], st[i, _PQD + 1], st[i, _PQD + 2] = qd1, qd2, qd3
    st[i, _PD], st[i, _PD + 1], st[i, _PD + 2] = d1, d2, d3
    st[i, _SEEN] = min(seen + 1.0, 2.0)
    return a1, a2, a3


@njit(cache=True)
def arm_feedforward(u, v, r, tc_u, tc_v, tc_r, q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, plant, a):
    """``tau_ff = dM nu0'(tau_c) - df`` (N, N, N m, body frame) of the arm with scalars ``a`` (19,
    ``arm.arm_scalars``) at ``nu`` (body), joints q1-q3 with rates and accelerations, for the wrench
    ``tau_c``; ``plant[0]`` is the nominal plant row. Module docstring."""
    du, dv, dr = body_accel(u, v, r, tc_u, tc_v, tc_r, plant, 0)
    t = arm_terms(u, v, r, q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3, a[0], a[1], a[2], a[3], a[4],
                  a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13], a[14], a[15], a[16], a[17], a[18])  # fmt: skip
    return (
        t[0] * du + t[1] * dv + t[2] * dr - t[9],
        t[1] * du + t[3] * dv + t[4] * dr - t[10],
        t[2] * du + t[4] * dv + t[5] * dr - t[11],
    )


@njit(cache=True)
def _feedforward_rows(obs, start, st, dt, plant, a, scale, tau_c, out):
    """Each row's ``tau_c + scale tau_ff`` into ``out`` (n, 3); joints advanced to mid-period."""
    h = 0.5 * dt
    for i in range(obs.shape[0]):
        qd1, qd2, qd3 = obs[i, _QD], obs[i, _QD + 1], obs[i, _QD + 2]
        a1, a2, a3 = joint_accel_estimate(st, i, start[i], qd1, qd2, qd3, dt)
        f = arm_feedforward(
            obs[i, 3], obs[i, 4], obs[i, 5], tau_c[i, 0], tau_c[i, 1], tau_c[i, 2],
            obs[i, _Q] + h * (qd1 + 0.5 * h * a1), obs[i, _Q + 1] + h * (qd2 + 0.5 * h * a2),
            obs[i, _Q + 2] + h * (qd3 + 0.5 * h * a3),
            qd1 + h * a1, qd2 + h * a2, qd3 + h * a3, a1, a2, a3, plant, a,
        )  # fmt: skip
        out[i, 0] = tau_c[i, 0] + scale * f[0]
        out[i, 1] = tau_c[i, 1] + scale * f[1]
        out[i, 2] = tau_c[i, 2] + scale * f[2]


class ArmFeedforwardController(SlidingModeController):
    """DOBC-ANTSMC plus the nominal arm's inverse dynamics (module docstring); intervention task only.

    ``tau_command`` (n, 3) is DOBC-ANTSMC's realisable wrench plus ``arm_scale tau_ff`` and
    ``tau_applied`` its saturation; ``arm_feedforward`` (n, 3) the last ``arm_scale tau_ff`` (N, N, N m).
    """

    def __init__(self, config: TaskConfig, gains: ArmFFGains) -> None:
        if config.definition.stages != "intervention":  # no joints in the observation
            raise ValueError(
                "controller 'dobc_arm_ff' needs the intervention task (UBVMS-Intervention-v0: the arm's "
                f"joints in the observation), got the {config.task} task"
            )
        super().__init__(config, gains, law=LAW_ANTSMC, observer=True)
        self.state_dim = N_STATE
        self.scale = float(gains.arm_scale)
        self._arm = np.array(arm_scalars(NOMINAL_ARM))
        self.arm_feedforward = np.zeros((0, 3))

    def _compute(self, obs: np.ndarray, start: np.ndarray) -> None:
        super()._compute(obs, start)  # DOBC-ANTSMC on the observer's columns of the state
        out = np.empty_like(self.tau_applied)
        _feedforward_rows(obs, start, self._state, self.dt, self.plant, self._arm, self.scale, self.tau_applied, out)
        self.arm_feedforward = out - self.tau_applied
        self.tau_command = out
        self.tau_applied = self.saturation(out)
