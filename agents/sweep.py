"""Hyperparameter sweeps and multi-seed training on Optuna, over one shared study database.

    python -m agents.sweep --study ppo_res --algo ppo --residual --trials 40 --timesteps 200000
    python -m agents.sweep --study ppo_res --algo ppo --residual --seeds 0 1 2

Every worker (on any machine) runs the same command against one storage (``--storage``, any
SQLAlchemy URL; default ``sqlite:///runs/sweeps.db``). A search trial trains with train.py's own
code path (``agents.training.train``) on the train suite (``--suite train_wide``: the randomised
train distribution, recorded in the study's configuration), with hyperparameters sampled from the
search space (``agents/hyperparams/search/{algo}[_residual].yml``) over the base hyperparameter
file, and reports each evaluation's mean return so the pruner can stop it. Workers together run
exactly ``--trials`` complete or pruned trials; a killed worker's trial becomes FAIL after the
heartbeat's grace period and another trial takes its place. ``--seeds`` trains the best trial's (or
``--hyperparams``') configuration once per seed, as the trials of the study ``<study>/seeds``.
Results under ``<out>/<study>/``: ``best.yml`` (a file ``train.py --hyperparams`` reads),
``summary.md``, ``summary.csv``, ``history.png``, ``importance.png``, one run folder per trial.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import os
import socket
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, NoReturn, cast

from agents import training
from agents.algos import AlgoName
from agents.card_fields import TrainSuite
from agents.commands import empty_path_flag
from agents.training import HYPERPARAMS, META_KEYS, SET_BY_TRAIN
from ubvms_gym.cli import exits_on_write_failure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

PROG = "python -m agents.sweep"
DEFAULT_STORAGE = "sqlite:///runs/sweeps.db"
SEARCH_SPACES = HYPERPARAMS / "search"
#: Meta keys of an entry a search space may sample (``policy`` has one value, ``env_kwargs`` is a mapping).
SAMPLED_META = sorted(META_KEYS - {"policy", "env_kwargs"})
#: Prefixes of the sampled keys inside an entry's mappings.
NESTED = ("env_kwargs", "policy_kwargs")
#: Most characters of a study attribute (a search space, a configuration) shown in a message.
MAX_ATTR_SHOWN = 2000


@dataclass
class SweepArgs:
    """A hyperparameter sweep (or, with --seeds, multi-seed training) on Optuna over a shared storage."""

    study: str
    """study name, shared by every worker (the seeds mode uses <study>/seeds)"""
    storage: str = DEFAULT_STORAGE
    """SQLAlchemy URL of the study database (e.g. postgresql://user:pw@host/db)"""
    trials: int = 20
    """complete or pruned search trials of the study, counted over all workers"""
    algo: AlgoName = "ppo"
    """ppo, sac, tqc or recurrent_ppo (the last two sb3-contrib's)"""
    residual: str | None = None
    """train a residual on this baseline (flag alone: dobc_antsmc)"""
    space: Path | None = None
    """search space YAML (default agents/hyperparams/search/{algo}[_residual].yml)"""
    hyperparams: Path | None = None
    """base hyperparameter file (default agents/hyperparams/{algo}.yml); with --seeds, the configuration to train"""
    seeds: tuple[int, ...] = ()
    """train the best trial's (or --hyperparams') configuration with these seeds, one trial each"""
    timesteps: int | None = None
    """env steps per trial (default: the entry's n_timesteps)"""
    n_envs: int | None = None
    """sub-envs per train scenario (default: the entry's n_envs)"""
    eval_freq: int = training.DEFAULT_EVAL_FREQ
    """evaluate (and report to the pruner) every N env steps"""
    seed: int = 0
    """training seed of every search trial"""
    pruner: Literal["median", "halving", "none"] = "median"
    """Optuna pruner: MedianPruner, SuccessiveHalvingPruner or none"""
    timeout: float | None = None
    """seconds after which this worker starts no new trial"""
    heartbeat_interval: int = 60
    """seconds between a running trial's heartbeats (at most 86400, a day)"""
    grace_period: int | None = None
    """seconds without a heartbeat after which a trial counts as dead (default: 2 heartbeats; at most 172800)"""
    out: Path = Path("runs/sweeps")
    """folder of the studies' run folders and results"""
    threads: int = 1
    """torch threads"""
    suite: TrainSuite = "train"
    """suite every trial trains and is scored on: the six train scenarios, or the randomised train_wide (never test)"""
    progress: bool = True
    """show the worker's progress bar (--no-progress to hide)"""


#: Longest ``--heartbeat-interval`` (s, one day); ``--grace-period`` may be at most twice it.
MAX_HEARTBEAT_S = 86_400


def _error(message: str) -> NoReturn:
    """Exit as argparse does on a bad command line: the message on stderr, status 2."""
    print(f"{PROG}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def parse_args(argv: list[str] | None = None) -> SweepArgs:
    """``SweepArgs`` from the command line (tyro); out-of-range numbers exit 2 naming the flag."""
    import tyro

    from ubvms_gym.cli import SEED_RANGE, check_int
    from ubvms_gym.io import safe_name

    argv = training._residual_flag_alone(list(sys.argv[1:] if argv is None else argv))
    empty = empty_path_flag(argv)
    if empty:
        _error(f"{empty} '': names no file or folder (it would mean the current folder); give a path")
    args = tyro.cli(SweepArgs, args=argv, prog=PROG, description=__doc__)
    try:
        safe_name(args.study, "--study")  # it names the folder <out>/<study>: it must stay in --out
    except ValueError as exc:
        _error(str(exc))
    positive = {"trials": 1, "timesteps": 1, "n_envs": 1, "eval_freq": 1, "heartbeat_interval": 1, "threads": 1}
    for name, low in positive.items():
        value = getattr(args, name)
        if value is not None and value < low:
            _error(f"--{name.replace('_', '-')} must be >= {low}, got {value}")
    if args.n_envs is not None and args.n_envs > training.MAX_ENVS_PER_SCENARIO:  # as train.py's --n-envs
        _error(
            f"--n-envs must be at most {training.MAX_ENVS_PER_SCENARIO} (sub-envs per train scenario), got {args.n_envs}"
        )
    # Optuna's heartbeat thread waits these many seconds: beyond a day its clock overflows, the thread dies.
    for name in ("heartbeat_interval", "grace_period"):
        value, most = getattr(args, name), MAX_HEARTBEAT_S * (2 if name == "grace_period" else 1)
        if value is not None and value > most:
            _error(f"--{name.replace('_', '-')} must be at most {most} seconds, got {value}")
    if args.timeout is not None and not args.timeout > 0:
        _error(f"--timeout must be > 0 seconds, got {args.timeout}")
    if args.grace_period is not None and args.grace_period <= args.heartbeat_interval:
        _error(f"--grace-period must exceed --heartbeat-interval ({args.heartbeat_interval}), got {args.grace_period}")
    if args.seeds:
        # The seeds mode trains one fixed configuration: search settings would be silently ignored.
        defaults = SweepArgs(study=args.study)
        given = [f for f in ("space", "trials", "pruner", "seed") if getattr(args, f) != getattr(defaults, f)]
        if given:
            _error(f"--seeds trains one configuration; drop {', '.join('--' + g for g in given)}")
    if len(set(args.seeds)) != len(args.seeds):
        _error(f"--seeds has a seed twice: {list(args.seeds)}")
    try:  # before any study is made: a seed NumPy refuses would fail in the first trial
        for s in args.seeds:
            check_int("--seeds", s, *SEED_RANGE)
        check_int("--seed", args.seed, *SEED_RANGE)
    except ValueError as exc:
        _error(str(exc))
    if args.residual is not None:
        import baselines

        if args.residual not in baselines.available():
            _error(f"--residual {args.residual!r}: unknown baseline; valid: {baselines.available()}")
    try:
        check_int("--threads", args.threads, 1, training.MAX_THREADS)
        check_shared_storage(args.storage)
    except ValueError as exc:
        _error(str(exc))
    return args


def check_shared_storage(url: str) -> None:
    """ValueError naming ``--storage`` if ``url`` is an in-memory SQLite database (``sqlite://``,
    ``sqlite:///:memory:``, ``mode=memory``): each connection (another worker, Optuna's heartbeat
    thread) would open a database of its own. A URL that is none passes (``open_storage`` names it)."""
    from sqlalchemy.engine import make_url

    try:
        parsed = make_url(url)
        backend = parsed.get_backend_name()
    except Exception:
        return
    database = parsed.database or ""
    if backend == "sqlite" and (
        database in ("", ":memory:") or "mode=memory" in database or parsed.query.get("mode") == "memory"
    ):
        raise ValueError(
            f"--storage {url!r}: an in-memory SQLite database, which each connection (a worker, Optuna's heartbeat "
            f"thread) sees empty; give a shared one: a file ({DEFAULT_STORAGE}) or a server (postgresql://...)"
        )


# ----------------------------------------------------------------------------------------------
# The search space


def _space_models() -> Any:
    """The search space file's model: hyperparameter name -> one of three distributions."""
    from pydantic import BeforeValidator, Discriminator, Field, model_validator

    from ubvms_gym.validation import Integer, Model, Number, StrictBool

    class _Range(Model):
        log: StrictBool = False
        if TYPE_CHECKING:  # each subclass's own fields (not fields of this base)
            low: float
            high: float

        @model_validator(mode="after")
        def _nonempty(self) -> Any:
            if self.low >= self.high:
                raise ValueError(f"empty range: low {self.low!r} >= high {self.high!r}")
            if self.log and self.low <= 0:
                raise ValueError(f"log: true needs low > 0, got {self.low!r}")
            return self

    class FloatParam(_Range):
        type: Literal["float"]
        low: Number
        high: Number

    class IntParam(_Range):
        type: Literal["int"]
        low: Integer
        high: Integer

    Choice = Annotated[Any, BeforeValidator(_choice)]

    class CategoricalParam(Model):
        type: Literal["categorical"]
        choices: Annotated[
            list[Choice], Field(min_length=1, description="a non-empty list of numbers, strings, booleans")
        ]

    Param = Annotated[FloatParam | IntParam | CategoricalParam, Discriminator("type")]
    return dict[str, Param]


def _choice(value: Any) -> Any:
    """``value`` if Optuna can store it as a categorical choice: a boolean, integer, finite number,
    string or null (NumPy scalars as their Python value); else ValueError saying so."""
    import math

    from ubvms_gym.io import short
    from ubvms_gym.validation import _unwrap_numpy

    value = _unwrap_numpy(value)
    if value is None or isinstance(value, (bool, int, str)) or (isinstance(value, float) and math.isfinite(value)):
        return value
    raise ValueError(f"must be a boolean, integer, finite number, string or null, got {short(value)}")


def valid_names(algo: str, env_id: str) -> list[str]:
    """The hyperparameters a search space of ``algo`` may sample: SB3 constructor arguments, train.py's
    meta keys, and ``env_kwargs.<key>`` / ``policy_kwargs.<key>`` of the entry's mappings."""
    import inspect

    from agents.algos import ALGOS
    from agents.cards import PolicyArch

    params = inspect.signature(ALGOS[algo].cls().__init__).parameters
    ctor = {p for p in params if not p.startswith("_")} - {"self", "env", "policy", "policy_kwargs", *SET_BY_TRAIN}
    _, kwargs_models = training._entry_models()
    env_fields = kwargs_models[env_id].model_fields
    nested = [f"env_kwargs.{k}" for k in env_fields] + [f"policy_kwargs.{k}" for k in PolicyArch.model_fields]
    return sorted(ctor | set(SAMPLED_META)) + sorted(nested)


def load_space(path: Path, algo: str, env_id: str) -> dict[str, dict[str, Any]]:
    """The search space in ``path`` as plain mappings; unknown names and empty ranges are errors naming them."""
    from ubvms_gym.io import read_yaml, short
    from ubvms_gym.validation import validated

    data = read_yaml(path)
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{path}: must be a mapping of hyperparameter names to ranges, got {short(data)}")
    valid = valid_names(algo, env_id)
    unknown = sorted(set(map(str, data)) - set(valid))
    if unknown:
        raise ValueError(f"{path}: unknown {algo} hyperparameter(s) {unknown}; valid: {valid}")
    space = validated(_space_models(), data, str(path))
    return {name: param.model_dump() for name, param in space.items()}


def apply(entry: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``entry`` with ``values`` set (``env_kwargs.x`` and ``policy_kwargs.x`` inside their mappings)."""
    out = copy.deepcopy(entry)
    for name, value in values.items():
        head, _, key = name.partition(".")
        if key:
            out[head] = {**(out.get(head) or {}), key: value}
        else:
            out[name] = value
    return out


def check_space(space: dict[str, dict[str, Any]], base: dict[str, Any], algo: str, env_id: str, path: Path) -> None:
    """Every bound and choice of ``space`` set alone into ``base`` makes an entry train.py accepts."""
    for name, spec in space.items():
        for value in spec["choices"] if spec["type"] == "categorical" else (spec["low"], spec["high"]):
            where = f"{path}: {name} = {value!r}"
            entry = training.check_entry(apply(base, {name: value}), env_id, where)
            training.sb3_kwargs(algo, entry, Path(where))


def suggest(trial: Any, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """One value per hyperparameter from ``trial`` (Optuna's ``suggest_*``)."""
    out = {}
    for name, spec in space.items():
        if spec["type"] == "categorical":
            out[name] = trial.suggest_categorical(name, spec["choices"])
        elif spec["type"] == "int":
            out[name] = trial.suggest_int(name, spec["low"], spec["high"], log=spec["log"])
        else:
            out[name] = trial.suggest_float(name, spec["low"], spec["high"], log=spec["log"])
    return out


def canonical(value: Any) -> str:
    """``value`` as canonical JSON (sorted keys): what a study stores and compares."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


# ----------------------------------------------------------------------------------------------
# Storage and studies


def shown_url(url: str) -> str:
    """``url`` with its password hidden (for messages)."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url


def open_storage(args: SweepArgs, retry: bool = False) -> Any:
    """The RDB storage at ``args.storage`` with heartbeats; an unreachable URL is a ValueError naming it.

    ``retry``: a trial that died is queued again with its parameters (the seeds mode: each seed must run).
    """
    import optuna
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import IntegrityError, OperationalError

    url = args.storage
    try:
        backend = make_url(url).get_backend_name()
        database = make_url(url).database
    except Exception as exc:
        raise ValueError(f"--storage {url!r}: not an SQLAlchemy database URL ({exc})") from None
    if make_url(url).drivername == "postgresql":
        # SQLAlchemy's default PostgreSQL driver differs between versions; use the sweep extra's.
        url = make_url(url).set(drivername="postgresql+psycopg2").render_as_string(hide_password=False)
    engine_kwargs: dict[str, Any] = {}
    if backend == "sqlite":
        # Workers wait for each other's writes instead of failing on "database is locked".
        engine_kwargs = {"connect_args": {"timeout": 60}}
        if database and database != ":memory:" and not database.startswith("file:"):
            folder = Path(database).parent
            if args.storage == DEFAULT_STORAGE:  # the default's folder (runs/) is made, as train.py's --out
                try:
                    folder.mkdir(parents=True, exist_ok=True)
                except OSError as exc:
                    raise ValueError(f"--storage {url}: cannot make the database's folder: {exc}") from None
            elif not folder.is_dir():  # a typo made folders anywhere (sqlite:////nonexistent/dir/x.db)
                what = "is not a folder" if folder.exists() else "does not exist"
                raise ValueError(
                    f"--storage {url}: the database's folder {folder} {what}; make it first, or give a file in "
                    "an existing folder"
                )
    elif backend == "postgresql":
        engine_kwargs = {"connect_args": {"connect_timeout": 10}, "pool_pre_ping": True}
    callback = optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3) if retry else None
    for attempt in range(3):
        try:
            check_study_database(url, engine_kwargs, shown_url(args.storage))
            return optuna.storages.RDBStorage(
                url,
                engine_kwargs=engine_kwargs,
                heartbeat_interval=args.heartbeat_interval,
                grace_period=args.grace_period or 2 * args.heartbeat_interval,
                heartbeat_stale_trial_callback=callback,
            )
        except NotAStudyDatabase:
            raise
        except Exception as exc:
            if attempt < 2 and isinstance(exc, (IntegrityError, OperationalError)):
                # Workers started together on a new database race to create its tables and version
                # row; the loser finds them made on the next try.
                time.sleep(1.0)
                continue
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"--storage {shown_url(args.storage)}: cannot open the study database: {reason}") from None


class NotAStudyDatabase(ValueError):
    """A ``--storage`` database that holds tables of its own: Optuna would add its tables to it."""


def _optuna_tables() -> dict[str, set[str]]:
    """Optuna's tables (their primary-key columns, which no schema version changes)."""
    from optuna.storages._rdb import models

    tables = {t.name: {c.name for c in t.primary_key.columns} for t in models.BaseModel.metadata.tables.values()}
    return {**tables, "alembic_version": {"version_num"}}


def check_study_database(url: str, engine_kwargs: dict[str, Any], shown: str) -> None:
    """``NotAStudyDatabase`` (naming ``shown``, the URL, and the tables) unless the database at ``url``
    is empty or an Optuna study store, read without writing: an Optuna-named table must have
    Optuna's key columns, and another table is allowed only beside Optuna's ``version_info``. A
    store another worker is creating (some of Optuna's tables) passes."""
    import sqlalchemy
    from sqlalchemy.exc import DatabaseError

    from ubvms_gym.io import short

    engine = sqlalchemy.create_engine(url, **engine_kwargs)
    try:
        inspector = sqlalchemy.inspect(engine)
        names = inspector.get_table_names()
        optuna_tables = _optuna_tables()
        wrong = [n for n in names if n in optuna_tables and not optuna_tables[n] <= _columns(inspector, n)]
        foreign = [n for n in names if n not in optuna_tables]
    except DatabaseError as exc:
        if "not a database" not in str(exc):
            raise
        raise NotAStudyDatabase(f"--storage {shown}: not a database file") from None
    finally:
        engine.dispose()
    advice = "give a new database file or an Optuna study database"
    if wrong:
        raise NotAStudyDatabase(
            f"--storage {shown}: its table(s) {short(wrong)} are not Optuna's (other columns): not an Optuna study "
            f"database, and Optuna would write into it; {advice}"
        )
    if foreign and "version_info" not in names:
        raise NotAStudyDatabase(
            f"--storage {shown}: holds table(s) {short(sorted(foreign))} and no Optuna study store: Optuna would add "
            f"its tables to it; {advice}"
        )


def _columns(inspector: Any, table: str) -> set[str]:
    return {c["name"] for c in inspector.get_columns(table)}


def study_json(study: Any, key: str, storage: str) -> dict[str, Any]:
    """The user attribute ``key`` of ``study`` (canonical JSON of a mapping, as ``open_study`` sets it)
    parsed; ValueError naming the study, ``storage`` (its shown URL) and the attribute if it is not."""
    from ubvms_gym.io import short

    text = study.user_attrs.get(key, "{}")
    try:
        value = json.loads(text) if isinstance(text, str) else None
    except (ValueError, RecursionError):  # JSONDecodeError is a ValueError
        value = None
    if not isinstance(value, dict):
        raise ValueError(
            f"study {study.study_name!r} in {storage}: its {key!r} attribute is not the JSON mapping agents.sweep "
            f"writes, got {short(text)}; the database was edited: run a new study (another --study)"
        )
    return value


def _pruner(name: str) -> Any:
    import optuna

    return {
        "median": optuna.pruners.MedianPruner,
        "halving": optuna.pruners.SuccessiveHalvingPruner,
        "none": optuna.pruners.NopPruner,
    }[name]()


def open_study(
    name: str, storage: Any, attrs: dict[str, str], pruner: str = "none", extra: dict[str, str] | None = None,
    on_create: Any = None,
) -> Any:  # fmt: skip
    """The study ``name``; created if new, with ``attrs`` and ``extra`` as user attributes.

    ``on_create(study)`` runs on a new study before its attributes are set, so a worker that finds
    the study (and waits for the attributes) finds what it did too (the seeds' queue).

    A study that exists with other ``attrs`` (another search space or configuration) is an error
    naming both. Another worker may be creating it at the same time: its attributes are waited for.
    """
    import optuna

    from ubvms_gym.io import cut

    try:
        study = optuna.create_study(study_name=name, storage=storage, direction="maximize", pruner=_pruner(pruner))
        if on_create is not None:
            on_create(study)
        for key, value in {**(extra or {}), **attrs}.items():
            study.set_user_attr(key, value)
        return study
    except optuna.exceptions.DuplicatedStudyError:
        pass
    study = optuna.load_study(study_name=name, storage=storage, pruner=_pruner(pruner))
    for _ in range(100):  # the creator sets them right after creating it
        if all(key in study.user_attrs for key in attrs):
            break
        time.sleep(0.1)
    for key, value in attrs.items():
        have = study.user_attrs.get(key)
        if have != value:  # both shown cut: the study's may be anything an edit of the database put there
            raise ValueError(
                f"study {name!r} in {shown_url(storage.url)} exists with another {key.replace('_', ' ')}: "
                f"it has {cut(str(have), MAX_ATTR_SHOWN)}, this command gives {cut(value, MAX_ATTR_SHOWN)}; "
                "choose another --study name"
            )
    return study


def _env_id(args: SweepArgs) -> str:
    """The hyperparameter entry's env id: the suite's task, residual or not (``training.ENV_IDS``)."""
    return training.ENV_IDS[(training.suite_task(args.suite), bool(args.residual))]


def _train_args(args: SweepArgs, out: Path, hyperparams: Path, seed: int) -> training.Args:
    return training.Args(
        algo=args.algo, residual=args.residual, timesteps=args.timesteps, seed=seed, n_envs=args.n_envs, out=out,
        hyperparams=hyperparams, eval_freq=args.eval_freq, threads=args.threads, progress=False, suite=args.suite,
    )  # fmt: skip


def _suite(args: SweepArgs) -> dict[str, str]:
    """The suite as a study's configuration records it: nothing for ``train``, so a study made
    before ``--suite`` existed keeps its configuration (and is found again)."""
    return {} if args.suite == "train" else {"suite": args.suite}


def _pruner_config(args: SweepArgs) -> dict[str, str]:
    """The pruner as a search study's configuration records it: nothing for the default ``median``,
    so a study made before the pruner was recorded keeps its configuration (and is found again)."""
    return {} if args.pruner == "median" else {"pruner": args.pruner}


def _check_eval(args: SweepArgs, entry: dict[str, Any], where: str) -> None:
    """ValueError if ``--eval-freq`` exceeds a trial's steps, naming where they came from: ``--timesteps``,
    else ``where`` (the entry's ``n_timesteps``)."""
    steps = args.timesteps or entry["n_timesteps"]
    source = "--timesteps" if args.timesteps else f"n_timesteps of {where}"
    if args.eval_freq > steps:
        raise ValueError(f"--eval-freq {args.eval_freq} exceeds the {steps} steps of a trial ({source}): no score")


def _host() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


class _Refused(Exception):
    """A trial this worker does not run (the study already had its trials, or no queued seed was left)."""


def run_trial(trial: Any, args: SweepArgs, entry: dict[str, Any], folder: Path, run_name: str, seed: int) -> float:
    """Train ``entry`` as ``trial``; the last evaluation's mean return. Pruned: ``optuna.TrialPruned``."""
    import optuna

    trial.set_user_attr("host", _host())
    trial.set_user_attr("entry", entry)
    hp = folder / "hyperparams" / f"{run_name}.yml"
    _write_entry(hp, _env_id(args), entry, f"trial {trial.number} of study {trial.study.study_name}")
    scores: list[tuple[int, float]] = []

    def on_eval(step: int, mean_return: float) -> bool:
        scores.append((step, mean_return))
        trial.report(mean_return, step)
        return not trial.should_prune()

    run_dir = training.train(_train_args(args, folder, hp, seed), run_name=run_name, on_eval=on_eval)
    trial.set_user_attr("run_dir", str(run_dir))
    if not scores:
        raise RuntimeError(f"{run_dir}: no evaluation ran; --eval-freq {args.eval_freq} is too large")
    if trial.should_prune():
        trial.set_user_attr("note", f"pruned at step {scores[-1][0]}")
        raise optuna.TrialPruned(f"pruned at step {scores[-1][0]} (mean return {scores[-1][1]:.3f})")
    return scores[-1][1]


def _write_entry(path: Path, env_id: str, entry: dict[str, Any], what: str) -> None:
    from ubvms_gym.io import atomic_write, dump_yaml

    text = f"# {what}, written by agents.sweep: `python train.py --hyperparams {path.name}` reads it as it is.\n"
    atomic_write(path, text + dump_yaml({env_id: entry}))


# ----------------------------------------------------------------------------------------------
# The workers


def _counts(study: Any) -> dict[str, int]:
    from optuna.trial import TrialState

    out = {state.name: 0 for state in TrialState}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] += 1
    return out


def _best(study: Any) -> Any:
    """The best complete trial, or None."""
    from optuna.trial import TrialState

    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return max(done, key=lambda t: t.value) if done else None


def _bar(args: SweepArgs, total: int, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=f"{desc} [{_host()}]", unit="trial", disable=not args.progress, file=sys.stderr)


def _work(study: Any, args: SweepArgs, total: int, done: Any, startable: Any, objective: Any, bar: Any) -> str:
    """Run trials until ``done(counts)``; start one when ``startable(counts)``, else wait for running ones.

    Dead workers' trials are failed first (heartbeat). Returns why the worker stopped.
    """
    import optuna

    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    while True:
        optuna.storages.fail_stale_trials(study)
        counts = _counts(study)
        bar.n = min(counts["COMPLETE"] + counts["PRUNED"], total)
        best = _best(study)
        bar.set_postfix_str(f"best {best.value:.3f} (trial {best.number})" if best else "no complete trial yet")
        if done(counts):
            return "done"
        if deadline is not None and time.monotonic() >= deadline:
            return f"--timeout {args.timeout:g} s reached"
        if startable(counts):
            study.optimize(objective, n_trials=1, catch=(_Refused,), gc_after_trial=True)
        elif counts["RUNNING"]:
            time.sleep(min(args.heartbeat_interval, 5))  # others' trials: they finish or go stale
        else:
            return "nothing left to run"


def search(args: SweepArgs) -> Any:
    """One search worker: trials until the study has ``args.trials`` complete or pruned ones."""
    from optuna.trial import TrialState

    env_id = _env_id(args)
    base_file = args.hyperparams or HYPERPARAMS / f"{args.algo}.yml"
    space_file = args.space or SEARCH_SPACES / f"{args.algo}{'_residual' if args.residual else ''}.yml"
    base = training.load_hyperparams(base_file, env_id)
    space = load_space(space_file, args.algo, env_id)
    check_space(space, base, args.algo, env_id, space_file)
    if args.timesteps is not None and "n_timesteps" in space:
        raise ValueError(f"{space_file}: samples n_timesteps, so --timesteps {args.timesteps} would override it")
    _check_eval(args, base, str(base_file))
    config = {"algo": args.algo, "env_id": env_id, "base": base, "timesteps": args.timesteps,
              "n_envs": args.n_envs, "eval_freq": args.eval_freq, "seed": args.seed, **_suite(args),
              **_pruner_config(args)}  # fmt: skip
    attrs = {"search_space": canonical(space), "configuration": canonical(config)}
    study = open_study(args.study, open_storage(args), attrs, args.pruner)
    folder = args.out / args.study
    counted = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)

    def objective(trial: Any) -> float:
        # Two workers may start trials at the same moment: trial n runs only while fewer than
        # --trials earlier trials are complete, pruned or running, so no more than that run.
        earlier = [t for t in study.get_trials(deepcopy=False, states=counted) if t.number < trial.number]
        if len(earlier) >= args.trials:
            trial.set_user_attr("note", f"not run: the study had its {args.trials} trials")
            raise _Refused(trial.number)
        entry = apply(base, suggest(trial, space))
        return run_trial(trial, args, entry, folder, f"trial_{trial.number}", args.seed)

    with _bar(args, args.trials, args.study) as bar:
        why = _work(
            study, args, args.trials,
            done=lambda c: c["COMPLETE"] + c["PRUNED"] >= args.trials,
            startable=lambda c: c["COMPLETE"] + c["PRUNED"] + c["RUNNING"] < args.trials,
            objective=objective, bar=bar,
        )  # fmt: skip
    write_results(study, folder, env_id, importance=True)
    print(f"{PROG}: {args.study}: {why}; results in {folder}", file=sys.stderr)
    return study


def _seed_entry(args: SweepArgs, env_id: str, storage: Any) -> tuple[dict[str, Any], str]:
    """The configuration the seeds train: ``--hyperparams``' entry, or the search study's best trial's."""
    import optuna

    if args.hyperparams is not None:
        return training.load_hyperparams(args.hyperparams, env_id), str(args.hyperparams)
    try:
        study = optuna.load_study(study_name=args.study, storage=storage)
    except KeyError:
        raise ValueError(
            f"--seeds: no study {args.study!r} in {shown_url(args.storage)} to take the best trial from; "
            "run the search first or give --hyperparams"
        ) from None
    config = study_json(study, "configuration", shown_url(args.storage))
    if config.get("env_id") != env_id or config.get("algo") != args.algo:
        raise ValueError(
            f"--seeds: study {args.study!r} searched {config.get('algo')} on {config.get('env_id')}, "
            f"not {args.algo} on {env_id}"
        )
    best = _best(study)
    if best is None:
        raise ValueError(f"--seeds: study {args.study!r} has no complete trial yet")
    if not isinstance(best.user_attrs.get("entry"), dict):
        raise ValueError(
            f"--seeds: trial {best.number} of study {args.study!r} in {shown_url(args.storage)} has no 'entry' "
            "attribute holding its hyperparameters; the database was edited: give --hyperparams"
        )
    return best.user_attrs["entry"], f"trial {best.number} of study {args.study} (mean return {best.value:.3f})"


def seeds(args: SweepArgs) -> Any:
    """One seeds worker: the queued seed trials of ``<study>/seeds`` until each seed is complete."""
    env_id = _env_id(args)
    storage = open_storage(args, retry=True)
    entry, source = _seed_entry(args, env_id, storage)
    training.check_entry(entry, env_id, source)
    training.sb3_kwargs(args.algo, entry, Path(source))
    _check_eval(args, entry, source)
    name = f"{args.study}/seeds"
    config = {"algo": args.algo, "env_id": env_id, "entry": entry, "timesteps": args.timesteps,
              "n_envs": args.n_envs, "eval_freq": args.eval_freq, **_suite(args)}  # fmt: skip
    attrs = {"seeds": canonical(list(args.seeds)), "configuration": canonical(config)}

    def queue(study: Any) -> None:
        for s in args.seeds:
            study.enqueue_trial({"seed": s}, user_attrs={"queued_seed": s})

    study = open_study(name, storage, attrs, extra={"source": source}, on_create=queue)
    folder = args.out / args.study / "seeds"

    def objective(trial: Any) -> float:
        if "queued_seed" not in trial.user_attrs:  # another worker took the last queued seed
            trial.set_user_attr("note", "not run: no queued seed was left")
            raise _Refused(trial.number)
        seed = trial.suggest_categorical("seed", list(args.seeds))
        return run_trial(trial, args, entry, folder, f"seed_{seed}", seed)

    with _bar(args, len(args.seeds), name) as bar:
        why = _work(
            study, args, len(args.seeds),
            done=lambda c: c["COMPLETE"] >= len(args.seeds),
            startable=lambda c: c["WAITING"] > 0,
            objective=objective, bar=bar,
        )  # fmt: skip
    write_results(study, folder, env_id, importance=False)
    print(f"{PROG}: {name}: {why}; results in {folder}", file=sys.stderr)
    return study


# ----------------------------------------------------------------------------------------------
# Results


def _relative(path: str, folder: Path) -> str:
    """``path`` relative to ``folder`` when it is inside it (a summary that reads the same on every machine)."""
    try:
        return str(Path(path).relative_to(folder)) if path else ""
    except ValueError:
        return path


def trial_rows(study: Any, folder: Path) -> list[dict[str, Any]]:
    """One row per trial: number, state, score, duration, worker host, each parameter, run folder, note.

    Run folders inside ``folder`` are given relative to it.
    """
    names = sorted({k for t in study.get_trials(deepcopy=False) for k in t.params})
    rows = []
    for t in study.get_trials(deepcopy=False):
        duration = t.duration.total_seconds() if t.duration is not None else None
        rows.append({
            "number": t.number, "state": t.state.name, "score": t.value,
            "duration_s": None if duration is None else round(duration, 1), "host": t.user_attrs.get("host", ""),
            **{k: t.params.get(k) for k in names},
            "run_dir": _relative(t.user_attrs.get("run_dir", ""), folder), "note": t.user_attrs.get("note", ""),
        })  # fmt: skip
    return rows


def _cell(value: Any) -> str:
    if value is None:
        return ""
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def write_results(study: Any, folder: Path, env_id: str, importance: bool) -> None:
    """``best.yml``, ``summary.md``, ``summary.csv`` and the plots of ``study`` into ``folder``, each atomically.

    ``importance``: draw the parameter importance too (a search; the seeds study has one parameter).
    """
    from ubvms_gym.io import atomic_write, read_json

    rows = trial_rows(study, folder)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["number"], lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: _cell(v) for k, v in r.items()} for r in rows)
    atomic_write(folder / "summary.csv", buf.getvalue())
    best = _best(study)
    lines = [f"# Study `{study.study_name}`", ""]
    counts = {k: v for k, v in _counts(study).items() if v}
    lines.append("Trials: " + ", ".join(f"{v} {k.lower()}" for k, v in counts.items()) + ".")
    if best is not None:
        config = study_json(study, "configuration", "its database")
        suite = config.get("suite", "train")
        lines += ["", f"Best: trial {best.number}, mean return {best.value:.4f} on the {suite} suite's evaluation "
                  f"episodes; its hyperparameters are in `best.yml`."]  # fmt: skip
        steps = config.get("timesteps")
        shorter = f"; trained {steps} steps (--timesteps), not n_timesteps" if steps else ""
        if suite != "train":
            shorter += f"; on {suite}: train it with train.py --suite {suite}"
        _write_entry(folder / "best.yml", env_id, best.user_attrs["entry"],
                     f"Best trial {best.number} of study {study.study_name} (mean return {best.value:.4f}{shorter})")  # fmt: skip
        expert = Path(best.user_attrs.get("run_dir", "")) / "eval" / "expert.json"
        if expert.is_file():  # a residual: the score to beat, on the same evaluation episodes
            lines.append(f"The expert alone scores {read_json(expert)['mean_return']:.4f} on them.")
    lines += ["", *_plots(study, folder, importance), ""]
    if rows:
        lines.append("| " + " | ".join(rows[0]) + " |")
        lines.append("|" + "---|" * len(rows[0]))
        lines += ["| " + " | ".join(_cell(v) for v in r.values()) + " |" for r in rows]
    atomic_write(folder / "summary.md", "\n".join(lines) + "\n")


def _plots(study: Any, folder: Path, importance: bool) -> list[str]:
    """``history.png`` and (with two or more complete trials) ``importance.png``; lines for the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna
    from optuna.trial import TrialState

    from ubvms_gym.io import atomic_save

    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not complete:
        return ["No complete trial yet: no plots."]
    vis = optuna.visualization.matplotlib
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        fig = _figure(vis.plot_optimization_history(study, target_name="mean return"))
        atomic_save(folder / "history.png", lambda tmp: fig.savefig(tmp, dpi=100, bbox_inches="tight"))
        plt.close(fig)
        out = ["![optimisation history](history.png)"]
        if not importance:
            return out
        if len(complete) < 2:
            return [
                *out,
                "",
                f"Parameter importance needs >= 2 complete trials (has {len(complete)}): no importance.png.",
            ]
        fig = _figure(vis.plot_param_importances(study, target_name="mean return"))
        atomic_save(folder / "importance.png", lambda tmp: fig.savefig(tmp, dpi=100, bbox_inches="tight"))
        plt.close(fig)
    return [*out, "", "![parameter importance](importance.png)"]


def _figure(ax: Axes) -> Figure:
    """The figure of one of Optuna's plots: matplotlib types ``Axes.figure`` as a Figure or a SubFigure,
    and Optuna draws each plot on an Axes of a figure of its own."""
    return cast("Figure", ax.figure)


@exits_on_write_failure(PROG)
def main(argv: list[str] | None = None) -> int:
    """The command line: bad input exits 2 with its message before any training; a failed seed exits 1."""
    import logging

    import optuna

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    optuna.logging.set_verbosity(logging.WARNING)  # the progress bar says what the per-trial log lines would
    args = parse_args(argv)
    try:
        study = seeds(args) if args.seeds else search(args)
    except ValueError as exc:
        _error(str(exc))
    if args.seeds:
        failed = [
            t.number for t in study.get_trials(deepcopy=False) if t.state.name == "FAIL" and "note" not in t.user_attrs
        ]
        done = sum(t.state.name == "COMPLETE" for t in study.get_trials(deepcopy=False))
        if done < len(args.seeds) and args.timeout is None:
            print(f"{PROG}: error: {done} of {len(args.seeds)} seeds complete; failed trials {failed}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
