"""The UBVMS equations, each written once as a compiled scalar function (SPEC sections 1-4).

These functions are the single source of truth for the physics: the batched step kernel
(``ubvms_gym.kernel``), the single env, the vector env and the controllers' nominal model all call
them. They take and return floats so that numba inlines them into the batched loops; the batched
wrappers at the bottom serve Python callers (controllers, tests) with arrays of shape (n, ...).

Frames and units: earth pose ``eta = [x, y, psi]`` (m, m, rad), body velocity ``nu = [u, v, r]``
(m/s, m/s, rad/s), body wrench ``tau = [tau_u, tau_v, tau_r]`` (N, N, N m).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def body_accel(u, v, r, tau_u, tau_v, tau_r, plant, i):  # noqa: ANN001, ANN201
    """``nu' = M^-1 (tau - C(nu) nu - D(nu) nu)`` (seed eq. 4, SPEC section 2).

    ``plant[i]`` is a ``PlantParams.as_array()`` row: m1, m2, m6, d1, d2, d6, dq1, dq2, dq6 (the
    row index is passed, not a row view, which would cost refcounting in the kernel's hot loop).
    ``C(nu) nu = [-m2 v r, m1 u r, (m2 - m1) u v]``; damping is linear plus optional quadratic.
    Returns ``(u', v', r')`` in m/s^2, m/s^2, rad/s^2.
    """
    m1 = plant[i, 0]
    m2 = plant[i, 1]
    du = (m2 * v * r - (plant[i, 3] + plant[i, 6] * abs(u)) * u + tau_u) / m1
    dv = (-m1 * u * r - (plant[i, 4] + plant[i, 7] * abs(v)) * v + tau_v) / m2
    dr = ((m1 - m2) * u * v - (plant[i, 5] + plant[i, 8] * abs(r)) * r + tau_r) / plant[i, 2]
    return du, dv, dr


@njit(cache=True)
def earth_velocity(psi, u, v, r):  # noqa: ANN001, ANN201
    """``J(psi) nu``: body velocity rotated into the earth frame (SPEC section 1), m/s, rad/s."""
    c = math.cos(psi)
    s = math.sin(psi)
    return c * u - s * v, s * u + c * v, r


@njit(cache=True)
def wrap_angle(a):  # noqa: ANN001, ANN201
    """Wrap an angle to (-pi, pi], rad."""
    return a - TWO_PI * math.ceil((a - math.pi) / TWO_PI)


@njit(cache=True)
def fal(e, alpha, delta):  # noqa: ANN001, ANN201
    """Han's ``fal(e; alpha, delta)``: ``|e|^alpha sign(e)`` beyond ``delta``, ``e / delta^(1-alpha)`` inside."""
    ae = abs(e)
    if ae > delta:
        p = math.sqrt(ae) if alpha == 0.5 else ae**alpha
        return p if e > 0.0 else -p
    return e / delta ** (1.0 - alpha)


@njit(cache=True)
def fal_inv(y, alpha, delta):  # noqa: ANN001, ANN201
    """Inverse of ``fal`` in its first argument: ``fal(fal_inv(y)) == y``."""
    ay = abs(y)
    if ay > delta**alpha:
        p = ay * ay if alpha == 0.5 else ay ** (1.0 / alpha)
        return p if y > 0.0 else -p
    return y * delta ** (1.0 - alpha)


@njit(cache=True)
def thrust_fal(sigma, fp):  # noqa: ANN001, ANN201
    """Seed thrust model: ``F = clip(K_F fal(sigma), -f_max, f_max)``, N, at flipping angle sigma (rad).

    ``fp`` is ``FlipperParams.as_array()``: k_f, alpha, delta, f_max, amp_max, freq_max, bias_max,
    delta^(alpha - 1), 1 / sin(bias_max). Equal to ``k_f * fal(sigma, alpha, delta)`` before clipping.
    """
    # fal inlined with the precomputed linear-zone slope fp[7] = delta^(alpha - 1): no pow per call.
    ae = abs(sigma)
    if ae > fp[2]:
        p = math.sqrt(ae) if fp[1] == 0.5 else ae ** fp[1]
        g = p if sigma > 0.0 else -p
    else:
        g = sigma * fp[7]
    f = fp[0] * g
    return min(max(f, -fp[3]), fp[3])


@njit(cache=True)
def thrust_flapping(amp, freq, cos_phase, bias, fp):  # noqa: ANN001, ANN201
    """Quasi-steady flapping thrust, N (SPEC section 4, beyond the seed).

    Thrust follows the squared flapping rate ``sigma' = 2 pi f A cos(Phi + phi)``, so its cycle mean
    grows with ``(A f)^2`` and its ripple is at ``2 f``; the bias steers it through
    ``sin(theta) / sin(bias_max)``. Scaled so that ``A = amp_max``, ``f = freq_max``,
    ``theta = bias_max`` give a cycle-mean of ``f_max``; the instantaneous value is clipped at
    ``2 f_max``.
    """
    rate = (freq * amp * cos_phase) / (fp[5] * fp[4])
    f = 2.0 * fp[3] * rate * rate * math.sin(bias) * fp[8]
    lim = 2.0 * fp[3]
    return min(max(f, -lim), lim)


@njit(cache=True)
def flipper_thrust(model, amp, freq, sin_phase, cos_phase, bias, fp):  # noqa: ANN001, ANN201
    """Instantaneous thrust of one flipper, N; ``model`` 0 = ``fal``, 1 = ``flapping``.

    ``sin_phase``/``cos_phase`` are of ``Phi + phi``; the flipping angle is
    ``sigma = A sin(Phi + phi) + theta`` (seed eq. 5).
    """
    if model == 0:
        return thrust_fal(amp * sin_phase + bias, fp)
    return thrust_flapping(amp, freq, cos_phase, bias, fp)


# ----------------------------------------------------------------------------------------------
# Batched wrappers for Python callers (controllers' nominal model, tests). Shapes (n, 3).


@njit(cache=True)
def body_accel_batch(nu, tau, plant):  # noqa: ANN001, ANN201
    """Batched ``body_accel``: ``nu``, ``tau`` of shape (n, 3), ``plant`` (9,) or (n, 9); returns (n, 3)."""
    out = np.empty_like(nu)
    p2 = plant.reshape(-1, 9)
    for i in range(nu.shape[0]):
        row = i if p2.shape[0] > 1 else 0
        a, b, c = body_accel(nu[i, 0], nu[i, 1], nu[i, 2], tau[i, 0], tau[i, 1], tau[i, 2], p2, row)
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = c
    return out
