"""Score every entrant on a scenario suite with the same seeds and metrics.

    python leaderboard.py --suite test --seeds 10 --out results [--entrants NAME ...] [--models DIR]
    python leaderboard.py --action-mode flipper --thrust-model flapping ...   (a track: results_flipper_flapping)
    python leaderboard.py --task track ...   (UBVMS-Track-v0 on the track_test suite: results_track)
    python leaderboard.py --task intervention ...   (UBVMS-Intervention-v0, intervention_test: results_intervention)

Entrants: every baseline (``baselines.available()``) plus each trained agent found under
``--models`` (default ``agents/pretrained``). Writes ``LEADERBOARD.md``, ``results.csv``,
``results.json`` (strict JSON: null for a non-finite value) and PNG plots to ``--out`` as one set:
built in a staging folder beside it and swapped in with one rename (``ubvms_gym.io.result_set``),
so ``--out`` always holds one complete run and nothing of an earlier one. ``--out`` must be a
writable folder of its own (not ``''``, ``.`` or ``..``) holding only regular files the leaderboard
writes (``OUTPUTS``); it is checked before scoring, as ``--seeds`` (at most ``MAX_SEEDS``), repeated
``--scenarios`` or ``--entrants`` and the model names (``safe_name``) are.

Relative score (definitions in ``relative_scores`` and docs/leaderboard.md): per episode,
the best classical entrant's cost over the entrant's, aggregated with rliable (IQM with a seeded
stratified-bootstrap 95% interval, probability of improvement over the best classical entrant).
A model file ``NAME__sK`` is training seed K of configuration ``NAME``: one table row per
configuration, one score-matrix row per training seed.

Tracks (``Interface``): by default each entrant runs with its own env keywords (a baseline in flipper
mode under ``fal``, a learned agent with its card's), and ``--out`` defaults to ``results``.
``--action-mode`` / ``--thrust-model`` set one interface for every entrant instead, with its own
default ``--out`` (``results_<mode>_<model>``); a learned agent trained for another interface is
skipped with the reason printed and listed in LEADERBOARD.md (refused if named in ``--entrants``).
A ``flapping`` track adds ``FLAPPING_METRICS`` (mean flipper power, W) to the columns and a
``flapping_energy`` bar chart.

Tasks: ``--task station`` (default, ``UBVMS-Station-v0``), ``--task track`` (``UBVMS-Track-v0``,
trajectory tracking: the ``track_test`` suite by default, ``TRACK_METRICS`` as the columns, output
``results_track`` or ``results_track_<mode>_<model>``) or ``--task intervention``
(``UBVMS-Intervention-v0``, station keeping while the arm reaches: ``intervention_test``,
``INTERVENTION_METRICS``, ``results_intervention``). A learned agent runs only on its own task, a
baseline on the tasks of its registry entry (``dobc_arm_ff``: the intervention task only).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import io
import json
import math
import sys
import warnings
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from tqdm import tqdm

import baselines
from agents.cards import SEEDED_NAME as SEEDED_NAME
from agents.cards import configuration, track_of
from agents.results import DEFAULT_SEEDS as DEFAULT_SEEDS  # the default run's rule (re-exported)
from agents.results import DEFAULT_SUITES as DEFAULT_SUITES
from agents.results import run_gaps as run_gaps
from ubvms_bench import ROOT as BENCH_ROOT
from ubvms_gym.cli import check_unique, exits_on_write_failure, int_in
from ubvms_gym.envs.registration import base_env_id
from ubvms_gym.eval.metrics import FLAPPING_METRICS, METRICS, evaluate
from ubvms_gym.eval.rollout import run
from ubvms_gym.eval.rounding import quantise_all
from ubvms_gym.io import a_or_an, atomic_save, atomic_write, check_result_folder, result_set, safe_name, strict_json
from ubvms_gym.sim import scenarios
from ubvms_gym.sim.params import THRUST_MODELS
from ubvms_gym.sim.task import ACTION_MODES
from ubvms_gym.tasks import TASKS, get_task, is_default

# Each task's bar charts, default (test) suite and columns come from the task table (``Task``); the
# names below are those of the built-in tasks, read from it.
HEADLINE = TASKS["station"].headline
#: The track task's bar charts.
TRACK_HEADLINE = TASKS["track"].headline
#: The intervention task's bar charts.
INTERVENTION_HEADLINE = TASKS["intervention"].headline
#: Each task's columns and bar charts.
TASK_METRICS = {name: t.metric_table() for name, t in TASKS.items()}
TASK_HEADLINES = {name: t.headline for name, t in TASKS.items()}
#: Metric name -> (function, "higher" / "lower", unit), as ``METRICS``.
MetricTable = dict[str, tuple[Callable[[Any], float], str, str]]
#: The do-nothing entrant: drawn as a reference line, not a bar, so it does not set the scale; the
#: one baseline that is not a classical entrant of the relative score.
REFERENCE = "zero"
#: Smallest cost (minus the return) the relative score uses: a cost at or below it (a return of
#: zero or above, which this env's reward cannot give but another reward could) counts as it.
COST_FLOOR = 1e-6
#: Bootstrap replications and seed of the relative score's interval (reproducible; about 0.3 s of CPU a configuration).
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0
ROOT = BENCH_ROOT  # the repository's root (``ubvms_bench.ROOT``)
#: Most evaluation seeds per scenario (``--seeds``): every episode's trajectory is kept for the plots.
MAX_SEEDS = 1000
#: The file names a leaderboard run writes into ``--out`` (glob patterns); nothing else may be there.
OUTPUTS = (
    "LEADERBOARD.md",
    "results.csv",
    "results.json",
    "bar_*.png",
    "relative_score.png",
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
    task: str = "station"  # a learned agent's task (its card's); a baseline runs on either
    path: Path | None = None  # a learned agent's model file (its card beside it, ``.json``)
    card: dict[str, Any] | None = None  # a learned agent's card, as read


@dataclass(frozen=True)
class Interface:
    """A leaderboard track: the env interface (action mode, thrust model) every entrant runs with, in
    ``task``'s env. All None is the default track, where each entrant runs with its own keywords (a
    baseline: the env's defaults; a learned agent: its card's). ``Track`` is its deprecated old name.

    Giving one of the two fills the other with the env's default (``flipper``, ``fal``). ``task``:
    ``station``, ``track`` or ``intervention``.
    """

    action_mode: str | None = None
    thrust_model: str | None = None
    task: str = "station"

    @property
    def default(self) -> bool:
        return self.action_mode is None and self.thrust_model is None

    def env_kwargs(self) -> dict[str, str]:
        """The env keywords the track sets (none on the default track)."""
        if self.default:
            return {}
        return {
            "action_mode": self.action_mode or ACTION_MODES[0],
            "thrust_model": self.thrust_model or THRUST_MODELS[0],
        }

    @property
    def name(self) -> str:
        """``default``, or ``<action mode>_<thrust model>``."""
        kw = self.env_kwargs()
        return f"{kw['action_mode']}_{kw['thrust_model']}" if kw else "default"

    @property
    def out(self) -> Path:
        """The track's default output folder: ``results`` (``results_<task>`` for the track and
        intervention tasks), or ``results_<name>`` (``results_<task>_<name>``) beside it."""
        base = "results" if is_default(self.task) else f"results_{self.task}"
        return ROOT / (base if self.default else f"{base}_{self.name}")

    def metrics(self) -> MetricTable:
        """The task's columns (``TASK_METRICS``: ``METRICS``, ``TRACK_METRICS``, ``INTERVENTION_METRICS``), and on a ``flapping`` track
        ``FLAPPING_METRICS`` after ``flapping_energy``."""
        flapping = self.env_kwargs().get("thrust_model") == "flapping"
        table: MetricTable = {}
        for name, entry in get_task(self.task).metric_table().items():
            table[name] = entry
            if flapping and name == "flapping_energy":
                table.update(FLAPPING_METRICS)
        return table

    def headline(self) -> tuple[str, ...]:
        """The bar charts: the task's (``TASK_HEADLINES``), plus ``flapping_energy`` on a ``flapping`` track."""
        head = get_task(self.task).headline
        return (*head, "flapping_energy") if "flapping_power" in self.metrics() else head


DEFAULT_TRACK = Interface()


def __getattr__(name: str) -> Any:
    """``Track``, the old name of ``Interface``, with a DeprecationWarning (removed in 0.3)."""
    if name == "Track":
        warnings.warn(
            "leaderboard.Track is renamed Interface; the old name will be removed in 0.3",
            DeprecationWarning,
            stacklevel=2,
        )
        return Interface
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def on_track(
    entrants: list[Entrant], track: Interface, named: Sequence[str] | None = None
) -> tuple[list[Entrant], dict[str, str]]:
    """``(the entrants that run on the track, {skipped name: reason})``.

    Baselines take the track's keywords. A learned agent runs only on a track of its own interface
    (its card's ``action_mode`` and ``thrust_model``, the env's defaults where absent): its weights
    map that observation-action interface and no other. On the default track, where the baselines
    run under the env's default thrust model, an agent trained under another one belongs to that
    model's track (its physics differ) and is skipped. One that does not fit is skipped, or, if
    ``named`` (``--entrants``) names it, refused with a ValueError giving the reason.
    """
    kw = track.env_kwargs()
    kept, skipped = [], {}
    model = kw.get("thrust_model", THRUST_MODELS[0])
    for e in entrants:
        entry = baselines.REGISTRY.get(e.name)  # None: an entrant built by hand (tests, scripts)
        if e.source == "baseline" and entry is not None and model not in entry.thrust_models:
            models = list(baselines.REGISTRY[e.name].thrust_models)
            skipped[e.name] = (
                f"a controller of its own under thrust_model {models} only; under {model!r} it repeats another"
            )
            continue
        if e.source != "baseline" and e.task != track.task:
            skipped[e.name] = f"trained on the {e.task} task; this leaderboard runs the {track.task} task (--task)"
            continue
        if not kw:
            home = None if e.source == "baseline" else track_of(e.env_kwargs)
            if home is None:
                kept.append(e)
            else:
                own = Interface(**home)
                skipped[e.name] = (
                    f"trained with thrust_model={own.thrust_model!r}; the default track runs the baselines under "
                    f"{THRUST_MODELS[0]!r}: it runs on the {own.name} track (--action-mode {own.action_mode} "
                    f"--thrust-model {own.thrust_model})"
                )
            continue
        if e.source == "baseline":
            kept.append(replace(e, env_kwargs=dict(kw)))
            continue
        trained = {"action_mode": ACTION_MODES[0], "thrust_model": THRUST_MODELS[0], **e.env_kwargs}
        if all(trained[k] == v for k, v in kw.items()):
            kept.append(replace(e, env_kwargs={**e.env_kwargs, **kw}))  # its observe_phase kept
            continue
        skipped[e.name] = (
            f"trained with action_mode={trained['action_mode']!r}, thrust_model={trained['thrust_model']!r}; "
            f"the track runs action_mode={kw['action_mode']!r}, thrust_model={kw['thrust_model']!r}"
        )
    refused = [n for n in (named or ()) if n in skipped]
    if refused:
        raise ValueError(f"entrant {refused[0]!r} cannot run on the {track.name} track: {skipped[refused[0]]}")
    return kept, skipped


def baseline_entrants(names: Sequence[str] | None = None, task: str | None = None) -> list[Entrant]:
    """Entrants for the named baselines (all when None; with ``task``, those that run on it:
    ``baselines.available(task)``); unknown names raise ValueError listing them."""
    valid = baselines.available(task)
    names = list(valid) if names is None else list(names)
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise ValueError(f"unknown baseline entrant(s) {unknown}; valid: {valid}")
    return [Entrant(n, partial(baselines.make, n)) for n in names]  # (env) -> baselines.make(n, env)


def agent_entrants(models: Path, allow_pickle: bool = False) -> list[Entrant]:
    """Entrants for every trained agent (``NAME.pt``, or with ``allow_pickle`` a legacy ``NAME.zip``,
    with its model card) under ``models``. Nothing is loaded here: ``load_entrants`` loads the
    selected ones once, so a bad one raises ValueError naming its file before any scoring.

    A model's name (its file's, or a run folder's) must be a ``safe_name``: it is written into
    LEADERBOARD.md's table, results.csv and a video's file name, where ``|`` would split a row and a
    leading ``=`` would be a spreadsheet formula."""
    from agents import find_models, load_policy
    from agents.cards import read_card_file, task_of

    out = []
    for name, path, env_kwargs in find_models(models):
        safe_name(name, f"{path}: model name")
        own = configuration(name)[0]
        if own in baselines.REGISTRY:  # its rows would be published as the baseline's
            raise ValueError(f"{path}: model name {name!r} is the baseline {own!r}'s; ship it under a name of its own")
        shown = path.resolve().relative_to(ROOT) if path.resolve().is_relative_to(ROOT) else path
        make = partial(load_policy, path, allow_pickle=allow_pickle)  # (env) -> the loaded policy
        card = read_card_file(path.with_suffix(".json"))
        out.append(Entrant(name, make, env_kwargs, source=str(shown), task=task_of(card), path=path, card=card))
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


T = TypeVar("T")


def progress_bar(jobs: list[T], **kwargs: Any) -> Iterator[T]:
    """``jobs`` under a tqdm bar on stderr whose rate and ETA count from the first job's end.

    The first job pays the one-off compiles (the kernel's build on a cold cache, the controllers'),
    which would otherwise stretch the estimate: a cold start once showed a seven-hour ETA. Until the
    second result the bar shows no ETA (``?``); the elapsed time it shows starts at the first.
    """
    with tqdm(total=len(jobs), file=sys.stderr, smoothing=0, **kwargs) as bar:
        for k, job in enumerate(jobs):
            yield job
            if k == 0 and not bar.disable:  # tqdm's rate is (n - initial) / (now - start_t) with smoothing 0
                bar.initial, bar.start_t = 1, bar._time()
            bar.update(1)


def score(
    entrants: list[Entrant],
    scenario_names: list[str],
    seeds: list[int],
    progress: bool = True,
    metrics: MetricTable = METRICS,
) -> tuple[list[dict], dict]:
    """Run every entrant on every scenario; returns (per-episode rows of ``metrics``, each value
    quantised to 6 significant digits as recorded (``ubvms_gym.eval.rounding``), trajectories by
    scenario/entrant)."""
    rows: list[dict[str, Any]] = []
    trajs: dict[str, dict[str, list]] = {s: {} for s in scenario_names}
    jobs = [(e, s) for e in entrants for s in scenario_names]
    for entrant, scen in progress_bar(jobs, desc="leaderboard", unit="run", disable=not progress):
        episodes = _episodes(entrant, scen, seeds)
        trajs[scen][entrant.name] = episodes
        for traj in episodes:
            rows.append(
                {"entrant": entrant.name, "scenario": scen, "seed": traj.seed, **quantise_all(evaluate(traj, metrics))}
            )
    return rows, trajs


def _episodes(entrant: Entrant, scen: str, seeds: list[int]) -> list:
    """The entrant's episodes, every seed in one batch.

    A learned entrant's deterministic actions are computed row by row (``agents.forward``), so a
    row's episode does not depend on the batch beside it, and the rows do not depend on ``--seeds``
    (a batched torch network's did, at float32 rounding: SAC's returns by up to 2e-3).
    """
    return run(entrant.make_policy, scen, seeds, env_kwargs=entrant.env_kwargs, entrant=entrant.name)


def check_configurations(names: Sequence[str]) -> None:
    """ValueError if a configuration has both a plain ``NAME`` and seeded ``NAME__sK`` models
    (which seed the plain one is would be a guess)."""
    seeded = {configuration(n)[0] for n in names if configuration(n)[1] is not None}
    both = sorted(n for n in names if n in seeded)
    if both:
        raise ValueError(f"entrant(s) {both} also have seeded models NAME__sK; name every training seed NAME__sK")


def _sha256(path: Path) -> str:
    from ubvms_gym.io import open_regular

    digest = hashlib.sha256()
    with open_regular(path) as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def weights_digest(path: Path) -> str:
    """SHA-256 of the weights ``path`` holds, not of its bytes: each tensor's name, dtype, shape and
    values in name order, from ``NAME.pt`` (``agents.weights.read_weights``), so the same weights
    saved again (``torch.save`` writes other bytes each time) digest alike; the file's bytes for
    a model without a ``.pt`` (a legacy zip)."""
    weights = path.with_suffix(".pt")
    if not weights.exists():
        return _sha256(path)
    from agents.weights import read_weights

    digest = hashlib.sha256()
    for name, tensor in sorted(read_weights(weights).items()):
        t = tensor.detach().cpu().contiguous()
        digest.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        digest.update(t.numpy().tobytes())
    return digest.hexdigest()


def check_training_seeds(entrants: Sequence[Entrant]) -> None:
    """ValueError naming the files if the seeded models ``NAME__sK`` of a configuration do not stand
    for distinct training runs: a ``K`` its card's ``seed`` contradicts (``check_seeded_name``), one
    seed under two names (``__s1`` and ``__s01``: compared as integers), or identical weights
    (``weights_digest``: the tensors, however saved) under two seeds. Each would count one run as two training seeds."""
    from agents.cards import check_seeded_name

    seen: dict[tuple[str, int], Entrant] = {}
    weights: dict[tuple[str, str], Entrant] = {}
    for e in entrants:
        conf, k = configuration(e.name)
        if k is None or e.path is None:
            continue
        card_path = e.path.with_suffix(".json")
        check_seeded_name(e.name, e.card or {}, card_path)
        first = seen.setdefault((conf, k), e)
        if first is not e:
            raise ValueError(
                f"{first.path} and {e.path}: both are training seed {k} of configuration {conf!r} "
                f"({first.name!r}, {e.name!r}); a seed counts once: remove one"
            )
        twin = weights.setdefault((conf, weights_digest(e.path)), e)
        if twin is not e:
            raise ValueError(
                f"{twin.path} and {e.path}: identical weights under training seeds {configuration(twin.name)[1]} and "
                f"{k} of configuration {conf!r}: one model would count as two seeds; remove the copy"
            )


def check_held_out(entrants: Sequence[Entrant], scenario_names: Sequence[str]) -> None:
    """ValueError naming the card if a learned entrant was trained on the suite of a scenario it would
    be scored on (its card's ``train_suite``; a card naming a test suite is refused when read): a
    score on its own training scenarios is no held-out score."""
    suites = {s: scenarios.load(s)["suite"] for s in scenario_names}
    for e in entrants:
        if e.card is None or e.path is None:
            continue
        trained = e.card.get("train_suite", "train")
        own = [s for s, suite in suites.items() if suite == trained]
        if own:
            raise ValueError(
                f"{e.path.with_suffix('.json')}: {e.name!r} was trained on the {trained!r} suite, which this "
                f"leaderboard scores ({', '.join(own)}); score it on a suite it never trained on (the test suite)"
            )


def aggregate(rows: list[dict], metrics: MetricTable = METRICS) -> dict[str, dict[str, dict[str, float]]]:
    """Per configuration (an entrant's training seeds pooled) and metric of ``metrics``: mean, std
    and n over finite episode values (and n_total)."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name in dict.fromkeys(configuration(r["entrant"])[0] for r in rows):
        mine = [r for r in rows if configuration(r["entrant"])[0] == name]
        out[name] = {}
        for metric in metrics:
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


# ----------------------------------------------------------------------------------------------
# Relative score


def episode_cost(ret: float) -> float:
    """Cost of an episode: minus its return, floored at ``COST_FLOOR``; ValueError if not finite."""
    if not math.isfinite(ret):
        raise ValueError(f"return {ret} is not finite: no cost")
    return max(-float(ret), COST_FLOOR)


def best_classical(rows: list[dict], classical: Sequence[str]) -> dict[str, str]:
    """Scenario -> the classical entrant with the lowest mean cost there (the first of equals)."""
    out = {}
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        means = {}
        for name in classical:
            costs = [episode_cost(r["return"]) for r in rows if r["scenario"] == scen and r["entrant"] == name]
            if costs:
                means[name] = float(np.mean(costs))
        if not means:
            raise ValueError(f"no classical entrant on scenario {scen!r}")
        out[scen] = min(means, key=means.__getitem__)
    return out


def relative_scores(rows: list[dict], classical: Sequence[str]) -> tuple[dict[str, str], list[float]]:
    """``(best classical by scenario, score per row)``.

    A row's score is ``C_ref / C``: ``C`` its episode's cost (``episode_cost``), ``C_ref`` the cost
    of the scenario's best classical entrant (``best_classical``) on the same scenario and
    evaluation seed, so the same draw of disturbances and start. Above 1 the episode was cheaper
    than the reference's; the reference's own rows score exactly 1. Each cost is floored at
    ``COST_FLOOR``: two floored costs score 1, a floored entrant against a real reference cost
    scores ``C_ref / COST_FLOOR`` (large; the IQM trims it where such episodes are rare).
    """
    ref = best_classical(rows, classical)
    ref_cost = {
        (r["scenario"], r["seed"]): episode_cost(r["return"]) for r in rows if r["entrant"] == ref[r["scenario"]]
    }
    scores = []
    for r in rows:
        key = (r["scenario"], r["seed"])
        if key not in ref_cost:
            raise ValueError(f"{r['entrant']}: seed {r['seed']} on {r['scenario']} has no episode of {ref[key[0]]!r}")
        scores.append(ref_cost[key] / episode_cost(r["return"]))
    return ref, scores


def episode_keys(rows: list[dict]) -> list[tuple[str, int]]:
    """The (scenario, evaluation seed) episodes of ``rows`` in first-appearance order: the score matrices' columns."""
    return list(dict.fromkeys((r["scenario"], r["seed"]) for r in rows))


def score_matrices(rows: list[dict], scores: Sequence[float]) -> dict[str, np.ndarray]:
    """Configuration -> its (training seeds, scenario x evaluation seed) matrix of scores.

    Rows in training-seed order (a plain name is one row), columns in the order the episodes
    (scenario, seed) first appear in ``rows``; ValueError if a model lacks an episode.
    """
    episodes = episode_keys(rows)
    col = {e: j for j, e in enumerate(episodes)}
    members: dict[str, dict[str, np.ndarray]] = {}
    for r, x in zip(rows, scores):
        conf = configuration(r["entrant"])[0]
        row = members.setdefault(conf, {}).setdefault(r["entrant"], np.full(len(episodes), np.nan))
        row[col[(r["scenario"], r["seed"])]] = x
    out = {}
    for conf, by_model in members.items():
        order = sorted(by_model, key=lambda n: configuration(n)[1] or 0)
        for n in order:
            if np.isnan(by_model[n]).any():
                raise ValueError(f"{n}: missing episodes; every model needs every scenario x seed")
        out[conf] = np.stack([by_model[n] for n in order])
    return out


@contextlib.contextmanager
def _numpy_seed(seed: int) -> Iterator[None]:
    # rliable's StratifiedBootstrap draws from NumPy's global generator and ignores random_state
    # (checked with rliable 1.2.0): seed that one and put its state back afterwards.
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def interval_estimates(
    matrices: dict[str, np.ndarray], reference: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED
) -> dict[str, dict[str, Any]]:
    """Per configuration: ``iqm``, its 95% interval ``ci`` [low, high], ``p_improvement`` and
    ``training_seeds``, with rliable.

    IQM: ``rliable.metrics.aggregate_iqm`` over the whole matrix; interval: rliable's stratified
    bootstrap (``get_interval_estimates``, percentile, ``task_bootstrap=True``: the training seeds
    within each episode and the episodes themselves resampled, so one seed still has an interval),
    ``reps`` replications seeded with ``seed`` for each configuration alone (its interval does not
    depend on the other entrants). ``p_improvement``: ``rliable.metrics.probability_of_improvement``
    against ``reference`` (1, n): per episode the fraction of training seeds scoring above the
    reference's, ties counted 1/2, averaged over episodes.
    """
    from rliable import library, metrics

    out = {}
    for name, m in matrices.items():
        with _numpy_seed(seed):
            point, ci = library.get_interval_estimates(
                {name: m}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps, task_bootstrap=True
            )
        out[name] = {
            "iqm": float(point[name][0]),
            "ci": [float(ci[name][0, 0]), float(ci[name][1, 0])],
            "p_improvement": float(metrics.probability_of_improvement(m, reference)),
            "training_seeds": int(m.shape[0]),
        }
    return out


def relative_summary(rows: list[dict], classical: Sequence[str]) -> tuple[dict[str, Any] | None, list[float | None]]:
    """``(summary, score per row)``: the summary holds the best classical entrant per scenario
    (``reference``), the cost floor, the bootstrap's settings and ``interval_estimates`` per
    configuration (``entrants``); ``(None, [None, ...])`` when no classical entrant was scored."""
    present = [n for n in classical if any(r["entrant"] == n for r in rows)]
    if not present:
        return None, [None] * len(rows)
    ref, scores = relative_scores(rows, present)
    mats = score_matrices(rows, scores)
    ref_scores = {(r["scenario"], r["seed"]): x for r, x in zip(rows, scores) if r["entrant"] == ref[r["scenario"]]}
    estimates = interval_estimates(mats, np.array([[ref_scores[e] for e in episode_keys(rows)]]))
    summary = {
        "reference": ref,
        "classical": present,
        "cost_floor": COST_FLOOR,
        "bootstrap": {"reps": BOOTSTRAP_REPS, "seed": BOOTSTRAP_SEED, "confidence": 0.95, "task_bootstrap": True},
        "entrants": estimates,
    }
    return summary, list(scores)


def _cell(stat: dict[str, float], digits: int = 3) -> str:
    if stat["n"] == 0:
        return "—"
    s = f"{stat['mean']:.{digits}g} ± {stat['std']:.2g}"
    return s if stat["n"] == stat["n_total"] else f"{s} (n={stat['n']})"


def _score_cells(rel: dict[str, Any] | None, name: str) -> str:
    """The relative score's two table cells of configuration ``name``: IQM [95% CI] and P(improvement)."""
    if rel is None or name not in rel["entrants"]:
        return "— | —"
    e = rel["entrants"][name]
    seeds = f" ({e['training_seeds']} seeds)" if e["training_seeds"] > 1 else ""
    return f"{e['iqm']:.3f} [{e['ci'][0]:.3f}, {e['ci'][1]:.3f}]{seeds} | {e['p_improvement']:.2f}"


def _score_notes(rel: dict[str, Any] | None) -> list[str]:
    """The lines under the table that define the two relative-score columns."""
    if rel is None:
        return ["", "Relative score: — (no classical entrant was scored, so there is no reference)."]
    by_ref: dict[str, list[str]] = {}
    for scen, name in rel["reference"].items():
        by_ref.setdefault(name, []).append(scen)
    refs = "; ".join(f"`{n}` on {', '.join(s)}" for n, s in by_ref.items())
    return [
        "",
        "Relative score: per episode, the best classical entrant's cost / the entrant's (cost = minus the return;",
        "above 1 = cheaper); IQM [95% bootstrap CI] over training seeds x episodes and P(improvement), by rliable",
        f"(`docs/leaderboard.md`). Best classical (lowest mean cost): {refs}.",
    ]


def markdown(
    agg: dict,
    rows: list[dict],
    suite: str,
    seeds: list[int],
    sources: dict[str, str],
    rel: dict[str, Any] | None = None,
    table: MetricTable = METRICS,
    track: Interface = DEFAULT_TRACK,
    skipped: dict[str, str] | None = None,
) -> str:
    """LEADERBOARD.md: the ranked table (per-metric mean ± std of ``table``, the relative score's IQM
    [95% CI] and P(improvement) from ``rel``, see ``relative_summary``), mean return per scenario,
    metrics; on a track, its keywords and the ``skipped`` entrants with their reasons."""
    order = ranking(agg)
    metrics = list(table)
    units = {m: table[m][2] for m in metrics}
    better = {m: table[m][1] for m in metrics}
    head = " | ".join(
        f"{m} ({units[m]}, {'↑' if better[m] == 'higher' else '↓'})"
        if units[m]
        else f"{m} ({'↑' if better[m] == 'higher' else '↓'})"
        for m in metrics
    )
    on = "" if track.default else f", track `{track.name}`"
    on += "" if track.task == "station" else f", task `{track.task}` ({base_env_id(track.task)})"
    lines = [
        f"# Leaderboard: suite `{suite}`, seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} per scenario){on}",
        "",
        "Generated by `python leaderboard.py`; do not edit. Mean ± std over every scenario x seed episode",
        "(n = episodes with a finite value where fewer than all). Ranked by mean return.",
        "",
    ]
    if not track.default:
        kw = ", ".join(f"`{k}={v!r}`" for k, v in track.env_kwargs().items())
        lines += [f"Track: every entrant runs with {kw}.", ""]
    lines += [
        f"| rank | entrant | {head} | n | relative score IQM [95% CI] (↑) | P(improvement) (↑) |",
        "|" + "---|" * (len(metrics) + 5),
    ]
    for rank, name in enumerate(order, 1):
        cells = " | ".join(_cell(agg[name][m]) for m in metrics)
        lines.append(f"| {rank} | `{name}` | {cells} | {agg[name]['return']['n_total']} | {_score_cells(rel, name)} |")
    lines += _score_notes(rel)
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    lines += [
        "",
        "## Mean return per scenario",
        "",
        "| entrant | " + " | ".join(scen) + " |",
        "|" + "---|" * (len(scen) + 1),
    ]
    for name in order:
        means = []
        for s in scen:
            vals = [r["return"] for r in rows if configuration(r["entrant"])[0] == name and r["scenario"] == s]
            means.append(f"{np.mean(vals):.3g}")
        lines.append(f"| `{name}` | " + " | ".join(means) + " |")
    lines += ["", "Metrics (formulas in `ubvms_gym/eval/metrics.py`):", ""]
    lines += [f"- `{m}`: {(table[m][0].__doc__ or '?').splitlines()[0]}" for m in metrics]
    lines += ["", "Entrant sources: " + ", ".join(f"`{k}`: {v}" for k, v in sources.items()), ""]
    if skipped:
        lines += ["Not on this track (skipped):", ""]
        lines += [f"- `{name}`: {reason}" for name, reason in skipped.items()]
        lines += [""]
    return "\n".join(lines)


def _save_png(fig: Any, tmp: Any) -> None:
    """``fig`` saved to ``tmp`` as a PNG (110 dpi): an ``atomic_save`` writer."""
    fig.savefig(tmp, dpi=110, format="png")


def default_folders() -> dict[Path, Interface]:
    """Each leaderboard's default folder (resolved; ``Interface.out``) and the leaderboard it holds:
    every task's default track and each action-mode and thrust-model pair."""
    tracks = [Interface(task=task) for task in TASKS]
    tracks += [Interface(mode, model, task) for task in TASKS for mode in ACTION_MODES for model in THRUST_MODELS]
    return {t.out.resolve(): t for t in reversed(tracks)}  # reversed: a default track wins its folder


def partial_flags(args: argparse.Namespace, names: Sequence[str]) -> list[str]:
    """The flags of ``args`` that make the run less than the full leaderboard its default ``--out``
    holds (every entrant of ``names``, the task's test suite, ``DEFAULT_SEEDS`` seeds), as
    ``--flag value`` texts: ``--entrants`` naming fewer than all, ``--scenarios``, ``--models``, another
    ``--suite`` or ``--seeds``."""
    given = []
    if args.entrants is not None and set(args.entrants) != set(names):
        given.append(f"--entrants {' '.join(args.entrants)}")
    if args.scenarios is not None:
        given.append(f"--scenarios {' '.join(args.scenarios)}")
    if args.models is not None and args.models.resolve() != (ROOT / "agents" / "pretrained").resolve():
        given.append(f"--models {args.models}")
    if args.suite != DEFAULT_SUITES[args.task]:
        given.append(f"--suite {args.suite}")
    if args.seeds != DEFAULT_SEEDS:
        given.append(f"--seeds {args.seeds}")
    return given


def write_csv(path: Path, rows: list[dict], metrics: MetricTable = METRICS) -> None:
    """One line per episode: entrant (the model), scenario, seed, every metric of ``metrics``,
    relative_score (empty if none)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["entrant", "scenario", "seed", *metrics, "relative_score"])
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(path, buf.getvalue())


#: Metrics scored 0 or 1 per episode, whose mean is a rate: drawn in % with the Wilson 95% interval.
RATE_METRICS = ("failure",)
#: z of a two-sided 95% interval (the Wilson interval of a rate).
Z95 = 1.959963984540054


def mean_interval(
    values: Sequence[float] | np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float]:
    """The 95% percentile-bootstrap interval of the mean of the finite ``values`` (``reps`` resamples
    seeded with ``seed``): inside [min, max] of the values, so never below 0 for a non-negative
    metric; ``(nan, nan)`` without a finite value."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan
    means = np.random.default_rng(seed).choice(x, size=(reps, x.size), replace=True).mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a rate of ``k`` in ``n`` (in [0, 1]; ``(nan, nan)`` for n = 0)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _values(rows: Sequence[dict], name: str, metric: str) -> np.ndarray:
    """The finite values of ``metric`` of configuration ``name``'s episodes."""
    x = np.array([r[metric] for r in rows if configuration(r["entrant"])[0] == name], dtype=float)
    return x[np.isfinite(x)]


def _bar_chart(ax: Any, agg: dict, metric: str, table: MetricTable = METRICS, rows: Sequence[dict] = ()) -> None:
    """Bars of the mean per entrant (best first) with its 95% interval from ``rows`` (a bootstrap of
    the mean, ``mean_interval``; for a rate of ``RATE_METRICS`` the Wilson interval, in %, with the
    failed count on each bar); ± std without ``rows``. The reference entrant as a dashed line or a note."""
    order = ranking(agg)
    shown = [n for n in order if n != REFERENCE] or order
    rate = metric in RATE_METRICS and bool(rows)
    scale = 100.0 if rate else 1.0
    means = np.array([agg[n][metric]["mean"] for n in shown]) * scale
    if rows:
        vals = {n: _values(rows, n, metric) for n in shown}
        if rate:
            ci = [wilson_interval(int(np.sum(vals[n] > 0.5)), vals[n].size) for n in shown]
        else:
            ci = [mean_interval(vals[n]) for n in shown]
        lo, hi = np.array([c[0] for c in ci]) * scale, np.array([c[1] for c in ci]) * scale
        yerr = np.vstack([np.maximum(means - lo, 0.0), np.maximum(hi - means, 0.0)])
        what = "rate (%), 95% Wilson CI" if rate else "mean, 95% bootstrap CI"
    else:
        stds = np.array([agg[n][metric]["std"] for n in shown])
        yerr, hi, what = stds, means + stds, "mean ± std"
    x = np.arange(len(shown))
    ax.bar(x, means, yerr=yerr, capsize=3, color="tab:blue", error_kw={"lw": 1.2})
    ax.set_xticks(x, shown, rotation=35, ha="right", rotation_mode="anchor", fontsize=9)
    ax.set_xlim(-0.6, len(shown) - 0.4)
    title = f"{metric} ({table[metric][1]} is better), {what}"
    if rows and all(np.all(_values(rows, n, metric) >= 0) for n in shown):
        top = float(np.nanmax(np.concatenate([hi, means, [0.0]])))
        ax.set_ylim(0.0, 1.12 * top if top > 0 else 1.0)  # a non-negative metric: no axis below 0
    if rate:
        ax.set_ylim(0.0, max(1.25 * float(np.nanmax(hi)), 1.0))
        for k, n in enumerate(shown):
            failed = int(np.sum(vals[n] > 0.5))
            ax.text(k, hi[k], f"{failed}/{vals[n].size}", ha="center", va="bottom", fontsize=7, color="0.25")
    if REFERENCE in agg and REFERENCE not in shown:
        ref = agg[REFERENCE][metric]
        lo_y, hi_y = ax.get_ylim()
        text = f"{REFERENCE} (do nothing): {_cell(ref)}"
        if rate:
            ref_vals = _values(rows, REFERENCE, metric)
            text = f"{REFERENCE} (do nothing): {100 * ref['mean']:.3g}% ({int(np.sum(ref_vals > 0.5))}/{ref_vals.size})"
        if lo_y <= ref["mean"] * scale <= hi_y:
            ax.axhline(ref["mean"] * scale, color="0.35", ls="--", lw=1.0, label=text)
            ax.legend(fontsize=8, loc="best")
        else:
            title += f"\n{text}, off this scale"
    unit = "%" if rate else table[metric][2]
    ax.set_ylabel(f"{metric} ({unit})" if unit else metric)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)


def plot_bars(out: Path, agg: dict, track: Interface = DEFAULT_TRACK, rows: Sequence[dict] = ()) -> list[Path]:
    """``bar_<metric>.png`` for each of the track's headline metrics, written atomically; returns the
    paths. ``rows``: the episodes behind ``agg``, for the bars' intervals (``_bar_chart``)."""
    from matplotlib.figure import Figure

    paths = []
    for metric in track.headline():
        fig = Figure(figsize=(7, 3.8), layout="constrained")
        _bar_chart(fig.subplots(), agg, metric, track.metrics(), rows)
        path = out / f"bar_{metric}.png"
        atomic_save(path, partial(_save_png, fig))
        paths.append(path)
    return paths


#: Colour of a learned entrant in ``relative_score.png`` (a baseline has its REGISTRY colour).
LEARNED_COLOUR = "teal"


def plot_relative_score(out: Path, rel: dict[str, Any]) -> Path:
    """``relative_score.png`` (``relative_score_figure``), written atomically; returns its path."""
    fig = relative_score_figure(rel)
    path = out / "relative_score.png"
    return atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


def relative_score_figure(rel: dict[str, Any]) -> Any:
    """Each configuration's IQM relative score with its 95% interval (left) and P(improvement) over
    the best classical entrant (right), best IQM on top; an interval of one value as a diamond. A
    ratio to the reference, so the do-nothing entrant sits near 0 instead of setting the scale."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    est = rel["entrants"]
    order = sorted(est, key=lambda n: est[n]["iqm"])  # barh draws bottom-up: best on top
    y = np.arange(len(order))
    iqm = np.array([est[n]["iqm"] for n in order])
    lo = np.array([est[n]["ci"][0] for n in order])
    hi = np.array([est[n]["ci"][1] for n in order])
    colours = [baselines.REGISTRY[n].colour if n in baselines.REGISTRY else LEARNED_COLOUR for n in order]
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    fig = Figure(figsize=(8.6, 0.45 * len(order) + 1.8))
    fig.set_layout_engine(ConstrainedLayoutEngine(wspace=0.06))  # a gap: the panels' edge ticks stay apart
    ax, ax2 = fig.subplots(1, 2, sharey=True, width_ratios=(2, 1))
    ax.axvline(1.0, color="0.3", ls="--", lw=1.0, zorder=1)
    ax.barh(y, hi - lo, left=lo, height=0.6, color=colours, alpha=0.55, zorder=2)
    point = np.isclose(hi, lo)  # an interval of one value (every episode scores it: the reference's own)
    ax.scatter(iqm[point], y[point], marker="D", s=70, color=[c for c, p in zip(colours, point) if p],
               edgecolors="k", linewidths=0.8, zorder=3, label="interval of one value")  # fmt: skip
    ax.plot(iqm, y, "k|", ms=14, mew=2, zorder=4)
    if point.any():
        ax.legend(fontsize=8, loc="lower right")
    right = float(np.max(np.concatenate([hi, [1.0]])))
    ax.set_xlim(0.0, 1.08 * right)  # room past the largest interval and the dashed 1
    ax.set_yticks(y, [f"{n} ({est[n]['training_seeds']} seeds)" if est[n]["training_seeds"] > 1 else n for n in order])
    ax.set_xlabel("IQM relative score, 95% CI (1 = best classical)")
    ax.set_title("best classical cost / entrant cost, per episode", fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    ax2.scatter([est[n]["p_improvement"] for n in order], y, color=colours, zorder=3)
    ax2.axvline(0.5, color="0.3", ls="--", lw=1.0)
    ax2.set_xlim(-0.05, 1.05)
    ax2.set_xticks([0.0, 0.5, 1.0])
    ax2.set_xlabel("P(improvement)\nover best classical")
    ax2.set_title("P(entrant beats it)", fontsize=10)
    ax2.grid(axis="x", alpha=0.3)
    FigureCanvasAgg(fig)
    return fig


def _first_member(name: str, names: Any) -> str | None:
    """The first of ``names`` (model names) belonging to configuration ``name``."""
    return next((n for n in names if configuration(n)[0] == name), None)


def plot_examples(out: Path, agg: dict, trajs: dict, top: int = 3) -> Path:
    """``trajectories_<scenario>.png``: the top configurations' seed-0 episodes on the first
    scenario (a seeded configuration's first training seed); intervention episodes by
    ``plot_intervention`` (with the arm), the others by ``plot_comparison``."""
    from ubvms_gym.viz.plotting import is_intervention, plot_comparison, plot_intervention

    scen = next(iter(trajs))
    members = {n: _first_member(n, trajs[scen]) for n in ranking(agg)[:top]}
    chosen = {n: trajs[scen][m][0] for n, m in members.items() if m is not None}
    path = out / f"trajectories_{scen}.png"
    title = f"Top entrants on {scen}, seed {next(iter(chosen.values())).seed}"
    arm = all(is_intervention(tr) for tr in chosen.values())
    fig = plot_intervention(chosen, title=title) if arm else plot_comparison(chosen, title=title)
    return atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


def write_results(
    out: Path,
    entrants: list[Entrant],
    rows: list[dict],
    trajs: dict,
    suite: str,
    scen: list[str],
    seeds: list[int],
    track: Interface = DEFAULT_TRACK,
    skipped: dict[str, str] | None = None,
) -> str:
    """Write the markdown, CSV, JSON and plots into ``out``; returns the markdown.

    Each row's metrics are quantised first (``quantise_all``: 6 significant digits, before any
    aggregation), then the aggregates, relative scores and interval estimates computed from them:
    the files are byte-identical for episodes that differ in their last bits (another CPU's build).

    The classical entrants of the relative score are the baselines except ``REFERENCE``. On a track
    the JSON also holds ``track`` (its keywords) and ``skipped`` (name: reason); the default
    track's JSON holds ``skipped`` only when an agent was skipped (one of another thrust model or
    task). The track and intervention tasks' JSON holds ``task``.
    """
    table = track.metrics()
    # Every number written below is computed from the quantised rows, so rows that agree to their
    # 6th digit give the same files on any CPU (ubvms_gym.eval.rounding); the statistics are
    # quantised too, so the JSON holds what the markdown prints from, in 6 digits.
    rows = quantise_all(rows)  # as ``score`` records them; again for rows from elsewhere (idempotent)
    agg = quantise_all(aggregate(rows, table))
    classical = [e.name for e in entrants if e.source == "baseline" and e.name != REFERENCE]
    rel, scores = quantise_all(relative_summary(rows, classical))
    rows = [{**r, "relative_score": x} for r, x in zip(rows, scores)]
    md = markdown(agg, rows, suite, seeds, {e.name: e.source for e in entrants}, rel, table, track, skipped)
    atomic_write(out / "LEADERBOARD.md", md)
    write_csv(out / "results.csv", rows, table)
    on_track: dict[str, Any] = {} if track.task == "station" else {"task": track.task}
    if not track.default:
        on_track["track"] = track.env_kwargs()
    if skipped or not track.default:
        on_track["skipped"] = dict(skipped or {})
    payload = {
        **on_track,
        "suite": suite,
        "scenarios": scen,
        "seeds": seeds,
        "aggregate": agg,
        "ranking": ranking(agg),
        "relative_score": rel,
        "episodes": rows,
    }
    atomic_write(out / "results.json", strict_json(payload, indent=1))
    plot_bars(out, agg, track, rows)
    if rel is not None:
        plot_relative_score(out, rel)
    plot_examples(out, agg, trajs)
    return md


def write_videos(out: Path, entrants: list[Entrant], agg: dict, scenario: str) -> None:
    """``video_<entrant>.mp4`` of each top-3 entrant's seed-0 episode on ``scenario``."""
    import gymnasium as gym

    from ubvms_gym.envs.registration import task_env_id
    from ubvms_gym.eval.video import record_episode

    for name in ranking(agg)[:3]:
        e = next(x for x in entrants if configuration(x.name)[0] == name)
        env = gym.make(task_env_id(scenario), scenario=scenario, render_mode="rgb_array", **e.env_kwargs)
        record_episode(env, e.make_policy(env), out / f"video_{name}", seed=0)


#: How many of the ranking's top configurations the run's summary prints.
SUMMARY_TOP = 3


def skipped_line(skipped: dict[str, str], track: Interface = DEFAULT_TRACK) -> str | None:
    """One line counting the ``skipped`` entrants (name: reason) grouped by their reason's first
    clause, most frequent first; None when none was skipped."""
    if not skipped:
        return None
    groups = Counter(reason.split(";")[0] for reason in skipped.values())
    parts = ", ".join(f"{k} {why}" for why, k in sorted(groups.items(), key=lambda kv: -kv[1]))
    n = len(skipped)
    return f"skipped {n} entrant{'s' if n != 1 else ''} not on the {track.name} track: {parts} (--verbose names them)"


def run_summary(
    results: dict[str, Any],
    out: str | Path,
    written: Sequence[str],
    track: Interface = DEFAULT_TRACK,
    skipped: dict[str, str] | None = None,
) -> list[str]:
    """The lines a run prints without ``--verbose``, from its ``results.json`` (``results``): the
    leaderboard's task, track, suite and size, the top ``SUMMARY_TOP`` configurations (mean return ±
    std, relative score IQM), where the ``written`` files went and ``skipped_line``."""
    order = results["ranking"]
    rel = (results.get("relative_score") or {}).get("entrants", {})
    scen, seeds = results["scenarios"], results["seeds"]
    lines = [
        f"leaderboard: {track.task} task, {track.name} track, suite {results['suite']}: {len(order)} "
        f"configurations x {len(scen)} scenario{'s' if len(scen) != 1 else ''} x {len(seeds)} seed{'s' if len(seeds) != 1 else ''}"
    ]
    top = order[:SUMMARY_TOP]
    width = max(len(n) for n in top)
    returns = {n: _cell(results["aggregate"][n]["return"]) for n in top}
    cell = max(len(r) for r in returns.values())
    for rank, name in enumerate(top, 1):
        score = f"  relative IQM {rel[name]['iqm']:.3f}" if name in rel else ""
        lines.append(f"  {rank}. {name:<{width}}  return {returns[name]:<{cell}}{score}".rstrip())
    if len(order) > SUMMARY_TOP:
        lines.append(f"  ({len(order) - SUMMARY_TOP} more in LEADERBOARD.md)")
    pngs = [n for n in written if n.endswith(".png")]
    files = ", ".join(n for n in written if not n.endswith(".png")) + (f" and {len(pngs)} PNG" if pngs else "")
    lines.append(f"wrote {files} to {out}")
    line = skipped_line(skipped or {}, track)
    return lines + ([line] if line else [])


@exits_on_write_failure("leaderboard.py")
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--task",
        choices=tuple(DEFAULT_SUITES),  # the tasks with a shipped test suite
        default="station",
        help="the env: station (UBVMS-Station-v0), track (UBVMS-Track-v0, trajectory tracking) or intervention "
        "(UBVMS-Intervention-v0, station keeping while the arm reaches)",
    )
    parser.add_argument(
        "--suite",
        default=None,
        choices=(*scenarios.SUITES, "seed"),
        help="scenario suite to score on (default: test, track_test for --task track, intervention_test for "
        "--task intervention; 'seed' is the old name of 'paper')",
    )
    parser.add_argument("--scenarios", nargs="+", default=None, help="explicit scenario names (overrides --suite)")
    parser.add_argument(
        "--seeds",
        type=int_in(1, MAX_SEEDS),
        default=DEFAULT_SEEDS,
        help=f"seeds per scenario (0..N-1), N in [1, {MAX_SEEDS}]",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: results, or results_<mode>_<model> on a track)"
    )
    parser.add_argument(
        "--action-mode",
        choices=ACTION_MODES,
        default=None,
        help="a track: run every entrant in this action mode (default: each entrant's own; the other of the "
        "two track options then defaults to the env's)",
    )
    parser.add_argument(
        "--thrust-model", choices=THRUST_MODELS, default=None, help="a track: run every entrant under this thrust model"
    )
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
    parser.add_argument(
        "--verbose",
        action="store_true",
        help="print each skipped entrant with its reason and the whole LEADERBOARD.md (default: a short summary)",
    )
    args = parser.parse_args(argv)
    args.suite = scenarios.canonical(args.suite or DEFAULT_SUITES[args.task])
    scen = [scenarios.canonical(s) for s in args.scenarios] if args.scenarios else scenarios.suite(args.suite)
    try:
        check_unique("--scenarios", scen, "each of its episodes would count twice")
    except ValueError as exc:
        parser.error(str(exc))
    for s in scen:
        if s not in scenarios.available():
            parser.error(f"unknown scenario {s!r}; valid: {scenarios.available()}")
        task = scenarios.load(s).get("task", "station")
        if task != args.task:
            parser.error(
                f"scenario {s!r} is {a_or_an(task)} scenario; the leaderboard runs the {args.task} task (--task)"
            )
    if args.models is not None and not args.models.is_dir():
        parser.error(
            f"--models {args.models}: {'is a file, not a folder' if args.models.exists() else 'no such folder'}"
        )
    models = args.models or ROOT / "agents" / "pretrained"
    track = Interface(args.action_mode, args.thrust_model, args.task)
    try:
        found = agent_entrants(models, allow_pickle=args.allow_pickle) if models.is_dir() else []
        entrants, skipped = on_track(
            select(baseline_entrants(task=args.task) + found, args.entrants), track, args.entrants
        )
        check_configurations([e.name for e in entrants])
        load_entrants(entrants)
        check_training_seeds(entrants)
        check_held_out(entrants, scen)
    except ValueError as exc:
        parser.error(str(exc))
    out_folder = args.out if args.out is not None else track.out
    owner = default_folders().get(Path(out_folder).resolve())
    if owner is not None and owner != track:
        parser.error(
            f"--out {out_folder}: the default folder of the {owner.task} task's {owner.name} leaderboard, "
            f"not this {track.task} task's {track.name} one; give another --out"
        )
    partial = [] if owner is None else partial_flags(args, [e.name for e in baseline_entrants(task=args.task) + found])
    if partial:
        parser.error(
            f"{', '.join(partial)}: a partial run would replace the full leaderboard in its default folder "
            f"{out_folder}; give another --out for it"
        )
    try:
        check_result_folder(out_folder, OUTPUTS)
    except ValueError as exc:
        parser.error(f"--out {exc}")
    if not entrants:
        parser.error(f"no entrant runs on the {track.name} track")
    if args.verbose:
        for name, reason in skipped.items():
            print(f"leaderboard: skipping {name} on the {track.name} track: {reason}", file=sys.stderr)
    seeds = list(range(args.seeds))
    # The default track calls score as it always has (a wrapper of score with that signature keeps working).
    extra = {} if track.default and track.task == "station" else {"metrics": track.metrics()}
    rows, trajs = score(entrants, scen, seeds, progress=not args.no_progress, **extra)
    suite_name = args.suite if not args.scenarios else "custom"
    with result_set(out_folder, OUTPUTS) as out:
        md = write_results(out, entrants, rows, trajs, suite_name, scen, seeds, track, skipped)
        if args.video:
            write_videos(out, entrants, aggregate(rows, track.metrics()), scen[0])
    if args.verbose:
        print(md)
    else:
        written = sorted(p.name for p in Path(out_folder).iterdir())
        results = json.loads((Path(out_folder) / "results.json").read_text())
        print("\n".join(run_summary(results, out_folder, written, track, skipped)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
