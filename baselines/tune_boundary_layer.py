"""Grid search behind ``dobc_antsmc_bl``'s boundary layer: ``python -m baselines.tune_boundary_layer``.

Each candidate ``phi`` is the paper's DOBC-ANTSMC (``dobc_antsmc``, the paper's gains) with ``sign(s)``
replaced by ``sat(s / phi)``, scored on the six ``train_*`` scenarios only (never ``test_*``),
seeds ``0 .. episodes - 1`` of each, in the leaderboard's set-up (flipper action mode, the one
rollout ``ubvms_gym.eval.rollout.run``). The surface (mean return per scenario, the mean over
every train episode and the mean chattering) is printed for every candidate in grid order, and
for the limit ``phi -> inf``: for ``|s| < phi`` the switching term is the linear ``eta s / phi``,
so a wider layer only weakens it, and the limit is the law without it (``eta = 0``).

Choice: the mean return rises with ``phi`` all the way to that limit, but flatly (by 0.4 % from
0.5 to 1000), so the argmax sits at the grid's edge and means "no switching term". The rule is
the smallest ``phi`` whose mean return is within ``TOLERANCE`` (0.5 %) of the grid's best: the
narrowest layer that costs nothing measurable, keeping as much of the sliding mode's switching
(finite-time reaching under a disturbance the observer has not caught yet) as the return allows.

Result (``python -m baselines.tune_boundary_layer``, 32 seeds per scenario, 5 s on the 2-core
machine), mean return: ``phi = 0`` (the paper's law) -2.626, 0.03 (an earlier hand-picked value)
-2.051, 0.3 -1.990, **0.5 -1.982** (chosen), 2 -1.978, 1000 -1.975, ``eta = 0`` -1.975. The
default of ``SmoothedSMCGains.boundary_layer`` is this choice.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from functools import partial
from typing import cast

import numpy as np

import baselines
from ubvms_gym.cli import ONE_BATCH, check_count
from ubvms_gym.envs.vector import MAX_NUM_ENVS
from ubvms_gym.eval.metrics import chattering, episode_return
from ubvms_gym.eval.rollout import run
from ubvms_gym.sim import scenarios

#: The default grid of boundary layers (channel units of ``s``: m/s, m/s, rad/s). 0 is the paper's law.
GRID: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.03, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 10.0, 100.0, 1000.0)
#: Relative shortfall of the best mean return that the choice may give up (``choose``).
TOLERANCE = 0.005


def surface(grid: Sequence[float], episodes: int, suite: str = "train") -> list[dict[str, object]]:
    """One row per ``phi`` of ``grid`` and a last one for ``phi = inf`` (``eta = 0``): ``phi``,
    ``mean_return`` (over every episode), ``chattering`` (mean, N/s) and ``per_scenario`` (scenario
    -> mean return), on ``suite``'s scenarios, seeds ``0 .. episodes - 1``. Raises ValueError for
    the test suite (it stays unseen in tuning)."""
    if suite == "test":
        raise ValueError("suite 'test' is held apart: tune on 'train' only")
    names = scenarios.suite(suite)
    rows = []
    candidates = [(float(phi), {"boundary_layer": float(phi)}) for phi in grid] + [(math.inf, {"eta": 0.0})]
    for phi, gains in candidates:
        returns: dict[str, list[float]] = {}
        chat: list[float] = []
        for scen in names:
            trajs = run(
                partial(baselines.make, "dobc_antsmc", **gains),  # (env) -> the controller with these gains
                scen,
                range(episodes),
                record=(),
            )
            returns[scen] = [episode_return(t) for t in trajs]
            chat += [chattering(t) for t in trajs]
        rows.append(
            {
                "phi": float(phi),
                "mean_return": float(np.mean([r for v in returns.values() for r in v])),
                "chattering": float(np.mean(chat)),
                "per_scenario": {s: float(np.mean(v)) for s, v in returns.items()},
            }
        )
    return rows


def choose(rows: list[dict[str, object]], tolerance: float = TOLERANCE) -> float:
    """The smallest finite ``phi`` whose mean return is within ``tolerance`` (relative) of the best
    row's (the ``eta = 0`` limit included in the best, never chosen)."""
    top = max(float(r["mean_return"]) for r in rows)  # type: ignore[arg-type]
    ok = [float(r["phi"]) for r in rows if math.isfinite(r["phi"]) and r["mean_return"] >= top - tolerance * abs(top)]  # type: ignore[arg-type,operator]
    if not ok:
        raise ValueError(f"no finite boundary layer within {tolerance:.1%} of the best mean return {top:.4f}")
    return min(ok)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.tune_boundary_layer", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--episodes",
        type=int,
        default=32,
        help=f"seeds per train scenario and candidate (default 32), in [1, {MAX_NUM_ENVS}]",
    )
    ap.add_argument("--grid", type=float, nargs="+", default=list(GRID), help="boundary layers to try (>= 0)")
    args = ap.parse_args(argv)
    try:
        check_count("--episodes", args.episodes, MAX_NUM_ENVS, ONE_BATCH)
    except ValueError as exc:
        ap.error(str(exc))
    bad = [g for g in args.grid if not g >= 0.0 or not np.isfinite(g)]
    if bad:
        ap.error(f"--grid values must be finite and >= 0, got {bad}")
    t0 = time.perf_counter()
    rows = surface(args.grid, args.episodes)
    print(
        f"searched {len(rows)} boundary layers on the train suite, {args.episodes} seeds each, in {time.perf_counter() - t0:.0f} s"
    )
    names = list(cast(dict, rows[0]["per_scenario"]))
    print(
        f"{'phi':>6} {'mean return':>12} {'chattering':>10}  "
        + "  ".join(f"{n.removeprefix('train_'):>14}" for n in names)
    )
    for r in rows:
        per = r["per_scenario"]
        print(
            f"{r['phi']:6.3f} {r['mean_return']:12.4f} {r['chattering']:10.1f}  "
            + "  ".join(f"{per[n]:14.4f}" for n in names)  # type: ignore[index]
        )
    print(f"chosen boundary_layer (smallest within {TOLERANCE:.1%} of the best): {choose(rows):g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
