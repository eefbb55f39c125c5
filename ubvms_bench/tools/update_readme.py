"""Fill the generated sections of README.md and docs/*.md from the project's own outputs (never by hand).

ubvms-update-readme [--results results] [--reproduction docs/reproduction] [--throughput docs/throughput.json]
                              [--track-results results_track] [--tracking docs/tracking]
                              [--intervention-results results_intervention]

A generated section sits between ``<!-- BEGIN name (...) -->`` and ``<!-- END name -->``:

| file | section | source |
|---|---|---|
| README.md | leaderboard | results/LEADERBOARD.md (without its title, per-scenario table, metric definitions and sources; the ranked table with ``STATION_COLUMNS``) |
| README.md | track-leaderboard | results_track/LEADERBOARD.md's ranked table, a few columns (``TRACK_COLUMNS``) |
| README.md | claims | the claims table of docs/reproduction/claims.md, its claim and pass columns (``CLAIM_COLUMNS``); ``check_claims``: claims.md is ``claims_markdown`` of the claims.json beside it, whose claims are ``judge`` of its metrics |
| README.md | performance-summary | the targets of docs/throughput.json, with their measured rows; ``check_throughput``: each value the median of its samples, each ratio value / reference, the targets ``throughput_report.TARGETS`` with the statuses of the rows, the markdown ``render_markdown`` of the rows |
| docs/reproduction.md | reproduction | docs/reproduction/claims.md (``check_claims``) |
| docs/performance.md | performance | docs/throughput.json's markdown (machine, every row; ``check_throughput``) |
| docs/performance.md | cold-start | docs/cold_start.json's markdown (benchmarks/cold_start.py: the first step per task, cold and warm); ``check_cold_start``: each number the median of its samples, the markdown ``cold_start_report.markdown`` of the rows |
| docs/tracking.md | tracking-figure | docs/tracking/errors.md (ubvms-track-figure), without its comment line; ``check_tracking``: errors.md is ``track_figure.table`` of the errors.json beside it, which holds every entrant and metric per seed |
| docs/intervention.md | intervention-leaderboard | results_intervention/LEADERBOARD.md's ranked table, the columns ``INTERVENTION_COLUMNS`` |
| docs/leaderboard.md | scenario-spread | results/results.json: each test scenario's best and worst classical mean cost (``spread_md``) |

A source that does not exist leaves its sections as they are; a file without its section raises. A
source flag given by hand must name an existing folder (``--throughput``: file), else exit 2. Each
file is rewritten only if its text changed (``updated``), else left as it is (``unchanged``). Before
anything is written every source is checked against what made it (a leaderboard's run:
``check_published``; the rest: ``SOURCE_CHECKS``); a mismatch exits 2 naming the file, the claim,
row, target or line, and the command that makes the source again.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

from ubvms_bench import ROOT as BENCH_ROOT
from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.io import atomic_write, short

ROOT = BENCH_ROOT  # the repository's root
#: The columns of the station leaderboard the README shows; the full table is in results/LEADERBOARD.md.
STATION_COLUMNS = ("rank", "entrant", "return", "rms_pos", "chattering", "failure", "relative score IQM")
#: The columns of the reproduction's claims table the README shows; the full table is in docs/reproduction.md.
CLAIM_COLUMNS = ("claim", "pass")
#: The columns of the tracking leaderboard the README shows (headers starting with these names).
TRACK_COLUMNS = ("rank", "entrant", "return", "rms_pos", "failure", "relative score IQM")
#: The columns of the intervention leaderboard docs/intervention.md shows (the README has only a link).
INTERVENTION_COLUMNS = ("rank", "entrant", "return", "iae", "hold_pos", "hold_psi", "max_dev", "chattering",
                        "failure", "relative score IQM", "P(improvement)")  # fmt: skip


#: The leaderboard sections and the run each says it shows (the Makefile's ``make leaderboard``): the
#: task, its test suite, seeds 0..``PUBLISHED_SEEDS - 1``, every baseline of the task and every agent
#: in ``agents/pretrained`` (scored or skipped as of another track or task), on the default track.
PUBLISHED = {
    "leaderboard": ("station", "test"),
    "track-leaderboard": ("track", "track_test"),
    "intervention-leaderboard": ("intervention", "intervention_test"),
    "scenario-spread": ("station", "test"),  # from the same full run's results.json
}
PUBLISHED_SEEDS = 10


def check_published(folder: Path, section: str) -> None:
    """ValueError naming ``folder/results.json`` and the mismatch if it is not the run ``section``
    says it shows (``PUBLISHED``): another task, track, suite, scenarios or seeds, or other entrants."""
    import baselines
    from ubvms_gym.io import read_json
    from ubvms_gym.sim import scenarios

    task, suite = PUBLISHED[section]
    path = folder / "results.json"
    if not path.is_file():
        raise ValueError(f"{path}: no such file; the {section!r} section is published only from a full leaderboard run")
    data = read_json(path, "a leaderboard's results.json")
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise ValueError(f"{path}: not a leaderboard's results.json (no episodes list)")
    from agents.cards import PRETRAINED
    from ubvms_gym.sim.params import THRUST_MODELS

    pretrained = {c.stem for c in PRETRAINED.glob("*.json")}
    want = {
        "task": task,
        "track": None,
        "suite": suite,
        "scenarios": scenarios.suite(suite),
        "seeds": list(range(PUBLISHED_SEEDS)),
        "entrants": sorted(set(baselines.available(task)) | pretrained),
    }
    episodes = [r for r in data["episodes"] if isinstance(r, dict)]
    have = {
        "task": data.get("task", "station"),
        "track": data.get("track"),
        "suite": data.get("suite"),
        "scenarios": data.get("scenarios"),
        "seeds": data.get("seeds"),
        "entrants": sorted({str(r.get("entrant")) for r in episodes} | set(data.get("skipped") or {})),
    }
    for key, value in want.items():
        if have[key] != value:
            shown = {
                "entrants": f"every baseline of the {task} task and every agent in agents/pretrained",
                "seeds": f"0..{PUBLISHED_SEEDS - 1}",
            }.get(key, short(value))
            extra = ""
            if key == "entrants":
                wanted, held = set(cast(list, value)), set(cast(list, have[key]))  # the entrant names
                missing, foreign = sorted(wanted - held), sorted(held - wanted)
                extra = f" (missing {short(missing)}, not shipped {short(foreign)})"
            raise ValueError(
                f"{path}: {key} {short(have[key])}, but the {section!r} section shows {shown}{extra}: "
                f"publish only the full run (make leaderboard)"
            )
    scored = {str(r.get("entrant")) for r in episodes}
    unscored = sorted(set(baselines.available(task, THRUST_MODELS[0])) - scored)
    if unscored:  # a baseline runs on every track of its task (of its thrust models): none may be listed as skipped
        raise ValueError(f"{path}: baselines {unscored} are not scored: publish only the full run (make leaderboard)")
    own_model = set(baselines.available(task)) - set(baselines.available(task, THRUST_MODELS[0]))  # dobc_mpc_ripple
    foreign = sorted(set(data.get("skipped") or {}) - pretrained - own_model)
    if foreign:
        raise ValueError(
            f"{path}: skipped {foreign} are not agents of agents/pretrained: only a shipped agent (or a baseline "
            f"of another thrust model, {sorted(own_model)}) is skipped"
        )
    check_skipped(path, data, task)
    check_board_matches(folder, data)


def check_skipped(path: Path, data: dict, task: str) -> None:
    """ValueError unless the run skipped exactly the entrants the leaderboard's own rule skips on
    ``task``'s default track (``leaderboard.on_track`` over every baseline and every shipped card):
    a shipped agent listed as skipped with a made-up reason hid its episodes from the board."""
    from agents.cards import PRETRAINED
    from ubvms_bench import leaderboard

    entrants = leaderboard.baseline_entrants(task=task) + leaderboard.agent_entrants(PRETRAINED)
    _, rule = leaderboard.on_track(entrants, leaderboard.Interface(task=task))
    held = set(data.get("skipped") or {})
    reasons = data.get("skipped") or {}
    wrong = sorted(n for n in held & set(rule) if reasons[n] != rule[n])
    if wrong:  # the board prints each reason
        raise ValueError(
            f"{path}: skipped {wrong[0]!r} for {short(reasons[wrong[0]])}, but the leaderboard's reason is "
            f"{short(rule[wrong[0]])}: publish only the full run (make leaderboard)"
        )
    if held != set(rule):
        hidden, extra = sorted(held - set(rule)), sorted(set(rule) - held)
        raise ValueError(
            f"{path}: skipped {short(sorted(held))}, but the leaderboard skips {short(sorted(rule))} on this task's "
            f"default track (scored there, not skipped: {short(hidden)}; skipped, not listed: {short(extra)}): "
            "publish only the full run (make leaderboard)"
        )


def check_board_matches(folder: Path, data: dict) -> None:
    """ValueError unless ``folder/LEADERBOARD.md`` is the board the checked ``results.json`` gives:
    the leaderboard's own ``markdown`` of its aggregate, episodes, relative scores and skipped
    entrants, line for line but the sources line (which results.json does not hold). An edited
    cell, an added row or another run's table beside a full results.json was published."""
    from ubvms_bench.leaderboard import Interface, markdown

    board = folder / "LEADERBOARD.md"
    if not board.is_file():
        raise ValueError(f"{board}: no such file (or not a file): the section is published from a run's board")
    try:
        kw = data.get("track") or {}
        track = Interface(kw.get("action_mode"), kw.get("thrust_model"), data.get("task", "station"))
    except (TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{folder / 'results.json'}: not a leaderboard's results.json ({short(exc)})") from None
    try:
        check_statistics(folder / "results.json", data, track)
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueError(f"{folder / 'results.json'}: not a leaderboard's results.json ({short(exc)})") from None
    try:
        want = markdown(data["aggregate"], data["episodes"], data["suite"], data["seeds"], {},
                        data.get("relative_score"), track.metrics(), track, data.get("skipped"))  # fmt: skip
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise ValueError(f"{folder / 'results.json'}: not a leaderboard's results.json ({short(exc)})") from None
    ours, theirs = (_unsourced(t) for t in (want, board.read_text()))
    if ours != theirs:
        k = next((k for k, (a, b) in enumerate(zip(ours, theirs)) if a != b), min(len(ours), len(theirs)))
        got, want_line = (t[k] if k < len(t) else "(the end)" for t in (theirs, ours))
        cells = [(a, b) for a, b in zip(got.split("|"), want_line.split("|")) if a != b]
        got, want_line = cells[0] if cells and got.count("|") == want_line.count("|") else (got, want_line)
        raise ValueError(  # the first differing cell of a table row, else the line
            f"{board}: line {k + 1} has {short(got.strip())}, but its results.json gives "
            f"{short(want_line.strip())}: publish the board its run wrote"
        )


def check_statistics(path: Path, data: dict, track: Any) -> None:
    """ValueError unless every entrant of ``data`` (a results.json) has each of its scenarios x
    seeds once, and its ``aggregate`` and ``relative_score`` are what the leaderboard computes from
    its episodes (``aggregate``, ``relative_summary``, quantised as it writes them): forged
    statistics, or episodes dropped to lift an entrant, were published with a board made to match.
    (Episodes forged whole, statistics and all, only a replay would find.)"""
    from ubvms_bench.leaderboard import REFERENCE, aggregate
    from ubvms_gym.eval.rounding import quantise_all
    from ubvms_gym.io import strict_json

    rows = [{k: v for k, v in r.items() if k != "relative_score"} for r in data["episodes"]]
    want = {(s, int(seed)) for s in data["scenarios"] for seed in data["seeds"]}
    for name in dict.fromkeys(r["entrant"] for r in rows):
        held = [(r["scenario"], int(r["seed"])) for r in rows if r["entrant"] == name]
        if sorted(held) != sorted(want):
            raise ValueError(
                f"{path}: {name!r} has {len(held)} episodes, not each of the {len(data['scenarios'])} scenarios x "
                f"{len(data['seeds'])} seeds once: publish only a full run"
            )
    agg = json.loads(strict_json(quantise_all(aggregate(rows, track.metrics()))))
    if agg != data["aggregate"]:
        bad = next(n for n in sorted({*agg, *data["aggregate"]}) if agg.get(n) != data["aggregate"].get(n))
        raise ValueError(f"{path}: the aggregate of {bad!r} is not its episodes': publish the run's own results.json")
    scored = {r["entrant"] for r in rows}  # the classical entrants in the registry's order, as the run took them
    classical = [n for n in _baselines(data) if n != REFERENCE and n in scored]
    if json.loads(strict_json(_relative(path, rows, tuple(classical)))) != data.get("relative_score"):
        raise ValueError(f"{path}: its relative_score is not its episodes': publish the run's own results.json")


def _baselines(data: dict) -> list[str]:
    """The baseline names of the results' task."""
    import baselines

    return baselines.available(data.get("task", "station"))


#: The relative scores already computed, by results.json's bytes (rliable's bootstrap takes seconds).
_RELATIVE: dict[tuple[bytes, tuple[str, ...]], Any] = {}


def _relative(path: Path, rows: list[dict], classical: tuple[str, ...]) -> Any:
    """``relative_summary``'s statistics of ``rows``, quantised, computed once per file content."""
    from ubvms_bench.leaderboard import relative_summary
    from ubvms_gym.eval.rounding import quantise_all

    key = (hashlib.sha256(path.read_bytes()).digest(), classical)
    if key not in _RELATIVE:
        _RELATIVE[key] = quantise_all(relative_summary(rows, list(classical)))[0]
    return _RELATIVE[key]


def _unsourced(markdown: str) -> list[str]:
    """A board's lines but its sources line (``Entrant sources: ...``)."""
    return [line for line in markdown.splitlines() if not line.startswith("Entrant sources:")]


#: How each checked source is made again, named when it is refused.
REPRODUCE = "re-run ubvms-reproduce --out {folder}"
BENCHMARK = "re-run make benchmark (python benchmarks/throughput.py --json {path})"
COLD_START = "re-run python benchmarks/cold_start.py --json {path}"
TRACK_FIGURE = "re-run ubvms-track-figure --out {folder}"


def _source(path: Path, what: str) -> dict:
    """The JSON object in ``path``; ValueError naming it if it is none."""
    from ubvms_gym.io import read_json

    data = read_json(path, what)
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not as its tool writes it (not a JSON object)")
    return data


def _first_line(ours: str, theirs: str) -> tuple[int, str, str]:
    """(1-based line, theirs, ours) of the first line where ``theirs`` differs from ``ours``."""
    a, b = ours.split("\n"), theirs.split("\n")
    k = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
    return k + 1, b[k] if k < len(b) else "(the end)", a[k] if k < len(a) else "(the end)"


def check_claims(md: Path) -> None:
    """ValueError unless the claims.json beside ``md`` (claims.md) holds the claims ``judge`` gives
    of its own metrics, and ``md`` is ``claims_markdown`` of it, byte for byte (``baselines.reproduce``
    writes both): a flipped pass, a claim's number edited, a metric edited under a claim, or an
    edited table was published. (Metrics forged whole, claims and all, only a replay would find.)"""
    from baselines.reproduce import claims_markdown, judge
    from ubvms_gym.io import strict_json

    path = md.with_name("claims.json")
    fix = REPRODUCE.format(folder=md.parent)
    if not path.is_file():
        raise ValueError(
            f"{path}: no such file: {md.name} is published only beside the claims.json it is made from ({fix})"
        )
    data = _source(path, "the reproduction's claims.json")
    try:
        want = json.loads(strict_json(judge(data["metrics"])))
        have = data["claims"]
        if not isinstance(have, dict):
            raise TypeError("claims is not an object")
        for name in dict.fromkeys([*want, *have]):
            mine, theirs = want.get(name), have.get(name)
            if mine == theirs:
                continue
            if not isinstance(mine, dict) or not isinstance(theirs, dict):
                shown = "no such claim" if mine is None else "a claim it does not make"
                raise ValueError(
                    f"{path}: claim {name!r} is {short(theirs)}, but judge of its metrics gives {shown}: {fix}"
                )
            field = next(f for f in ("pass", *dict.fromkeys([*mine, *theirs])) if mine.get(f) != theirs.get(f))
            raise ValueError(
                f"{path}: claim {name}'s {field} is {short(theirs.get(field))}, but judge of its metrics gives "
                f"{short(mine.get(field))}: {fix}"
            )
        text = claims_markdown(data)
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueError(f"{path} is not as its tool writes it ({short(exc)})") from None
    held = md.read_text()
    if held != text:
        line, got, wanted = _first_line(text, held)
        raise ValueError(
            f"{md}: line {line} is {short(got)}, but claims_markdown of {path.name} gives {short(wanted)}: {fix}"
        )


def check_throughput(path: Path) -> None:
    """ValueError unless ``path`` (docs/throughput.json) is as ``benchmarks/throughput.py`` writes it
    of its own rows: each ``value`` (and ``reference_value``) the median of its samples, each
    ``ratio`` value / reference value, the ``targets`` those of ``throughput_report.TARGETS`` (name,
    row, bound) with the statuses ``Target.check`` gives of the rows, and ``markdown`` the table
    ``render_markdown`` makes of the rows, targets and stored machine: a forged ``MET``, a lowered
    bound or an edited number or table was published. (Samples forged whole only a new run would find.)"""
    import math
    import statistics
    from itertools import zip_longest

    from ubvms_bench.throughput_report import TARGETS, Row, render_markdown

    data = _source(path, "the benchmark's throughput.json")
    fix = BENCHMARK.format(path=path)
    try:
        rows = [Row(**{k: v for k, v in raw.items() if k != "ratio"}) for raw in data["rows"]]
        keys = [row.key for row in rows]
        repeated = next((k for k in keys if keys.count(k) > 1), None)
        if repeated is not None:
            raise ValueError(f"{path}: row {repeated!r} is there twice: {fix}")
        for raw, row in zip(data["rows"], rows):
            for name, value, samples in (
                ("value", row.value, row.samples),
                ("reference_value", row.reference_value, row.reference_samples),
            ):
                if samples and value != statistics.median(samples):
                    raise ValueError(
                        f"{path}: row {row.key!r}: {name} {short(value)} is not the median of its samples "
                        f"({short(statistics.median(samples))}): {fix}"
                    )
            got, want = raw.get("ratio"), row.ratio
            if (got is None) != (want is None) or (
                want is not None and not math.isclose(got, want, rel_tol=1e-12, abs_tol=0.0)
            ):
                raise ValueError(
                    f"{path}: row {row.key!r}: ratio {short(got)} is not value / reference_value ({short(want)}): {fix}"
                )
        by_key = {row.key: row for row in rows}
        fields = ("name", "row", "bound")
        held = [{f: t[f] for f in fields} for t in data["targets"]]
        for k, (have, target) in enumerate(zip_longest(held, TARGETS)):
            mine = None if target is None else {f: getattr(target, f) for f in fields}
            if have != mine:
                if have is None or mine is None:
                    raise ValueError(f"{path}: target {k + 1} is {short(have)}, but TARGETS has {short(mine)}: {fix}")
                f = next(f for f in fields if have[f] != mine[f])
                raise ValueError(
                    f"{path}: target {mine['name']!r}: {f} {short(have[f])}, but TARGETS has {short(mine[f])}: {fix}"
                )
            if target.row not in by_key:
                raise ValueError(f"{path}: target {target.name!r}: no row {target.row!r}: {fix}")
        statuses = [(t, t.check(by_key)) for t in TARGETS]
        for raw, (target, status) in zip(data["targets"], statuses):
            if raw["status"] != status:
                raise ValueError(
                    f"{path}: target {target.name!r}: status {short(raw['status'])}, but its row gives "
                    f"{short(status)}: {fix}"
                )
        text = render_markdown(rows, statuses, data["machine"])
        held_md = data["markdown"]
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueError(f"{path} is not as its tool writes it ({short(exc)})") from None
    _same_markdown(path, str(held_md), text, fix)


def _same_markdown(path: Path, held: str, text: str, fix: str) -> None:
    """ValueError naming the first line where a benchmark file's stored ``markdown`` (``held``)
    differs from the one its rows give (``text``)."""
    if held != text:
        line, got, wanted = _first_line(text, held)
        raise ValueError(f"{path}: markdown line {line} is {short(got)}, but its rows give {short(wanted)}: {fix}")


#: The samples of a cold-start row, each list's median its field of that name.
COLD_START_FIELDS = ("cold_wall", "cold_cpu", "warm_wall", "warm_cpu")


def check_cold_start(path: Path) -> None:
    """ValueError unless ``path`` (docs/cold_start.json) is as ``benchmarks/cold_start.py`` writes
    it of its own rows: each row's four numbers the medians of its ``repeats`` samples, and
    ``markdown`` the table ``cold_start_report.markdown`` makes of the rows, the repeats and the
    stored machine line (with the targets' statuses): an edited number, status or table was published."""
    import statistics

    from ubvms_bench.cold_start_report import Row, markdown

    data = _source(path, "the benchmark's cold_start.json")
    fix = COLD_START.format(path=path)
    try:
        rows = [Row(**raw) for raw in data["rows"]]
        repeats = data["repeats"]
        for row in rows:
            if sorted(row.samples) != sorted(COLD_START_FIELDS):
                raise TypeError(f"row {row.key!r}'s samples are not {list(COLD_START_FIELDS)}")
            for name in COLD_START_FIELDS:
                samples, value = row.samples[name], getattr(row, name)
                if len(samples) != repeats or value != statistics.median(samples):
                    raise ValueError(
                        f"{path}: row {row.key!r}: {name} {short(value)} is not the median of its "
                        f"{short(repeats)} samples {short(samples)}: {fix}"
                    )
        text = markdown(rows, repeats, data["machine"])
        held = data["markdown"]
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueError(f"{path} is not as its tool writes it ({short(exc)})") from None
    _same_markdown(path, str(held), text, fix)


def check_tracking(md: Path) -> None:
    """ValueError unless the errors.json beside ``md`` (docs/tracking/errors.md) holds a number per
    seed of every entrant of ``track_figure.ENTRANTS`` and every metric of its ``COLUMNS`` (and
    ``terminated``), and ``md`` is ``track_figure.table`` of it (its seeds, steps and start), byte for
    byte (``ubvms-track-figure`` writes both): an edited error, row or setting line was published.
    (errors.json holds the metrics only, not the trajectories: numbers forged in both files alike
    only a new run would find.)"""
    from ubvms_bench.tools.track_figure import COLUMNS, ENTRANTS, table

    path = md.with_name("errors.json")
    fix = TRACK_FIGURE.format(folder=md.parent)
    if not path.is_file():
        raise ValueError(
            f"{path}: no such file: {md.name} is published only beside the errors.json it is made from ({fix})"
        )
    data = _source(path, "the tracking figure's errors.json")
    try:
        seeds, results = data["seeds"], data["results"]
        if not isinstance(seeds, list) or not seeds or not isinstance(results, dict):
            raise TypeError("seeds is not a list of seeds, or results not an object")
        if list(results) != list(ENTRANTS):
            raise ValueError(
                f"{path}: entrants {short(list(results))}, but ENTRANTS has {short(list(ENTRANTS))}: {fix}"
            )
        keys = [*COLUMNS, "terminated"]
        for label, res in results.items():
            if not isinstance(res, dict) or sorted(res) != sorted(keys):
                raise ValueError(f"{path}: {label!r} has metrics {short(res)}, not {keys}: {fix}")
            for key in keys:
                values = res[key]
                if (
                    not isinstance(values, list)
                    or len(values) != len(seeds)
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
                ):
                    raise ValueError(
                        f"{path}: {label!r}'s {key} is {short(values)}, not a number per seed of {len(seeds)}: {fix}"
                    )
        text = table(results, seeds, data["steps"], data["start"])
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueError(f"{path} is not as its tool writes it ({short(exc)})") from None
    held = md.read_text()
    if held != text:
        line, got, wanted = _first_line(text, held)
        raise ValueError(f"{md}: line {line} is {short(got)}, but table of {path.name} gives {short(wanted)}: {fix}")


#: The sections whose source is checked against what made it, before anything is written.
SOURCE_CHECKS: dict[str, Callable[[Path], None]] = {
    "claims": check_claims,
    "reproduction": check_claims,
    "performance-summary": check_throughput,
    "performance": check_throughput,
    "cold-start": check_cold_start,
    "tracking-figure": check_tracking,
}


def replace_section(text: str, name: str, body: str) -> str:
    """``text`` with the generated section ``name`` holding ``body``; ValueError if it has none."""
    pattern = re.compile(rf"(<!-- BEGIN {re.escape(name)}(?: [^>]*)?-->\n).*?(<!-- END {re.escape(name)} -->)", re.S)
    if not pattern.search(text):
        raise ValueError(f"no generated section {name!r}")
    return pattern.sub(lambda m: m.group(1) + body.rstrip() + "\n" + m.group(2), text)


def performance_md(path: Path) -> str:
    """The benchmark's own markdown (machine facts and every row)."""
    data = json.loads(path.read_text())
    if "markdown" in data:
        return data["markdown"]
    return "```json\n" + json.dumps(data, indent=1)[:4000] + "\n```"


def performance_summary_md(path: Path) -> str:
    """The benchmark's targets, each with the value of the row it judges (no machine facts)."""
    data = json.loads(path.read_text())
    rows = {row["key"]: row for row in data.get("rows", [])}
    lines = ["| target | measured | status |", "|---|---|---|"]
    for target in data.get("targets", []):
        row = rows.get(target.get("row"))
        measured = "-"
        if row is not None:
            measured = f"{row['value']:.3g} {row['unit']}"
            if row.get("ratio") is not None:
                measured += f" ({row['ratio']:.2f}x {row['reference']})"
        lines.append(f"| {target['name']} | {measured} | {target['status']} |")
    return "\n".join(lines)


def first_table(markdown: str) -> str:
    """The first markdown table in ``markdown`` (its consecutive lines starting with ``|``)."""
    match = re.search(r"(?m)^\|.*\n(?:\|.*(?:\n|$))*", markdown)
    if match is None:
        raise ValueError("no table found")
    return match.group(0)


def compact_table(markdown: str, columns: tuple[str, ...]) -> str:
    """The first table of ``markdown`` with only the columns whose header is one of ``columns`` or
    starts with one of them and a space (``rms_pos (m, ↓)``), in the table's order."""
    lines = first_table(markdown).strip().splitlines()
    cells = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]
    keep = [i for i, h in enumerate(cells[0]) if any(h == c or h.startswith(c + " ") for c in columns)]
    if len(keep) != len(columns):
        raise ValueError(f"the table has {len(keep)} of the columns {list(columns)}")
    rows = [[row[i] for i in keep] for k, row in enumerate(cells) if k != 1]
    return "\n".join(
        ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(keep)] + ["| " + " | ".join(r) + " |" for r in rows[1:]]
    )


def leaderboard_summary(markdown: str) -> str:
    """LEADERBOARD.md without its title, per-scenario table, metric definitions and entrant sources
    (the README's copy; the full file keeps them, and the README links it)."""
    body = markdown.split("\n", 1)[1]
    cuts = [i for i in (body.find("\n## Mean return per scenario"), body.find("\nMetrics (formulas")) if i >= 0]
    body = body[: min(cuts)] if cuts else body
    body = body.replace(first_table(body).rstrip("\n"), compact_table(body, STATION_COLUMNS), 1)
    return body.rstrip("\n") + (
        "\n\nEvery column, the mean return per scenario, metric definitions and each entrant's source: "
        "[results/LEADERBOARD.md](results/LEADERBOARD.md).\n"
    )


def without_comments(markdown: str) -> str:
    """``markdown`` without its lines that are whole HTML comments (a file's "generated by" line)."""
    return "".join(line for line in markdown.splitlines(keepends=True) if not re.fullmatch(r"<!--.*-->\s*", line))


def sections(
    results: Path,
    reproduction: Path,
    throughput: Path,
    track: Path | None = None,
    tracking: Path = ROOT / "docs" / "tracking",
    intervention: Path | None = None,
) -> list[tuple[str, str, Path, Callable[[], str]]]:
    """(file relative to the root, section name, source, body from the source) for every generated section."""
    leaderboard = results / "LEADERBOARD.md"
    claims = reproduction / "claims.md"
    track_board = (track or ROOT / "results_track") / "LEADERBOARD.md"
    errors = tracking / "errors.md"
    int_board = (intervention or ROOT / "results_intervention") / "LEADERBOARD.md"
    cold_start = throughput.with_name("cold_start.json")
    return [
        ("README.md", "leaderboard", leaderboard, lambda: leaderboard_summary(leaderboard.read_text())),
        ("README.md", "track-leaderboard", track_board, lambda: compact_table(track_board.read_text(), TRACK_COLUMNS)),
        ("README.md", "claims", claims, lambda: compact_table(claims.read_text(), CLAIM_COLUMNS)),
        ("README.md", "performance-summary", throughput, lambda: performance_summary_md(throughput)),
        ("docs/reproduction.md", "reproduction", claims, claims.read_text),
        ("docs/performance.md", "performance", throughput, lambda: performance_md(throughput)),
        ("docs/performance.md", "cold-start", cold_start, lambda: performance_md(cold_start)),
        ("docs/tracking.md", "tracking-figure", errors, lambda: without_comments(errors.read_text())),
        (
            "docs/intervention.md",
            "intervention-leaderboard",
            int_board,
            lambda: compact_table(int_board.read_text(), INTERVENTION_COLUMNS),
        ),
        (
            "docs/leaderboard.md",
            "scenario-spread",
            results / "results.json",
            lambda: spread_md(results / "results.json"),
        ),
    ]


def spread_md(path: Path) -> str:
    """How much each scenario of a leaderboard run spreads the classical entrants: per scenario, the
    best and the worst baseline's mean cost (minus the mean return over the run's seeds) and their
    ratio; ``zero`` (no control, a floor, not a controller) is left out."""
    import baselines
    from ubvms_gym.io import read_json

    data = read_json(path, "a leaderboard's results.json")
    classical = set(baselines.available()) - {"zero"}
    costs: dict[str, dict[str, list[float]]] = {}
    for r in data["episodes"]:
        if r["entrant"] in classical and r.get("return") is not None:
            costs.setdefault(r["scenario"], {}).setdefault(r["entrant"], []).append(-float(r["return"]))
    lines = [
        "| scenario | best classical (mean cost) | worst classical (mean cost) | worst / best |",
        "|---|---|---|---|",
    ]
    for scenario, by in costs.items():
        means = {name: sum(v) / len(v) for name, v in by.items()}
        best, worst = min(means, key=means.__getitem__), max(means, key=means.__getitem__)
        ratio = means[worst] / means[best] if means[best] > 0 else float("inf")
        lines.append(f"| {scenario} | `{best}` {means[best]:.3g} | `{worst}` {means[worst]:.3g} | {ratio:.2f} |")
    return "\n".join(lines) + "\n"


#: The source flags that name a file (the others name a folder).
FILE_FLAGS = ("throughput",)


@exits_on_write_failure("update_readme.py")
def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--results", type=Path, default=ROOT / "results")
    p.add_argument("--reproduction", type=Path, default=ROOT / "docs" / "reproduction")
    p.add_argument("--throughput", type=Path, default=ROOT / "docs" / "throughput.json")
    p.add_argument(
        "--track-results", type=Path, default=ROOT / "results_track", help="the tracking leaderboard's folder"
    )
    p.add_argument("--tracking", type=Path, default=ROOT / "docs" / "tracking", help="the tracking figure's folder")
    p.add_argument(
        "--intervention-results",
        type=Path,
        default=ROOT / "results_intervention",
        help="the intervention leaderboard's folder",
    )
    args = p.parse_args(argv)
    for dest, value in vars(args).items():  # a source given by hand must exist (a missing one was ignored)
        if value == p.get_default(dest):
            continue
        flag, want_file = "--" + dest.replace("_", "-"), dest in FILE_FLAGS
        if not (value.is_file() if want_file else value.is_dir()):
            kind = "file" if want_file else "folder"
            wrong = "a folder, not a file" if want_file else "a file, not a folder"
            p.error(f"{flag} {value}: {'is ' + wrong if value.exists() else 'no such ' + kind}")
    texts: dict[str, str] = {}
    if not (ROOT / "README.md").is_file():
        p.error(f"no README.md in {ROOT}: this tool updates a checkout of the repository; run it from one")
    before: dict[str, str] = {}
    for rel, name, source, body in sections(
        args.results, args.reproduction, args.throughput, args.track_results, args.tracking, args.intervention_results
    ):
        if rel not in texts:
            texts[rel] = before[rel] = (ROOT / rel).read_text()
        if source.exists():
            if name in PUBLISHED:
                try:
                    check_published(source.parent, name)
                except ValueError as exc:
                    p.error(f"{rel}: section {name!r}: {exc}")
            try:
                texts[rel] = replace_section(texts[rel], name, body())
            except ValueError as exc:
                p.error(f"{rel}: section {name!r} from {source}: {exc}")
            except (KeyError, IndexError, TypeError, AttributeError) as exc:  # a malformed source
                p.error(f"{rel}: section {name!r}: {source} is not as its tool writes it ({short(exc)})")
            if name in SOURCE_CHECKS:  # the source is what its tool makes of its own data
                try:
                    SOURCE_CHECKS[name](source)
                except ValueError as exc:
                    p.error(f"{rel}: section {name!r}: {exc}")
    # Every file is written before anything is printed: a closed stdout (``| head -1``) cannot stop
    # the writes halfway, leaving the README and the docs from two runs.
    changed = [rel for rel, text in texts.items() if text != before[rel]]
    for k, rel in enumerate(changed):
        try:
            atomic_write(ROOT / rel, texts[rel])
        except OSError as exc:  # no file is half written (atomic_write); say which are already new
            done = f"; already updated: {changed[:k]}, from this run" if k else "; nothing was updated"
            p.error(f"{exc}{done}")
    for rel in texts:
        print(f"{'updated' if rel in changed else 'unchanged'} {rel}")


if __name__ == "__main__":
    main()
