"""How much cheaper than the best classical entrant could any controller be? The oracle's answer.

    python headroom.py --results results --seeds 0 1 2 3 4 --out docs/headroom [--starts zero]
    python headroom.py --results results --out docs/headroom --privileged-only

For every scenario of a leaderboard run (``--results``, its ``results.json``) and each evaluation
seed, ``baselines.oracle`` optimises the episode's flipper forces open loop, knowing the episode's
whole disturbance and the true plant, from the best classical entrant's own actions (plus
``--starts``). Per episode, the ceiling ``best classical cost / oracle cost`` bounds from below
the largest relative score any controller could reach there (the oracle's minimum is local, and a
causal controller cannot know the future). Aggregated like the leaderboard's relative score
(rliable IQM with a 95% stratified-bootstrap interval). Writes ``headroom.md``, ``headroom.json``
and ``headroom.png`` to ``--out`` as one set (``ubvms_gym.io.result_set``).

Beside the oracle, on the same episodes: ``baselines.privileged``, a *causal* controller (``dobc_mpc``)
told the true current at every step instead of estimating it, with the current held over its plan
(``hold``) or extrapolated at its backward-difference rate (``rate``). Its score (best classical
cost / its cost) is what perfect estimation of the present alone wins; the rest of the oracle's
head-room needs the future. It takes seconds: ``--privileged-only`` recomputes it for the episodes
of ``--out``'s recorded oracle run and rewrites the set, keeping the oracle's rows.

Every input is checked before any work: ``--out`` (``check_result_folder``), ``--block`` and
``--maxiter`` (``OracleSettings``' ranges), ``--seeds`` (integers >= 0), repeated ``--seeds``,
``--scenarios`` or ``--starts``, a new run's ``--scenarios`` (those of ``results.json``), the flags
``--render-only`` and ``--privileged-only`` would ignore (``_check_mode_flags``), ``results.json`` (``read_results``: a run of the station task on the
oracle's interface too) and a recorded ``headroom.json`` (``_recorded``: its rows consistent too); a bad
one exits 2 naming it, in one line (argparse's own after its usage line).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
import sys
from collections.abc import Sequence
from functools import cache
from pathlib import Path
from typing import Annotated, Any, NoReturn

import numpy as np

from baselines.oracle import ENV_ID, INTERFACE, OracleSettings, controller_actions, optimise
from baselines.privileged import run_privileged
from ubvms_bench import ROOT
from ubvms_bench.leaderboard import COST_FLOOR, episode_cost, interval_estimates, progress_bar
from ubvms_gym.cli import SEED_RANGE, check_unique, exits_on_write_failure, int_in
from ubvms_gym.eval.results import read_results as read_results_file
from ubvms_gym.eval.rounding import quantise, quantise_all
from ubvms_gym.io import atomic_save, check_result_folder, read_json, result_set, short, strict_json
from ubvms_gym.validation import validated

#: The default ``--out``: the committed record of the full run (``FULL_SEEDS``, every scenario of
#: ``results/``, the default settings and no extra starts), which docs and ``ubvms-learning-report`` read.
DEFAULT_OUT = Path("docs/headroom")
FULL_SEEDS = [0, 1, 2, 3, 4]


OUTPUTS = ("headroom.md", "headroom.json", "headroom.png")
#: The relative score a learned configuration is asked to reach (its IQM), drawn on the plot.
TARGET = 1.15
#: The privileged controller's variants: the true current held over the plan, or extrapolated at its rate.
VARIANTS = ("hold", "rate")
#: The task the oracle runs (``baselines.oracle.ENV_ID``'s): the baselines it starts from are that task's.
ORACLE_TASK = "station"
#: The largest cost or score a recorded row may hold: far beyond any episode's, and small enough that
#: the statistics' sums and squares over any number of rows stay finite (1e308 made the IQM inf).
MAX_VALUE = 1e30


@cache
def _file_models() -> tuple[type, type]:
    """The models of what ``headroom.py`` reads: a leaderboard run's ``results.json``
    (``ubvms_gym.eval.results``) and its own ``headroom.json`` (the keys read; others, which the
    writers add, are allowed)."""
    from pydantic import ConfigDict, Field

    from ubvms_gym.eval.results import models
    from ubvms_gym.validation import Integer, Model, Number

    class Open(Model):
        model_config = ConfigDict(extra="allow", frozen=True)

    Seed = Annotated[Integer, Field(ge=0, description="an integer >= 0")]
    Positive = Annotated[Number, Field(gt=0, le=MAX_VALUE)]

    class Row(Open):
        scenario: str
        seed: Seed
        reference: str
        reference_cost: Positive
        oracle_cost: Positive
        ceiling: Positive

    class PrivilegedRow(Open):
        scenario: str
        seed: Seed
        reference: str
        reference_cost: Positive
        hold_cost: Positive
        hold_score: Positive
        rate_cost: Positive
        rate_score: Positive

    class Privileged(Open):
        command: str
        episodes: Annotated[list[PrivilegedRow], Field(min_length=1, description="a non-empty list of episodes")]

    class Record(Open):
        settings: OracleSettings
        command: str
        episodes: Annotated[list[Row], Field(min_length=1, description="a non-empty list of episodes")]
        privileged: Privileged | None = None

    return models()["headroom"], Record


def read_results(folder: Path) -> dict[str, Any]:
    """``folder``'s ``results.json``, checked to hold what the head-room reads (each episode's
    entrant, scenario, seed and return, the best classical entrant per scenario, a finite return for
    each of its episodes) and to be scored on the oracle's task and interface (``_check_interface``);
    ValueError naming the file and the key."""
    path = folder / "results.json"
    data = read_results_file(folder, "headroom")
    _check_interface(data, path)
    if data["relative_score"] is None:
        raise ValueError(
            f"{path}: relative_score is null: that run scored no classical entrant, so no episode has a best "
            "classical cost to compare with; give a leaderboard run with the baselines"
        )
    ref = data["relative_score"]["reference"]
    _check_reference(ref, path)
    seen: dict[tuple[str, str, int], int] = {}
    for k, r in enumerate(data["episodes"]):
        key = (r["entrant"], r["scenario"], int(r["seed"]))
        if key in seen:  # the leaderboard writes each episode once; a second would override the first
            raise ValueError(
                f"{path}: episodes[{k}] repeats episodes[{seen[key]}] ({key[0]!r} on {key[1]}, seed {key[2]})"
            )
        seen[key] = k
        if ref.get(r["scenario"]) != r["entrant"]:
            continue
        if not (r["return"] is not None and math.isfinite(r["return"])):
            raise ValueError(
                f"{path}: episodes[{k}].return must be finite ({r['entrant']!r} is the best classical entrant "
                f"on {r['scenario']}), got {r['return']}"
            )
        if r["return"] > 0.0:  # every reward is minus a weighted cost (weights >= 0)
            raise ValueError(
                f"{path}: episodes[{k}].return must be <= 0 (a return is minus a cost; {r['entrant']!r} is the "
                f"best classical entrant on {r['scenario']}), got {r['return']}"
            )
    return data


def _check_interface(data: dict[str, Any], path: Path) -> None:
    """ValueError naming ``path`` (``--results``) unless its run was scored on the station task with
    the oracle's interface (``baselines.oracle.INTERFACE``): the oracle and the privileged controller
    replay the baselines there, so best classical costs of another task or physics are not theirs."""
    task = data.get("task", "station")
    if task != ORACLE_TASK:
        raise ValueError(
            f"{path}: task {task!r}: --results is a leaderboard run of the {task} task; the oracle and the "
            f"privileged controller run the {ORACLE_TASK} task ({ENV_ID}): give a {ORACLE_TASK} run"
        )
    track = data.get("track")
    if track is not None and {**INTERFACE, **track} != INTERFACE:
        scored = ", ".join(f"{k}={v!r}" for k, v in track.items())
        wanted = ", ".join(f"{k}={v!r}" for k, v in INTERFACE.items())
        raise ValueError(
            f"{path}: track {short(track)}: --results was scored with {scored}; the oracle and the privileged "
            f"controller replay the baselines with {wanted}, so its costs are of other physics: give a run of "
            "the default track (leaderboard.py without --action-mode and --thrust-model)"
        )


def _check_reference(ref: dict[str, str], path: Path) -> None:
    """ValueError naming ``path`` unless ``ref`` (``relative_score.reference``) maps shipped scenarios
    to baselines: the oracle starts from that baseline's actions on that scenario."""
    import baselines
    from ubvms_gym.sim import scenarios

    for scen, name in ref.items():
        if scen not in scenarios.available():
            raise ValueError(f"{path}: relative_score.reference has unknown scenario {short(scen)}")
        if name not in baselines.available(ORACLE_TASK):
            raise ValueError(
                f"{path}: relative_score.reference[{scen!r}] {short(name)} is no baseline; valid: "
                f"{baselines.available(ORACLE_TASK)} (the {ORACLE_TASK} task's, which the oracle runs)"
            )


class ReplayMismatch(ValueError):
    """results.json's best classical cost of an episode is not what its replay here costs."""


#: How far (relative) results.json's best classical cost may be from its replay here: both are
#: rounded to 6 significant digits (``quantise``), so 1e-5 covers the rounding alone.
REPLAY_TOLERANCE = 2e-5


def reference_costs(results: dict[str, Any]) -> dict[tuple[str, int], tuple[str, float]]:
    """(scenario, seed) -> (best classical entrant there, its episode cost), from ``results.json``."""
    ref = results["relative_score"]["reference"]
    return {
        (r["scenario"], int(r["seed"])): (r["entrant"], episode_cost(r["return"]))
        for r in results["episodes"]
        if ref.get(r["scenario"]) == r["entrant"]
    }


def episode_headroom(scenario: str, seed: int, reference: str, ref_cost: float, starts: Sequence[str],
                     settings: OracleSettings) -> dict[str, Any]:  # fmt: skip
    """One episode's oracle against its best classical entrant: costs (``quantise``d as recorded, so
    the ceiling and its statistics are computed from 6-digit values), ceiling and the work done."""
    names = [reference, *[s for s in starts if s != reference]]
    res = optimise(scenario, seed, [controller_actions(n, scenario, seed) for n in names], settings)
    ref_cost, cost = quantise(ref_cost), quantise(res.cost)
    replayed = quantise(res.start_costs[0])
    if abs(replayed - ref_cost) > REPLAY_TOLERANCE * ref_cost:
        # The reference's own actions replayed here: results.json's cost must be the same episode's.
        raise ReplayMismatch(
            f"{reference!r} on {scenario}, seed {seed}, costs {replayed} replayed here but {ref_cost} in "
            "results.json: not a cost of this episode (an edited file, or another run's)"
        )
    return {
        "scenario": scenario,
        "seed": seed,
        "reference": reference,
        "reference_cost": ref_cost,
        "oracle_cost": cost,
        "ceiling": quantise(ref_cost / max(cost, COST_FLOOR)),
        "starts": dict(zip(names, quantise_all(list(res.start_costs)))),
        "evaluations": res.evaluations,
        "iterations": res.iterations,
        "converged": res.converged,
    }


def privileged_rows(
    jobs: Sequence[tuple[str, int]], refs: dict[tuple[str, int], tuple[str, float]]
) -> list[dict[str, Any]]:
    """Per episode ``(scenario, seed)`` of ``jobs`` the privileged causal MPC's cost (``quantise``d as
    recorded) and score (best classical cost / its cost) in each of ``VARIANTS``; one vector env per
    scenario and variant."""
    seeds: dict[str, list[int]] = {}
    for sc, s in jobs:
        seeds.setdefault(sc, []).append(int(s))
    rows = []
    for sc, ss in seeds.items():
        cost = {v: [quantise(episode_cost(float(t.reward.sum()))) for t in run_privileged(sc, ss, rate=v == "rate")]
                for v in VARIANTS}  # fmt: skip
        for i, s in enumerate(ss):
            name, ref_cost = refs[(sc, s)][0], quantise(refs[(sc, s)][1])
            row: dict[str, Any] = {"scenario": sc, "seed": s, "reference": name, "reference_cost": ref_cost}
            for v in VARIANTS:
                row[f"{v}_cost"] = cost[v][i]
                row[f"{v}_score"] = quantise(ref_cost / max(cost[v][i], COST_FLOOR))
            rows.append(row)
    return rows


def summarise_privileged(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per scenario and variant the score's median; per variant its IQM [95% CI] by rliable."""
    per = {
        scen: {v: float(np.median([r[f"{v}_score"] for r in rows if r["scenario"] == scen])) for v in VARIANTS}
        for scen in dict.fromkeys(r["scenario"] for r in rows)
    }
    overall = {}
    for v in VARIANTS:
        m = np.array([[r[f"{v}_score"] for r in rows]])
        est = interval_estimates({v: m}, np.ones_like(m))[v]
        overall[v] = {"iqm": est["iqm"], "ci": est["ci"]}
    return {"scenarios": per, "overall": overall, "episodes": len(rows)}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per scenario the ceiling's median, min and max; overall its IQM [95% CI] by rliable."""
    per = {}
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        x = np.array([r["ceiling"] for r in rows if r["scenario"] == scen])
        cost = np.array([r["oracle_cost"] for r in rows if r["scenario"] == scen])
        ref = np.array([r["reference_cost"] for r in rows if r["scenario"] == scen])
        per[scen] = {"n": int(x.size), "median": float(np.median(x)), "min": float(x.min()), "max": float(x.max()),
                     "reference_cost": float(ref.mean()), "oracle_cost": float(cost.mean())}  # fmt: skip
    m = np.array([[r["ceiling"] for r in rows]])
    overall = interval_estimates({"oracle": m}, np.ones_like(m))["oracle"]
    return {"scenarios": per, "iqm": overall["iqm"], "ci": overall["ci"], "episodes": len(rows)}


def markdown(summary: dict[str, Any], rows: list[dict[str, Any]], settings: OracleSettings, command: str) -> str:
    ref = {r["scenario"]: r["reference"] for r in rows}
    lines = [
        "# Head-room: the oracle against the best classical entrant",
        "",
        f"Generated by `{command}`; do not edit. Ceiling = best classical cost / oracle cost per episode:",
        "the oracle knows the episode's whole disturbance and the true plant and optimises its flipper forces",
        f"open loop (`baselines/oracle.py`: block {settings.block}, at most {settings.maxiter} L-BFGS-B iterations),",
        "so the ceiling bounds from below the most any controller could win there (the optimum is local: a",
        "causal controller may beat it, as the section below flags).",
        "",
        f"**IQM of the ceiling over {summary['episodes']} episodes: {summary['iqm']:.3f} "
        f"[{summary['ci'][0]:.3f}, {summary['ci'][1]:.3f}]** (rliable, 95% stratified bootstrap).",
        "",
        "| scenario | best classical | its mean cost | oracle mean cost | ceiling median | min | max | n |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scen, s in summary["scenarios"].items():
        lines.append(f"| {scen} | `{ref[scen]}` | {s['reference_cost']:.3f} | {s['oracle_cost']:.3f} | "
                     f"{s['median']:.3f} | {s['min']:.3f} | {s['max']:.3f} | {s['n']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def beaten(priv_rows: list[dict[str, Any]], rows: list[dict[str, Any]]) -> list[tuple[str, int, float, float]]:
    """Episodes where the privileged causal controller beats the oracle's local optimum:
    (scenario, seed, its best variant's score, the ceiling)."""
    ceiling = {(r["scenario"], int(r["seed"])): r["ceiling"] for r in rows}
    out = []
    for r in priv_rows:
        c, s = ceiling.get((r["scenario"], int(r["seed"]))), max(r[f"{v}_score"] for v in VARIANTS)
        if c is not None and s > c:
            out.append((r["scenario"], int(r["seed"]), s, c))
    return out


def privileged_markdown(
    priv: dict[str, Any], oracle: dict[str, Any], flagged: list[tuple[str, int, float, float]]
) -> str:
    """The section on the privileged causal controller, beside the oracle's medians, with the
    ``flagged`` episodes (``beaten``) where it beats the oracle's local optimum."""
    o = priv["summary"]["overall"]
    lines = [
        "",
        "## A causal controller told the true current",
        "",
        f"Generated by `{priv['command']}`. `baselines/privileged.py`: `dobc_mpc` (same MPC, gains and nominal",
        "plant) whose plan uses the true current at each step instead of the observer's estimate, held over",
        "the plan (`hold`) or extrapolated at its backward-difference rate (`rate`). Score = best classical",
        "cost / its cost, on the oracle's episodes: what perfect knowledge of the present wins with the same",
        'MPC; the rest of the ceiling needs the future or better control (docs/leaderboard.md, "Head-room").',
        "",
        f"**IQM over {priv['summary']['episodes']} episodes: hold {o['hold']['iqm']:.3f} "
        f"[{o['hold']['ci'][0]:.3f}, {o['hold']['ci'][1]:.3f}], rate {o['rate']['iqm']:.3f} "
        f"[{o['rate']['ci'][0]:.3f}, {o['rate']['ci'][1]:.3f}]** (rliable, 95% stratified bootstrap).",
        "",
        "| scenario | score median, hold | score median, rate | oracle's ceiling median |",
        "|---|---|---|---|",
    ]
    for scen, s in priv["summary"]["scenarios"].items():
        ceiling = oracle["scenarios"].get(scen, {}).get("median", float("nan"))
        lines.append(f"| {scen} | {s['hold']:.3f} | {s['rate']:.3f} | {ceiling:.3f} |")
    for scen, seed, score, ceiling in flagged:
        lines += ["", f"**The oracle's optimum is local:** in {scen} seed {seed} the causal controller scores "
                  f"{score:.3f}, above the oracle's ceiling {ceiling:.3f}."]  # fmt: skip
    return "\n".join(lines) + "\n"


def plot(path: Path, rows: list[dict[str, Any]], priv_rows: list[dict[str, Any]] | None = None) -> Path:
    """Per scenario the episodes' ceilings (points) and median (bar), with parity and the target;
    with ``priv_rows``, the privileged causal controller's ``hold`` scores beside them (triangles)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    for i, scen in enumerate(scens):
        x = np.array([r["ceiling"] for r in rows if r["scenario"] == scen])
        ax.bar(i, np.median(x) - 1.0, bottom=1.0, color="tab:blue", alpha=0.35, width=0.6)
        ax.plot(np.full(x.size, i) + np.linspace(-0.15, 0.15, x.size), x, "o", color="tab:blue", ms=4,
                label="oracle's ceiling (non-causal)" if i == 0 else None)  # fmt: skip
        p = np.array([r["hold_score"] for r in priv_rows or [] if r["scenario"] == scen])
        if p.size:
            ax.plot(np.full(p.size, i + 0.3), p, "v", color="tab:orange", ms=4, alpha=0.8,
                    label="causal, told the true current" if i == 0 else None)  # fmt: skip
    ax.axhline(1.0, color="k", lw=1, label="parity with the best classical entrant")
    low = min([0.95] + [r["hold_score"] * 0.95 for r in priv_rows or []])
    ax.set_ylim(bottom=low)  # the parity line (and every point) inside the axes, not on its edge
    ax.axhline(TARGET, color="tab:red", lw=1, ls="--", label=f"the target IQM ({TARGET})")
    ax.set_xticks(range(len(scens)), [s.removeprefix("test_") for s in scens], rotation=20)
    # Log scale: a ratio's natural axis, and one saturated episode (x13) does not flatten the rest.
    ax.set_yscale("log")
    top = max([r["ceiling"] for r in rows] + [r["hold_score"] for r in priv_rows or []])
    ticks = [t for t in (0.8, 1.0, TARGET, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0) if low <= t <= top * 1.2]
    ax.set_yticks(ticks, [f"{t:g}" for t in ticks])
    ax.minorticks_off()
    ax.set_ylabel("best classical cost / its cost")
    ax.legend(loc="upper left", fontsize=8)
    try:
        return atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110))
    finally:
        plt.close(fig)


def _bounds(name: str) -> tuple[int, int]:
    """The range [low, high] of ``OracleSettings``' integer field ``name``."""
    meta = OracleSettings.__pydantic_fields__[name].metadata  # type: ignore[attr-defined]  # a pydantic dataclass
    return next(m.ge for m in meta if hasattr(m, "ge")), next(m.le for m in meta if hasattr(m, "le"))


def _error(message: str) -> NoReturn:
    """Exit as argparse does on a bad command line, in one line: the message on stderr, status 2."""
    print(f"headroom.py: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--results", type=Path, default=Path("results"), help="a leaderboard run's folder (its results.json)"
    )
    ap.add_argument(
        "--seeds", type=int_in(*SEED_RANGE), nargs="+", default=FULL_SEEDS, help="evaluation seeds (of that run)"
    )
    ap.add_argument("--scenarios", nargs="+", default=None, help="scenarios (default: all of that run)")
    ap.add_argument("--starts", nargs="*", default=[], help="more baselines to start the oracle from")
    ap.add_argument(
        "--block", type=int_in(*_bounds("block")), default=OracleSettings().block, help="control periods per knot"
    )
    ap.add_argument(
        "--maxiter", type=int_in(*_bounds("maxiter")), default=OracleSettings().maxiter, help="L-BFGS-B iterations"
    )
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="a partial run needs another folder than the default")
    ap.add_argument("--no-progress", action="store_true", help="hide the progress bar (stderr)")
    ap.add_argument("--verbose", action="store_true",
                    help="print each episode where the privileged controller beats the oracle (default: one line)")  # fmt: skip
    ap.add_argument("--render-only", action="store_true", help="rewrite md and png from --out's headroom.json")
    ap.add_argument("--privileged-only", action="store_true",
                    help="recompute the privileged causal rows on --out's recorded episodes; keep its oracle rows")  # fmt: skip
    return ap


@exits_on_write_failure("headroom.py")
def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    args.argv = argv
    if args.render_only and args.privileged_only:
        parser().error("--render-only and --privileged-only exclude each other")
    try:
        record, refs, jobs = _checked_inputs(args)
    except ValueError as exc:
        _error(str(exc))
    command = shlex.join(["python", "headroom.py", *argv])
    if args.render_only:
        return render_only(args.out, record, args.verbose)
    if args.privileged_only:
        assert record is not None  # --privileged-only reads a recorded run (_checked_inputs)
        return privileged_only(args.out, refs, record, command, args.verbose)
    settings = OracleSettings(block=args.block, maxiter=args.maxiter)
    try:  # a results.json cost its replay contradicts is found only once its episode is replayed
        rows = [episode_headroom(sc, s, *refs[(sc, s)], args.starts, settings)
                for sc, s in progress_bar(jobs, desc="oracle", unit="episode", disable=args.no_progress)]  # fmt: skip
    except ReplayMismatch as exc:
        _error(f"{args.results / 'results.json'}: {exc}")
    write(args.out, rows, settings, command, privileged(jobs, refs, command), args.verbose)
    return 0


def _checked_inputs(
    args: argparse.Namespace,
) -> tuple[dict[str, Any] | None, dict[tuple[str, int], tuple[str, float]], list[tuple[str, int]]]:
    """``(the recorded run or None, reference costs, the episodes to run)``, every input checked
    before any work; ValueError naming the bad one."""
    try:
        check_result_folder(args.out, OUTPUTS)
    except ValueError as exc:
        raise ValueError(f"--out {exc}") from None
    record = _recorded(args.out) if args.render_only or args.privileged_only else None
    if args.render_only:
        _check_mode_flags(args)
        return record, {}, []
    import baselines

    for flag in ("seeds", "scenarios", "starts"):
        check_unique(f"--{flag}", getattr(args, flag) or ())
    valid = baselines.available(ORACLE_TASK)
    unknown = [s for s in args.starts if s not in valid]
    if unknown:
        raise ValueError(
            f"--starts {unknown}: unknown baseline(s); valid: {valid} (the {ORACLE_TASK} task's, which the oracle runs)"
        )
    results = read_results(args.results)
    refs = reference_costs(results)
    if record is not None:
        jobs = [(r["scenario"], int(r["seed"])) for r in record["episodes"]]
        _check_refs(jobs, refs, args.results, f" (episodes of {args.out / 'headroom.json'})")
        _check_mode_flags(args)
    else:
        unknown = [s for s in args.scenarios or () if s not in results["scenarios"]]
        if unknown:
            raise ValueError(
                f"--scenarios {short(unknown)}: not scenarios of {args.results / 'results.json'}; "
                f"valid: {short(results['scenarios'])}"
            )
        jobs = [(sc, s) for sc in args.scenarios or results["scenarios"] for s in args.seeds]
        _check_refs(jobs, refs, args.results)
        partial = partial_flags(args)
        if partial and args.out.resolve() in {DEFAULT_OUT.resolve(), (ROOT / DEFAULT_OUT).resolve()}:
            raise ValueError(
                f"{', '.join(partial)}: a partial run would replace the committed head-room record in its default "
                f"folder {DEFAULT_OUT}; give another --out for it"
            )
    return record, refs, jobs


def partial_flags(args: argparse.Namespace) -> list[str]:
    """The flags of a new run that make it less than (or other than) the committed full run."""
    given = []
    if set(args.seeds) != set(FULL_SEEDS):  # their order is no matter
        given.append(f"--seeds {' '.join(map(str, args.seeds))}")
    if args.scenarios is not None:
        given.append(f"--scenarios {' '.join(args.scenarios)}")
    if args.starts:
        given.append(f"--starts {' '.join(args.starts)}")
    if args.block != OracleSettings().block:
        given.append(f"--block {args.block}")
    if args.maxiter != OracleSettings().maxiter:
        given.append(f"--maxiter {args.maxiter}")
    if args.results.resolve() != (ROOT / "results").resolve():  # the repository's, wherever the command runs
        given.append(f"--results {args.results}")
    return given


#: The flags each mode uses besides ``--out`` (``--no-progress`` and ``--verbose``, display choices, are taken by all).
MODE_FLAGS = {"render_only": ("render_only",), "privileged_only": ("privileged_only", "results")}


def given_flags(argv: Sequence[str]) -> list[str]:
    """The destinations of the flags ``argv`` gives (also abbreviated or as ``--flag=value``), in the
    parser's order: ``argv`` parsed with every default suppressed, so only given flags are set."""
    ap = parser()
    for action in ap._actions:
        action.default = argparse.SUPPRESS
    given = vars(ap.parse_args(list(argv)))
    return [a.dest for a in ap._actions if a.dest in given]


def _check_mode_flags(args: argparse.Namespace) -> None:
    """ValueError naming the flags ``--render-only`` or ``--privileged-only`` (``args``) would ignore:
    the first uses only ``--out``'s record, the second that and ``--results``; others (``--seeds``,
    ``--scenarios``, ``--starts``, ``--block``, ``--maxiter``) are the oracle run's."""
    mode = "render_only" if args.render_only else "privileged_only"
    keep = {*MODE_FLAGS[mode], "out", "no_progress", "verbose"}
    ignored = [d for d in given_flags(args.argv) if d not in keep]
    if ignored:
        flags = ", ".join("--" + d.replace("_", "-") for d in ignored)
        uses = "--out's recorded run" + (" and --results" if mode == "privileged_only" else "")
        raise ValueError(
            f"--{mode.replace('_', '-')} ignores {flags}: it uses only {uses} (the episodes and the oracle's "
            "settings are the record's); drop them"
        )


def privileged(
    jobs: Sequence[tuple[str, int]], refs: dict[tuple[str, int], tuple[str, float]], command: str
) -> dict[str, Any]:
    """The privileged section's record: its rows, their summary and the command that made them."""
    rows = privileged_rows(jobs, refs)
    return {"summary": summarise_privileged(rows), "command": command, "episodes": rows}


def _check_refs(jobs: Sequence[tuple[str, int]], refs: dict[tuple[str, int], tuple[str, float]], results: Path,
                of: str = "") -> None:  # fmt: skip
    """ValueError naming the first episodes of ``jobs`` the leaderboard run ``results`` has no reference for."""
    missing = [j for j in jobs if j not in refs]
    if missing:
        raise ValueError(f"{results / 'results.json'} has no best-classical episode for {missing[:3]}{of}")


def privileged_only(
    out: Path,
    refs: dict[tuple[str, int], tuple[str, float]],
    record: dict[str, Any],
    command: str,
    verbose: bool = False,
) -> int:
    """Recompute the privileged section on the episodes of ``out``'s recorded oracle run ``record``
    (``_recorded``); rewrite the set."""
    jobs = [(r["scenario"], int(r["seed"])) for r in record["episodes"]]
    write(
        out,
        record["episodes"],
        OracleSettings(**record["settings"]),
        record["command"],
        privileged(jobs, refs, command),
        verbose,
    )
    return 0


#: How many scenarios (most head-room first) the run's summary prints.
SUMMARY_TOP = 3


def summary_lines(out: Path, summary: dict[str, Any], priv: dict[str, Any] | None,
                  flagged: list[tuple[str, int, float, float]]) -> list[str]:  # fmt: skip
    """The lines a run prints without ``--verbose``: the ceiling's IQM, the ``SUMMARY_TOP`` scenarios
    of the largest median ceiling, the privileged IQMs, one line counting the ``flagged`` episodes
    (``beaten``) and where the files went."""
    lines = [f"ceiling IQM {summary['iqm']:.3f} [{summary['ci'][0]:.3f}, {summary['ci'][1]:.3f}] -> {out}"]
    per = summary["scenarios"]
    for scen in sorted(per, key=lambda s: -per[s]["median"])[:SUMMARY_TOP]:
        lines.append(f"  {scen}: ceiling median {per[scen]['median']:.3f} (n={per[scen]['n']})")
    if priv is not None:
        o = priv["summary"]["overall"]
        lines.append(f"privileged causal IQM: hold {o['hold']['iqm']:.3f}, rate {o['rate']['iqm']:.3f}")
    if flagged:
        where = ", ".join(f"{scen} seed {seed}" for scen, seed, _, _ in flagged[:3])
        more = f" and {len(flagged) - 3} more" if len(flagged) > 3 else ""
        lines.append(f"warning: in {len(flagged)} episode(s) ({where}{more}) the privileged causal controller beats "
                     "the oracle's local optimum; more --maxiter or --starts may find more (--verbose: each)")  # fmt: skip
    lines.append(f"wrote {', '.join(OUTPUTS)} to {out}")
    return lines


def write(out: Path, rows: list[dict[str, Any]], settings: OracleSettings, command: str,
          priv: dict[str, Any] | None = None, verbose: bool = False) -> None:  # fmt: skip
    """The result set (``OUTPUTS``) of ``rows`` (and the privileged section ``priv``) into ``out``, swapped in whole.
    Prints ``summary_lines``, or with ``verbose`` each flagged episode and the IQMs.

    Rows, summaries and every other number written are ``quantise``d (6 significant digits), the
    summaries computed from the quantised rows: a recorded run's rows (``--render-only``) as a new
    run's, whose costs are quantised at the source.
    """
    rows = quantise_all(rows)
    summary = quantise_all(summarise(rows))
    if priv is not None:  # its summary again from the quantised rows, as the oracle's
        priv_rows = quantise_all(priv["episodes"])
        priv = {**priv, "summary": quantise_all(summarise_privileged(priv_rows)), "episodes": priv_rows}
    with result_set(out, OUTPUTS) as stage:
        record = {"summary": summary, "settings": dataclasses.asdict(settings), "command": command, "episodes": rows}
        text = markdown(summary, rows, settings, command)
        if priv is not None:
            record["privileged"] = priv
            flagged = beaten(priv["episodes"], rows)
            text += privileged_markdown(priv, summary, flagged)
            for scen, seed, score, ceiling in flagged if verbose else ():
                print(f"warning: in {scen} seed {seed} the privileged causal controller ({score:.3f}) beats "
                      f"the oracle's local optimum ({ceiling:.3f}); more --maxiter or --starts may find more")  # fmt: skip
        (stage / "headroom.json").write_text(strict_json(record, indent=1))
        (stage / "headroom.md").write_text(text)
        plot(stage / "headroom.png", rows, priv["episodes"] if priv else None)
    if not verbose:
        print("\n".join(summary_lines(out, summary, priv, flagged if priv is not None else [])))
        return
    print(f"ceiling IQM {summary['iqm']:.3f} [{summary['ci'][0]:.3f}, {summary['ci'][1]:.3f}] -> {out}")
    if priv is not None:
        o = priv["summary"]["overall"]
        print(f"privileged causal IQM: hold {o['hold']['iqm']:.3f}, rate {o['rate']['iqm']:.3f}")


def render_only(out: Path, record: dict[str, Any] | None = None, verbose: bool = False) -> int:
    """Rewrite ``out``'s set from its ``headroom.json`` (``record``, read if None) without running the
    oracle (a new plot or table layout), with the settings and command recorded there."""
    record = _recorded(out) if record is None else record
    write(out, record["episodes"], OracleSettings(**record["settings"]), record["command"], record.get("privileged"),
          verbose)  # fmt: skip
    return 0


def _recorded(out: Path) -> dict[str, Any]:
    """``out``'s headroom.json, checked to hold the oracle run's settings, command and rows (and
    those of its privileged section); ValueError naming the file and the key."""
    path = out / "headroom.json"
    if not path.is_file():
        raise ValueError(f"{path}: no recorded head-room run; run headroom.py without --render-only/--privileged-only")
    record = read_json(path, "a recorded head-room run")
    validated(_file_models()[1], record, str(path), what="headroom.json")
    _check_rows(record, path)
    return record


def _check_rows(record: dict[str, Any], path: Path) -> None:
    """ValueError naming ``path`` and the row unless the validated ``record``'s rows are consistent
    (``_row_keys``) and its privileged rows are the oracle rows' episodes, with their references."""
    oracle = _row_keys(record["episodes"], "episodes", [("ceiling", "oracle_cost")], path)
    if record.get("privileged") is None:
        return
    ratios = [(f"{v}_score", f"{v}_cost") for v in VARIANTS]
    privileged = _row_keys(record["privileged"]["episodes"], "privileged.episodes", ratios, path)
    for k, (key, r) in enumerate(privileged.items()):
        o = oracle.get(key)
        if o is None:
            raise ValueError(f"{path}: privileged.episodes[{k}] (episode {key}) is no oracle row's episode")
        if o["reference"] != r["reference"] or not math.isclose(o["reference_cost"], r["reference_cost"], rel_tol=1e-5):
            raise ValueError(
                f"{path}: privileged.episodes[{k}] (episode {key}) has another reference or reference_cost "
                f"({r['reference']!r}, {r['reference_cost']}) than its oracle row ({o['reference']!r}, "
                f"{o['reference_cost']})"
            )
    missing = [key for key in oracle if key not in privileged]
    if missing:
        raise ValueError(f"{path}: privileged.episodes has no row for the oracle's episode(s) {missing[:3]}")


def _row_keys(
    rows: list[dict[str, Any]], table: str, ratios: list[tuple[str, str]], path: Path
) -> dict[tuple[str, int], dict[str, Any]]:
    """``{(scenario, seed): row}`` of ``rows`` (``table`` of ``path``); ValueError naming the row
    unless each is of a shipped station scenario and baseline, appears once, and each ``(score,
    cost)`` of ``ratios`` holds ``score = reference_cost / cost`` (to 1e-5, as recorded)."""
    import baselines
    from ubvms_gym.sim import scenarios

    station = [n for n in scenarios.available() if scenarios.load(n).get("task", "station") == ORACLE_TASK]
    keys: dict[tuple[str, int], dict[str, Any]] = {}
    for k, r in enumerate(rows):
        where = f"{path}: {table}[{k}]"
        if r["scenario"] not in station:
            raise ValueError(f"{where}.scenario {short(r['scenario'])} is no shipped {ORACLE_TASK} scenario")
        if r["reference"] not in baselines.available(ORACLE_TASK):
            raise ValueError(f"{where}.reference {short(r['reference'])} is no {ORACLE_TASK} baseline")
        for score, cost in ratios:
            want = r["reference_cost"] / max(r[cost], COST_FLOOR)
            if not math.isclose(r[score], want, rel_tol=1e-5):
                raise ValueError(
                    f"{where}.{score} is {r[score]}, but reference_cost / {cost} is {want:.6g}: "
                    "the row contradicts itself"
                )
        key = (r["scenario"], int(r["seed"]))
        if key in keys:
            raise ValueError(f"{where}: episode {key} appears twice")
        keys[key] = r
    return keys


if __name__ == "__main__":
    raise SystemExit(main())
