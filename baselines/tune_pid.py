"""Grid search behind ``PIDGains``' defaults: ``python -m baselines.tune_pid``.

Each candidate places the nominal closed loop of every channel at a triple pole ``-w``
(``PIDGains.from_bandwidth``) and is scored by the mean episode return of the env's own reward over
a task set that mixes the default random currents, the paper's two scenarios and a strong oblique
current on a perturbed plant, 64 episodes each (fixed seeds, so reruns agree). The grid is printed
best first; the defaults in ``PIDGains`` are its winner.
"""

from __future__ import annotations

import argparse
import itertools
import time
from typing import Any

import gymnasium as gym
import numpy as np

import ubvms_gym  # noqa: F401  (registers the env)
from baselines.controllers import PIDController, PIDGains, resolve_config
from ubvms_gym.cli import ONE_BATCH, check_count
from ubvms_gym.envs.vector import MAX_NUM_ENVS
from ubvms_gym.eval.metrics import episode_return
from ubvms_gym.eval.rollout import rollout

#: Task set of the search: name -> env keywords.
TUNING_TASKS: dict[str, dict[str, Any]] = {
    "default": {},
    "paper_s1": {"scenario": "paper_s1"},
    "paper_s2": {"scenario": "paper_s2"},
    "oblique_0.4_perturbed": {
        "disturbances": [
            {"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.4, "direction": [-3.1416, 3.1416]}
        ],
        "plant_perturbation": 0.2,
        "initial_pose": [[-1.0, 1.0], [-1.0, 1.0], [-3.1416, 3.1416]],
    },
}


def mean_return(gains: PIDGains, task: dict[str, Any], n: int = 64, seed: int = 0) -> float:
    """Mean return of ``n`` episodes of ``task`` (wrench mode, seeds ``seed .. seed + n - 1``) under the PID with ``gains``."""
    venv = gym.make_vec(
        "UBVMS-Station-v0", num_envs=n, vectorization_mode="vector_entry_point", action_mode="wrench", **task
    )
    try:
        trajs = rollout(venv, PIDController(resolve_config(venv), gains), range(seed, seed + n), record=())
    finally:
        venv.close()
    return float(np.mean([episode_return(tr) for tr in trajs]))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=64, help=f"episodes per task and candidate, in [1, {MAX_NUM_ENVS}]")
    args = ap.parse_args(argv)
    try:  # a raw ValueError from the vector env after the first candidate's build, or a NaN mean of none
        check_count("--episodes", args.episodes, MAX_NUM_ENVS, ONE_BATCH)
    except ValueError as exc:
        ap.error(str(exc))
    # Centred on the optimum of a coarser first pass (w_xy 0.4-3, w_psi 1-4, zeta 0.7-1.5,
    # T_t 0.1-4; the return surface is flat within ~5 % around it).
    w_xy = (2.0, 2.5, 3.0)
    w_psi = (3.0, 4.0, 5.0)
    zeta = (0.7, 1.0)
    tracking = (0.025, 0.05, 0.1)  # >= control_period / 2: PIDGains
    rows = []
    t0 = time.perf_counter()
    grid = list(itertools.product(w_xy, w_psi, zeta, tracking))
    for k, (a, b, z, tt) in enumerate(grid):
        g = PIDGains.from_bandwidth(a, b, z, tt)
        scores = [mean_return(g, task, args.episodes) for task in TUNING_TASKS.values()]
        rows.append((float(np.mean(scores)), a, b, z, tt, scores))
        print(f"\r{k + 1}/{len(grid)} candidates", end="", flush=True)
    print(f"\rsearched {len(grid)} candidates in {time.perf_counter() - t0:.0f} s")
    rows.sort(key=lambda r: -r[0])
    print(
        f"{'mean return':>12} {'w_xy':>5} {'w_psi':>5} {'zeta':>4} {'T_t':>4}  "
        + "  ".join(f"{k:>22}" for k in TUNING_TASKS)
    )
    for mean, a, b, z, tt, scores in rows[:15]:
        print(f"{mean:12.3f} {a:5.2f} {b:5.2f} {z:4.1f} {tt:4.2f}  " + "  ".join(f"{s:22.3f}" for s in scores))


if __name__ == "__main__":
    main()
