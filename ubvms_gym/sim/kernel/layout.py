"""The kernel's data layout: the columns of its state, config and observation arrays, the per-block
lane scratch's fields, the step constants, and the NamedTuples of what a step takes and reports.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ubvms_gym.sim.arm import (
    N_JOINT,
)  # fmt: skip
from ubvms_gym.tasks.base import STAGE_SETS

# Observation columns, from the task table's layouts (their only source): the station's size (the
# others' is ``TaskConfig.obs_dim``); the track's reference rate (3) and acceleration (3), earth
# frame, and 3 per look-ahead step; the intervention's q1-q3, q1'-q3' and the reach target q1-q3.
from ubvms_gym.tasks.intervention import O_ARM as O_ARM
from ubvms_gym.tasks.station import OBS_DIM as OBS_DIM
from ubvms_gym.tasks.track import O_ACC as O_ACC
from ubvms_gym.tasks.track import O_LOOK as O_LOOK
from ubvms_gym.tasks.track import O_RATE as O_RATE

# state columns
S_ETA, S_NU, S_PHASE, S_T, S_PREV, S_STEPS, S_OFFSET = 0, 3, 6, 10, 11, 14, 15
N_STATE = 19

# cfg indices
C_DT, C_NSUB, C_MODE, C_MODEL = 0, 1, 2, 3
C_W_POS, C_W_PSI, C_W_EFFORT, C_W_RATE = 4, 5, 6, 7
C_POS_BOUND, C_MAX_STEPS, C_HORIZON, C_PERTURB, C_VEL_BOUND = 8, 9, 10, 11, 12
C_OBS_PHASE = 13  # 1.0: the observation's last 8 columns are the flippers' phase (``observe_phase``)
N_CFG = 14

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
    model: int  # thrust model: params.FAL, params.FLAPPING
    varying: bool  # a plant disturbance changes within a step: evaluate it at every RK4 stage
    nstage: int  # stage times per step in the disturbance table
    bound2: float  # squared position bound, m^2
    cmax: float  # the largest cost rate (the price of a step after an early end)
    vb: float  # velocity bound


#: ``Build.stages`` codes: indices into ``ubvms_gym.tasks.STAGE_SETS`` (a task's ``stages``).
STATION, TRACK, INTERVENTION = (STAGE_SETS.index(t) for t in ("station", "track", "intervention"))
