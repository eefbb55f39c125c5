"""Score every entrant on a scenario suite with the same seeds and metrics.

    python leaderboard.py --suite test --seeds 10 --out results [--entrants NAME ...] [--models DIR]

Entrants: every baseline (``baselines.available()``) plus each trained agent found under
``--models`` (default ``agents/pretrained``). Writes ``LEADERBOARD.md``, ``results.csv``,
``results.json`` (strict JSON: null for a non-finite value) and PNG plots to ``--out`` as one set:
built in a staging folder beside it and swapped in with one rename (``ubvms_gym.io.result_set``),
so ``--out`` always holds one complete run and nothing of an earlier one. ``--out`` must be a
writable folder holding only files the leaderboard writes (``OUTPUTS``); it is checked before
scoring.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

import baselines
from ubvms_gym.eval.metrics import METRICS, evaluate
from ubvms_gym.eval.rollout import run
from ubvms_gym.io import atomic_save, atomic_write, check_result_folder, result_set, strict_json
from ubvms_gym.sim import scenarios

HEADLINE = ("return", "iae", "rms_psi", "chattering", "failure")
ROOT = Path(__file__).resolve().parent
#: The file names a leaderboard run writes into ``--out`` (glob patterns); nothing else may be there.
OUTPUTS = (
    "LEADERBOARD.md",
    "results.csv",
    "results.json",
    "bar_*.png",
    "trajectories_*.png",
    "video_*.mp4",
    "video_*.gif",
)


@dataclass
class Entrant:
    """A named policy factory and the env keywords (action mode) it runs with."""

    name: str
    make_policy: Callable[[Any], Any]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    source: str = "baseline"


def baseline_entrants(names: Sequence[str] | None = None) -> list[Entrant]:
    """Entrants for the named baselines (all when None); unknown names raise ValueError listing them."""
    valid = baselines.available()
    names = list(valid) if names is None else list(names)
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise ValueError(f"unknown baseline entrant(s) {unknown}; valid: {valid}")
    return [Entrant(n, lambda env, n=n: baselines.make(n, env)) for n in names]


def agent_entrants(models: Path, allow_pickle: bool = False) -> list[Entrant]:
    """Entrants for every trained agent (``NAME.pt``, or with ``allow_pickle`` a legacy ``NAME.zip``,
    with its model card) under ``models``. Nothing is loaded here: ``load_entrants`` loads the
    selected ones once, so a bad one raises ValueError naming its file before any scoring."""
    from agents import find_models, load_policy

    out = []
    for name, path, env_kwargs in find_models(models):
        shown = path.resolve().relative_to(ROOT) if path.resolve().is_relative_to(ROOT) else path
        make = lambda env, p=path: load_policy(p, env, allow_pickle=allow_pickle)  # noqa: E731
        out.append(Entrant(name, make, env_kwargs, source=str(shown)))
    return out


def load_entrants(entrants: list[Entrant]) -> None:
    """Load every entrant that has a file behind it once (no env), so that a bad model file or
    card raises ValueError naming it before anything is scored or written."""
    for e in entrants:
        if e.source != "baseline":
            e.make_policy(None)


def select(entrants: list[Entrant], names: Sequence[str] | None) -> list[Entrant]:
    """The named entrants (all when None); duplicate or unknown names raise ValueError."""
    twice = sorted(n for n, k in Counter(names or ()).items() if k > 1)
    if twice:
        raise ValueError(f"entrant(s) {twice} named more than once")
    seen: dict[str, str] = {}
    for e in entrants:
        if e.name in seen:
            raise ValueError(f"two entrants are named {e.name!r}: {seen[e.name]} and {e.source}; rename one model card")
        seen[e.name] = e.source
    if not names:
        return entrants
    by_name = {e.name: e for e in entrants}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(f"unknown entrant(s) {unknown}; valid: {sorted(by_name)}")
    return [by_name[n] for n in names]


def score(
    entrants: list[Entrant], scenario_names: list[str], seeds: list[int], progress: bool = True
) -> tuple[list[dict], dict]:
    """Run every entrant on every scenario; returns (per-episode rows, trajectories by scenario/entrant)."""
    rows: list[dict[str, Any]] = []
    trajs: dict[str, dict[str, list]] = {s: {} for s in scenario_names}
    jobs = [(e, s) for e in entrants for s in scenario_names]
    for entrant, scen in tqdm(jobs, desc="leaderboard", unit="run", disable=not progress, file=sys.stderr):
        episodes = _episodes(entrant, scen, seeds)
        trajs[scen][entrant.name] = episodes
        for traj in episodes:
            rows.append({"entrant": entrant.name, "scenario": scen, "seed": traj.seed, **evaluate(traj)})
    return rows, trajs


def _episodes(entrant: Entrant, scen: str, seeds: list[int]) -> list:
    """The entrant's episodes, every seed in one batch.

    A learned entrant's deterministic actions are computed row by row (``agents.forward``), so a
    row's episode does not depend on the batch beside it, and the rows do not depend on ``--seeds``
    (a batched torch network's did, at float32 rounding: SAC's returns by up to 2e-3).
    """
    return run(entrant.make_policy, scen, seeds, env_kwargs=entrant.env_kwargs, entrant=entrant.name)


def aggregate(rows: list[dict]) -> dict[str, dict[str, dict[str, float]]]:
    """Per entrant and metric: mean, std and n over finite episode values (and n_total)."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name in dict.fromkeys(r["entrant"] for r in rows):
        mine = [r for r in rows if r["entrant"] == name]
        out[name] = {}
        for metric in METRICS:
            vals = np.array([r[metric] for r in mine], dtype=float)
            fin = vals[np.isfinite(vals)]
            out[name][metric] = {
                "mean": float(fin.mean()) if fin.size else math.nan,
                "std": float(fin.std(ddof=1)) if fin.size > 1 else 0.0,
                "n": int(fin.size),
                "n_total": int(vals.size),
            }
    return out


def ranking(agg: dict) -> list[str]:
    return sorted(agg, key=lambda n: -agg[n]["return"]["mean"])


def _cell(stat: dict[str, float], digits: int = 3) -> str:
    if stat["n"] == 0:
        return "—"
    s = f"{stat['mean']:.{digits}g} ± {stat['std']:.2g}"
    return s if stat["n"] == stat["n_total"] else f"{s} (n={stat['n']})"


def markdown(agg: dict, rows: list[dict], suite: str, seeds: list[int], sources: dict[str, str]) -> str:
    order = ranking(agg)
    metrics = list(METRICS)
    units = {m: METRICS[m][2] for m in metrics}
    better = {m: METRICS[m][1] for m in metrics}
    head = " | ".join(
        f"{m} ({units[m]}, {'↑' if better[m] == 'higher' else '↓'})"
        if units[m]
        else f"{m} ({'↑' if better[m] == 'higher' else '↓'})"
        for m in metrics
    )
    lines = [
        f"# Leaderboard: suite `{suite}`, seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} per scenario)",
        "",
        "Generated by `python leaderboard.py`; do not edit. Mean ± std over every scenario x seed episode",
        "(n = episodes with a finite value where fewer than all). Ranked by mean return.",
        "",
        f"| rank | entrant | {head} | n |",
        "|" + "---|" * (len(metrics) + 3),
    ]
    for rank, name in enumerate(order, 1):
        cells = " | ".join(_cell(agg[name][m]) for m in metrics)
        lines.append(f"| {rank} | `{name}` | {cells} | {agg[name]['return']['n_total']} |")
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    lines += [
        "",
        "## Mean return per scenario",
        "",
        "| entrant | " + " | ".join(scen) + " |",
        "|" + "---|" * (len(scen) + 1),
    ]
    for name in order:
        cells = []
        for s in scen:
            vals = [r["return"] for r in rows if r["entrant"] == name and r["scenario"] == s]
            cells.append(f"{np.mean(vals):.3g}")
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    lines += ["", "Metrics (formulas in `ubvms_gym/eval/metrics.py`):", ""]
    lines += [f"- `{m}`: {METRICS[m][0].__doc__.splitlines()[0]}" for m in metrics]
    lines += ["", "Entrant sources: " + ", ".join(f"`{k}`: {v}" for k, v in sources.items()), ""]
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["entrant", "scenario", "seed", *METRICS])
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(path, buf.getvalue())


#: The do-nothing entrant: drawn as a reference line, not a bar, so it does not set the scale.
REFERENCE = "zero"


def _bar_chart(ax: Any, agg: dict, metric: str) -> None:
    """Bars of mean ± std per entrant (best first); the reference entrant as a dashed line or a note."""
    order = ranking(agg)
    shown = [n for n in order if n != REFERENCE] or order
    means = [agg[n][metric]["mean"] for n in shown]
    stds = [agg[n][metric]["std"] for n in shown]
    ax.bar(range(len(shown)), means, yerr=stds, capsize=3, color="tab:blue")
    ax.set_xticks(range(len(shown)), shown, rotation=20, ha="right")
    title = f"{metric} ({METRICS[metric][1]} is better), mean ± std"
    if REFERENCE in agg and REFERENCE not in shown:
        ref = agg[REFERENCE][metric]
        lo, hi = ax.get_ylim()
        text = f"{REFERENCE} (do nothing): {_cell(ref)}"
        if lo <= ref["mean"] <= hi:
            ax.axhline(ref["mean"], color="0.35", ls="--", lw=1.0, label=text)
            ax.legend(fontsize=8, loc="best")
        else:
            title += f"\n{text}, off this scale"
    unit = METRICS[metric][2]
    ax.set_ylabel(f"{metric} ({unit})" if unit else metric)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)


def plot_bars(out: Path, agg: dict) -> list[Path]:
    """``bar_<metric>.png`` for each headline metric, written atomically; returns the paths."""
    from matplotlib.figure import Figure

    paths = []
    for metric in HEADLINE:
        fig = Figure(figsize=(7, 3.4), layout="tight")
        _bar_chart(fig.subplots(), agg, metric)
        path = out / f"bar_{metric}.png"
        atomic_save(path, lambda tmp, fig=fig: fig.savefig(tmp, dpi=110, format="png"))
        paths.append(path)
    return paths


def plot_examples(out: Path, agg: dict, trajs: dict, top: int = 3) -> Path:
    """``trajectories_<scenario>.png``: the top entrants' seed-0 episodes on the first scenario."""
    from ubvms_gym.viz.plotting import plot_comparison

    scen = next(iter(trajs))
    chosen = {n: trajs[scen][n][0] for n in ranking(agg)[:top] if n in trajs[scen]}
    path = out / f"trajectories_{scen}.png"
    fig = plot_comparison(chosen, title=f"Top entrants on {scen}, seed {next(iter(chosen.values())).seed}")
    return atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


def write_results(
    out: Path, entrants: list[Entrant], rows: list[dict], trajs: dict, suite: str, scen: list[str], seeds: list[int]
) -> str:
    """Write the markdown, CSV, JSON and plots into ``out``; returns the markdown."""
    agg = aggregate(rows)
    md = markdown(agg, rows, suite, seeds, {e.name: e.source for e in entrants})
    atomic_write(out / "LEADERBOARD.md", md)
    write_csv(out / "results.csv", rows)
    payload = {
        "suite": suite,
        "scenarios": scen,
        "seeds": seeds,
        "aggregate": agg,
        "ranking": ranking(agg),
        "episodes": rows,
    }
    atomic_write(out / "results.json", strict_json(payload, indent=1))
    plot_bars(out, agg)
    plot_examples(out, agg, trajs)
    return md


def write_videos(out: Path, entrants: list[Entrant], agg: dict, scenario: str) -> None:
    """``video_<entrant>.mp4`` of each top-3 entrant's seed-0 episode on ``scenario``."""
    import gymnasium as gym

    from ubvms_gym.viz.render import record_episode

    for name in ranking(agg)[:3]:
        e = next(x for x in entrants if x.name == name)
        env = gym.make("UBVMS-Station-v0", scenario=scenario, render_mode="rgb_array", **e.env_kwargs)
        record_episode(env, e.make_policy(env), out / f"video_{name}", seed=0)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--suite",
        default="test",
        choices=(*scenarios.SUITES, "seed"),
        help="scenario suite to score on ('seed' is the old name of 'paper')",
    )
    parser.add_argument("--scenarios", nargs="+", default=None, help="explicit scenario names (overrides --suite)")
    parser.add_argument("--seeds", type=int, default=10, help="seeds per scenario (0..N-1)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    parser.add_argument("--entrants", nargs="+", default=None, help="entrant names (default: all)")
    parser.add_argument(
        "--models", type=Path, default=None, help="folder of trained agents (default agents/pretrained)"
    )
    parser.add_argument(
        "--allow-pickle",
        action="store_true",
        help="also load legacy SB3 zips without a NAME.pt: unpickling runs the file's code, so only for trusted files",
    )
    parser.add_argument("--video", action="store_true", help="save a short clip of each top-3 entrant on one scenario")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error(f"--seeds must be >= 1, got {args.seeds}")
    args.suite = scenarios.canonical(args.suite)
    scen = [scenarios.canonical(s) for s in args.scenarios] if args.scenarios else scenarios.suite(args.suite)
    for s in scen:
        if s not in scenarios.available():
            parser.error(f"unknown scenario {s!r}; valid: {scenarios.available()}")
    if args.models is not None and not args.models.is_dir():
        parser.error(f"--models {args.models}: no such folder")
    models = args.models or ROOT / "agents" / "pretrained"
    try:
        found = agent_entrants(models, allow_pickle=args.allow_pickle) if models.is_dir() else []
        entrants = select(baseline_entrants() + found, args.entrants)
        load_entrants(entrants)
    except ValueError as exc:
        parser.error(str(exc))
    try:
        check_result_folder(args.out, OUTPUTS)
    except ValueError as exc:
        parser.error(f"--out {exc}")
    seeds = list(range(args.seeds))
    rows, trajs = score(entrants, scen, seeds, progress=not args.no_progress)
    suite_name = args.suite if not args.scenarios else "custom"
    with result_set(args.out, OUTPUTS) as out:
        md = write_results(out, entrants, rows, trajs, suite_name, scen, seeds)
        if args.video:
            write_videos(out, entrants, aggregate(rows), scen[0])
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
