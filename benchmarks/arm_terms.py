"""Cost of the arm's coupled dynamics per env and call, by part, against the vehicle alone, for
docs/manipulator.md ("Speed").

    PYTHONPATH=. python benchmarks/arm_terms.py [--envs 4096] [--repeats 5]

Each row is one compiled loop over ``--envs`` random states (structure of arrays, so that LLVM may
vectorise it as the kernel's lane loops), serial; it prints the median over repeats of ns per env
and call. The rows: ``arm.arm_accel_terms`` whole (the joint part at q and at stow, the nu part,
the solve), not vectorised; the joint part ``arm.arm_joint_terms`` with the 3x3 inverse; the
kernel's own passes on one block's scratch (``LANES`` envs, repeated to ``--envs``): the joint pass,
which the kernel runs once per distinct RK4 stage time (2 x substeps + 1 per step), and the RK4
stage pass with the nu part (``arm.arm_nu_terms``, ``arm.arm_delta``), which it runs at every stage
(4 x substeps); and ``physics.body_accel_terms``, the vehicle alone's stage. Ratios between rows are the result: an
absolute ns depends on the machine and its load.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

from ubvms_gym.sim import arm, kernel, physics
from ubvms_gym.sim.params import NOMINAL_ARM, NOMINAL_PLANT


@njit(cache=True)
def _loop_arm(x, out, p, s):
    for i in range(x.shape[1]):
        r = arm.arm_accel_terms(
            x[0, i], x[1, i], x[2, i], x[3, i], x[4, i], x[5, i], x[6, i], x[7, i], x[8, i], x[9, i], x[10, i],
            x[11, i], x[12, i], x[13, i], x[14, i], p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8],
            s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13], s[14], s[15],
            s[16], s[17], s[18],
        )  # fmt: skip
        out[0, i], out[1, i], out[2, i] = r[0], r[1], r[2]


@njit(cache=True, error_model="numpy")
def _loop_joint(x, out, p, s):
    for i in range(x.shape[1]):
        j = arm.arm_joint_terms(x[6, i], x[7, i], x[8, i], x[9, i], x[10, i], x[11, i], x[12, i], x[13, i], x[14, i],
                                s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[14])  # fmt: skip
        # The kernel also inverts M0 + dM here, once per stage time.
        v = arm.sym3_inverse(p[0] + j[0], j[1], j[2], p[1] + j[3], j[4], p[2] + j[5])
        out[0, i], out[1, i], out[2, i] = j[20] + v[0], j[44], j[49]


@njit(cache=True)
def _kernel_passes(lane, tab, blocks, geo, zm, kd, sg, which):
    """The kernel's own passes on one block's scratch, ``blocks`` times: ``which`` 0 the joint
    part at a midpoint (``kernel._arm_joints_stage``), 1 an RK4 stage (``kernel._arm_stage``)."""
    for _ in range(blocks):
        if which == 0:
            kernel._arm_joints_stage(lane, 0.0, 0.002, geo, zm)
        else:
            kernel._arm_stage(lane, tab, 0, 6 * kernel.LANES, 0.004, 0.02, kd, sg, 1)


@njit(cache=True)
def _loop_vehicle(x, out, p, s):
    for i in range(x.shape[1]):
        r = physics.body_accel_terms(x[0, i], x[1, i], x[2, i], x[3, i], x[4, i], x[5, i], p[0], p[1],
                                     1.0 / p[0], 1.0 / p[1], 1.0 / p[2], p[3], p[4], p[5], p[6], p[7], p[8])  # fmt: skip
        out[0, i], out[1, i], out[2, i] = r[0], r[1], r[2]


def _block(x: np.ndarray) -> tuple:
    """A block's lane scratch for ``_kernel_passes``: the first ``LANES`` random states, the nominal
    plant and arm, and reaches under way (start 0.5 s, 2 s long, the next at 9 s)."""
    n = kernel.LANES
    rng = np.random.default_rng(1)
    lane = rng.normal(0.0, 0.3, kernel.N_FIELDS_ARM * n)
    p = NOMINAL_PLANT.as_array()
    for f, value in ((kernel.F_M1, p[0]), (kernel.F_M2, p[1]), (kernel.F_AM6, p[2]), (kernel.F_IM1, 1.0 / p[0]),
                     (kernel.F_IM2, 1.0 / p[1]), (kernel.F_IM6, 1.0 / p[2]), (kernel.F_AT, 1.0),
                     (kernel.F_AQ + 6, 0.5), (kernel.F_AQ + 7, 2.0), (kernel.F_AQ + 11, 9.0), (kernel.F_AQ + 12, 2.0),
                     (kernel.F_APM, 1.0), (kernel.F_AKDP, 0.1)):  # fmt: skip
        lane[f * n : (f + 1) * n] = value
    for j, f in enumerate((kernel.F_U, kernel.F_V, kernel.F_R)):
        lane[f * n : (f + 1) * n] = x[j, :n]
    a = NOMINAL_ARM.as_array()
    geo = tuple(float(a[i]) for i in (arm.A_MX, arm.A_MY, arm.A_L1, arm.A_L2, arm.A_L3, arm.A_M1, arm.A_M2,
                                      arm.A_M3, arm.A_MA1, arm.A_MA2, arm.A_MA3))  # fmt: skip
    z = arm.arm_joint_terms(*a[[arm.A_S1, arm.A_S2, arm.A_S3]], *np.zeros(6), *geo, 0.0)
    tab = rng.normal(0.0, 0.01, 3 * 6 * n)
    kd = tuple(float(a[i]) for i in (arm.A_KD1, arm.A_KD2, arm.A_KD3))
    _kernel_passes(lane, tab, 1, geo, z[:6], kd, arm.stow_geometry(z), 0)  # fill slot 1
    return lane, tab, geo, z[:6], kd, arm.stow_geometry(z)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=5)
    opts = parser.parse_args()
    if opts.envs < 1 or opts.repeats < 1:
        parser.error(f"--envs and --repeats must be >= 1, got {opts.envs} and {opts.repeats}")
    x = np.ascontiguousarray(np.random.default_rng(0).normal(0.0, 0.3, (opts.envs, 15)).T)
    out = np.zeros((3, opts.envs))
    p = NOMINAL_PLANT.as_array()
    s = np.array(arm.arm_scalars(NOMINAL_ARM.replace(payload_mass=1.0)))
    block = _block(x)
    blocks = max(1, opts.envs // kernel.LANES)
    loops = (
        ("arm_accel_terms (whole)", lambda: _loop_arm(x, out, p, s)),
        ("arm_joint_terms + 3x3 inverse (joint part)", lambda: _loop_joint(x, out, p, s)),
        ("kernel._arm_joints_stage (the kernel's joint pass, per stage time)", lambda: _kernel_passes(*block[:2], blocks, *block[2:], 0)),
        ("kernel._arm_stage (the kernel's RK4 stage pass with the nu part)", lambda: _kernel_passes(*block[:2], blocks, *block[2:], 1)),
        ("body_accel_terms (vehicle alone)", lambda: _loop_vehicle(x, out, p, s)),
    )  # fmt: skip
    for name, loop in loops:
        loop()  # compile
        times = []
        for _ in range(opts.repeats):
            t = time.perf_counter()
            for _ in range(20):
                loop()
            times.append((time.perf_counter() - t) / (20 * blocks * kernel.LANES) * 1e9)
        print(f"{name}: {statistics.median(times):.1f} ns per env and call (median of {opts.repeats})")


if __name__ == "__main__":
    main()
