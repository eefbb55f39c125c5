"""How sharp the random waypoint curves are: the draw of ``ubvms_gym.sim.paths`` (one waypoint per
sector) against waypoints uniform in the box (ordered by angle about their mean, the same
chord-length periodic spline, built with SciPy), for the numbers in docs/tracking.md.

ubvms-waypoint-shapes [--episodes 1500] [--seed 0]

Per waypoint count: percentiles over episodes of the slowest speed as a fraction of the bound, the
tightest turn radius (m) and the largest |psi_d''| (rad/s^2, path heading), each over one lap
sampled at 4000 points. Box [[-2, 2], [-1.5, 1]] m, speed bound 0.3 m/s.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.interpolate import CubicSpline

from ubvms_gym.cli import SEED_RANGE, exits_on_write_failure, int_in
from ubvms_gym.sim import paths

BOX = ((-2.0, 2.0), (-1.5, 1.0))
SPEED = 0.3
SAMPLES = 4000
#: The most episodes ``--episodes`` may ask for: each is a 4000-sample lap (under 1 ms) and its three
#: numbers are kept per draw and count, so 100,000 take minutes; 1e11 ran without end.
MAX_EPISODES = 100_000


def _shape(vel: np.ndarray, acc: np.ndarray, ddpsi: np.ndarray) -> tuple[float, float, float]:
    """(slowest speed / bound, tightest turn radius m, largest |psi''| rad/s^2) from samples of the
    velocity and acceleration (n, 2) and psi'' (n,)."""
    speed = np.hypot(vel[:, 0], vel[:, 1])
    turn = np.abs(vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0])  # curvature = turn / speed^3
    return speed.min() / SPEED, float(np.min(speed**3 / np.maximum(turn, 1e-300))), float(np.abs(ddpsi).max())


def sectors(count: int, rng: np.random.Generator) -> tuple[float, float, float]:
    """One episode of the package's draw, evaluated by the compiled functions."""
    spec = {"type": "waypoints", "count": count, "box": [list(b) for b in BOX], "speed": SPEED}
    codes, _, _ = paths.compile_reference(spec)
    row = paths.draw_row(spec, rng.random(paths.N_UNIFORMS))[None, :]
    out = paths.reference_series(codes[0], codes[1], row, 0, np.linspace(0.0, row[0, paths.H_PERIOD], SAMPLES))
    return _shape(out[:, 3:5], out[:, 6:8], out[:, 8])


def uniform(count: int, rng: np.random.Generator) -> tuple[float, float, float]:
    """One episode with waypoints uniform in the box, timed so the sampled top speed is the bound."""
    pts = np.stack([rng.uniform(*BOX[0], count), rng.uniform(*BOX[1], count)], axis=1)
    centre = pts.mean(axis=0)
    pts = pts[np.argsort(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]))]
    knots = np.r_[0.0, np.cumsum(np.hypot(*(np.roll(pts, -1, axis=0) - pts).T))] / SPEED
    spline = CubicSpline(knots, np.vstack([pts, pts[:1]]), bc_type="periodic")
    t = np.linspace(0.0, knots[-1], SAMPLES)
    s = np.hypot(*spline(t, 1).T).max() / SPEED  # t -> s t makes the top speed the bound
    vel, acc, jerk = spline(t, 1) / s, spline(t, 2) / s**2, spline(t, 3) / s**3
    # psi'' = (N' D - N D') / D^2 as in paths.reference_terms, N = x' y'' - y' x'', D = |x'|^2
    num, den = vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0], np.sum(vel**2, axis=1)
    ddpsi = (vel[:, 0] * jerk[:, 1] - vel[:, 1] * jerk[:, 0]) / den - num / den * 2 * np.sum(vel * acc, axis=1) / den
    return _shape(vel, acc, ddpsi)


@exits_on_write_failure("waypoint_shapes.py")
def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=1500, help=f"episodes per draw and count, in [1, {MAX_EPISODES}]")
    p.add_argument("--seed", type=int_in(*SEED_RANGE), default=0, help="the generator's seed")
    args = p.parse_args(argv)
    if args.episodes < 1:  # the percentiles of no episode were a raw IndexError after the header
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.episodes > MAX_EPISODES:
        p.error(f"--episodes must be <= {MAX_EPISODES} (MAX_EPISODES), got {args.episodes}")
    print("| draw | count | slowest / bound: 1st, 5th, 50th % | tightest radius (m): 50th, 5th, 1st % "
          "| largest abs psi'' (rad/s^2): 50th, 95th, 99th % |")  # fmt: skip
    print("|---|---|---|---|---|")
    for name, draw in (("sectors", sectors), ("uniform", uniform)):
        for count in (3, 5, 8):
            rng = np.random.default_rng(args.seed)
            rows = np.array([draw(count, rng) for _ in range(args.episodes)])
            slow = np.percentile(rows[:, 0], [1, 5, 50])
            radius = np.percentile(rows[:, 1], [50, 5, 1])
            turn = np.percentile(rows[:, 2], [50, 95, 99])
            print(f"| {name} | {count} | {', '.join(f'{v:.3f}' for v in slow)} | "
                  f"{', '.join(f'{v:.3g}' for v in radius)} | {', '.join(f'{v:.3g}' for v in turn)} |")  # fmt: skip


if __name__ == "__main__":
    main()
