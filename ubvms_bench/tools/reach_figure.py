"""The reach figure: the arm's reaches with a payload pick-up under ANTSMC, DOBC and DOBC with arm feedforward.

    ubvms-reach-figure [--out docs/manipulator] [--seeds 0 1 2] [--steps 180]

``UBVMS-Intervention-v0`` holds station at the origin from a start on the target (no offset), with
no current or other disturbance, so every deviation is the arm's. The arm makes ``REACHES`` reaches
of ``DURATION`` s each after pauses of ``PAUSE`` s, to targets drawn per seed in the task's default
joint box, and grasps a ``PAYLOAD_MASS`` kg payload at the end of one of them (drawn per seed): the
fastest reaches of the task's range with its heaviest payload. The entrants are ``ENTRANTS`` with
their default gains, flipper actions, the fal thrust model. Every episode comes from the project's
rollout (``ubvms_gym.eval.rollout.rollout`` on the native vector env, all seeds in one batch) and
every number from ``ubvms_gym.eval.metrics`` and the recorded trajectories.

Writes, as one set (``ubvms_gym.io.result_set``: built beside ``--out`` and swapped in whole):

- ``reach.png``: the first seed's episode of every entrant (``ubvms_gym.viz.plotting.plot_intervention``):
  deviation, heading, the arm's wrench, the observers' estimates against the true lumped disturbance
  of their channel, and the arm's lumped disturbance in the dynamics;
- ``frame.png``: a rendered frame of the first entrant on the first seed, ``FRAME_AFTER`` s after the grasp;
- ``reach.md``: the table, mean and worst over the seeds;
- ``reach.json``: every number of the table, per seed.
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
from ubvms_gym import INTERVENTION_ENV_ID
from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.eval import metrics
from ubvms_gym.eval.rollout import rollout
from ubvms_gym.eval.rounding import quantise
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.io import atomic_write, check_result_folder, result_set, strict_json
from ubvms_gym.sim import TaskConfig
from ubvms_gym.viz.plotting import plot_intervention

OUTPUTS = ("reach.png", "frame.png", "reach.md", "reach.json")
REACHES, DURATION, PAUSE, PAYLOAD_MASS = 3, 1.0, 1.0, 2.0  # s, s, kg
MANIPULATOR = {"reaches": REACHES, "duration": DURATION, "pause": PAUSE, "payload_probability": 1.0,
               "payload_mass": PAYLOAD_MASS}  # fmt: skip
TASK: dict[str, Any] = {"manipulator": MANIPULATOR, "disturbances": [], "initial_pose": [0.0, 0.0, 0.0],
        "target_pose": [0.0, 0.0, 0.0]}  # fmt: skip
SEEDS = (0, 1, 2)
DT = TaskConfig.build(task="intervention").control_period  # s, the env's default control period
STEPS = 180  # 9 s: three 2 s reach cycles and 3 s of holding
#: The most steps ``--steps`` may ask for: 1000 s. Every step of every episode is kept (about 0.7 kB
#: per seed and entrant); ``--steps 100000000000`` grew without bound (3 GB before it was stopped).
MAX_STEPS = 20_000
FRAME_AFTER = 0.5  # s after the grasp
#: Entrant -> (baselines.make name, gains, colour).
ENTRANTS: dict[str, tuple[str, dict[str, Any], str]] = {
    "antsmc": ("antsmc", {}, "#d62728"),
    "dobc_antsmc": ("dobc_antsmc", {}, "#1f77b4"),
    "dobc_arm_ff": ("dobc_arm_ff", {}, "#2ca02c"),
}
#: Metric key -> (column heading, unit scale, function of a trajectory).
COLUMNS: dict[str, tuple[str, float, Any]] = {
    "max_exy": ("max \\|e_xy\\| (mm)", 1e3, lambda tr: metrics.max_deviation(tr, start=0.0)),
    "rms_exy": ("RMS \\|e_xy\\| (mm)", 1e3, lambda tr: metrics.rms_position(tr)),
    "max_epsi": ("max \\|e_psi\\| (deg)", 180.0 / math.pi, lambda tr: float(np.abs(tr.pose_error[:, 2]).max())),
    "rms_epsi": ("RMS e_psi (deg)", 180.0 / math.pi, lambda tr: metrics.rms_heading(tr)),
    "rms_force": ("RMS \\|(tau_u, tau_v)\\| (N)", 1.0, lambda tr: float(np.sqrt(np.mean(np.sum(tr.wrench[:, :2] ** 2, 1))))),
    "peak_arm": ("peak \\|(w_u, w_v)\\| (N)", 1.0, lambda tr: float(np.max(np.hypot(tr.arm_wrench[:, 0], tr.arm_wrench[:, 1])))),
    "observer_xy": ("max \\|d_hat - d\\|_xy (mm/s)", 1e3, lambda tr: _observer_error(tr)),
}  # fmt: skip


def _observer_error(tr: Trajectory) -> float | None:
    """Largest ``|d_hat - d|`` in x-y (m/s) over the episode; None without an observer."""
    if tr.d_hat is None:
        return None
    err = tr.d_hat - tr.disturbance[: tr.steps]
    return float(np.max(np.hypot(err[:, 0], err[:, 1])))


def episodes(name: str, gains: dict[str, Any], seeds: Sequence[int], steps: int) -> list[Trajectory]:
    """One episode per seed of controller ``name`` (one batch)."""
    venv = gym.make_vec(INTERVENTION_ENV_ID, num_envs=len(seeds), vectorization_mode="vector_entry_point",
                        threads=False, max_episode_steps=steps, **TASK)  # fmt: skip
    try:
        return rollout(venv, baselines.make(name, venv, **gains), list(seeds), entrant=name)
    finally:
        venv.close()


def frame(name: str, gains: dict[str, Any], seed: int, steps: int) -> np.ndarray:
    """The rendered frame (480, 640, 3) of controller ``name`` on ``seed``'s episode ``FRAME_AFTER`` s
    after its grasp (or at the last step), rendered every step so it has its trail."""
    env = gym.make(INTERVENTION_ENV_ID, render_mode="rgb_array", max_episode_steps=steps, **TASK)
    frames: list[np.ndarray] = []
    try:
        traj = rollout(env, baselines.make(name, env, **gains), [seed],
                       on_step=lambda k, obs, info: frames.append(cast(np.ndarray, env.render())))[0]  # fmt: skip
    finally:
        env.close()
    k = len(frames) - 1 if traj.grasp is None else min(round((traj.grasp + FRAME_AFTER) / DT), len(frames) - 1)
    return frames[k]


def scores(trajs: Sequence[Trajectory]) -> dict[str, list[float | None]]:
    """Each metric of ``COLUMNS`` per episode, in its table unit and ``quantise``d
    (``ubvms_gym.eval.rounding``; None where it does not apply: the observer's error without an
    observer), plus
    ``terminated`` (1.0 if it ended early)."""
    out = {key: [None if (v := fn(tr)) is None else quantise(scale * float(v)) for tr in trajs]
           for key, (_, scale, fn) in COLUMNS.items()}  # fmt: skip
    out["terminated"] = [metrics.failed(tr) for tr in trajs]
    return out


def _cell(values: list[float | None]) -> str:
    """``mean (worst)`` over the seeds, or ``-`` where the metric does not apply."""
    if any(v is None for v in values):
        return "-"
    known = cast(list[float], values)  # none is None
    return f"{sum(known) / len(known):.3g} ({max(known):.3g})"


def table(results: dict[str, dict[str, list[float | None]]], seeds: Sequence[int], steps: int) -> str:
    """The markdown of ``reach.md``: a row per entrant, mean (worst) over the seeds."""
    lines = [
        "<!-- generated by ubvms-reach-figure; do not edit by hand -->",
        f"{REACHES} reaches of {DURATION:g} s after {PAUSE:g} s pauses, targets drawn per seed in the default "
        f"box, a {PAYLOAD_MASS:g} kg payload grasped at the end of one (drawn per seed), no current; seeds "
        f"{list(seeds)}, {steps} steps ({steps * DT:g} s). Mean over the seeds (worst seed), from the recorded "
        "trajectories and `ubvms_gym.eval.metrics`.",
        "",
        "| entrant | " + " | ".join(head for head, _, _ in COLUMNS.values()) + " | ended early |",
        "|---|" + "---:|" * len(COLUMNS) + "---:|",
    ]
    for label, res in results.items():
        cells = [_cell(res[k]) for k in COLUMNS]
        lines.append(
            f"| {label} | "
            + " | ".join(cells)
            + f" | {int(sum(cast(list[float], res['terminated'])))} of {len(seeds)} |"
        )
    return "\n".join(lines) + "\n"


def make_figure(
    out: str | Path = "docs/manipulator", seeds: Sequence[int] = SEEDS, steps: int = STEPS
) -> dict[str, dict[str, list[float | None]]]:
    """Run every entrant of ``ENTRANTS`` on ``seeds`` for ``steps`` steps, write ``OUTPUTS`` to ``out``
    as one set and return the metrics per entrant (label -> metric -> value per seed, table units)."""
    trajs: dict[str, list[Trajectory]] = {}
    for k, (label, (name, gains, _)) in enumerate(ENTRANTS.items()):
        print(f"[{k + 1}/{len(ENTRANTS)}] {label}: {len(seeds)} seeds x {steps} steps", flush=True)
        trajs[label] = episodes(name, gains, seeds, steps)
    results = {label: scores(trs) for label, trs in trajs.items()}
    colors = {label: c for label, (_, _, c) in ENTRANTS.items()}
    first = trajs[next(iter(trajs))][0]
    grasp = "not grasped yet" if first.grasp is None else f"grasped at {first.grasp:g} s"
    title = (f"{INTERVENTION_ENV_ID}: {REACHES} reaches of {DURATION:g} s, a {PAYLOAD_MASS:g} kg payload {grasp}, "
             f"no current (seed {seeds[0]})")  # fmt: skip
    markdown = table(results, seeds, steps)
    name, gains, _ = ENTRANTS[next(iter(ENTRANTS))]
    picture = frame(name, gains, seeds[0], steps)
    with result_set(out, OUTPUTS) as stage:
        plot_intervention({label: trs[0] for label, trs in trajs.items()}, stage / "reach.png", title, colors)
        Image.fromarray(picture).save(stage / "frame.png")
        atomic_write(stage / "reach.md", markdown)
        payload = {"seeds": list(seeds), "steps": steps, "manipulator": MANIPULATOR, "results": results}
        atomic_write(stage / "reach.json", strict_json(payload))
    print(markdown, end="")
    return results


def _integer(minimum: int, maximum: int | None = None) -> Any:
    """An argparse type: an integer of at least ``minimum`` (and at most ``maximum``); argparse names
    the flag in its message."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum}, got {value}")
        return value

    return parse


@exits_on_write_failure("reach_figure.py")
def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exits 2 with argparse's message on a bad value."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs/manipulator", help="output folder (replaced whole)")
    parser.add_argument("--seeds", type=_integer(0), nargs="+", default=list(SEEDS), help="reset seeds (>= 0)")
    parser.add_argument("--steps", type=_integer(1, MAX_STEPS), default=STEPS,
                        help=f"control steps per episode, in [1, {MAX_STEPS}]")  # fmt: skip
    args = parser.parse_args(argv)
    if len(set(args.seeds)) != len(args.seeds):
        parser.error(f"argument --seeds: repeated seed in {args.seeds}")
    try:
        check_result_folder(args.out, OUTPUTS)
    except ValueError as exc:  # the message names the folder and what is wrong with it
        parser.error(f"argument --out: {exc}")
    make_figure(args.out, args.seeds, args.steps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
