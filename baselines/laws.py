"""The paper's observer and sliding-mode laws as compiled scalar functions (SPEC sections 5-6).

One channel at a time, in channel units: ``x1`` a position (m or rad), ``x2`` its earth-frame
velocity (m/s or rad/s), ``tau_M`` the commanded channel acceleration (m/s^2 or rad/s^2). The
controllers in ``baselines.controllers`` call these per row and per axis inside their batched
kernels; tests call them directly.

Fractional powers of negative numbers are real odd roots (SPEC 6): ``x^(a/b)`` with ``b`` odd is
``sign(x) |x|^(a/b)`` when ``a`` is odd and ``|x|^(a/b)`` when ``a`` is even. That is what makes
the surfaces non-singular: the law only ever needs ``(e2 - d_hat)^(2 - p/q)``, a positive power.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ubvms_gym.sim.physics import wrap_angle

#: Law codes of the batched kernels.
LAW_ANTSMC, LAW_NTSMC = 0, 1

# Bit pattern offset of the classic cube-root first guess for float64 (bits(x) / 3 + magic).
_CBRT_MAGIC = np.int64(0x2A9F7893782DA1CE)


@njit(cache=True)
def cbrt(x):
    """Real cube root of ``x >= 0``, relative error < 1e-14.

    A bit-pattern first guess and two Halley steps: about twice as fast as libm's ``cbrt`` in the
    observer's inner loop (the batched controller's hot spot). Inputs outside [1e-200, 1e200],
    where the guess or ``y^3`` would leave the normal range, fall back to ``np.cbrt``.
    """
    if not (1e-200 < x < 1e200):
        return np.cbrt(x)
    y = np.int64(np.float64(x).view(np.int64) // 3 + _CBRT_MAGIC).view(np.float64)
    y3 = y * y * y
    y = y * (y3 + 2.0 * x) / (2.0 * y3 + x)
    y3 = y * y * y
    return y * (y3 + 2.0 * x) / (2.0 * y3 + x)


@njit(cache=True)
def real_power(x, num, den):
    """``x^(num/den)`` on the reals for integers ``num >= 0`` and odd ``den`` (odd or even root rule).

    ``den == 3`` (the paper's q) takes a cube root and an integer power instead of ``pow``: exact in
    sign and a few times faster in the observer's inner loop.
    """
    ax = abs(x)
    if den == 3:
        c = cbrt(ax)
        y = 1.0
        for _ in range(num):
            y *= c
    else:
        y = ax ** (num / den)
    if num % 2 == 1 and x < 0.0:
        return -y
    return y


@njit(cache=True)
def switch(s, phi):
    """The switching term: the paper's ``sign(s)`` for ``phi <= 0``, else the boundary layer ``sat(s / phi)``."""
    if phi > 0.0:
        return min(max(s / phi, -1.0), 1.0)
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    return 0.0


@njit(cache=True)
def root_powers(x, n1, n2, den):
    """``(x^(n1/den), x^(n2/den))`` by the odd/even root rule, sharing one root (see ``real_power``)."""
    ax = abs(x)
    c = cbrt(ax) if den == 3 else ax ** (1.0 / den)
    y1 = 1.0
    for _ in range(n1):
        y1 *= c
    y2 = 1.0
    for _ in range(n2):
        y2 *= c
    if x < 0.0:
        if n1 % 2 == 1:
            y1 = -y1
        if n2 % 2 == 1:
            y2 = -y2
    return y1, y2


@njit(cache=True)
def antsmc_law(e1, e2, d_hat, d_hat_dot, f, xdd, beta, p, q, k, eta, phi):
    """Arctangent non-singular terminal sliding mode (paper eq. 10-11) for one channel.

    ``e1 = x_d - x1``, ``e2 = x_d' - x2``; ``f`` the channel's drift acceleration, ``xdd = x_d''``;
    ``d_hat``, ``d_hat_dot`` the observer's estimate of d and d' (0 without observer).
    Surface ``s = (1/beta)(e2 - d_hat)^(p/q) + (1 + e1^2)^(p/q) arctan(e1)``; law
    ``tau_M = (beta q/p)(e2 - d_hat)^(2 - p/q) L + x_d'' - f - d_hat' + k s + eta sign(s)`` with
    ``L = (1 + e1^2)^(p/q - 1)(1 + (2p/q) e1 arctan(e1))``, the surface's derivative in e1.
    Returns ``(tau_M, s)``.
    """
    r = p / q
    a = e2 - d_hat
    at = math.atan(e1)
    w = 1.0 + e1 * e1
    wr1 = real_power(w, p - q, q)  # (1 + e1^2)^(p/q - 1), w > 0
    a_pq, a_2mpq = root_powers(a, p, 2 * q - p, q)  # (e2 - d_hat)^(p/q), (e2 - d_hat)^(2 - p/q)
    s = a_pq / beta + wr1 * w * at
    big_l = wr1 * (1.0 + 2.0 * r * e1 * at)
    tau_m = (beta / r) * a_2mpq * big_l + xdd - f - d_hat_dot + k * s + eta * switch(s, phi)
    return tau_m, s


@njit(cache=True)
def ntsmc_law(e1, e2, d_hat, d_hat_dot, f, xdd, beta, p, q, k, eta, phi):
    """Conventional non-singular terminal sliding mode with the observer (Feng, Yu, Man 2002; SPEC 6).

    Surface ``s = e1 + (1/beta)(e2 - d_hat)^(p/q)``; law
    ``tau_M = (beta q/p)(e2 - d_hat)^(2 - p/q) + x_d'' - f - d_hat' + k s + eta sign(s)``.
    Arguments as ``antsmc_law``. Returns ``(tau_M, s)``.
    """
    a_pq, a_2mpq = root_powers(e2 - d_hat, p, 2 * q - p, q)
    s = e1 + a_pq / beta
    tau_m = (beta * q / p) * a_2mpq + xdd - f - d_hat_dot + k * s + eta * switch(s, phi)
    return tau_m, s


@njit(cache=True)
def smc_law(law, e1, e2, d_hat, d_hat_dot, f, xdd, beta, p, q, k, eta, phi):
    """Dispatch on ``law`` (``LAW_ANTSMC`` or ``LAW_NTSMC``); returns ``(tau_M, s)``."""
    if law == LAW_NTSMC:
        return ntsmc_law(e1, e2, d_hat, d_hat_dot, f, xdd, beta, p, q, k, eta, phi)
    return antsmc_law(e1, e2, d_hat, d_hat_dot, f, xdd, beta, p, q, k, eta, phi)


@njit(cache=True)
def observer_substep(z0, z1, z2, x1, w, h, l0, l1, l2, angular):
    """One explicit Euler step of length ``h`` (s) of the finite-time observer (paper eq. 7).

    ``z0' = v0 + w``, ``v0 = -l0 |z0 - x1|^(2/3) sign(z0 - x1) + z1``,
    ``z1' = v1``, ``v1 = -l1 |z1 - v0|^(1/2) sign(z1 - v0) + z2``, ``z2' = -l2 sign(z2 - v1)``:
    Levant's robust exact differentiator of ``x1`` with the measured velocity ``w`` added, so
    ``z1 -> d`` and ``z2 -> d'``. ``angular``: ``x1`` is a heading, and ``z0 - x1`` wraps to
    (-pi, pi] (``z0`` is kept wrapped). Returns the new ``(z0, z1, z2)``.
    """
    e0 = z0 - x1
    if angular and abs(e0) > math.pi:  # the test spares the hot loop a wrap most of the time
        e0 = wrap_angle(e0)
    v0 = -l0 * real_power(e0, 2, 3) * switch(e0, 0.0) + z1
    e1 = z1 - v0
    v1 = -l1 * math.sqrt(abs(e1)) * switch(e1, 0.0) + z2
    z0 = z0 + h * (v0 + w)
    if angular and abs(z0) > math.pi:
        z0 = wrap_angle(z0)
    return z0, z1 + h * v1, z2 - h * l2 * switch(z2 - v1, 0.0)
