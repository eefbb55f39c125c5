"""The intervention task's stages: the arm schedule's draw, the payload grasp, the arm's lanes and
its coupled integration (``_integrate_block_arm``), and the arm's observation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import literally

from ubvms_gym.sim.arm import (
    A_KD1,
    A_KD2,
    A_KD3,
    A_L1,
    A_L2,
    A_L3,
    A_M1,
    A_M2,
    A_M3,
    A_MA1,
    A_MA2,
    A_MA3,
    A_MX,
    A_MY,
    A_S1,
    A_S2,
    A_S3,
    A_VMASS,
    N_JOINT,
    arm_delta,
    arm_joint_terms,
    arm_joint_terms_noinline,
    arm_nu_terms,
    arm_terms,
    solve_sym3,
    stow_geometry,
    sym3_inverse,
    system_com_terms,
)  # fmt: skip
from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.kernel.integrate import _advance, _force
from ubvms_gym.sim.kernel.layout import (
    F_AACC,
    F_ACW,
    F_AFT,
    F_AJT,
    F_AK,
    F_AKDP,
    F_AM6,
    F_AMP,
    F_APM,
    F_AQ,
    F_AS,
    F_AT,
    F_AW,
    F_AWA,
    F_AWACC,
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
    F_PSI,
    F_Q1,
    F_Q2,
    F_Q6,
    F_R,
    F_SIN,
    F_SIN0,
    F_SROT,
    F_U,
    F_V,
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
    O_ARM,
    S_T,
)
from ubvms_gym.sim.kernel.streams import rng_uniform
from ubvms_gym.sim.manipulation import (
    H_HELD,
    H_KDP,
    H_MP,
    H_PICK,
    H_PMASS,
    draw_schedule,
    joints_at,
    n_uniforms,
    reach_lanes,
)  # fmt: skip
from ubvms_gym.sim.physics import (
    body_accel_terms,
    body_to_earth_cs,
    sincos,
)


@inner_njit
def _reset_schedule(i, arm, rng, acodes, alo, ahi):
    """Intervention task: draw env i's arm schedule (``manipulation.n_uniforms`` uniforms, after every
    other draw of the reset, so the station task's streams are unchanged)."""
    u = np.empty(n_uniforms(acodes))
    for j in range(u.shape[0]):
        u[j] = rng_uniform(rng, i)
    draw_schedule(acodes, alo, ahi, u, arm, i)


@inner_njit
def grasp(u, v, r, m1, m2, m6, q, mp, arow):
    """``nu`` (m/s, m/s, rad/s) just after the gripper takes a payload of inertia ``mp`` (kg) at rest in
    the water, with the joints ``q`` (the 9 of ``manipulation.joints_at``): the system's momentum
    about the body origin is conserved, ``(M0 + dM+) nu+ + g+ = (M0 + dM-) nu- + g-``."""
    a = arow
    before = arm_terms(u, v, r, q[0], q[1], q[2], q[3], q[4], q[5], 0.0, 0.0, 0.0, a[A_MX], a[A_MY], a[A_L1],
                       a[A_L2], a[A_L3], a[A_M1], a[A_M2], a[A_M3], a[A_MA1], a[A_MA2], a[A_MA3], a[A_KD1],
                       a[A_KD2], a[A_KD3], 0.0, 0.0, a[A_S1], a[A_S2], a[A_S3])  # fmt: skip
    # At nu = 0 the payload's momentum terms are g+ alone, and dM+ is nu-independent.
    after = arm_terms(0.0, 0.0, 0.0, q[0], q[1], q[2], q[3], q[4], q[5], 0.0, 0.0, 0.0, a[A_MX], a[A_MY],
                      a[A_L1], a[A_L2], a[A_L3], a[A_M1], a[A_M2], a[A_M3], a[A_MA1], a[A_MA2], a[A_MA3],
                      a[A_KD1], a[A_KD2], a[A_KD3], mp, 0.0, a[A_S1], a[A_S2], a[A_S3])  # fmt: skip
    b1 = m1 * u + before[6] - after[6]
    b2 = m2 * v + before[7] - after[7]
    b3 = m6 * r + before[8] - after[8]
    return solve_sym3(m1 + after[0], after[1], after[2], m2 + after[3], after[4], m6 + after[5], b1, b2, b3)


@inner_njit
def load_arm_lanes(b0, b1, skip, state, plant, arm, arow, lane):
    """Intervention task, after ``load_lanes``: envs b0..b1-1 (not ``skip``) take a payload due at
    this step's start (``grasp``: the lane's velocity jumps, the state's with it), and their lanes
    get the step's start time, the two reaches it can see, m6 and the held payload's inertia and
    drag factor; the arm wrench accumulators start at 0."""
    L = LANES
    q = 0
    for i in range(b0, b1):
        if skip[i]:
            continue
        t = state[i, S_T]
        r = reach_lanes(arm, i, arow, t)
        if arm[i, H_HELD] == 0.0 and t >= arm[i, H_PICK]:
            jq = joints_at(t, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12])
            u, v, w = grasp(state[i, 3], state[i, 4], state[i, 5], plant[i, 0], plant[i, 1], plant[i, 2], jq,
                            arm[i, H_MP], arow)  # fmt: skip
            state[i, 3], state[i, 4], state[i, 5] = u, v, w
            lane[F_U * L + q], lane[F_V * L + q], lane[F_R * L + q] = u, v, w
            arm[i, H_HELD] = 1.0
        for j in range(13):
            lane[(F_AQ + j) * L + q] = r[j]
        lane[F_AT * L + q] = t
        lane[F_AM6 * L + q] = plant[i, 2]
        held = arm[i, H_HELD]
        lane[F_APM * L + q] = held * arm[i, H_MP]
        lane[F_AKDP * L + q] = held * arm[i, H_KDP]
        for j in range(3):
            lane[(F_AW + j) * L + q] = 0.0
        q += 1


# ----------------------------------------------------------------------------------------------
# The intervention task's integration (``_integrate_block_arm``): the same RK4 substeps and
# flipper wrench as ``_integrate_block``, in passes over the block's envs that each stay small
# enough to vectorise. The flippers' and the joints' motion is prescribed within a step, so their
# terms at a substep's stage times go first (the flipper wrench at its start, midpoint and end:
# slots 0-2 of the lane scratch; the joint terms of one stage time at a time); then each RK4 stage
# is three passes (its state in, the rates, the weighted sums out: only the small ones depend on the
# stage, which keeps the big one a single compile), and the end's slot becomes the next substep's
# start. Every pass reads and writes fixed fields (constant offsets, so that LLVM sees the lanes'
# independence) but for the stage's copy of its flipper wrench and the stage table. Every pass runs all
# LANES lanes, used or not: with a constant trip count LLVM proves the lane indices in range and
# vectorises without gathers (3-5x faster than over the block's m envs); the unused lanes' results
# are never read. The arithmetic of a stowed, still arm is the station integrator's, bit for bit.


@inner_njit
def _arm_flippers_start(lane, tab, kc, model, sqrt_alpha):
    """Flipper phases at the step's start, their half-substep rotations, the thrust mean's first
    Simpson term and the stage-0 wrench (flippers + matched disturbance) in slot 0."""
    literally(model)
    literally(sqrt_alpha)
    L = LANES
    h, w, kf, delta, fmax, slope, lim = kc[K_H], kc[K_WEND], kc[K_KF], kc[K_DELTA], kc[K_FMAX], kc[K_SLOPE], kc[K_LIM]
    alpha = 0.5 if sqrt_alpha == 1 else kc[K_ALPHA]
    for j in range(4):
        b0, b1, b2 = kc[K_B + j], kc[K_B + 4 + j], kc[K_B + 8 + j]
        for e in range(LANES):
            s, c = sincos(lane[(F_PH0 + j) * L + e])
            sd, cd = sincos(math.pi * lane[(F_FREQ + j) * L + e] * h)
            f = _force(model, lane[(F_AMP + j) * L + e], lane[(F_BIAS + j) * L + e], s, c, kf, alpha, delta, fmax, slope, lim)  # fmt: skip
            lane[(F_SIN + j) * L + e], lane[(F_SIN0 + j) * L + e], lane[(F_COS + j) * L + e] = s, s, c
            lane[(F_CROT + j) * L + e], lane[(F_SROT + j) * L + e] = cd, sd
            lane[(F_FMEAN + j) * L + e] = w * f
            o = F_AFT * L + e
            lane[o] = b0 * f if j == 0 else lane[o] + b0 * f
            lane[o + L] = b1 * f if j == 0 else lane[o + L] + b1 * f
            lane[o + 2 * L] = b2 * f if j == 0 else lane[o + 2 * L] + b2 * f
    for e in range(LANES):
        for c in range(3):
            lane[(F_AFT + c) * L + e] += tab[(3 + c) * L + e]


@inner_njit
def _arm_flippers_substep(lane, tab, kc, model, sqrt_alpha, k, st):
    """Substep k's flipper phases advanced to its midpoint and end, the thrust mean's Simpson
    terms, and the wrench (flippers + matched disturbance, ``tab`` stride ``st``) at the two
    stage times into slots 1 and 2."""
    literally(model)
    literally(sqrt_alpha)
    L = LANES
    w, kf, delta, fmax, slope, lim = kc[K_WEND], kc[K_KF], kc[K_DELTA], kc[K_FMAX], kc[K_SLOPE], kc[K_LIM]
    alpha = 0.5 if sqrt_alpha == 1 else kc[K_ALPHA]
    w4, w2 = 4.0 * w, 2.0 * w
    om, oe = (F_AFT + 3) * L, (F_AFT + 6) * L
    for j in range(4):
        b0, b1, b2 = kc[K_B + j], kc[K_B + 4 + j], kc[K_B + 8 + j]
        for e in range(LANES):
            amp, bias = lane[(F_AMP + j) * L + e], lane[(F_BIAS + j) * L + e]
            cd, sd = lane[(F_CROT + j) * L + e], lane[(F_SROT + j) * L + e]
            s, c = _advance(lane[(F_SIN + j) * L + e], lane[(F_COS + j) * L + e], cd, sd)
            fm = _force(model, amp, bias, s, c, kf, alpha, delta, fmax, slope, lim)
            s, c = _advance(s, c, cd, sd)
            fe = _force(model, amp, bias, s, c, kf, alpha, delta, fmax, slope, lim)
            lane[(F_FMEAN + j) * L + e] = lane[(F_FMEAN + j) * L + e] + w4 * fm + w2 * fe
            lane[(F_SIN + j) * L + e], lane[(F_COS + j) * L + e] = s, c
            lane[om + e] = b0 * fm if j == 0 else lane[om + e] + b0 * fm
            lane[om + L + e] = b1 * fm if j == 0 else lane[om + L + e] + b1 * fm
            lane[om + 2 * L + e] = b2 * fm if j == 0 else lane[om + 2 * L + e] + b2 * fm
            lane[oe + e] = b0 * fe if j == 0 else lane[oe + e] + b0 * fe
            lane[oe + L + e] = b1 * fe if j == 0 else lane[oe + L + e] + b1 * fe
            lane[oe + 2 * L + e] = b2 * fe if j == 0 else lane[oe + 2 * L + e] + b2 * fe
    t1, t2 = (2 * k + 1) * st + 3 * L, (2 * k + 2) * st + 3 * L
    for e in range(LANES):
        for c in range(3):
            lane[om + c * L + e] += tab[t1 + c * L + e]
            lane[oe + c * L + e] += tab[t2 + c * L + e]


@inner_njit
def _arm_flippers_end(lane, kc, model, sqrt_alpha):
    """The thrust mean's last end point was weighted 2/6 (shared with a next substep); it is the
    run's end."""
    literally(model)
    literally(sqrt_alpha)
    L = LANES
    w, kf, delta, fmax, slope, lim = kc[K_WEND], kc[K_KF], kc[K_DELTA], kc[K_FMAX], kc[K_SLOPE], kc[K_LIM]
    alpha = 0.5 if sqrt_alpha == 1 else kc[K_ALPHA]
    for j in range(4):
        for e in range(LANES):
            f = _force(model, lane[(F_AMP + j) * L + e], lane[(F_BIAS + j) * L + e], lane[(F_SIN + j) * L + e],
                       lane[(F_COS + j) * L + e], kf, alpha, delta, fmax, slope, lim)  # fmt: skip
            lane[(F_FMEAN + j) * L + e] -= w * f


@inner_njit(error_model="numpy")  # numpy: no zero-division branch in the env loop
def _arm_joints_stage(lane, tk, dt, geo, zm):
    """The arm's joint part (``arm.arm_joint_terms``, with ``dM`` relative to the stowed arm's
    ``M_arm`` ``zm`` in its first slots) and the inverse of ``M0 + dM`` at the stage time
    ``F_AT + tk + dt`` (s), into ``F_AJT`` (``N_JT`` fields)."""
    L = LANES
    o = F_AJT * L
    xm, ym, l1, l2, l3, mk1, mk2, mk3, ma1, ma2, ma3 = geo
    for e in range(LANES):
        t = lane[F_AT * L + e] + tk + dt
        a = (F_AQ * L) + e
        jq = joints_at(t, lane[a], lane[a + L], lane[a + 2 * L], lane[a + 3 * L], lane[a + 4 * L], lane[a + 5 * L],
                       lane[a + 6 * L], lane[a + 7 * L], lane[a + 8 * L], lane[a + 9 * L], lane[a + 10 * L],
                       lane[a + 11 * L], lane[a + 12 * L])  # fmt: skip
        j = arm_joint_terms(jq[0], jq[1], jq[2], jq[3], jq[4], jq[5], jq[6], jq[7], jq[8], xm, ym, l1, l2, l3,
                            mk1, mk2, mk3, ma1, ma2, ma3, lane[F_APM * L + e])  # fmt: skip
        d = (j[0] - zm[0], j[1] - zm[1], j[2] - zm[2], j[3] - zm[3], j[4] - zm[4], j[5] - zm[5])
        i = sym3_inverse(lane[F_M1 * L + e] + d[0], d[1], d[2], lane[F_M2 * L + e] + d[3], d[4],
                         lane[F_AM6 * L + e] + d[5])  # fmt: skip
        # Written out: with a loop over the tuple's slots the kernel ran 2x slower (measured).
        b = o + e
        lane[b], lane[b + 1 * L], lane[b + 2 * L], lane[b + 3 * L] = d[0], d[1], d[2], d[3]
        lane[b + 4 * L], lane[b + 5 * L], lane[b + 6 * L], lane[b + 7 * L] = d[4], d[5], j[6], j[7]
        lane[b + 8 * L], lane[b + 9 * L], lane[b + 10 * L], lane[b + 11 * L] = j[8], j[9], j[10], j[11]
        lane[b + 12 * L], lane[b + 13 * L], lane[b + 14 * L], lane[b + 15 * L] = j[12], j[13], j[14], j[15]
        lane[b + 16 * L], lane[b + 17 * L], lane[b + 18 * L], lane[b + 19 * L] = j[16], j[17], j[18], j[19]
        lane[b + 20 * L], lane[b + 21 * L], lane[b + 22 * L], lane[b + 23 * L] = j[20], j[21], j[22], j[23]
        lane[b + 24 * L], lane[b + 25 * L], lane[b + 26 * L], lane[b + 27 * L] = j[24], j[25], j[26], j[27]
        lane[b + 28 * L], lane[b + 29 * L], lane[b + 30 * L], lane[b + 31 * L] = j[28], j[29], j[30], j[31]
        lane[b + 32 * L], lane[b + 33 * L], lane[b + 34 * L], lane[b + 35 * L] = j[32], j[33], j[34], j[35]
        lane[b + 36 * L], lane[b + 37 * L], lane[b + 38 * L], lane[b + 39 * L] = j[36], j[37], j[38], j[39]
        lane[b + 40 * L], lane[b + 41 * L], lane[b + 42 * L], lane[b + 43 * L] = j[40], j[41], j[42], j[43]
        lane[b + 44 * L], lane[b + 45 * L], lane[b + 46 * L], lane[b + 47 * L] = j[44], j[45], j[46], j[47]
        lane[b + 48 * L], lane[b + 49 * L], lane[b + 50 * L], lane[b + 51 * L] = j[48], j[49], i[0], i[1]
        lane[b + 52 * L], lane[b + 53 * L], lane[b + 54 * L], lane[b + 55 * L] = i[2], i[3], i[4], i[5]


@inner_njit
def _arm_stage_in(lane, g, c, of):
    """RK4 stage ``g``'s state into ``F_AS``: the substep start's psi, u, v, r, plus ``c`` (s) times
    the last stage's rates after stage 0 (the station integrator's ``psi + hh * ka3``, ...); and the
    flipper wrench of its stage time (at ``of`` in the lanes) into ``F_ACW``."""
    L = LANES
    # The stage branch is around the loops, and each loop runs the lanes outermost: so they
    # vectorise (with the lanes inside, LLVM unrolls them into scalar code, measured).
    if g == 0:
        for e in range(LANES):
            for q in range(4):
                lane[(F_AS + q) * L + e] = lane[(F_PSI + q) * L + e]
    else:
        for e in range(LANES):
            for q in range(4):
                lane[(F_AS + q) * L + e] = lane[(F_PSI + q) * L + e] + c * lane[(F_AK + 2 + q) * L + e]
    for e in range(LANES):  # a run-time offset: a scalar copy, 3 floats a lane
        for q in range(3):
            lane[(F_ACW + q) * L + e] = lane[of + q * L + e]


@inner_njit
def _arm_rates(lane, tab, ot, kd, sg):
    """The rates of the coupled dynamics at the stage state ``F_AS``, with the flipper wrench
    ``F_ACW``, the joint terms ``F_AJT`` and ``tab``'s kinematic disturbance at ``ot``: the pose and
    velocity rates into ``F_AK`` (6) and the arm wrench into ``F_AWA`` (3). One pass for all four
    RK4 stages: with no stage-dependent code in its loop it compiles once and vectorises."""
    L = LANES
    oj = F_AJT * L
    for e in range(LANES):
        psi, u, v, r = lane[F_AS * L + e], lane[(F_AS + 1) * L + e], lane[(F_AS + 2) * L + e], lane[(F_AS + 3) * L + e]  # fmt: skip
        m1, m2, m6 = lane[F_M1 * L + e], lane[F_M2 * L + e], lane[F_AM6 * L + e]
        sn, cs = sincos(psi)
        ex, ey, er = body_to_earth_cs(cs, sn, u, v, r)
        du, dv, dr = body_accel_terms(u, v, r, lane[F_ACW * L + e], lane[(F_ACW + 1) * L + e],
                                      lane[(F_ACW + 2) * L + e], m1, m2,
                                      lane[F_IM1 * L + e], lane[F_IM2 * L + e], lane[F_IM6 * L + e],
                                      lane[F_D1 * L + e], lane[F_D2 * L + e], lane[F_D6 * L + e],
                                      lane[F_Q1 * L + e], lane[F_Q2 * L + e], lane[F_Q6 * L + e])  # fmt: skip
        a = oj + e
        j = (lane[a], lane[a + L], lane[a + 2 * L], lane[a + 3 * L], lane[a + 4 * L], lane[a + 5 * L], lane[a + 6 * L],
             lane[a + 7 * L], lane[a + 8 * L], lane[a + 9 * L], lane[a + 10 * L], lane[a + 11 * L], lane[a + 12 * L],
             lane[a + 13 * L], lane[a + 14 * L], lane[a + 15 * L], lane[a + 16 * L], lane[a + 17 * L],
             lane[a + 18 * L], lane[a + 19 * L], lane[a + 20 * L], lane[a + 21 * L], lane[a + 22 * L],
             lane[a + 23 * L], lane[a + 24 * L], lane[a + 25 * L], lane[a + 26 * L], lane[a + 27 * L],
             lane[a + 28 * L], lane[a + 29 * L], lane[a + 30 * L], lane[a + 31 * L], lane[a + 32 * L],
             lane[a + 33 * L], lane[a + 34 * L], lane[a + 35 * L], lane[a + 36 * L], lane[a + 37 * L],
             lane[a + 38 * L], lane[a + 39 * L], lane[a + 40 * L], lane[a + 41 * L], lane[a + 42 * L],
             lane[a + 43 * L], lane[a + 44 * L], lane[a + 45 * L], lane[a + 46 * L], lane[a + 47 * L],
             lane[a + 48 * L], lane[a + 49 * L])  # fmt: skip
        t = arm_nu_terms(u, v, r, j, (kd[0], kd[1], kd[2], lane[F_AKDP * L + e]), sg)
        a = oj + N_JOINT * L + e
        d1, d2, d3 = arm_delta(du, dv, dr, j[0], j[1], j[2], j[3], j[4], j[5], lane[a], lane[a + L], lane[a + 2 * L],
                               lane[a + 3 * L], lane[a + 4 * L], lane[a + 5 * L], t[3], t[4], t[5])  # fmt: skip
        lane[F_AK * L + e], lane[(F_AK + 1) * L + e] = ex + tab[ot + e], ey + tab[ot + L + e]
        lane[(F_AK + 2) * L + e], lane[(F_AK + 3) * L + e] = er + tab[ot + 2 * L + e], du + d1
        lane[(F_AK + 4) * L + e], lane[(F_AK + 5) * L + e] = dv + d2, dr + d3
        lane[F_AWA * L + e], lane[(F_AWA + 1) * L + e], lane[(F_AWA + 2) * L + e] = m1 * d1, m2 * d2, m6 * d3


@inner_njit
def _arm_stage_out(lane, g, h, kw):
    """RK4 stage ``g``'s rates ``F_AK`` and arm wrench ``F_AWA`` summed with the weights 1, 2, 2, 1;
    at the last stage, pose and velocity advance by the substep ``h`` (s) and the arm wrench's step
    mean by ``kw`` times the weighted sum."""
    L = LANES
    if g == 0:  # loops as in ``_arm_stage_in``
        for e in range(LANES):
            for q in range(6):
                lane[(F_AACC + q) * L + e] = lane[(F_AK + q) * L + e]
            for q in range(3):
                lane[(F_AWACC + q) * L + e] = lane[(F_AWA + q) * L + e]
    elif g < 3:
        for e in range(LANES):
            for q in range(6):
                lane[(F_AACC + q) * L + e] += 2.0 * lane[(F_AK + q) * L + e]
            for q in range(3):
                lane[(F_AWACC + q) * L + e] += 2.0 * lane[(F_AWA + q) * L + e]
    else:
        for e in range(LANES):
            for q in range(3):
                lane[(F_AW + q) * L + e] += kw * (lane[(F_AWACC + q) * L + e] + lane[(F_AWA + q) * L + e])
            for q in range(6):
                lane[q * L + e] += h / 6.0 * (lane[(F_AACC + q) * L + e] + lane[(F_AK + q) * L + e])


@inner_njit
def _arm_stage(lane, tab, k, st, h, kw, kd, sg, g):
    """RK4 stage ``g`` (0-3) of substep k over the block: the rates at the stage's state, with the
    flipper wrench and the joint terms of its stage time and ``tab``'s kinematic disturbance
    (stride ``st``), summed with the weights 1, 2, 2, 1; the last stage advances pose and velocity
    (and the arm wrench's step mean, ``kw`` its weight)."""
    slot = 0 if g == 0 else 2 if g == 3 else 1  # the substep's start, midpoint or end
    _arm_stage_in(lane, g, 0.0 if g == 0 else h if g == 3 else 0.5 * h, (F_AFT + 3 * slot) * LANES)
    _arm_rates(lane, tab, (2 * k + slot) * st, kd, sg)
    _arm_stage_out(lane, g, h, kw)


@inner_njit
def _arm_next_substep(lane):
    """A substep's end (slot 2 of the flipper wrench) becomes the next one's start."""
    L = LANES
    for c in range(3):
        for e in range(LANES):
            lane[(F_AFT + c) * L + e] = lane[(F_AFT + 6 + c) * L + e]


@inner_njit
def _integrate_block_arm(lane, tab, m, kc, nsub, varying, model, sqrt_alpha, arow):
    """``_integrate_block`` for the intervention task (the same lanes in and out, ``model`` and
    ``sqrt_alpha`` literals), with the arm (``arow`` its ``ArmParams`` row) moving along the joints
    of the ``F_AQ`` lanes: the coupled dynamics of ``arm.arm_accel_terms``, split into its joint
    part once per stage time and its nu part per RK4 stage; the RK4-weighted step mean of the arm
    wrench goes into ``F_AW``."""
    literally(model)
    literally(sqrt_alpha)
    a = arow
    h = kc[K_H]
    st = 6 * LANES if varying else 0  # stage stride in tab
    geo = (a[A_MX], a[A_MY], a[A_L1], a[A_L2], a[A_L3], a[A_M1], a[A_M2], a[A_M3], a[A_MA1], a[A_MA2], a[A_MA3])
    # The stowed, still arm, without a payload: what the nominal M0 and damping already hold.
    z = arm_joint_terms_noinline(a[A_S1], a[A_S2], a[A_S3], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, geo[0], geo[1], geo[2],
                                 geo[3], geo[4], geo[5], geo[6], geo[7], geo[8], geo[9], geo[10], 0.0)  # fmt: skip
    zm, sg, kd = (z[0], z[1], z[2], z[3], z[4], z[5]), stow_geometry(z), (a[A_KD1], a[A_KD2], a[A_KD3])
    kw = 1.0 / (6.0 * nsub)
    _arm_flippers_start(lane, tab, kc, model, sqrt_alpha)
    # The joint terms of a stage time are used before the next overwrites them: a substep's end
    # serves its last stage and the next substep's first. The RK4 stages share one compiled rates
    # pass (each literal argument value would compile it once more, a cold start's largest part).
    _arm_joints_stage(lane, 0.0, 0.0, geo, zm)
    # The stage index is a loop variable, not a constant: numba compiles a function once per
    # integer constant it is called with.
    for k in range(nsub):
        _arm_flippers_substep(lane, tab, kc, model, sqrt_alpha, k, st)
        for g in range(4):
            if g == 1 or g == 3:  # the substep's midpoint, its end
                _arm_joints_stage(lane, k * h, 0.5 * h if g == 1 else h, geo, zm)
            _arm_stage(lane, tab, k, st, h, kw, kd, sg, g)
        _arm_next_substep(lane)
    _arm_flippers_end(lane, kc, model, sqrt_alpha)


@inner_njit
def observe_arm(b0, b1, skip, diverged, lane, state, arm, arow, obs, info_arm, info_com):
    """Intervention task, last: envs b0..b1-1's observation columns from ``O_ARM`` (q1-q3, their
    rates, the current reach target; ``manipulation.reach_lanes``) at their time, the step-mean arm
    wrench (``F_AW``; 0 after a reset or a divergence) and the system's centre of mass (earth, m)."""
    q = -1
    for i in range(b0, b1):
        stepped = not skip[i]
        if stepped:
            q += 1
        t = state[i, S_T]
        r = reach_lanes(arm, i, arow, t)
        jq = joints_at(t, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12])
        for j in range(6):
            obs[i, O_ARM + j] = jq[j]
        obs[i, O_ARM + 6], obs[i, O_ARM + 7], obs[i, O_ARM + 8] = r[13], r[14], r[15]
        for j in range(3):
            info_arm[i, j] = lane[(F_AW + j) * LANES + q] if stepped and not diverged[i] else 0.0
        pm = arm[i, H_PMASS] * arm[i, H_HELD]
        cx, cy = system_com_terms(
            state[i, 0], state[i, 1], state[i, 2], jq[0], jq[1], jq[2], arow[A_MX], arow[A_MY], arow[A_L1],
            arow[A_L2], arow[A_L3], arow[A_M1], arow[A_M2], arow[A_M3], pm, arow[A_VMASS], arow[A_S1],
            arow[A_S2], arow[A_S3],
        )  # fmt: skip
        info_com[i, 0], info_com[i, 1] = cx, cy
