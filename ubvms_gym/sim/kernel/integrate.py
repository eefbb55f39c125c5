"""The station and track tasks' integration: the thrust models' and the plant's scalar pieces, RK4
over a block's lanes (``_integrate_block``), the step-mean flapping power and the integration constants.
"""

from __future__ import annotations

import math

import numpy as np
from numba import literally, njit

from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.kernel.layout import (
    F_AMP,
    F_BIAS,
    F_COS,
    F_CROT,
    F_D1,
    F_D2,
    F_D6,
    F_FMEAN,
    F_FREQ,
    F_IM1,
    F_IM2,
    F_IM6,
    F_M1,
    F_M2,
    F_PH0,
    F_POWER,
    F_PSI,
    F_Q1,
    F_Q2,
    F_Q6,
    F_R,
    F_SIN,
    F_SIN0,
    F_SROT,
    F_TR,
    F_TU,
    F_TV,
    F_U,
    F_V,
    F_X,
    F_Y,
    K_ALPHA,
    K_B,
    K_DELTA,
    K_FMAX,
    K_H,
    K_KF,
    K_LIM,
    K_SLOPE,
    K_WEND,
    LANES,
    N_K,
)
from ubvms_gym.sim.params import FAL
from ubvms_gym.sim.physics import (
    body_accel_terms,
    body_to_earth_cs,
    flapping_power_terms,
    sincos,
    thrust_fal_terms,
    thrust_flapping_gain,
)

# ----------------------------------------------------------------------------------------------
# The integration: scalar pieces of the lane loops (the thrust models and the plant of
# ``physics``, with the step's constants hoisted) and the vectorised block.


@inner_njit
def _force(model, amp, bias, s, c, kf, alpha, delta, fmax, slope, lim):
    """Instantaneous thrust of one flipper, N, at (s, c) = sin, cos of Phi + phi (SPEC section 4).

    ``model`` ``FAL``: ``fal`` at the flipping angle ``sigma = A sin(Phi + phi) + theta`` (paper eq. 5);
    ``FLAPPING``: ``flapping``, where ``bias`` holds the step's factor ``physics.flapping_gain``.
    """
    if model == FAL:
        return thrust_fal_terms(amp * s + bias, kf, alpha, delta, fmax, slope)
    return thrust_flapping_gain(bias, c, lim)


@inner_njit
def _advance(s, c, cd, sd):
    """A flipper's (sin, cos) of its phase advanced by half a substep (angle addition)."""
    return s * cd + c * sd, c * cd - s * sd


@inner_njit
def _deriv(psi, u, v, r, tu, tv, tr, kx, ky, kp, m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6):
    """``eta' = J(psi) nu + d`` and ``nu' = M^-1(tau - C nu - D nu)`` (paper eq. 3-4, SPEC section 2)."""
    s, c = sincos(psi)
    ex, ey, er = body_to_earth_cs(c, s, u, v, r)
    du, dv, dr = body_accel_terms(u, v, r, tu, tv, tr, m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6)
    return ex + kx, ey + ky, er + kp, du, dv, dr


@inner_njit
def _flippers_start(lane, tab, m, kc, model, sqrt_alpha):
    """``_integrate_block``'s start for the block's m envs: the flipper phases (sin, cos; the start's
    sine kept in ``F_SIN0``), their half-substep rotations, the thrust mean's first Simpson term and
    the stage-0 wrench (flippers + matched disturbance) in ``F_TU``-``F_TR``."""
    literally(model)
    literally(sqrt_alpha)
    h = kc[K_H]
    kf, delta, fmax, slope, lim = kc[K_KF], kc[K_DELTA], kc[K_FMAX], kc[K_SLOPE], kc[K_LIM]
    alpha = 0.5 if sqrt_alpha == 1 else kc[K_ALPHA]
    w = kc[K_WEND]
    b00, b01, b02, b03 = kc[K_B], kc[K_B + 1], kc[K_B + 2], kc[K_B + 3]
    b10, b11, b12, b13 = kc[K_B + 4], kc[K_B + 5], kc[K_B + 6], kc[K_B + 7]
    b20, b21, b22, b23 = kc[K_B + 8], kc[K_B + 9], kc[K_B + 10], kc[K_B + 11]
    L = LANES
    for e in range(m):
        s0, c0 = sincos(lane[F_PH0 * L + e])
        s1, c1 = sincos(lane[(F_PH0 + 1) * L + e])
        s2, c2 = sincos(lane[(F_PH0 + 2) * L + e])
        s3, c3 = sincos(lane[(F_PH0 + 3) * L + e])
        sd0, cd0 = sincos(math.pi * lane[F_FREQ * L + e] * h)
        sd1, cd1 = sincos(math.pi * lane[(F_FREQ + 1) * L + e] * h)
        sd2, cd2 = sincos(math.pi * lane[(F_FREQ + 2) * L + e] * h)
        sd3, cd3 = sincos(math.pi * lane[(F_FREQ + 3) * L + e] * h)
        f0 = _force(model, lane[F_AMP * L + e], lane[F_BIAS * L + e], s0, c0, kf, alpha, delta, fmax, slope, lim)
        f1 = _force(model, lane[(F_AMP + 1) * L + e], lane[(F_BIAS + 1) * L + e], s1, c1, kf, alpha, delta, fmax, slope, lim)  # fmt: skip
        f2 = _force(model, lane[(F_AMP + 2) * L + e], lane[(F_BIAS + 2) * L + e], s2, c2, kf, alpha, delta, fmax, slope, lim)  # fmt: skip
        f3 = _force(model, lane[(F_AMP + 3) * L + e], lane[(F_BIAS + 3) * L + e], s3, c3, kf, alpha, delta, fmax, slope, lim)  # fmt: skip
        lane[F_SIN * L + e], lane[(F_SIN + 1) * L + e], lane[(F_SIN + 2) * L + e], lane[(F_SIN + 3) * L + e] = s0, s1, s2, s3  # fmt: skip
        lane[F_SIN0 * L + e], lane[(F_SIN0 + 1) * L + e], lane[(F_SIN0 + 2) * L + e], lane[(F_SIN0 + 3) * L + e] = s0, s1, s2, s3  # fmt: skip
        lane[F_COS * L + e], lane[(F_COS + 1) * L + e], lane[(F_COS + 2) * L + e], lane[(F_COS + 3) * L + e] = c0, c1, c2, c3  # fmt: skip
        lane[F_CROT * L + e], lane[(F_CROT + 1) * L + e], lane[(F_CROT + 2) * L + e], lane[(F_CROT + 3) * L + e] = cd0, cd1, cd2, cd3  # fmt: skip
        lane[F_SROT * L + e], lane[(F_SROT + 1) * L + e], lane[(F_SROT + 2) * L + e], lane[(F_SROT + 3) * L + e] = sd0, sd1, sd2, sd3  # fmt: skip
        lane[F_FMEAN * L + e] = w * f0
        lane[(F_FMEAN + 1) * L + e] = w * f1
        lane[(F_FMEAN + 2) * L + e] = w * f2
        lane[(F_FMEAN + 3) * L + e] = w * f3
        lane[F_TU * L + e] = b00 * f0 + b01 * f1 + b02 * f2 + b03 * f3 + tab[3 * L + e]
        lane[F_TV * L + e] = b10 * f0 + b11 * f1 + b12 * f2 + b13 * f3 + tab[4 * L + e]
        lane[F_TR * L + e] = b20 * f0 + b21 * f1 + b22 * f2 + b23 * f3 + tab[5 * L + e]


@inner_njit
def _flippers_end(lane, m, kc, model, sqrt_alpha):
    """The thrust mean's last end point was weighted 2/6 (shared with a next substep); it is the run's
    end: ``_integrate_block``'s last pass over the block's m envs."""
    literally(model)
    literally(sqrt_alpha)
    kf, delta, fmax, slope, lim = kc[K_KF], kc[K_DELTA], kc[K_FMAX], kc[K_SLOPE], kc[K_LIM]
    alpha = 0.5 if sqrt_alpha == 1 else kc[K_ALPHA]
    w = kc[K_WEND]
    L = LANES
    for j in range(4):
        for e in range(m):
            f = _force(
                model, lane[(F_AMP + j) * L + e], lane[(F_BIAS + j) * L + e], lane[(F_SIN + j) * L + e],
                lane[(F_COS + j) * L + e], kf, alpha, delta, fmax, slope, lim,
            )  # fmt: skip
            lane[(F_FMEAN + j) * L + e] -= w * f


@inner_njit
def _integrate_block(lane, tab, m, kc, nsub, varying, model, sqrt_alpha):
    # long: the hot loop of the kernel. The substeps' lane loop must stay one loop body over the
    # block's envs with every quantity in registers, so that LLVM vectorises it; split into functions
    # over the lanes, each would reload and store the block's state through ``lane`` once more per
    # substep. (The start's and the end's passes are their own functions.)
    """Advance the block's m envs by one control period: ``nsub`` RK4 substeps, flapping resolved.

    In: ``lane`` fields pose, velocity, plant, flipper parameters and start phases; ``tab`` the
    plant disturbances per stage (stage 0 only unless ``varying``). Out: pose, velocity, the final
    phase (sin, cos), the start phase's sine (``F_SIN0``) and the step-mean thrusts (Simpson weights over
    the substeps).
    ``model`` (``FAL``, ``FLAPPING``) and ``sqrt_alpha`` (1: fal's alpha is 0.5) are compile-time
    literals, so each specialisation's env loops are branch-free and vectorise. The
    intervention task integrates in ``_integrate_block_arm``.
    """
    literally(model)
    literally(sqrt_alpha)
    h = kc[K_H]
    kf, delta, fmax, slope, lim = kc[K_KF], kc[K_DELTA], kc[K_FMAX], kc[K_SLOPE], kc[K_LIM]
    alpha = 0.5 if sqrt_alpha == 1 else kc[K_ALPHA]
    w = kc[K_WEND]
    w4 = 4.0 * w
    w2 = 2.0 * w
    b00, b01, b02, b03 = kc[K_B], kc[K_B + 1], kc[K_B + 2], kc[K_B + 3]
    b10, b11, b12, b13 = kc[K_B + 4], kc[K_B + 5], kc[K_B + 6], kc[K_B + 7]
    b20, b21, b22, b23 = kc[K_B + 8], kc[K_B + 9], kc[K_B + 10], kc[K_B + 11]
    hh = 0.5 * h
    k6 = h / 6.0
    st = 6 * LANES if varying else 0  # stage stride in tab
    L = LANES
    _flippers_start(lane, tab, m, kc, model, sqrt_alpha)
    for k in range(nsub):
        o0 = 2 * k * st  # the substep's three stages in tab
        o1 = o0 + st
        o2 = o1 + st
        for e in range(m):
            x, y, psi = lane[F_X * L + e], lane[F_Y * L + e], lane[F_PSI * L + e]
            u, v, r = lane[F_U * L + e], lane[F_V * L + e], lane[F_R * L + e]
            m1, m2 = lane[F_M1 * L + e], lane[F_M2 * L + e]
            im1, im2, im6 = lane[F_IM1 * L + e], lane[F_IM2 * L + e], lane[F_IM6 * L + e]
            d1, d2, d6 = lane[F_D1 * L + e], lane[F_D2 * L + e], lane[F_D6 * L + e]
            q1, q2, q6 = lane[F_Q1 * L + e], lane[F_Q2 * L + e], lane[F_Q6 * L + e]
            a0, a1, a2, a3 = lane[F_AMP * L + e], lane[(F_AMP + 1) * L + e], lane[(F_AMP + 2) * L + e], lane[(F_AMP + 3) * L + e]  # fmt: skip
            e0, e1, e2, e3 = lane[F_BIAS * L + e], lane[(F_BIAS + 1) * L + e], lane[(F_BIAS + 2) * L + e], lane[(F_BIAS + 3) * L + e]  # fmt: skip
            cd0, cd1, cd2, cd3 = lane[F_CROT * L + e], lane[(F_CROT + 1) * L + e], lane[(F_CROT + 2) * L + e], lane[(F_CROT + 3) * L + e]  # fmt: skip
            sd0, sd1, sd2, sd3 = lane[F_SROT * L + e], lane[(F_SROT + 1) * L + e], lane[(F_SROT + 2) * L + e], lane[(F_SROT + 3) * L + e]  # fmt: skip
            # Midpoint: phases advanced by h / 2.
            s0, c0 = _advance(lane[F_SIN * L + e], lane[F_COS * L + e], cd0, sd0)
            s1, c1 = _advance(lane[(F_SIN + 1) * L + e], lane[(F_COS + 1) * L + e], cd1, sd1)
            s2, c2 = _advance(lane[(F_SIN + 2) * L + e], lane[(F_COS + 2) * L + e], cd2, sd2)
            s3, c3 = _advance(lane[(F_SIN + 3) * L + e], lane[(F_COS + 3) * L + e], cd3, sd3)
            f0 = _force(model, a0, e0, s0, c0, kf, alpha, delta, fmax, slope, lim)
            f1 = _force(model, a1, e1, s1, c1, kf, alpha, delta, fmax, slope, lim)
            f2 = _force(model, a2, e2, s2, c2, kf, alpha, delta, fmax, slope, lim)
            f3 = _force(model, a3, e3, s3, c3, kf, alpha, delta, fmax, slope, lim)
            tum = b00 * f0 + b01 * f1 + b02 * f2 + b03 * f3 + tab[o1 + 3 * L + e]
            tvm = b10 * f0 + b11 * f1 + b12 * f2 + b13 * f3 + tab[o1 + 4 * L + e]
            trm = b20 * f0 + b21 * f1 + b22 * f2 + b23 * f3 + tab[o1 + 5 * L + e]
            fm0 = lane[F_FMEAN * L + e] + w4 * f0
            fm1 = lane[(F_FMEAN + 1) * L + e] + w4 * f1
            fm2 = lane[(F_FMEAN + 2) * L + e] + w4 * f2
            fm3 = lane[(F_FMEAN + 3) * L + e] + w4 * f3
            # End point: advanced by another h / 2.
            s0, c0 = _advance(s0, c0, cd0, sd0)
            s1, c1 = _advance(s1, c1, cd1, sd1)
            s2, c2 = _advance(s2, c2, cd2, sd2)
            s3, c3 = _advance(s3, c3, cd3, sd3)
            f0 = _force(model, a0, e0, s0, c0, kf, alpha, delta, fmax, slope, lim)
            f1 = _force(model, a1, e1, s1, c1, kf, alpha, delta, fmax, slope, lim)
            f2 = _force(model, a2, e2, s2, c2, kf, alpha, delta, fmax, slope, lim)
            f3 = _force(model, a3, e3, s3, c3, kf, alpha, delta, fmax, slope, lim)
            tu1 = b00 * f0 + b01 * f1 + b02 * f2 + b03 * f3 + tab[o2 + 3 * L + e]
            tv1 = b10 * f0 + b11 * f1 + b12 * f2 + b13 * f3 + tab[o2 + 4 * L + e]
            tr1 = b20 * f0 + b21 * f1 + b22 * f2 + b23 * f3 + tab[o2 + 5 * L + e]
            lane[F_FMEAN * L + e] = fm0 + w2 * f0
            lane[(F_FMEAN + 1) * L + e] = fm1 + w2 * f1
            lane[(F_FMEAN + 2) * L + e] = fm2 + w2 * f2
            lane[(F_FMEAN + 3) * L + e] = fm3 + w2 * f3
            lane[F_SIN * L + e], lane[(F_SIN + 1) * L + e], lane[(F_SIN + 2) * L + e], lane[(F_SIN + 3) * L + e] = s0, s1, s2, s3  # fmt: skip
            lane[F_COS * L + e], lane[(F_COS + 1) * L + e], lane[(F_COS + 2) * L + e], lane[(F_COS + 3) * L + e] = c0, c1, c2, c3  # fmt: skip
            # RK4 on (eta, nu); the midpoint wrench serves stages 2 and 3.
            kxm, kym, kpm = tab[o1 + e], tab[o1 + L + e], tab[o1 + 2 * L + e]
            ka1, ka2, ka3, ka4, ka5, ka6 = _deriv(
                psi, u, v, r, lane[F_TU * L + e], lane[F_TV * L + e], lane[F_TR * L + e],
                tab[o0 + e], tab[o0 + L + e], tab[o0 + 2 * L + e], m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6,
            )  # fmt: skip
            kb1, kb2, kb3, kb4, kb5, kb6 = _deriv(
                psi + hh * ka3, u + hh * ka4, v + hh * ka5, r + hh * ka6, tum, tvm, trm, kxm, kym, kpm,
                m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6,
            )  # fmt: skip
            kc1, kc2, kc3, kc4, kc5, kc6 = _deriv(
                psi + hh * kb3, u + hh * kb4, v + hh * kb5, r + hh * kb6, tum, tvm, trm, kxm, kym, kpm,
                m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6,
            )  # fmt: skip
            kd1, kd2, kd3, kd4, kd5, kd6 = _deriv(
                psi + h * kc3, u + h * kc4, v + h * kc5, r + h * kc6, tu1, tv1, tr1,
                tab[o2 + e], tab[o2 + L + e], tab[o2 + 2 * L + e], m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6,
            )  # fmt: skip
            lane[F_X * L + e] = x + k6 * (ka1 + 2.0 * kb1 + 2.0 * kc1 + kd1)
            lane[F_Y * L + e] = y + k6 * (ka2 + 2.0 * kb2 + 2.0 * kc2 + kd2)
            lane[F_PSI * L + e] = psi + k6 * (ka3 + 2.0 * kb3 + 2.0 * kc3 + kd3)
            lane[F_U * L + e] = u + k6 * (ka4 + 2.0 * kb4 + 2.0 * kc4 + kd4)
            lane[F_V * L + e] = v + k6 * (ka5 + 2.0 * kb5 + 2.0 * kc5 + kd5)
            lane[F_R * L + e] = r + k6 * (ka6 + 2.0 * kb6 + 2.0 * kc6 + kd6)
            lane[F_TU * L + e] = tu1
            lane[F_TV * L + e] = tv1
            lane[F_TR * L + e] = tr1
    _flippers_end(lane, m, kc, model, sqrt_alpha)


@inner_njit
def flipper_power(lane, m, dt, k_p):
    """Step-mean flapping power (W) of each flipper of the block's m envs into ``F_POWER``, after
    ``integrate``.

    ``physics.flapping_power_mean``, exact over the step's phase advance (the flippers' kinematics
    are prescribed within a step, so no RK4 stage is needed), for both thrust models; with the
    phases' sines the integration left at the start (``F_SIN0``) and the end (``F_SIN``) of the step.
    """
    L = LANES
    for j in range(4):
        for e in range(m):
            amp, freq, x0 = lane[(F_AMP + j) * L + e], lane[(F_FREQ + j) * L + e], lane[(F_PH0 + j) * L + e]
            s0, s1 = lane[(F_SIN0 + j) * L + e], lane[(F_SIN + j) * L + e]
            lane[(F_POWER + j) * L + e] = flapping_power_terms(amp, freq, x0, dt, k_p, s0, s1)


@njit(cache=True, inline="always")
def integration_constants(fp, b, c):
    """The constants ``kc`` of ``_integrate_block`` (indices ``K_*``)."""
    kc = np.empty(N_K)
    kc[K_H] = c.h
    kc[K_KF] = fp[0]
    kc[K_ALPHA] = fp[1]
    kc[K_DELTA] = fp[2]
    kc[K_FMAX] = fp[3]
    kc[K_SLOPE] = fp[7]
    kc[K_LIM] = 2.0 * fp[3]
    kc[K_WEND] = 1.0 / (6.0 * c.nsub)
    for j in range(3):
        for p in range(4):
            kc[K_B + 4 * j + p] = b[j, p]
    return kc
