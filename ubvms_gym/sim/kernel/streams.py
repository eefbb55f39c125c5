"""Random streams: one splitmix64 stream per env (``EnvState.rng``), so a sub-env of the vector env
and a single env seeded alike draw the same numbers.
"""

from __future__ import annotations

import math

import numpy as np

from ubvms_gym.sim.jit import inner_njit
from ubvms_gym.sim.physics import (
    TWO_PI,
    sincos,
)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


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
