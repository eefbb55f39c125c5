"""The batched step kernel: flippers, disturbances and plant for n vehicles in one compiled call.

One function, ``step_batch``, serves the single env (a batch of one, serial build) and the vector
env (any batch, threaded build): actions to flipper parameters, flapping resolved by fixed-step RK4
substeps, disturbance processes, observation, reward, termination and per-env reset, with no Python
loop over envs. All random numbers come from a per-env splitmix64 stream (``rng``), so a sub-env of
the vector env and a single env seeded alike produce the same trajectory.

Array layouts (n envs, nd disturbances):
    state  (n, 15) float64: x, y, psi, u, v, r, Phi_1..4 (flapping phase, rad), t (s),
                            previous normalised wrench (3), steps taken.
    target (n, 3)  float64: target pose x_d, y_d, psi_d.
    cmd    (n, 16) float64: physical flipper parameters of the last step, (A, f, phi, theta) x 4.
    cfg    (N_CFG,) float64: see the ``C_*`` indices.

How it is fast. ``step_rows`` steps a range of rows in blocks of ``LANES`` envs. Per block, scalar
code prepares each env (actions, disturbance processes, the plant disturbances at the RK4 stage
times) into a structure-of-arrays scratch ``lane[field * LANES + env]``; ``_integrate_block`` then
runs the substeps as loops over the block's envs whose bodies are branch-free scalar physics
(``ubvms_gym.sim.physics``), which LLVM vectorises across envs; scalar code finishes each env (reward,
termination, observation, info). Two rules keep it so. No call inside a per-env loop takes a shared
array: numba increfs and decrefs every array argument of a call with an atomic instruction, and on
arrays shared by threads those cache lines ping-pong between cores (the old kernel spent two thirds
of its time there, which is also why its threaded build did not scale). No libm call inside a lane
loop (``physics.sincos``), so the loops vectorise. The threaded build runs ``prange`` over a few
slices of the batch; the vector env calls it through ``AdaptiveStepBatch``, which falls back to the
serial build while the machine's cores are busy with other work (OpenMP's spinning threads then
make the threaded build several times slower than serial).
"""

from __future__ import annotations

import math
import os
import statistics
import time

import numpy as np
from numba import get_num_threads, literally, njit, prange
from numba.core import config as numba_config
from numba.np.ufunc import parallel as numba_parallel

from ubvms_gym.sim.disturbances import (
    GAUSS_MARKOV,
    IMPULSE,
    OBSERVATION,
    SINUSOID,
    STEP,
    WHITE_NOISE,
    add_disturbance,
    disturbance_value,
)
from ubvms_gym.sim.flippers import action_to_flipper_params, allocate, invert_thrust
from ubvms_gym.sim.physics import (
    TWO_PI,
    body_accel_terms,
    earth_velocity_cs,
    flapping_gain,
    sincos,
    thrust_fal_terms,
    thrust_flapping_gain,
    wrap_angle,
)

# state columns
S_ETA, S_NU, S_PHASE, S_T, S_PREV, S_STEPS = 0, 3, 6, 10, 11, 14
N_STATE = 15
OBS_DIM = 15
N_WORK = 30  # 0-3 sin, 4-7 cos, 8-15 phase rotation, 16-19 mean F, 20-23 alloc, 24-29 measured

# cfg indices
C_DT, C_NSUB, C_MODE, C_MODEL = 0, 1, 2, 3
C_W_POS, C_W_PSI, C_W_EFFORT, C_W_RATE = 4, 5, 6, 7
C_POS_BOUND, C_MAX_STEPS, C_HORIZON, C_PERTURB, C_VEL_BOUND = 8, 9, 10, 11, 12
N_CFG = 13

# status codes
OK, BAD_ACTION = 0, 1

# Blocking: envs per vectorised block; the smallest slice worth a threaded task; most slices.
LANES = 32
MIN_CHUNK = 64
MAX_SLICES = 16

# Fields of the per-block scratch ``lane`` (each LANES float64 long, at ``field * LANES``).
F_X, F_Y, F_PSI, F_U, F_V, F_R = 0, 1, 2, 3, 4, 5
F_SIN = 6  # 4: sin(Phi + phi) of each flipper at the current stage
F_COS = 10  # 4: cos(Phi + phi)
F_CROT = 14  # 4: cos of the half-substep phase advance pi f h
F_SROT = 18  # 4: sin of it
F_AMP = 22  # 4: amplitude A (rad)
F_BIAS = 26  # 4: fal: bias theta (rad); flapping: the step's thrust factor (physics.flapping_gain, N)
F_PH0 = 30  # 4: Phi + phi at the step start (rad)
F_FREQ = 34  # 4: frequency f (Hz)
F_FMEAN = 38  # 4: step-mean thrust accumulators (N)
F_TU, F_TV, F_TR = 42, 43, 44  # wrench (flippers + matched) at the current substep start
F_M1, F_M2, F_IM1, F_IM2, F_IM6 = 45, 46, 47, 48, 49  # m1, m2 and 1/m1, 1/m2, 1/m6
F_D1, F_D2, F_D6, F_Q1, F_Q2, F_Q6 = 50, 51, 52, 53, 54, 55  # linear and quadratic damping
N_FIELDS = 56
# Stage table ``tab[(stage * 6 + c) * LANES + env]``: kinematic d (c = 0-2) and matched wrench (3-5)
# at the 2 n_sub + 1 RK4 stage times (stage 0 only when no disturbance varies within a step).
# Constants ``kc``: substep, thrust-model constants, weight of an end point, B row by row.
K_H, K_KF, K_ALPHA, K_DELTA, K_FMAX, K_SLOPE, K_LIM, K_WEND, K_B = 0, 1, 2, 3, 4, 5, 6, 7, 8
N_K = 20

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


@njit(cache=True)
def rng_uniform(rng, i):
    """Next uniform in [0, 1) of stream i (splitmix64, 53-bit mantissa)."""
    z = rng[i] + _GOLDEN
    rng[i] = z
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return float(z >> _S11) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def rng_normal(rng, i):
    """Next standard normal of stream i (Box-Muller, one draw per call)."""
    u1 = 1.0 - rng_uniform(rng, i)  # in (0, 1]
    u2 = rng_uniform(rng, i)
    _, c = sincos(TWO_PI * u2)
    return math.sqrt(-2.0 * math.log(u1)) * c


@njit(cache=True)
def _reset_one(i, state, target, cmd, cfg, pose_lo, pose_hi, plant_base, plant, codes, dlo, dhi, dval, dstate, rng):  # fmt: skip
    """Draw env i's episode (target, start pose, plant, disturbance values) from its own stream."""
    for j in range(3):
        target[i, j] = pose_lo[1, j] + (pose_hi[1, j] - pose_lo[1, j]) * rng_uniform(rng, i)
    for j in range(3):
        state[i, j] = pose_lo[0, j] + (pose_hi[0, j] - pose_lo[0, j]) * rng_uniform(rng, i)
    state[i, 2] = wrap_angle(state[i, 2])
    for j in range(3, N_STATE):
        state[i, j] = 0.0
    p = cfg[C_PERTURB]
    for j in range(plant_base.shape[0]):
        factor = 1.0 + p * (2.0 * rng_uniform(rng, i) - 1.0) if j < 6 else 1.0
        plant[i, j] = plant_base[j] * factor
    for k in range(codes.shape[0]):
        for s in range(4):
            u = rng_uniform(rng, i)
            # A fixed value is taken as is: lo + (hi - lo) u would turn an infinite one into NaN.
            dval[i, k, s] = dlo[k, s] if dlo[k, s] == dhi[k, s] else dlo[k, s] + (dhi[k, s] - dlo[k, s]) * u
        dval[i, k, 4] = math.cos(dval[i, k, 3])
        dval[i, k, 5] = math.sin(dval[i, k, 3])
        typ = codes[k, 2]
        if typ == GAUSS_MARKOV:
            dstate[i, k] = dval[i, k, 0] + dval[i, k, 1] * rng_normal(rng, i)
        elif typ == WHITE_NOISE:
            dstate[i, k] = dval[i, k, 0] * rng_normal(rng, i)
        else:
            dstate[i, k] = 0.0
    for j in range(16):
        cmd[i, j] = 0.0


# ----------------------------------------------------------------------------------------------
# Scalar pieces of the lane loops (physics.flipper_thrust and the plant, with step constants hoisted).


@njit(cache=True)
def _force(model, amp, bias, s, c, kf, alpha, delta, fmax, slope, lim):
    """``physics.flipper_thrust`` at (s, c) = sin, cos of Phi + phi; for flapping ``bias`` is its factor."""
    if model == 0:
        return thrust_fal_terms(amp * s + bias, kf, alpha, delta, fmax, slope)
    return thrust_flapping_gain(bias, c, lim)


@njit(cache=True)
def _advance(s, c, cd, sd):
    """A flipper's (sin, cos) of its phase advanced by half a substep (angle addition)."""
    return s * cd + c * sd, c * cd - s * sd


@njit(cache=True)
def _deriv(psi, u, v, r, tu, tv, tr, kx, ky, kp, m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6):
    """``eta' = J(psi) nu + d`` and ``nu' = M^-1(tau - C nu - D nu)`` (SPEC section 2)."""
    s, c = sincos(psi)
    ex, ey, er = earth_velocity_cs(c, s, u, v, r)
    du, dv, dr = body_accel_terms(u, v, r, tu, tv, tr, m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6)
    return ex + kx, ey + ky, er + kp, du, dv, dr


@njit(cache=True)
def _integrate_block(lane, tab, m, kc, nsub, varying, model, sqrt_alpha):
    """Advance the block's m envs by one control period: ``nsub`` RK4 substeps, flapping resolved.

    In: ``lane`` fields pose, velocity, plant, flipper parameters and start phases; ``tab`` the
    plant disturbances per stage (stage 0 only unless ``varying``). Out: pose, velocity, the final
    phase (sin, cos) and the step-mean thrusts (Simpson weights over the substeps).
    ``model`` (0 fal, 1 flapping) and ``sqrt_alpha`` (1: fal's alpha is 0.5) are compile-time
    literals, so each specialisation's env loops are branch-free and vectorise.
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
    # Start: flipper phases, their half-substep rotations, the stage-0 wrench.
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
    # The last end point was weighted 2/6 (shared with a next substep); it is the run's end.
    for j in range(4):
        for e in range(m):
            f = _force(
                model, lane[(F_AMP + j) * L + e], lane[(F_BIAS + j) * L + e], lane[(F_SIN + j) * L + e],
                lane[(F_COS + j) * L + e], kf, alpha, delta, fmax, slope, lim,
            )  # fmt: skip
            lane[(F_FMEAN + j) * L + e] -= w * f


# ----------------------------------------------------------------------------------------------
# The step.


@njit(cache=True, nogil=True)
def check_actions(lo, hi, actions, reset_mask, status):
    """Flag (``status``) non-finite actions of envs lo..hi-1 not being reset; True when all are finite.

    Every action is checked before any env steps, so a bad action leaves the whole batch untouched.
    """
    ok = True
    na = actions.shape[1]
    for i in range(lo, hi):
        finite = True
        for j in range(na):
            finite &= abs(actions[i, j]) < math.inf  # False for NaN too; no branch, so it vectorises
        bad = not finite and not reset_mask[i]
        status[i] = BAD_ACTION if bad else OK
        ok = ok and not bad
    return ok


@njit(cache=True, nogil=True)
def step_rows(lo, hi, check, actions, reset_mask, state, target, cmd, cfg, fp, b, b_pinv, cap, pose_lo, pose_hi, plant_base, plant, codes, dlo, dhi, dval, dstate, rng, work, obs, rew, term, trunc, diverged, info_err, info_d, info_tau, info_f, status):  # fmt: skip
    """Step (or reset, per ``reset_mask``) envs lo..hi-1, leaving the others untouched.

    ``check``: first ``check_actions`` on these rows (and step nothing if one is bad). The whole
    kernel in one compiled, GIL-free function; ``step_batch_*`` are thin shells around it.
    """
    if check and not check_actions(lo, hi, actions, reset_mask, status):
        return
    dt = cfg[C_DT]
    nsub = int(cfg[C_NSUB])
    mode = int(cfg[C_MODE])
    model = int(cfg[C_MODEL])
    h = dt / nsub
    bound2 = cfg[C_POS_BOUND] * cfg[C_POS_BOUND]
    cmax = cfg[C_W_POS] * bound2 + cfg[C_W_PSI] * math.pi * math.pi + 3.0 * cfg[C_W_EFFORT] + 12.0 * cfg[C_W_RATE]
    vb = cfg[C_VEL_BOUND]
    nd = codes.shape[0]
    # Disturbances that change within a control step are evaluated at every RK4 stage time.
    varying = False
    for k in range(nd):
        typ = codes[k, 2]
        if codes[k, 0] != OBSERVATION and (typ == STEP or typ == SINUSOID or typ == IMPULSE):
            varying = True
    nstage = 2 * nsub + 1 if varying else 1
    # Thread-local scratch (every field of a used lane is written before it is read).
    lane = np.empty(N_FIELDS * LANES)
    tab = np.empty(nstage * 6 * LANES)
    gm_memo = np.full((nd, 3), np.nan)  # Gauss-Markov: tau, exp(-dt / tau), sqrt(1 - a^2)
    kc = np.empty(N_K)
    kc[K_H] = h
    kc[K_KF] = fp[0]
    kc[K_ALPHA] = fp[1]
    kc[K_DELTA] = fp[2]
    kc[K_FMAX] = fp[3]
    kc[K_SLOPE] = fp[7]
    kc[K_LIM] = 2.0 * fp[3]
    kc[K_WEND] = 1.0 / (6.0 * nsub)
    for j in range(3):
        for p in range(4):
            kc[K_B + 4 * j + p] = b[j, p]
    for b0 in range(lo, hi, LANES):
        b1 = min(b0 + LANES, hi)
        # 1. Prepare: resets, actions, disturbance processes; the stepped envs into lanes 0..m-1.
        m = 0
        for i in range(b0, b1):
            term[i] = False
            trunc[i] = False
            diverged[i] = False
            rew[i] = 0.0
            if reset_mask[i]:
                _reset_one(i, state, target, cmd, cfg, pose_lo, pose_hi, plant_base, plant, codes, dlo, dhi, dval, dstate, rng)  # fmt: skip
                for j in range(3):
                    info_tau[i, j] = 0.0
                for j in range(4):
                    info_f[i, j] = 0.0
                continue
            if mode == 0:
                action_to_flipper_params(actions, i, fp, cmd)
            else:
                tu = min(max(actions[i, 0], -1.0), 1.0) * cap[0]
                tv = min(max(actions[i, 1], -1.0), 1.0) * cap[1]
                tr = min(max(actions[i, 2], -1.0), 1.0) * cap[2]
                allocate(tu, tv, tr, b_pinv, fp[3], work, i, 20)
                invert_thrust(model, work, 20, fp, cmd, i)
            # Stochastic processes advance once per control step (exact Gauss-Markov discretisation;
            # its decay factor is memoised per correlation time, which all envs usually share).
            for k in range(nd):
                typ = codes[k, 2]
                if typ == GAUSS_MARKOV:
                    tau = dval[i, k, 2]
                    if tau != gm_memo[k, 0]:
                        a = math.exp(-dt / tau)
                        gm_memo[k, 0] = tau
                        gm_memo[k, 1] = a
                        gm_memo[k, 2] = math.sqrt(1.0 - a * a)
                    a = gm_memo[k, 1]
                    mean = dval[i, k, 0]
                    dstate[i, k] = mean + (dstate[i, k] - mean) * a + dval[i, k, 1] * gm_memo[k, 2] * rng_normal(rng, i)
                elif typ == WHITE_NOISE:
                    dstate[i, k] = dval[i, k, 0] * rng_normal(rng, i)
            q = m
            m += 1
            for j in range(6):
                lane[j * LANES + q] = state[i, j]
            lane[F_M1 * LANES + q] = plant[i, 0]
            lane[F_M2 * LANES + q] = plant[i, 1]
            lane[F_IM1 * LANES + q] = 1.0 / plant[i, 0]
            lane[F_IM2 * LANES + q] = 1.0 / plant[i, 1]
            lane[F_IM6 * LANES + q] = 1.0 / plant[i, 2]
            for j in range(6):
                lane[(F_D1 + j) * LANES + q] = plant[i, 3 + j]
            for j in range(4):
                amp = cmd[i, 4 * j]
                freq = cmd[i, 4 * j + 1]
                bias = cmd[i, 4 * j + 3]
                lane[(F_PH0 + j) * LANES + q] = state[i, S_PHASE + j] + cmd[i, 4 * j + 2]
                lane[(F_FREQ + j) * LANES + q] = freq
                lane[(F_AMP + j) * LANES + q] = amp
                lane[(F_BIAS + j) * LANES + q] = bias if model == 0 else flapping_gain(amp, freq, bias, fp)
            # Plant disturbances at the stage times t, t + h/2, t + h, ... (the substeps' own clock).
            tk = state[i, S_T]
            for s in range(nstage):
                if s == 0:
                    ts = tk
                elif s % 2 == 1:
                    ts = tk + 0.5 * h
                else:
                    ts = tk + h
                    tk = ts
                kx, ky, kp, mu, mv, mr = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
                for k in range(nd):
                    ch = codes[k, 0]
                    if ch != OBSERVATION:
                        val = disturbance_value(ts, codes[k, 2], dval[i, k, 0], dval[i, k, 1], dval[i, k, 2], dstate[i, k])  # fmt: skip
                        kx, ky, kp, mu, mv, mr = add_disturbance(ch, codes[k, 1], val, dval[i, k, 4], dval[i, k, 5], kx, ky, kp, mu, mv, mr)  # fmt: skip
                o = s * 6 * LANES + q
                tab[o] = kx
                tab[o + LANES] = ky
                tab[o + 2 * LANES] = kp
                tab[o + 3 * LANES] = mu
                tab[o + 4 * LANES] = mv
                tab[o + 5 * LANES] = mr
        # 2. Integrate the block, vectorised across its envs.
        if m > 0:
            if model == 1:
                _integrate_block(lane, tab, m, kc, nsub, varying, 1, 0)
            elif fp[1] == 0.5:
                _integrate_block(lane, tab, m, kc, nsub, varying, 0, 1)
            else:
                _integrate_block(lane, tab, m, kc, nsub, varying, 0, 0)
        # 3. Finish: state, reward, termination; then every env's observation and info.
        q = 0
        for i in range(b0, b1):
            if not reset_mask[i]:
                for j in range(4):
                    work[i, j] = lane[(F_SIN + j) * LANES + q]
                    work[i, 4 + j] = lane[(F_COS + j) * LANES + q]
                    work[i, 8 + j] = lane[(F_CROT + j) * LANES + q]
                    work[i, 12 + j] = lane[(F_SROT + j) * LANES + q]
                    work[i, 16 + j] = lane[(F_FMEAN + j) * LANES + q]
                    ph = state[i, S_PHASE + j] + TWO_PI * cmd[i, 4 * j + 1] * dt
                    state[i, S_PHASE + j] = ph - TWO_PI * np.floor(ph / TWO_PI)
                x0, y0, psi0 = state[i, 0], state[i, 1], state[i, 2]
                u0, v0, r0 = state[i, 3], state[i, 4], state[i, 5]
                for j in range(6):
                    state[i, j] = lane[j * LANES + q]
                q += 1
                steps = state[i, S_STEPS] + 1.0
                state[i, S_STEPS] = steps
                state[i, S_T] = steps * dt
                ok = True
                for j in range(6):
                    if not math.isfinite(state[i, j]):
                        ok = False
                if ok and (abs(state[i, 3]) > vb or abs(state[i, 4]) > vb or abs(state[i, 5]) > vb):
                    ok = False
                remaining = max(cfg[C_HORIZON] - steps, 0.0)
                if not ok:
                    # Keep the last finite state so observations stay finite; the episode ends here.
                    state[i, 0], state[i, 1], state[i, 2] = x0, y0, psi0
                    state[i, 3], state[i, 4], state[i, 5] = u0, v0, r0
                    diverged[i] = True
                    term[i] = True
                    rew[i] = -cmax * dt * (remaining + 1.0)
                    for j in range(4):
                        info_f[i, j] = 0.0
                    for j in range(3):
                        info_tau[i, j] = 0.0
                else:
                    state[i, 2] = wrap_angle(state[i, 2])
                    cost_rate = 0.0
                    cost_effort = 0.0
                    for j in range(3):
                        tj = 0.0
                        for p in range(4):
                            tj += b[j, p] * work[i, 16 + p]
                        info_tau[i, j] = tj
                        tn = tj / cap[j]
                        dn = tn - state[i, S_PREV + j]
                        cost_effort += tn * tn
                        cost_rate += dn * dn
                        state[i, S_PREV + j] = tn
                    for j in range(4):
                        info_f[i, j] = work[i, 16 + j]
                    ex = target[i, 0] - state[i, 0]
                    ey = target[i, 1] - state[i, 1]
                    ep = wrap_angle(target[i, 2] - state[i, 2])
                    e2 = ex * ex + ey * ey
                    cost = cfg[C_W_POS] * min(e2, bound2) + cfg[C_W_PSI] * ep * ep
                    cost += cfg[C_W_EFFORT] * cost_effort + cfg[C_W_RATE] * cost_rate
                    rew[i] = -cost * dt
                    if e2 > bound2:
                        term[i] = True
                        rew[i] -= cmax * dt * remaining
                if not term[i] and steps >= cfg[C_MAX_STEPS]:
                    trunc[i] = True
            # Observation, with sensor disturbances at the current time (measured pose in work 24-29).
            t = state[i, S_T]
            for j in range(6):
                work[i, 24 + j] = state[i, j]
            for k in range(nd):
                if codes[k, 0] == OBSERVATION:
                    val = disturbance_value(t, codes[k, 2], dval[i, k, 0], dval[i, k, 1], dval[i, k, 2], dstate[i, k])
                    work[i, 24 + codes[k, 1]] += val
            psi = wrap_angle(work[i, 26])
            ex = target[i, 0] - work[i, 24]
            ey = target[i, 1] - work[i, 25]
            s, c = sincos(psi)
            obs[i, 0] = work[i, 24]
            obs[i, 1] = work[i, 25]
            obs[i, 2] = psi
            obs[i, 3] = work[i, 27]
            obs[i, 4] = work[i, 28]
            obs[i, 5] = work[i, 29]
            obs[i, 6] = target[i, 0]
            obs[i, 7] = target[i, 1]
            obs[i, 8] = target[i, 2]
            obs[i, 9] = c * ex + s * ey
            obs[i, 10] = -s * ex + c * ey
            obs[i, 11] = wrap_angle(target[i, 2] - psi)
            obs[i, 12] = state[i, S_PREV]
            obs[i, 13] = state[i, S_PREV + 1]
            obs[i, 14] = state[i, S_PREV + 2]
            # Info: true earth-frame pose error and kinematic disturbance at the current time.
            info_err[i, 0] = target[i, 0] - state[i, 0]
            info_err[i, 1] = target[i, 1] - state[i, 1]
            info_err[i, 2] = wrap_angle(target[i, 2] - state[i, 2])
            kx, ky, kp, mu, mv, mr = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            for k in range(nd):
                ch = codes[k, 0]
                if ch != OBSERVATION:
                    val = disturbance_value(t, codes[k, 2], dval[i, k, 0], dval[i, k, 1], dval[i, k, 2], dstate[i, k])
                    kx, ky, kp, mu, mv, mr = add_disturbance(ch, codes[k, 1], val, dval[i, k, 4], dval[i, k, 5], kx, ky, kp, mu, mv, mr)  # fmt: skip
            info_d[i, 0] = kx
            info_d[i, 1] = ky
            info_d[i, 2] = kp


# ----------------------------------------------------------------------------------------------
# The builds: serial (the single env's), prange, and the vector env's choice between the two.


def step_batch_serial(actions, reset_mask, state, *arrays) -> None:
    """Step (or reset, per ``reset_mask``) every env in one compiled call on the calling thread.

    Arguments: the arrays of the module docstring and the outputs, in ``Simulation._call`` order
    (``actions, reset_mask, state, target, cmd, cfg, ..., info_f, status``). A non-finite action
    flags its env in ``status`` and nothing is stepped. The single env uses it with n = 1.
    """
    step_rows(0, state.shape[0], True, actions, reset_mask, state, *arrays)


def _step_batch_prange(actions, reset_mask, state, target, cmd, cfg, fp, b, b_pinv, cap, pose_lo, pose_hi, plant_base, plant, codes, dlo, dhi, dval, dstate, rng, work, obs, rew, term, trunc, diverged, info_err, info_d, info_tau, info_f, status):  # fmt: skip
    n = state.shape[0]
    if not check_actions(0, n, actions, reset_mask, status):
        return
    # A few slices per thread, not one task per env: each task's call costs some atomic refcounts.
    nslice = max(1, min(n // MIN_CHUNK, MAX_SLICES))
    for c in prange(nslice):
        step_rows(n * c // nslice, n * (c + 1) // nslice, False, actions, reset_mask, state, target, cmd, cfg, fp, b, b_pinv, cap, pose_lo, pose_hi, plant_base, plant, codes, dlo, dhi, dval, dstate, rng, work, obs, rew, term, trunc, diverged, info_err, info_d, info_tau, info_f, status)  # fmt: skip


#: The same step with numba ``prange`` over slices of the batch (numba's threading layer, OpenMP by
#: default). Bit-for-bit the serial results.
step_batch_prange = njit(cache=True, parallel=True)(_step_batch_prange)


class _Tuner:
    """Which of two builds is faster for one kind of batch, kept up to date by occasional probes.

    A probe runs the other build for ``BURST`` consecutive calls and judges it by the last ones
    (OpenMP threads are quick only once awake) against the current build's recent calls; a probe
    call more than twice as slow ends the probe at once.
    """

    FIRST_PROBE = 8  # calls before the other build is tried (again, after a switch)
    MAX_INTERVAL = 1024  # calls between probes of a build that keeps losing
    BURST = 4  # calls per probe
    KEEP = 5  # recent timings per build

    def __init__(self) -> None:
        self.current = 0
        self.calls = 0
        self.interval = self.FIRST_PROBE
        self.probing = 0  # calls left in the running probe
        self.times: tuple[list[float], list[float]] = ([], [])

    def pick(self) -> int:
        if self.probing == 0:
            self.calls += 1
            if self.calls >= self.interval:
                self.calls = 0
                self.probing = self.BURST
        return 1 - self.current if self.probing else self.current

    def record(self, which: int, seconds: float) -> None:
        times = self.times[which]
        times.append(seconds)
        del times[: -self.KEEP]
        if which == self.current or self.probing == 0:
            return
        mine, other = self.times[self.current], self.times[which]
        self.probing -= 1
        if mine and seconds > 2.0 * statistics.median(mine):
            self.probing = 0  # hopeless (spinning threads on a busy machine): end the probe now
        if self.probing:
            return
        if not mine or statistics.median(other[-2:]) < 0.95 * statistics.median(mine):
            self.current = which
            self.interval = self.FIRST_PROBE
        else:
            self.interval = min(2 * self.interval, self.MAX_INTERVAL)


class AdaptiveStepBatch:
    """The vector env's step for large batches: ``step_batch_prange`` or ``step_batch_serial``,
    whichever has lately been faster for this kind of batch here (the same results, bit for bit).

    On an idle machine the threaded build is about 1.9x faster with 2 cores. When the cores are also
    busy with other work (a trainer in another process, say), OpenMP's threads, which spin while
    they wait, make it several times slower than serial, so then the serial build runs. The other
    build is timed now and then (a burst of 4 calls 8 calls after a switch, backing off to every
    1024 calls while it keeps losing), so the choice follows the machine at a cost of about 1%.
    A forked child never uses ``prange`` if its parent did (GNU OpenMP does not survive a fork).
    """

    def __init__(self, serial, threaded) -> None:
        self._builds = (serial, threaded)
        self._tuners: dict[tuple, _Tuner] = {}
        self._pid = os.getpid()
        self._threaded_used = False
        self._threaded_ok = True

    def __call__(self, actions, reset_mask, state, *arrays) -> None:
        n = state.shape[0]
        if os.getpid() != self._pid:
            self._pid = os.getpid()
            self._threaded_ok = not self._threaded_used
        if not self._threaded_ok or n < 2 * MIN_CHUNK or _thread_count() < 2:
            self._builds[0](actions, reset_mask, state, *arrays)
            return
        cfg, codes = arrays[2], arrays[11]
        tuner = self._tuners.setdefault((n, cfg[C_NSUB], cfg[C_MODEL], codes.shape[0]), _Tuner())
        which = tuner.pick()
        if which == 1 and not self._threaded_used:
            self._threaded_used = True  # the first call loads the build and starts OpenMP: not timed
            self._builds[1](actions, reset_mask, state, *arrays)
            return
        t0 = time.perf_counter()
        self._builds[which](actions, reset_mask, state, *arrays)
        tuner.record(which, time.perf_counter() - t0)


def _thread_count() -> int:
    """``numba.get_num_threads()`` once numba's threading layer is up (so ``numba.set_num_threads``
    applies), else ``NUMBA_NUM_THREADS``: asking earlier would load the OpenMP runtime for nothing."""
    if getattr(numba_parallel, "_is_initialized", True):
        return get_num_threads()
    return numba_config.NUMBA_NUM_THREADS


#: The vector env's step for large batches (``threads=True``).
step_batch_parallel = AdaptiveStepBatch(step_batch_serial, step_batch_prange)
