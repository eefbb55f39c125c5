"""Train-suite evaluation of a heading residual (``residual_on: heading``) against its expert.

    ubvms-heading-eval RUN_DIR [--model model.pt] [--seeds 20]
    ubvms-heading-eval --rule 1.0 [--seeds 20]

Train suite only (seeds 20000..). Per scenario: the mean episode return of the heading residual
and of its expert alone, the share of seeds where the residual is better, and its mean |offset|
(rad); on ``train_saturation`` the offset (rad) against the estimated current's direction in the
body frame, as its angle to the nearest body axis (where weathervaning would turn the vehicle),
and the return split into its position and heading costs. ``RUN_DIR`` also gets the run's own
evaluation episodes (train.py's eval env) re-scored. ``--rule G`` scores a hand-made causal
weathervane rule on ``dobc_mpc`` instead: offset ``G *`` the angle of ``d_hat`` to the nearest body
axis of the target heading, where ``|d_hat| > 0.3`` m/s.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import agents
import baselines
from agents.cards import read_card_file
from agents.residual import ResidualPolicy
from ubvms_gym.cli import ONE_BATCH, check_count, exits_on_write_failure
from ubvms_gym.envs.vector import MAX_NUM_ENVS
from ubvms_gym.eval.rollout import run
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.io import read_json, read_yaml
from ubvms_gym.sim import scenarios

ENV_KWARGS = {"action_mode": "wrench"}
RULE_SCALE = 0.8  # rad
#: The largest |G| of ``--rule``: the offset is clipped at ``RULE_SCALE`` rad, so at this gain it is
#: already saturated for every current more than 0.8 microradian off a body axis; a larger gain
#: changes nothing (and ``G * pi / 4 / RULE_SCALE`` overflowed the float32 action).
MAX_RULE = 1e6


def to_axis(angle: np.ndarray) -> np.ndarray:
    """Signed angle (rad) from ``angle`` to the nearest of the four body axes, in [-pi/4, pi/4)."""
    return np.angle(np.exp(4j * np.asarray(angle))) / 4


class WeathervaneRule:
    """A residual model in heading mode: the offset ``g * to_axis(direction of d_hat - target psi)``."""

    def __init__(self, g: float) -> None:
        self.g = g

    def predict(self, x: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        d = x[:, 18:20].astype(np.float64)  # d_hat, earth frame (m/s)
        offset = self.g * to_axis(np.arctan2(d[:, 1], d[:, 0]) - x[:, 8]) * (np.hypot(d[:, 0], d[:, 1]) > 0.3)
        return (offset / RULE_SCALE)[:, None].astype(np.float32), None


def costs(trajs: list[Trajectory], psi_weight: float = 0.5) -> tuple[float, float]:
    """Mean position cost ``sum |e_xy|^2 dt`` and heading cost ``sum psi_weight e_psi^2 dt`` per episode."""
    pos = np.mean([np.sum(t.pose_error[1:, :2] ** 2) * t.dt for t in trajs])
    psi = np.mean([np.sum(psi_weight * t.pose_error[1:, 2] ** 2) * t.dt for t in trajs])
    return float(pos), float(psi)


def offset_table(trajs: list[Trajectory]) -> list[str]:
    """The offset (rad) binned by the current's body-frame angle to the nearest axis, 2nd half of each episode."""
    ang, off = [], []
    for t in trajs:
        k = slice(len(t.reward) // 2, len(t.reward))
        d = t.policy_data["d_hat"][k]
        ang.append(to_axis(np.arctan2(d[:, 1], d[:, 0]) - t.obs[:-1][k, 2]))
        off.append(t.policy_data["heading_offset"][k, 0])
    a, o = np.concatenate(ang), np.concatenate(off)
    lines = ["train_saturation, 2nd half: current's angle to the nearest body axis (rad) -> offset (rad)"]
    for lo in np.arange(-np.pi / 4, np.pi / 4 - 1e-9, np.pi / 16):
        m = (a >= lo) & (a < lo + np.pi / 16)
        if m.any():
            lines.append(
                f"  [{lo:+.2f}, {lo + np.pi / 16:+.2f}): n={m.sum():5d}, offset {o[m].mean():+.3f} ± {o[m].std():.3f}"
            )
    if o.std() > 0 and a.std() > 0:
        lines.append(f"  corr(offset, angle) {np.corrcoef(o, a)[0, 1]:+.3f} (weathervaning: offset = angle, corr 1)")
    else:  # a constant offset (e.g. the rule at gain 0) has no correlation
        lines.append("  corr(offset, angle) undefined: the offset or the angle is constant")
    return lines


def compare(make: Callable[[Any], Any], expert: str, seeds: list[int]) -> list[str]:
    """Per train scenario: the heading residual ``make(venv)`` against ``expert`` alone."""
    lines = [f"{'scenario':20s} {'expert':>8s} {'heading':>8s} {'P(better)':>9s} {'|offset|':>8s}"]
    means = []
    for name in scenarios.suite("train"):
        mine = run(make, name, seeds, ENV_KWARGS, record=("d_hat", "heading_offset"))
        ref = run(lambda v: baselines.make(expert, v), name, seeds, ENV_KWARGS)
        a, b = (np.array([t.reward.sum() for t in ts]) for ts in (mine, ref))
        off = np.mean([np.abs(t.policy_data["heading_offset"]).mean() for t in mine])
        lines.append(f"{name:20s} {b.mean():8.3f} {a.mean():8.3f} {(a > b).mean():9.2f} {off:8.3f}")
        means.append((b.mean(), a.mean()))
        if name == "train_saturation":
            lines += offset_table(mine)
            for who, ts in (("expert", ref), ("heading", mine)):
                pos, psi = costs(ts)
                lines.append(f"  {who}: position cost {pos:.3f}, heading cost {psi:.3f} per episode")
    b, a = np.mean(means, axis=0)
    return [*lines, f"{'suite mean':20s} {b:8.3f} {a:8.3f}"]


def run_episodes(run_dir: Path, model: str) -> list[str]:
    """The run's own evaluation episodes (train.py's eval env, 2 per train scenario in suite order) re-scored."""
    from stable_baselines3.common.evaluation import evaluate_policy

    from agents import training

    cfg = read_yaml(run_dir / "config.yaml")
    card = read_card_file((run_dir / model).with_suffix(".json"))
    env = training.make_vec_env(cfg["entry"]["env_kwargs"], cfg["residual"], 1, card["seed"] + 10_000, None, fixed=True)
    policy = agents.load_policy(run_dir / model)
    returns, _ = evaluate_policy(policy.model, env, n_eval_episodes=2 * env.num_envs, return_episode_rewards=True)
    assert isinstance(returns, list)  # return_episode_rewards: one return per episode
    expert: list[float] = read_json(run_dir / "eval" / "expert.json")["returns"]
    lines = ["the run's evaluation episodes: model, expert alone"]
    for name, a, b in zip(scenarios.suite("train") * 2, returns, expert, strict=True):
        lines.append(f"  {name:20s} {a:8.3f} {b:8.3f}")
    return [*lines, f"  mean {np.mean(returns):.3f}, expert {np.mean(expert):.3f}"]


@exits_on_write_failure("heading_eval.py")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path, nargs="?", help="a heading-residual run folder of train.py")
    p.add_argument("--model", default="model.pt", help="the model in the run folder (best/best_model.pt: the best)")
    p.add_argument(
        "--seeds", type=int, default=20, help=f"train-suite seeds per scenario (from 20000), in [1, {MAX_NUM_ENVS}]"
    )
    p.add_argument("--rule", type=float, default=None, help="score the weathervane rule with this gain instead")
    args = p.parse_args(argv)
    if (args.run_dir is None) == (args.rule is None):
        p.error("give exactly one of a run folder and --rule G")
    try:  # 2000000 was a raw ValueError from the vector env
        check_count("--seeds", args.seeds, MAX_NUM_ENVS, ONE_BATCH)
    except ValueError as exc:
        p.error(str(exc))
    if args.rule is not None and not abs(args.rule) <= MAX_RULE:  # also NaN
        p.error(f"--rule must be a finite gain in [-{MAX_RULE:g}, {MAX_RULE:g}], got {args.rule}")
    seeds = list(range(20_000, 20_000 + args.seeds))
    if args.rule is not None:
        rule = WeathervaneRule(args.rule)

        def make(v: Any) -> Any:
            return ResidualPolicy(
                rule, baselines.make("dobc_mpc", v), RULE_SCALE, v.config, None, residual_on="heading"
            )

        print("\n".join(compare(make, "dobc_mpc", seeds)))
        return 0
    try:
        card = read_card_file((args.run_dir / args.model).with_suffix(".json"))
    except ValueError as exc:  # no such run folder, or no card of --model in it
        p.error(f"{exc} (RUN_DIR {args.run_dir}, --model {args.model})")
    if card.get("residual_on") != "heading":
        p.error(f"{args.run_dir / args.model}: not a heading residual (its card has no residual_on 'heading')")
    suite = card.get("train_suite", "train")
    if suite != "train":  # compare() and run_episodes() score the six train scenarios by name
        p.error(
            f"{args.run_dir}: trained on {suite!r}; this tool scores train-suite runs (leaderboard.py --scenarios {suite} scores others)"
        )
    print("\n".join(compare(lambda v: agents.load_policy(args.run_dir / args.model, v), card["expert"], seeds)))
    print("\n".join(run_episodes(args.run_dir, args.model)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
