"""Mean return and wrench ripple of ``dobc_mpc`` and ``dobc_mpc_ripple`` on the flipper track.

    python -m baselines.ripple_study --suite train --seeds 20000 20010

Each episode runs in ``UBVMS-Station-<scenario>-v0`` with the flipper track's interface
(``action_mode="flipper"``, ``thrust_model="flapping"``), as the leaderboard's flipper track runs it.
The ripple is measured from the env's ``info["wrench"]`` (``wrench_ripple``): the step wrench's
deviation from its 5-step moving average, which removes the 2f ripple's period exactly and leaves
it out of the slow control. Prints one markdown table.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import baselines
from ubvms_gym.cli import SEED_RANGE
from ubvms_gym.sim import scenarios
from ubvms_gym.sim.params import NOMINAL_FLIPPERS

CONTROLLERS = ("dobc_mpc", "dobc_mpc_ripple")
TRACK: dict[str, Any] = {"action_mode": "flipper", "thrust_model": "flapping"}

#: The most seeds ``--seeds`` may span (single-env episodes: 1,000 take tens of minutes).
MAX_SEEDS = 1000


def wrench_ripple(wrench: np.ndarray, cap: np.ndarray) -> float:
    """RMS over an episode's steps of the step wrench over capacity (T, 3) minus its centred 5-step
    moving average (one period of the 2f ripple at 2 Hz and 0.05 s), summed over the axes."""
    w = wrench / cap
    if w.shape[0] < 5:
        return 0.0
    kernel = np.ones(5) / 5.0
    slow = np.stack([np.convolve(w[:, k], kernel, mode="valid") for k in range(3)], axis=1)
    return float(np.sqrt(((w[2:-2] - slow) ** 2).sum(axis=1).mean()))


def episode(name: str, scenario: str, seed: int) -> tuple[float, float]:
    """(return, ``wrench_ripple``) of one episode."""
    env = gym.make(f"UBVMS-Station-{scenario}-v0", **TRACK)
    ctrl = baselines.make(name, env)
    obs, _ = env.reset(seed=seed)
    total, wrench, start = 0.0, [], True
    while True:
        action, _ = ctrl.predict(obs, episode_start=np.array([start]))
        start = False
        obs, rew, term, trunc, info = env.step(action)
        total += float(rew)
        wrench.append(np.asarray(info["wrench"], dtype=np.float64))
        if term or trunc:
            return total, wrench_ripple(np.array(wrench), NOMINAL_FLIPPERS.wrench_capacity())


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    station = [
        s
        for s in scenarios.SUITES
        if all(scenarios.load(n).get("task", "station") == "station" for n in scenarios.suite(s))
    ]
    parser.add_argument("--suite", default="train", choices=station, help="a station suite (the flipper track's task)")
    parser.add_argument("--seeds", type=int, nargs=2, default=(20000, 20010), help="first and one past the last")
    args = parser.parse_args(argv)
    first, stop = args.seeds
    low, high = SEED_RANGE
    if not low <= first < stop <= high + 1:  # an empty range printed a table of NaN; a negative seed a traceback
        parser.error(f"--seeds FIRST STOP must satisfy {low} <= FIRST < STOP <= {high + 1}, got {first} {stop}")
    if stop - first > MAX_SEEDS:  # each seed is an episode per controller and scenario, one at a time
        parser.error(f"--seeds FIRST STOP: at most {MAX_SEEDS} seeds, got {stop - first}")
    seeds = range(first, stop)
    names = scenarios.suite(args.suite)
    res = {(c, s): [episode(c, s, k) for k in seeds] for c in CONTROLLERS for s in names}
    print(
        f"suite {args.suite}, seeds {seeds.start}..{seeds.stop - 1}; mean return (wrench ripple over capacity, RMS)\n"
    )
    print("| scenario | " + " | ".join(CONTROLLERS) + " | return change |")
    print("|---|" + "---|" * (len(CONTROLLERS) + 1))
    for s in [*names, "mean"]:
        rows = (
            [res[(c, s)] for c in CONTROLLERS]
            if s != "mean"
            else [sum((res[(c, n)] for n in names), []) for c in CONTROLLERS]
        )
        ret = [np.mean([r for r, _ in x]) for x in rows]
        rip = [np.mean([q for _, q in x]) for x in rows]
        cells = [f"{r:.4g} ({q:.3f})" for r, q in zip(ret, rip)]
        print(f"| {s} | " + " | ".join(cells) + f" | {100 * (ret[1] - ret[0]) / abs(ret[0]):+.1f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
