"""Each episode's numbers rounded where they are recorded, so the result files are the same on any CPU.

What moves between CPUs (measured 2026-12-23 with ``python leaderboard.py --suite test --seeds 10``
on an AMD EPYC, Zen 5 with AVX-512, against the tracked ``results/`` from the build machine; 9985
finite non-zero per-episode values):

- the numba kernel: nothing in these episodes. Compiled for this CPU or for a generic x86-64
  (``NUMBA_CPU_NAME=generic``), every value is the build machine's bit for bit;
- OpenBLAS's kernel, which it picks per CPU: SkylakeX here (AVX-512), where every value is the
  build machine's bit for bit, and Haswell on a CPU without AVX-512 (an AVX2 EPYC's Zen kernel is
  Haswell's too). With ``OPENBLAS_CORETYPE=Haswell`` here, the classical controllers' values
  move by up to 2e-8 relative (18 of 3681, in two episodes of lqr and one of mpc; returns by up to
  1e-11), the learned agents' (float32 networks, ``agents.forward``) by a median of 1e-7 and up to
  0.39, the closed loop amplifying float32 rounding. No rounding absorbs the latter.

``quantise`` rounds to ``DIGITS`` (6) significant digits, a relative step of 1e-6 to 1e-5: 50 times
the classical controllers' largest spread. Every per-episode quantity (a return, an IAE, a cost)
is quantised where it is recorded, before any statistic, so every statistic (mean, IQM, bootstrap
interval, P(improvement)) is computed from the same inputs on any CPU, and a near tie (a residual
agent matching its base controller to 1e-11) is an exact tie everywhere. Rounding only the printed
output would not do: a mean that differs in its 11th digit still rounds either way where it sits
on a printed digit's boundary, and a near tie still breaks either way. The statistics are
quantised too, so the JSON holds no 17-digit value and a last-bit difference in how a statistic is
summed (the order of a NumPy partition, which may follow the CPU's SIMD) cannot reach a printed
digit.

The grid has boundaries of its own. A value ``x`` that another CPU computes as ``y`` rounds apart
with probability ``|x - y| / step``, ``step = 10**(floor(log10|x|) - 5)``: ``m d 1e5`` for a relative
difference ``d`` and mantissa ``m`` in [1, 10), on average ``3.9 d 1e5`` (Benford's mantissas): 4e-4
per value at ``d = 1e-9``, 4e-6 at ``1e-11``. Summed over the classical controllers' values measured
above, 0.018 values of ``results/`` are expected to round apart (none did). Such a value moves by
one unit in its 6th digit in the CSV and JSON, and a statistic of it rarely further.
A printed number is rounded twice (to 6 digits, then to its format), so it can be one unit in its
last place away from the unrounded value rounded once, when that value lies within half a 6-digit
step of the format's boundary. The rounding is Python's correctly rounded decimal conversion, the
same on every CPU.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Significant digits every recorded number keeps (a relative step of 1e-6 to 1e-5).
DIGITS = 6


def quantise(x: float, digits: int = DIGITS) -> float:
    """``x`` rounded to ``digits`` significant digits (an exact binary tie to even); inf and NaN as
    they are, -0.0 as 0.0. Idempotent: ``quantise(quantise(x)) == quantise(x)``."""
    if digits < 1:
        raise ValueError(f"digits must be >= 1, got {digits}")
    x = float(x)
    if x == 0.0:
        return 0.0  # one zero: a signed zero would print apart ("-0.0") for the same value
    if not math.isfinite(x):
        return x
    # Formatting rounds the exact binary value once, correctly (no log10, no scaling by 10**k).
    return float(f"{x:.{digits - 1}e}")


def quantise_all(data: Any, digits: int = DIGITS) -> Any:
    """``data`` with every float in it ``quantise``d: through dicts, lists and tuples (a NumPy
    float becomes a float); ints, bools, strings and None as they are."""
    if isinstance(data, (float, np.floating)):
        return quantise(float(data), digits)
    if isinstance(data, dict):
        return {k: quantise_all(v, digits) for k, v in data.items()}
    if isinstance(data, list):
        return [quantise_all(v, digits) for v in data]
    if isinstance(data, tuple):
        return tuple(quantise_all(v, digits) for v in data)
    return data


__all__ = ["DIGITS", "quantise", "quantise_all"]
