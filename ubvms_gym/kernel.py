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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ubvms_gym.disturbances import GAUSS_MARKOV, OBSERVATION, WHITE_NOISE, plant_disturbances, disturbance_value
from ubvms_gym.flippers import action_to_flipper_params, allocate, invert_thrust
from ubvms_gym.physics import TWO_PI, body_accel, earth_velocity, flipper_thrust, wrap_angle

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

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


@njit(cache=True)
def rng_uniform(rng, i):  # noqa: ANN001, ANN201
    """Next uniform in [0, 1) of stream i (splitmix64, 53-bit mantissa)."""
    z = rng[i] + _GOLDEN
    rng[i] = z
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return float(z >> _S11) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def rng_normal(rng, i):  # noqa: ANN001, ANN201
    """Next standard normal of stream i (Box-Muller, one draw per call)."""
    u1 = 1.0 - rng_uniform(rng, i)  # in (0, 1]
    u2 = rng_uniform(rng, i)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


@njit(cache=True)
def _observe(i, state, target, codes, dval, dstate, work, obs):  # noqa: ANN001, ANN201
    """Write env i's observation (with sensor disturbances at the current time) into ``obs[i]``."""
    t = state[i, S_T]
    for j in range(6):
        work[i, 24 + j] = state[i, j]
    for k in range(codes.shape[0]):
        if codes[k, 0] == OBSERVATION:
            val = disturbance_value(t, codes[k, 2], dval[i, k, 0], dval[i, k, 1], dval[i, k, 2], dstate[i, k])
            work[i, 24 + codes[k, 1]] += val
    psi = wrap_angle(work[i, 26])
    ex = target[i, 0] - work[i, 24]
    ey = target[i, 1] - work[i, 25]
    c = math.cos(psi)
    s = math.sin(psi)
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


@njit(cache=True)
def _info(i, state, target, codes, dval, dstate, info_err, info_d):  # noqa: ANN001, ANN201
    """True earth-frame pose error and kinematic disturbance of env i at its current time."""
    info_err[i, 0] = target[i, 0] - state[i, 0]
    info_err[i, 1] = target[i, 1] - state[i, 1]
    info_err[i, 2] = wrap_angle(target[i, 2] - state[i, 2])
    kx, ky, kp, _, _, _ = plant_disturbances(state[i, S_T], codes, dval, dstate, i)
    info_d[i, 0] = kx
    info_d[i, 1] = ky
    info_d[i, 2] = kp


@njit(cache=True)
def _reset_one(i, state, target, cmd, cfg, pose_lo, pose_hi, plant_base, plant, codes, dlo, dhi, dval, dstate, rng):  # noqa: ANN001, ANN201, E501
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
            dval[i, k, s] = dlo[k, s] + (dhi[k, s] - dlo[k, s]) * rng_uniform(rng, i)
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


@njit(cache=True)
def _wrench_at(t, i, model, cmd, work, b, fp, codes, dval, dstate, weight):  # noqa: ANN001, ANN201
    """Body wrench (flippers + matched) and kinematic d at time t; adds weight * F to the mean."""
    tu = 0.0
    tv = 0.0
    tr = 0.0
    for j in range(4):
        f = flipper_thrust(model, cmd[i, 4 * j], cmd[i, 4 * j + 1], work[i, j], work[i, 4 + j], cmd[i, 4 * j + 3], fp)
        tu += b[0, j] * f
        tv += b[1, j] * f
        tr += b[2, j] * f
        work[i, 16 + j] += weight * f
    kx, ky, kp, mu, mv, mr = plant_disturbances(t, codes, dval, dstate, i)
    return tu + mu, tv + mv, tr + mr, kx, ky, kp


@njit(cache=True)
def _rotate_phases(i, work):  # noqa: ANN001, ANN201
    """Advance each flipper's (sin, cos) of its phase by half a substep (angle-addition)."""
    for j in range(4):
        s = work[i, j]
        c = work[i, 4 + j]
        cd = work[i, 8 + j]
        sd = work[i, 12 + j]
        work[i, j] = s * cd + c * sd
        work[i, 4 + j] = c * cd - s * sd


@njit(cache=True)
def _deriv(psi, u, v, r, tu, tv, tr, kx, ky, kp, plant, i):  # noqa: ANN001, ANN201
    """``eta' = J(psi) nu + d`` and ``nu' = M^-1(tau - C nu - D nu)`` (SPEC section 2)."""
    ex, ey, er = earth_velocity(psi, u, v, r)
    du, dv, dr = body_accel(u, v, r, tu, tv, tr, plant, i)
    return ex + kx, ey + ky, er + kp, du, dv, dr


@njit(cache=True)
def _integrate(i, state, cmd, cfg, fp, b, plant, codes, dval, dstate, work):  # noqa: ANN001, ANN201
    """Advance env i by one control period with ``n_sub`` RK4 substeps; flapping resolved."""
    dt = cfg[C_DT]
    nsub = int(cfg[C_NSUB])
    model = int(cfg[C_MODEL])
    h = dt / nsub
    t = state[i, S_T]
    for j in range(4):
        ph = state[i, S_PHASE + j] + cmd[i, 4 * j + 2]
        work[i, j] = math.sin(ph)
        work[i, 4 + j] = math.cos(ph)
        half = math.pi * cmd[i, 4 * j + 1] * h  # 2 pi f h / 2
        work[i, 8 + j] = math.cos(half)
        work[i, 12 + j] = math.sin(half)
        work[i, 16 + j] = 0.0
    x, y, psi = state[i, 0], state[i, 1], state[i, 2]
    u, v, r = state[i, 3], state[i, 4], state[i, 5]
    w_end = 1.0 / (6.0 * nsub)
    tu0, tv0, tr0, kx0, ky0, kp0 = _wrench_at(t, i, model, cmd, work, b, fp, codes, dval, dstate, w_end)
    for _ in range(nsub):
        _rotate_phases(i, work)
        tm = t + 0.5 * h
        tum, tvm, trm, kxm, kym, kpm = _wrench_at(tm, i, model, cmd, work, b, fp, codes, dval, dstate, 4.0 * w_end)
        _rotate_phases(i, work)
        t1 = t + h
        tu1, tv1, tr1, kx1, ky1, kp1 = _wrench_at(t1, i, model, cmd, work, b, fp, codes, dval, dstate, 2.0 * w_end)
        a1, a2, a3, a4, a5, a6 = _deriv(psi, u, v, r, tu0, tv0, tr0, kx0, ky0, kp0, plant, i)
        hh = 0.5 * h
        b1, b2, b3, b4, b5, b6 = _deriv(psi + hh * a3, u + hh * a4, v + hh * a5, r + hh * a6, tum, tvm, trm, kxm, kym, kpm, plant, i)
        c1, c2, c3, c4, c5, c6 = _deriv(psi + hh * b3, u + hh * b4, v + hh * b5, r + hh * b6, tum, tvm, trm, kxm, kym, kpm, plant, i)
        d1, d2, d3, d4, d5, d6 = _deriv(psi + h * c3, u + h * c4, v + h * c5, r + h * c6, tu1, tv1, tr1, kx1, ky1, kp1, plant, i)
        k6 = h / 6.0
        x += k6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        y += k6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        psi += k6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        u += k6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
        v += k6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
        r += k6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
        t = t1
        tu0, tv0, tr0, kx0, ky0, kp0 = tu1, tv1, tr1, kx1, ky1, kp1
    # The last end point was weighted 2/6 (shared with the next substep); it is the run's end.
    for j in range(4):
        f_end = flipper_thrust(model, cmd[i, 4 * j], cmd[i, 4 * j + 1], work[i, j], work[i, 4 + j], cmd[i, 4 * j + 3], fp)
        work[i, 16 + j] -= w_end * f_end
        ph = state[i, S_PHASE + j] + TWO_PI * cmd[i, 4 * j + 1] * dt
        state[i, S_PHASE + j] = ph - TWO_PI * math.floor(ph / TWO_PI)
    state[i, 0] = x
    state[i, 1] = y
    state[i, 2] = psi
    state[i, 3] = u
    state[i, 4] = v
    state[i, 5] = r


def _step_batch_impl(actions, reset_mask, state, target, cmd, cfg, fp, b, b_pinv, cap, pose_lo, pose_hi, plant_base, plant, codes, dlo, dhi, dval, dstate, rng, work, obs, rew, term, trunc, diverged, info_err, info_d, info_tau, info_f, status):  # noqa: ANN001, ANN202, E501
    n = state.shape[0]
    dt = cfg[C_DT]
    mode = int(cfg[C_MODE])
    model = int(cfg[C_MODEL])
    bound2 = cfg[C_POS_BOUND] * cfg[C_POS_BOUND]
    cmax = cfg[C_W_POS] * bound2 + cfg[C_W_PSI] * math.pi * math.pi + 3.0 * cfg[C_W_EFFORT] + 12.0 * cfg[C_W_RATE]
    # Check every action before stepping any env, so a bad action leaves the whole batch untouched.
    bad_any = False
    for i in range(n):
        status[i] = OK
        if not reset_mask[i]:
            for j in range(actions.shape[1]):
                if not math.isfinite(actions[i, j]):
                    status[i] = BAD_ACTION
                    bad_any = True
    if bad_any:
        return
    for i in prange(n):
        term[i] = False
        trunc[i] = False
        diverged[i] = False
        rew[i] = 0.0
        if reset_mask[i]:
            _reset_one(i, state, target, cmd, cfg, pose_lo, pose_hi, plant_base, plant, codes, dlo, dhi, dval, dstate, rng)
            _observe(i, state, target, codes, dval, dstate, work, obs)
            _info(i, state, target, codes, dval, dstate, info_err, info_d)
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
        # Stochastic processes advance once per control step (exact Gauss-Markov discretisation).
        for k in range(codes.shape[0]):
            typ = codes[k, 2]
            if typ == GAUSS_MARKOV:
                a = math.exp(-dt / dval[i, k, 2])
                mean = dval[i, k, 0]
                dstate[i, k] = mean + (dstate[i, k] - mean) * a + dval[i, k, 1] * math.sqrt(1.0 - a * a) * rng_normal(rng, i)
            elif typ == WHITE_NOISE:
                dstate[i, k] = dval[i, k, 0] * rng_normal(rng, i)
        x0, y0, psi0 = state[i, 0], state[i, 1], state[i, 2]
        u0, v0, r0 = state[i, 3], state[i, 4], state[i, 5]
        _integrate(i, state, cmd, cfg, fp, b, plant, codes, dval, dstate, work)
        steps = state[i, S_STEPS] + 1.0
        state[i, S_STEPS] = steps
        state[i, S_T] = steps * dt
        vb = cfg[C_VEL_BOUND]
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
                for q in range(4):
                    tj += b[j, q] * work[i, 16 + q]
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
        _observe(i, state, target, codes, dval, dstate, work, obs)
        _info(i, state, target, codes, dval, dstate, info_err, info_d)


step_batch_serial = njit(cache=True)(_step_batch_impl)
step_batch_parallel = njit(cache=True, parallel=True)(_step_batch_impl)
