"""What a reach does to the vehicle: the arm's peak wrench and the shift of the system's centre of
mass for minimum-jerk reaches from stow, with and without a 2 kg payload, for docs/manipulator.md.

ubvms-arm-reach [--samples 301]

The wrench is ``arm.accel_with_arm``'s, with the vehicle at rest (nu = 0, tau = 0) at each sample of
the reach: the instantaneous load the arm puts on a hull that is held still (N, N, N m, body frame).
The centre of mass is the system's at the end of the reach (earth frame, m; the vehicle at the
origin, heading 0).
"""

from __future__ import annotations

import argparse

import numpy as np

from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.sim import arm
from ubvms_gym.sim.params import NOMINAL_ARM

#: The most samples per reach ``--samples`` may ask for (1e11 asked numpy for 745 GiB).
MAX_SAMPLES = 100_000
#: Reach targets (q1, q2, q3, q4), rad: straight ahead at shoulder height, and yawed to port with the forearm raised.
TARGETS = {"ahead": (0.0, 0.0, 0.0, 0.0), "to port": (1.2, -0.3, 0.9, 0.0)}


def peak_wrench(target: tuple[float, ...], duration: float, payload: float, samples: int) -> np.ndarray:
    """Largest |w| per axis over a reach from stow to ``target`` in ``duration`` s (N, N, N m)."""
    a = NOMINAL_ARM.replace(payload_mass=payload)
    peak = np.zeros(3)
    for t in np.linspace(0.0, duration, samples):
        prof = np.array([arm.min_jerk(s, g, duration, t) for s, g in zip(NOMINAL_ARM.stow, target)])
        _, w = arm.accel_with_arm((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), prof[:, 0], prof[:, 1], prof[:, 2], arm=a)
        peak = np.maximum(peak, np.abs(w))
    return peak


@exits_on_write_failure("arm_reach.py")
def main(argv: list[str] | None = None) -> None:
    """Print the peak arm wrench of each reach (``argv``: the command line's, default ``sys.argv``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=301, help="samples per reach (default 301)")
    opts = parser.parse_args(argv)
    if not 3 <= opts.samples <= MAX_SAMPLES:
        parser.error(f"--samples must be in [3, {MAX_SAMPLES}], got {opts.samples}")
    print(
        "| target (q1, q2, q3) rad | duration s | payload kg | peak abs w_u, w_v, w_r (N, N, N m) | centre of mass x, y (m) |"
    )
    print("|---|---|---|---|---|")
    for name, target in TARGETS.items():
        for duration in (1.0, 3.0):
            for payload in (0.0, 2.0):
                w = peak_wrench(target, duration, payload, opts.samples)
                com = arm.system_com(
                    0.0, 0.0, 0.0, *target[:3], NOMINAL_ARM.replace(payload_mass=payload).as_array()[None], 0
                )
                print(f"| {name} {target[:3]} | {duration:g} | {payload:g} | {w[0]:.3g}, {w[1]:.3g}, {w[2]:.3g} | "
                      f"{com[0]:.4f}, {com[1]:.4f} |")  # fmt: skip


if __name__ == "__main__":
    main()
