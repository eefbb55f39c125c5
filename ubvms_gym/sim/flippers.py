"""Flipper actions, wrench allocation and thrust-model inversion (SPEC section 4).

Action layout of ``action_mode="flipper"``: 16 values in [-1, 1], four per flipper ``i`` at
``4 i + (0, 1, 2, 3)`` = (amplitude A, frequency f, phase phi, bias theta), flippers ordered
front-right, front-left, rear-left, rear-right. Scaling: ``A = amp_max (a + 1) / 2``,
``f = freq_max (a + 1) / 2``, ``phi = pi a``, ``theta = bias_max a``.
"""

from __future__ import annotations

import math

import numpy as np

from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.params import FAL
from ubvms_gym.sim.physics import fal_inv

N_FLIPPERS = 4
FLIPPER_ACTION_DIM = 4 * N_FLIPPERS


@inner_njit
def action_to_flipper_params(a, b0, b1, skip, fp, out):
    """Scale rows b0..b1-1 (not ``skip``) of actions (n, 16), clipped to [-1, 1], to physical
    flipper parameters in the same rows of ``out``: (A rad, f Hz, phi rad, theta rad) per flipper.

    A loop over the rows, not a call per row: called per row by the kernel's ``flipper_commands``,
    it cost that stage a third of its time (measured: 14.5 against 9.8 ns per env).
    """
    amp_half, freq_half, bias_max = fp[4] * 0.5, fp[5] * 0.5, fp[6]
    for k in range(b0, b1):
        if skip[k]:
            continue
        for i in range(4):
            aa = min(max(a[k, 4 * i], -1.0), 1.0)
            af = min(max(a[k, 4 * i + 1], -1.0), 1.0)
            ap = min(max(a[k, 4 * i + 2], -1.0), 1.0)
            ab = min(max(a[k, 4 * i + 3], -1.0), 1.0)
            out[k, 4 * i] = amp_half * (aa + 1.0)
            out[k, 4 * i + 1] = freq_half * (af + 1.0)
            out[k, 4 * i + 2] = math.pi * ap
            out[k, 4 * i + 3] = bias_max * ab


@inner_njit
def flipper_params_to_action(params, k, fp, out):
    """Inverse of ``action_to_flipper_params``: row k of physical parameters to [-1, 1]^16 in ``out[k]``."""
    for i in range(4):
        out[k, 4 * i] = 2.0 * params[k, 4 * i] / fp[4] - 1.0
        out[k, 4 * i + 1] = 2.0 * params[k, 4 * i + 1] / fp[5] - 1.0
        out[k, 4 * i + 2] = params[k, 4 * i + 2] / math.pi
        out[k, 4 * i + 3] = params[k, 4 * i + 3] / fp[6]


@inner_njit
def allocate_terms(tau_u, tau_v, tau_r, b_pinv, f_max):
    """Flipper forces ``F = B^+ tau`` (N) as a 4-tuple, scaled as a whole to f_max.

    Scaling the whole vector keeps the wrench's direction when the request is beyond capacity.
    """
    f0 = b_pinv[0, 0] * tau_u + b_pinv[0, 1] * tau_v + b_pinv[0, 2] * tau_r
    f1 = b_pinv[1, 0] * tau_u + b_pinv[1, 1] * tau_v + b_pinv[1, 2] * tau_r
    f2 = b_pinv[2, 0] * tau_u + b_pinv[2, 1] * tau_v + b_pinv[2, 2] * tau_r
    f3 = b_pinv[3, 0] * tau_u + b_pinv[3, 1] * tau_v + b_pinv[3, 2] * tau_r
    peak = max(max(max(max(0.0, abs(f0)), abs(f1)), abs(f2)), abs(f3))
    if peak > f_max:
        s = f_max / peak
        return f0 * s, f1 * s, f2 * s, f3 * s
    return f0, f1, f2, f3


@inner_njit
def allocate(tau_u, tau_v, tau_r, b_pinv, f_max, out, k, col):
    """``allocate_terms`` into ``out[k, col:col + 4]``."""
    f = allocate_terms(tau_u, tau_v, tau_r, b_pinv, f_max)
    for i in range(4):
        out[k, col + i] = f[i]


@inner_njit(error_model="numpy")  # numpy: no zero-division branches (fp is validated > 0)
def invert_flipper(model, force, i, fp):
    """Parameters (A, f, phi, theta) of flipper i whose mean thrust is ``force`` (N, clipped to f_max).

    ``fal``: ``A = 0`` and ``theta = fal^-1(F / K_F)``, exact. ``flapping``: full frequency,
    ``theta = +-bias_max`` and ``A = amp_max sqrt(|F| / f_max)``, with phases ``pi i / 4`` that
    cancel the four flippers' ripples (at 2 f) in the sum.
    """
    f = min(max(force, -fp[3]), fp[3])
    if model == FAL:
        return 0.0, 0.0, 0.0, min(max(fal_inv(f / fp[0], fp[1], fp[2]), -fp[6]), fp[6])
    return fp[4] * math.sqrt(abs(f) / fp[3]), fp[5], 0.25 * math.pi * i, fp[6] if f >= 0.0 else -fp[6]


@inner_njit
def invert_thrust(model, forces, col, fp, out, k):
    """``invert_flipper`` of each flipper: parameters into ``out[k]`` for the thrusts ``forces[k, col:col+4]``."""
    for i in range(4):
        out[k, 4 * i], out[k, 4 * i + 1], out[k, 4 * i + 2], out[k, 4 * i + 3] = invert_flipper(
            model, forces[k, col + i], i, fp
        )


def _right_inverse(b: list[list[float]]) -> list[list[float]] | None:
    """``B^T (B B^T)^-1`` for ``b`` (r, m) of full row rank, as nested lists: the Gram matrix by float64
    sums in index order, Gauss-Jordan with partial pivoting; None if a pivot is below 1e-12 of the
    largest. Plain Python floats: every operation is one IEEE double operation, rounded, never fused,
    so the bits are the same on every CPU (and nothing compiles on a cold start for a (3, 4) matrix).
    """
    r, m = len(b), len(b[0])
    g = [[0.0] * (2 * r) for _ in range(r)]  # [B B^T | I], reduced to [I | (B B^T)^-1]
    for i in range(r):
        for j in range(r):
            s = 0.0
            for k in range(m):
                s += b[i][k] * b[j][k]
            g[i][j] = s
        g[i][r + i] = 1.0
    scale = max(g[i][i] for i in range(r))
    for c in range(r):
        piv = c
        for i in range(c + 1, r):
            if abs(g[i][c]) > abs(g[piv][c]):
                piv = i
        if not abs(g[piv][c]) > 1e-12 * scale:
            return None
        g[c], g[piv] = g[piv], g[c]
        d = g[c][c]
        g[c] = [x / d for x in g[c]]
        for i in range(r):
            if i != c and g[i][c] != 0.0:
                f = g[i][c]
                g[i] = [x - f * y for x, y in zip(g[i], g[c])]
    out = []
    for k in range(m):
        row = []
        for j in range(r):
            s = 0.0
            for i in range(r):
                s += b[i][k] * g[i][r + j]
            row.append(s)
        out.append(row)
    return out


def pseudo_inverse(b: np.ndarray) -> np.ndarray:
    """Moore-Penrose inverse ``B^+ = B^T (B B^T)^-1`` of the (3, 4) allocation matrix, shape (4, 3).

    Without LAPACK or BLAS (``_right_inverse``): ``np.linalg.pinv``'s SVD goes through OpenBLAS,
    whose kernel differs per CPU and changed B^+'s last bits, and with them the episodes of the
    residual agents that saturate (docs/leaderboard.md, "Rounding"). A ``b`` without full row rank
    falls back to ``np.linalg.pinv``.
    """
    bb = np.ascontiguousarray(b, dtype=np.float64)
    out = _right_inverse(bb.tolist()) if bb.ndim == 2 and 0 < bb.shape[0] <= bb.shape[1] else None
    if out is not None:
        return np.array(out)
    return np.ascontiguousarray(np.linalg.pinv(bb))


@inner_njit
def wrench_to_flipper_action_batch(tau, model, b_pinv, fp):
    """Body wrenches (n, 3) in N, N, N m to flipper actions (n, 16) in [-1, 1], through the flippers.

    The path a controller's wrench takes in flipper mode: allocation, saturation, thrust inversion
    and action scaling; the env maps such an action back to the same wrench (up to saturation).
    """
    n = tau.shape[0]
    out = np.empty((n, 16))
    forces = np.empty((n, 4))
    params = np.empty((n, 16))
    for k in range(n):
        allocate(tau[k, 0], tau[k, 1], tau[k, 2], b_pinv, fp[3], forces, k, 0)
        invert_thrust(model, forces, 0, fp, params, k)
        flipper_params_to_action(params, k, fp, out)
    return out
