"""The track task's stages: the reference's draw at reset, its values at the step's end and look-ahead
times (``reference_lanes``), the target it sets and the look-ahead observation.
"""

from __future__ import annotations

import numpy as np
from numba import literally, njit

from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.kernel.layout import LANES, O_ACC, O_LOOK, O_RATE, S_T
from ubvms_gym.sim.kernel.streams import rng_uniform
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
    earth_to_body_cs,
    sincos,
    wrap_angle,
)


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
