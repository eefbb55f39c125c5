"""Make the docs' figures with the project's own code: ``docs/figures/frame.png`` and ``trajectory.png``.

    ubvms-make-figures                 # baselines.make(--policy) if it exists, else the PD below
    ubvms-make-figures --out /tmp/fig  # into another folder
    ubvms-make-figures --policy pd     # the inline PD wrench controller
    ubvms-make-figures --video docs/episode.mp4   # also record the frame's episode

The frame: flipper actions (the paper's ``fal`` thrust model; the policy's biases plus a 15 deg,
1 Hz flapping on every flipper) under a constant 0.25 m/s current, 3 s into the episode. The
trajectory: one default episode (random Gauss-Markov current, ~0.2 m/s for seed 1) in wrench mode.
Both are written as one set (``ubvms_gym.io.result_set``): built beside ``--out`` and swapped in
with one rename; ``--out`` may hold only these two files, so ``--video`` must lie outside it.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
from PIL import Image

import ubvms_gym
from ubvms_bench import ROOT as BENCH_ROOT
from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.eval.rollout import record_trajectory, rollout
from ubvms_gym.eval.video import record_episode
from ubvms_gym.io import atomic_save, check_result_folder, result_set
from ubvms_gym.sim.flippers import wrench_to_flipper_action_batch
from ubvms_gym.sim.params import THRUST_MODELS
from ubvms_gym.viz.plotting import plot_trajectory

DOCS = BENCH_ROOT / "docs"
#: The files of the set, the only ones allowed in ``--out``.
OUTPUTS = ("frame.png", "trajectory.png")
CURRENT = [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.25, "direction": 2.4}]


class PDWrench:
    """Body-frame PD on the observation's errors: ``tau = Kp e - Kd nu`` (no disturbance estimate).

    Emits wrench actions (wrench / capacity) or, with ``action_mode="flipper"``, the flipper actions
    that realise the wrench (allocation and thrust inversion of ``ubvms_gym.sim.flippers``).
    """

    name = "PD (inline)"

    def __init__(
        self, env: gym.Env, kp: tuple[float, ...] = (80.0, 80.0, 15.0), kd: tuple[float, ...] = (70.0, 80.0, 6.0)
    ) -> None:
        sim = cast(Any, env.unwrapped).sim  # this package's env: its Simulation
        self.kp, self.kd = np.asarray(kp), np.asarray(kd)
        self.cap = sim.cap
        self.flipper = sim.config.action_mode == "flipper"
        self.model = THRUST_MODELS.index(sim.config.thrust_model)
        self.b_pinv, self.fp = sim.b_pinv, sim.fp

    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(obs, dtype=np.float64)
        tau = self.kp * obs[9:12] - self.kd * obs[3:6]  # N, N, N m (body)
        tau = np.clip(tau, -self.cap, self.cap)
        if self.flipper:
            return wrench_to_flipper_action_batch(tau[None, :], self.model, self.b_pinv, self.fp)[0].astype(
                np.float32
            ), state
        return (tau / self.cap).astype(np.float32), state


class Flapping:
    """Wrap a flipper-mode policy so every flipper also flaps: amplitude and frequency actions set.

    ``(0, 0)`` is A = 15 deg at f = 1 Hz; the bias (and phase) stay the wrapped policy's.
    """

    def __init__(self, policy: Any, amplitude: float = 0.0, frequency: float = 0.0) -> None:
        self.policy, self.amplitude, self.frequency = policy, amplitude, frequency
        self.name = getattr(policy, "name", type(policy).__name__)

    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        action, state = self.policy.predict(obs, state, episode_start, deterministic)
        action = np.array(action, dtype=np.float32)
        action[..., 0::4], action[..., 1::4] = self.amplitude, self.frequency
        return action, state


def make_policy(name: str, env: gym.Env) -> Any:
    """``baselines.make(name)`` when the baselines package provides it, else the inline PD."""
    if name != "pd":
        try:
            import baselines

            make = baselines.make
        except (ImportError, AttributeError):
            print(f"baselines.make not available yet; using the inline PD instead of {name!r}")
        else:
            return make(name, env)  # env is positional-only: make(name, env=env) is a gain called env
    return PDWrench(env)


def draw_frame(out: Path, policy_name: str, seed: int, video: str | None) -> None:
    """``out/frame.png``: 3 s of flapping under a constant current (and the episode's video)."""
    kw: dict[str, Any] = {"action_mode": "flipper", "disturbances": CURRENT, "initial_pose": [-1.1, -0.7, 0.8]}
    env = gym.make(ubvms_gym.ENV_ID, render_mode="rgb_array", **kw)
    policy = Flapping(make_policy(policy_name, env))  # so the frame shows the flippers flapping
    frames: list[np.ndarray] = []  # 3 s, rendered every step: the trail is made of the rendered positions
    rollout(env, policy, [seed], max_steps=60, on_step=lambda *_: frames.append(cast(np.ndarray, env.render())))
    atomic_save(out / "frame.png", lambda tmp: Image.fromarray(frames[-1]).save(tmp, format="PNG"))
    if video:
        print("wrote", record_episode(env, policy, video, seed=seed))
    env.close()


def check_video(video: str | None, out: Path) -> None:
    """ValueError naming the flag unless ``--video`` is None or a file path this script can write:
    not ``''``, not a folder (nor one under the name written: ``.mp4`` appended without a ``.mp4``
    or ``.gif`` suffix), not inside ``--out`` (the set's swap replaces that folder whole), and in an
    existing writable folder."""
    if video is None:
        return
    if not video:
        raise ValueError("--video '': names no file; give a path such as docs/episode.mp4, or leave --video out")
    path = Path(video)
    target = path if path.suffix.lower() in (".gif", ".mp4") else path.with_name(path.name + ".mp4")
    for p in dict.fromkeys((path, target)):
        if p.is_dir():
            raise ValueError(f"--video {video!r}: {p} is a folder; give a file path such as {p / 'episode.mp4'}")
    inside = out.resolve()
    if inside == target.resolve() or inside in target.resolve().parents:
        raise ValueError(
            f"--video {video!r} is inside --out {out}: --out may hold only {list(OUTPUTS)}; write the video elsewhere"
        )
    folder = target.parent
    if not folder.is_dir():
        raise ValueError(f"--video {video!r}: its folder {folder} does not exist (or is not a folder)")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"--video {video!r}: its folder {folder} is not writable")


def check_args(args: argparse.Namespace) -> None:
    """ValueError naming the flag if ``--policy``, ``--seed``, ``--scenario`` or ``--video`` is not
    one this script runs (``check_video``)."""
    import baselines
    from ubvms_gym.sim import scenarios

    # The figures are of the station task: its controllers and scenarios only.
    policies = ["pd", *baselines.available("station")]
    if args.policy not in policies:
        why = "unknown" if args.policy not in baselines.available() else "not a station controller"
        raise ValueError(f"--policy {args.policy!r}: {why}; valid: {policies}")
    if args.seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
    station = [n for n in scenarios.available() if scenarios.load(n).get("task", "station") == "station"]
    if args.scenario is not None and scenarios.canonical(args.scenario) not in station:
        known = scenarios.canonical(args.scenario) in scenarios.available()
        why = "not a station scenario" if known else "unknown"
        raise ValueError(f"--scenario {args.scenario!r}: {why}; valid: {station}")
    check_video(args.video, args.out)


@exits_on_write_failure("make_figures.py")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="dobc_antsmc", help="baselines.make name, or 'pd'")
    parser.add_argument("--seed", type=int, default=1, help="reset seed (seed 1: a ~0.2 m/s current)")
    parser.add_argument("--scenario", default=None, help="scenario for the trajectory figure")
    parser.add_argument("--video", default=None, help="also record the frame's episode to this path")
    parser.add_argument("--out", type=Path, default=DOCS / "figures", help="output folder (default docs/figures)")
    args = parser.parse_args(argv)
    try:
        check_args(args)
    except ValueError as exc:
        parser.error(str(exc))
    try:
        check_result_folder(args.out, OUTPUTS)
    except ValueError as exc:
        parser.error(f"--out {exc}")
    print(f"ubvms_gym {ubvms_gym.__version__}")
    with result_set(args.out, OUTPUTS) as stage:
        draw_frame(stage, args.policy, args.seed, args.video)
        env = gym.make(ubvms_gym.ENV_ID, action_mode="wrench", scenario=args.scenario)
        traj = record_trajectory(env, make_policy(args.policy, env), seed=args.seed)
        plot_trajectory(traj, stage / "trajectory.png")
        env.close()
    print("wrote", args.out / "frame.png", "and", args.out / "trajectory.png")


if __name__ == "__main__":
    main()
