"""Learning curves from a run's snapshots (``train.py --snapshot-freq N``).

    ubvms-snapshots RUN_DIR [--seeds 10] [--out FOLDER] [--no-progress]

Each snapshot is scored on its card's train suite (seeds 20000.., the episodes train.py never
trains on; never a test suite) three ways, as the mean undiscounted episode return per scenario:

- ``deterministic``: the policy's mean action, what the leaderboard scores;
- ``sampled``: actions drawn from the policy's own distribution, the actions training improves
  (PPO's objective is their discounted return, SAC's adds an entropy bonus); torch is seeded per
  scenario, so for a given ``--seeds`` every snapshot meets the same draws (a batch's draws depend
  on its size);
- ``expert_with_noise`` (residual runs): the snapshot's action head zeroed, so the residual's mean
  is zero and its noise (before the env's clip, or SAC's tanh) is the snapshot's: the expert as the
  policy explores around it.

``sampled`` above ``expert_with_noise`` says the policy improved the actions it is trained on;
``deterministic`` below the expert alone says that improvement does not carry over to the mean
action. Writes ``curve.csv`` (one row per snapshot and scenario; the expert alone as step -1) and
``curve.png`` (the means over the suite's scenarios against the env step) as one set into
``RUN_DIR/snapshots/curve/`` (``--out``), and prints the means.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

import agents
import baselines
from agents.cards import read_card_file
from agents.policy import interface
from agents.training import SNAPSHOTS, snapshot_step
from agents.weights import FORMAT, LAYERS, read_weights
from ubvms_gym.cli import ONE_BATCH, check_count, exits_on_write_failure
from ubvms_gym.envs.vector import MAX_NUM_ENVS
from ubvms_gym.eval.rollout import run
from ubvms_gym.io import atomic_save, check_result_folder, result_set
from ubvms_gym.sim import scenarios

#: The first seed of the evaluation episodes (train.py's own evaluation uses seed + 10000).
FIRST_SEED = 20_000
#: torch's seed for the sampled actions of scenario k is ``SAMPLE_SEED + k``.
SAMPLE_SEED = 1
MODES = ("deterministic", "sampled", "expert_with_noise")
COLUMNS = ("step", "log_std", "scenario", *MODES)
#: The files of one curve (a set: written together or not at all).
OUTPUTS = ("curve.csv", "curve.png")


class Sampled:
    """``policy`` asked for sampled actions whatever its caller asks."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> Any:
        return self.policy.predict(obs, state, episode_start, deterministic=False)


def snapshot_folder(run_dir: Path) -> Path:
    """The folder of ``run_dir``'s snapshots: ``RUN/snapshots``, or ``run_dir`` itself if it is one;
    ValueError naming what is missing."""
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: no such folder (give a run folder of train.py --snapshot-freq N)")
    if run_dir.name == SNAPSHOTS and not (run_dir / SNAPSHOTS).exists():
        return run_dir
    return run_dir / SNAPSHOTS


def snapshots(folder: Path) -> list[tuple[int, Path]]:
    """``(step, weights path)`` of every snapshot in ``folder`` (``step_<digits>.pt`` with its card), by
    step; a line on stderr names any ``step_*`` file left out (no pair, or not a step number)."""
    found, skipped = [], []
    for path in sorted(folder.glob("step_*")):
        step = snapshot_step(path)
        if step is None or not path.with_suffix(".json" if path.suffix == ".pt" else ".pt").exists():
            skipped.append(path.name)
        elif path.suffix == ".pt":
            found.append((step, path))
    if skipped:
        print(f"{folder}: left out {skipped} (not a step_<steps>.pt with its .json card)", file=sys.stderr)
    return sorted(found)


def log_std(path: Path) -> float:
    """The mean of a state-independent log std (PPO's ``log_std``), NaN where the policy has none (SAC's
    is a layer of the state)."""
    state = read_weights(path)
    return float(state["log_std"].mean()) if "log_std" in state else float("nan")


def zero_head(path: Path, algo: str, folder: Path) -> Path:
    """A copy of snapshot ``path`` (and its card) in ``folder`` with its action head's weights and bias
    zeroed: a residual whose mean is zero and whose noise is the snapshot's."""
    keys = (LAYERS[algo][1], LAYERS[algo][1].replace(".weight", ".bias"))
    state = read_weights(path)
    if not all(k in state for k in keys):
        raise ValueError(f"{path}: no action head {keys} of a {algo} policy to zero")
    state = {k: (torch.zeros_like(v) if k in keys else v) for k, v in state.items()}
    out = folder / path.name
    atomic_save(out, lambda tmp: torch.save({"format": FORMAT, "policy": state}, tmp))
    out.with_suffix(".json").write_text(path.with_suffix(".json").read_text())
    return out


def mean_returns(make: Callable[[Any], Any], suite: list[str], seeds: list[int], kw: dict[str, Any],
                 sampled: bool) -> dict[str, float]:  # fmt: skip
    """Mean episode return per scenario of ``make(venv)`` (sampled: torch seeded per scenario)."""
    out = {}
    for k, name in enumerate(suite):
        if sampled:
            torch.manual_seed(SAMPLE_SEED + k)
        out[name] = float(np.mean([t.reward.sum() for t in run(make, name, seeds, kw)]))
    return out


#: Card keys every snapshot of one curve shares (one run: the same algorithm, expert and episodes).
SHARED = ("algo", "expert", "train_suite", "env_kwargs", "residual_scale", "env_id")


def checked_cards(found: list[tuple[int, Path]]) -> dict[str, Any]:
    """Every snapshot loaded once (its card and weights checked, errors naming the file) before any
    scoring; the first card, after checking that every card agrees with it on ``SHARED``."""
    first = read_card_file(found[0][1].with_suffix(".json"))
    for _, pt in found:
        agents.load_policy(pt)
        card = read_card_file(pt.with_suffix(".json"))
        differ = [k for k in SHARED if card.get(k) != first.get(k)]
        if differ:
            raise ValueError(
                f"{pt.with_suffix('.json')}: {differ} differ from {found[0][1].with_suffix('.json')}'s: "
                "the snapshots of one curve come from one run"
            )
    return first


def curve(folder: Path, seeds: list[int], progress: bool = False) -> Iterator[dict[str, Any]]:
    """One row per snapshot in ``folder`` and scenario (``COLUMNS``); the expert's own returns as step
    -1 (residuals). Every snapshot is checked first (``checked_cards``)."""
    from tqdm import tqdm

    found = snapshots(folder)
    if not found:
        raise ValueError(f"no snapshots in {folder} (train with --snapshot-freq N to keep them)")
    card = checked_cards(found)
    suite, kw, expert = scenarios.suite(card.get("train_suite", "train")), interface(card), card.get("expert")
    if expert:
        ref = mean_returns(lambda v: baselines.make(expert, v), suite, seeds, kw, sampled=False)
        yield from ({"step": -1, "log_std": "", "scenario": s, "deterministic": r} for s, r in ref.items())
    with tempfile.TemporaryDirectory() as tmp:
        for step, pt in tqdm(found, desc="snapshots", file=sys.stderr, disable=not progress):
            zero = zero_head(pt, card["algo"], Path(tmp)) if expert else None
            scores, std = score(pt, zero, suite, seeds, kw), log_std(pt)
            for name in suite:
                yield {"step": step, "log_std": std, "scenario": name, **{mode: s[name] for mode, s in scores.items()}}


def score(
    pt: Path, zero: Path | None, suite: list[str], seeds: list[int], kw: dict[str, Any]
) -> dict[str, dict[str, float]]:
    """Snapshot ``pt``'s mean returns per scenario, each mode of ``MODES`` (the last with ``zero``,
    its zeroed-head copy, only)."""

    def policy(path: Path, sampled: bool) -> Callable[[Any], Any]:
        return lambda v: Sampled(agents.load_policy(path, v)) if sampled else agents.load_policy(path, v)

    scores = {
        "deterministic": mean_returns(policy(pt, False), suite, seeds, kw, sampled=False),
        "sampled": mean_returns(policy(pt, True), suite, seeds, kw, sampled=True),
    }
    if zero is not None:
        scores["expert_with_noise"] = mean_returns(policy(zero, True), suite, seeds, kw, sampled=True)
    return scores


def suite_means(rows: list[dict[str, Any]]) -> dict[int, dict[str, float]]:
    """Per step, each mode's mean over the scenarios (modes a row lacks are left out)."""
    steps: dict[int, dict[str, list[float]]] = {}
    for r in rows:
        for mode in MODES:
            if r.get(mode) not in (None, ""):
                steps.setdefault(r["step"], {}).setdefault(mode, []).append(float(r[mode]))
    return {s: {m: float(np.mean(v)) for m, v in modes.items()} for s, modes in steps.items()}


def figure(means: dict[int, dict[str, float]], path: Path, title: str) -> None:
    """Each mode's suite mean against the env step; the expert alone as a horizontal line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 4))
    steps = sorted(s for s in means if s >= 0)
    for mode, style in zip(MODES, ("o-", "s--", "^:"), strict=True):
        pts = [(s, means[s][mode]) for s in steps if mode in means[s]]
        if pts:
            ax.plot(*zip(*pts, strict=True), style, label=mode.replace("_", " "), ms=4)
    if -1 in means:
        ax.axhline(means[-1]["deterministic"], color="k", lw=1, label="expert alone")
    ax.set(xlabel="env steps", ylabel="mean return over the train suite")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)  # outside: the curves cross everywhere
    fig.tight_layout()
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def table(means: dict[int, dict[str, float]], rows: list[dict[str, Any]]) -> list[str]:
    """The printed summary: one line per snapshot."""
    stds = {r["step"]: r["log_std"] for r in rows}
    lines = [f"{'step':>10s} {'log std':>8s} " + " ".join(f"{m:>17s}" for m in MODES)]
    for s in sorted(means):
        label = "expert" if s < 0 else str(s)
        std = "" if stds[s] in ("", None) or np.isnan(stds[s]) else f"{stds[s]:.3f}"
        vals = " ".join(f"{means[s][m]:17.4f}" if m in means[s] else f"{'':17s}" for m in MODES)
        lines.append(f"{label:>10s} {std:>8s} {vals}")
    return lines


def write(out: Path, rows: list[dict[str, Any]], title: str) -> dict[int, dict[str, float]]:
    """``curve.csv`` and ``curve.png`` into ``out`` as one set (``result_set``); the suite means."""
    means = suite_means(rows)
    with result_set(out, OUTPUTS) as stage:
        with (stage / "curve.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS, restval="")
            writer.writeheader()
            writer.writerows(rows)
        figure(means, stage / "curve.png", title)
    return means


@exits_on_write_failure("ubvms-snapshots")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ubvms-snapshots", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path, help="a run folder of train.py --snapshot-freq N (or its snapshots/)")
    p.add_argument(
        "--seeds", type=int, default=10, help=f"seeds per scenario (from {FIRST_SEED}), in [1, {MAX_NUM_ENVS}]"
    )
    p.add_argument(
        "--out", type=Path, default=None, help="folder of curve.csv and curve.png (default RUN_DIR/snapshots/curve)"
    )
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="a progress bar on stderr")
    args = p.parse_args(argv)
    try:
        check_count("--seeds", args.seeds, MAX_NUM_ENVS, ONE_BATCH)
        folder = snapshot_folder(args.run_dir)
        out = args.out or folder / "curve"
        check_result_folder(out, OUTPUTS)  # before the scoring, which takes minutes
        rows = list(curve(folder, list(range(FIRST_SEED, FIRST_SEED + args.seeds)), args.progress))
        name = (folder.parent if folder.name == SNAPSHOTS else folder).resolve().name
        means = write(out, rows, f"{name}\n{args.seeds} seeds per train scenario")
    except ValueError as exc:
        p.error(str(exc))
    print("\n".join(table(means, rows)))
    print(f"wrote {out / 'curve.csv'} and {out / 'curve.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
