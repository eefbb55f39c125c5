"""The per-block stages every task runs (see the package's docstring): reset, actions to flipper
parameters, disturbance processes, the block's lanes, integration, state, wrench, reward, observation
and info.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ubvms_gym.sim.disturbances import (
    GAUSS_MARKOV,
    OBSERVATION,
    WHITE_NOISE,
    add_disturbance,
    disturbance_value,
)
from ubvms_gym.sim.flippers import action_to_flipper_params, allocate_terms, invert_flipper
from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.kernel.integrate import _integrate_block
from ubvms_gym.sim.kernel.intervention import _integrate_block_arm
from ubvms_gym.sim.kernel.layout import (
    C_HORIZON,
    C_MAX_STEPS,
    C_PERTURB,
    C_W_EFFORT,
    C_W_POS,
    C_W_PSI,
    C_W_RATE,
    F_AMP,
    F_BIAS,
    F_COS,
    F_CROT,
    F_D1,
    F_EFFORT,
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
    F_R,
    F_RATE,
    F_SIN,
    F_U,
    F_V,
    F_X,
    F_Y,
    INTERVENTION,
    LANES,
    N_STATE,
    S_OFFSET,
    S_PHASE,
    S_PREV,
    S_STEPS,
    S_T,
)
from ubvms_gym.sim.kernel.streams import rng_normal, rng_uniform
from ubvms_gym.sim.params import FLAPPING
from ubvms_gym.sim.physics import (
    TWO_PI,
    earth_to_body_cs,
    flapping_gain,
    phase_step,
    sincos,
    wrap_angle,
)
from ubvms_gym.sim.spec import FLIPPER

# ----------------------------------------------------------------------------------------------
# Per-row stages. The per-env ones are inlined into ``step_rows`` (see the module docstring).


@inner_njit
def reset_env(i, es, ep, out):
    """Draw env i's episode (target, start pose, plant, disturbance values) from its own stream.

    The track and intervention tasks then draw their reference (``_reset_reference``) and arm
    schedule (``_reset_schedule``) from the same stream, in ``step_rows``. Called once per episode, where its arguments' refcounts (see the module docstring) cost nothing.
    """
    state, target, plant, cmd, dval, dstate, rng = es.state, es.target, es.plant, es.cmd, es.dval, es.dstate, es.rng
    lo, hi, base, codes, dlo, dhi = ep.pose_lo, ep.pose_hi, ep.plant_base, ep.codes, ep.dlo, ep.dhi
    for j in range(3):
        target[i, j] = lo[1, j] + (hi[1, j] - lo[1, j]) * rng_uniform(rng, i)
    for j in range(3):
        state[i, j] = lo[0, j] + (hi[0, j] - lo[0, j]) * rng_uniform(rng, i)
    state[i, 2] = wrap_angle(state[i, 2])
    for j in range(3, N_STATE):
        state[i, j] = 0.0
    p = ep.cfg[C_PERTURB]
    for j in range(base.shape[0]):
        factor = 1.0 + p * (2.0 * rng_uniform(rng, i) - 1.0) if j < 6 else 1.0
        plant[i, j] = base[j] * factor
    for k in range(codes.shape[0]):
        for s in range(4):
            u = rng_uniform(rng, i)
            # A fixed value is taken as is: lo + (hi - lo) u would turn an infinite one into NaN.
            dval[i, k, s] = dlo[k, s] if dlo[k, s] == dhi[k, s] else dlo[k, s] + (dhi[k, s] - dlo[k, s]) * u
        dval[i, k, 4] = math.cos(dval[i, k, 3])
        dval[i, k, 5] = math.sin(dval[i, k, 3])
        typ = codes[k, 2]
        # Drawn only when p < 1, so tasks without optional disturbances keep their streams.
        es.dactive[i, k] = ep.dprob[k] >= 1.0 or rng_uniform(rng, i) < ep.dprob[k]
        if not es.dactive[i, k]:  # absent this episode: its scale slots are zero, its value too
            dval[i, k, 0] = 0.0
            if typ == GAUSS_MARKOV:
                dval[i, k, 1] = 0.0
        if typ == GAUSS_MARKOV:
            dstate[i, k] = dval[i, k, 0] + dval[i, k, 1] * rng_normal(rng, i)
        elif typ == WHITE_NOISE:
            dstate[i, k] = dval[i, k, 0] * rng_normal(rng, i)
        else:
            dstate[i, k] = 0.0
    for j in range(16):
        cmd[i, j] = 0.0
    info_tau, info_f, info_p = out.info_tau, out.info_f, out.info_p
    for j in range(3):
        info_tau[i, j] = 0.0
    for j in range(4):
        info_f[i, j] = 0.0
        info_p[i, j] = 0.0


@inner_njit
def flipper_commands(b0, b1, skip, actions, mode, model, fp, cap, b_pinv, cmd):
    """Actions of envs b0..b1-1 (not ``skip``) to their physical flipper parameters ``cmd`` (SPEC 4).

    ``FLIPPER`` mode scales the 16 values; ``WRENCH`` mode scales the 3 to the capacity ``cap``,
    allocates ``F = B^+ tau`` (scaled as a whole to f_max) and inverts the thrust model per flipper.
    """
    if mode == FLIPPER:
        action_to_flipper_params(actions, b0, b1, skip, fp, cmd)
        return
    for i in range(b0, b1):
        if skip[i]:
            continue
        tu = min(max(actions[i, 0], -1.0), 1.0) * cap[0]
        tv = min(max(actions[i, 1], -1.0), 1.0) * cap[1]
        tr = min(max(actions[i, 2], -1.0), 1.0) * cap[2]
        forces = allocate_terms(tu, tv, tr, b_pinv, fp[3])
        for j in range(4):
            amp, freq, phase, bias = invert_flipper(model, forces[j], j, fp)
            cmd[i, 4 * j], cmd[i, 4 * j + 1], cmd[i, 4 * j + 2], cmd[i, 4 * j + 3] = amp, freq, phase, bias


@inner_njit
def advance_processes(b0, b1, skip, dt, codes, dval, dstate, rng, gm_memo):
    """Advance the stochastic disturbances ``dstate`` of envs b0..b1-1 (not ``skip``) by one step.

    Held over the step. Gauss-Markov: the exact discretisation ``x' = mean + (x - mean) a +
    sigma sqrt(1 - a^2) w`` with ``a = exp(-dt / tau)``, memoised per correlation time in
    ``gm_memo`` (tau, a, sqrt(1 - a^2)), which all envs usually share; white noise: a fresh draw.
    """
    for i in range(b0, b1):
        if skip[i]:
            continue
        for k in range(codes.shape[0]):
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
                noise = dval[i, k, 1] * gm_memo[k, 2] * rng_normal(rng, i)
                dstate[i, k] = mean + (dstate[i, k] - mean) * a + noise
            elif typ == WHITE_NOISE:
                dstate[i, k] = dval[i, k, 0] * rng_normal(rng, i)


@inner_njit(error_model="numpy")  # numpy: no zero-division branch in the lane loops
def load_lanes(b0, b1, skip, model, dt, state, plant, cmd, fp, lane):
    """Envs b0..b1-1 (not ``skip``) into lanes 0..m-1 of the block: pose, velocity, plant, flipper
    parameters, start phases. Returns m.

    The phase stays continuous (``physics.phase_step``): a step starts at the offset the last one
    reached (the first step of an episode at the commanded one), and ``cmd``'s phase becomes the
    offset this step reaches. The rows are copied env by env; the arithmetic (the phase steps and
    the plant's reciprocals, 15 divisions an env) runs as lane loops, which LLVM vectorises. Until
    the integration, ``F_SIN`` holds the carrier phases Phi, ``F_COS`` the commanded offsets, then
    those reached, and ``F_CROT`` m6: fields the integration writes before it reads them."""
    L = LANES
    q = 0
    for i in range(b0, b1):
        if skip[i]:
            continue
        for j in range(6):
            lane[j * L + q] = state[i, j]
        lane[F_M1 * L + q] = plant[i, 0]
        lane[F_M2 * L + q] = plant[i, 1]
        lane[F_CROT * L + q] = plant[i, 2]
        for j in range(6):
            lane[(F_D1 + j) * L + q] = plant[i, 3 + j]
        for j in range(4):
            lane[(F_AMP + j) * L + q] = cmd[i, 4 * j]
            lane[(F_FREQ + j) * L + q] = cmd[i, 4 * j + 1]
            lane[(F_BIAS + j) * L + q] = cmd[i, 4 * j + 3]
            lane[(F_COS + j) * L + q] = cmd[i, 4 * j + 2]
            lane[(F_PH0 + j) * L + q] = state[i, S_OFFSET + j] if state[i, S_STEPS] > 0.0 else cmd[i, 4 * j + 2]
            lane[(F_SIN + j) * L + q] = state[i, S_PHASE + j]
        q += 1
    fmax = fp[5]
    for e in range(q):
        lane[F_IM1 * L + e] = 1.0 / lane[F_M1 * L + e]
        lane[F_IM2 * L + e] = 1.0 / lane[F_M2 * L + e]
        lane[F_IM6 * L + e] = 1.0 / lane[F_CROT * L + e]
    for j in range(4):
        for e in range(q):
            prev = lane[(F_PH0 + j) * L + e]
            reached, freq = phase_step(prev, lane[(F_COS + j) * L + e], lane[(F_FREQ + j) * L + e], fmax, dt)
            lane[(F_COS + j) * L + e] = reached
            lane[(F_FREQ + j) * L + e] = freq
            lane[(F_PH0 + j) * L + e] = lane[(F_SIN + j) * L + e] + prev
    q = 0
    for i in range(b0, b1):
        if skip[i]:
            continue
        for j in range(4):
            cmd[i, 4 * j + 2] = lane[(F_COS + j) * L + q]
            if model == FLAPPING:
                amp, freq, bias = lane[(F_AMP + j) * L + q], lane[(F_FREQ + j) * L + q], lane[(F_BIAS + j) * L + q]
                lane[(F_BIAS + j) * L + q] = flapping_gain(amp, freq, bias, fp)
        q += 1
    return q


@inner_njit
def stage_disturbances(b0, b1, skip, nstage, h, state, codes, dval, dstate, tab):
    """Plant disturbances of envs b0..b1-1 (not ``skip``) into ``tab`` (lane q of the q-th such env)
    at the stage times t, t + h/2, t + h, ... (the substeps' own clock, advanced by h per substep)."""
    q = 0
    for i in range(b0, b1):
        if skip[i]:
            continue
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
            for k in range(codes.shape[0]):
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
        q += 1


@njit(cache=True, inline="always")
def integrate(lane, tab, m, kc, c, arow, stages, model, sqrt_alpha):
    """Advance the block's m envs by one control period, in the build's specialisation: ``stages``,
    ``model`` and ``sqrt_alpha`` are the build's constants (``Build``), so only the integrator that
    the build runs is compiled; the intervention task's moves the arm too (``arow`` its row)."""
    if m > 0:
        if stages == INTERVENTION:
            _integrate_block_arm(lane, tab, m, kc, c.nsub, c.varying, model, sqrt_alpha, arow)
        else:
            _integrate_block(lane, tab, m, kc, c.nsub, c.varying, model, sqrt_alpha)


@inner_njit
def advance_state(b0, b1, skip, dt, vb, lane, state, cmd, diverged):
    """States of envs b0..b1-1 (not ``skip``) to the step's end from their lanes: phases (the carrier
    at the commanded f, the offsets as reached), pose, velocity, steps and time. A diverged env
    (``_has_diverged``) keeps the pose and velocity it had before the step, so that its observation
    stays finite, and is flagged in ``diverged``."""
    q = 0
    for i in range(b0, b1):
        if skip[i]:
            continue
        for j in range(4):
            ph = state[i, S_PHASE + j] + TWO_PI * cmd[i, 4 * j + 1] * dt
            state[i, S_PHASE + j] = ph - TWO_PI * np.floor(ph / TWO_PI)
            state[i, S_OFFSET + j] = cmd[i, 4 * j + 2]
        x, y, psi = lane[F_X * LANES + q], lane[F_Y * LANES + q], lane[F_PSI * LANES + q]
        u, v, r = lane[F_U * LANES + q], lane[F_V * LANES + q], lane[F_R * LANES + q]
        if _has_diverged(x, y, psi, u, v, r, vb):
            diverged[i] = True
        else:
            state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5] = x, y, psi, u, v, r
        steps = state[i, S_STEPS] + 1.0
        state[i, S_STEPS] = steps
        state[i, S_T] = steps * dt
        q += 1


@inner_njit
def step_wrench(b0, b1, skip, diverged, lane, b, cap, state, info_f, info_tau, info_p):
    """Step-mean flipper thrusts and powers (from the lanes) and wrench ``tau = B F`` of envs b0..b1-1
    (not ``skip``) into the info, zero for a diverged env; otherwise the normalised wrench ``tau / cap``
    becomes the state's previous one, and the lane's F_EFFORT and F_RATE the reward's effort
    ``|tau_n|^2`` and rate ``|tau_n - tau_n,prev|^2``.
    """
    q = -1
    for i in range(b0, b1):
        if skip[i]:
            continue
        q += 1
        if diverged[i]:
            info_tau[i, 0], info_tau[i, 1], info_tau[i, 2] = 0.0, 0.0, 0.0
            info_f[i, 0], info_f[i, 1], info_f[i, 2], info_f[i, 3] = 0.0, 0.0, 0.0, 0.0
            info_p[i, 0], info_p[i, 1], info_p[i, 2], info_p[i, 3] = 0.0, 0.0, 0.0, 0.0
            continue
        cost_rate = 0.0
        cost_effort = 0.0
        for j in range(3):
            tj = 0.0
            for p in range(4):
                tj += b[j, p] * lane[(F_FMEAN + p) * LANES + q]
            info_tau[i, j] = tj
            tn = tj / cap[j]
            dn = tn - state[i, S_PREV + j]
            cost_effort += tn * tn
            cost_rate += dn * dn
            state[i, S_PREV + j] = tn
        for j in range(4):
            info_f[i, j] = lane[(F_FMEAN + j) * LANES + q]
            info_p[i, j] = lane[(F_POWER + j) * LANES + q]
        lane[F_EFFORT * LANES + q] = cost_effort
        lane[F_RATE * LANES + q] = cost_rate


@inner_njit
def _has_diverged(x, y, psi, u, v, r, vb):
    """A pose or velocity that is not finite, or a velocity beyond the bound ``vb``."""
    finite = math.isfinite(x) and math.isfinite(y) and math.isfinite(psi)
    finite = finite and math.isfinite(u) and math.isfinite(v) and math.isfinite(r)
    return not finite or abs(u) > vb or abs(v) > vb or abs(r) > vb


@inner_njit
def reward_and_termination(b0, b1, skip, c, cfg, lane, state, target, diverged, term, trunc, rew):
    """Reward, termination and truncation of envs b0..b1-1 (not ``skip``), after ``step_wrench``.

    Reward ``-(w_pos min(|e|^2, bound^2) + w_psi e_psi^2 + w_effort effort + w_rate rate) dt``
    (the env docs define it); leaving the position bound ends the episode, priced at ``cmax`` per
    step left of the horizon. A diverged env ends too, priced at ``cmax`` for this step as well.
    Wraps the new heading.
    """
    q = -1
    for i in range(b0, b1):
        if skip[i]:
            continue
        q += 1
        steps = state[i, S_STEPS]
        remaining = max(cfg[C_HORIZON] - steps, 0.0)
        if diverged[i]:
            term[i] = True
            rew[i] = -c.cmax * c.dt * (remaining + 1.0)
        else:
            state[i, 2] = wrap_angle(state[i, 2])
            ex = target[i, 0] - state[i, 0]
            ey = target[i, 1] - state[i, 1]
            e_psi = wrap_angle(target[i, 2] - state[i, 2])
            e2 = ex * ex + ey * ey
            cost = cfg[C_W_POS] * min(e2, c.bound2) + cfg[C_W_PSI] * e_psi * e_psi
            cost += cfg[C_W_EFFORT] * lane[F_EFFORT * LANES + q] + cfg[C_W_RATE] * lane[F_RATE * LANES + q]
            rew[i] = -cost * c.dt
            if e2 > c.bound2:
                term[i] = True
                rew[i] -= c.cmax * c.dt * remaining
        trunc[i] = not term[i] and steps >= cfg[C_MAX_STEPS]


@inner_njit
def _add_sensor(ax, val, m0, m1, m2, m3, m4, m5):
    """Add a sensor error ``val`` to measured component ``ax`` (x, y, psi, u, v, r = 0-5)."""
    if ax == 0:
        m0 += val
    elif ax == 1:
        m1 += val
    elif ax == 2:
        m2 += val
    elif ax == 3:
        m3 += val
    elif ax == 4:
        m4 += val
    else:
        m5 += val
    return m0, m1, m2, m3, m4, m5


@inner_njit
def observe(b0, b1, state, target, codes, dval, dstate, obs, rcodes, rg):
    """Observations of envs b0..b1-1 (``OBS_NAMES`` of the env): measured pose and velocity, with
    the sensor disturbances at the current time, the target, the target error in the body frame
    (``J(psi)^T`` of the earth-frame error) and its heading error, the previous normalised wrench.
    Track task (``rcodes[0] >= 0``): the measured pose and its heading's cosine and sine also go to
    the scratch ``rg`` (free by now), for ``observe_look_ahead``.
    """
    for i in range(b0, b1):
        t = state[i, S_T]
        m0, m1, m2, m3, m4, m5 = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5]
        for k in range(codes.shape[0]):
            if codes[k, 0] == OBSERVATION:
                val = disturbance_value(t, codes[k, 2], dval[i, k, 0], dval[i, k, 1], dval[i, k, 2], dstate[i, k])
                m0, m1, m2, m3, m4, m5 = _add_sensor(codes[k, 1], val, m0, m1, m2, m3, m4, m5)
        psi = wrap_angle(m2)
        s, c = sincos(psi)
        bx, by, _ = earth_to_body_cs(c, s, target[i, 0] - m0, target[i, 1] - m1, 0.0)
        obs[i, 0] = m0
        obs[i, 1] = m1
        obs[i, 2] = psi
        obs[i, 3] = m3
        obs[i, 4] = m4
        obs[i, 5] = m5
        for j in range(3):
            obs[i, 6 + j] = target[i, j]
        obs[i, 9] = bx
        obs[i, 10] = by
        obs[i, 11] = wrap_angle(target[i, 2] - psi)
        for j in range(3):
            obs[i, 12 + j] = state[i, S_PREV + j]
        if rcodes[0] >= 0:  # the measured pose, for _look_ahead_lanes
            e = i - b0
            rg[e], rg[LANES + e], rg[2 * LANES + e], rg[3 * LANES + e], rg[4 * LANES + e] = m0, m1, psi, c, s


@inner_njit
def observe_phase(b0, b1, state, obs):
    """The last 8 observation columns of envs b0..b1-1 (``observe_phase``): ``sin``, ``cos`` of each
    flipper's phase ``Phi_j + phi_j`` (the carrier ``S_PHASE`` plus the offset reached ``S_OFFSET``,
    rad) at columns ``2 j``, ``2 j + 1`` of the block, flippers FR, FL, RL, RR. After a reset both
    are 0 (the first step starts at the commanded offset), so the columns read (0, 1)."""
    col = obs.shape[1] - 8
    for i in range(b0, b1):
        for j in range(4):
            ph = state[i, S_PHASE + j] + state[i, S_OFFSET + j]
            obs[i, col + 2 * j] = math.sin(ph)
            obs[i, col + 2 * j + 1] = math.cos(ph)


@inner_njit
def write_info(b0, b1, state, target, codes, dval, dstate, info_err, info_d):
    """Info of envs b0..b1-1: the true earth-frame pose error and the kinematic disturbance now."""
    for i in range(b0, b1):
        info_err[i, 0] = target[i, 0] - state[i, 0]
        info_err[i, 1] = target[i, 1] - state[i, 1]
        info_err[i, 2] = wrap_angle(target[i, 2] - state[i, 2])
        # The sum of stage_disturbances once more: a helper taking the arrays would cost refcounts per env.
        t = state[i, S_T]
        kx, ky, kp, mu, mv, mr = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for k in range(codes.shape[0]):
            ch = codes[k, 0]
            if ch != OBSERVATION:
                val = disturbance_value(t, codes[k, 2], dval[i, k, 0], dval[i, k, 1], dval[i, k, 2], dstate[i, k])
                kx, ky, kp, mu, mv, mr = add_disturbance(ch, codes[k, 1], val, dval[i, k, 4], dval[i, k, 5], kx, ky, kp, mu, mv, mr)  # fmt: skip
        info_d[i, 0] = kx
        info_d[i, 1] = ky
        info_d[i, 2] = kp
