"""The step: the action check, the step's constants and ``step_rows``, which runs the stages over a
batch's rows in blocks of ``LANES`` envs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ubvms_gym.sim.disturbances import (
    IMPULSE,
    OBSERVATION,
    SINUSOID,
    STEP,
)
from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.kernel.integrate import flipper_power, integration_constants
from ubvms_gym.sim.kernel.intervention import _reset_schedule, load_arm_lanes, observe_arm
from ubvms_gym.sim.kernel.layout import (
    BAD_ACTION,
    C_DT,
    C_MODE,
    C_MODEL,
    C_NSUB,
    C_OBS_PHASE,
    C_POS_BOUND,
    C_VEL_BOUND,
    C_W_EFFORT,
    C_W_POS,
    C_W_PSI,
    C_W_RATE,
    INTERVENTION,
    LANES,
    N_FIELDS,
    N_FIELDS_ARM,
    OK,
    TRACK,
    StepConstants,
)
from ubvms_gym.sim.kernel.stages import (
    advance_processes,
    advance_state,
    flipper_commands,
    integrate,
    load_lanes,
    observe,
    observe_phase,
    reset_env,
    reward_and_termination,
    stage_disturbances,
    step_wrench,
    write_info,
)
from ubvms_gym.sim.kernel.track import R_ROW, _reset_reference, observe_look_ahead, reference_lanes, reference_targets

# ----------------------------------------------------------------------------------------------
# The step.


@inner_njit(nogil=True)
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


@njit(cache=True, inline="always")
def step_constants(cfg, codes):
    """The call's ``StepConstants`` from ``cfg`` and the disturbance codes (nd, 3)."""
    dt = cfg[C_DT]
    nsub = int(cfg[C_NSUB])
    bound2 = cfg[C_POS_BOUND] * cfg[C_POS_BOUND]
    cmax = cfg[C_W_POS] * bound2 + cfg[C_W_PSI] * math.pi * math.pi + 3.0 * cfg[C_W_EFFORT] + 12.0 * cfg[C_W_RATE]
    # Disturbances that change within a control step are evaluated at every RK4 stage time.
    varying = False
    for k in range(codes.shape[0]):
        typ = codes[k, 2]
        if codes[k, 0] != OBSERVATION and (typ == STEP or typ == SINUSOID or typ == IMPULSE):
            varying = True
    nstage = 2 * nsub + 1 if varying else 1
    mode, model = int(cfg[C_MODE]), int(cfg[C_MODEL])
    return StepConstants(dt, nsub, dt / nsub, mode, model, varying, nstage, bound2, cmax, cfg[C_VEL_BOUND])


# Inlined into the builds: for the single env (a batch of one) the call itself costs 0.4 us.
@njit(cache=True, nogil=True, inline="always")
def step_rows(lo, hi, check, actions, reset_mask, es, ep, out, stages, model, sqrt_alpha):
    """Step (or reset, per ``reset_mask``) envs lo..hi-1 of ``es`` (EnvState), leaving the others untouched.

    ``ep`` the EnvParams, ``out`` the StepOutput. ``check``: first ``check_actions`` on these rows
    (and step nothing if one is bad). ``stages``, ``model``, ``sqrt_alpha``: the build's constants
    (``Build``); the branches they decide are removed before typing, so a build compiles only its
    stage set (``Build.stages``) and its thrust model's integrator. Per block of LANES envs, each stage runs over
    the block's rows (a reset row is drawn anew and skipped by the stepping stages). Compiled and
    GIL-free. Returns False if ``check`` found a bad action (nothing stepped), else True.
    """
    # Fields are taken out once: each read of a field, and each array a call takes, costs an
    # atomic refcount pair, so the stages run over blocks and the per-env loops are inside them.
    state, target, cmd, plant, dval, dstate, rng = es.state, es.target, es.cmd, es.plant, es.dval, es.dstate, es.rng
    cfg, fp, b, b_pinv, cap, codes = ep.cfg, ep.fp, ep.b, ep.b_pinv, ep.cap, ep.codes
    ref, rcodes, look = es.ref, ep.rcodes, ep.look
    sched, arow = es.arm, ep.arow
    arm = stages == INTERVENTION
    track = stages == TRACK
    phase_obs = cfg[C_OBS_PHASE] != 0.0  # the observation ends with the flippers' phase (observe_phase)
    term, trunc, diverged, rew = out.term, out.trunc, out.diverged, out.rew
    if check and not check_actions(lo, hi, actions, reset_mask, out.status):
        return False
    c = step_constants(cfg, codes)
    kc = integration_constants(fp, b, c)
    # Thread-local scratch (every field of a used lane is written before it is read).
    lane = np.empty((N_FIELDS_ARM if arm else N_FIELDS) * LANES)
    tab = np.empty(c.nstage * 6 * LANES)
    rl = np.empty((9 * (look.shape[0] + 1) if track else 1) * LANES)
    rg = np.empty((R_ROW if track else 1) * LANES)
    gm_memo = np.full((codes.shape[0], 3), np.nan)
    for b0 in range(lo, hi, LANES):
        b1 = min(b0 + LANES, hi)
        for i in range(b0, b1):
            term[i], trunc[i], diverged[i], rew[i] = False, False, False, 0.0
            if reset_mask[i]:
                reset_env(i, es, ep, out)
                if track:
                    _reset_reference(i, state, target, ref, rng, rcodes, ep.rlo, ep.rhi)
                if arm:
                    _reset_schedule(i, sched, rng, ep.acodes, ep.alo, ep.ahi)
        flipper_commands(b0, b1, reset_mask, actions, c.mode, c.model, fp, cap, b_pinv, cmd)
        advance_processes(b0, b1, reset_mask, c.dt, codes, dval, dstate, rng, gm_memo)
        m = load_lanes(b0, b1, reset_mask, c.model, c.dt, state, plant, cmd, fp, lane)
        if arm:
            load_arm_lanes(b0, b1, reset_mask, state, plant, sched, arow, lane)
        stage_disturbances(b0, b1, reset_mask, c.nstage, c.h, state, codes, dval, dstate, tab)
        integrate(lane, tab, m, kc, c, arow, stages, model, sqrt_alpha)
        flipper_power(lane, m, c.dt, fp[10])
        advance_state(b0, b1, reset_mask, c.dt, c.vb, lane, state, cmd, diverged)
        if track:
            reference_lanes(b0, b1, rcodes, ref, state, look, rg, rl)
            reference_targets(b0, b1, rl, target, out.obs)
        step_wrench(b0, b1, reset_mask, diverged, lane, b, cap, state, out.info_f, out.info_tau, out.info_p)
        reward_and_termination(b0, b1, reset_mask, c, cfg, lane, state, target, diverged, term, trunc, rew)
        observe(b0, b1, state, target, codes, dval, dstate, out.obs, rcodes, rg)
        if track:
            observe_look_ahead(b0, b1, out.obs, rl, look, rg)
        write_info(b0, b1, state, target, codes, dval, dstate, out.info_err, out.info_d)
        if arm:
            observe_arm(b0, b1, reset_mask, diverged, lane, state, sched, arow, out.obs, out.info_arm, out.info_com)
        if phase_obs:
            observe_phase(b0, b1, state, out.obs)
    return True
