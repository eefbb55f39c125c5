"""``tanh``, the logistic function and ``expm1`` with the same bits on every CPU: the networks'
activations (``agents.forward``).

NumPy's float32 ``tanh`` and ``exp`` pick a SIMD loop per CPU (AVX-512, AVX2 with FMA, or a baseline
one; switched by ``NPY_DISABLE_CPU_FEATURES``), and glibc's ``exp``, ``expm1``, ``sin`` and ``cos``
pick an FMA variant per CPU (``GLIBC_TUNABLES``). Their last bits differ between the variants, and a
learned policy's closed loop amplifies a last-bit difference: with NumPy's AVX2 and FMA loops
switched off, 298 of one shipped residual agent's 600 leaderboard values moved, by up to 7 %.

Here each value is computed in float64 from ``+ - * /``, ``floor``, comparisons and a table of
powers of two only, each correctly rounded by IEEE 754 whatever the instruction set (numba's
default arithmetic: no reassociation, no fused multiply-add), and cast once to the input's dtype.
``expm1(y)``: ``y = k ln2 + r`` (Cody and Waite's two-part ``ln2``), ``|r| <= ln2 / 2``, its Taylor
polynomial to ``r^14 / 14!`` (truncation below 4e-18 relative), scaled by ``2^k``. ``tanh(x) =
sign(x) e / (e + 2)``, ``e = expm1(2 |x|)``; the logistic ``1 / (1 + exp(-x))`` for ``x >= 0`` and
``exp(x) / (1 + exp(x))`` below, ``exp`` the same reduction scaled, to full relative precision. Against
float64 ``np.tanh`` and ``np.expm1`` they are within 1e-15 relative (a few float64 units) (``tests/test_activations.py``),
so the float32 results are the correctly rounded ones but where the exact value lies within that
of a float32 rounding boundary.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, vectorize

_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split: k * _LN2_HI is exact for |k| < 2^20
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
#: 1 / n! for n = 1..14, the Taylor coefficients of expm1.
_COEF = np.array([1.0 / math.factorial(n) for n in range(1, 15)])
_K_MIN, _K_MAX = -1076, 1024  # y >= _UNDERFLOW gives k >= -1075; y <= _OVERFLOW gives k <= 1024
#: 2^j for j = _K_MIN // 2 .. _K_MAX // 2, exact; 2^k is the product of two (2^1024 alone overflows,
#: 2^-1075 alone underflows).
_POW2 = np.array([math.ldexp(1.0, j) for j in range(_K_MIN // 2, _K_MAX // 2 + 1)])
#: Below it expm1(y) is -1 in float64; tanh(x) is +-1 in float64 beyond half of it.
_LOW = -40.0
#: log(DBL_MAX): expm1 is +inf above it.
_OVERFLOW = 709.782712893384
#: Below it exp(y) rounds to 0 (half the smallest subnormal, 2^-1075, is exp(-745.13)).
_UNDERFLOW = -745.2
#: Below it tanh(x) and expm1(x) are x, and the logistic 1/2, to float64 rounding (x^2 < 1e-300):
#: returned as such, so no subnormal enters a product (which would raise the underflow flag).
_TINY = 1e-150
_SIGNATURES = ["float32(float32)", "float64(float64)"]


# Every function below replaces NaN by 0 through a quiet comparison (``!=``) before any ordered
# one: a vectorised loop evaluates both sides of each branch, and an ordered SIMD comparison with a
# NaN (or an overflowing product) raises a floating-point flag that NumPy reports as a warning.


@njit(cache=True)
def _reduced(y: float, low: float) -> tuple[float, float]:
    """``(expm1(r), k)`` with ``y = k ln2 + r``, ``|r| <= ln2 / 2``, for a non-NaN ``y`` clamped to
    [low, _OVERFLOW] (so nothing overflows)."""
    yc = y if y > low else low
    yc = yc if yc < _OVERFLOW else _OVERFLOW
    k = math.floor(yc * _INV_LN2 + 0.5)
    r = (yc - k * _LN2_HI) - k * _LN2_LO
    rh = r if abs(r) > 1e-100 else 0.0  # the polynomial's products would underflow; p is 1 there anyway
    p = _COEF[13]
    for n in range(12, -1, -1):  # Horner, r^14 / 14! first
        p = _COEF[n] + rh * p
    return r * p, k


@njit(cache=True)
def _scaled(m: float, k: float) -> float:
    """``m 2^k`` by two exact table factors (2^1024 alone is not a float64)."""
    half = math.floor(0.5 * k)
    return (m * _POW2[int(half) - _K_MIN // 2]) * _POW2[int(k - half) - _K_MIN // 2]


@njit(cache=True)
def _expm1(x: float) -> float:
    """``exp(x) - 1`` in float64 (module docstring)."""
    nan = x != x
    y = 0.0 if nan else x
    tiny = abs(y) < _TINY
    em1, k = _reduced(0.0 if tiny else y, _LOW)
    value = em1 if k == 0.0 else _scaled(em1 + 1.0, k) - 1.0
    value = -1.0 if y < _LOW else (math.inf if y > _OVERFLOW else value)
    return x if nan else (y if tiny else value)


@njit(cache=True)
def _logistic(x: float) -> float:
    """``1 / (1 + exp(-x))`` in float64: ``exp(-|x|)`` (the same reduction, scaled, down to the
    underflow) keeps full relative precision on both sides."""
    nan = x != x
    y = 0.0 if nan else x
    em1, k = _reduced(0.0 if abs(y) < _TINY else -abs(y), _UNDERFLOW)  # 1/2 there, to rounding
    e = 0.0 if -abs(y) < _UNDERFLOW else _scaled(em1 + 1.0, k)
    value = 1.0 / (1.0 + e) if y >= 0.0 else e / (1.0 + e)
    return x if nan else value


@njit(cache=True)
def _tanh(x: float) -> float:
    """``tanh(x)`` in float64; zeros keep their sign."""
    nan = x != x
    y = 0.0 if nan else x
    a = min(abs(y), -0.5 * _LOW)  # clamped before 2a, which would overflow past 9e307
    tiny = a < _TINY
    e = _expm1(2.0 * (1.0 if tiny else a))
    t = 1.0 if a >= -0.5 * _LOW else e / (e + 2.0)
    value = t if y > 0.0 else (-t if y < 0.0 else y)
    return x if nan else (y if tiny else value)


@vectorize(_SIGNATURES, cache=True)
def tanh(x):  # type: ignore[no-untyped-def]  # numba ufunc
    """``tanh(x)``, elementwise, the same bits on any CPU (module docstring)."""
    return _tanh(np.float64(x))


@vectorize(_SIGNATURES, cache=True)
def logistic(x):  # type: ignore[no-untyped-def]
    """``1 / (1 + exp(-x))``, elementwise, the same bits on any CPU."""
    return _logistic(np.float64(x))


@vectorize(_SIGNATURES, cache=True)
def expm1(x):  # type: ignore[no-untyped-def]
    """``exp(x) - 1``, elementwise, the same bits on any CPU (NaN for NaN, inf past overflow)."""
    return _expm1(np.float64(x))


__all__ = ["expm1", "logistic", "tanh"]
