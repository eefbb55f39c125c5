"""``cos``, ``sin`` and ``atan2`` with the same bits on every CPU (``dobc_mpc_ripple``'s phases).

NumPy's float64 ``sin``, ``cos``, ``arctan2`` and complex ``exp``, ``abs`` and ``angle`` pick a loop
per CPU (AVX-512's differs from AVX2's, switched by ``NPY_DISABLE_CPU_FEATURES``), and glibc picks
an FMA variant per CPU; their last bits differ, so the ripple controller's phases, and the episodes
of the flipper track, moved between CPUs (one episode of 60 in a run emulating an AVX2 CPU without
AVX-512, by 4e-6 relative; a residual on the controller, by 4e-3).

Here each value comes from ``+ - * /``, ``floor`` and comparisons only, correctly rounded by IEEE 754
whatever the instruction set (numba's default arithmetic: no reassociation, no fused multiply-add),
after fdlibm (Sun's freely distributable libm, the base of most C libraries' own): ``x`` is reduced
by ``n pi / 2`` with Cody and Waite's three-part ``pi / 2`` (exact products for ``|n| < 2^20``; the
arguments here are phases of at most some tens of radians), then fdlibm's ``__kernel_sin`` and
``__kernel_cos`` polynomials on ``[-pi/4, pi/4]``; ``atan`` is fdlibm's ``s_atan`` (four breakpoints
and an 11-term polynomial) and ``atan2`` its quadrant rules. Against NumPy they are within a few
float64 units (``tests/test_portable_math.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, vectorize

_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # the first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # the next 33
_PIO2_2T = 2.02226624879595063154e-21  # pi/2 - _PIO2_1 - _PIO2_2
#: Beyond it n pi / 2 is no longer exact in the reduction (|n| >= 2^20).
_MAX_ARG = 1.0e6
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)  # fmt: skip
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)  # fmt: skip
_ATAN_HI = (4.63647609000806093515e-01, 7.85398163397448278999e-01, 9.82793723247329054082e-01,
            1.57079632679489655800e00)  # fmt: skip
_ATAN_LO = (2.26987774529616870924e-17, 3.06161699786838301793e-17, 1.39033110312309984516e-17,
            6.12323399573676603587e-17)  # fmt: skip
_AT = (3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
       -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
       6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
       -3.65315727442169155270e-02, 1.62858201153657823623e-02)  # fmt: skip
_PI = 3.1415926535897931160e00
_PI_LO = 1.2246467991473531772e-16


@njit(cache=True)
def _reduce(x: float) -> tuple[int, float, float]:
    """``x = n pi/2 + (y0 + y1)``, ``|y0 + y1| <= pi/4`` (about), as ``(n mod 4, y0, y1)``."""
    fn = np.floor(x * _INV_PIO2 + 0.5)
    r = x - fn * _PIO2_1
    w = fn * _PIO2_2
    t = r
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    return int(fn - 4.0 * np.floor(fn * 0.25)), y0, y1


@njit(cache=True)
def _ksin(x: float, y: float) -> float:
    """fdlibm's ``__kernel_sin(x, y, 1)``: sin(x + y) for |x| <= pi/4, y the tail of x."""
    z = x * x
    v = z * x
    r = _S[1] + z * (_S[2] + z * (_S[3] + z * (_S[4] + z * _S[5])))
    return x - ((z * (0.5 * y - v * r) - y) - v * _S[0])


@njit(cache=True)
def _kcos(x: float, y: float) -> float:
    """fdlibm's ``__kernel_cos(x, y)``: cos(x + y) for |x| <= pi/4."""
    z = x * x
    w = z * z
    r = z * (_C[0] + z * (_C[1] + z * _C[2])) + w * w * (_C[3] + z * (_C[4] + z * _C[5]))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


@njit(cache=True)
def _trig(x: float, shift: int) -> float:
    """sin(x) (shift 0) or cos(x) = sin(x + pi/2) (shift 1); NaN outside ``|x| <= _MAX_ARG``."""
    if not abs(x) <= _MAX_ARG:  # also NaN
        return np.nan
    n, y0, y1 = _reduce(x)
    n = (n + shift) % 4
    if n == 0:
        return _ksin(y0, y1)
    if n == 1:
        return _kcos(y0, y1)
    if n == 2:
        return -_ksin(y0, y1)
    return -_kcos(y0, y1)


@vectorize(["float64(float64)"], cache=True)
def sin(x: float) -> float:  # type: ignore[misc]  # numba's ufunc
    """sin(x), x in rad, |x| <= 1e6 (NaN beyond)."""
    return _trig(x, 0)


@vectorize(["float64(float64)"], cache=True)
def cos(x: float) -> float:  # type: ignore[misc]  # numba's ufunc
    """cos(x), x in rad, |x| <= 1e6 (NaN beyond)."""
    return _trig(x, 1)


@njit(cache=True)
def _atan(x: float) -> float:
    """fdlibm's ``s_atan``: atan(x), rad, for finite or infinite x."""
    ax = abs(x)
    if ax >= 7.378697629483821e19:  # 2^66: pi/2 to rounding
        return _ATAN_HI[3] + _ATAN_LO[3] if x > 0 else -_ATAN_HI[3] - _ATAN_LO[3]
    k = -1
    if ax < 0.4375:
        if ax < 7.450580596923828e-09:  # 2^-27: atan(x) is x to rounding
            return x
    elif ax < 1.1875:
        if ax < 0.6875:
            k, ax = 0, (2.0 * ax - 1.0) / (2.0 + ax)
        else:
            k, ax = 1, (ax - 1.0) / (ax + 1.0)
    elif ax < 2.4375:
        k, ax = 2, (ax - 1.5) / (1.0 + 1.5 * ax)
    else:
        k, ax = 3, -1.0 / ax
    z = ax * ax
    w = z * z
    s1 = z * (_AT[0] + w * (_AT[2] + w * (_AT[4] + w * (_AT[6] + w * (_AT[8] + w * _AT[10])))))
    s2 = w * (_AT[1] + w * (_AT[3] + w * (_AT[5] + w * (_AT[7] + w * _AT[9]))))
    if k < 0:
        r = ax - ax * (s1 + s2)
        return r if x >= 0 else -r
    r = _ATAN_HI[k] - ((ax * (s1 + s2) - _ATAN_LO[k]) - ax)
    return r if x >= 0 else -r


@vectorize(["float64(float64, float64)"], cache=True)
def atan2(y: float, x: float) -> float:  # type: ignore[misc]  # numba's ufunc
    """The angle of the point (x, y), rad, in [-pi, pi], as ``np.arctan2`` for finite arguments (the
    signs of zeros included)."""
    if x != x or y != y:
        return np.nan
    if y == 0.0:
        if x > 0.0 or (x == 0.0 and np.copysign(1.0, x) > 0.0):
            return y  # +-0
        return np.copysign(_PI, y)
    if x == 0.0:
        return np.copysign(_ATAN_HI[3] + _ATAN_LO[3], y)
    if abs(y) * 8.673617379884035e-19 > abs(x):  # |y/x| > 2^60: pi/2 to rounding, without an overflow
        z = _ATAN_HI[3] + _ATAN_LO[3]
    else:
        z = _atan(abs(y / x))
    if x > 0.0:
        return z if y > 0.0 else -z
    return (_PI - (z - _PI_LO)) if y > 0.0 else ((z - _PI_LO) - _PI)
