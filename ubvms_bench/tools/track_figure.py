"""The tracking figures: the DOBC against the ANTSMC alone on the 2 m circle under a current.

    ubvms-track-figure [--out docs/tracking] [--seeds 0 1 2] [--steps 1260] [--start 10]

``dobc_antsmc`` (the paper's DOBC-ANTSMC) and ``antsmc`` (the same sliding-mode law without the
observer) follow the default reference of ``UBVMS-Track-v0``, the 2 m circle at 0.2 m/s (one lap is
62.8 s, so 1260 steps of 0.05 s), under a constant 0.3 m/s current whose direction is drawn per seed
in [-pi, pi]; the start pose is the env's default draw (an offset of up to 0.2 m and 0.2 rad from the
reference's start), flipper actions, the fal thrust model. Each runs once with its feedforward
(``feedforward=True``, the default) and once without. Every episode comes from the project's rollout
(``ubvms_gym.eval.rollout.rollout`` on the native vector env, all seeds in one batch) and every number
from ``ubvms_gym.eval.metrics``.

Writes, as one set (``ubvms_gym.io.result_set``: built beside ``--out`` and swapped in whole):

- ``current.png``: both controllers with their feedforward, the paths against the reference and |e_xy|
  over time (``ubvms_gym.viz.plotting.plot_tracking``);
- ``feedforward.png``: the same, each controller with and without its feedforward;
- ``frame.png``: a rendered frame of ``antsmc`` (with feedforward) on the first seed at ``FRAME_TIME``
  (or the last step): its offset from the reference shows the target outline beside the vehicle;
- ``errors.md``: the table of RMS and maximum errors, mean and worst over the seeds;
- ``errors.json``: every number of the table, per seed.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
from PIL import Image

import baselines
from ubvms_gym import TRACK_ENV_ID
from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.eval import metrics
from ubvms_gym.eval.rollout import rollout
from ubvms_gym.eval.rounding import quantise
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.io import atomic_write, check_result_folder, result_set, strict_json
from ubvms_gym.sim import TaskConfig
from ubvms_gym.viz.plotting import plot_tracking

OUTPUTS = ("current.png", "feedforward.png", "frame.png", "errors.md", "errors.json")
REFERENCE = {"type": "circle", "radius": 2.0, "speed": 0.2}  # the env's default circle
CURRENT = [
    {"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.3, "direction": [-math.pi, math.pi]}
]
SEEDS = (0, 1, 2)
DT = TaskConfig.build(task="track").control_period  # s, the env's default control period
STEPS = 1260  # 63 s: one lap (2 pi 2 m / 0.2 m/s = 62.8 s)
#: The most steps ``--steps`` may ask for: 1000 s, about 16 laps. Every step of every episode is kept
#: (about 0.7 kB per seed and entrant), so 20,000 steps are about 170 MB for the default three seeds;
#: ``--steps 100000000000`` grew without bound (3 GB before it was stopped).
MAX_STEPS = 20_000
START = 10.0  # s: the steady window starts after the approach from the drawn start offset
FRAME_TIME = 20.0  # s: the rendered frame
SETTING = (f"{REFERENCE['radius']:g} m circle at {REFERENCE['speed']:g} m/s under a constant "
           f"{CURRENT[0]['magnitude']:g} m/s current")  # fmt: skip
#: Entrant label -> (baselines.make name, feedforward gain, colour).
ENTRANTS: dict[str, tuple[str, bool, str]] = {
    "dobc_antsmc": ("dobc_antsmc", True, "#1f77b4"),
    "antsmc": ("antsmc", True, "#d62728"),
    "dobc_antsmc, no feedforward": ("dobc_antsmc", False, "#7fb8e0"),
    "antsmc, no feedforward": ("antsmc", False, "#f09a9a"),
}
#: Metric key -> (column heading, function of (trajectory, start)); errors in m.
COLUMNS: dict[str, tuple[str, Any]] = {
    "rms_pos": ("RMS \\|e_xy\\|, whole episode", lambda tr, start: metrics.rms_position(tr)),
    "rms_steady": ("RMS \\|e_xy\\|", lambda tr, start: metrics.rms_position(tr, start=start)),
    "max_track": ("max \\|e_xy\\|", lambda tr, start: metrics.max_tracking_error(tr, start=start)),
    "rms_along": ("RMS along-track", lambda tr, start: metrics.rms_along_track(tr, start=start)),
    "rms_cross": ("RMS cross-track", lambda tr, start: metrics.rms_cross_track(tr, start=start)),
}


def episodes(name: str, feedforward: bool, seeds: Sequence[int], steps: int) -> list[Trajectory]:
    """One episode per seed of controller ``name`` on the circle under the current (one batch)."""
    venv = gym.make_vec(TRACK_ENV_ID, num_envs=len(seeds), vectorization_mode="vector_entry_point", threads=False,
                        reference=REFERENCE, disturbances=CURRENT, max_episode_steps=steps)  # fmt: skip
    try:
        return rollout(venv, baselines.make(name, venv, feedforward=feedforward), list(seeds), entrant=name)
    finally:
        venv.close()


def frame(name: str, seed: int, steps: int) -> np.ndarray:
    """The rendered frame (480, 640, 3) of controller ``name`` after ``steps`` steps (rendered every
    step, so the frame has its trail), on the episode of ``seed`` as in ``episodes``."""
    env = gym.make(TRACK_ENV_ID, render_mode="rgb_array", reference=REFERENCE, disturbances=CURRENT,
                   max_episode_steps=steps)  # fmt: skip
    frames: list[np.ndarray] = []
    try:
        rollout(
            env,
            baselines.make(name, env),
            [seed],
            on_step=lambda k, obs, info: frames.append(cast(np.ndarray, env.render())),
        )
    finally:
        env.close()
    return frames[-1]


def scores(trajs: Sequence[Trajectory], start: float) -> dict[str, list[float]]:
    """Each metric of ``COLUMNS`` per episode (m, ``quantise``d: ``ubvms_gym.eval.rounding``), plus
    ``terminated`` (1.0 if it ended early)."""
    out = {key: [quantise(fn(tr, start)) for tr in trajs] for key, (_, fn) in COLUMNS.items()}
    out["terminated"] = [metrics.failed(tr) for tr in trajs]
    return out


def table(results: dict[str, dict[str, list[float]]], seeds: Sequence[int], steps: int, start: float) -> str:
    """The markdown of ``errors.md``: a row per entrant, each error in mm as mean (worst) over the seeds."""
    lines = [
        "<!-- generated by ubvms-track-figure; do not edit by hand -->",
        f"The {SETTING} (direction drawn per seed), seeds "
        f"{list(seeds)}, {steps} steps ({steps * DT:g} s). Errors in mm, mean over the seeds (worst seed); "
        f"all but the first column from t = {start:g} s. From `ubvms_gym.eval.metrics`.",
        "",
        "| entrant | " + " | ".join(head for head, _ in COLUMNS.values()) + " | ended early |",
        "|---|" + "---:|" * len(COLUMNS) + "---:|",
    ]
    for label, res in results.items():
        cells = [f"{1e3 * sum(res[k]) / len(res[k]):.2f} ({1e3 * max(res[k]):.2f})" for k in COLUMNS]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {int(sum(res['terminated']))} of {len(seeds)} |")
    return "\n".join(lines) + "\n"


def make_figures(
    out: str | Path = "docs/tracking", seeds: Sequence[int] = SEEDS, steps: int = STEPS, start: float = START
) -> dict[str, dict[str, list[float]]]:
    """Run every entrant of ``ENTRANTS`` on ``seeds`` for ``steps`` steps, write ``OUTPUTS`` to ``out``
    as one set and return the metrics per entrant (label -> metric -> value per seed, m)."""
    trajs: dict[str, list[Trajectory]] = {}
    for k, (label, (name, feedforward, _)) in enumerate(ENTRANTS.items()):
        print(f"[{k + 1}/{len(ENTRANTS)}] {label}: {len(seeds)} seeds x {steps} steps", flush=True)
        trajs[label] = episodes(name, feedforward, seeds, steps)
    results = {label: scores(trs, start) for label, trs in trajs.items()}
    colors = {label: c for label, (_, _, c) in ENTRANTS.items()}
    shown = ("dobc_antsmc", "antsmc")
    each = f"{len(seeds)} seed{'s' if len(seeds) > 1 else ''}, its direction drawn per seed"
    figures = {
        "current.png": (
            {k: trajs[k] for k in shown},
            f"DOBC-ANTSMC and ANTSMC alone on the {SETTING} ({each})",
        ),
        "feedforward.png": (
            trajs,
            f"With and without the feedforward of the reference (eq. 9-11), same current ({each})",
        ),
    }
    markdown = table(results, seeds, steps, start)
    picture = frame("antsmc", seeds[0], min(steps, round(FRAME_TIME / DT)))
    with result_set(out, OUTPUTS) as stage:
        Image.fromarray(picture).save(stage / "frame.png")
        for name, (groups, title) in figures.items():
            plot_tracking(groups, stage / name, title=title, colors=colors)
        atomic_write(stage / "errors.md", markdown)
        payload = {"seeds": list(seeds), "steps": steps, "start": start, "unit": "m", "results": results}
        atomic_write(stage / "errors.json", strict_json(payload))
    print(markdown, end="")
    return results


@exits_on_write_failure("track_figure.py")
def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exits 2 with argparse's message on a bad value."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs/tracking", help="output folder (replaced whole)")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS), help="reset seeds (>= 0)")
    parser.add_argument("--steps", type=int, default=STEPS, help=f"control steps per episode, in [1, {MAX_STEPS}]")
    parser.add_argument("--start", type=float, default=START, help="start of the steady window, s (>= 0)")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error(f"argument --steps: must be >= 1, got {args.steps}")
    if args.steps > MAX_STEPS:
        parser.error(f"argument --steps: must be <= {MAX_STEPS} (MAX_STEPS, 1000 s), got {args.steps}")
    if any(s < 0 for s in args.seeds):
        parser.error(f"argument --seeds: must be >= 0, got {args.seeds}")
    if len(set(args.seeds)) != len(args.seeds):
        parser.error(f"argument --seeds: repeated seed in {args.seeds}")
    if not (math.isfinite(args.start) and 0.0 <= args.start < DT * args.steps):
        parser.error(f"argument --start: must be in [0, {DT * args.steps:g}) s (the episode), got {args.start}")
    try:
        check_result_folder(args.out, OUTPUTS)
    except ValueError as exc:  # the message names the folder and what is wrong with it
        parser.error(f"argument --out: {exc}")
    make_figures(args.out, args.seeds, args.steps, args.start)
    return 0


if __name__ == "__main__":
    sys.exit(main())
