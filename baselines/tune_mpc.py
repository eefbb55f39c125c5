"""Grid search behind the defaults of ``LQRGains``, ``MPCGains`` and ``DOBCMPCGains``:
``python -m baselines.tune_mpc {lqr,mpc,dobc_mpc}``.

Each candidate is scored by the mean episode return (the env's own reward) over the six ``train_*``
scenarios (never ``test_*``), flipper mode as on the leaderboard, 8 episodes each with seeds
100-107 (fixed, so reruns agree; apart from the leaderboard's 0-9). The grid is printed best first;
the defaults are its winner (what was searched and found: docs/baselines.md).
"""

from __future__ import annotations

import argparse
import itertools
import time
from typing import Any

import numpy as np

import baselines
import ubvms_gym  # noqa: F401  (registers the env)
from ubvms_gym.cli import ONE_BATCH, check_count
from ubvms_gym.envs.vector import MAX_NUM_ENVS
from ubvms_gym.eval.metrics import episode_return
from ubvms_gym.eval.rollout import run
from ubvms_gym.sim import scenarios

#: The searched values per controller: gain -> candidates (the product is the grid). Each is the
#: second pass, centred on the winner of a first one over the other gains (docs/baselines.md):
#: lqr r 0.002-0.01, q_int 50-150, q_uv 10-100; mpc r 0.002-0.005, q_int 50-150, step 2-4, q_rate
#: 0-0.05; dobc_mpc r 0.001-0.005, step 2-4, q_rate 0-0.15, rate_horizon 0-0.5, horizon 10-15.
GRIDS: dict[str, dict[str, tuple[Any, ...]]] = {
    "lqr": {"q_xy": (100.0, 300.0, 1000.0), "r": (0.005, 0.01), "q_int_xy": (150.0,)},
    "mpc": {"q_xy": (100.0, 300.0, 1000.0), "q_rate": (0.0, 0.05), "r": (0.005,), "q_int_xy": (50.0,), "step": (4,)},
    "dobc_mpc": {
        "q_xy": (300.0, 1000.0, 3000.0),
        "q_psi": (100.0, 300.0),
        "r": (0.001, 0.002),
        "q_rate": (0.05,),
        "step": (4,),
        "rate_horizon": (0.5,),
    },
}
#: Gains that follow another one of the grid (x and y integral weights -> the heading's too).
TIED = {"q_int_xy": "q_int_psi"}


def mean_return(name: str, gains: dict[str, Any], n: int = 8, seed: int = 100) -> tuple[float, list[float]]:
    """Mean return over the train scenarios of controller ``name`` with ``gains`` (and per scenario)."""
    per = []
    for scen in scenarios.suite("train"):
        trajs = run(lambda env: baselines.make(name, env, **gains), scen, range(seed, seed + n), record=())
        per.append(float(np.mean([episode_return(tr) for tr in trajs])))
    return float(np.mean(per)), per


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controller", choices=sorted(GRIDS))
    ap.add_argument(
        "--episodes", type=int, default=8, help=f"episodes per scenario and candidate, in [1, {MAX_NUM_ENVS}]"
    )
    args = ap.parse_args(argv)
    try:  # a raw ValueError from the vector env, or a NaN mean of no episode
        check_count("--episodes", args.episodes, MAX_NUM_ENVS, ONE_BATCH)
    except ValueError as exc:
        ap.error(str(exc))
    grid = GRIDS[args.controller]
    rows = []
    t0 = time.perf_counter()
    combos = list(itertools.product(*grid.values()))
    for k, values in enumerate(combos):
        gains = dict(zip(grid, values))
        gains.update({TIED[g]: gains[g] for g in list(gains) if g in TIED})
        mean, per = mean_return(args.controller, gains, args.episodes)
        rows.append((mean, gains, per))
        print(f"\r{k + 1}/{len(combos)} candidates", end="", flush=True)
    print(f"\rsearched {len(combos)} candidates in {time.perf_counter() - t0:.0f} s")
    rows.sort(key=lambda r: -r[0])
    print(f"{'mean return':>12}  gains  (per scenario: {', '.join(scenarios.suite('train'))})")
    for mean, gains, per in rows[:10]:
        print(f"{mean:12.3f}  {gains}  {np.round(per, 2).tolist()}")


if __name__ == "__main__":
    main()
