"""What the flipper-mode agents' gaits do, against the expert's inversion: ``docs/gaits/flipper_gaits.{md,png}``.

    ubvms-gait-report [--models agents/pretrained] [--seeds 10] [--out docs/gaits/flipper_gaits]

On the flipper track (``action_mode="flipper"``, ``thrust_model="flapping"``, the test suite, seeds
0..N-1): ``dobc_mpc`` (its wrench inverted per flipper, ``invert_flipper``) and every shipped agent
trained on that track (a configuration's training seeds pooled). Per step, from the gait the env
applied (``info["flipper_params"]``, as a ``Trajectory`` keeps it) and averaged over the four
flippers and every step of every episode:

* ``A``: amplitude / amp_max; ``f``: commanded frequency / freq_max; ``f_eff``: the frequency the
  fin flapped at, ``f + d / (2 pi dt)`` with ``d`` the step's move of the phase offset (docs/env.md,
  "The phase is continuous"), / freq_max; ``moved``: the share of steps whose offset moved;
* ``bias``: |theta| / bias_max; ``ripple``: ``|sum_i g_i exp(2 j psi_i)| / sum_i g_i``, how far the
  four flippers' 2f thrust ripples add up rather than cancel (0: cancelled in the sum, 1: in phase;
  ``g_i = (A_i f_eff_i)^2 |sin theta_i|`` the ripple's size, ``psi_i`` the phase at the step's end);
* ``power`` (W, the four flippers), ``iae`` (m s) and ``return``, as ``ubvms_gym.eval.metrics``.

It also states what the ripple costs the expert, from the two generated leaderboards
(``results/results.csv``, the default track under ``fal``, and ``results_flipper_flapping/results.csv``):
per test scenario the median over seeds of ``dobc_mpc``'s cost under ``flapping`` over its cost
under ``fal``, and their IQM (``rliable.metrics.aggregate_iqm``): the relative score on the flipper
track of a ``dobc_mpc`` whose flippers gave exactly the mean thrust asked for, with no ripple.

The figure draws flipper 0's gait (A, f_eff, phase offset, bias) over the first 10 s of
``test_gm_current`` seed 0 for the expert and each configuration's training seed 0. Layers: a tool on
top (imports ``agents`` and ``baselines``); no result is edited by hand.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

from ubvms_bench import ROOT as BENCH_ROOT

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import agents
import baselines
from agents.cards import PRETRAINED, configuration
from ubvms_gym.cli import ONE_BATCH, check_count, exits_on_write_failure
from ubvms_gym.envs.vector import MAX_NUM_ENVS
from ubvms_gym.eval.metrics import FLAPPING_METRICS, METRICS, evaluate
from ubvms_gym.eval.rollout import run
from ubvms_gym.eval.rounding import quantise
from ubvms_gym.eval.trajectory import Trajectory
from ubvms_gym.io import atomic_save, atomic_write
from ubvms_gym.sim import scenarios
from ubvms_gym.sim.params import NOMINAL_FLIPPERS as FL

ROOT = BENCH_ROOT  # the repository's root
TRACK = {"action_mode": "flipper", "thrust_model": "flapping"}
EXPERT = "dobc_mpc"
COLUMNS = ("A", "f", "f_eff", "moved", "bias", "ripple", "power", "iae", "return")
FIGURE_SCENARIO, FIGURE_SECONDS = "test_gm_current", 10.0


def gait_arrays(tr: Trajectory) -> dict[str, np.ndarray]:
    """Per-step gait of one episode, each (T, 4) per flipper: ``A``, ``f``, ``phi`` (offset reached,
    rad), ``theta`` (rad), ``f_eff`` (Hz) and ``psi`` (the phase Phi + phi at the step's end, rad)."""
    assert tr.flipper_params is not None  # every rollout records the gait
    p = tr.flipper_params.reshape(-1, 4, 4)
    amp, freq, phi, theta = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    start = np.vstack([phi[:1], phi[:-1]])  # the first step starts at its commanded offset
    d = np.angle(np.exp(1j * (phi - start)))
    f_eff = freq + d / (2.0 * math.pi * tr.dt)
    carrier = 2.0 * math.pi * np.cumsum(freq, axis=0) * tr.dt  # Phi at each step's end, from 0 at the reset
    return {"A": amp, "f": freq, "phi": phi, "theta": theta, "f_eff": f_eff, "psi": carrier + phi, "d": d}


def gait_stats(trajs: list[Trajectory]) -> dict[str, float]:
    """The report's columns (module docstring) over these episodes."""
    acc: dict[str, list[float]] = defaultdict(list)
    for tr in trajs:
        g = gait_arrays(tr)
        size = (g["A"] * g["f_eff"]) ** 2 * np.abs(np.sin(g["theta"]))
        total = size.sum(axis=1)
        align = np.abs((size * np.exp(2j * g["psi"])).sum(axis=1)) / np.where(total > 0, total, 1.0)
        m = evaluate(tr, {**METRICS, **FLAPPING_METRICS})
        acc["A"].append(g["A"].mean() / FL.amp_max)
        acc["f"].append(g["f"].mean() / FL.freq_max)
        acc["f_eff"].append(g["f_eff"].mean() / FL.freq_max)
        acc["moved"].append(float((np.abs(g["d"]) > 1e-9).mean()))
        acc["bias"].append(np.abs(g["theta"]).mean() / FL.bias_max)
        acc["ripple"].append(float(align[total > 0].mean()) if (total > 0).any() else float("nan"))
        for key in ("power", "iae", "return"):
            acc[key].append(m["flapping_power" if key == "power" else key])
    # Each episode's value quantised before the mean (ubvms_gym.eval.rounding).
    return {k: float(np.mean([quantise(x) for x in v])) for k, v in acc.items()}


def entrants(models: Path) -> dict[str, list[tuple[str, Path | None]]]:
    """Configuration -> its ``(model name, path)`` (the expert: one entry, path None), on this track."""
    out: dict[str, list[tuple[str, Path | None]]] = {EXPERT: [(EXPERT, None)]}
    for name, path, kw in agents.find_models(models):
        if all(kw.get(k) == v for k, v in TRACK.items()):
            out.setdefault(configuration(name)[0], []).append((name, path))
    return out


def _policy(path: Path | None) -> Any:
    return (
        (lambda venv: baselines.make(EXPERT, venv)) if path is None else (lambda venv: agents.load_policy(path, venv))
    )


def collect(models: Path, seeds: list[int]) -> tuple[dict[str, dict[str, float]], dict[str, Trajectory]]:
    """(configuration -> stats over the test suite and its training seeds, configuration -> the
    figure's episode of its first model)."""
    stats, shown = {}, {}
    for conf, members in entrants(models).items():
        trajs = []
        for name, path in members:
            for scen in scenarios.suite("test"):
                got = run(_policy(path), scen, seeds, TRACK, entrant=name)
                trajs += got
                if scen == FIGURE_SCENARIO and conf not in shown:
                    shown[conf] = got[0]
        stats[conf] = gait_stats(trajs)
        stats[conf]["models"] = len(members)
    return stats, shown


def ripple_cost(results: Path = ROOT / "results", track: Path = ROOT / "results_flipper_flapping") -> dict[str, float]:
    """Scenario -> median over seeds of the expert's cost under ``flapping`` / its cost under ``fal``
    (same episodes), and ``"IQM"`` over all of them (module docstring)."""
    from rliable import metrics

    def costs(path: Path) -> dict[tuple[str, str], float]:
        with path.open() as fh:
            return {
                (r["scenario"], r["seed"]): -float(r["return"]) for r in csv.DictReader(fh) if r["entrant"] == EXPERT
            }

    fal, flap = costs(results / "results.csv"), costs(track / "results.csv")
    ratios: dict[str, list[float]] = defaultdict(list)
    for key, cost in flap.items():
        ratios[key[0]].append(cost / fal[key])
    out = {scen: float(np.median(r)) for scen, r in ratios.items()}
    out["IQM"] = float(metrics.aggregate_iqm(np.concatenate(list(ratios.values()))))
    return out


def markdown(stats: dict[str, dict[str, float]], seeds: list[int], ripple: dict[str, float] | None = None) -> str:
    head = " | ".join(COLUMNS)
    lines = [
        "# Flipper gaits: the learned agents against the expert's inversion",
        "",
        "Generated by `ubvms-gait-report`; do not edit. Flipper track (flipper mode, `flapping`),",
        f"test suite, seeds {seeds[0]}..{seeds[-1]}; each configuration's shipped training seeds pooled. Columns: the",
        "tool's docstring (A, f, f_eff, bias as fractions of their maxima; ripple 0 = the four ripples cancel).",
        "",
        f"| entrant | models | {head} |",
        "|" + "---|" * (len(COLUMNS) + 2),
    ]
    for conf, s in stats.items():
        cells = " | ".join(f"{s[c]:.3g}" for c in COLUMNS)
        lines.append(f"| `{conf}` | {int(s['models'])} | {cells} |")
    if ripple:
        lines += [
            "",
            f"What the ripple costs `{EXPERT}`: its cost under `flapping` over its cost under `fal` on the same",
            "episodes (from `results/results.csv` and `results_flipper_flapping/results.csv`), the relative score",
            "a ripple-free expert would reach on the flipper track:",
            "",
            "| " + " | ".join(ripple) + " |",
            "|" + "---|" * len(ripple),
            "| " + " | ".join(f"{v:.3f}" for v in ripple.values()) + " |",
        ]
    return "\n".join([*lines, ""])


def figure(shown: dict[str, Trajectory], path: Path) -> None:
    """Flipper 0's A, f_eff, phase offset and bias over the first seconds of the figure's episode."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    rows = (("A", "amplitude A (rad)"), ("f_eff", "f_eff (Hz)"), ("phi", "phase offset (rad)"), ("theta", "bias (rad)"))
    for conf, tr in shown.items():
        g = gait_arrays(tr)
        n = min(len(tr.t) - 1, int(FIGURE_SECONDS / tr.dt))
        for ax, (key, _) in zip(axes, rows):
            ax.step(tr.t[:n], g[key][:n, 0], where="post", label=conf, lw=1.4 if conf == EXPERT else 1.0)
    for ax, (_, label) in zip(axes, rows):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title(f"Flipper 0 (front right), {FIGURE_SCENARIO} seed 0, flipper track")
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def outputs(out: Path) -> tuple[Path, Path]:
    """``OUT.md`` and ``OUT.png``: the suffixes appended to ``out``'s name, never replacing one of its
    own (``--out a/gaits.v2`` writes ``gaits.v2.md``, not ``gaits.md``)."""
    return out.with_name(out.name + ".md"), out.with_name(out.name + ".png")


@exits_on_write_failure("gait_report.py")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", type=Path, default=PRETRAINED)  # the agents package's own folder
    p.add_argument(
        "--seeds", type=int, default=10, help=f"episodes per scenario (seeds 0..N-1), in [1, {MAX_NUM_ENVS}]"
    )
    p.add_argument("--out", default=str(ROOT / "docs" / "gaits" / "flipper_gaits"), help="writes OUT.md and OUT.png")
    args = p.parse_args(argv)
    try:  # 2000000 was a raw ValueError from the vector env
        check_count("--seeds", args.seeds, MAX_NUM_ENVS, ONE_BATCH)
    except ValueError as exc:
        p.error(str(exc))
    out = Path(args.out)
    if out.name in ("", ".."):  # '' and '.' are the current folder, '..' its parent: no file's stem
        p.error(f"--out {args.out!r}: names no file stem (it writes OUT.md and OUT.png); give a path")
    if not args.models.is_dir():
        p.error(f"--models {args.models}: {'is a file, not a folder' if args.models.exists() else 'no such folder'}")
    seeds = list(range(args.seeds))
    md, png = outputs(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stats, shown = collect(args.models, seeds)
    text = markdown(stats, seeds, ripple_cost())
    atomic_write(md, text)
    figure(shown, png)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
