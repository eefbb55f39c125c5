"""A short demo rollout: ``python -m ubvms_gym.demo`` prints one episode's summary per action mode."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

import ubvms_gym  # noqa: F401


def main(argv: Sequence[str] | None = None) -> None:
    """Run the demo; it takes no arguments but ``--help`` (an unknown one exits 2 naming it)."""
    argparse.ArgumentParser(prog="python -m ubvms_gym.demo", description=__doc__).parse_args(argv)
    for mode in ("flipper", "wrench"):
        env = gym.make("UBVMS-Station-v0", action_mode=mode)
        obs, info = env.reset(seed=0)
        total, steps = 0.0, 0
        while True:
            obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
            total, steps = total + float(r), steps + 1
            if term or trunc:
                break
        err = float(np.hypot(*info["pose_error"][:2]))
        print(
            f"{mode:8s} zero action: {steps} steps, return {total:.3f}, final position error {err:.3f} m, "
            f"current {np.hypot(*info['disturbance'][:2]):.3f} m/s"
        )


if __name__ == "__main__":
    main()
