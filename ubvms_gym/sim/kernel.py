"""The batched step kernel: flippers, disturbances and plant for n vehicles in one compiled call.

One step serves the single env (a batch of one, serial build) and the vector env (any batch,
threaded build): actions to flipper parameters, flapping resolved by fixed-step RK4 substeps,
disturbance processes, observation, reward, termination and per-env reset, with no Python loop over
envs. All random numbers come from a per-env splitmix64 stream (``rng``), so a sub-env of the vector
env and a single env seeded alike produce the same trajectory. The physics it integrates is
``ubvms_gym.sim.physics``; ``ubvms_gym.sim.reference`` states the same step in plain NumPy.

Data, as gymnax separates EnvState from EnvParams (n envs, nd disturbances):
    ``EnvState``   what a step advances: ``state`` (n, 19) float64 = x, y, psi, u, v, r,
                   Phi_1..4 (flapping carrier phase, rad), t (s), previous normalised wrench (3),
                   steps taken, phi_1..4 (phase offsets reached, rad; columns ``S_*``); ``target``
                   (n, 3) pose x_d, y_d, psi_d; ``cmd`` (n, 16) physical flipper parameters of the
                   last step, (A, f, phi, theta) x 4, phi the offset reached; ``plant``
                   (n, 9) this episode's plant; ``dval`` (n, nd, 6) drawn disturbance slots;
                   ``dstate`` (n, nd) process values; ``rng`` (n,) uint64 streams; ``dactive``
                   (n, nd) bool, which disturbances exist this episode; ``ref`` (n, N_REF_SLOTS)
                   the episode's reference trajectory (track task; ``ubvms_gym.sim.paths``); ``arm``
                   (n, row) the arm's schedule (intervention task; ``ubvms_gym.sim.manipulation``).
    ``EnvParams``  the task, read only: ``cfg`` (N_CFG,) (indices ``C_*``), flipper constants,
                   allocation ``b`` (3, 4) and ``b_pinv`` (4, 3), wrench capacity, pose draw bounds,
                   nominal plant, disturbance codes, draw bounds and activation probabilities; the
                   reference's codes (kind -1 for the station task), draw bounds and look-ahead times;
                   the arm schedule's codes (reaches, -1 for the other tasks), draw bounds and arm row.
    ``StepOutput`` what a step reports: observation (n, 15) float32 (track: (n, obs_dim)), reward, terminated,
                   truncated, diverged, info arrays and the per-env ``status``; intervention:
                   the step-mean arm wrench and the system's centre of mass.
The entry points take the three as plain tuples in field order (``tuple(env_state)``): numba's
dispatcher types a plain tuple in C but a NamedTuple in Python, 2 us more per call (a fifth of a
single-env step). Inside, they are NamedTuples again, and ``step_rows`` reads their fields by name.

Stages, one small compiled function each, run by ``step_rows`` over a block of ``LANES`` envs:
``reset_env`` (per reset row), ``flipper_commands`` (action to flipper parameters),
``advance_processes`` (the stochastic disturbances), ``load_lanes`` and ``stage_disturbances`` (the
block's scratch), ``integrate`` (RK4 over the block), ``flipper_power`` (the step-mean flapping
power), ``advance_state``, ``reference_lanes`` (track task: the reference at the step's end and
its look-ahead times), ``reference_targets`` (the target is the reference's pose),
``step_wrench``, ``reward_and_termination``, ``observe``, ``write_info``; the intervention task
adds ``load_arm_lanes`` (the payload grasp and the reaches a step can see) and ``observe_arm``, and
integrates in ``_integrate_block_arm``.

Builds. ``step_rows`` takes the task and the thrust model as compile-time constants (``Build``):
numba removes the branches they decide before typing, so each build compiles only its own task's
stages and thrust model's integrator, on its first call (``compiled_build``; a station env compiles
neither the arm nor the reference paths). ``step_batch_serial`` and ``step_batch_prange`` route a
call to the build its params call for (``build_of``).

How it is fast. Per block, the preparing stages write each stepped env into a structure-of-arrays
scratch ``lane[field * LANES + env]`` (and the plant disturbances at the RK4 stage times into
``tab``); ``_integrate_block`` then runs the substeps as loops over the block's envs whose bodies
are branch-free scalar physics (``ubvms_gym.sim.physics``), which LLVM vectorises across envs; the
finishing stages read the lanes back. Two rules keep it so. No call inside a per-env loop takes an
array: numba increfs and decrefs every array argument of a call (and every member of a NamedTuple
argument, and every field read of one) with an atomic instruction, and on arrays shared by threads
those cache lines ping-pong between cores (a kernel once spent two thirds of its time there). So
the stages take the arrays they use and loop over the block's rows themselves (a call per block,
not per env), ``step_rows`` reads the structures' fields once, and the per-env loops call scalar
functions and a few small ones LLVM can inline (``rng_normal``, ``flapping_gain``,
``allocate_terms``, ``invert_flipper``; a per-row call of ``action_to_flipper_params`` cost a
third of its stage, which now loops over the rows itself). Three things stop LLVM vectorising a
lane loop, each found by reading the IR (``inspect_llvm``): a libm call (hence ``physics.sincos``),
a division under numba's default error model (its zero-division check is a branch that raises:
such stages compile with ``error_model="numpy"``), and an inlined helper that takes an array (its
refcount pair stays in the loop: lane loops index the scratch themselves). The threaded build
runs ``prange`` over a few slices of the batch; the vector env calls it through
``AdaptiveStepBatch``, which falls back to the serial build while the machine's cores are busy with
other work (OpenMP's spinning threads then make the threaded build several times slower than serial).
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba import get_num_threads, literally, njit, prange
from numba.core import config as numba_config
from numba.core import event as numba_event
from numba.np.ufunc import parallel as numba_parallel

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
from ubvms_gym.sim.flippers import action_to_flipper_params, allocate_terms, invert_flipper
from ubvms_gym.sim.jit import inner_njit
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
from ubvms_gym.sim.params import THRUST_MODELS
from ubvms_gym.sim.paths import (
    CIRCLE,
    LEMNISCATE,
    LINE,
    N_UNIFORMS,
    WAYPOINTS,
    draw_reference,
    reference_at,
    reference_terms_cs,
)
from ubvms_gym.sim.paths import H_PSI as REF_PSI
from ubvms_gym.sim.paths import N_HEADER as REF_HEADER
from ubvms_gym.sim.physics import (
    TWO_PI,
    body_accel_terms,
    body_to_earth_cs,
    earth_to_body_cs,
    flapping_gain,
    flapping_power_terms,
    phase_step,
    sincos,
    thrust_fal_terms,
    thrust_flapping_gain,
    wrap_angle,
)
from ubvms_gym.sim.spec import TASKS

# state columns
S_ETA, S_NU, S_PHASE, S_T, S_PREV, S_STEPS, S_OFFSET = 0, 3, 6, 10, 11, 14, 15
N_STATE = 19
OBS_DIM = 15  # the station task's; the track task's is ``TaskConfig.obs_dim``
# Track observation columns: reference rate (3) and acceleration (3), earth frame; 3 per look-ahead.
O_RATE, O_ACC, O_LOOK = 15, 18, 21
# Intervention observation columns: q1-q3, q1'-q3' and the reach target q1-q3 (rad, rad/s, rad).
O_ARM = 15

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
F_FREQ = 34  # 4: the step's effective frequency f_eff (Hz, physics.phase_step)
F_FMEAN = 38  # 4: step-mean thrust accumulators (N)
F_TU, F_TV, F_TR = 42, 43, 44  # wrench (flippers + matched) at the current substep start
F_M1, F_M2, F_IM1, F_IM2, F_IM6 = 45, 46, 47, 48, 49  # m1, m2 and 1/m1, 1/m2, 1/m6
F_D1, F_D2, F_D6, F_Q1, F_Q2, F_Q6 = 50, 51, 52, 53, 54, 55  # linear and quadratic damping
F_EFFORT, F_RATE = 56, 57  # the reward's effort |tau_n|^2 and rate |tau_n - tau_n,prev|^2
F_POWER = 58  # 4: step-mean flapping power of each flipper (W)
F_SIN0 = 62  # 4: sin(Phi + phi) at the step start (F_SIN holds it at the end after the integration)
N_FIELDS = 66
# The intervention task's further fields (``load_arm_lanes``): the step's start time, the 13 scalars
# of the reaches it can see (``manipulation.reach_lanes``), m6, the held payload's inertia and drag
# factor, and the step-mean arm wrench accumulators (3).
F_AT, F_AQ, F_AM6, F_APM, F_AKDP, F_AW = 66, 67, 80, 81, 82, 83
# ``_integrate_block_arm``'s scratch: the last RK4 stage's rates (6), the stages' weighted sums of
# the rates (6) and of the arm wrench (3), slots for a substep's 3 stage times of the flipper wrench
# (3 each), the current stage's state (psi, u, v, r), flipper wrench (3) and arm wrench (3), and the
# joint terms at the current stage time (``N_JT``: ``arm.arm_joint_terms`` with ``dM`` in its first 6
# slots, then the inverse of ``M0 + dM``, 6).
F_AK, F_AACC, F_AWACC, F_AFT, F_AS, F_ACW, F_AWA, F_AJT = 86, 92, 98, 101, 110, 114, 117, 120
N_JT = N_JOINT + 6
N_FIELDS_ARM = F_AJT + N_JT
# Stage table ``tab[(stage * 6 + c) * LANES + env]``: kinematic d (c = 0-2) and matched wrench (3-5)
# at the 2 n_sub + 1 RK4 stage times (stage 0 only when no disturbance varies within a step).
# Constants ``kc``: substep, thrust-model constants, weight of an end point, B row by row.
K_H, K_KF, K_ALPHA, K_DELTA, K_FMAX, K_SLOPE, K_LIM, K_WEND, K_B = 0, 1, 2, 3, 4, 5, 6, 7, 8
N_K = 20

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


class EnvState(NamedTuple):
    """Per-env arrays a step reads and advances (n envs, nd disturbances); see the module docstring."""

    state: np.ndarray  # (n, N_STATE) float64, columns S_*
    target: np.ndarray  # (n, 3) float64: x_d (m), y_d (m), psi_d (rad)
    cmd: np.ndarray  # (n, 16) float64: (A rad, f Hz, phi rad, theta rad) per flipper
    plant: np.ndarray  # (n, 9) float64: this episode's PlantParams.as_array()
    dval: np.ndarray  # (n, nd, N_SLOTS) float64: the drawn slots of each disturbance
    dstate: np.ndarray  # (n, nd) float64: Gauss-Markov / white-noise process values
    rng: np.ndarray  # (n,) uint64: splitmix64 stream states
    dactive: np.ndarray  # (n, nd) bool: whether each disturbance exists this episode (its ``p`` draw)
    ref: np.ndarray  # (n, N_REF_SLOTS) float64: the episode's reference row (track task; unused otherwise)
    arm: np.ndarray  # (n, manipulation.row_size) float64: the arm's schedule (intervention task; else unused)


class EnvParams(NamedTuple):
    """The task's constants, read only by the kernel."""

    cfg: np.ndarray  # (N_CFG,) float64, indices C_*
    fp: np.ndarray  # FlipperParams.as_array()
    b: np.ndarray  # (3, 4) allocation matrix, tau = B F
    b_pinv: np.ndarray  # (4, 3) its pseudo-inverse
    cap: np.ndarray  # (3,) wrench capacity, N, N, N m
    pose_lo: np.ndarray  # (2, 3): initial pose (row 0) and target (row 1) draw bounds, low
    pose_hi: np.ndarray  # (2, 3): the same, high
    plant_base: np.ndarray  # (9,) nominal plant before the per-episode perturbation
    codes: np.ndarray  # (nd, 3) int64: channel, axis, type of each disturbance
    dlo: np.ndarray  # (nd, N_SLOTS) float64: draw bounds of the slots, low
    dhi: np.ndarray  # (nd, N_SLOTS) float64: high
    dprob: np.ndarray  # (nd,) float64: activation probability ``p`` of each disturbance per episode
    rcodes: np.ndarray  # (3,) int64: reference kind (-1: station task, no reference), heading mode, count
    rlo: np.ndarray  # (paths.N_FIELDS,) float64: reference draw bounds, low
    rhi: np.ndarray  # (paths.N_FIELDS,) float64: high
    look: np.ndarray  # (nl,) float64: look-ahead times of the track observation, s
    acodes: np.ndarray  # (2,) int64: reaches per episode (-1: no arm, the other tasks), payload drawn 0/1
    alo: np.ndarray  # (manipulation.N_DRAW,) float64: the schedule's draw bounds, low
    ahi: np.ndarray  # (manipulation.N_DRAW,) float64: high
    arow: np.ndarray  # (arm.N_ARM,) float64: the arm's ArmParams.as_array row, without a payload


class StepOutput(NamedTuple):
    """What a step reports per env (the env's observation, reward, flags and info)."""

    obs: np.ndarray  # (n, obs_dim) float32: OBS_DIM (station) or 21 + 3 nl (track)
    rew: np.ndarray  # (n,) float64
    term: np.ndarray  # (n,) bool
    trunc: np.ndarray  # (n,) bool
    diverged: np.ndarray  # (n,) bool: the state left the finite / velocity-bounded region
    info_err: np.ndarray  # (n, 3): true earth-frame pose error, m, m, rad
    info_d: np.ndarray  # (n, 3): kinematic disturbance at the step's end time, earth frame
    info_tau: np.ndarray  # (n, 3): the step-mean wrench of the flippers, N, N, N m
    info_f: np.ndarray  # (n, 4): the step-mean thrust of each flipper, N
    info_p: np.ndarray  # (n, 4): the step-mean flapping power of each flipper, W
    status: np.ndarray  # (n,) int64: OK or BAD_ACTION
    info_arm: np.ndarray  # (n, 3): intervention: the step-mean arm wrench on the vehicle, body, N, N, N m
    info_com: np.ndarray  # (n, 2): intervention: the system's centre of mass at the step's end, earth, m


class StepConstants(NamedTuple):
    """Scalars of one kernel call, derived from ``cfg`` and the disturbance codes."""

    dt: float  # control period, s
    nsub: int  # RK4 substeps per control period
    h: float  # substep, s
    mode: int  # action mode: 0 flipper, 1 wrench
    model: int  # thrust model: 0 fal, 1 flapping
    varying: bool  # a plant disturbance changes within a step: evaluate it at every RK4 stage
    nstage: int  # stage times per step in the disturbance table
    bound2: float  # squared position bound, m^2
    cmax: float  # the largest cost rate (the price of a step after an early end)
    vb: float  # velocity bound


# ----------------------------------------------------------------------------------------------
# Random streams.


@inner_njit
def rng_uniform(rng, i):
    """Next uniform in [0, 1) of stream i (splitmix64, 53-bit mantissa)."""
    z = rng[i] + _GOLDEN
    rng[i] = z
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return float(z >> _S11) * (1.0 / 9007199254740992.0)


@inner_njit
def rng_normal(rng, i):
    """Next standard normal of stream i (Box-Muller, one draw per call)."""
    u1 = 1.0 - rng_uniform(rng, i)  # in (0, 1]
    u2 = rng_uniform(rng, i)
    _, c = sincos(TWO_PI * u2)
    return math.sqrt(-2.0 * math.log(u1)) * c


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
def _reset_reference(i, state, target, ref, rng, rcodes, rlo, rhi):
    """Track task: draw env i's reference (``N_UNIFORMS`` uniforms, after every other draw of the
    reset, so the station task's streams are unchanged), start the pose at the drawn offset from the
    reference's pose at t = 0, and set the target to that pose."""
    u = np.empty(N_UNIFORMS)
    for j in range(N_UNIFORMS):
        u[j] = rng_uniform(rng, i)
    draw_reference(rcodes[0], rcodes[2], rlo, rhi, u, ref, i)
    x, y, psi, _, _, _, _, _, _ = reference_at(rcodes[0], rcodes[1], ref, i, 0.0)
    state[i, 0] += x
    state[i, 1] += y
    state[i, 2] = wrap_angle(state[i, 2] + psi)
    target[i, 0], target[i, 1], target[i, 2] = x, y, wrap_angle(psi)


@inner_njit
def _reset_schedule(i, arm, rng, acodes, alo, ahi):
    """Intervention task: draw env i's arm schedule (``manipulation.n_uniforms`` uniforms, after every
    other draw of the reset, so the station task's streams are unchanged)."""
    u = np.empty(n_uniforms(acodes))
    for j in range(u.shape[0]):
        u[j] = rng_uniform(rng, i)
    draw_schedule(acodes, alo, ahi, u, arm, i)


@inner_njit
def flipper_commands(b0, b1, skip, actions, mode, model, fp, cap, b_pinv, cmd):
    """Actions of envs b0..b1-1 (not ``skip``) to their physical flipper parameters ``cmd`` (SPEC 4).

    Flipper mode (0) scales the 16 values; wrench mode (1) scales the 3 to the capacity ``cap``,
    allocates ``F = B^+ tau`` (scaled as a whole to f_max) and inverts the thrust model per flipper.
    """
    if mode == 0:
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
            if model != 0:
                amp, freq, bias = lane[(F_AMP + j) * L + q], lane[(F_FREQ + j) * L + q], lane[(F_BIAS + j) * L + q]
                lane[(F_BIAS + j) * L + q] = flapping_gain(amp, freq, bias, fp)
        q += 1
    return q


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


# ----------------------------------------------------------------------------------------------
# The integration: scalar pieces of the lane loops (the thrust models and the plant of
# ``physics``, with the step's constants hoisted) and the vectorised block.


@inner_njit
def _force(model, amp, bias, s, c, kf, alpha, delta, fmax, slope, lim):
    """Instantaneous thrust of one flipper, N, at (s, c) = sin, cos of Phi + phi (SPEC section 4).

    ``model`` 0: ``fal`` at the flipping angle ``sigma = A sin(Phi + phi) + theta`` (seed eq. 5);
    1: ``flapping``, where ``bias`` holds the step's factor ``physics.flapping_gain``.
    """
    if model == 0:
        return thrust_fal_terms(amp * s + bias, kf, alpha, delta, fmax, slope)
    return thrust_flapping_gain(bias, c, lim)


@inner_njit
def _advance(s, c, cd, sd):
    """A flipper's (sin, cos) of its phase advanced by half a substep (angle addition)."""
    return s * cd + c * sd, c * cd - s * sd


@inner_njit
def _deriv(psi, u, v, r, tu, tv, tr, kx, ky, kp, m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6):
    """``eta' = J(psi) nu + d`` and ``nu' = M^-1(tau - C nu - D nu)`` (seed eq. 3-4, SPEC section 2)."""
    s, c = sincos(psi)
    ex, ey, er = body_to_earth_cs(c, s, u, v, r)
    du, dv, dr = body_accel_terms(u, v, r, tu, tv, tr, m1, m2, im1, im2, im6, d1, d2, d6, q1, q2, q6)
    return ex + kx, ey + ky, er + kp, du, dv, dr


@inner_njit
def _integrate_block(lane, tab, m, kc, nsub, varying, model, sqrt_alpha):
    # long: the hot loop of the kernel. Each lane loop must stay one loop body over the block's envs
    # with every quantity in registers, so that LLVM vectorises it; split into functions over the
    # lanes, each would reload and store the block's state through ``lane`` once more per substep.
    """Advance the block's m envs by one control period: ``nsub`` RK4 substeps, flapping resolved.

    In: ``lane`` fields pose, velocity, plant, flipper parameters and start phases; ``tab`` the
    plant disturbances per stage (stage 0 only unless ``varying``). Out: pose, velocity, the final
    phase (sin, cos), the start phase's sine (``F_SIN0``) and the step-mean thrusts (Simpson weights over
    the substeps).
    ``model`` (0 fal, 1 flapping) and ``sqrt_alpha`` (1: fal's alpha is 0.5) are compile-time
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


@njit(cache=True, inline="always")
def integrate(lane, tab, m, kc, c, arow, task, model, sqrt_alpha):
    """Advance the block's m envs by one control period, in the build's specialisation: ``task``,
    ``model`` and ``sqrt_alpha`` are the build's constants (``Build``), so only the integrator that
    the build runs is compiled; the intervention task's moves the arm too (``arow`` its row)."""
    if m > 0:
        if task == INTERVENTION:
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


# The track task's reference scratch ``rl``: per time (the step's end, then each look-ahead time) 9
# fields x LANES, the 9-tuple of ``paths.reference_at`` (lane e = env b0 + e of the block). The lane
# loops read the block's rows from a second scratch ``rg`` (``R_ROW`` fields: p0..p9 of the row's
# block, psi_fixed, t).
R_ROW = 12


@njit(cache=True, inline="always")
def _put_reference(rl, k, e, r):
    """Lane e of time k's fields of ``rl``: the 9-tuple ``r`` (outside the vectorised loops)."""
    L = LANES
    a = 9 * k * L + e
    rl[a], rl[a + L], rl[a + 2 * L] = r[0], r[1], r[2]
    rl[a + 3 * L], rl[a + 4 * L], rl[a + 5 * L] = r[3], r[4], r[5]
    rl[a + 6 * L], rl[a + 7 * L], rl[a + 8 * L] = r[6], r[7], r[8]


@njit(cache=True, inline="always")
def _look_offset(look, k):
    """Seconds after the step's end of ``rl``'s time k: 0 for the end itself (t + 0.0 is t bit for
    bit, since times are >= 0), else look-ahead time k - 1. Called outside the lane loops."""
    return 0.0 if k == 0 else look[k - 1]


@inner_njit
def _reference_pass(kind, heading, look, rg, rl):
    """The reference at each time of all LANES lanes of ``rg``, with ``sincos`` for the angle of the
    circle and the lemniscate; returns how many lanes and times ``_fix_reference`` must redo (where
    ``reference_at`` takes libm: counted for every kind, used for those two). ``kind`` a literal,
    so the loop is straight-line code LLVM vectorises; the loads and stores are written out here,
    since an inlined helper taking the arrays stops that."""
    literally(kind)
    L = LANES
    far = 0  # lanes whose angle is not below 1e5 in size (or NaN)
    for k in range(look.shape[0] + 1):
        dt = _look_offset(look, k)
        out = rl[9 * k * L : 9 * (k + 1) * L]
        for e in range(LANES):
            t = rg[11 * L + e] + dt
            p3, p4 = rg[3 * L + e], rg[4 * L + e]
            far += 0 if abs(p3 * t + p4) < 1e5 else 1
            s, c = sincos(p3 * t + p4)
            r = reference_terms_cs(kind, heading, rg[10 * L + e], rg[e], rg[L + e], rg[2 * L + e], p3, p4,
                                   rg[5 * L + e], rg[6 * L + e], rg[7 * L + e], rg[8 * L + e], rg[9 * L + e], t, c,
                                   s)  # fmt: skip
            out[e], out[L + e], out[2 * L + e] = r[0], r[1], r[2]
            out[3 * L + e], out[4 * L + e], out[5 * L + e] = r[3], r[4], r[5]
            out[6 * L + e], out[7 * L + e], out[8 * L + e] = r[6], r[7], r[8]
    return far


@inner_njit
def _fix_reference(kind, heading, b0, m, ref, look, rg, rl):
    """Lanes whose angle ``p3 t + p4`` is not below 1e5 in size (or NaN), where ``paths._cos_sin``
    takes libm: ``reference_at`` itself, so every lane is ``reference_at``'s bit for bit."""
    L = LANES
    for k in range(look.shape[0] + 1):
        dt = _look_offset(look, k)
        for e in range(m):
            t = rg[11 * L + e] + dt
            if not abs(rg[3 * L + e] * t + rg[4 * L + e]) < 1e5:
                _put_reference(rl, k, e, reference_at(kind, heading, ref, b0 + e, t))


@inner_njit
def reference_lanes(b0, b1, rcodes, ref, state, look, rg, rl):
    """Track task: the reference (``paths.reference_at``) of envs b0..b1-1 at their time (the step's
    end) and at each look-ahead time after it, into the scratch ``rl`` (``rg`` the rows gathered).

    The line, the circle and the lemniscate (one block per row) run as lane loops specialised per
    kind; the waypoints (a segment search per time) env by env."""
    kind, heading = rcodes[0], rcodes[1]
    L = LANES
    m = b1 - b0
    if kind == WAYPOINTS:
        for k in range(look.shape[0] + 1):
            dt = _look_offset(look, k)
            for e in range(m):
                _put_reference(rl, k, e, reference_at(kind, heading, ref, b0 + e, state[b0 + e, S_T] + dt))
        return
    for e in range(LANES):  # lanes past m copy row b0: finite values, read by no one
        i = b0 + e if e < m else b0
        for c in range(10):
            rg[c * L + e] = ref[i, REF_HEADER + c]
        rg[10 * L + e] = ref[i, REF_PSI]
        rg[11 * L + e] = state[i, S_T]
    if kind == LINE:
        _reference_pass(LINE, heading, look, rg, rl)
    elif kind == CIRCLE:
        if _reference_pass(CIRCLE, heading, look, rg, rl) > 0:
            _fix_reference(kind, heading, b0, m, ref, look, rg, rl)
    elif _reference_pass(LEMNISCATE, heading, look, rg, rl) > 0:
        _fix_reference(kind, heading, b0, m, ref, look, rg, rl)


@inner_njit
def reference_targets(b0, b1, rl, target, obs):
    """Track task: the target of envs b0..b1-1 becomes the reference's pose at their time (the
    step's end, from ``reference_lanes``; psi_d wrapped, as the reward's heading error is), and the
    observation's columns ``O_RATE``, ``O_ACC`` its rate and acceleration (earth frame)."""
    L = LANES
    for i in range(b0, b1):
        a = i - b0
        target[i, 0], target[i, 1], target[i, 2] = rl[a], rl[a + L], wrap_angle(rl[a + 2 * L])
        obs[i, O_RATE], obs[i, O_RATE + 1], obs[i, O_RATE + 2] = rl[a + 3 * L], rl[a + 4 * L], rl[a + 5 * L]
        obs[i, O_ACC], obs[i, O_ACC + 1], obs[i, O_ACC + 2] = rl[a + 6 * L], rl[a + 7 * L], rl[a + 8 * L]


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
def observe_look_ahead(b0, b1, obs, rl, look, rg):
    """Track task, after ``observe``: per look-ahead time, the reference's position relative to the
    measured one in the body frame and its heading error, wrapped (columns from ``O_LOOK``; ``rl``
    from ``reference_lanes``, ``rg`` the measured poses ``observe`` left)."""
    _look_ahead_lanes(b1 - b0, look, rg, rl)
    for i in range(b0, b1):
        for k in range(look.shape[0]):
            a = 9 * (k + 1) * LANES + i - b0
            obs[i, O_LOOK + 3 * k], obs[i, O_LOOK + 3 * k + 1] = rl[a], rl[a + LANES]
            obs[i, O_LOOK + 3 * k + 2] = rl[a + 2 * LANES]


@inner_njit
def _look_ahead_lanes(m, look, rg, rl):
    """Track task, in ``observe``: each look-ahead pose of ``rl`` (earth frame) becomes the
    observation's, relative to the measured pose of ``rg`` (x, y, psi, cos psi, sin psi) in the
    body frame with the heading error wrapped, in place, for the block's m lanes (a lane loop)."""
    L = LANES
    for k in range(look.shape[0]):
        o = rl[9 * (k + 1) * L : (9 * (k + 1) + 3) * L]
        for e in range(m):
            lx, ly, _ = earth_to_body_cs(rg[3 * L + e], rg[4 * L + e], o[e] - rg[e], o[L + e] - rg[L + e], 0.0)
            o[2 * L + e] = wrap_angle(o[2 * L + e] - rg[2 * L + e])
            o[e], o[L + e] = lx, ly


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
def step_rows(lo, hi, check, actions, reset_mask, es, ep, out, task, model, sqrt_alpha):
    """Step (or reset, per ``reset_mask``) envs lo..hi-1 of ``es`` (EnvState), leaving the others untouched.

    ``ep`` the EnvParams, ``out`` the StepOutput. ``check``: first ``check_actions`` on these rows
    (and step nothing if one is bad). ``task``, ``model``, ``sqrt_alpha``: the build's constants
    (``Build``); the branches they decide are removed before typing, so a build compiles only its
    task's stages and its thrust model's integrator. Per block of LANES envs, each stage runs over
    the block's rows (a reset row is drawn anew and skipped by the stepping stages). Compiled and
    GIL-free. Returns False if ``check`` found a bad action (nothing stepped), else True.
    """
    # Fields are taken out once: each read of a field, and each array a call takes, costs an
    # atomic refcount pair, so the stages run over blocks and the per-env loops are inside them.
    state, target, cmd, plant, dval, dstate, rng = es.state, es.target, es.cmd, es.plant, es.dval, es.dstate, es.rng
    cfg, fp, b, b_pinv, cap, codes = ep.cfg, ep.fp, ep.b, ep.b_pinv, ep.cap, ep.codes
    ref, rcodes, look = es.ref, ep.rcodes, ep.look
    sched, arow = es.arm, ep.arow
    arm = task == INTERVENTION
    track = task == TRACK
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
        integrate(lane, tab, m, kc, c, arow, task, model, sqrt_alpha)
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
    return True


# ----------------------------------------------------------------------------------------------
# The builds: per task and thrust model, serial (the single env's) and prange; the vector env's
# choice between the two.

#: ``Build.task`` codes: indices into ``spec.TASKS``.
STATION, TRACK, INTERVENTION = (TASKS.index(t) for t in ("station", "track", "intervention"))


class Build(NamedTuple):
    """What a compiled build is specialised for: the task (``STATION``, ``TRACK``, ``INTERVENTION``),
    the thrust model (0 fal, 1 flapping) and ``sqrt_alpha`` (1: fal with alpha = 0.5, which takes a
    square root instead of a power). One build per combination, compiled on its first call, so a
    station env compiles neither the arm nor the reference paths."""

    task: int
    model: int
    sqrt_alpha: int


def build_of(params: tuple) -> Build:
    """The build for the task ``params`` (``EnvParams`` fields, as a tuple) describe."""
    ep = EnvParams._make(params)
    task = INTERVENTION if ep.acodes[0] >= 0 else TRACK if ep.rcodes[0] >= 0 else STATION
    model = int(ep.cfg[C_MODEL])
    return Build(task, model, int(model == 0 and ep.fp[1] == 0.5))


@inner_njit
def _check_build(ep, task, model, sqrt_alpha):
    """Refuse params of another task or thrust model than the build's (``build_of`` picks right)."""
    fits = (ep.acodes[0] >= 0) == (task == INTERVENTION) and (ep.rcodes[0] >= 0) == (task == TRACK)
    fits = fits and int(ep.cfg[C_MODEL]) == model and (model == 0 and ep.fp[1] == 0.5) == (sqrt_alpha == 1)
    if not fits:
        raise ValueError("the kernel build does not match the task's params (use kernel.build_of)")


def _serial(task: int, model: int, sqrt_alpha: int) -> Callable[..., bool]:
    """The serial build for one ``Build`` (numba caches it apart per build: the closure's values
    are part of its cache key)."""

    def step_batch_serial_build(actions, reset_mask, state, params, out):
        es, ep = EnvState(*state), EnvParams(*params)
        _check_build(ep, task, model, sqrt_alpha)
        n = es.state.shape[0]
        return step_rows(0, n, True, actions, reset_mask, es, ep, StepOutput(*out), task, model, sqrt_alpha)

    return njit(cache=True, nogil=True)(step_batch_serial_build)


def _prange(task: int, model: int, sqrt_alpha: int) -> Callable[..., bool]:
    """The threaded build for one ``Build``: numba ``prange`` over slices of the batch (numba's
    threading layer, OpenMP by default), bit for bit the serial build's results."""

    def step_batch_prange_build(actions, reset_mask, state, params, out):
        es, ep, so = EnvState(*state), EnvParams(*params), StepOutput(*out)
        _check_build(ep, task, model, sqrt_alpha)
        n = es.state.shape[0]
        if not check_actions(0, n, actions, reset_mask, so.status):
            return False
        # A few slices per thread, not one task per env: each task's call costs some atomic refcounts.
        nslice = max(1, min(n // MIN_CHUNK, MAX_SLICES))
        for k in prange(nslice):
            lo, hi = n * k // nslice, n * (k + 1) // nslice
            step_rows(lo, hi, False, actions, reset_mask, es, ep, so, task, model, sqrt_alpha)
        return True

    return njit(cache=True, parallel=True)(step_batch_prange_build)


_BUILDS: dict[tuple[Build, bool], Callable[..., bool]] = {}
#: Each build's dispatcher -> its key, for the compile notice.
_KEYS: dict[int, tuple[Build, bool]] = {}


def compiled_build(build: Build, threaded: bool = False) -> Callable[..., bool]:
    """The numba dispatcher of one build (serial, or ``threaded``: prange), made on first use."""
    key = (Build(*build), threaded)
    if key not in _BUILDS:
        _BUILDS[key] = (_prange if threaded else _serial)(*key[0])
        _KEYS[id(_BUILDS[key])] = key
    return _BUILDS[key]


#: Seconds a build's first compile takes on the reference machine (2 cores, empty cache; the
#: single-env rows of ``benchmarks/cold_start.py``, docs/performance.md): the notice's estimate.
COMPILE_SECONDS = (8, 16, 16)


class _CompileNotice(numba_event.Listener):
    """Say on stderr, once per build and process, that numba compiles it now, and for how long.

    numba fires ``numba:compile`` only on a cache miss, so a build loaded from the cache says nothing.
    ``UBVMS_GYM_QUIET=1`` silences it.
    """

    def __init__(self) -> None:
        self.said: set[tuple[Build, bool]] = set()

    def on_start(self, event: numba_event.Event) -> None:
        key = _KEYS.get(id(event.data["dispatcher"]))
        if key is None or key in self.said or os.environ.get("UBVMS_GYM_QUIET", "") == "1":
            return
        self.said.add(key)
        build, threaded = key
        what = f"{TASKS[build.task]}, {THRUST_MODELS[build.model]}{', threaded' if threaded else ''}"
        sys.stderr.write(
            f"ubvms_gym: compiling the simulation kernel for this CPU ({what}), once: ~{COMPILE_SECONDS[build.task]} s\n"
        )
        sys.stderr.flush()

    def on_end(self, event: numba_event.Event) -> None:
        pass


numba_event.register("numba:compile", _CompileNotice())


class StepBuilds:
    """Step (or reset) every env in one compiled call, in the build its params call for
    (``build_of``): the serial builds, or the ``threaded`` (prange) ones.

    Called as ``step(actions, reset_mask, state, params, out)``: ``actions`` float64 or float32
    (n, action_dim) (each value read as float64), ``reset_mask`` bool (n,); ``state``, ``params``,
    ``out`` the fields of ``EnvState``, ``EnvParams``, ``StepOutput`` as plain tuples. A non-finite
    action flags its env in ``out.status`` and nothing is stepped: then it returns False, else True
    (the caller needs no pass over ``status``). The single env uses the serial one with n = 1.
    """

    def __init__(self, threaded: bool) -> None:
        self.threaded = threaded
        # The last params and their build: a vector env calls with the same params tuple every step,
        # and finding the build costs 1.2 us (a tenth of a one-env step). Held, so ``is`` is safe.
        self._last: tuple[tuple, Callable[..., bool]] | None = None

    def __call__(self, actions: np.ndarray, reset_mask: np.ndarray, state: tuple, params: tuple, out: tuple) -> bool:
        last = self._last
        if last is None or last[0] is not params:
            last = self._last = (params, compiled_build(build_of(params), self.threaded))
        return last[1](actions, reset_mask, state, params, out)


#: The serial builds (the single env's; the vector env's for small batches).
step_batch_serial = StepBuilds(threaded=False)
#: The threaded builds: bit for bit the serial results.
step_batch_prange = StepBuilds(threaded=True)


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

    def __init__(self, serial: Callable[..., bool], threaded: Callable[..., bool]) -> None:
        self._builds = (serial, threaded)
        self._tuners: dict[tuple, _Tuner] = {}
        self._pid = os.getpid()
        self._threaded_used = False
        self._threaded_ok = True

    def __call__(self, actions: np.ndarray, reset_mask: np.ndarray, state: tuple, params: tuple, out: tuple) -> bool:
        """The arguments and the result of ``step_batch_serial``."""
        n = EnvState._make(state).state.shape[0]
        if os.getpid() != self._pid:
            self._pid = os.getpid()
            self._threaded_ok = not self._threaded_used
        if not self._threaded_ok or n < 2 * MIN_CHUNK or _thread_count() < 2:
            return self._builds[0](actions, reset_mask, state, params, out)
        task = EnvParams._make(params)
        # Batches whose steps cost differently keep their own timings (a track batch and a station
        # batch of one size, say); the key holds what the cost depends on most.
        cfg = task.cfg
        key = (n, cfg[C_NSUB], cfg[C_MODEL], cfg[C_MODE], task.codes.shape[0], task.acodes[0] >= 0, task.rcodes[0],
               task.look.shape[0])  # fmt: skip
        tuner = self._tuners.setdefault(key, _Tuner())
        which = tuner.pick()
        if which == 1 and not self._threaded_used:
            self._threaded_used = True  # the first call loads the build and starts OpenMP: not timed
            return self._builds[1](actions, reset_mask, state, params, out)
        t0 = time.perf_counter()
        ok = self._builds[which](actions, reset_mask, state, params, out)
        tuner.record(which, time.perf_counter() - t0)
        return ok


def _thread_count() -> int:
    """``numba.get_num_threads()`` once numba's threading layer is up (so ``numba.set_num_threads``
    applies), else ``NUMBA_NUM_THREADS``: asking earlier would load the OpenMP runtime for nothing."""
    if getattr(numba_parallel, "_is_initialized", True):
        return get_num_threads()
    return numba_config.NUMBA_NUM_THREADS


#: The vector env's step for large batches (``threads=True``).
step_batch_parallel = AdaptiveStepBatch(step_batch_serial, step_batch_prange)
