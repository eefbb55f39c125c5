"""What learning adds, from the generated leaderboards: ``docs/learning/summary.md`` and ``score_vs_wallclock.png``.

    ubvms-learning-report [--results results] [--flipper-results results_flipper_flapping]
                          [--headroom docs/headroom/headroom.json] [--out docs/learning]

Per learned configuration of each leaderboard (a configuration pools its training seeds
``NAME__sK``): its algorithm and observation (residual expert, memory), the seeds, env steps and
wall-clock minutes per seed (the shipped cards' ``timesteps`` and ``wall_time_s``), the relative
score's IQM [95% CI] and P(improvement) over the best classical entrant (the leaderboard's own
rliable numbers, ``results.json["relative_score"]``) and the median relative score per test
scenario (the episodes' ``relative_score``). Then the head-room map against today's field: per
scenario, over the head-room study's episodes (``headroom.json``: seeds 0-4), the median of the
best classical entrant's cost (from ``results.json``) over the oracle's cost (``oracle``: the MPC
told the true current and its future, non-causal) and over the privileged controller's
(``causal``: told the true current now, the ``hold`` variant): what a causal controller could
still win per scenario, and what no controller could.

The figure: IQM (with its CI) against the mean wall-clock minutes per seed, one marker per
algorithm, one point per configuration; the classical entrants' IQM as horizontal lines. Nothing
is trained or scored here; every number comes from the files named above.

Each board's section states its run's suite and seeds. The head-room table needs a board with
every episode of the record (else exit 2 naming the missing scenario or seed). The default
``--out`` (the committed report) takes only the full runs: boards that are each the full default
run of its leaderboard (``agents.results.run_gaps``), the committed record and the shipped cards;
anything else exits 2 naming what is partial (give another ``--out``).
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

from ubvms_bench import ROOT as BENCH_ROOT

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agents.cards import PRETRAINED, configuration, lstm_text, read_card_file
from agents.results import run_gaps
from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.io import atomic_save, atomic_write, check_result_folder, read_json, result_set

ROOT = BENCH_ROOT
BOARDS = {"station, default track": "results", "station, flipper track (flapping)": "results_flipper_flapping"}
#: The run each board must be (``results.json``'s task and track): a swapped folder is refused.
TRACKS = {
    "station, default track": None,
    "station, flipper track (flapping)": {"action_mode": "flipper", "thrust_model": "flapping"},
}
MARKERS = {"ppo": "o", "sac": "s", "tqc": "^", "recurrent_ppo": "v"}
#: The files of the report's set (``--out`` holds these and nothing else).
OUTPUTS = ("summary.md", "score_vs_wallclock.png")
#: The default ``--out``: the committed report, of the full runs only (``partial_sources``).
DEFAULT_OUT = ROOT / "docs" / "learning"
#: The default ``--headroom``: the committed head-room record.
DEFAULT_HEADROOM = ROOT / "docs" / "headroom" / "headroom.json"


def learned(data: dict[str, Any]) -> list[str]:
    """The learned configurations of a leaderboard run (those with training seeds), ranked by IQM."""
    rel = data.get("relative_score") or {}
    entrants = rel.get("entrants", {})
    baselines = set(rel.get("classical", [])) | {"zero"}  # every entrant that is not learned
    names = [n for n in entrants if n not in baselines]
    return sorted(names, key=lambda n: -entrants[n]["iqm"])


def cards_of(config: str, data: dict[str, Any], models: Path) -> list[dict[str, Any]]:
    """The cards of ``config``'s training seeds that the run scored (its episodes' entrants), in
    seed order; ValueError naming a scored seed without its card in ``models``."""
    scored = sorted({r["entrant"] for r in data["episodes"] if configuration(r["entrant"])[0] == config})
    missing = [n for n in scored if not (models / f"{n}.json").is_file()]
    if missing:
        raise ValueError(f"{models}: no card for the scored entrant(s) {missing} (--models: where they are shipped)")
    return [dict(read_card_file(models / f"{n}.json")) for n in scored]


def observation_of(card: dict[str, Any]) -> str:
    """What the policy sees beyond the station env's default observation, in words (the fin-phase
    columns of ``observe_phase`` included), and for a residual what it acts on."""
    phase = ", fin phase" if card.get("env_kwargs", {}).get("observe_phase") else ""
    if card.get("expert"):
        on = {"heading": "'s heading", "amplitude_bias": "'s amplitudes and biases"}.get(
            card.get("residual_on") or "action", ""
        )
        return (
            f"residual on `{card['expert']}`{on}"
            + (", observer rate" if card.get("observer_rate") else "")
            + (f", history {card['history']}" if card.get("history") else "")
            + phase
        )
    memory = card.get("memory") or {}
    parts = ["error integral"] if memory.get("integral") else []
    parts += [f"history {memory['history']}"] if memory.get("history") else []
    lstm = lstm_text(card)  # a recurrent policy's memory is its LSTM's state
    parts += [lstm] if lstm else []
    return "plain" + (f" + {', '.join(parts)}" if parts else "") + phase


def scenario_medians(data: dict[str, Any], config: str) -> dict[str, float]:
    """Median relative score per scenario over ``config``'s training seeds' episodes."""
    scores: dict[str, list[float]] = defaultdict(list)
    for row in data["episodes"]:
        if configuration(row["entrant"])[0] == config and row.get("relative_score") is not None:
            scores[row["scenario"]].append(float(row["relative_score"]))
    return {s: float(np.median(v)) for s, v in scores.items()}


def rows_of(data: dict[str, Any], models: Path) -> list[dict[str, Any]]:
    """One row per learned configuration: its card facts and leaderboard scores."""
    entrants = data["relative_score"]["entrants"]
    out = []
    for name in learned(data):
        cards = cards_of(name, data, models)
        minutes = [c["wall_time_s"] / 60 for c in cards if c.get("wall_time_s") is not None]
        out.append({
            "name": name,
            "algo": cards[0]["algo"] if cards else "?",
            "observation": observation_of(cards[0]) if cards else "?",
            "seeds": len(cards),
            "steps": int(np.mean([c["timesteps"] for c in cards])) if cards else None,
            "minutes": (min(minutes), float(np.mean(minutes)), max(minutes)) if minutes else None,
            "iqm": entrants[name]["iqm"], "ci": entrants[name]["ci"], "p": entrants[name]["p_improvement"],
            "medians": scenario_medians(data, name),
        })  # fmt: skip
    return out


def classical_lines(data: dict[str, Any]) -> dict[str, float]:
    """Each classical entrant's IQM on the board (the reference entrants' lines of the figure)."""
    rel = data["relative_score"]
    return {n: rel["entrants"][n]["iqm"] for n in rel["classical"] if n in rel["entrants"]}


def headroom_rows(
    data: dict[str, Any], headroom: dict[str, Any], board: str = "the board", record: str = "the head-room record"
) -> dict[str, tuple[float, float]]:
    """Per scenario: median over the head-room study's episodes of today's best classical cost over
    the oracle's cost and over the privileged (causal, ``hold``) controller's cost. ValueError if
    ``data`` (``board``) lacks a scenario or seed of any of those episodes (``record``'s)."""
    best = data["relative_score"]["reference"]
    cost = {(r["entrant"], r["scenario"], r["seed"]): -float(r["return"]) for r in data["episodes"]}
    causal = {(e["scenario"], e["seed"]): e["hold_cost"] for e in headroom["privileged"]["episodes"]}
    ratios: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
    for e in headroom["episodes"]:
        need = f"an episode of {record}: the head-room table needs every episode of the record"
        if e["scenario"] not in best:
            raise ValueError(f"{board}: no scenario {e['scenario']!r} (seed {e['seed']} is {need})")
        key = (best[e["scenario"]], e["scenario"], e["seed"])
        if key not in cost:
            raise ValueError(
                f"{board}: no episode of {best[e['scenario']]!r} (the best classical entrant on {e['scenario']}) "
                f"at seed {e['seed']}, {need}"
            )
        if (e["scenario"], e["seed"]) not in causal:
            raise ValueError(f"{record}: no privileged row for its episode {e['scenario']} seed {e['seed']}")
        bad = [c for c in (e["oracle_cost"], causal[(e["scenario"], e["seed"])]) if not (c > 0 and math.isfinite(c))]
        if bad:
            raise ValueError(
                f"head-room episode {e['scenario']} seed {e['seed']}: a cost {bad[0]!r} is not positive and finite"
            )
        ratios[e["scenario"]][0].append(cost[key] / e["oracle_cost"])
        ratios[e["scenario"]][1].append(cost[key] / causal[(e["scenario"], e["seed"])])
    return {s: (float(np.median(o)), float(np.median(c))) for s, (o, c) in ratios.items()}


def run_text(data: dict[str, Any]) -> str:
    """The run a board is, in words: its suite, scenario count and seeds."""
    seeds = data.get("seeds") or sorted({int(r["seed"]) for r in data["episodes"]})
    return (
        f"The run: suite `{data.get('suite')}` ({len(data['scenarios'])} scenarios), "
        f"seeds {', '.join(str(n) for n in seeds)}."
    )


def markdown(
    boards: dict[str, tuple[dict[str, Any], list[dict[str, Any]]]], head: dict[str, tuple[float, float]], seeds: str
) -> str:
    """The generated tables (``seeds``: the head-room record's, as text)."""
    lines = ["<!-- generated by ubvms-learning-report; do not edit -->", ""]
    for title, (data, rows) in boards.items():
        scen = data["scenarios"]
        by: dict[str, list[str]] = defaultdict(list)
        for scenario, name in data["relative_score"]["reference"].items():
            by[name].append(scenario)
        refs = "; ".join(f"`{n}` on {', '.join(s)}" for n, s in by.items())
        lines += [
            f"### {title}",
            "",
            f"{run_text(data)} Best classical entrant per scenario (the reference): {refs}.",
            "",
        ]
        lines += ["| configuration | algo | observation | seeds | env steps per seed | minutes per seed | IQM [95% CI] | P(improvement) | "
                  + " | ".join(s.removeprefix("test_") for s in scen) + " |",
                  "|" + "---|" * (8 + len(scen))]  # fmt: skip
        for r in rows:
            mins = "-" if r["minutes"] is None else f"{r['minutes'][0]:.1f}-{r['minutes'][2]:.1f}"
            steps = "-" if r["steps"] is None else f"{r['steps']:,}"
            meds = " | ".join(f"{r['medians'].get(s, float('nan')):.3f}" for s in scen)
            lines.append(f"| `{r['name']}` | {r['algo']} | {r['observation']} | {r['seeds']} | {steps} | {mins} | "
                         f"{r['iqm']:.3f} [{r['ci'][0]:.3f}, {r['ci'][1]:.3f}] | {r['p']:.2f} | {meds} |")  # fmt: skip
        lines.append("")
    if head:
        lines += [f"### Head-room against today's field (the head-room record's seeds {seeds})", "",
                  "| scenario | best classical / oracle (non-causal) | best classical / privileged (causal, told the current) |",
                  "|---|---|---|"]  # fmt: skip
        lines += [f"| {s} | {o:.3f} | {c:.3f} |" for s, (o, c) in head.items()]
        lines.append("")
    return "\n".join(lines)


def grouped_lines(lines: dict[str, float], gap: float = 0.02) -> list[tuple[list[str], float]]:
    """The classical entrants' IQM lines above 0.3 (the weak ones would squash the learners'
    differences), those within ``gap`` of the line above joined under one label."""
    out: list[tuple[list[str], float]] = []
    for name, iqm in sorted(lines.items(), key=lambda kv: -kv[1]):
        if iqm <= 0.3:
            continue
        if out and out[-1][1] - iqm < gap:
            out[-1][0].append(name)
        else:
            out.append(([name], iqm))
    return out


def figure(boards: dict[str, tuple[dict[str, Any], list[dict[str, Any]]]], path: Path) -> None:
    """IQM against wall-clock per seed, one panel per board."""
    fig, axes = plt.subplots(1, len(boards), figsize=(7.5 * len(boards), 5.6), squeeze=False)
    for ax, (title, (data, rows)) in zip(axes[0], boards.items()):
        for names, iqm in grouped_lines(classical_lines(data)):
            ax.axhline(iqm, color="0.6", lw=0.8, ls="--")
            ax.text(
                1.01, iqm, ", ".join(names), transform=ax.get_yaxis_transform(), fontsize=7, va="center", color="0.3"
            )
        for r in rows:
            if r["minutes"] is None:
                continue
            lo, mean, hi = r["minutes"]
            ax.errorbar(mean, r["iqm"], xerr=[[mean - lo], [hi - mean]],
                        yerr=[[r["iqm"] - r["ci"][0]], [r["ci"][1] - r["iqm"]]],
                        fmt=MARKERS.get(r["algo"], "D"), ms=6, capsize=2, label=f"{r['name']} ({r['algo']})")  # fmt: skip
        ax.set_xlabel("wall-clock minutes per training seed (2 CPU cores; range over seeds)")
        ax.set_ylabel("relative score IQM vs best classical (95% CI)")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    fig.tight_layout()
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def partial_sources(args: argparse.Namespace, boards: dict[str, dict[str, Any]], folders: dict[str, Path]) -> list[str]:
    """What makes the report's sources other than the committed full runs, as texts: a board that is
    not the full default run of its leaderboard (``agents.results.run_gaps``), another ``--headroom``
    record or another ``--models`` folder."""
    given = [f"{folders[t] / 'results.json'}: {', '.join(gaps)}" for t, d in boards.items() if (gaps := run_gaps(d))]
    if args.headroom.resolve() != DEFAULT_HEADROOM.resolve():
        given.append(f"--headroom {args.headroom}")
    if args.models.resolve() != PRETRAINED.resolve():
        given.append(f"--models {args.models}")
    return given


@exits_on_write_failure("learning_report.py")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--results", type=Path, default=ROOT / "results", help="the default track's leaderboard folder")
    p.add_argument(
        "--flipper-results", type=Path, default=ROOT / "results_flipper_flapping", help="the flipper track's"
    )
    p.add_argument("--headroom", type=Path, default=DEFAULT_HEADROOM, help="the head-room record")
    p.add_argument("--models", type=Path, default=PRETRAINED, help="the shipped cards (wall-clock, steps)")
    p.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help="folder for summary.md and the figure (a partial run: another)"
    )
    args = p.parse_args(argv)
    folders = dict(zip(BOARDS, (args.results, args.flipper_results)))
    boards = {}
    try:
        for title, folder in folders.items():
            data = read_json(folder / "results.json", "a leaderboard's results.json")
            if not isinstance(data, dict) or not data.get("relative_score") or "episodes" not in data:
                raise ValueError(f"{folder / 'results.json'}: no relative scores (a run without a classical entrant)")
            run = (data.get("task") or "station", data.get("track"))
            if run != ("station", TRACKS[title]):
                raise ValueError(
                    f"{folder / 'results.json'}: a run of task {run[0]!r}, track {run[1]!r}, not the {title}"
                )
            boards[title] = (data, rows_of(data, args.models))
        partial = partial_sources(args, {title: data for title, (data, _) in boards.items()}, folders)
        if partial and args.out.resolve() == DEFAULT_OUT.resolve():
            p.error(
                f"{'; '.join(partial)}: a report of a partial run would replace the committed one in its default "
                f"folder {args.out}; give another --out for it"
            )
        record = read_json(args.headroom, "the head-room record")
        first = next(iter(boards))
        head = headroom_rows(boards[first][0], record, str(folders[first] / "results.json"), str(args.headroom))
        seeds = ", ".join(str(n) for n in sorted({int(e["seed"]) for e in record["episodes"]}))
        text = markdown(boards, head, seeds)
    except (ValueError, KeyError, TypeError) as exc:  # a source not as its tool writes it
        p.error(f"{exc}" if isinstance(exc, ValueError) else f"a source is not as its tool writes it: {exc!r}")
    if any((args.out / name).exists() for name in ("results.json", "LEADERBOARD.md", "headroom.json")):
        p.error(
            f"--out {args.out}: a leaderboard's or the head-room study's folder; give the report a folder of its own"
        )
    try:
        check_result_folder(args.out, OUTPUTS)  # no file of another kind there: the new set replaces the folder
    except ValueError as exc:
        p.error(f"--out {exc}")
    with result_set(args.out, OUTPUTS) as stage:  # both files appear at once, or neither changes
        atomic_write(stage / "summary.md", text)
        figure(boards, stage / "score_vs_wallclock.png")
    print(f"wrote {' and '.join(OUTPUTS)} to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
