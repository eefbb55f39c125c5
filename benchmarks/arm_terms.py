"""Cost of the arm's coupled dynamics per env and call, against the vehicle alone, for
docs/manipulator.md ("What is left": the kernel's budget).

    PYTHONPATH=. python benchmarks/arm_terms.py [--envs 4096] [--repeats 5]

One compiled loop over ``--envs`` random states calls ``arm.arm_accel_terms`` (or
``physics.body_accel_terms``) once per env, serial; prints the median over repeats of ns per call.
The kernel calls it once per RK4 stage, so an env-step costs about 4 x substeps x this.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

from ubvms_gym.sim import arm, physics
from ubvms_gym.sim.params import NOMINAL_ARM, NOMINAL_PLANT


@njit(cache=True)
def _loop_arm(x, out, p, s):
    for i in range(x.shape[0]):
        r = arm.arm_accel_terms(
            x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7], x[i, 8], x[i, 9], x[i, 10],
            x[i, 11], x[i, 12], x[i, 13], x[i, 14], p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8],
            s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13], s[14], s[15],
            s[16], s[17], s[18],
        )  # fmt: skip
        out[i, 0], out[i, 1], out[i, 2] = r[0], r[1], r[2]


@njit(cache=True)
def _loop_vehicle(x, out, p, s):
    for i in range(x.shape[0]):
        r = physics.body_accel_terms(x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], p[0], p[1],
                                     1.0 / p[0], 1.0 / p[1], 1.0 / p[2], p[3], p[4], p[5], p[6], p[7], p[8])  # fmt: skip
        out[i, 0], out[i, 1], out[i, 2] = r[0], r[1], r[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=5)
    opts = parser.parse_args()
    if opts.envs < 1 or opts.repeats < 1:
        parser.error(f"--envs and --repeats must be >= 1, got {opts.envs} and {opts.repeats}")
    x = np.random.default_rng(0).normal(0.0, 0.3, (opts.envs, 15))
    out = np.zeros((opts.envs, 3))
    p = NOMINAL_PLANT.as_array()
    s = np.array(arm.arm_scalars(NOMINAL_ARM.replace(payload_mass=1.0)))
    for name, loop in (("arm_accel_terms", _loop_arm), ("body_accel_terms (vehicle alone)", _loop_vehicle)):
        loop(x, out, p, s)  # compile
        times = []
        for _ in range(opts.repeats):
            t = time.perf_counter()
            for _ in range(20):
                loop(x, out, p, s)
            times.append((time.perf_counter() - t) / (20 * opts.envs) * 1e9)
        print(f"{name}: {statistics.median(times):.1f} ns per env and call (median of {opts.repeats})")


if __name__ == "__main__":
    main()
